"""The stability margins' section of ``report.html``: one HTML fragment from
``margins.json`` (:mod:`cam_cosim.margins.results`), escaped by the report's own helper."""

from __future__ import annotations

import math

from .report import _e

__all__ = ["margins_section"]


def _num(v, fmt="{:.2f}") -> str:
    return "&infin;" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
        else _e(fmt.format(v))


def margins_section(document: dict, figures: tuple[str, ...] = ()) -> str:
    """The section: a table of every variant's, joint's and point's margins, then the
    figures named (Bode and Nyquist PNGs beside the report)."""
    rows = []
    for variant, joints in document.get("variants", {}).items():
        label = joints.get("label", variant)
        for joint, points in joints.items():
            if joint == "label":
                continue
            for point, e in points.items():
                dm = None if e.get("delay_margin_s") is None else 1e3 * e["delay_margin_s"]
                rows.append(
                    "<tr>" + "".join(f"<td>{c}</td>" for c in (
                        _e(label), _e(joint), _e(point),
                        f"{_num(e.get('gain_margin_db'))} @ "
                        f"{_num(e.get('gain_margin_hz'), '{:.1f}')} Hz",
                        f"{_num(e.get('phase_margin_deg'), '{:.1f}')} @ "
                        f"{_num(e.get('phase_margin_hz'), '{:.1f}')} Hz",
                        _num(dm), f"{_num(e.get('ms'))} @ {_num(e.get('ms_hz'), '{:.1f}')} Hz",
                        f"{_num(e.get('linearity_max_db'), '{:.3f}')} dB, "
                        f"{_num(e.get('linearity_max_deg'), '{:.2f}')}&deg;")) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in (
        "variant", "joint", "point", "gain margin [dB]", "phase margin [&deg;]",
        "delay margin [ms]", "M<sub>s</sub>", "linearity (largest)"))
    figs = "".join(f'<figure><img src="{_e(f)}" alt="{_e(f)}"><figcaption>{_e(f)}'
                   f"</figcaption></figure>" for f in figures)
    return ("<section><h2>Stability margins</h2><p>Each joint's loop broken at its motor "
            "torque, the other closed, measured by a multisine through the FMUs.</p>"
            f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
            f"{figs}</section>")
