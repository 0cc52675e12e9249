"""``report.html``: one self-contained page a person opens to read a results folder.

Every results folder of ``run``, ``sweep`` and ``tune`` gets one, and ``cam-cosim report
DIR`` rebuilds it from the folder's files alone (nothing is run again). The page is one
file, no file beside it needed and nothing fetched -- figures are embedded as base64 PNG,
so that it can be mailed or attached to a lab notebook; the folder's files are linked
relatively. A run's time traces are also zoomable plots (:mod:`cam_cosim.output.live_plots`:
BokehJS inlined, the recorded samples in the page), which replace their PNGs where scripts
run; without scripts the page is plain HTML and CSS.

Every value reaches the markup through one helper that escapes it (:func:`_html`,
markupsafe); ids are the page's own constants or come from a counter, never from a name
(a torque, signal, variant or file name is data: a results folder is anyone's to edit).

What every page has (:func:`_page`): a header naming what was run, when (UTC) and with
which cam-cosim version, the paper it reproduces, and the scenario's description as
prose; a contents list linking to its anchored headings (each heading is a link to
itself); tables that scroll inside their own box rather than the page (no sideways scroll
at 800 px); figures in one column, or two where the window is wide enough for two of at
least 600 px (each PNG is 1400 px wide, :data:`cam_cosim.output.plots.PNG_DPI`). A figure is
enlarged by a link to itself (``#fig-...``, the CSS ``:target`` rule; reachable by keyboard,
closed by its close link or the browser's Back).

A run's page (:func:`run_report`) holds:

* failed or interrupted variants, with their error; variants whose torques limit-cycle,
  said before any number of theirs, and flagged again beside their numbers;
* the paper's values beside ours (``[paper]``, :mod:`cam_cosim.scenario.paper`), with the source
  of each (derived values say so) and our value over the paper's, highlighted outside
  [1/2, 2];
* the metrics, per signal, exactly as ``metrics.json`` holds them (each cell carries the
  full-precision value in ``data-value``), a metric per row and a variant per column;
* the figures, those the paper has first in its order and with its captions, and one line
  naming those not drawn (signals that are zero in every variant);
* each variant's FMUs and gains, the profile (every instance of the base system with its
  role, FMU, step and parameters) and the files of the folder.

A sweep's page (:func:`sweep_report`) and a tuning's (:func:`tune_report`) show their
``summary.md`` / ``report.md`` as HTML tables, their figures (box plots, heat maps,
convergence) and their files; a tuning's also sets the best objective of each algorithm it
ran beside the paper's.
"""

from __future__ import annotations

import base64
import datetime as _dt
import json
import math
import os
import re
import urllib.parse
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import markupsafe

from ..errors import Problem, UsageError
from ..fmi.fmu_catalog import builtin_role
from ..safe_io import folder_file, read_capped, write_file
from ..scenario.paper import CITATION, Paper, PaperValue, convergence_caption, derivation_text
from ..scenario.fields import parse_toml_text
from ..scenario.parse import parse_scenario
from ..scenario.system import UNITS, System
from ..scenario.toml_writer import leading_comment
from ..text import clip
from ..version import __version__
from ..state_files import MetricsDocument, check_document
from .margins_report import margins_section
from .metrics import ERROR_METRICS, TORQUE_METRICS, limit_cycle_note, variant_flag
from .csv_files import read_csv

__all__ = ["REPORT_FILE", "write_report", "run_report", "sweep_report", "tune_report",
           "sweep_captions", "folder_kind", "paper_ratio", "RATIO_BAND"]

#: The report's file name in a results folder.
REPORT_FILE = "report.html"
#: The resolved scenario of a results folder (run, sweep, tune), which the report reads.
RESOLVED_FILE = "scenario.resolved.toml"

#: Ours over the paper's outside ``[1/RATIO_BAND, RATIO_BAND]`` is highlighted.
RATIO_BAND = 2.0

# Files larger than this are linked, not embedded (a PNG of ours is ~50-600 kB).
_EMBED_LIMIT = 8 << 20
# Only the first this many entries of a folder are listed.
_MAX_FILES = 2000

_CSS = """
*, *::before, *::after { box-sizing: border-box; }
html { scroll-behavior: auto; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
       color: #1d232a; background: #fafbfc; line-height: 1.45; font-size: 16px; }
main { max-width: 1380px; margin: 0 auto; padding: 1em clamp(0.7em, 2.5vw, 2em) 3em; }
header .kind { color: #56616c; font-size: 0.85em; margin: 0.4em 0 0; letter-spacing: 0.02em;
               text-transform: uppercase; }
h1 { font-size: 1.5em; margin: 0.15em 0 0.35em; line-height: 1.25; }
h2 { font-size: 1.22em; margin-top: 1.9em; border-bottom: 1px solid #d5dbe1;
     padding-bottom: 0.2em; scroll-margin-top: 0.6em; }
h3 { font-size: 1.03em; margin: 1.3em 0 0.4em; scroll-margin-top: 0.6em; }
h2 a.anchor, h3 a.anchor { color: #9aa5b1; text-decoration: none; font-weight: normal;
     margin-left: 0.35em; font-size: 0.85em; }
h2 a.anchor:hover, h3 a.anchor:hover, h2 a.anchor:focus, h3 a.anchor:focus { color: #0b62c4; }
.meta { color: #56616c; font-size: 0.9em; }
.cite { font-size: 0.95em; }
.description { max-width: 62em; }
.description p { margin: 0.45em 0; }
nav.contents { background: #f0f3f6; border-radius: 6px; padding: 0.5em 1.1em;
               margin: 1.1em 0 0.5em; font-size: 0.92em; }
nav.contents h2 { font-size: 1em; margin: 0.3em 0; border: 0; padding: 0; }
nav.contents ul { margin: 0.2em 0 0.4em; padding-left: 1.2em; }
nav.contents li { margin: 0.12em 0; }
nav.contents .sub { font-size: 0.92em; color: #56616c; }
code { font-family: ui-monospace, "SFMono-Regular", Menlo, monospace; font-size: 0.9em;
       overflow-wrap: anywhere; }
.box { overflow-x: auto; max-width: 100%; margin: 0.4em 0 1em; }
table { border-collapse: collapse; font-size: 0.86em; }
th, td { border: 1px solid #d5dbe1; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #eef1f4; }
th.variant { text-align: right; }
th[scope="row"] { min-width: 9em; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td .paper { display: block; color: #6b4c9a; font-size: 0.9em; }
.far { background: #fde4c8; font-weight: 600; }
td .paper .far { padding: 0 0.2em; }
.flag { display: inline-block; font-size: 0.78em; font-weight: 600; color: #8a1c12;
        background: #fdecea; border: 1px solid #f2b8b0; border-radius: 3px;
        padding: 0 0.3em; margin-left: 0.3em; white-space: nowrap; }
.ok { color: #1a7f37; } .failed { color: #b42318; font-weight: 600; }
.error { background: #fdecea; border-left: 4px solid #b42318; padding: 0.5em 0.8em;
         margin: 0.4em 0; white-space: pre-wrap; overflow-wrap: anywhere;
         font-family: ui-monospace, monospace; font-size: 0.82em; }
.notice { background: #fff4e5; border-left: 4px solid #d97706; padding: 0.4em 0.9em;
          margin: 0.5em 0 1em; }
.notice ul { margin: 0.3em 0; padding-left: 1.3em; }
.params { font-family: ui-monospace, monospace; font-size: 0.92em; overflow-wrap: anywhere; }
.figures { display: grid; gap: 1em;
           grid-template-columns: repeat(auto-fill, minmax(min(100%, 600px), 1fr)); }
figure { margin: 0; background: #fff; border: 1px solid #d5dbe1; border-radius: 4px;
         padding: 0.5em; min-width: 0; position: relative; }
figure a.zoom { display: block; cursor: zoom-in; }
figure a.zoom:focus-visible { outline: 3px solid #0b62c4; outline-offset: 2px; }
figure img { display: block; width: 100%; height: auto; }
figcaption { font-size: 0.88em; margin-top: 0.35em; }
figcaption a { color: #56616c; font-size: 0.9em; }
figure a.close { display: none; }
figure:target { position: fixed; inset: 0; z-index: 10; border: 0; border-radius: 0;
    padding: 3vh 2vw 2vh; background: rgba(18, 22, 26, 0.93); display: flex;
    flex-direction: column; align-items: center; justify-content: center; }
figure:target a.zoom { cursor: default; }
figure:target img { width: auto; max-width: 96vw; max-height: 86vh; background: #fff; }
figure:target figcaption, figure:target figcaption a { color: #f0f3f6; }
figure:target a.close { display: block; position: absolute; top: 0.6vh; right: 1.5vw;
    color: #fff; font-size: 1.05em; text-decoration: none; padding: 0.2em 0.5em;
    border: 1px solid #cfd6dd; border-radius: 4px; }
.has-live .live { display: none; }
html.cc-live .has-live .live { display: block; min-height: 200px; }
html.cc-live .has-live .png { display: none; }
figcaption .hint { color: #56616c; }
details.quiet { margin: 0.8em 0; font-size: 0.95em; }
details.quiet summary { cursor: pointer; color: #56616c; }
ul.files { columns: 18em; font-size: 0.86em; overflow-wrap: anywhere; }
"""


# --------------------------------------------------------------------------- helpers


def _e(text) -> str:
    """``text`` escaped for HTML text and for a quoted attribute (``& < > " '``): for a
    value escaped outside the assembly of markup (the page's head, the Markdown of a
    summary before its own few tags are put in). Markup is assembled with :func:`_html`."""
    return str(markupsafe.escape(text))


def _html(template: str, *args, **kwargs) -> str:
    """``template.format(...)`` with every argument escaped (markupsafe's ``Markup``): the
    one way a value reaches the page's markup. A value that is markup of ours already
    (:class:`markupsafe.Markup`, e.g. another ``_html``) is kept as it is."""
    return str(markupsafe.Markup(template).format(*args, **kwargs))


def _markup(html_text: str) -> markupsafe.Markup:
    """Markup this module made (escaped already): what :func:`_html` keeps as it is."""
    return markupsafe.Markup(html_text)


def _num(value) -> str:
    """A metric as shown: four significant digits; nan as '-'."""
    if value is None:
        return "-"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return _html("{}", value)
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
    """A relative link to a file of the folder (quoted, and starting with ``./``: a file
    named ``javascript:...`` is a file, not a scheme)."""
    return _html("./{}", urllib.parse.quote(rel))


#: What an anchor of the page's own (a constant of this module) may be.
_ANCHOR = re.compile(r"[a-z][a-z0-9-]*")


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


class _Sections:
    """The page's headings, anchored, as the contents list links to them."""

    def __init__(self):
        self.entries: list[tuple[int, str, str]] = []
        self._ids: set[str] = set()
        self._count = 0

    def new_id(self, prefix: str = "s") -> str:
        """An id of the page, derived from a counter (never from a name)."""
        self._count += 1
        return f"{prefix}{self._count}"

    def heading(self, title: str, level: int = 2, anchor: str | None = None) -> str:
        """``<h2 id=...>title <a href=#id>#</a></h2>``, listed in the contents. ``anchor``
        is one of the page's own constants (``metrics``, ``figures``...); a heading whose
        title comes from data gets a counter's id."""
        if anchor is not None and not _ANCHOR.fullmatch(anchor):
            raise ValueError(f"not an anchor of the page's own: {anchor!r}")
        ident = anchor if anchor is not None and anchor not in self._ids else self.new_id()
        self._ids.add(ident)
        self.entries.append((level, ident, title))
        return _html("<h{level} id=\"{ident}\">{title}<a class=\"anchor\" href=\"#{ident}\" "
                     "aria-label=\"link to this section\">#</a></h{level}>",
                     level=level, ident=ident, title=title)

    def contents(self) -> str:
        """The contents list: every h2, and after it, on its line, its h3."""
        if not self.entries:
            return ""
        items: list[tuple[str, list[str]]] = []
        for level, ident, title in self.entries:
            link = _html("<a href=\"#{}\">{}</a>", ident, title)
            if level == 2 or not items:
                items.append((link, []))
            else:
                items[-1][1].append(link)
        out = ["<nav class=\"contents\" aria-label=\"contents\"><h2>Contents</h2><ul>"]
        for link, subs in items:
            sub = (" <span class=\"sub\">(" + ", ".join(subs) + ")</span>") if subs else ""
            out.append(f"<li>{link}{sub}</li>")
        out.append("</ul></nav>")
        return "".join(out)


def _box(rows: Sequence[str]) -> list[str]:
    """A table in a box of its own that scrolls sideways when the window is narrower."""
    return ["<div class=\"box\">"] + list(rows) + ["</div>"]


def _page(title: str, header: Sequence[str], sections: _Sections,
          body: Sequence[str], scripts: str = "") -> str:
    """The whole page; ``scripts`` (the zoomable plots' BokehJS, data and script) go at
    the end of its body, after a first line that says, where scripts run, that the plots
    replace the PNGs."""
    live_class = ""
    if scripts:
        # matplotlib (under live_plots): heavy, loaded only for a page with figures.
        from .live_plots import LIVE_CLASS_JS
        live_class = LIVE_CLASS_JS + "\n"
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            + _html("<meta name=\"generator\" content=\"cam-cosim {}\">\n<title>{}</title>\n",
                    __version__, title)
            + f"<style>{_CSS}</style>\n</head>\n<body>\n"
            + live_class + "<main>\n"
            "<header>\n" + "\n".join(header) + "\n</header>\n" + sections.contents() + "\n"
            + "\n".join(body) + "\n</main>\n" + scripts + "</body>\n</html>\n")


def _write(out_dir: Path, text: str) -> Path:
    """Write the report next to the results with the one writer of result files
    (:func:`cam_cosim.safe_io.write_file`: a reader never sees half, a planted link is
    replaced, never written through)."""
    return write_file(out_dir / REPORT_FILE, text)


def _when(stamp: str | None, fallback: Path) -> str:
    """``2026-12-23 14:35 UTC``: an ISO time (UTC) a folder's files record, else the time
    ``fallback`` was last written."""
    when = None
    if isinstance(stamp, str):
        try:
            when = _dt.datetime.fromisoformat(stamp)
        except ValueError:
            when = None
    if when is None:
        try:
            when = _dt.datetime.fromtimestamp(fallback.stat().st_mtime, _dt.timezone.utc)
        except OSError:
            return "at an unknown time"
    if when.tzinfo is None:
        when = when.replace(tzinfo=_dt.timezone.utc)
    return f"{when.astimezone(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC"


def _title(name: str, description: str) -> str:
    """The page's title: the description's first sentence (what the scenario is), else
    the scenario's name."""
    first = " ".join(description.split("\n\n", 1)[0].split())
    match = re.match(r"(.{12,180}?[.:;])(\s|$)", first)
    sentence = (match.group(1) if match else first[:180]).rstrip(".:;")
    return sentence if sentence else name


def _header(kind: str, name: str, description: str, meta: str,
            paper: Paper | None, beside: str = "") -> list[str]:
    """What was run, when and with what; the paper (and what of it the page sets
    ``beside`` ours); the description as prose."""
    out = [_html("<p class=\"kind\">cam-cosim {} &middot; {}</p>", kind, name),
           _html("<h1>{}</h1>", _title(name, description)),
           _html("<p class=\"meta\">{}</p>", _markup(meta))]
    if paper is not None:
        out.append(_html("<p class=\"cite\">Reproduces {}{}.</p>", CITATION,
                         _markup(_html(": {}", beside)) if beside else ""))
    out += _description(description)
    return out


def _description(text: str) -> list[str]:
    """The scenario file's opening comment as paragraphs (its blank lines), not as the
    hard-wrapped block it is in the file."""
    paragraphs = [" ".join(p.split()) for p in re.split(r"\n\s*\n", text) if p.strip()]
    if not paragraphs:
        return []
    return (["<div class=\"description\">"] + [_html("<p>{}</p>", p) for p in paragraphs]
            + ["</div>"])


def _figure(out_dir: Path, path: Path, caption: str, ident: str,
            live: str | None = None) -> str:
    """One figure: an image that is a link to itself enlarged (``:target``), its close
    link, its caption and its file. ``live``: the markup of its interactive twin
    (:mod:`cam_cosim.output.live_plots`), which replaces the image where scripts run; the
    image stays where they do not."""
    rel = path.relative_to(out_dir).as_posix()
    data, why = _png_data(out_dir, rel)
    if data is None:
        img = _html("<p>({}: <a href=\"{}\">{}</a>)</p>", why, _markup(_href(rel)),
                    rel)
    else:
        img = _html("<a class=\"zoom\" href=\"#{ident}\" aria-label=\"enlarge: {caption}\">"
                    "<img src=\"data:image/png;base64,{data}\" alt=\"{caption}\" "
                    "data-file=\"{rel}\"></a>"
                    "<a class=\"close\" href=\"#at-{ident}\">close &times;</a>",
                    ident=ident, caption=caption, data=data, rel=rel)
    if live is not None:
        img = _html("<div class=\"png\">{}</div>{}", _markup(img),
                    _markup(live))
    return _html("<figure id=\"{ident}\"{cls}><span id=\"at-{ident}\"></span>{img}"
                 "<figcaption>{caption} <a href=\"{href}\">{rel}</a></figcaption></figure>",
                 ident=ident, cls=_markup(" class=\"has-live\"" if live else ""),
                 img=_markup(img), caption=caption,
                 href=_markup(_href(rel)), rel=rel)


def _figures(out_dir: Path, files: Iterable[Path], captions: Mapping[str, str],
             sections: _Sections, ordered: Sequence[str] = (),
             live: Mapping[str, str] | None = None) -> list[str]:
    """The figure gallery: captioned figures first, in the paper's order, then those of
    ``ordered``, then the rest by name; ``live``: file name -> the markup of its
    interactive twin."""
    files = [f for f in files if f.suffix.lower() == ".png"]
    by_name = {f.name: f for f in files}
    order = [n for n in captions if n in by_name]
    order += [n for n in ordered if n in by_name and n not in order]
    order += sorted(n for n in by_name if n not in order)
    if not order:
        return ["<p class=\"meta\">No figures in this folder (run without --no-plots to "
                "draw them).</p>"]
    live = live or {}
    out = ["<div class=\"figures\">"]
    for name in order:
        out.append(_figure(out_dir, by_name[name],
                           captions.get(name, name[:-4].replace("_", " ")),
                           sections.new_id("fig-"), live.get(name)))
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
            items.append(_html("<li><a href=\"{}\">{}</a> <span class=\"meta\">({})</span>"
                               "</li>", _markup(_href(rel)), rel, _size(size)))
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


def _markdown(text: str, sections: _Sections | None = None,
              skip_title: bool = False) -> list[str]:
    """The little Markdown our summaries use -- headings, pipe tables, paragraphs, bold,
    code -- as HTML (escaped first: nothing in the text becomes markup of its own).

    Headings become the page's sections (one level below the page's own, anchored and in
    its contents when ``sections`` is given); ``skip_title`` drops a first ``#`` heading
    that repeats the page's title. Tables are boxed (:func:`_box`).
    """
    def inline(s: str) -> str:
        s = _e(s)
        s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", s)

    out: list[str] = []
    table: list[list[str]] = []
    para: list[str] = []
    first_heading = True

    def flush():
        if table:
            head, rows = table[0], [r for r in table[1:]
                                    if not all(re.fullmatch(r":?-{2,}:?", c.strip() or "--")
                                               for c in r)]
            rows_html = ["<table><tr>" + "".join(f"<th>{inline(c)}</th>" for c in head)
                         + "</tr>"]
            for r in rows:
                rows_html.append("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r)
                                 + "</tr>")
            rows_html.append("</table>")
            out.extend(_box(rows_html))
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
            depth = len(s) - len(s.lstrip("#"))
            title = s.lstrip("#").strip()
            first, first_heading = first_heading, False
            if first and skip_title and depth == 1:
                continue   # the page's own title says it
            if sections is not None and depth <= 3:
                out.append(sections.heading(title, level=min(max(depth, 2), 3)))
            else:
                level = min(depth + 1, 4)
                out.append(f"<h{level}>{inline(title)}</h{level}>")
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


def _system_of(out_dir: Path, system: System | None) -> tuple[System | None, str]:
    """The system a report is about and its description: the one in memory when the run,
    sweep or tuning that wrote the folder passes it, else the folder's resolved scenario
    (``cam-cosim report DIR``)."""
    if system is None:
        return _load_system(out_dir)
    return system, leading_comment(system.source) if system.source is not None else ""


def _load_system(out_dir: Path, rel: str = RESOLVED_FILE) -> tuple[System | None, str]:
    """The system the folder's resolved scenario describes (parsed only: no FMU is built or
    opened) and its description; ``(None, "")`` when it cannot be read, or when it names a
    parameters file outside the folder (ours never names one: its values are inline)."""
    path, problem = folder_file(out_dir, rel, "resolved scenario")
    if problem is not None:
        return None, ""
    try:   # within bounds: depth, dotted keys, integers (fields.parse_toml_text)
        doc, problems = parse_toml_text(read_capped(path, "resolved scenario").decode("utf-8"))
    except (OSError, UnicodeDecodeError):
        return None, ""
    if problems:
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

    The paper's value is converted from its unit (``value.unit``) to ours when both are known
    units (:data:`cam_cosim.scenario.system.UNITS`); a ratio with a zero or missing value is
    nan.
    """
    paper = float(value.value)
    if value.unit in UNITS and our_unit in UNITS and value.signal is not None:
        paper *= (UNITS[our_unit] / UNITS[value.unit]) ** _unit_power(value.stat)
    try:
        ratio = float(ours) / paper if paper != 0.0 else math.nan
    except (TypeError, ValueError):
        ratio = math.nan
    return paper, ratio


def _far(ratio: float) -> bool:
    """Ours and the paper's differ by more than :data:`RATIO_BAND` times either way."""
    return ratio > 0 and math.isfinite(ratio) and not (1.0 / RATIO_BAND <= ratio
                                                       <= RATIO_BAND)


def _ratio(ratio: float, suffix: str = "") -> str:
    """A ratio as shown, marked when it is outside ``[1/2, 2]``."""
    if _far(ratio):
        return (f"<span class=\"far\" title=\"ours and the paper's differ by more than "
                f"{RATIO_BAND:g} times\">{_num(ratio)}{suffix}</span>")
    return f"{_num(ratio)}{suffix}"


def _source(value: PaperValue) -> str:
    """Where the paper gives a value, and whether it is derived."""
    how = derivation_text(value)
    return _html("{}{}", value.source,
                 _markup(_html("<br><span class=\"meta\">{}</span>", how)) if how else "")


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


def _cycling(entry: Mapping) -> list[str]:
    """The limit-cycle notes of one variant's torques (``"ctrl1.tau: limit cycle ..."``)."""
    torques = (entry.get("metrics") or {}).get("torques") or {}
    return [f"{signal}: {note}" for signal, torque in torques.items()
            if isinstance(torque, Mapping) and (note := limit_cycle_note(torque)) is not None]


def _flags(entry: Mapping) -> str:
    """Badges beside a variant's name: it limit-cycles (or rides its torque limit), it
    failed."""
    out = ""
    what = variant_flag(entry.get("metrics") or {})
    if what is not None:
        out += _html("<span class=\"flag\" title=\"{}\">{}</span>",
                     "; ".join(_cycling(entry)), what)
    if not entry.get("complete", True):
        out += _html("<span class=\"flag\">{}</span>", entry.get("status", "failed"))
    return out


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
            rows.append(_html(
                "<tr><td>{label}</td><td>{controller}</td>"
                "<td class=\"num\" data-paper=\"{metric}\" data-variant=\"{name}\" "
                "data-value=\"{paper_value}\">{shown}</td>"
                "<td>{source}</td><td>{variant}{flags}</td>"
                "<td class=\"num\" data-variant=\"{name}\" data-metric=\"{metric}\" "
                "data-value=\"{ours_value}\">{ours}</td>"
                "<td class=\"num\">{ratio}</td></tr>",
                label=label, controller=v.controller or "", metric=v.metric, name=name,
                paper_value=_data_value(v.value), shown=_markup(_num(shown)),
                source=_markup(_source(v)), variant=entry.get("label", name),
                flags=_markup(_flags(entry)), ours_value=_data_value(ours),
                ours=_markup(_num(ours)), ratio=_markup(_ratio(ratio))))
            count += 1
    rows.append("</table>")
    if not count:
        return ["<p class=\"meta\">The [paper] table gives no value for the variants "
                "of this run.</p>"]
    return _box(rows)


# --------------------------------------------------------------------------- run


#: The profile's roles, in its order.
_ROLES = ("plant", "references", "disturbance", "control")


def _role(inst) -> str:
    """An instance's role in the profile: its own ``role``, else its built-in FMU's."""
    return inst.role or builtin_role(inst.fmu) or "other"


def _params(parameters: Mapping) -> str:
    if not parameters:
        return "<span class=\"meta\">(defaults)</span>"
    return _html("<span class=\"params\">{}</span>", _markup(", ".join(
        _html("{} = {}", k, f"{v:.6g}" if isinstance(v, float) else v)
        for k, v in parameters.items())))


def _fmu_name(inst) -> str:
    return Path(inst.fmu).name if ("/" in inst.fmu or os.sep in inst.fmu) else inst.fmu


def _profile(system: System) -> list[str]:
    sim = system.simulation
    out = [_html("<p>Simulated {:g} to {:g} s, base step {:g} s, {} master, FMU set {}; "
                 "metrics window {}, errors in {}.</p>", sim.start, sim.stop, sim.step,
                 sim.algorithm, sim.fmus, _window(system.metrics.window),
                 system.metrics.unit_label)]
    rows = ["<table><tr><th>role</th><th>instance</th><th>FMU</th><th>step (s)</th>"
            "<th>parameters</th></tr>"]
    order = list(_ROLES)
    by_role = sorted(system.instances.items(),
                     key=lambda item: (order.index(_role(item[1]))
                                       if _role(item[1]) in order else len(order)))
    for name, inst in by_role:
        rows.append(_html("<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"num\">{:g}</td>"
                          "<td>{}</td></tr>", _role(inst), name, _fmu_name(inst),
                          sim.step * inst.rate, _markup(_params(inst.parameters))))
    rows.append("</table>")
    out += _box(rows)
    if system.events:
        out.append("<p>Events: " + "; ".join(
            _html("t = {:g} s: {} = {}", e.time, e.target, e.value) for e in system.events)
            + "</p>")
    return out


def _worst_ms(margins, name: str) -> tuple[float, bool] | None:
    """A variant's largest sensitivity peak over the joints and points of ``margins.json``
    (``cam-cosim run --margins``), and whether every loop was linear; None when it was not
    measured. The file is a folder's, read as data: whatever is not a finite number is
    left out."""
    entry = margins.get("variants", {}).get(name) if isinstance(margins, dict) else None
    if not isinstance(entry, dict):
        return None
    found = [(m.get("ms"), m.get("linear")) for joint, points in entry.items()
             if joint != "label" and isinstance(points, dict)
             for m in points.values() if isinstance(m, dict)]
    peaks = [float(ms) for ms, _ in found
             if isinstance(ms, (int, float)) and not isinstance(ms, bool)
             and math.isfinite(ms)]
    if not peaks:
        return None
    return max(peaks), all(linear is True for _, linear in found)


def _variants_table(system: System, summary: Mapping[str, Mapping],
                    margins=None) -> list[str]:
    """The variants, their status and slots; with ``margins`` (``margins.json``), each
    one's worst Ms beside them."""
    slots: list[str] = []
    for variant in system.variants.values():
        for n in variant.instances:
            if n not in slots:
                slots.append(n)
    head = "<th>worst Ms</th>" if margins is not None else ""
    out = ["<table><tr><th>variant</th><th>status</th><th>wall time (s)</th>" + head
           + "".join(_html("<th>{}</th>", s) for s in slots) + "</tr>"]
    for name, entry in summary.items():
        variant = system.variants.get(name)
        cells = []
        for s in slots:
            inst = (variant.instances.get(s) if variant is not None else None) \
                or system.instances.get(s)
            cells.append("<td>-</td>" if inst is None else
                         _html("<td><strong>{}</strong><br>{}</td>", _fmu_name(inst),
                               _markup(_params(inst.parameters))))
        if entry.get("complete"):
            status = "<span class=\"ok\">complete</span>"
        else:
            t = entry.get("failed_at_s")
            status = _html("<span class=\"failed\">{}{}</span>", entry.get("status", "failed"),
                           f" at t = {float(t):.6g} s" if t is not None else "")
        if margins is not None:
            worst = _worst_ms(margins, name)
            cells.insert(0, "<td class=\"num\">-</td>" if worst is None else _html(
                "<td class=\"num\">{}{}</td>", _markup(_num(worst[0])),
                "" if worst[1] else " (not linear)"))
        out.append(_html("<tr><td>{}{}<br><span class=\"meta\">{}</span></td><td>{}</td>"
                         "<td class=\"num\">{}</td>{}</tr>", entry.get("label", name),
                         _markup(_flags(entry)), name, _markup(status),
                         _markup(_num(entry.get("wall_time_s"))), _markup("".join(cells))))
    out.append("</table>")
    return _box(out)


def _limit_cycles(summary: Mapping[str, Mapping], sections: _Sections) -> list[str]:
    """The variants whose torques hold a limit cycle or ride their limit, said before any
    number of theirs."""
    rows = []
    for name, entry in summary.items():
        notes = _cycling(entry)
        if notes:
            rows.append(_html("<li><strong>{}</strong> ({}): {}</li>",
                              entry.get("label", name), name, "; ".join(notes)))
    if not rows:
        return []
    return [sections.heading("Limit cycles and saturated torques", anchor="limit-cycles"),
            "<div class=\"notice\"><p>These variants' torques are not smooth over the "
            "metrics window: they oscillate in a sustained, phase-coherent cycle, or ride "
            "their limit for a tenth of the window or more. Their errors measure that, "
            "not tracking, and rank nothing. Their columns and rows are flagged below."
            "</p><ul>" + "".join(rows)
            + "</ul></div>"]


def _signal_unit(summary: Mapping[str, Mapping], section: str, signal: str) -> str:
    """An error's own unit (or the run's), for its table's labels."""
    for e in summary.values():
        unit = (e.get("metrics") or {}).get(section, {}).get(signal, {}).get("unit")
        if unit:
            return unit
    return next((e.get("metrics", {}).get("unit") for e in summary.values()
                 if e.get("metrics")), "") or ""


def _metric_cell(name: str, metric: str, value, paper_value: PaperValue | None,
                 unit: str) -> str:
    paper = ""
    if paper_value is not None:
        shown, ratio = paper_ratio(value if value is not None else math.nan, paper_value,
                                   unit)
        paper = _html("<span class=\"paper\">paper {} ({})</span>", _markup(_num(shown)),
                      _markup(_ratio(ratio, "×")))
    return _html("<td class=\"num\" data-variant=\"{}\" data-metric=\"{}\" "
                 "data-value=\"{}\">{}{}</td>", name, metric, _data_value(value),
                 _markup(_num(value)), _markup(paper))


def _metrics_table(summary: Mapping[str, Mapping], section: str, signal: str,
                   paper_at: Mapping[tuple[str, str], PaperValue]) -> list[str]:
    """One signal's metrics: a metric per row, a variant per column (as in the terminal)."""
    keys = ERROR_METRICS if section == "errors" else TORQUE_METRICS
    unit = _signal_unit(summary, section, signal)
    names = [n for n, e in summary.items()
             if (e.get("metrics") or {}).get(section, {}).get(signal) is not None]
    rows = ["<table class=\"metrics\"><tr><th>metric</th>"
            + "".join(_html("<th class=\"variant\">{}{}<br><span class=\"meta\">{}</span></th>",
                            summary[n].get("label", n), _markup(_flags(summary[n])), n)
                      for n in names) + "</tr>"]
    for key, label in keys.items():
        cells = []
        for n in names:
            m = summary[n]["metrics"][section][signal]
            metric = f"{signal}.{key}"
            cells.append(_metric_cell(n, metric, m.get(key), paper_at.get((n, metric)),
                                      m.get("unit", unit)))
        rows.append(_html("<tr><th scope=\"row\">{}</th>{}</tr>", label.format(u=unit),
                          _markup("".join(cells))))
    rows.append("</table>")
    return _box(rows)


def _all_zero(summary: Mapping[str, Mapping], section: str, signal: str) -> bool:
    """Every metric of the signal is 0 (or NaN: does not apply) in every variant."""
    values = [x for e in summary.values()
              for k, x in ((e.get("metrics") or {}).get(section, {}).get(signal) or {}).items()
              if k not in ("unit", "window")]
    numbers = [x for x in values if isinstance(x, (int, float)) and not isinstance(x, bool)]
    return (len(numbers) == len(values) and any(x == 0 for x in numbers)
            and all(x == 0 or math.isnan(x) for x in numbers))


def _metrics_tables(summary: Mapping[str, Mapping], paper: Paper | None,
                    sections: _Sections) -> list[str]:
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
    quiet: list[str] = []   # the tables of signals that are zero throughout
    quiet_names: list[str] = []
    for section in ("errors", "torques"):
        what = "error" if section == "errors" else "torque, N m"
        for s in signals[section]:
            table = _metrics_table(summary, section, s, paper_at)
            if _all_zero(summary, section, s):
                quiet += [_html("<h4>{} ({})</h4>", s, what)] + table
                quiet_names.append(f"{s} ({what})")
                continue
            out.append(sections.heading(f"{s} ({what})", level=3))
            out += table
    if quiet:
        out += [_html("<details class=\"quiet\"><summary>{}: every metric is 0 (or does not "
                      "apply) in every variant; their tables</summary>", ", ".join(quiet_names))] \
            + quiet + ["</details>"]
    if not out:
        return ["<p class=\"meta\">No metrics (no variant recorded a row, or the scenario "
                "has no [metrics]).</p>"]
    return out


def _omitted(plots: Path) -> list[str]:
    """One line naming the figures not drawn, and why
    (:data:`cam_cosim.output.plots.OMITTED_FILE`)."""
    if not plots.is_dir():
        return []
    # matplotlib (under plots): heavy, loaded only for a folder with figures.
    from .plots import OMITTED_FILE
    doc = _read_json(plots.parent, f"{plots.name}/{OMITTED_FILE}")
    items = doc.get("omitted") if isinstance(doc, dict) else None
    if not isinstance(items, list):
        return []
    by_reason: dict[str, list[str]] = {}
    for item in items:
        if isinstance(item, dict) and isinstance(item.get("reason"), str):
            signals = by_reason.setdefault(item["reason"], [])
            what = str(item.get("signal", item.get("figure", "?")))
            if "window" in str(item.get("figure", "")):
                what = f"{what} (error window)"
            if what not in signals:
                signals.append(what)
    if not by_reason:
        return []
    return ["<p class=\"meta\">Not drawn: " + "; ".join(
        _html("{}: {}", ", ".join(signals), reason) for reason, signals in by_reason.items())
        + ".</p>"]


# --------------------------------------------------------------------------- checking documents
# A results folder is input too: a metrics.json (or sweep.json, tune.json, summary.json) of
# the wrong shape is one clean message naming the file and each key, never a traceback.

_NUMBER = (int, float)
_TEXT = (str,)
_NONE = (type(None),)
_TABLE = (dict,)

#: sweep.json and tune.json: the keys the report reads -> the types allowed ("*": every
#: entry of a table). (metrics.json: cam_cosim.state_files.MetricsDocument.)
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
    """The folder's ``metrics.json``, checked against its declared schema
    (:class:`cam_cosim.state_files.MetricsDocument`).

    Raises
    ------
    UsageError
        If it is missing, not JSON, or of the wrong shape (each key named).
    """
    doc = _read_json(out_dir, "metrics.json", required=True)
    check_document(out_dir / "metrics.json", doc, MetricsDocument)
    return doc


def _failed(summary: Mapping[str, Mapping], sections: _Sections) -> list[str]:
    failed = {n: e for n, e in summary.items() if not e.get("complete")}
    if not failed:
        return []
    out = [sections.heading("Failed or interrupted variants", anchor="failed")]
    for n, e in failed.items():
        t = e.get("failed_at_s")
        at = f" at t = {float(t):.6g} s" if t is not None else ""
        out.append(_html("<p><strong>{}</strong> ({}): <span class=\"failed\">{}{}</span>; "
                         "the rows recorded up to it are kept.</p>", e.get("label", n), n,
                         e.get("status", "failed"), at))
        out.append(_html("<div class=\"error\">{}</div>", e.get("error") or "unknown error"))
    return out


def _unwritten(summary: Mapping[str, Mapping], sections: _Sections) -> list[str]:
    """The variants whose CSV could not be written (``csv_error`` in metrics.json)."""
    missing = {n: e for n, e in summary.items() if e.get("csv_error")}
    if not missing:
        return []
    out = [sections.heading("Files not written", anchor="not-written")]
    for n, e in missing.items():
        out.append(_html("<p><strong>{}</strong> ({}): its CSV is absent; its metrics, "
                         "computed from the run, are below.</p>", e.get("label", n), n))
        out.append(_html("<div class=\"error\">{}</div>", e["csv_error"]))
    return out


def _made_with(version) -> str:
    """``cam-cosim 0.1.0`` (and this page's version when it differs)."""
    shown = version if isinstance(version, str) and version else "an unknown version"
    mine = "" if version == __version__ else _html(" (this page by cam-cosim {})", __version__)
    return _html("cam-cosim {}{}", shown, _markup(mine))


def _folder_figures(out_dir: Path, summary: Mapping[str, Mapping], system: System) -> list:
    """The figures of a run drawn again from its folder's CSVs (``cam-cosim report DIR``):
    each variant's CSV that metrics.json names, read if it is a regular file of the
    folder; the legend labels as the run gave them (a failed run's says so)."""
    results, labels = {}, {}
    for name, entry in summary.items():
        csv = entry.get("csv")
        path, problem = folder_file(out_dir, csv, "results CSV") if isinstance(csv, str) \
            else (None, "none")
        if problem is not None:
            continue
        try:
            data, _, _ = read_csv(path)
        except ValueError:
            continue
        if len(data):
            results[name] = data
        label = str(entry.get("label") or name)
        if not entry.get("complete", True):
            mark = "INTERRUPTED" if entry.get("status") == "interrupted" else "FAILED"
            t = entry.get("failed_at_s")
            label += f" ({mark} at t = {float(t):.6g} s)" if t is not None else f" ({mark})"
        labels[name] = label
    if not results:
        return []
    paper = system.paper
    # matplotlib (under plots): heavy, loaded only for a folder with figures.
    from .plots import figure_specs
    return figure_specs(results, system.metrics, labels, system.plots,
                        paper.captions() if paper is not None else None)


def run_report(out_dir: str | os.PathLike, system: System | None = None,
               figures: Sequence | None = None) -> Path:
    """Write ``report.html`` of a ``run`` results folder.

    Parameters
    ----------
    out_dir : path-like
        A folder written by ``cam-cosim run`` (``metrics.json``, ``scenario.resolved.toml``,
        ``plots/``...).
    system : System, optional
        The system the run ran (the writer of the folder has it); None reads it from the
        folder's ``scenario.resolved.toml`` (``cam-cosim report DIR``).
    figures : sequence, optional
        ``(file name, figure)`` of :func:`cam_cosim.output.plots.figure_specs`, as the run
        drew them; None draws them again from the folder's CSVs. The time-trace figures
        whose PNG the folder holds get a zoomable plot.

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
    system, description = _system_of(out_dir, system)
    paper = system.paper if system is not None else None
    name = doc.get("scenario") or (system.name if system is not None else out_dir.name)
    meta = _html("Run finished {} with {}; {} variant(s); in <code>{}</code>. Reproduce with "
                 "<code>cam-cosim run scenario.resolved.toml</code> in this folder.",
                 _when(doc.get("finished_utc"), out_dir / "metrics.json"),
                 _markup(_made_with(doc.get("cam_cosim_version"))), len(summary), out_dir)
    has_paper = paper is not None and any(v.signal is not None for v in paper.values)
    sections = _Sections()
    body = (_failed(summary, sections) + _unwritten(summary, sections)
            + _limit_cycles(summary, sections))
    if has_paper:
        body.append(sections.heading("Against the paper", anchor="against-the-paper"))
        body.append("<p class=\"meta\">The paper's values from the scenario's [paper] table, "
                    "each with where the paper gives it, beside ours; the paper's value in "
                    f"our unit. Ratios outside [1/{RATIO_BAND:g}, {RATIO_BAND:g}] are "
                    "highlighted.</p>")
        body += _paper_rows(paper, summary)
    body.append(sections.heading("Metrics", anchor="metrics"))
    body.append(f"<p class=\"meta\">Over the window {_window(doc.get('window_s'))} "
                "(an error with its own window says so in the scenario), as in "
                "metrics.json; torques in N m. A settling time is \"not settled\" when the "
                "response leaves the band at the end, or enters it only in the last 5 % of "
                "the run.</p>")
    body += _metrics_tables(summary, paper, sections)
    body.append(sections.heading("Figures", anchor="figures"))
    plots = out_dir / "plots"
    captions = paper.captions() if paper is not None else {}
    order = []
    files = sorted(plots.glob("*.png")) if plots.is_dir() else []
    files += sorted(out_dir.glob("*.png"))
    drawn = {f.relative_to(out_dir).as_posix() for f in files}
    live = None
    if drawn:
        # matplotlib (under plots and live_plots): heavy, loaded only for a folder with
        # figures (run --no-plots loads none of it).
        from .live_plots import live_plots
        from .plots import run_figure_names
        if system is not None:
            order = run_figure_names(system.metrics, system.plots)
        if figures is None and system is not None:
            figures = _folder_figures(out_dir, summary, system)
        live = live_plots([(n, f) for n, f in figures or () if f"plots/{n}" in drawn])
    body += _omitted(plots) + _figures(out_dir, files, captions, sections, order,
                                       live.divs if live is not None else None)
    margins = _read_json(out_dir, "margins/margins.json")   # cam-cosim run --margins
    if isinstance(margins, dict):
        body += [sections.heading("Stability margins", anchor="margins"),
                 margins_section(margins, out_dir, "margins", html=_html, embed=_png_data)]
    if system is not None:
        body.append(sections.heading("Variants", anchor="variants"))
        body += _variants_table(system, summary,
                                margins if isinstance(margins, dict) else None)
        body.append(sections.heading("Profile", anchor="profile"))
        body += _profile(system)
    body.append(sections.heading("Files", anchor="files"))
    body += _files(out_dir)
    header = _header("run", name, description, meta, paper if has_paper else None,
                     "the paper's values are set beside ours, its captions on our figures")
    return _write(out_dir, _page(f"{name}: cam-cosim results", header, sections, body,
                                 live.scripts if live is not None else ""))


# --------------------------------------------------------------------------- sweep, tune


def _folder(out_dir: Path, settings_file: str, system: System | None):
    """A sweep's or tuning's settings file, checked, and the scenario it ran (``system``, or
    from the folder's resolved scenario; None in a folder of an older version, which has
    none): ``(settings, source, system, description, name)``."""
    settings = _read_json(out_dir, settings_file, required=True)
    _check_document(out_dir / settings_file, settings, _SETTINGS_SCHEMA)
    source = Path(str(settings.get("scenario") or ""))
    system, description = _system_of(out_dir, system)
    return settings, source, system, description, (system.name if system is not None
                                                    else source.stem)


def _finished(out_dir: Path, doc: Mapping | None, file: str) -> str:
    """``finished 2026-12-23 14:35 UTC with cam-cosim 0.1.0`` of a sweep or tuning."""
    doc = doc or {}
    return _html("finished {} with {}", _when(doc.get("finished_utc"), out_dir / file),
                 _markup(_made_with(doc.get("cam_cosim_version"))))


def sweep_captions(files: Sequence[str], settings: Mapping | None = None) -> dict[str, str]:
    """The captions the sweep page gives its figures (file name -> caption; the figures of
    :mod:`cam_cosim.tuning.sweeps`).

    Parameters
    ----------
    files : sequence of str
        The figure files of the folder's ``plots/``.
    settings : mapping, optional
        ``sweep.json`` (its ``rank_by`` and ``points``).
    """
    settings = settings or {}
    rank_by = settings.get("rank_by", "rmse")
    n = settings.get("points")
    score = f"score: the sum of {rank_by} over the error signals, lower is better"
    out = {
        "boxplot.png": f"Box plot of each variant's score over the {n or ''} points".replace(
            "  ", " ") + " (box: first to third quartile, line: median, whiskers: 1.5 "
                         f"times the box; {score})",
        "heatmap_points.png": f"Heat map of the score at every point and variant ({score})",
        "heatmap_best.png": "Heat map of the best variant at each grid point",
        "heatmap_target_distance.png": "Heat map of the distance to the [sweep] target "
                                       "over the two axes that move it most",
        "score.png": f"The score along the grid ({score})",
    }
    for name in files:
        if name.startswith("heatmap_") and name not in out:
            out[name] = f"Heat map of the score of {name[8:-4]} over the grid ({score})"
    return {name: out[name] for name in files if name in out}


def sweep_report(out_dir: str | os.PathLike, system: System | None = None) -> Path:
    """Write ``report.html`` of a ``sweep`` folder (``sweep.json``, ``summary.md``,
    ``plots/``); ``system`` as for :func:`run_report`.

    Returns
    -------
    Path

    Raises
    ------
    UsageError
        If the folder holds no ``sweep.json``.
    """
    out_dir = Path(out_dir)
    settings, source, system, description, name = _folder(out_dir, "sweep.json", system)
    summary = _folder_text(out_dir, "summary.md")
    done = summary is not None
    meta = _html("Sweep of <code>{}</code>: {} points of {} for the variants {}, ranked by "
                 "{}; {}; in <code>{}</code>.", source, settings.get("points"),
                 ", ".join(settings.get("names") or []) or "-",
                 ", ".join(settings.get("variants") or []), settings.get("rank_by"),
                 _markup(_finished(out_dir, _read_json(out_dir, "summary.json"),
                                   "summary.md")) if done else "not finished", out_dir)
    sections = _Sections()
    body: list[str] = []
    if done:
        body += _markdown(summary, sections, skip_title=True)
    else:
        body.append("<p class=\"failed\">No summary.md yet: the sweep did not finish "
                    "(continue it with --resume).</p>")
    body.append(sections.heading("Figures", anchor="figures"))
    plots = out_dir / "plots"
    files = sorted(plots.glob("*.png")) if plots.is_dir() else []
    captions = sweep_captions([f.name for f in files], settings)
    body += _figures(out_dir, files, captions, sections)
    body.append(sections.heading("Files", anchor="files"))
    body += _files(out_dir)
    header = _header("sweep", name, description, meta,
                     system.paper if system is not None else None)
    return _write(out_dir, _page(f"sweep {name}: cam-cosim", header, sections, body))


def _tune_paper(paper: Paper, summary: Mapping) -> list[str]:
    """The paper's best objectives beside ours, for the algorithms this tuning ran."""
    ran = summary.get("algorithms") or {}
    rows = ["<table class=\"paper-table\"><tr><th>algorithm</th><th>paper</th>"
            "<th>source</th><th>ours (best of runs)</th><th>ours / paper</th></tr>"]
    for v in paper.values:
        if v.metric != "objective" or v.algorithm not in ran:
            continue
        ours = ran[v.algorithm].get("best")
        _, ratio = paper_ratio(ours if ours is not None else math.nan, v, None)
        rows.append(_html("<tr><td>{algorithm}</td><td class=\"num\" "
                          "data-paper=\"objective\" data-value=\"{paper_value}\">"
                          "{paper}</td><td>{source}</td>"
                          "<td class=\"num\" data-metric=\"objective\" "
                          "data-algorithm=\"{algorithm}\" "
                          "data-value=\"{ours_value}\">{ours}</td>"
                          "<td class=\"num\">{ratio}</td></tr>",
                          algorithm=v.algorithm, paper_value=_data_value(v.value),
                          paper=_markup(_num(v.value)), source=_markup(_source(v)),
                          ours_value=_data_value(ours), ours=_markup(_num(ours)),
                          ratio=_markup(_ratio(ratio))))
    rows.append("</table>")
    others = sorted({v.algorithm for v in paper.values
                     if v.metric == "objective" and v.algorithm not in ran})
    note = ([_html("<p class=\"meta\">The paper also gives {}, not run here.</p>",
                   ", ".join(others))] if others else [])
    return (_box(rows) if len(rows) > 2 else []) + note


def tune_report(out_dir: str | os.PathLike, system: System | None = None) -> Path:
    """Write ``report.html`` of a ``tune`` folder (``tune.json``, ``summary.json``,
    ``report.md``, ``convergence.png``); ``system`` as for :func:`run_report`.

    Returns
    -------
    Path

    Raises
    ------
    UsageError
        If the folder holds no ``tune.json``.
    """
    out_dir = Path(out_dir)
    settings, source, system, description, name = _folder(out_dir, "tune.json", system)
    summary = _read_json(out_dir, "summary.json")
    if summary is not None:
        _check_document(out_dir / "summary.json", summary, _TUNE_SUMMARY_SCHEMA)
    paper = system.paper if system is not None else None
    algorithms = list((summary or {}).get("algorithms") or settings.get("algorithms") or [])
    meta = _html("Tuning of <code>{}</code> with {}; {}; in <code>{}</code>.", source,
                 ", ".join(algorithms) or "-",
                 _markup(_finished(out_dir, summary, "summary.json")) if summary is not None
                 else "not finished", out_dir)
    sections = _Sections()
    body: list[str] = []
    objectives = [v for v in (paper.values if paper is not None else ())
                  if v.metric == "objective"]
    if summary is not None and objectives:
        body.append(sections.heading("Against the paper", anchor="against-the-paper"))
        body += _tune_paper(paper, summary)
    report_md = _folder_text(out_dir, "report.md")
    if report_md is not None:
        body += _markdown(report_md, sections, skip_title=True)
    else:
        body.append("<p class=\"failed\">No report.md yet: the tuning did not finish "
                    "(continue it with --resume).</p>")
    body.append(sections.heading("Figures", anchor="figures"))
    caption = convergence_caption(paper, algorithms)
    body += _figures(out_dir, sorted(out_dir.glob("*.png")),
                     {"convergence.png": caption}, sections, ("convergence.png",))
    body.append(sections.heading("Files", anchor="files"))
    body += _files(out_dir)
    header = _header("tune", name, description, meta, paper if objectives else None,
                     "the paper's best objectives are set beside ours")
    return _write(out_dir, _page(f"tuning {name}: cam-cosim", header, sections, body))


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


def write_report(out_dir: str | os.PathLike, system: System | None = None,
                 figures: Sequence | None = None) -> Path:
    """Write (or rebuild) ``report.html`` of a results folder of any kind; ``system`` as
    for :func:`run_report` (None: from the folder's files, ``cam-cosim report DIR``).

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
    if kind == "run":
        return run_report(out_dir, system, figures)
    return {"sweep": sweep_report, "tune": tune_report}[kind](out_dir, system)
