"""PNG plots of co-simulation results, in the manner of the paper's Figs. 7-12.

For every error signal of ``[metrics]`` (one per joint) the figures are: the measured angle
of every variant overlaid on the reference, the tracking error ``e = reference - measured``
over the whole run and within the metrics window; and for every torque signal, the control
torque of every variant. Angles and errors are drawn in the metrics' unit (``rad`` or
``deg``); torques in N·m; time in s. A variant's legend label is what the caller gives
(a failed run's label says so). Only reading: nothing here changes results.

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

from .system import Metrics

__all__ = ["plot_results", "result_figures", "new_figure"]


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


def _column(data: np.ndarray, name: str) -> np.ndarray | None:
    return data[name] if name in (data.dtype.names or ()) else None


def _finish(fig, ax, title: str, ylabel: str) -> Figure:
    ax.set_title(title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def result_figures(results: Mapping[str, np.ndarray], metrics: Metrics,
                   labels: Mapping[str, str] | None = None) -> list[tuple[str, Figure]]:
    """The figures of a run, by file name.

    Parameters
    ----------
    results : mapping
        Variant name -> recorded structured array (``time`` first, in s).
    metrics : Metrics
        Which reference/measured pairs and which torque signals to draw.
    labels : mapping, optional
        Variant name -> legend label.

    Returns
    -------
    list of (str, Figure)
        ``(file name, figure)``: ``<error>_angle.png``, ``<error>_error.png``,
        ``<error>_error_window.png`` (with a window), ``torque_<signal>.png``.
    """
    labels = dict(labels or {})
    scale, unit = metrics.unit_scale, metrics.unit_label
    out: list[tuple[str, Figure]] = []

    def pairs(sig):
        for variant, data in results.items():
            ref, meas = _column(data, sig.reference), _column(data, sig.measured)
            if ref is not None and meas is not None:
                yield labels.get(variant, variant), data["time"], ref, meas

    for sig in metrics.errors:
        fig, ax = new_figure()
        ref_drawn = False
        for label, t, ref, meas in pairs(sig):
            if not ref_drawn:
                ax.plot(t, ref * scale, "k--", lw=1.2, label="reference")
                ref_drawn = True
            ax.plot(t, meas * scale, lw=1.2, label=label)
        out.append((f"{sig.name}_angle.png",
                    _finish(fig, ax, f"{sig.name}: angle", f"angle ({unit})")))

        fig, ax = new_figure()
        for label, t, ref, meas in pairs(sig):
            ax.plot(t, (ref - meas) * scale, lw=1.2, label=label)
        if metrics.window is not None:
            for edge in metrics.window:
                ax.axvline(edge, color="0.6", lw=0.8, ls=":")
        out.append((f"{sig.name}_error.png",
                    _finish(fig, ax, f"{sig.name}: tracking error", f"error ({unit})")))

        if metrics.window is not None:
            # The metrics window on its own: the start transient would hide its scale.
            fig, ax = new_figure()
            lo, hi = metrics.window
            for label, t, ref, meas in pairs(sig):
                inside = (t >= lo) & (t <= hi)
                ax.plot(t[inside], (ref - meas)[inside] * scale, lw=1.2, label=label)
            out.append((f"{sig.name}_error_window.png",
                        _finish(fig, ax, f"{sig.name}: tracking error in the metrics window",
                                f"error ({unit})")))

    for torque in metrics.torques:
        fig, ax = new_figure()
        for variant, data in results.items():
            col = _column(data, torque)
            if col is not None:
                ax.plot(data["time"], col, lw=1.0, label=labels.get(variant, variant))
        # A variable name may hold any character; the file name keeps the safe ones.
        safe = re.sub(r"[^A-Za-z0-9_-]", "_", torque)
        out.append((f"torque_{safe}.png",
                    _finish(fig, ax, f"control torque {torque}", "torque (N·m)")))
    return out


def plot_results(results: Mapping[str, np.ndarray], metrics: Metrics, out_dir: Path,
                 labels: Mapping[str, str] | None = None) -> list[Path]:
    """Write the figures of :func:`result_figures` as PNG files into ``out_dir``.

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in result_figures(results, metrics, labels):
        fig.savefig(out_dir / name)
        written.append(out_dir / name)
    return written
