"""The stability margins in ``report.html``: one HTML fragment from ``margins.json``
(:mod:`cam_cosim.margins.results`).

:func:`margins_section` is the section a run's report (``cam-cosim run --margins``) and the
page of a ``cam-cosim margins`` folder (:func:`margins_page`) both show. The report's own
helpers are passed in (``escape``: :func:`cam_cosim.output.report._e`; ``embed``: its
``_png_data``), so the report imports this module and not the other way round.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

__all__ = ["margins_section", "margins_page"]



def margins_section(document: dict, out_dir: Path, folder: str = "", *,
                    escape: Callable[[object], str],
                    embed: Callable[[Path, str], tuple[str | None, str]]) -> str:
    """The section's body: a table of every variant's, joint's and point's margins, then
    the Bode and Nyquist figures of ``out_dir / folder`` embedded.

    Parameters
    ----------
    document : dict
        ``margins.json``.
    out_dir : Path
        The report's folder.
    folder : str
        Where the figures are below it (``"margins"`` in a run's folder, ``""`` in a margins
        folder).
    escape : callable
        Text to HTML.
    embed : callable
        ``embed(out_dir, rel) -> (base64 PNG or None, why not)``.
    """
    _e = escape

    def _num(v, fmt="{:.2f}") -> str:
        return ("&infin;" if v is None or (isinstance(v, float) and not math.isfinite(v))
                else _e(fmt.format(v)))
    rows = []
    for variant, joints in document.get("variants", {}).items():
        label = joints.get("label", variant) if isinstance(joints, dict) else variant
        for joint, points in (joints.items() if isinstance(joints, dict) else ()):
            if joint == "label" or not isinstance(points, dict):
                continue
            for point, e in points.items():
                if not isinstance(e, dict):
                    continue
                dm = e.get("delay_margin_s")
                dm = 1e3 * dm if isinstance(dm, (int, float)) else None
                lin_db, lin_deg = e.get("linearity_max_db"), e.get("linearity_max_deg")
                linear = e.get("linear") is True
                cells = (
                    _e(label), _e(joint), _e(point),
                    f"{_num(e.get('gain_margin_db'))} @ {_num(e.get('gain_margin_hz'), '{:.1f}')}",
                    f"{_num(e.get('phase_margin_deg'), '{:.1f}')} @ "
                    f"{_num(e.get('phase_margin_hz'), '{:.1f}')}",
                    _num(dm), f"{_num(e.get('ms'))} @ {_num(e.get('ms_hz'), '{:.1f}')}",
                    f"{_num(lin_db, '{:.3f}')} dB, {_num(lin_deg, '{:.2f}')}&deg;"
                    + ("" if linear else " <strong>not linear</strong>"))
                rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    head = "".join(f"<th>{h}</th>" for h in (
        "variant", "joint", "point", "gain margin [dB] @ Hz", "phase margin [&deg;] @ Hz",
        "delay margin [ms]", "M<sub>s</sub> @ Hz", "linearity (largest deviation)"))
    figures = []
    base = Path(out_dir) / folder if folder else Path(out_dir)
    for path in sorted(base.glob("margins_*.png")):
        rel = f"{folder}/{path.name}" if folder else path.name
        data, why = embed(Path(out_dir), rel)
        img = (f'<img src="data:image/png;base64,{data}" alt="{_e(path.name)}">' if data
               else f"<p>{_e(rel)}: {_e(why)}</p>")
        figures.append(f"<figure>{img}<figcaption>{_e(path.name)}</figcaption></figure>")
    sig = document.get("multisine", {})
    return ("<p class=\"meta\">Each joint's loop broken at its motor torque, the other loop "
            "closed: a multisine of peak "
            f"{_num(sig.get('amplitude'), '{:g}')} N m from {_num(sig.get('f_min_hz'), '{:g}')} "
            f"to {_num(sig.get('f_max_hz'), '{:g}')} Hz ({_num(sig.get('frequencies'), '{}')} "
            "tones) through the FMUs, L = -U/V. The linearity check: the loop at half the "
            "amplitude, within 0.5 dB and 3&deg; at every tone, or marked not linear.</p>"
            f"<div class=\"box\"><table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}"
            f"</tbody></table></div>{''.join(figures)}")


def margins_page(document: dict, out_dir: Path, *, escape, embed) -> str:
    """``report.html`` of a ``cam-cosim margins`` folder (``escape``, ``embed`` as for
    :func:`margins_section`)."""
    _e = escape
    title = f"{document.get('scenario', '')}: stability margins"
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{_e(title)}</title>\n</head>\n<body>\n<main>\n<h1>{_e(title)}</h1>\n"
            f"<h2>Stability margins</h2>\n"
            f"{margins_section(document, out_dir, escape=escape, embed=embed)}\n"
            "</main>\n</body>\n</html>\n")
