"""PNG plots of co-simulation results, in the manner of the paper's Figs. 7-21.

For every error signal of ``[metrics]`` (one per joint) the figures are: the measured angle
of every variant overlaid on the reference, the tracking error ``e = reference - measured``
over the whole run and, where the start transient would squash it, within its window; and
for every torque signal, the control torque of every variant. Angles and errors are drawn
in the error's unit (``rad``, ``deg`` or ``m``); torques in N·m; time in s. ``[plots]`` adds
groups of signals (one panel each, like the paper's attitude and position responses, Figs.
14-15) and a 3D trajectory (Fig. 13). A variant's legend label is what the caller gives (a
failed run's label says so). Only reading: nothing here changes results.

What a reader needs, figure by figure: PNGs :data:`FIGURE_WIDTH` inches wide at
:data:`PNG_DPI` (1400 px, sharp when enlarged), one legend per figure above its axes in
columns, small multiples for traces that chatter or would hide the others
(:func:`panel_layout`), identical traces drawn once, and no figure of a signal that is zero
in every variant (:data:`OMITTED_FILE` lists what was left out and why).

Figures are made with :class:`matplotlib.figure.Figure` directly, not pyplot: no GUI backend
is touched, so plotting works headless, in threads, and in a notebook without changing its
backend.
"""

from __future__ import annotations

import functools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import matplotlib
import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image
from PIL.PngImagePlugin import PngInfo

from ..safe_io import atomic_writer, make_folder
from ..scenario.system import ANGLE_UNITS, TRAJECTORY_FIGURE, UNITS, Metrics, PlotGroup, Plots
from .metrics import RIPPLE_CUTOFF_HZ

__all__ = ["plot_results", "write_figures", "save_figure", "result_figures", "figure_specs",
           "render_figure", "Trace", "Panel", "TraceFigure", "decimate", "legend_columns",
           "new_figure",
           "variant_colors", "run_figure_names",
           "panel_layout", "SPREAD_FOR_PANELS", "CHATTER_FRACTION", "RIPPLE_RATIO_FOR_PANELS",
           "WINDOW_ZOOM_FRACTION", "FIGURE_WIDTH", "PNG_DPI", "PNG_COMPRESS_LEVEL",
           "PNG_COLORS", "PNG_TEXT_HINTING", "figure_image", "write_png",
           "OMITTED_FILE"]

#: Width (in) of a result figure, and the pixel density its PNG is written at: 1400 px,
#: twice what the report shows in one column, so that an enlarged figure stays sharp.
FIGURE_WIDTH = 7.0
PNG_DPI = 200
#: zlib's level for the PNGs: 3 deflates a run's figures in half the CPU of matplotlib's 6
#: for about 14 % more bytes (1 and 2 take as long, for more bytes; docs/performance.md).
PNG_COMPRESS_LEVEL = 3
#: The colours of a run's PNGs (:func:`write_figures`): a palette of 256, written in
#: half the CPU of RGB at 40 % of its bytes; its pixels within a few levels of RGB's
#: on average (their antialiased edges move most), the figures alike by eye
#: (docs/performance.md).
PNG_COLORS = 256
#: How FreeType draws the run's PNGs' glyphs (matplotlib's ``text.hinting``): unhinted,
#: their outlines as the font draws them (as in a PDF), a third less CPU per glyph than
#: matplotlib's default (the font's hinting), which at 200 dpi changes nothing a reader
#: sees; texts are most of a figure's CPU (docs/performance.md).
PNG_TEXT_HINTING = "no_hinting"


def new_figure(width: float = FIGURE_WIDTH, height: float = 3.6):
    """A figure and its axes, independent of pyplot (no GUI backend, safe in threads),
    laid out by matplotlib's constrained layout.

    Parameters
    ----------
    width, height : float
        Size in inches (:data:`PNG_DPI` dots per inch).

    Returns
    -------
    (matplotlib.figure.Figure, matplotlib.axes.Axes)
    """
    fig = Figure(figsize=(width, height), dpi=PNG_DPI, layout="constrained")
    return fig, fig.add_subplot()


def _column(data: np.ndarray, name: str) -> np.ndarray | None:
    return data[name] if name in (data.dtype.names or ()) else None


#: Traces whose sizes differ by more than this factor: the small one gets a panel of its own.
SPREAD_FOR_PANELS = 10.0
#: A trace whose ripple (RMS above :data:`~cam_cosim.output.metrics.RIPPLE_CUTOFF_HZ`, over the
#: metrics window) is more than this fraction of the figure's range chatters: overlaid,
#: its band would hide the traces under it, so it gets a panel of its own.
CHATTER_FRACTION = 0.01
#: A trace whose ripple is more than this many times the others' (their median) gets a
#: panel of its own too.
RIPPLE_RATIO_FOR_PANELS = 5.0
#: The error-window figure is drawn only where the errors inside the window span less
#: than this fraction of their span over the whole run (the start transient would squash
#: them); elsewhere the whole-run figure shows the window as well.
WINDOW_ZOOM_FRACTION = 0.5


def variant_colors(names) -> dict[str, str]:
    """One colour per variant, the same in every figure of a run (matplotlib's ``tab10``
    cycle, then ``tab20`` past ten variants).

    Parameters
    ----------
    names : iterable of str
        The variants in the run's order.

    Returns
    -------
    dict
        Variant name -> colour (a matplotlib colour string).
    """
    names = list(names)
    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    return {n: cmap(i % cmap.N) for i, n in enumerate(names)}


def _legend_below(fig, skip=(), outside: bool = True):
    """One legend for the whole figure, below its axes, in as many columns as fit: every
    panel of a figure shares it, and it never covers data. Labels in ``skip`` (those
    written in their own panel) are left out. ``outside``: placed by the figure's
    constrained layout; else at the figure's bottom edge, where :func:`_fit` makes room.
    Returns the legend (None without one)."""
    handles, labels = [], []
    for ax in fig.axes:
        for h, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels and label not in skip:
                handles.append(h)
                labels.append(label)
    if not handles:
        return None
    ncols = legend_columns([len(label) for label in labels], fig.get_figwidth() * 15)
    return fig.legend(handles, labels, loc="outside lower center" if outside
                      else "lower center", ncols=ncols, fontsize=8.5, frameon=False,
                      handlelength=1.8, columnspacing=1.4)


def legend_columns(lengths, room: float) -> int:
    """The most columns a legend of labels of these lengths (characters) fills within
    ``room`` characters, columns filled top to bottom as matplotlib fills them, each as
    wide as its longest label plus 6 (the line sample and the gap): about 15 characters
    an inch at 8.5 pt."""
    n = len(lengths)
    for ncols in range(n, 1, -1):
        rows = -(-n // ncols)
        columns = [lengths[i:i + rows] for i in range(0, n, rows)]
        if sum(max(c) + 6 for c in columns) <= room:
            return ncols
    return 1


def _shade(ax, window, label: bool = True) -> None:
    if window is not None:
        ax.axvspan(window[0], window[1], color="0.85", alpha=0.45, lw=0, zorder=0,
                   label="metrics window" if label else "_nolegend_")


def _size(y: np.ndarray) -> float:
    """The size of a trace: its largest finite magnitude (0 for none)."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    return float(np.max(np.abs(y))) if len(y) else 0.0


def _span(traces) -> float:
    """The range (max - min) of the finite values of ``(label, t, y, colour)`` traces."""
    finite = [y[np.isfinite(y)] for _, _, y, _ in traces]
    finite = [y for y in finite if len(y)]
    if not finite:
        return 0.0
    return float(max(np.max(y) for y in finite) - min(np.min(y) for y in finite))


def _ripple(t, y, window) -> float:
    """A trace's ripple: the RMS of its content above
    :data:`~cam_cosim.output.metrics.RIPPLE_CUTOFF_HZ` over the window (0 if it cannot be told).

    Unlike the metric (:func:`cam_cosim.output.metrics.torque_ripple`) the samples are tapered
    (Hann) after losing their straight line, so that a smooth transient inside the window
    leaks nothing above the cutoff: only an oscillation counts.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if window is not None:
        keep = (t >= window[0]) & (t <= window[1])
        if np.count_nonzero(keep) >= 16:
            t, y = t[keep], y[keep]
    if len(t) < 16 or not np.all(np.isfinite(y)) or not t[-1] > t[0]:
        return 0.0
    dt = (t[-1] - t[0]) / (len(t) - 1)
    x = y - np.polyval(np.polyfit(t - t[0], y, 1), t - t[0])
    w = np.hanning(len(x))
    power = np.abs(np.fft.rfft(x * w)) ** 2
    high = np.fft.rfftfreq(len(x), dt) > RIPPLE_CUTOFF_HZ
    # Parseval, one-sided, and the taper's mean square: a sine of amplitude a gives a/sqrt 2.
    return float(np.sqrt(2.0 * np.sum(power[high]) / (len(x) * np.sum(w * w))))


def panel_layout(traces, window=None) -> list[list[int]]:
    """Which traces share a panel: small multiples for the traces that would hide others.

    A trace gets a panel of its own when it chatters (its ripple is more than
    :data:`CHATTER_FRACTION` of the range of all traces), when its ripple is more than
    :data:`RIPPLE_RATIO_FOR_PANELS` times the others' (their median), or when it is more
    than :data:`SPREAD_FOR_PANELS` times smaller than the largest (so that it is seen).
    The others are overlaid in one panel. Panels follow the variants' order. The same rule
    for errors and torques.

    Parameters
    ----------
    traces : sequence of (label, t, y, colour)
        Time (s) and values of each variant.
    window : (float, float), optional
        The metrics window (s), over which the ripple is measured.

    Returns
    -------
    list of list of int
        Indices of ``traces``, one list per panel.
    """
    n = len(traces)
    if n < 2:
        return [list(range(n))]
    span = _span(traces)
    sizes = [_size(y) for _, _, y, _ in traces]
    ripples = [_ripple(t, y, window) for _, t, y, _ in traces]
    largest = max(sizes)
    own = []
    for i in range(n):
        others = [r for j, r in enumerate(ripples) if j != i]
        chatters = span > 0 and ripples[i] > CHATTER_FRACTION * span
        louder = ripples[i] > RIPPLE_RATIO_FOR_PANELS * float(np.median(others)) \
            and ripples[i] > 1e-3 * CHATTER_FRACTION * span
        small = 0.0 < sizes[i] < largest / SPREAD_FOR_PANELS
        if chatters or louder or small:
            own.append(i)
    shared = [i for i in range(n) if i not in own]
    # In the variants' order (the shared panel where its first variant is): a variant has
    # the same place in every figure.
    return sorted(([shared] if shared else []) + [[i] for i in own], key=min)


def _merge_identical(traces):
    """Traces with the same samples drawn once: ``(label, t, y, colour)`` with the label
    naming all of them (``"all 5 variants (identical)"``, ``"A = B"``)."""
    groups: list[list[int]] = []
    for i, (_, t, y, _) in enumerate(traces):
        for g in groups:
            _, t0, y0, _ = traces[g[0]]
            if len(t0) == len(t) and np.array_equal(t0, t) and np.array_equal(y0, y,
                                                                             equal_nan=True):
                g.append(i)
                break
        else:
            groups.append([i])
    out = []
    for g in groups:
        label, t, y, color = traces[g[0]]
        if len(g) > 1:
            label = (f"all {len(g)} variants (identical)" if len(g) == len(traces)
                     else " = ".join(traces[i][0] for i in g))
        out.append((label, t, y, color))
    return out


@dataclass(frozen=True)
class Trace:
    """One line of a time-trace figure.

    Attributes
    ----------
    label : str
        Its legend entry (a variant's label, ``reference``...).
    t, y : numpy.ndarray
        Time (s) and value, in the unit of the figure's axis.
    color : object
        A matplotlib colour (None: the axes' cycle; ``"k"`` for a reference).
    width : float
        Line width (pt).
    dashed : bool
        Drawn dashed (a reference).
    depth : float
        Drawing order (matplotlib's zorder): larger is on top.
    """

    label: str
    t: np.ndarray
    y: np.ndarray
    color: object = None
    width: float = 1.0
    dashed: bool = False
    depth: float = 2.0


@dataclass(frozen=True)
class Panel:
    """One axes of a figure: its traces, its own axis label (a group's signal) and, for
    a small multiple of one variant, the label written in its corner."""

    traces: tuple[Trace, ...]
    ylabel: str | None = None
    tag: str | None = None
    tag_color: object = None


@dataclass(frozen=True)
class TraceFigure:
    """A time-trace figure as data: what :func:`render_figure` draws as a PNG and
    :mod:`cam_cosim.output.live_plots` as a zoomable plot, the same traces in both.

    Attributes
    ----------
    title, ylabel : str
        The figure's title and its value axis (the figure's, beside every panel).
    panels : tuple of Panel
        Stacked top to bottom on one shared time axis.
    shade : (float, float) or None
        The metrics window (s), shaded.
    height : float
        Height of the PNG (in).
    same_scale : bool
        The panels share their value axis.
    """

    title: str
    ylabel: str
    panels: tuple[Panel, ...]
    shade: tuple[float, float] | None = None
    height: float = 3.3
    same_scale: bool = True

    @property
    def single(self) -> bool:
        """One panel that carries the figure's own axis label."""
        return len(self.panels) == 1 and self.panels[0].ylabel is None


#: A trace longer than this many samples is drawn as each pixel column's first, minimum,
#: maximum and last sample (:func:`decimate`): what a 1400 px PNG can show of it.
DECIMATE_ABOVE = 4 * 1400


def decimate(t: np.ndarray, y: np.ndarray, columns: int = 1400):
    """The samples of a trace that a plot ``columns`` pixels wide shows: in each column
    (an equal share of the samples) its minimum and maximum, in their time order, and the
    first and last sample of the trace. A ripple keeps its envelope, a spike its peak.

    Parameters
    ----------
    t, y : numpy.ndarray
        Time (s) and value of the trace, ``t`` increasing.
    columns : int
        Pixel columns of the plot.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The kept ``(t, y)``; the trace itself when it has no more than
        :data:`DECIMATE_ABOVE` samples.
    """
    n = len(y)
    if n <= DECIMATE_ABOVE or n < 4 * columns:
        return t, y
    per = n // columns
    m = per * columns
    block = y[:m].reshape(columns, per)
    base = np.arange(columns) * per
    with np.errstate(invalid="ignore"):
        lo = base + np.argmin(block, axis=1)
        hi = base + np.argmax(block, axis=1)
    keep = np.concatenate(([0], np.minimum(lo, hi), np.maximum(lo, hi),
                           np.arange(m, n), [n - 1]))
    keep = np.unique(keep)
    return t[keep], y[keep]


def _draw_traces(ax, traces) -> None:
    for tr in traces:
        x, y = decimate(tr.t, tr.y)
        ax.plot(x, y, "--" if tr.dashed else "-", lw=tr.width, color=tr.color,
                label=tr.label, zorder=tr.depth)


#: The margin (in) between a figure's edge and what is drawn, and between its parts
#: (the title, the panels, the time axis, the legend): what constrained layout leaves.
_EDGE = 0.06
_GAP = 0.05


def _fit(fig, axes, legend, title, ylabel=None) -> None:
    """Lay a time-trace figure out in one measurement: the title at the top, the legend
    at the bottom, the shared y label at the left, and the panels in between, as close
    as their tick labels, axis labels and offset texts (``1e-3``) let them be.

    Matplotlib's constrained layout does the same in two passes over every artist's
    extent (every shared axis's ticks again for each sibling), a third of a PNG's CPU.
    Here the few texts that bound the panels are measured with the renderer that then
    draws the figure (its text metrics cached): the y tick labels as their axis's
    locator and formatter make them once the panels have their final heights (the ticks
    depend on them), the rest as they are.
    """
    # A reused figure keeps its canvas and renderer (and the renderer its text metrics).
    canvas = _canvas(fig)
    renderer = canvas.get_renderer()
    dpi = fig.dpi
    width, height = canvas.get_width_height()   # px
    edge, gap = _EDGE * dpi, _GAP * dpi
    pt = dpi / 72.0

    def size(text: str, prop) -> tuple[float, float]:
        w, h, _ = renderer.get_text_width_height_descent(text, prop, ismath=False)
        return w, h

    def line(artist) -> float:   # a text's height as matplotlib lays it out: "lp" or more
        return max(size("lp", artist.get_fontproperties())[1],
                   artist.get_window_extent(renderer).height)

    def ticks(axis):
        """The tick labels drawn on an axis (strings) and its offset text."""
        lo, hi = sorted(axis.get_view_interval())
        slack = 1e-10 * max(abs(lo), abs(hi), 1e-300)
        locs = [x for x in axis.get_majorticklocs() if lo - slack <= x <= hi + slack]
        formatter = axis.get_major_formatter()
        return formatter.format_ticks(locs), formatter.get_offset()

    def tick_room(axis) -> float:   # the tick's length and the pad to its label (px)
        tick = axis.majorTicks[0]
        return (tick.get_tick_padding() + tick.get_pad()) * pt

    last = axes[-1]
    xprop = last.xaxis.majorTicks[0].label1.get_fontproperties()
    below = (tick_room(last.xaxis) + size("lp", xprop)[1]
             + (last.xaxis.labelpad * pt + line(last.xaxis.label)
                if last.xaxis.label.get_text() else 0.0))
    top = edge + line(title) + gap
    bottom = edge + (legend.get_window_extent(renderer).height + gap
                     if legend is not None else 0.0) + below + gap * 0.5
    n = len(axes)
    yprops = [ax.yaxis.offsetText.get_fontproperties() for ax in axes]
    over = [0.0] * n
    for _ in range(2):   # an offset text takes room above its panel: the heights change
        space = max(over[1:], default=0.0) + 2.4 * gap
        panels = (height - top - over[0] - bottom - (n - 1) * space) / n
        # left and right first as a guess (the x ticks depend on the width a little):
        # the same for a new figure as for one drawn on again.
        fig.subplots_adjust(left=0.1, right=0.97, top=1 - (top + over[0]) / height,
                            bottom=bottom / height, hspace=space / panels if n > 1 else 0.0)
        labels = [ticks(ax.yaxis) for ax in axes]
        over = [size(offset, prop)[1] + 3 * pt if offset else 0.0
                for (_, offset), prop in zip(labels, yprops)]
        if over == [0.0] * n or _ == 1:
            break
    left = edge
    if ylabel is not None:
        left += ylabel.get_window_extent(renderer).width + gap   # rotated: its width
        ylabel.set_x(edge / width)
    widths = []
    for ax, (strings, _) in zip(axes, labels):
        prop = ax.yaxis.majorTicks[0].label1.get_fontproperties()
        room = tick_room(ax.yaxis) + max((size(t, prop)[0] for t in strings if t),
                                         default=0.0)
        if ax.yaxis.label.get_text():
            room += ax.yaxis.labelpad * pt + ax.yaxis.label.get_window_extent(renderer).width
        widths.append(room)
    left += max(widths) + gap * 0.5
    xlabels, _ = ticks(last.xaxis)
    right = edge + (size(xlabels[-1], xprop)[0] / 2 if xlabels and xlabels[-1] else 0.0)
    fig.subplots_adjust(left=left / width, right=1 - right / width)
    title.set_y(1 - edge / height)
    if legend is not None:
        legend.set_bbox_to_anchor((0.5, edge / height), transform=fig.transFigure)


def _shape(spec: TraceFigure) -> tuple:
    """What a figure's axes are made of: figures of one shape can be drawn on one."""
    n = len(spec.panels)
    return (spec.single, n, spec.height, spec.same_scale and n > 1, bool(spec.ylabel),
            tuple(p.ylabel is None for p in spec.panels))


def _blank(fig) -> None:
    """Empty a figure drawn before (its lines, shading, tags and legend) for the next
    figure of its shape: its axes, their ticks and its renderer are kept, which is what
    a new figure costs most (a tick is five artists). The axes' limits are computed again
    from what is drawn next (:func:`_rescale`); the colour cycle starts again where the
    next figure draws a trace without a colour of its own (:func:`render_figure`)."""
    for legend in list(fig.legends):
        legend.remove()
    for ax in fig.axes:
        for artist in [*ax.lines, *ax.patches, *ax.texts, *ax.collections]:
            artist.remove()


def _rescale(axes) -> None:
    """The data limits of reused axes from their artists alone (as a new axes has them)."""
    for ax in axes:
        ax.relim()
        ax.autoscale_view()


def render_figure(spec: TraceFigure, reuse: dict | None = None) -> Figure:
    """A :class:`TraceFigure` as a matplotlib figure (what the PNG shows), laid out by
    :func:`_fit`.

    Parameters
    ----------
    spec : TraceFigure
    reuse : dict, optional
        Figures drawn before, by shape (filled here): a figure of a shape drawn before is
        emptied and drawn on again (:func:`_blank`), the same pixels as a new one (tested)
        in less CPU. The figure returned is then only valid until the next call.
    """
    n = len(spec.panels)
    fig = reuse.get(_shape(spec)) if reuse is not None else None
    if fig is not None:
        _blank(fig)
        axes = list(fig.axes)
        for ax, panel in zip(axes, spec.panels):
            # Only a trace without a colour takes the next of the cycle (a millisecond
            # to start again: matplotlib splits the cycle by property each time).
            if any(tr.color is None for tr in panel.traces):
                ax.set_prop_cycle(None)
    else:
        fig = Figure(figsize=(FIGURE_WIDTH, spec.height), dpi=PNG_DPI)
        if spec.single:
            axes = [fig.add_subplot()]
        else:
            axes = list(fig.subplots(n, 1, sharex=True, sharey=spec.same_scale and n > 1,
                                     squeeze=False)[:, 0])
            # An axis label that is never written is not placed: matplotlib places one
            # at each draw from its ticks' extents (measured again for that).
            for k, (ax, panel) in enumerate(zip(axes, spec.panels)):
                if k < n - 1:
                    ax.xaxis.set_label_coords(0.5, 0.0)
                if panel.ylabel is None:
                    ax.yaxis.set_label_coords(0.0, 0.5)
        if reuse is not None:
            reuse[_shape(spec)] = fig
    if spec.single:
        ax = axes[0]
        _draw_traces(ax, spec.panels[0].traces)
        _shade(ax, spec.shade)
        _rescale(axes)
        title = fig.suptitle(spec.title, fontsize=10.5, va="top")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(spec.ylabel)
        ax.grid(True, alpha=0.3)
        _fit(fig, axes, _legend_below(fig, outside=False), title)
        return fig
    for k, (ax, panel) in enumerate(zip(axes, spec.panels)):
        _draw_traces(ax, panel.traces)
        _shade(ax, spec.shade, label=k == 0)   # said once, in the legend
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.set_ylabel(panel.ylabel if panel.ylabel is not None else "", fontsize=8)
        if panel.tag is not None:
            ax.text(0.005, 0.96, panel.tag, transform=ax.transAxes, fontsize=7.5,
                    va="top", ha="left", color=panel.tag_color,
                    bbox=dict(facecolor="white", alpha=0.75, lw=0, pad=1.0))
    _rescale(axes)
    ylabel = fig.supylabel(spec.ylabel, fontsize=9) if spec.ylabel else None
    axes[-1].set_xlabel("time (s)")
    title = fig.suptitle(spec.title, fontsize=10.5, va="top")
    legend = _legend_below(fig, skip={p.tag for p in spec.panels if p.tag is not None},
                           outside=False)
    _fit(fig, axes, legend, title, ylabel)
    return fig


def _overlay(traces, lw: float) -> tuple[Trace, ...]:
    """Traces in one axes; the larger ones behind the smaller (the legend keeps the order)."""
    order = np.argsort([-_size(y) for _, _, y, _ in traces], kind="stable")
    depth = {int(i): 2.0 + k * 0.01 for k, i in enumerate(order)}
    return tuple(Trace(label, t, y, color, lw, depth=depth[i])
                 for i, (label, t, y, color) in enumerate(traces))


def _traces_spec(traces, title: str, ylabel: str, window=None, lw: float = 1.0,
                 metrics_window=None) -> TraceFigure:
    """Variants' traces of one quantity: overlaid, or in small multiples on a shared time
    axis (:func:`panel_layout`). ``traces`` are ``(label, t, y, colour)``; ``window`` is
    shaded, ``metrics_window`` (default ``window``) is where the ripple is measured."""
    traces = _merge_identical(traces)
    panels = panel_layout(traces, window if metrics_window is None else metrics_window)
    if len(panels) == 1:
        return TraceFigure(title, ylabel, (Panel(_overlay(traces, lw)),), window)
    sizes = [max(_size(traces[i][2]) for i in p) for p in panels]
    same_scale = max(sizes) <= SPREAD_FOR_PANELS * max(min(sizes), 1e-300)
    out = []
    for panel in panels:
        own = len(panel) == 1
        out.append(Panel(_overlay([traces[i] for i in panel], lw),
                         tag=traces[panel[0]][0] if own else None,
                         tag_color=traces[panel[0]][3] if own else None))
    return TraceFigure(title, ylabel, tuple(out), window, 1.1 + 1.35 * len(panels),
                       same_scale)


def _zero(data: np.ndarray, names) -> bool:
    """True when every named column that ``data`` has is exactly zero."""
    cols = [_column(data, n) for n in names]
    return all(c is None or not np.any(c) for c in cols)


def _all_zero(results: Mapping[str, np.ndarray], names) -> bool:
    """True when the signals are identically zero in every variant that records them."""
    recorded = [d for d in results.values() if any(_column(d, n) is not None for n in names)]
    return bool(recorded) and all(_zero(d, names) for d in recorded)


def run_figure_names(metrics: Metrics, plots: Plots | None = None) -> list[str]:
    """The file names :func:`result_figures` can write for these ``[metrics]`` and
    ``[plots]`` (the error figures whatever their unit, the window figure when any)."""
    names = []
    for sig in metrics.errors:
        names += [f"{sig.name}_angle.png", f"{sig.name}_value.png", f"{sig.name}_error.png",
                  f"{sig.name}_error_window.png"]
    names += [f"torque_{_safe(t)}.png" for t in metrics.torques]
    if plots is not None:
        names += [f"{g.name}.png" for g in plots.groups]
        if plots.trajectory:
            names.append(TRAJECTORY_FIGURE)
    return names


def _safe(name: str) -> str:
    # A variable name may hold any character; the file name keeps the safe ones.
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)


#: The file :func:`plot_results` writes beside the figures: what was not drawn, and why
#: (``{"omitted": [{"figure": ..., "signal": ..., "reason": ...}]}``).
OMITTED_FILE = "omitted.json"


def figure_specs(results: Mapping[str, np.ndarray], metrics: Metrics,
                   labels: Mapping[str, str] | None = None,
                   plots: Plots | None = None,
                   captions: Mapping[str, str] | None = None,
                   colors: Mapping[str, object] | None = None,
                   omitted: list | None = None) -> list[tuple[str, object]]:
    """The figures of a run, by file name, as data: a :class:`TraceFigure` for each
    time-trace figure, and for the 3D trajectory a function that draws it.

    Parameters
    ----------
    results : mapping
        Variant name -> recorded structured array (``time`` first, in s).
    metrics : Metrics
        Which reference/measured pairs and which torque signals to draw.
    labels : mapping, optional
        Variant name -> legend label.
    plots : Plots, optional
        ``[plots]``: signal groups and a 3D trajectory.
    captions : mapping, optional
        File name -> title (the paper's caption, ``[paper] figures``); else a plain title.
    colors : mapping, optional
        Variant name -> colour; default :func:`variant_colors` of ``results``' order, so
        that a variant has the same colour in every figure.
    omitted : list, optional
        Filled with ``{"figure", "signal", "reason"}`` of each figure (or panel) left out.

    Returns
    -------
    list of (str, TraceFigure or callable)
        ``(file name, figure)``: ``<error>_angle.png`` (``<error>_value.png`` for an error
        that is not an angle), ``<error>_error.png``, ``<error>_error_window.png`` (where
        the window's errors span less than :data:`WINDOW_ZOOM_FRACTION` of the whole
        run's), ``torque_<signal>.png``; then ``<group>.png`` per ``[plots]`` group and
        ``trajectory_3d.png``. An error whose reference and measured signal are zero in
        every variant draws no figure, a group no panel for a signal that is zero in
        every variant (``omitted`` says so). Traces that chatter, or would hide others,
        get panels of their own (:func:`panel_layout`); traces that are the same sample
        for sample are drawn once; the metrics window is shaded; one legend per figure,
        above its axes.
    """
    labels = dict(labels or {})
    captions = dict(captions or {})
    colors = dict(colors) if colors is not None else variant_colors(results)
    omitted = [] if omitted is None else omitted
    out: list[tuple[str, Figure]] = []

    def title(name: str, default: str) -> str:
        return captions.get(name, default)

    def pairs(sig):
        for variant, data in results.items():
            ref, meas = _column(data, sig.reference), _column(data, sig.measured)
            if ref is not None and meas is not None:
                yield labels.get(variant, variant), data["time"], ref, meas, colors.get(variant)

    for sig in metrics.errors:
        scale, unit = metrics.unit_of(sig)
        what = "angle" if unit in ANGLE_UNITS else "value"
        window = metrics.window_of(sig)
        name = f"{sig.name}_{what}.png"
        if _all_zero(results, (sig.reference, sig.measured)):
            omitted.append({"figure": name, "signal": sig.name,
                            "reason": "zero in every variant"})
            continue
        measured = [(label, t, meas * scale, color) for label, t, _, meas, color in pairs(sig)]
        lines = [Trace(label, t, y, color, 1.1) for label, t, y, color
                 in _merge_identical(measured)]
        ref = next(pairs(sig), None)
        if ref is not None:   # on top, where it can be seen
            lines.append(Trace("reference", ref[1], ref[2] * scale, "k", 1.2, dashed=True,
                               depth=5))
        out.append((name, TraceFigure(title(name, f"{sig.name}: {what}"), f"{what} ({unit})",
                                      (Panel(tuple(lines)),), window)))

        name = f"{sig.name}_error.png"
        traces = [(label, t, (ref - meas) * scale, color)
                  for label, t, ref, meas, color in pairs(sig)]
        out.append((name, _traces_spec(traces, title(name, f"{sig.name}: tracking error"),
                                         f"error ({unit})", window)))

        if window is not None:
            lo, hi = window
            inside = []
            for label, t, e, color in traces:
                keep = (t >= lo) & (t <= hi)
                inside.append((label, t[keep], e[keep], color))
            name = f"{sig.name}_error_window.png"
            if _span(inside) < WINDOW_ZOOM_FRACTION * _span(traces):
                # The metrics window on its own: the start transient would hide its scale.
                out.append((name, _traces_spec(
                    inside, title(name, f"{sig.name}: tracking error in the metrics window"),
                    f"error ({unit})", metrics_window=window)))
            else:
                omitted.append({"figure": name, "signal": sig.name,
                                "reason": "the whole-run figure shows the window at its "
                                          "own scale"})

    for torque in metrics.torques:
        traces = [(labels.get(v, v), data["time"], col, colors.get(v))
                  for v, data in results.items()
                  if (col := _column(data, torque)) is not None]
        name = f"torque_{_safe(torque)}.png"
        if _all_zero(results, (torque,)):
            omitted.append({"figure": name, "signal": torque,
                            "reason": "zero in every variant"})
            continue
        out.append((name, _traces_spec(traces, title(name, f"control torque {torque}"),
                                         "torque (N·m)", metrics.window, lw=0.8)))
    if plots is not None:
        for group in plots.groups:
            name = f"{group.name}.png"
            fig = _group_spec(results, group, labels, colors, title(name, group.name),
                              omitted)
            if fig is not None:
                out.append((name, fig))
        if plots.trajectory:
            if _all_zero(results, plots.trajectory):
                omitted.append({"figure": TRAJECTORY_FIGURE, "signal": "trajectory",
                                "reason": "zero in every variant"})
            else:
                out.append((TRAJECTORY_FIGURE, functools.partial(
                    _trajectory_figure, results, plots, labels, colors,
                    title(TRAJECTORY_FIGURE, "3D trajectory"))))
    return out


def _group_spec(results, group: PlotGroup, labels, colors, title: str,
                omitted: list) -> TraceFigure | None:
    """One panel per signal, the variants overlaid on the reference (dashed); a signal
    that is zero in every variant (its reference too) gets no panel, and a group of such
    signals no figure."""
    keep = []
    for i, signal in enumerate(group.signals):
        names = (signal,) + ((group.references[i],) if group.references else ())
        if _all_zero(results, names):
            omitted.append({"figure": f"{group.name}.png", "signal": signal,
                            "reason": "zero in every variant"})
        else:
            keep.append(i)
    if not keep:
        return None
    scale = UNITS[group.unit] if group.unit is not None else 1.0
    unit = f" ({group.unit})" if group.unit is not None else ""
    panels = []
    for i in keep:
        signal = group.signals[i]
        traces = [(labels.get(v, v), data["time"], col * scale, colors.get(v))
                  for v, data in results.items() if (col := _column(data, signal)) is not None]
        lines = [Trace(label, t, y, color, 1.1) for label, t, y, color
                 in _merge_identical(traces)]
        for data in results.values():
            ref = _column(data, group.references[i]) if group.references else None
            if ref is not None:
                lines.append(Trace(f"reference ({group.references[i]})", data["time"],
                                   ref * scale, "k", 1.1, dashed=True, depth=5))
                break
        panels.append(Panel(tuple(lines), ylabel=f"{signal}{unit}"))
    return TraceFigure(title, "", tuple(panels), None, 1.2 + 1.55 * len(panels),
                       same_scale=False)


def result_figures(results: Mapping[str, np.ndarray], metrics: Metrics,
                   labels: Mapping[str, str] | None = None,
                   plots: Plots | None = None,
                   captions: Mapping[str, str] | None = None,
                   colors: Mapping[str, object] | None = None,
                   omitted: list | None = None) -> list[tuple[str, Figure]]:
    """The figures of :func:`figure_specs` drawn (matplotlib figures), by file name; the
    parameters are :func:`figure_specs`'."""
    return [(name, render_figure(spec) if isinstance(spec, TraceFigure) else spec())
            for name, spec in figure_specs(results, metrics, labels, plots, captions, colors,
                                           omitted)]


def _trajectory_figure(results, plots: Plots, labels, colors, title: str) -> Figure:
    """The 3D path (m) of every variant, with its reference (dashed, drawn last so that
    paths on it do not hide it, its start and end marked)."""
    fig = Figure(figsize=(FIGURE_WIDTH, 5.6), dpi=PNG_DPI, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    spans = []
    traces, reference = [], None
    for variant, data in results.items():
        path = [_column(data, s) for s in plots.trajectory]
        if any(c is None for c in path):
            continue
        ref = [_column(data, s) for s in plots.trajectory_reference]
        if ref and all(c is not None for c in ref) and reference is None:
            reference = ref
        traces.append((labels.get(variant, variant), data["time"], np.vstack(path),
                       colors.get(variant)))
        spans.append([(float(np.nanmin(c)), float(np.nanmax(c))) for c in path])
    for label, _, path, color in _merge_identical(traces):
        ax.plot(*path, lw=2.4, alpha=0.75, label=label, color=color)
    if reference is not None:
        ax.plot(*reference, color="k", ls=(0, (4, 3)), lw=1.3, label="reference")
        ax.scatter(*[[c[0], c[-1]] for c in reference], color="k", s=14, depthshade=False)
    if spans:
        # Equal scales on the three axes: a path is a shape, not three signals.
        lo = [min(s[i][0] for s in spans) for i in range(3)]
        hi = [max(s[i][1] for s in spans) for i in range(3)]
        half = max(max(h - low for low, h in zip(lo, hi)) / 2.0, 1e-3)
        for setter, low, h in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi):
            mid = (low + h) / 2.0
            setter(mid - half, mid + half)
    ax.set_xlabel(f"{plots.trajectory[0]} (m)", fontsize=8)
    ax.set_ylabel(f"{plots.trajectory[1]} (m)", fontsize=8)
    ax.set_zlabel(f"{plots.trajectory[2]} (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=10.5)
    _legend_below(fig)
    return fig


def plot_results(results: Mapping[str, np.ndarray], metrics: Metrics, out_dir: Path,
                 labels: Mapping[str, str] | None = None,
                 plots: Plots | None = None,
                 captions: Mapping[str, str] | None = None) -> list[Path]:
    """Write the figures of :func:`figure_specs` (:func:`write_figures`).

    Returns
    -------
    list of Path
        The figures written.
    """
    omitted: list = []
    specs = figure_specs(results, metrics, labels, plots, captions, omitted=omitted)
    return write_figures(specs, out_dir, omitted)


def write_figures(specs, out_dir: Path, omitted: list) -> list[Path]:
    """Write figures of :func:`figure_specs` as PNG files into ``out_dir``, at
    :data:`PNG_DPI` (sharp at twice the width the report shows them), in a palette of
    :data:`PNG_COLORS`, their texts drawn as :data:`PNG_TEXT_HINTING` says, and
    :data:`OMITTED_FILE`, what was left out and why (``omitted``). A legend drawn
    before, in the same place, is not drawn again (:func:`figure_image`).

    Returns
    -------
    list of Path
        The figures written.
    """
    out_dir = make_folder(out_dir)
    written = []
    reuse: dict = {}     # one figure per shape, drawn on again (render_figure)
    legends: dict = {}   # the pixels of each legend drawn (figure_image)
    # Laid out and drawn with the same glyphs (the hinting is read at each measure).
    with matplotlib.rc_context({"text.hinting": PNG_TEXT_HINTING}):
        for name, spec in specs:
            fig = render_figure(spec, reuse) if isinstance(spec, TraceFigure) else spec()
            save_figure(fig, out_dir / name, colors=PNG_COLORS, legends=legends)
            written.append(out_dir / name)
    with atomic_writer(out_dir / OMITTED_FILE, "w", encoding="utf-8") as f:
        json.dump({"omitted": omitted}, f, indent=1)
    return written


def _canvas(fig) -> FigureCanvasAgg:
    """The figure's Agg canvas: the one that laid it out (:func:`_fit`), its renderer's
    text metrics cached, or a new one."""
    return fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)


#: Pixels (px) around a legend's extent that are its own when its pixels are kept for
#: figures drawn after (:func:`figure_image`): antialiased glyphs reach past the extent.
_LEGEND_PAD = 4


def _legend_key(legend, box) -> tuple:
    """What a legend's pixels depend on: its place (px, from the figure's bottom left;
    an integer shift moves every pixel whole), its texts and their fonts, what its
    handles draw, and the figure's resolution."""
    def style(artist) -> tuple:
        return (type(artist).__name__,) + tuple(
            repr(getattr(artist, f"get_{p}")()) for p in
            ("color", "facecolor", "edgecolor", "linestyle", "linewidth", "alpha",
             "marker", "hatch", "antialiased")
            if hasattr(artist, f"get_{p}"))
    return (tuple(box.bounds), legend.figure.dpi,
            tuple((t.get_text(), hash(t.get_fontproperties()), repr(t.get_color()))
                  for t in legend.texts),
            tuple(style(h) for h in legend.legend_handles))


def figure_image(fig, legends: dict | None = None) -> np.ndarray:
    """The figure drawn (Agg, the canvas that laid it out), as an RGBA array (rows top
    to bottom): the same pixels as ``savefig`` gives, drawn once.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    legends : dict, optional
        The pixels of legends drawn before, by :func:`_legend_key` (filled here). A
        figure whose one legend was drawn before with the same texts and handles at the
        same place (the run's figures put it at their bottom edge, centred) gets those
        pixels instead of drawing it: its texts are the most costly part of a figure
        (FreeType draws each glyph). The legend is drawn last, as matplotlib draws it
        (its z-order is above the axes' and the titles'), and only over pixels that are
        the figure's background; else it is drawn. The same pixels either way (tested).

    Returns
    -------
    numpy.ndarray
        ``(height, width, 4)`` uint8, the canvas's own buffer (valid until it is drawn
        again).
    """
    canvas = _canvas(fig)
    legend = fig.legends[0] if legends is not None and len(fig.legends) == 1 else None
    if legend is None or not legend.get_visible() or any(
            a.get_zorder() > legend.get_zorder() for a in fig.get_children()
            if a is not legend and a.get_visible()):
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())
    renderer = canvas.get_renderer()
    box = legend.get_window_extent(renderer)
    legend.set_visible(False)
    try:
        canvas.draw()
    finally:
        legend.set_visible(True)
    image = np.asarray(canvas.buffer_rgba())
    height, width = image.shape[:2]
    x0, x1 = int(np.floor(box.x0)) - _LEGEND_PAD, int(np.ceil(box.x1)) + _LEGEND_PAD
    top = height - int(np.ceil(box.y1)) - _LEGEND_PAD
    bottom = height - int(np.floor(box.y0)) + _LEGEND_PAD
    if x0 < 0 or top < 0 or x1 > width or bottom > height:
        legend.draw(renderer)
        return image
    region = image[top:bottom, x0:x1]
    background = np.array(matplotlib.colors.to_rgba_array(fig.get_facecolor()) * 255,
                          dtype=np.uint8).reshape(4)
    if not np.all(region == background):   # something else is under it: drawn
        legend.draw(renderer)
        return image
    key = _legend_key(legend, box)
    kept = legends.get(key)
    if kept is not None:
        region[...] = kept
    else:
        legend.draw(renderer)
        legends[key] = region.copy()
    return image


def save_figure(fig, path: Path, colors: int | None = None,
                legends: dict | None = None) -> Path:
    """Save a figure as PNG through the one writer of result files
    (:func:`cam_cosim.safe_io.atomic_writer`: a new temporary file, renamed into place).

    The figure is drawn once (:func:`figure_image`; a constrained layout inside that
    draw; a run's figures are laid out before, by :func:`_fit`, with this canvas) and its
    pixels written as an opaque PNG at :data:`PNG_COMPRESS_LEVEL`: the same pixels as
    ``savefig``, which draws twice (once for the layout) and deflates at level 6; or,
    with ``colors``, in a palette of that many colours.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : Path
    colors : int, optional
        Write the pixels in a palette of at most this many colours (the nearest of
        PIL's fast octree, undithered): a figure of lines on white, with a few
        thousand colours (their antialiased edges), looks the same, and its PNG is
        deflated in half the CPU, at 40 % of the bytes (:data:`PNG_COLORS`). None: RGB,
        exact.
    legends : dict, optional
        Legends' pixels drawn before (:func:`figure_image`).

    Raises
    ------
    SimulationError
        If the file cannot be written (named).
    """
    return write_png(figure_image(fig, legends), path, fig.get_dpi(), colors)


def write_png(pixels: np.ndarray, path: Path, dpi: float, colors: int | None = None) -> Path:
    """Write a figure's pixels (:func:`figure_image`) as an opaque PNG at
    :data:`PNG_COMPRESS_LEVEL`, through :func:`cam_cosim.safe_io.atomic_writer`; in a
    palette of at most ``colors`` colours if given (:func:`save_figure`)."""
    image = Image.fromarray(pixels, "RGBA").convert("RGB")
    if colors is not None:
        image = image.quantize(colors, method=Image.Quantize.FASTOCTREE,
                               dither=Image.Dither.NONE)
    info = PngInfo()
    info.add_text("Software", f"matplotlib version{matplotlib.__version__}, "
                              "https://matplotlib.org/")
    with atomic_writer(path, "wb") as f:
        image.save(f, format="png", pnginfo=info, dpi=(dpi, dpi),
                   compress_level=PNG_COMPRESS_LEVEL)
    return Path(path)
