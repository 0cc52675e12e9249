"""PNG plots of co-simulation results, in the manner of the paper's Figs. 7-21.

For every error signal of ``[metrics]`` (one per joint) the figures are: the measured angle
of every variant overlaid on the reference, the tracking error ``e = reference - measured``
over the whole run and within its window; and for every torque signal, the control torque
of every variant. Angles and errors are drawn in the error's unit (``rad``, ``deg`` or
``m``); torques in N·m; time in s. ``[plots]`` adds groups of signals (one panel each, like
the paper's attitude and position responses, Figs. 14-15) and a 3D trajectory (Fig. 13). A
variant's legend label is what the caller gives (a failed run's label says so). Only
reading: nothing here changes results.

Figures are made with :class:`matplotlib.figure.Figure` directly, not pyplot: no GUI backend
is touched, so plotting works headless, in threads, and in a notebook without changing its
backend.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from .safe_io import atomic_writer, make_folder
from .system import ANGLE_UNITS, TRAJECTORY_FIGURE, UNITS, Metrics, PlotGroup, Plots

__all__ = ["plot_results", "save_figure", "result_figures", "new_figure", "cloud_model_figure",
           "variant_colors", "run_figure_names", "spread", "SPREAD_FOR_PANELS"]


def new_figure(width: float = 7.0, height: float = 3.6):
    """A figure and its axes, independent of pyplot (no GUI backend, safe in threads).

    Parameters
    ----------
    width, height : float
        Size in inches (110 dpi).

    Returns
    -------
    (matplotlib.figure.Figure, matplotlib.axes.Axes)
    """
    fig = Figure(figsize=(width, height), dpi=110)
    return fig, fig.add_subplot()


def cloud_model_figure(ex: float = 0.5, entropies=(0.1, 0.3), hyper=(0.03, 0.1),
                       drops: int = 500, seed: int = 0) -> Figure:
    """The paper's Fig. 2: clouds of the one-dimensional normal cloud generator.

    One panel per (entropy ``En``, hyper-entropy ``He``) pair, ``drops`` drops each, the
    certainty degree of each drop against its value (:func:`cam_cosim.optimize.normal_cloud`,
    the generator ISSA's leaders use). The defaults are the paper's: ``Ex = 0.5``, ``En``
    0.1 and 0.3, ``He`` 0.03 and 0.1, 500 drops.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .optimize import normal_cloud

    rng = np.random.default_rng(seed)
    fig = Figure(figsize=(8.0, 6.0))
    axes = fig.subplots(len(entropies), len(hyper), sharex=True, sharey=True)
    for i, en in enumerate(entropies):
        for j, he in enumerate(hyper):
            ax = np.atleast_2d(axes)[i, j]
            x, mu = normal_cloud(rng, np.full(drops, ex), en, he, membership=True)
            ax.scatter(x, mu, s=4, alpha=0.6)
            ax.set_title(f"Ex = {ex:g}, En = {en:g}, He = {he:g}", fontsize=9)
            ax.grid(True, alpha=0.3)
    for ax in np.atleast_2d(axes)[-1]:
        ax.set_xlabel("drop x")
    for ax in np.atleast_2d(axes)[:, 0]:
        ax.set_ylabel("certainty degree")
    fig.suptitle(f"Fig. 2: clouds of the normal cloud generator ({drops} drops each)")
    fig.tight_layout()
    return fig


def _column(data: np.ndarray, name: str) -> np.ndarray | None:
    return data[name] if name in (data.dtype.names or ()) else None


#: Traces whose sizes differ by more than this factor are drawn one panel per variant.
SPREAD_FOR_PANELS = 10.0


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
    from matplotlib import colormaps

    names = list(names)
    cmap = colormaps["tab10" if len(names) <= 10 else "tab20"]
    return {n: cmap(i % cmap.N) for i, n in enumerate(names)}


def _legend_outside(ax) -> None:
    """The legend to the right of the axes, never over the data."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  borderaxespad=0.0, frameon=False)


def _finish(fig, ax, title: str, ylabel: str) -> Figure:
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    fig.tight_layout()
    return fig


def _shade(ax, window, label: bool = True) -> None:
    if window is not None:
        ax.axvspan(window[0], window[1], color="0.85", alpha=0.45, lw=0, zorder=0,
                   label="metrics window" if label else "_nolegend_")


def _size(y: np.ndarray) -> float:
    """The size of a trace: its largest finite magnitude (0 for none)."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    return float(np.max(np.abs(y))) if len(y) else 0.0


def spread(traces) -> float:
    """How many times larger the largest trace is than the smallest (sizes by
    :func:`_size`; traces that are all zero are left out). 1.0 for fewer than two."""
    sizes = [s for s in (_size(y) for _, _, y, _ in traces) if s > 0.0]
    return max(sizes) / min(sizes) if len(sizes) > 1 else 1.0


def _traces_figure(traces, title: str, ylabel: str, window=None, lw: float = 1.2) -> Figure:
    """Variants' traces of one quantity: overlaid, or one panel each on a shared time axis
    when their sizes differ by more than :data:`SPREAD_FOR_PANELS` (so that the smallest
    is still seen). ``traces`` are ``(label, t, y, colour)``."""
    if len(traces) > 1 and spread(traces) > SPREAD_FOR_PANELS:
        n = len(traces)
        fig = Figure(figsize=(8.2, 0.9 + 1.45 * n), dpi=110)
        axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
        for i, (ax, (label, t, y, color)) in enumerate(zip(axes, traces)):
            ax.plot(t, y, lw=lw, color=color, label=label)
            _shade(ax, window, label=i == 0)   # said once, in the first legend
            ax.grid(True, alpha=0.3)
            ax.tick_params(labelsize=8)
            ax.set_ylabel(ylabel, fontsize=8)
            _legend_outside(ax)
        axes[0].set_title(title + " (one panel per variant: their sizes differ more than "
                          f"{SPREAD_FOR_PANELS:g}x)", fontsize=9)
        axes[-1].set_xlabel("time (s)")
        fig.tight_layout()
        return fig
    fig, ax = new_figure(8.2, 3.6)
    # Overlaid, the larger traces go behind the smaller ones (the legend keeps the order).
    order = np.argsort([-_size(y) for _, _, y, _ in traces], kind="stable")
    depth = {int(i): 2.0 + k * 0.01 for k, i in enumerate(order)}
    for i, (label, t, y, color) in enumerate(traces):
        ax.plot(t, y, lw=lw, color=color, label=label, zorder=depth[i])
    _shade(ax, window)
    return _finish(fig, ax, title, ylabel)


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


def result_figures(results: Mapping[str, np.ndarray], metrics: Metrics,
                   labels: Mapping[str, str] | None = None,
                   plots: Plots | None = None,
                   captions: Mapping[str, str] | None = None,
                   colors: Mapping[str, object] | None = None) -> list[tuple[str, Figure]]:
    """The figures of a run, by file name.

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

    Returns
    -------
    list of (str, Figure)
        ``(file name, figure)``: ``<error>_angle.png`` (``<error>_value.png`` for an error
        that is not an angle), ``<error>_error.png``, ``<error>_error_window.png`` (with a
        window), ``torque_<signal>.png``; then ``<group>.png`` per ``[plots]`` group and
        ``trajectory_3d.png``. Errors and torques whose sizes differ by more than
        :data:`SPREAD_FOR_PANELS` times are drawn one panel per variant; the metrics
        window is shaded; legends are outside the axes.
    """
    labels = dict(labels or {})
    captions = dict(captions or {})
    colors = dict(colors) if colors is not None else variant_colors(results)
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
        fig, ax = new_figure(8.2, 3.6)
        ref_drawn = False
        for label, t, ref, meas, color in pairs(sig):
            if not ref_drawn:
                ax.plot(t, ref * scale, "k--", lw=1.2, label="reference")
                ref_drawn = True
            ax.plot(t, meas * scale, lw=1.2, label=label, color=color)
        _shade(ax, window)
        out.append((name, _finish(fig, ax, title(name, f"{sig.name}: {what}"),
                                  f"{what} ({unit})")))

        name = f"{sig.name}_error.png"
        traces = [(label, t, (ref - meas) * scale, color)
                  for label, t, ref, meas, color in pairs(sig)]
        out.append((name, _traces_figure(traces, title(name, f"{sig.name}: tracking error"),
                                         f"error ({unit})", window)))

        if window is not None:
            # The metrics window on its own: the start transient would hide its scale.
            lo, hi = window
            inside = []
            for label, t, ref, meas, color in pairs(sig):
                keep = (t >= lo) & (t <= hi)
                inside.append((label, t[keep], (ref - meas)[keep] * scale, color))
            name = f"{sig.name}_error_window.png"
            out.append((name, _traces_figure(
                inside, title(name, f"{sig.name}: tracking error in the metrics window"),
                f"error ({unit})")))

    for torque in metrics.torques:
        traces = [(labels.get(v, v), data["time"], col, colors.get(v))
                  for v, data in results.items()
                  if (col := _column(data, torque)) is not None]
        name = f"torque_{_safe(torque)}.png"
        out.append((name, _traces_figure(traces, title(name, f"control torque {torque}"),
                                         "torque (N·m)", metrics.window, lw=1.0)))
    if plots is not None:
        for group in plots.groups:
            name = f"{group.name}.png"
            out.append((name, _group_figure(results, group, labels, colors,
                                            title(name, group.name))))
        if plots.trajectory:
            out.append((TRAJECTORY_FIGURE, _trajectory_figure(
                results, plots, labels, colors, title(TRAJECTORY_FIGURE, "3D trajectory"))))
    return out


def _group_figure(results, group: PlotGroup, labels, colors, title: str) -> Figure:
    """One panel per signal, the variants overlaid on the reference (dashed)."""
    n = len(group.signals)
    fig = Figure(figsize=(8.2, 1.2 + 1.9 * n), dpi=110)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    scale = UNITS[group.unit] if group.unit is not None else 1.0
    unit = f" ({group.unit})" if group.unit is not None else ""
    for i, (ax, signal) in enumerate(zip(axes, group.signals)):
        ref_drawn = False
        for variant, data in results.items():
            col = _column(data, signal)
            if col is None:
                continue
            ref = _column(data, group.references[i]) if group.references else None
            if ref is not None and not ref_drawn:
                ax.plot(data["time"], ref * scale, "k--", lw=1.1,
                        label=f"reference ({group.references[i]})")
                ref_drawn = True
            ax.plot(data["time"], col * scale, lw=1.1, label=labels.get(variant, variant),
                    color=colors.get(variant))
        ax.set_ylabel(f"{signal}{unit}", fontsize=8)
        ax.grid(True, alpha=0.3)
    _legend_outside(axes[0])
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def _trajectory_figure(results, plots: Plots, labels, colors, title: str) -> Figure:
    """The 3D path (m) of every variant, with its reference (dashed)."""
    fig = Figure(figsize=(7.6, 5.5), dpi=110)
    ax = fig.add_subplot(projection="3d")
    ref_drawn = False
    spans = []
    for variant, data in results.items():
        path = [_column(data, s) for s in plots.trajectory]
        if any(c is None for c in path):
            continue
        ref = [_column(data, s) for s in plots.trajectory_reference]
        if ref and all(c is not None for c in ref) and not ref_drawn:
            ax.plot(*ref, "k--", lw=1.1, label="reference")
            ref_drawn = True
        ax.plot(*path, lw=1.2, label=labels.get(variant, variant), color=colors.get(variant))
        spans.append([(float(np.nanmin(c)), float(np.nanmax(c))) for c in path])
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
    ax.set_title(title, fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.05, 1.0), frameon=False)
    fig.tight_layout()
    return fig


def plot_results(results: Mapping[str, np.ndarray], metrics: Metrics, out_dir: Path,
                 labels: Mapping[str, str] | None = None,
                 plots: Plots | None = None,
                 captions: Mapping[str, str] | None = None) -> list[Path]:
    """Write the figures of :func:`result_figures` as PNG files into ``out_dir`` (cropped
    to what is drawn, the legends outside the axes included).

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = make_folder(out_dir)
    written = []
    for name, fig in result_figures(results, metrics, labels, plots, captions):
        save_figure(fig, out_dir / name)
        written.append(out_dir / name)
    return written


def save_figure(fig, path: Path) -> Path:
    """Save a figure as PNG through the one writer of result files
    (:func:`cam_cosim.safe_io.atomic_writer`), cropped to what is drawn.

    Raises
    ------
    SimulationError
        If the file cannot be written (named).
    """
    with atomic_writer(path, "wb") as f:
        fig.savefig(f, format="png", bbox_inches="tight")
    return Path(path)
