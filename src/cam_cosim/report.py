"""``report.html``: one self-contained page a person opens to read a results folder.

Every results folder of ``run``, ``sweep`` and ``tune`` gets one, and ``cam-cosim report
DIR`` rebuilds it from the folder's files alone (nothing is run again). The page is plain
HTML and CSS: no JavaScript, no file beside it needed -- figures are embedded as base64
PNG, so that it can be mailed or attached to a lab notebook. A click on a figure shows it
at full size (a CSS-only toggle); the folder's files are linked relatively.

A run's page (:func:`run_report`) holds:

* a header: the scenario, its description (the scenario file's opening comment), the
  profile (plant, references, disturbance, control step: every instance of the base system
  with its FMU, step and parameters), and each variant's FMUs and gains (the slots its
  ``[compare]`` table fills), from the resolved scenario of the folder;
* the paper's values beside ours (``[paper]``, :mod:`cam_cosim.paper`), with the source
  of each and our value over the paper's;
* the metrics, per signal, exactly as ``metrics.json`` holds them (each cell carries the
  full-precision value in ``data-value``);
* failed or interrupted variants, with their error;
* the figures, those the paper has first in its order and with its captions;
* the files of the folder.

A sweep's page (:func:`sweep_report`) and a tuning's (:func:`tune_report`) show their
``summary.md`` / ``report.md`` as HTML tables, their figures (heat maps, box plots,
convergence) and their files; a tuning's also sets the best objective of each algorithm
beside the paper's.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import os
import re
import tomllib
import urllib.parse
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from .errors import Problem, UsageError
from .metrics import ERROR_METRICS, TORQUE_METRICS
from .paper import Paper, PaperValue
from .safe_io import folder_file, read_capped, write_file
from .system import UNITS, System
from .text import clip

__all__ = ["REPORT_FILE", "write_report", "run_report", "sweep_report", "tune_report",
           "folder_kind", "paper_ratio"]

#: The report's file name in a results folder.
REPORT_FILE = "report.html"
#: The resolved scenario of a results folder (run, sweep, tune), which the report reads.
RESOLVED_FILE = "scenario.resolved.toml"

# Files larger than this are linked, not embedded (a PNG of ours is ~50-150 kB).
_EMBED_LIMIT = 8 << 20
# Only the first this many entries of a folder are listed.
_MAX_FILES = 2000

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
       color: #1d232a; background: #fafbfc; line-height: 1.45; }
main { max-width: 1180px; margin: 0 auto; padding: 1.2em 1.6em 3em; }
h1 { font-size: 1.55em; margin: 0.2em 0 0.1em; }
h2 { font-size: 1.2em; margin-top: 1.8em; border-bottom: 1px solid #d5dbe1;
     padding-bottom: 0.2em; }
h3 { font-size: 1.02em; margin: 1.2em 0 0.4em; }
.meta { color: #56616c; font-size: 0.9em; }
pre.description { background: #f0f3f6; padding: 0.8em 1em; border-radius: 4px;
                  white-space: pre-wrap; font-size: 0.86em; }
table { border-collapse: collapse; margin: 0.4em 0 1em; font-size: 0.86em; }
th, td { border: 1px solid #d5dbe1; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #eef1f4; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td .paper { display: block; color: #6b4c9a; font-size: 0.9em; }
.ok { color: #1a7f37; } .failed { color: #b42318; font-weight: 600; }
.error { background: #fdecea; border-left: 4px solid #b42318; padding: 0.5em 0.8em;
         margin: 0.4em 0; white-space: pre-wrap; font-family: ui-monospace, monospace;
         font-size: 0.82em; }
.params { font-family: ui-monospace, monospace; font-size: 0.92em; }
.figures { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; width: 350px; background: #fff; border: 1px solid #d5dbe1;
         border-radius: 4px; padding: 0.5em; }
figure img { width: 100%; cursor: zoom-in; }
figcaption { font-size: 0.85em; margin-top: 0.3em; }
figcaption a { color: #56616c; font-size: 0.9em; }
input.zoom { display: none; }
input.zoom:checked + label img { position: fixed; top: 2vh; left: 2vw; width: 96vw;
    height: 96vh; object-fit: contain; background: rgba(255,255,255,0.97); z-index: 10;
    cursor: zoom-out; box-shadow: 0 0 0 100vmax rgba(0,0,0,0.35); }
ul.files { columns: 2; font-size: 0.86em; }
"""


# --------------------------------------------------------------------------- helpers


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _num(value) -> str:
    """A metric as shown: four significant digits; nan as '-'."""
    if value is None:
        return "-"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return _e(value)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "not settled" if x > 0 else "-inf"
    return f"{x:.4g}"


def _data_value(value) -> str:
    """The value in full (``repr``), as the ``data-value`` attribute carries it."""
    try:
        return repr(float(value))
    except (TypeError, ValueError):
        return "nan"


def _href(rel: str) -> str:
    """A relative link to a file of the folder (quoted: any name is a safe link)."""
    return _e(urllib.parse.quote(rel))


# --------------------------------------------------------------------------- reading the folder
# Only regular files that resolve inside the folder are read (safe_io.folder_file): a link
# planted in a results folder cannot put another file into the page.

#: The eight bytes every PNG file starts with.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _folder_bytes(out_dir: Path, rel, kind: str = "results file") -> bytes | None:
    """A file of the folder if it is a regular file inside it, under its cap; else None."""
    path, problem = folder_file(out_dir, rel, kind)
    if problem is not None:
        return None
    try:
        return read_capped(path, kind)
    except OSError:
        return None


def _folder_text(out_dir: Path, rel) -> str | None:
    data = _folder_bytes(out_dir, rel)
    return None if data is None else data.decode("utf-8", "replace")


def _read_json(out_dir: Path, rel: str, required: bool = False):
    """The JSON document of a file of the folder; None when it is missing or unreadable
    (``required``: a :class:`UsageError` naming the file and what is wrong, exit 2)."""
    path, problem = folder_file(out_dir, rel, "results file")
    if problem is not None:
        if required:
            raise UsageError.single("DIR", f"{out_dir} holds no readable {rel}: {problem}")
        return None
    try:
        return json.loads(read_capped(path, "results file").decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        if required:
            raise UsageError([Problem(str(out_dir / rel), "<syntax>",
                                      f"not JSON: {str(exc)[:200]}")]) from None
        return None


def _png_data(out_dir: Path, rel: str) -> tuple[str | None, str]:
    """``(base64 of the PNG, "")``, or ``(None, why it is only listed)``: a figure is
    embedded only if it is a regular file inside the folder, small enough, and a PNG by
    its signature."""
    path, problem = folder_file(out_dir, rel, "figure")
    if problem is not None:
        return None, "not a file of this folder"
    try:
        if path.stat().st_size > _EMBED_LIMIT:
            return None, "too large to embed"
        data = read_capped(path, "figure")
    except OSError:
        return None, "unreadable"
    if not data.startswith(PNG_SIGNATURE):
        return None, "not a PNG"
    return base64.b64encode(data).decode("ascii"), ""


def _page(title: str, body: Sequence[str]) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<meta name=\"generator\" content=\"cam-cosim\">\n<title>{_e(title)}</title>\n"
            f"<style>{_CSS}</style>\n</head>\n<body>\n<main>\n" + "\n".join(body)
            + "\n</main>\n</body>\n</html>\n")


def _write(out_dir: Path, text: str) -> Path:
    """Write the report next to the results with the one writer of result files
    (:func:`cam_cosim.safe_io.write_file`: a reader never sees half, a planted link is
    replaced, never written through)."""
    return write_file(out_dir / REPORT_FILE, text)


def _figures(out_dir: Path, files: Iterable[Path], captions: Mapping[str, str],
             ordered: Sequence[str] = ()) -> list[str]:
    """The figure gallery: captioned figures first, in the paper's order, then those of
    ``ordered``, then the rest by name."""
    files = [f for f in files if f.suffix.lower() == ".png"]
    by_name = {f.name: f for f in files}
    order = [n for n in captions if n in by_name]
    order += [n for n in ordered if n in by_name and n not in order]
    order += sorted(n for n in by_name if n not in order)
    if not order:
        return ["<p class=\"meta\">No figures in this folder (run without --no-plots to "
                "draw them).</p>"]
    out = ["<div class=\"figures\">"]
    for i, name in enumerate(order):
        path = by_name[name]
        rel = path.relative_to(out_dir).as_posix()
        caption = captions.get(name, name[:-4].replace("_", " "))
        data, why = _png_data(out_dir, rel)
        if data is None:
            img = f"<p>({why}: <a href=\"{_href(rel)}\">{_e(rel)}</a>)</p>"
        else:
            img = (f"<input type=\"checkbox\" class=\"zoom\" id=\"fig{i}\">"
                   f"<label for=\"fig{i}\"><img src=\"data:image/png;base64,{data}\" "
                   f"alt=\"{_e(caption)}\" data-file=\"{_e(rel)}\"></label>")
        out.append(f"<figure>{img}<figcaption>{_e(caption)} "
                   f"<a href=\"{_href(rel)}\">{_e(rel)}</a></figcaption></figure>")
    out.append("</div>")
    return out


def _files(out_dir: Path) -> list[str]:
    items = []
    for root, dirs, names in os.walk(out_dir):
        dirs.sort()
        for n in sorted(names):
            path = Path(root) / n
            rel = path.relative_to(out_dir).as_posix()
            if rel == REPORT_FILE or n.startswith("."):
                continue
            try:
                size = path.lstat().st_size   # a link: its own size, nothing of its target
            except OSError:
                continue
            items.append(f"<li><a href=\"{_href(rel)}\">{_e(rel)}</a> "
                         f"<span class=\"meta\">({_size(size)})</span></li>")
            if len(items) >= _MAX_FILES:
                items.append("<li>... (more files not listed)</li>")
                return ["<ul class=\"files\">"] + items + ["</ul>"]
    return ["<ul class=\"files\">"] + items + ["</ul>"]


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n} B"


def _markdown(text: str) -> list[str]:
    """The little Markdown our summaries use -- headings, pipe tables, paragraphs, bold,
    code -- as HTML (escaped first: nothing in the text becomes markup of its own)."""
    def inline(s: str) -> str:
        s = _e(s)
        s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", s)

    out: list[str] = []
    table: list[list[str]] = []
    para: list[str] = []

    def flush():
        if table:
            head, rows = table[0], [r for r in table[1:]
                                    if not all(re.fullmatch(r":?-{2,}:?", c.strip() or "--")
                                               for c in r)]
            out.append("<table><tr>" + "".join(f"<th>{inline(c)}</th>" for c in head)
                       + "</tr>")
            for r in rows:
                out.append("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>")
            out.append("</table>")
            table.clear()
        if para:
            out.append("<p>" + inline(" ".join(para)) + "</p>")
            para.clear()

    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|") and s.endswith("|") and len(s) > 1:
            if para:
                out.append("<p>" + inline(" ".join(para)) + "</p>")
                para.clear()
            table.append([c.strip() for c in s[1:-1].split("|")])
            continue
        if table:
            flush()
        if not s:
            flush()
        elif s.startswith("#"):
            flush()
            level = min(len(s) - len(s.lstrip("#")) + 1, 4)
            out.append(f"<h{level}>{inline(s.lstrip('#').strip())}</h{level}>")
        else:
            para.append(s)
    flush()
    return out


def _window(window) -> str:
    """``1-5 s``, or ``the whole run``."""
    try:
        lo, hi = (float(w) for w in window)
    except (TypeError, ValueError):
        return "the whole run"
    return f"{lo:g}-{hi:g} s"


def _description(text: str) -> list[str]:
    return [f"<pre class=\"description\">{_e(text)}</pre>"] if text.strip() else []


def _load_system(out_dir: Path, rel: str = RESOLVED_FILE) -> tuple[System | None, str]:
    """The system the folder's resolved scenario describes (parsed only: no FMU is built or
    opened) and its description; ``(None, "")`` when it cannot be read, or when it names a
    parameters file outside the folder (ours never names one: its values are inline)."""
    from .scenario import parse_scenario
    from .toml_writer import leading_comment

    path, problem = folder_file(out_dir, rel, "resolved scenario")
    if problem is not None:
        return None, ""
    try:
        doc = tomllib.loads(read_capped(path, "resolved scenario").decode("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return None, ""
    for ref in _parameter_files(doc):
        if not isinstance(ref, str) or folder_file(out_dir, Path(rel).parent / ref,
                                                   "parameters file")[1] is not None:
            return None, ""
    parsed = parse_scenario(path)
    return parsed.system, leading_comment(path)


def _parameter_files(doc) -> list:
    """Every ``parameters_file`` value of a scenario document, at any depth."""
    found, stack = [], [doc]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            if "parameters_file" in node:
                found.append(node["parameters_file"])
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return found


# --------------------------------------------------------------------------- the paper


def _unit_power(stat: str) -> int:
    """How a metric scales with the error's unit: 1 (RMSE, IAE...), 2 (ISE), 0 (%, s)."""
    label = ERROR_METRICS.get(stat, "")
    if "{u}^2" in label:
        return 2
    return 1 if "{u}" in label else 0


def paper_ratio(ours: float, value: PaperValue, our_unit: str | None) -> tuple[float, float]:
    """``(paper value in our unit, ours / paper)``.

    The paper's value is converted from its unit (``value.unit``) to ours when both are
    known units (:data:`cam_cosim.system.UNITS`); a ratio with a zero or missing value is nan.
    """
    paper = float(value.value)
    if value.unit in UNITS and our_unit in UNITS and value.signal is not None:
        paper *= (UNITS[our_unit] / UNITS[value.unit]) ** _unit_power(value.stat)
    try:
        ratio = float(ours) / paper if paper != 0.0 else math.nan
    except (TypeError, ValueError):
        ratio = math.nan
    return paper, ratio


def _our_metric(metrics: Mapping, value: PaperValue) -> tuple[float | None, str | None]:
    """Our value of ``value.metric`` in one variant's metrics, and its unit."""
    signal, stat = value.signal, value.stat
    errors = metrics.get("errors", {})
    if signal in errors:
        entry = errors[signal]
        return entry.get(stat), entry.get("unit", metrics.get("unit"))
    torques = metrics.get("torques", {})
    if signal in torques:
        return torques[signal].get(stat), None
    return None, None


def _paper_rows(paper: Paper, variants: Mapping[str, Mapping]) -> list[str]:
    rows = ["<table class=\"paper-table\"><tr><th>metric</th><th>paper's controller</th>"
            "<th>paper</th><th>source</th><th>our variant</th><th>ours</th>"
            "<th>ours / paper</th></tr>"]
    count = 0
    for v in paper.values:
        if v.signal is None:
            continue
        for name in v.variants:
            entry = variants.get(name)
            if entry is None:
                continue
            ours, unit = _our_metric(entry.get("metrics") or {}, v)
            shown, ratio = paper_ratio(ours if ours is not None else math.nan, v, unit)
            stat = ERROR_METRICS.get(v.stat, TORQUE_METRICS.get(v.stat, v.stat))
            label = f"{v.signal} {stat.format(u=unit or '')}"
            status = "" if entry.get("complete", True) else " <span class=\"failed\">" \
                                                            "(failed)</span>"
            rows.append(
                f"<tr><td>{_e(label)}</td><td>{_e(v.controller or '')}</td>"
                f"<td class=\"num\" data-paper=\"{_e(v.metric)}\" data-variant=\"{_e(name)}\" "
                f"data-value=\"{_data_value(v.value)}\">{_num(shown)}</td>"
                f"<td>{_e(v.source)}</td><td>{_e(entry.get('label', name))}{status}</td>"
                f"<td class=\"num\" data-variant=\"{_e(name)}\" data-metric=\"{_e(v.metric)}\" "
                f"data-value=\"{_data_value(ours)}\">{_num(ours)}</td>"
                f"<td class=\"num\">{_num(ratio)}</td></tr>")
            count += 1
    rows.append("</table>")
    if not count:
        return ["<p class=\"meta\">The [paper] table gives no value for the variants "
                "of this run.</p>"]
    return rows


# --------------------------------------------------------------------------- checking documents
# A results folder is input too: a metrics.json (or sweep.json, tune.json, summary.json) of
# the wrong shape is one clean message naming the file and each key, never a traceback.

_NUMBER = (int, float)
_TEXT = (str,)
_NONE = (type(None),)
_TABLE = (dict,)

#: metrics.json of a run: key -> the types allowed ("*": every entry of a table).
_RUN_SCHEMA = {
    "": _TABLE, "scenario": _TEXT + _NONE, "unit": _TEXT + _NONE, "interrupted": (bool,),
    "window_s": (list,) + _NONE, "window_s.*": _NUMBER, "variants": _TABLE,
    "variants.*": _TABLE, "variants.*.label": _TEXT + _NONE, "variants.*.complete": (bool,),
    "variants.*.status": _TEXT + _NONE, "variants.*.error": _TEXT + _NONE,
    "variants.*.failed_at_s": _NUMBER + _NONE, "variants.*.wall_time_s": _NUMBER + _NONE,
    "variants.*.csv": _TEXT + _NONE, "variants.*.csv_error": _TEXT + _NONE,
    "variants.*.metrics": _TABLE + _NONE,
    "variants.*.metrics.errors": _TABLE, "variants.*.metrics.errors.*": _TABLE,
    "variants.*.metrics.errors.*.*": _NUMBER + _TEXT + _NONE + (list,),
    "variants.*.metrics.torques": _TABLE, "variants.*.metrics.torques.*": _TABLE,
    "variants.*.metrics.torques.*.*": _NUMBER + _TEXT + _NONE,
    "variants.*.metrics.unit": _TEXT + _NONE,
}
#: sweep.json and tune.json: the keys the report reads.
_SETTINGS_SCHEMA = {
    "": _TABLE, "scenario": _TEXT + _NONE, "points": _NUMBER + _NONE,
    "names": (list,) + _NONE, "names.*": _TEXT, "variants": (list,) + _NONE,
    "variants.*": _TEXT, "rank_by": _TEXT + _NONE,
}
#: a tuning's summary.json: the keys the report reads.
_TUNE_SUMMARY_SCHEMA = {
    "": _TABLE, "algorithms": _TABLE, "algorithms.*": _TABLE,
    "algorithms.*.best": _NUMBER + _NONE,
}
_TYPE_NAMES = {dict: "a table", list: "a list", str: "a string", int: "a number",
               float: "a number", bool: "true or false", type(None): "null"}


def _check_document(path: Path, doc, schema: Mapping[str, tuple]) -> None:
    """Check the types of a JSON document's keys against ``schema``.

    Raises
    ------
    UsageError
        Listing every key of the wrong type (exit 2).
    """
    problems: list[Problem] = []

    def visit(value, key: str, pattern: str) -> None:
        allowed = schema.get(pattern)
        if allowed is None:
            return   # a key the report does not read
        ok = isinstance(value, allowed) and not (isinstance(value, bool)
                                                 and bool not in allowed)
        if not ok:
            expected = " or ".join(dict.fromkeys(_TYPE_NAMES[t] for t in allowed))
            got = _TYPE_NAMES.get(type(value), type(value).__name__)
            problems.append(Problem(str(path), key or "<document>",
                                    f"expected {expected}, got {got} {clip(repr(value), 60)}"))
            return
        children = (value.items() if isinstance(value, dict)
                    else enumerate(value) if isinstance(value, list) else ())
        for name, child in children:
            sub = f"{key}.{name}" if key else str(name)
            if isinstance(value, dict) and f"{pattern}.{name}".lstrip(".") in schema:
                visit(child, sub, f"{pattern}.{name}".lstrip("."))
            else:
                visit(child, sub, f"{pattern}.*".lstrip("."))

    visit(doc, "", "")
    if problems:
        raise UsageError(problems)


def _run_summary(out_dir: Path) -> dict:
    """The folder's ``metrics.json``, checked (:func:`_check_document`).

    Raises
    ------
    UsageError
        If it is missing, not JSON, or of the wrong shape (each key named).
    """
    doc = _read_json(out_dir, "metrics.json", required=True)
    _check_document(out_dir / "metrics.json", doc, _RUN_SCHEMA)
    return doc


# --------------------------------------------------------------------------- run


_ROLES = (
    ("plant", ("manipulator", "quadrotor", "cable_manipulator", "aerial_manipulator")),
    ("references", ("joint_reference", "flight_reference")),
    ("disturbance", ("disturbance",)),
    ("control", ("pid", "ladrc", "fntsmc_leso", "autopilot")),
)


def _role(fmu: str) -> str:
    name = fmu.rpartition(":")[2] if ":" in fmu and os.sep not in fmu else fmu
    for role, names in _ROLES:
        if name in names:
            return role
    return "other"


def _params(parameters: Mapping) -> str:
    if not parameters:
        return "<span class=\"meta\">(defaults)</span>"
    return "<span class=\"params\">" + ", ".join(
        f"{_e(k)} = {_e(f'{v:.6g}' if isinstance(v, float) else v)}"
        for k, v in parameters.items()) + "</span>"


def _fmu_name(inst) -> str:
    return Path(inst.fmu).name if ("/" in inst.fmu or os.sep in inst.fmu) else inst.fmu


def _profile(system: System) -> list[str]:
    sim = system.simulation
    out = [f"<p>Simulated {sim.start:g} to {sim.stop:g} s, base step {sim.step:g} s, "
           f"{_e(sim.algorithm)} master, FMU set {_e(sim.fmus)}; metrics window "
           f"{_window(system.metrics.window)}, errors in "
           f"{_e(system.metrics.unit_label)}.</p>",
           "<table><tr><th>role</th><th>instance</th><th>FMU</th><th>step (s)</th>"
           "<th>parameters</th></tr>"]
    by_role = sorted(system.instances.items(),
                     key=lambda item: [r for r, _ in _ROLES + (("other", ()),)].index(
                         _role(item[1].fmu)))
    for name, inst in by_role:
        out.append(f"<tr><td>{_role(inst.fmu)}</td><td>{_e(name)}</td>"
                   f"<td>{_e(_fmu_name(inst))}</td><td class=\"num\">"
                   f"{sim.step * inst.rate:g}</td><td>{_params(inst.parameters)}</td></tr>")
    out.append("</table>")
    if system.events:
        out.append("<p>Events: " + "; ".join(
            f"t = {e.time:g} s: {_e(e.target)} = {_e(e.value)}" for e in system.events)
            + "</p>")
    return out


def _variants_table(system: System, summary: Mapping[str, Mapping]) -> list[str]:
    slots: list[str] = []
    for variant in system.variants.values():
        for n in variant.instances:
            if n not in slots:
                slots.append(n)
    out = ["<table><tr><th>variant</th><th>status</th><th>wall time (s)</th>"
           + "".join(f"<th>{_e(s)}</th>" for s in slots) + "</tr>"]
    for name, entry in summary.items():
        variant = system.variants.get(name)
        cells = []
        for s in slots:
            inst = (variant.instances.get(s) if variant is not None else None) \
                or system.instances.get(s)
            cells.append("<td>-</td>" if inst is None else
                         f"<td><strong>{_e(_fmu_name(inst))}</strong><br>"
                         f"{_params(inst.parameters)}</td>")
        if entry.get("complete"):
            status = "<span class=\"ok\">complete</span>"
        else:
            t = entry.get("failed_at_s")
            status = ("<span class=\"failed\">" + _e(entry.get("status", "failed"))
                      + (f" at t = {float(t):.6g} s" if t is not None else "") + "</span>")
        out.append(f"<tr><td>{_e(entry.get('label', name))}<br><span class=\"meta\">"
                   f"{_e(name)}</span></td><td>{status}</td>"
                   f"<td class=\"num\">{_num(entry.get('wall_time_s'))}</td>"
                   + "".join(cells) + "</tr>")
    out.append("</table>")
    return out


def _metrics_tables(summary: Mapping[str, Mapping], paper: Paper | None) -> list[str]:
    out: list[str] = []
    signals: dict[str, list[str]] = {"errors": [], "torques": []}
    for entry in summary.values():
        for section in signals:
            for s in (entry.get("metrics") or {}).get(section, {}):
                if s not in signals[section]:
                    signals[section].append(s)
    paper_at: dict[tuple[str, str], PaperValue] = {}
    for v in (paper.values if paper is not None else ()):
        for name in v.variants:
            paper_at[(name, v.metric)] = v
    for section, keys in (("errors", ERROR_METRICS), ("torques", TORQUE_METRICS)):
        for s in signals[section]:
            unit = next(((e.get("metrics") or {}).get(section, {}).get(s, {}).get("unit")
                         for e in summary.values()
                         if (e.get("metrics") or {}).get(section, {}).get(s, {})
                         .get("unit")), None) \
                or next((e.get("metrics", {}).get("unit") for e in summary.values()
                         if e.get("metrics")), "")
            what = "error" if section == "errors" else "torque"
            out.append(f"<h3>{_e(s)} ({what})</h3>")
            out.append("<table class=\"metrics\"><tr><th>variant</th>"
                       + "".join(f"<th>{_e(label.format(u=unit))}</th>"
                                 for label in keys.values()) + "</tr>")
            for name, entry in summary.items():
                m = (entry.get("metrics") or {}).get(section, {}).get(s)
                if m is None:
                    continue
                cells = []
                for key in keys:
                    metric = f"{s}.{key}"
                    cell = (f"<td class=\"num\" data-variant=\"{_e(name)}\" "
                            f"data-metric=\"{_e(metric)}\" "
                            f"data-value=\"{_data_value(m.get(key))}\">{_num(m.get(key))}")
                    pv = paper_at.get((name, metric))
                    if pv is not None:
                        shown, ratio = paper_ratio(m.get(key, math.nan), pv, m.get("unit",
                                                                                  unit))
                        cell += (f"<span class=\"paper\">paper {_num(shown)} "
                                 f"({_num(ratio)}x)</span>")
                    cells.append(cell + "</td>")
                failed = "" if entry.get("complete") else \
                    " <span class=\"failed\">(failed)</span>"
                out.append(f"<tr><td>{_e(entry.get('label', name))}{failed}</td>"
                           + "".join(cells) + "</tr>")
            out.append("</table>")
    if not out:
        return ["<p class=\"meta\">No metrics (no variant recorded a row, or the scenario "
                "has no [metrics]).</p>"]
    return out


def _unwritten(summary: Mapping[str, Mapping]) -> list[str]:
    """The variants whose CSV could not be written (``csv_error`` in metrics.json)."""
    missing = {n: e for n, e in summary.items() if e.get("csv_error")}
    if not missing:
        return []
    out = ["<h2>Files not written</h2>"]
    for n, e in missing.items():
        out.append(f"<p><strong>{_e(e.get('label', n))}</strong> ({_e(n)}): its CSV is "
                   "absent; its metrics, computed from the run, are below.</p>")
        out.append(f"<div class=\"error\">{_e(e['csv_error'])}</div>")
    return out


def run_report(out_dir: str | os.PathLike) -> Path:
    """Write ``report.html`` of a ``run`` results folder from its files.

    Parameters
    ----------
    out_dir : path-like
        A folder written by ``cam-cosim run`` (``metrics.json``, ``scenario.resolved.toml``,
        ``plots/``...).

    Returns
    -------
    Path
        The report file.

    Raises
    ------
    UsageError
        If the folder holds no ``metrics.json``.
    """
    out_dir = Path(out_dir)
    doc = _run_summary(out_dir)
    summary = doc.get("variants") or {}
    system, description = _load_system(out_dir)
    paper = system.paper if system is not None else None
    name = doc.get("scenario") or (system.name if system is not None else out_dir.name)
    when = _dt.datetime.fromtimestamp((out_dir / "metrics.json").stat().st_mtime)
    body = [f"<h1>{_e(name)}</h1>",
            f"<p class=\"meta\">Results of <code>cam-cosim run</code> in {_e(out_dir)}, "
            f"written {when:%Y-%m-%d %H:%M}. Reproduce with <code>cam-cosim run "
            f"scenario.resolved.toml</code> in this folder.</p>"]
    body += _description(description)
    failed = {n: e for n, e in summary.items() if not e.get("complete")}
    if failed:
        body.append("<h2>Failed or interrupted variants</h2>")
        for n, e in failed.items():
            t = e.get("failed_at_s")
            at = f" at t = {float(t):.6g} s" if t is not None else ""
            body.append(f"<p><strong>{_e(e.get('label', n))}</strong> ({_e(n)}): "
                        f"<span class=\"failed\">{_e(e.get('status', 'failed'))}{at}"
                        f"</span>; the rows recorded up to it are kept.</p>")
            body.append(f"<div class=\"error\">{_e(e.get('error') or 'unknown error')}</div>")
    body += _unwritten(summary)
    if system is not None:
        body.append("<h2>Profile</h2>")
        body += _profile(system)
        body.append("<h2>Variants</h2>")
        body += _variants_table(system, summary)
    if paper is not None and any(v.signal is not None for v in paper.values):
        body.append("<h2>Against the paper</h2>")
        body.append("<p class=\"meta\">The paper's values from the scenario's [paper] table, "
                    "each with where the paper gives it, beside ours; the paper's value in "
                    "our unit.</p>")
        body += _paper_rows(paper, summary)
    body.append("<h2>Metrics</h2>")
    window = doc.get("window_s")
    body.append(f"<p class=\"meta\">Over the window {_window(window)} "
                "(an error with its own window says so in the scenario); as in "
                "metrics.json.</p>")
    body += _metrics_tables(summary, paper)
    body.append("<h2>Figures</h2>")
    plots = out_dir / "plots"
    captions = paper.captions() if paper is not None else {}
    order = []
    if system is not None:
        from .plots import run_figure_names
        order = run_figure_names(system.metrics, system.plots)
    files = sorted(plots.glob("*.png")) if plots.is_dir() else []
    files += sorted(out_dir.glob("*.png"))
    body += _figures(out_dir, files, captions, order)
    body.append("<h2>Files</h2>")
    body += _files(out_dir)
    return _write(out_dir, _page(f"{name}: cam-cosim results", body))


# --------------------------------------------------------------------------- sweep, tune


def _folder(out_dir: Path, settings_file: str):
    """A sweep's or tuning's settings file, checked, and the scenario it ran (from the
    folder's resolved scenario; None in a folder of an older version, which has none):
    ``(settings, source, system, description, name)``."""
    settings = _read_json(out_dir, settings_file, required=True)
    _check_document(out_dir / settings_file, settings, _SETTINGS_SCHEMA)
    source = Path(str(settings.get("scenario") or ""))
    system, description = _load_system(out_dir)
    return settings, source, system, description, (system.name if system is not None
                                                    else source.stem)


def sweep_report(out_dir: str | os.PathLike) -> Path:
    """Write ``report.html`` of a ``sweep`` folder (``sweep.json``, ``summary.md``,
    ``plots/``) from its files.

    Returns
    -------
    Path

    Raises
    ------
    UsageError
        If the folder holds no ``sweep.json``.
    """
    out_dir = Path(out_dir)
    settings, source, system, description, name = _folder(out_dir, "sweep.json")
    body = [f"<h1>Sweep: {_e(name)}</h1>",
            f"<p class=\"meta\">Results of <code>cam-cosim sweep</code> of {_e(source)} in "
            f"{_e(out_dir)}: {_e(settings.get('points'))} points of "
            f"{_e(', '.join(settings.get('names') or []) or '-')} for the variants "
            f"{_e(', '.join(settings.get('variants') or []))}, ranked by "
            f"{_e(settings.get('rank_by'))}.</p>"]
    body += _description(description)
    summary = _folder_text(out_dir, "summary.md")
    if summary is not None:
        body.append("<h2>Summary</h2>")
        body += _markdown(summary)
    else:
        body.append("<p class=\"failed\">No summary.md yet: the sweep did not finish "
                    "(continue it with --resume).</p>")
    body.append("<h2>Figures</h2>")
    plots = out_dir / "plots"
    captions = system.paper.captions() if system is not None and system.paper else {}
    body += _figures(out_dir, sorted(plots.glob("*.png")) if plots.is_dir() else [],
                     captions, ("boxplot.png", "heatmap_best.png", "score.png"))
    body.append("<h2>Files</h2>")
    body += _files(out_dir)
    return _write(out_dir, _page(f"sweep {name}: cam-cosim", body))


def tune_report(out_dir: str | os.PathLike) -> Path:
    """Write ``report.html`` of a ``tune`` folder (``tune.json``, ``summary.json``,
    ``report.md``, ``convergence.png``) from its files.

    Returns
    -------
    Path

    Raises
    ------
    UsageError
        If the folder holds no ``tune.json``.
    """
    out_dir = Path(out_dir)
    settings, source, system, description, name = _folder(out_dir, "tune.json")
    body = [f"<h1>Tuning: {_e(name)}</h1>",
            f"<p class=\"meta\">Results of <code>cam-cosim tune</code> of {_e(source)} in "
            f"{_e(out_dir)}.</p>"]
    body += _description(description)
    summary = _read_json(out_dir, "summary.json")
    if summary is not None:
        _check_document(out_dir / "summary.json", summary, _TUNE_SUMMARY_SCHEMA)
    paper = system.paper if system is not None else None
    objectives = [v for v in (paper.values if paper is not None else ())
                  if v.metric == "objective"]
    if summary is not None and objectives:
        body.append("<h2>Against the paper</h2>")
        body.append("<table class=\"paper-table\"><tr><th>algorithm</th><th>paper</th>"
                    "<th>source</th><th>ours (best of runs)</th><th>ours / paper</th></tr>")
        for v in objectives:
            ours = (summary.get("algorithms") or {}).get(v.algorithm, {}).get("best")
            _, ratio = paper_ratio(ours if ours is not None else math.nan, v, None)
            body.append(f"<tr><td>{_e(v.algorithm)}</td><td class=\"num\" "
                        f"data-paper=\"objective\" data-value=\"{_data_value(v.value)}\">"
                        f"{_num(v.value)}</td><td>{_e(v.source)}</td>"
                        f"<td class=\"num\" data-metric=\"objective\" "
                        f"data-algorithm=\"{_e(v.algorithm)}\" "
                        f"data-value=\"{_data_value(ours)}\">{_num(ours)}</td>"
                        f"<td class=\"num\">{_num(ratio)}</td></tr>")
        body.append("</table>")
    report_md = _folder_text(out_dir, "report.md")
    if report_md is not None:
        body += _markdown(report_md)
    else:
        body.append("<p class=\"failed\">No report.md yet: the tuning did not finish "
                    "(continue it with --resume).</p>")
    body.append("<h2>Figures</h2>")
    captions = paper.captions() if paper is not None else {}
    body += _figures(out_dir, sorted(out_dir.glob("*.png")), captions, ("convergence.png",))
    body.append("<h2>Files</h2>")
    body += _files(out_dir)
    return _write(out_dir, _page(f"tuning {name}: cam-cosim", body))


def folder_kind(out_dir: str | os.PathLike) -> str | None:
    """``"run"``, ``"sweep"`` or ``"tune"``: what wrote the folder (None: none of them)."""
    out_dir = Path(out_dir)
    if (out_dir / "sweep.json").is_file():
        return "sweep"
    if (out_dir / "tune.json").is_file():
        return "tune"
    if (out_dir / "metrics.json").is_file():
        return "run"
    return None


def write_report(out_dir: str | os.PathLike) -> Path:
    """Write (or rebuild) ``report.html`` of a results folder of any kind.

    Raises
    ------
    UsageError
        If the folder is none of ours.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise UsageError.single("DIR", f"{out_dir} is no folder")
    kind = folder_kind(out_dir)
    if kind is None:
        raise UsageError.single("DIR", f"{out_dir} is no results folder of run, sweep or "
                                       "tune (no metrics.json, sweep.json or tune.json)")
    return {"run": run_report, "sweep": sweep_report, "tune": tune_report}[kind](out_dir)
