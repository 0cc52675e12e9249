"""The stability margins in ``report.html``: one HTML fragment from ``margins.json``
(:mod:`cam_cosim.margins.results`).

:func:`margins_section` is the section a run's report (``cam-cosim run --margins``) and the
page of a ``cam-cosim margins`` folder (:func:`margins_page`) both show. The report's own
helpers are passed in (``html``: :func:`cam_cosim.output.report._html`, the one way a
value reaches the page's markup, escaped; ``embed``: its ``_png_data``), so the report
imports this module and not the other way round.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

from markupsafe import Markup

__all__ = ["margins_section", "margins_page"]


def margins_section(document: dict, out_dir: Path, folder: str = "", *,
                    html: Callable[..., str],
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
    html : callable
        ``html(template, *values)``: the template with every value escaped (a
        :class:`markupsafe.Markup` value, markup of ours, kept as it is).
    embed : callable
        ``embed(out_dir, rel) -> (base64 PNG or None, why not)``.
    """
    def frag(template: str, *values) -> Markup:
        """Markup of ours, to be nested in another template as it is."""
        return Markup(html(template, *values))

    def num(v, fmt="{:.2f}") -> Markup:
        return (Markup("&infin;") if v is None or (isinstance(v, float) and not math.isfinite(v))
                else frag("{}", fmt.format(v)))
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
                    label, joint, point,
                    frag("{} @ {}", num(e.get("gain_margin_db")),
                         num(e.get("gain_margin_hz"), "{:.1f}")),
                    frag("{} @ {}", num(e.get("phase_margin_deg"), "{:.1f}"),
                         num(e.get("phase_margin_hz"), "{:.1f}")),
                    num(dm), frag("{} @ {}", num(e.get("ms")), num(e.get("ms_hz"), "{:.1f}")),
                    frag("{} dB, {}&deg;{}", num(lin_db, "{:.3f}"), num(lin_deg, "{:.2f}"),
                         Markup("" if linear else " <strong>not linear</strong>")))
                rows.append(html("<tr>" + "<td>{}</td>" * len(cells) + "</tr>", *cells))
    head = "".join(f"<th>{h}</th>" for h in (
        "variant", "joint", "point", "gain margin [dB] @ Hz", "phase margin [&deg;] @ Hz",
        "delay margin [ms]", "M<sub>s</sub> @ Hz", "linearity (largest deviation)"))
    figures = []
    base = Path(out_dir) / folder if folder else Path(out_dir)
    for path in sorted(base.glob("margins_*.png")):
        rel = f"{folder}/{path.name}" if folder else path.name
        data, why = embed(Path(out_dir), rel)
        img = (frag('<img src="data:image/png;base64,{}" alt="{}">', data, path.name) if data
               else frag("<p>{}: {}</p>", rel, why))
        figures.append(html("<figure>{}<figcaption>{}</figcaption></figure>", img, path.name))
    sig = document.get("multisine", {})
    return html("<p class=\"meta\">Each joint's loop broken at its motor torque, the other loop "
                "closed: a multisine of peak {} N m from {} to {} Hz ({} tones) through the "
                "FMUs, L = -U/V. The linearity check: the loop at half the amplitude, within "
                "0.5 dB and 3&deg; at every tone, or marked not linear.</p>"
                "<div class=\"box\"><table><thead><tr>{}</tr></thead><tbody>{}</tbody></table>"
                "</div>{}", num(sig.get("amplitude"), "{:g}"), num(sig.get("f_min_hz"), "{:g}"),
                num(sig.get("f_max_hz"), "{:g}"), num(sig.get("frequencies"), "{}"),
                Markup(head), Markup("".join(rows)), Markup("".join(figures)))


def margins_page(document: dict, out_dir: Path, *, html, embed) -> str:
    """``report.html`` of a ``cam-cosim margins`` folder (``html``, ``embed`` as for
    :func:`margins_section`)."""
    title = f"{document.get('scenario', '')}: stability margins"
    return html("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                "<title>{title}</title>\n</head>\n<body>\n<main>\n<h1>{title}</h1>\n"
                "<h2>Stability margins</h2>\n{section}\n</main>\n</body>\n</html>\n",
                title=title, section=Markup(margins_section(document, out_dir, html=html,
                                                            embed=embed)))
