"""Zoomable time traces for ``report.html``: each time-trace figure of a run
(:class:`cam_cosim.output.plots.TraceFigure`: angles, errors, torques, the flight's
groups) as a Bokeh plot that can be zoomed and panned down to the single recorded samples
(the rows of the variant's CSV), beside its PNG.

The page stays one offline file: BokehJS is inlined (only its core, ``bokeh.min.js``:
no widgets, tables, WebGL or MathJax), and the plots' samples are in the page too. Where
scripts run, the plot replaces the PNG; where they do not, the PNG is what shows.

How the samples get into the page at a bounded size (docs/performance.md has the
figures): every distinct array (a time column, a trace in the unit of its axis) is stored
once, however many plots draw it, as integers on a grid of :data:`VALUE_BITS` (values) or
:data:`TIME_BITS` (time) bits over its own range (a step of 1e-6 of its half-range for
values), twice differenced and zlib-compressed, then base64; the page's own small script
(:data:`_GLUE_JS`) decodes them with the browser's ``DecompressionStream``. The plots
start empty; on load and after every zoom or pan the script gives each line the samples
of the visible time window, or, when the window holds more samples than the plot has
pixel columns, each column's minimum and maximum (the decimation
:func:`cam_cosim.output.plots.decimate` does for the PNG): a ripple keeps its envelope at
every zoom, and single samples are drawn once the window is narrow enough.

Every string that reaches the page goes through Bokeh's document JSON, which Bokeh
HTML-escapes (``</script>`` in a variant's label is text); the data script holds only
numbers and names this module makes (``cc-src-3``), and is JSON with ``<``, ``>`` and
``&`` written as ``\\u003c``... all the same.
"""

from __future__ import annotations

import base64
import hashlib
import importlib.util
import json
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.colors import to_hex

from .plots import TraceFigure, legend_columns

__all__ = ["LivePlots", "live_plots", "encode_array", "decode_array", "VALUE_BITS",
           "TIME_BITS", "PIXEL_COLUMNS"]

#: Values are stored on a grid of 2**VALUE_BITS steps per half-range of their array
#: (1e-6 of it: far below what any zoom of a plot shows).
VALUE_BITS = 20
#: Time is stored finer (at 35 s, a step of 0.26 µs: a recorded instant is exact to
#: far below the record interval).
TIME_BITS = 26
#: The pixel columns a plot is decimated to (its PNG's width): above 2x as many samples
#: in the visible window, each column shows its min and max.
PIXEL_COLUMNS = 1400

_PANEL_HEIGHT = 170   # px, one panel of a stacked figure
_SINGLE_HEIGHT = 330  # px, a figure of one panel


def encode_array(values: np.ndarray, bits: int) -> dict:
    """One array as the page stores it.

    Parameters
    ----------
    values : numpy.ndarray
        The samples (float); NaN and infinities are kept (their indices listed).
    bits : int
        The grid: ``2**bits`` steps from the middle of the array's range to its end.

    Returns
    -------
    dict
        ``{"n", "offset", "step", "data", "nan"}``: sample ``i`` is
        ``offset + step * q[i]``, where ``q`` is ``data`` (base64 of zlib of little-endian
        int32) summed twice; ``nan`` lists ``[index, value]`` of the non-finite samples.
    """
    a = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(a)
    special = [[int(i), str(a[i])] for i in np.flatnonzero(bad)]
    if bad.any():
        a = a.copy()
        a[bad] = 0.0
    lo, hi = (float(a.min()), float(a.max())) if len(a) else (0.0, 0.0)
    offset = (lo + hi) / 2.0
    half = (hi - lo) / 2.0
    step = half * 2.0 ** -bits if half > 0 else 1.0
    q = np.rint((a - offset) / step).astype(np.int64)
    d2 = np.diff(np.diff(q, prepend=0), prepend=0).astype("<i4")
    return {"n": int(len(a)), "offset": offset, "step": step, "nan": special,
            "data": base64.b64encode(zlib.compress(d2.tobytes(), 6)).decode("ascii")}


def decode_array(item: dict) -> np.ndarray:
    """The samples of :func:`encode_array`'s ``item`` (what the page's script computes)."""
    d2 = np.frombuffer(zlib.decompress(base64.b64decode(item["data"])), dtype="<i4")
    q = np.cumsum(np.cumsum(d2.astype(np.int64)))
    out = item["offset"] + item["step"] * q.astype(np.float64)
    for i, v in item["nan"]:
        out[i] = float(v)
    return out


class _Store:
    """Distinct arrays, each stored once (by content)."""

    def __init__(self):
        self.items: list[dict] = []
        self._index: dict[bytes, int] = {}

    def add(self, values: np.ndarray, bits: int) -> int:
        a = np.ascontiguousarray(values, dtype=np.float64)
        key = hashlib.blake2b(a.tobytes(), digest_size=16).digest() + bytes([bits])
        if key not in self._index:
            self._index[key] = len(self.items)
            self.items.append(encode_array(a, bits))
        return self._index[key]


@dataclass
class LivePlots:
    """The zoomable plots of a page.

    Attributes
    ----------
    divs : dict
        Figure file name -> the markup of its plot (goes where its PNG is).
    scripts : str
        BokehJS, the plots' document, their samples and the script that feeds them
        (goes at the end of the page's body).
    """

    divs: dict[str, str]
    scripts: str


def _color(c) -> str:
    return to_hex(c) if c is not None else "#1f77b4"


def _entry(spec: TraceFigure, k: int, store: _Store) -> dict:
    """One figure as the page's script builds it: its panels, their lines (the indices
    of their time and value arrays in ``store``) and their labels."""
    t_lo = min(float(tr.t[0]) for p in spec.panels for tr in p.traces if len(tr.t))
    t_hi = max(float(tr.t[-1]) for p in spec.panels for tr in p.traces if len(tr.t))
    if not t_hi > t_lo:
        t_hi = t_lo + 1.0
    panels, labels = [], []
    for panel in spec.panels:
        lines = []
        for tr in sorted(panel.traces, key=lambda tr: tr.depth):
            own = tr.label == panel.tag   # named in its panel's corner, not the legend
            if not own and tr.label not in labels:
                labels.append(tr.label)
            lines.append({"label": None if own else tr.label, "color": _color(tr.color),
                          "width": max(1.0, 1.3 * tr.width), "dashed": bool(tr.dashed),
                          "t": store.add(tr.t, TIME_BITS), "y": store.add(tr.y, VALUE_BITS)})
        panels.append({"ylabel": panel.ylabel if panel.ylabel is not None else spec.ylabel,
                       "tag": panel.tag,
                       "tag_color": _color(panel.tag_color) if panel.tag else None,
                       "lines": lines})
    return {"target": f"cc-live-{k}", "title": spec.title, "x": [t_lo, t_hi],
            "shade": list(spec.shade) if spec.shade is not None else None,
            "same_scale": bool(spec.same_scale and not spec.single),
            "height": _SINGLE_HEIGHT if len(spec.panels) == 1 else _PANEL_HEIGHT,
            # as many columns as fit about 110 characters (the PNG's rule, wider)
            "legend_columns": legend_columns([len(x) for x in labels], 110) if labels else 1,
            "panels": panels}


def _script_json(doc) -> str:
    """JSON that is safe inside ``<script type="application/json">``: ``<``, ``>`` and
    ``&`` as ``\\u003c``... (a ``</script>`` in a label stays text)."""
    return (json.dumps(doc, separators=(",", ":")).replace("<", "\\u003c")
            .replace(">", "\\u003e").replace("&", "\\u0026"))


def _bokeh_js() -> str | None:
    """BokehJS's core and its JavaScript API, inlined (None when Bokeh is not installed).
    Read from the installed bokeh package's files, without importing it."""
    found = importlib.util.find_spec("bokeh")
    if found is None or found.origin is None:
        return None
    folder = Path(found.origin).parent / "server" / "static" / "js"
    parts = []
    for name in _BOKEH_FILES:
        try:
            text = (folder / name).read_text(encoding="utf-8")
        except OSError:
            return None
        # (neither file holds one; a script must not, or the page's markup would end it)
        parts.append("<script>\n" + re.sub(r"</(script)", r"<\\/\1", text, flags=re.I)
                     + "\n</script>")
    return "\n".join(parts)


#: BokehJS's files the page inlines: the core, and the API that builds plots in the page.
_BOKEH_FILES = ("bokeh.min.js", "bokeh-api.min.js")


def live_plots(figures: Sequence[tuple[str, TraceFigure]]) -> LivePlots | None:
    """The zoomable plots of these figures (file name -> :class:`TraceFigure`); None when
    there is none (or Bokeh is not installed).

    Returns
    -------
    LivePlots or None
    """
    figures = [(name, spec) for name, spec in figures if isinstance(spec, TraceFigure)
               and any(len(tr.t) > 1 for p in spec.panels for tr in p.traces)]
    if not figures:
        return None
    bokeh = _bokeh_js()
    if bokeh is None:
        return None
    store, entries, markup = _Store(), [], {}
    for k, (name, spec) in enumerate(figures):
        entry = _entry(spec, k, store)
        entries.append(entry)
        rows = -(-sum(1 for p in entry["panels"] for ln in p["lines"] if ln["label"])
                 // entry["legend_columns"])
        height = entry["height"] * len(entry["panels"]) + 22 * rows
        markup[name] = (f"<div class=\"live\" id=\"{entry['target']}\" "
                        f"style=\"min-height: {height:d}px\"></div>")
    data = {"columns": PIXEL_COLUMNS, "arrays": store.items, "figures": entries}
    scripts = (bokeh + "\n<script type=\"application/json\" id=\"cc-live-data\">"
               + _script_json(data) + "</script>\n<script>" + _GLUE_JS + "</script>\n")
    return LivePlots(markup, scripts)


#: Set first in the page's body: where scripts run, the plots replace the PNGs (CSS).
LIVE_CLASS_JS = ("<script>if (window.DecompressionStream) "
                 "document.documentElement.classList.add('cc-live');</script>")

# The page's own script: decode the samples, then feed each line the visible window's
# samples (or each pixel column's min and max) on load and after every zoom or pan. The
# plotting itself is Bokeh's.
_GLUE_JS = r"""
(function () {
  "use strict";
  const root = document.documentElement;
  if (!root.classList.contains("cc-live")) return;
  const spec = JSON.parse(document.getElementById("cc-live-data").textContent);
  const arrays = new Map();
  async function decode(k) {
    if (!arrays.has(k)) arrays.set(k, (async () => {
      const item = spec.arrays[k];
      const text = atob(item.data);
      const bytes = new Uint8Array(text.length);
      for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
      const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
      const q = new Int32Array(await new Response(stream).arrayBuffer());
      const out = new Float64Array(q.length);
      let d = 0, v = 0;
      for (let i = 0; i < q.length; i++) {
        d += q[i]; v += d; out[i] = item.offset + item.step * v;
      }
      for (const [i, s] of item.nan) out[i] = Number(s);
      return out;
    })());
    return arrays.get(k);
  }
  function lower(t, x) {
    let lo = 0, hi = t.length;
    while (lo < hi) { const m = (lo + hi) >> 1; if (t[m] < x) lo = m + 1; else hi = m; }
    return lo;
  }
  function view(t, y, start, end, columns) {
    const i0 = Math.max(0, lower(t, start) - 1), i1 = Math.min(t.length, lower(t, end) + 1);
    const n = i1 - i0;
    if (n <= 2 * columns) return {x: t.slice(i0, i1), y: y.slice(i0, i1)};
    const xs = [t[i0]], ys = [y[i0]], per = n / columns;
    for (let c = 0; c < columns; c++) {
      const a = i0 + Math.floor(c * per), b = i0 + Math.floor((c + 1) * per);
      let lo = a, hi = a;
      for (let i = a + 1; i < b; i++) { if (y[i] < y[lo]) lo = i; if (y[i] > y[hi]) hi = i; }
      const first = Math.min(lo, hi), second = Math.max(lo, hi);
      xs.push(t[first]); ys.push(y[first]);
      if (second !== first) { xs.push(t[second]); ys.push(y[second]); }
    }
    xs.push(t[i1 - 1]); ys.push(y[i1 - 1]);
    return {x: Float64Array.from(xs), y: Float64Array.from(ys)};
  }
  const live = {figures: {}, shown: {}, pending: new Set()};
  const byTarget = {};
  for (const f of spec.figures) byTarget[f.target] = f;
  live.redraw = function (name) {
    if (!live.figures[name] || live.pending.has(name)) return;
    live.pending.add(name);
    requestAnimationFrame(() => { live.pending.delete(name); live.draw(name); });
  };
  live.draw = function (name) {
    const f = live.figures[name];
    for (const [source, t, y] of f.lines)
      source.data = view(t, y, f.range.start, f.range.end, f.columns);
  };
  // One figure with BokehJS's own API: its panels stacked on one shared time axis.
  function build(f) {
    const plt = Bokeh.Plotting;
    const x_range = new Bokeh.Range1d({start: f.x[0], end: f.x[1], bounds: [f.x[0], f.x[1]]});
    const shared_y = f.same_scale ? new Bokeh.DataRange1d() : null;
    const lines = [], items = new Map(), plots = [];
    f.panels.forEach((panel, i) => {
      const last = i === f.panels.length - 1;
      const p = plt.figure({
        x_range: x_range, y_range: shared_y || new Bokeh.DataRange1d(),
        height: f.height, sizing_mode: "stretch_width", min_border_left: 60,
        tools: "xpan,xbox_zoom,box_zoom,xwheel_zoom,reset,save", active_drag: "xbox_zoom",
        toolbar_location: i === 0 ? "above" : null,
        x_axis_label: last ? "time (s)" : "", y_axis_label: panel.ylabel || ""});
      if (i === 0) p.title.text = f.title;
      p.yaxis.axis_label_text_font_size = "11px";
      if (!last) p.xaxis.major_label_text_font_size = "0px";
      if (f.shade) p.add_layout(new Bokeh.BoxAnnotation({
        left: f.shade[0], right: f.shade[1], fill_color: "#d9d9d9", fill_alpha: 0.45,
        line_alpha: 0, level: "underlay"}));
      for (const line of panel.lines) {
        const source = new Bokeh.ColumnDataSource({data: {x: [], y: []}});
        const r = p.line({field: "x"}, {field: "y"}, {
          source: source, line_color: line.color, line_width: line.width,
          line_dash: line.dashed ? "dashed" : "solid"});
        lines.push([source, line.t, line.y]);
        if (line.label !== null) {
          if (!items.has(line.label)) items.set(line.label, []);
          items.get(line.label).push(r);
        }
      }
      if (panel.tag) p.add_layout(new Bokeh.Label({
        x: 6, y: 6, x_units: "screen", y_units: "screen", text: panel.tag,
        text_font_size: "11px", text_color: panel.tag_color,
        background_fill_color: "white", background_fill_alpha: 0.75}));
      plots.push(p);
    });
    if (items.size) {
      // The legend sits below the last panel; a line of the other panels is shown in it
      // by a sample line of that panel (no data), which hides and shows them all.
      const last = plots[plots.length - 1];
      const own = new Set(last.renderers);
      const legend_items = [...items].map(([label, rs]) => {
        let shown = rs.find(r => own.has(r));
        if (shown === undefined) {
          const g = rs[0].glyph;
          shown = last.line([NaN], [NaN], {line_color: g.line_color, line_width: g.line_width,
                                     line_dash: g.line_dash});
        }
        shown.properties.visible.change.connect(() => {
          for (const r of rs) r.visible = shown.visible;
        });
        return new Bokeh.LegendItem({label: {value: label}, renderers: [shown]});
      });
      last.add_layout(new Bokeh.Legend({
        items: legend_items, ncols: f.legend_columns, click_policy: "hide",
        label_text_font_size: "11px", border_line_alpha: 0}), "below");
      last.height += 22 * Math.ceil(items.size / f.legend_columns);
    }
    const layout = plots.length === 1 ? plots[0]
      : new Bokeh.Column({children: plots, sizing_mode: "stretch_width"});
    return {layout: layout, x_range: x_range, lines: lines};
  }
  // Build one plot (once) and give its lines their samples; resolves when drawn.
  live.show = function (name) {
    if (!live.shown[name]) live.shown[name] = (async () => {
      const f = byTarget[name];
      const element = document.getElementById(name);
      const built = build(f);
      const got = await Promise.all(built.lines.map(async ([source, t, y]) =>
        [source, await decode(t), await decode(y)]));
      // As many columns as the plot is wide (CSS px), at most the PNG's.
      const width = element.clientWidth || spec.columns;
      live.figures[name] = {range: built.x_range, lines: got, element: element,
                            columns: Math.max(200, Math.min(spec.columns, Math.round(width)))};
      live.draw(name);   // the samples first: the plot is drawn once, with its ranges
      await Bokeh.Plotting.show(built.layout, element);
      built.x_range.properties.start.change.connect(() => live.redraw(name));
      built.x_range.properties.end.change.connect(() => live.redraw(name));
      await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
      element.dataset.drawn = "1";
      return true;
    })().catch(function (err) {
      root.classList.remove("cc-live");   // the PNGs again
      console.error("cam-cosim: a zoomable plot failed:", err);
      return false;
    });
    return live.shown[name];
  };
  live.showAll = () => Promise.all(spec.figures.map(f => live.show(f.target)));
  const seen = new IntersectionObserver(entries => {
    for (const e of entries) if (e.isIntersecting) {
      seen.unobserve(e.target);
      live.show(e.target.id);
    }
  }, {rootMargin: "600px 0px"});
  for (const f of spec.figures) seen.observe(document.getElementById(f.target));
  window.camCosimLive = live;
})();
"""
