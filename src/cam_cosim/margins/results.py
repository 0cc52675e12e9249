"""What ``cam-cosim margins`` writes: ``margins.json``, the terminal table, the figures.

``margins.json``::

    {"scenario": ..., "fmus": ..., "multisine": {...},
     "variants": {VARIANT: {"label": ..., JOINT: {POINT: {
         "gain_margin_db", "gain_margin_hz", "phase_margin_deg", "phase_margin_hz",
         "delay_margin_s", "delay_margin_hz", "ms", "ms_hz",
         "linearity_max_db", "linearity_max_deg", "linear", "peak_torque", "wall_s",
         "cpu_s",
         "frequencies_hz": [...], "loop_re": [...], "loop_im": [...],
         "linearity_db": [...], "linearity_deg": [...]}}}}}

An infinite margin (no crossover on the grid) is ``null``. ``linear``: the loop at half the
amplitude is within :data:`LINEAR_DB` and :data:`LINEAR_DEG` of it at every tone (else the
margins describe the loop at this amplitude only: a nonlinear controller's loop gain
depends on it). Frequencies in Hz, the delay
margin in s, the torque in N.m.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..output import report
from ..output.plots import save_figure
from ..safe_io import write_file
from ..output.margins_report import margins_page
from .measure import LoopMeasurement

__all__ = ["margins_document", "margins_table", "write_margins", "margin_plots",
           "LINEAR_DB", "LINEAR_DEG"]

#: The linearity check's tolerances (dB, degrees).
LINEAR_DB, LINEAR_DEG = 0.5, 3.0


def _entry(m: LoopMeasurement) -> dict:
    out = m.margins.as_dict()
    out.update(
        linearity_max_db=float(np.max(m.deviation_db)),
        linearity_max_deg=float(np.max(m.deviation_deg)),
        linear=bool(np.max(m.deviation_db) <= LINEAR_DB
                    and np.max(m.deviation_deg) <= LINEAR_DEG),
        peak_torque=m.peak_input, wall_s=m.wall_s, cpu_s=m.cpu_s,
        frequencies_hz=[float(f) for f in m.frequencies_hz],
        loop_re=[float(v) for v in m.loop.real], loop_im=[float(v) for v in m.loop.imag],
        linearity_db=[float(v) for v in m.deviation_db],
        linearity_deg=[float(v) for v in m.deviation_deg])
    return out


def margins_document(scenario: str, fmus: str, spec, measured: dict, labels: dict) -> dict:
    """The contents of ``margins.json`` (``measured``: variant -> joint -> point ->
    :class:`~cam_cosim.margins.measure.LoopMeasurement`)."""
    return {
        "scenario": scenario, "fmus": fmus,
        "multisine": {"amplitude": spec.amplitude, "f_min_hz": spec.f_min,
                      "f_max_hz": spec.f_max, "frequencies": spec.frequencies,
                      "transient_periods": spec.transient_periods, "periods": spec.periods},
        "variants": {v: dict({"label": labels.get(v, v)},
                             **{j: {p: _entry(m) for p, m in pts.items()}
                                for j, pts in joints.items()})
                     for v, joints in measured.items()},
    }


def _fmt(v, spec="{:.2f}"):
    return "inf" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        spec.format(v)


def margins_table(document: dict) -> str:
    """The terminal table: one row per variant, joint and point, as wide as its names need
    (100 columns for the shipped scenarios); ``*`` marks a loop that is not linear."""
    entries = [(v, j, p, e) for v, joints in document["variants"].items()
               for j, pts in joints.items() if j != "label" for p, e in pts.items()]
    wv, wj, wp = (max([len(h)] + [len(row[k]) for row in entries])
                  for k, h in enumerate(("variant", "joint", "point")))
    head = (f"{'variant':<{wv}} {'joint':<{wj}} {'point':<{wp}} {'GM dB':>7} {'@Hz':>6} "
            f"{'PM deg':>7} {'@Hz':>6} {'DM ms':>6} {'Ms':>6} {'@Hz':>6} {'lin dB':>6} "
            f"{'lin deg':>7}")
    rows = [head, "-" * len(head)]
    for v, j, p, e in entries:
        dm = None if e["delay_margin_s"] is None else 1e3 * e["delay_margin_s"]
        rows.append(
            f"{v:<{wv}} {j:<{wj}} {p:<{wp}} {_fmt(e['gain_margin_db']):>7} "
            f"{_fmt(e['gain_margin_hz'], '{:.1f}'):>6} "
            f"{_fmt(e['phase_margin_deg'], '{:.1f}'):>7} "
            f"{_fmt(e['phase_margin_hz'], '{:.1f}'):>6} {_fmt(dm):>6} "
            f"{_fmt(e['ms']):>6} {_fmt(e['ms_hz'], '{:.1f}'):>6} "
            f"{e['linearity_max_db']:>6.3f} {e['linearity_max_deg']:>7.2f}"
            + ("" if e["linear"] else " *"))
    rows.append(f"(lin: the largest change of L at half the amplitude; * not linear: beyond "
                f"{LINEAR_DB:g} dB or {LINEAR_DEG:g} deg\n at a tone; DM: delay margin)")
    return "\n".join(rows)


def write_margins(out: Path, document: dict, plots: bool = True,
                  page: bool = True) -> list[Path]:
    """Write ``margins.json``, (``plots``) the Bode and Nyquist figures and (``page``) a
    ``report.html`` of them into ``out``."""
    out = Path(out)
    path = write_file(out / "margins.json",
                      json.dumps(document, indent=1, allow_nan=False) + "\n")
    written = [path]
    if plots:
        written += margin_plots(out, document)
    if page:
        written.append(write_file(out / "report.html",
                                  margins_page(document, out, html=report._html,
                                               embed=report._png_data)))
    return written


def margin_plots(out: Path, document: dict) -> list[Path]:
    """Per joint, ``margins_bode_<joint>.png`` and ``margins_nyquist_<joint>.png``: every
    variant and point."""
    joints: dict[str, list] = {}
    for v, entry in document["variants"].items():
        for j, pts in entry.items():
            if j == "label":
                continue
            for p, e in pts.items():
                joints.setdefault(j, []).append((f"{v} {p}", e))
    written = []
    for j, curves in joints.items():
        fig = Figure(figsize=(8, 6))
        ax_m, ax_p = fig.subplots(2, 1, sharex=True)
        fig2 = Figure(figsize=(6, 6))
        ax_n = fig2.subplots()
        for label, e in curves:
            f = np.array(e["frequencies_hz"])
            loop = np.array(e["loop_re"]) + 1j * np.array(e["loop_im"])
            ax_m.semilogx(f, 20 * np.log10(np.abs(loop)), label=label)
            # wrapped into (-360, 0]: the -180 line is where the gain margin is read
            ax_p.semilogx(f, np.degrees(np.angle(loop)) - 360.0 * (np.angle(loop) > 0),
                          label=label)
            ax_n.plot(loop.real, loop.imag, ".-", ms=2, label=label)
        ax_m.axhline(0.0, color="k", lw=0.5)
        ax_p.axhline(-180.0, color="k", lw=0.5)
        ax_m.set_ylabel("|L| [dB]")
        ax_p.set_ylabel("arg L [deg]")
        ax_p.set_ylim(-360, 0)
        ax_p.set_yticks(range(-360, 1, 90))
        ax_p.set_xlabel("frequency [Hz]")
        ax_m.set_title(f"Loop of {j}, broken at the motor torque (measured)")
        ax_m.legend(fontsize=7)
        ax_n.plot([-1.0], [0.0], "k+", ms=12)
        circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
        ax_n.plot(circle.real, circle.imag, "k:", lw=0.5)
        ax_n.set_xlim(-3, 1.5)
        ax_n.set_ylim(-3, 1.5)
        ax_n.set_aspect("equal")
        ax_n.set_xlabel("Re L")
        ax_n.set_ylabel("Im L")
        ax_n.set_title(f"Nyquist, {j}")
        ax_n.legend(fontsize=7)
        for figure, name in ((fig, f"margins_bode_{j}.png"), (fig2, f"margins_nyquist_{j}.png")):
            figure.set_dpi(110)
            figure.tight_layout()
            written.append(save_figure(figure, out / name))
    return written
