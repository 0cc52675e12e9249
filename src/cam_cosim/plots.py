"""PNG plots of co-simulation results, in the manner of the paper's Figs. 7-12.

For every error signal of ``[metrics]`` (one per joint) the figures are: the measured angle
of every variant overlaid on the reference, the tracking error ``e = reference - measured``
over the whole run and within the metrics window; and for every torque signal, the control
torque of every variant. Angles and errors are drawn in the metrics' unit (``rad`` or ``deg``); torques in
N·m. Only reading: nothing here changes results.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from .system import Metrics

__all__ = ["plot_results", "new_figure"]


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


def plot_results(results: Mapping[str, np.ndarray], metrics: Metrics, out_dir: Path,
                 labels: Mapping[str, str] | None = None) -> list[Path]:
    """Write angle, error and torque plots for all variants.

    Parameters
    ----------
    results : mapping
        Variant name -> recorded structured array (``time`` first, in s).
    metrics : Metrics
        Which reference/measured pairs and which torque signals to draw.
    out_dir : Path
        Folder for the PNG files.
    labels : mapping, optional
        Variant name -> legend label.

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = dict(labels or {})
    scale, unit = metrics.unit_scale, metrics.unit_label
    written: list[Path] = []

    for sig in metrics.errors:
        fig, ax = new_figure()
        ref_drawn = False
        for variant, data in results.items():
            ref, meas = _column(data, sig.reference), _column(data, sig.measured)
            if ref is None or meas is None:
                continue
            t = data["time"]
            if not ref_drawn:
                ax.plot(t, ref * scale, "k--", lw=1.2, label="reference")
                ref_drawn = True
            ax.plot(t, meas * scale, lw=1.2, label=labels.get(variant, variant))
        _finish(fig, ax, f"{sig.name}: angle", f"angle ({unit})",
                out_dir / f"{sig.name}_angle.png", written)

        fig, ax = new_figure()
        for variant, data in results.items():
            ref, meas = _column(data, sig.reference), _column(data, sig.measured)
            if ref is None or meas is None:
                continue
            ax.plot(data["time"], (ref - meas) * scale, lw=1.2, label=labels.get(variant, variant))
        if metrics.window is not None:
            for edge in metrics.window:
                ax.axvline(edge, color="0.6", lw=0.8, ls=":")
        _finish(fig, ax, f"{sig.name}: tracking error", f"error ({unit})",
                out_dir / f"{sig.name}_error.png", written)

        if metrics.window is not None:
            # The metrics window on its own: the start transient would hide its scale.
            fig, ax = new_figure()
            lo, hi = metrics.window
            for variant, data in results.items():
                ref, meas = _column(data, sig.reference), _column(data, sig.measured)
                if ref is None or meas is None:
                    continue
                t = data["time"]
                inside = (t >= lo) & (t <= hi)
                ax.plot(t[inside], (ref - meas)[inside] * scale, lw=1.2,
                        label=labels.get(variant, variant))
            _finish(fig, ax, f"{sig.name}: tracking error in the metrics window",
                    f"error ({unit})", out_dir / f"{sig.name}_error_window.png", written)

    for torque in metrics.torques:
        fig, ax = new_figure()
        for variant, data in results.items():
            col = _column(data, torque)
            if col is not None:
                ax.plot(data["time"], col, lw=1.0, label=labels.get(variant, variant))
        # A variable name may hold any character; the file name keeps the safe ones.
        safe = re.sub(r"[^A-Za-z0-9_-]", "_", torque)
        _finish(fig, ax, f"control torque {torque}", "torque (N·m)",
                out_dir / f"torque_{safe}.png", written)
    return written


def _finish(fig, ax, title: str, ylabel: str, path: Path, written: list[Path]) -> None:
    ax.set_title(title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    written.append(path)
