"""report.html: a page that parses, embeds every figure it names, shows metrics.json number
for number and the [paper] values as the scenario gives them; [paper] is validated."""

from __future__ import annotations

import base64
import importlib.util
import json
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from cam_cosim.cli import main
from cam_cosim.errors import SimulationError
from cam_cosim.output.metrics import compute_metrics
from cam_cosim.output.report import REPORT_FILE, write_report
from cam_cosim.output.results import VariantOutcome, write_results
from cam_cosim.scenario.parse import parse_scenario

ROOT = Path(__file__).resolve().parents[2]
_VOID = {"meta", "img", "input", "br", "hr", "link"}


class _Page(HTMLParser):
    """Checks nesting and collects the cells, images, ids, links, attributes and scripts
    of a report."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.problems: list[str] = []
        self.cells: list[dict] = []
        self.images: list[dict] = []
        self.text: list[str] = []
        self.tags: set[str] = set()
        self.attributes: set[str] = set()
        self.ids: list[str] = []
        self.hrefs: list[str] = []
        self.scripts: list[tuple[dict, str]] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.add(tag)
        self.attributes.update(attrs)
        if "id" in attrs:
            self.ids.append(attrs["id"])
        if tag == "a" and "href" in attrs:
            self.hrefs.append(attrs["href"])
        if tag == "td" and "data-value" in attrs:
            self.cells.append(attrs)
        if tag == "img":
            self.images.append(attrs)
        if tag == "script":
            self.scripts.append((attrs, ""))
        if tag not in _VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in _VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()

    def handle_data(self, data):
        if self.stack and self.stack[-1] == "script":
            attrs, text = self.scripts[-1]
            self.scripts[-1] = (attrs, text + data)
        else:
            self.text.append(data)


def _bokeh_files() -> set[str]:
    from cam_cosim.output import live_plots

    folder = Path(importlib.util.find_spec("bokeh").origin).parent / "server/static/js"
    return {(folder / n).read_text(encoding="utf-8") for n in live_plots._BOKEH_FILES}


def _parse(path: Path) -> _Page:
    """The page parsed: well nested; its only scripts are ours (the plots' class line,
    BokehJS's files as the bokeh package ships them, the plots' data as JSON, and the
    page's own script); ids are the page's own, links are anchors or files of the folder."""
    from cam_cosim.output import live_plots

    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    assert not page.problems and not page.stack, (page.problems, page.stack)
    bokeh = _bokeh_files()
    for attrs, text in page.scripts:
        if attrs.get("type") == "application/json":
            assert attrs == {"type": "application/json", "id": "cc-live-data"}
            assert "<" not in text and ">" not in text and "&" not in text
            json.loads(text)
        else:
            assert not attrs, attrs
            assert (text.strip() in {s.strip() for s in bokeh}
                    or text == live_plots._GLUE_JS
                    or f"<script>{text}</script>" == live_plots.LIVE_CLASS_JS), text[:200]
    assert all(re.fullmatch(r"[a-z][a-z0-9-]*", i) for i in page.ids), page.ids
    assert len(set(page.ids)) == len(page.ids)
    assert all(h.startswith("./") or h[1:] in page.ids for h in page.hrefs), page.hrefs
    assert not any(a.startswith("on") for a in page.attributes), page.attributes
    return page


def _live_data(path: Path) -> dict | None:
    """The zoomable plots' data script of a page (None: the page has none)."""
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    for attrs, text in page.scripts:
        if attrs.get("id") == "cc-live-data":
            return json.loads(text)
    return None


def _case_b_run(tmp_path, ripple_hz: float = 0.0) -> tuple[Path, object]:
    """A results folder of case_b's system with made-up rows (no FMU is run): three
    variants, one of them failed half way; ``ripple_hz``: ctrl1.tau of each variant also
    oscillates at that frequency (a limit cycle to zoom into)."""
    system = parse_scenario(ROOT / "scenarios" / "case_b.toml").system
    t = np.arange(0.0, 5.0 + 1e-9, 1e-3)
    outcomes = []
    for name, size, n in (("table2", 0.01, len(t)), ("pid", 0.5, len(t)),
                          ("ladrc", 0.05, 2500)):
        d = np.zeros(n, dtype=[("time", "f8"), ("ref1.q_ref", "f8"), ("ref2.q_ref", "f8"),
                               ("arm.q1", "f8"), ("arm.q2", "f8"), ("ctrl1.tau", "f8"),
                               ("ctrl2.tau", "f8")])
        d["time"] = t[:n]
        d["ref1.q_ref"] = d["ref2.q_ref"] = math.pi / 4
        d["arm.q1"] = math.pi / 4 * (1 - np.exp(-4 * d["time"])) + size * np.sin(d["time"])
        d["arm.q2"] = math.pi / 4 * (1 - np.exp(-3 * d["time"])) + size * np.cos(d["time"])
        d["ctrl1.tau"] = size * np.sin(9 * d["time"])
        if ripple_hz:
            d["ctrl1.tau"] += 0.3 * size * np.sin(2 * np.pi * ripple_hz * d["time"])
        d["ctrl2.tau"] = np.cos(d["time"])
        complete = n == len(t)
        error = None if complete else SimulationError("pid.tau is NaN", time=2.499)
        outcomes.append(VariantOutcome(name, system.variants[name].label, d, complete,
                                       error, 0.1, compute_metrics(d, system.metrics)))
    out = tmp_path / "run"
    out.mkdir()
    report = write_results(system, outcomes, out, echo=lambda s: None)
    return out, report


def test_the_run_report_parses_embeds_every_figure_and_shows_metrics_json_exactly(tmp_path):
    out, report = _case_b_run(tmp_path)
    assert report.html == out / REPORT_FILE
    page = _parse(out / REPORT_FILE)

    # Every figure written is embedded, byte for byte, and every image is one of them.
    pngs = {p.relative_to(out).as_posix(): p.read_bytes()
            for p in (out / "plots").glob("*.png")}
    assert pngs and len(page.images) == len(pngs)
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(img["src"].split(",", 1)[1]) == pngs[img["data-file"]]

    # The paper's figures first, in its order, with its captions.
    system = parse_scenario(ROOT / "scenarios" / "case_b.toml").system
    captions = [f.caption for f in system.paper.figures]
    assert [img["alt"] for img in page.images[:len(captions)]] == captions

    # The metrics table holds metrics.json, number for number.
    doc = json.loads((out / "metrics.json").read_text())
    ours = [c for c in page.cells if "data-variant" in c and "data-metric" in c
            and "data-paper" not in c]
    seen = 0
    for c in ours:
        signal, key = c["data-metric"].rsplit(".", 1)
        m = doc["variants"][c["data-variant"]]["metrics"]
        section = "errors" if signal in m["errors"] else "torques"
        expected = m[section][signal][key]
        got = float(c["data-value"])
        assert got == expected or (math.isnan(got) and math.isnan(expected)), c
        seen += 1
    count = sum(len(v) - ("unit" in v) - ("window" in v)
                for e in doc["variants"].values()
                for section in ("errors", "torques") for v in e["metrics"][section].values())
    paper_beside = sum(1 for v in system.paper.values for n in v.variants
                       if n in doc["variants"])
    assert seen == count + paper_beside

    # The paper's values are the [paper] table's, beside the variants it names.
    shown = {(c["data-variant"], c["data-paper"]): float(c["data-value"])
             for c in page.cells if "data-paper" in c}
    expected = {(n, v.metric): v.value for v in system.paper.values for n in v.variants
                if n in doc["variants"]}
    assert shown == expected and expected[("table2", "joint1.rmse")] == 0.492

    # The failed variant says so, with its error; the header names the gains.
    text = " ".join(page.text)
    assert "pid.tau is NaN" in text and "Failed or interrupted variants" in text
    assert "wo = 500.25" in text and "k2 = 394.7" in text   # the variants' gains
    assert "Paper Case B" in text   # the scenario's description


def test_report_rebuilds_the_page_from_the_folder(tmp_path, capsys):
    out, _ = _case_b_run(tmp_path)
    first = (out / REPORT_FILE).read_text()
    (out / REPORT_FILE).unlink()
    assert main(["report", str(out)]) == 0
    second = (out / REPORT_FILE).read_text()
    strip = lambda s: re.sub(r"written \d{4}-\d\d-\d\d \d\d:\d\d", "", s)  # noqa: E731
    assert strip(first) == strip(second)
    assert main(["report", str(tmp_path)]) == 2
    assert "no results folder" in capsys.readouterr().err


def _resolved_copy(scenario: Path, folder: Path) -> None:
    from cam_cosim.scenario.parse import parse_scenario
    from cam_cosim.scenario.toml_writer import dump_scenario

    (folder / "scenario.resolved.toml").write_text(
        dump_scenario(parse_scenario(scenario).system))


def _tune_folder(tmp_path, algorithms) -> Path:
    from cam_cosim.output.plots import new_figure

    tune = tmp_path / "tune"
    tune.mkdir(parents=True)
    (tune / "tune.json").write_text(json.dumps(
        {"scenario": str(ROOT / "scenarios" / "case_a.toml"), "algorithms": algorithms}))
    # the page reads the scenario of the folder (tune writes it), never the one named
    _resolved_copy(ROOT / "scenarios" / "case_a.toml", tune)
    (tune / "summary.json").write_text(json.dumps(
        {"algorithms": {a: {"best": 0.026} for a in algorithms},
         "finished_utc": "2026-01-02T03:04:05+00:00", "cam_cosim_version": "0.0.9"}))
    (tune / "report.md").write_text("# Tuning report: case_a\n\n## Algorithms\n\n"
                                    "| algorithm | best |\n|---|---|\n| issa | 0.026 |\n")
    fig, ax = new_figure()
    ax.plot([0, 1], [1, 0])
    fig.savefig(tune / "convergence.png")
    return tune


def test_a_tuning_page_of_one_algorithm_says_so_and_of_three_has_the_papers_caption(tmp_path):
    page = _parse(write_report(_tune_folder(tmp_path / "one", ["issa"])))
    (caption,) = [i["alt"] for i in page.images]
    assert caption.startswith("Convergence of ISSA") and "three" not in caption
    # Only the algorithm run is set beside the paper; the others are named, not "-" rows.
    paper = {c["data-value"] for c in page.cells if c.get("data-paper") == "objective"}
    assert paper == {"0.013"}
    assert "0.026" in {c["data-value"] for c in page.cells if c.get("data-algorithm")}
    text = " ".join(page.text)
    assert "The paper also gives abc, ssa, not run here" in text
    assert "finished 2026-01-02 03:04 UTC with cam-cosim 0.0.9" in text
    # The report's own title is said once, its sections are in the contents.
    assert text.count("Tuning report") == 0
    assert "Contents" in text and "Algorithms" in text

    page = _parse(write_report(_tune_folder(tmp_path / "three", ["issa", "ssa", "abc"])))
    assert [i["alt"] for i in page.images] == \
        ["Fig. 4: Iteration curves of the three algorithms"]
    paper = {c["data-value"] for c in page.cells if c.get("data-paper") == "objective"}
    assert paper == {"0.013", "0.025", "0.283"}


def test_a_sweep_page_has_no_empty_heading_and_captions_its_figures(tmp_path):
    from cam_cosim.output.plots import new_figure

    sweep = tmp_path / "sweep"
    (sweep / "plots").mkdir(parents=True)
    (sweep / "sweep.json").write_text(json.dumps(
        {"scenario": str(ROOT / "scenarios" / "case_b.toml"), "points": 3,
         "names": ["arm.m1"], "variants": ["pid"], "rank_by": "rmse"}))
    (sweep / "summary.md").write_text("# Sweep of case_b\n\nthree points\n\n## Per variant"
                                      "\n\n| a | b |\n|---|---|\n| 1 | <x> |\n")
    _resolved_copy(ROOT / "scenarios" / "case_b.toml", sweep)
    fig, ax = new_figure()
    ax.plot([0, 1], [1, 0])
    for name in ("boxplot.png", "heatmap_points.png"):
        fig.savefig(sweep / "plots" / name)
    html_text = write_report(sweep).read_text()
    page = _parse(sweep / REPORT_FILE)
    assert len(page.images) == 2 and "<x>" in " ".join(page.text)
    alts = sorted(i["alt"] for i in page.images)
    assert alts[0].startswith("Box plot of each variant's score over the 3 points")
    assert alts[1].startswith("Heat map of the score at every point")
    # Every heading is followed by something other than another heading.
    assert not re.search(r"</h2>\s*<h[23]", html_text), "an empty section"
    assert "Summary" not in re.findall(r"<h2[^>]*>([^<]*)", html_text)


@pytest.mark.parametrize("paper, key, says", [
    ('values = [{ metric = "joint1.rmse", value = 0.4, variants = ["pid"] }]',
     "paper.values[0].source", "missing required key"),
    ('values = [{ metric = "joint9.rmse", value = 0.4, variants = ["pid"], source = "x" }]',
     "paper.values[0].metric", "names no [metrics] signal"),
    ('values = [{ metric = "joint1.rmsee", value = 0.4, variants = ["pid"], source = "x" }]',
     "paper.values[0].metric", "no metric of an error signal"),
    ('values = [{ metric = "joint1.rmse", value = "0.4", variants = ["pid"], source = "x" }]',
     "paper.values[0].value", "expected a finite number"),
    ('values = [{ metric = "joint1.rmse", value = 0.4, variants = ["nope"], source = "x" }]',
     "paper.values[0].variants", "unknown variant"),
    ('values = [{ metric = "objective", value = 0.4, algorithm = "gwo", source = "x" }]',
     "paper.values[0].algorithm", "expected one of"),
    ('colour = 1', "paper.colour", "unknown key"),
    ('figures = [{ file = "../x.png", caption = "Fig. 1" }]', "paper.figures[0].file",
     "ending in .png"),
    ('unit = "furlong"', "paper.unit", "expected"),
])
def test_a_bad_paper_table_is_one_message_naming_the_key_and_exit_2(tmp_path, capsys, paper,
                                                                    key, says):
    text = (ROOT / "scenarios" / "case_b.toml").read_text()
    text = text[:text.index("[paper]")] + "[paper]\n" + paper + "\n"
    text = text.replace('"gains/', f'"{ROOT / "scenarios" / "gains"}/')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    # (only the [paper] table's problems: the rest of the file is case_b's)
    problems = [p for p in parse_scenario(path).problems if p.key.startswith("paper")]
    assert [(p.key, says in p.message) for p in problems] == [(key, True)], problems
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err


def test_every_problem_of_a_paper_table_is_collected(tmp_path):
    text = (ROOT / "scenarios" / "case_b.toml").read_text()
    text = text[:text.index("[paper]")] + (
        '[paper]\nextra = 1\nvalues = [{ metric = "joint1.rmse", value = true, '
        'variants = ["x"], source = "" }]\nfigures = [{ file = "a.png" }]\n')
    text = text.replace('"gains/', f'"{ROOT / "scenarios" / "gains"}/')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    keys = sorted(p.key for p in parse_scenario(path).problems if p.key.startswith("paper"))
    assert keys == ["paper.extra", "paper.figures[0].caption", "paper.values[0].source",
                    "paper.values[0].value", "paper.values[0].variants"]


def test_the_shipped_cases_carry_the_papers_numbers():
    values = {}
    for case in "bc":
        paper = parse_scenario(ROOT / "scenarios" / f"case_{case}.toml").system.paper
        for v in paper.values:
            values[(case, v.controller, v.metric)] = v.value
    assert values[("b", "FNTSMC-LESO", "joint1.rmse")] == 0.492
    assert values[("b", "FNTSMC-LESO", "joint2.rmse")] == 0.161
    assert values[("c", "FNTSMC-LESO", "joint1.rmse")] == 0.638
    assert values[("c", "FNTSMC-LESO", "joint2.rmse")] == 0.832
    assert values[("c", "LADRC", "joint1.rmse")] == pytest.approx(0.638 + 0.341)
    assert values[("c", "PID", "joint2.rmse")] == pytest.approx(0.832 + 0.557)
    assert values[("b", "LADRC", "joint1.rmse")] == pytest.approx(0.492 / 0.7466, abs=5e-4)
    assert values[("b", "PID", "joint2.rmse")] == pytest.approx(0.161 / 0.4539, abs=5e-4)


def test_the_time_traces_are_zoomable_down_to_the_csvs_rows(tmp_path):
    """Every time-trace figure has a zoomable twin whose samples are the variants' rows
    (to 1e-6 of each array's half-range, time to far below the record interval); the
    PNG stays (for a page read without scripts)."""
    from cam_cosim.output.live_plots import decode_array
    from cam_cosim.output.results import read_csv

    out, _ = _case_b_run(tmp_path)
    page = _parse(out / REPORT_FILE)
    data = _live_data(out / REPORT_FILE)
    assert data is not None
    titles = [f["title"] for f in data["figures"]]
    system = parse_scenario(ROOT / "scenarios" / "case_b.toml").system
    captions = {f.file: f.caption for f in system.paper.figures}
    # every PNG figure is a time trace here: each one has its twin, and its PNG
    assert sorted(titles) == sorted(i["alt"] for i in page.images)
    assert set(captions.values()) <= set(titles)
    arrays = [decode_array(a) for a in data["arrays"]]
    rows = read_csv(out / "pid.csv")[0]
    torque = next(f for f in data["figures"] if f["title"] == captions["torque_ctrl1_tau.png"])
    drawn = [(arrays[ln["t"]], arrays[ln["y"]]) for p in torque["panels"] for ln in p["lines"]
             if ln["label"] == "PID (ISSA)" or p["tag"] == "PID (ISSA)"]
    assert len(drawn) == 1
    t, y = drawn[0]
    assert len(t) == len(rows)   # every row, not a decimated overview
    np.testing.assert_allclose(t, rows["time"], atol=1e-6)
    np.testing.assert_allclose(y, rows["ctrl1.tau"], atol=1e-5 * np.ptp(rows["ctrl1.tau"]))


_EVIL = 'tau"><svg/onload=alert(1)></script><script>alert(2)</script>'


def test_names_from_fmus_scenarios_metrics_json_and_csv_headers_stay_text(tmp_path, capsys):
    """A torque (an FMU's variable, a CSV header), an error signal, variant labels and a
    figure's caption that hold markup and ``</script>`` reach the page as text: in
    the markup, the ids, the links and the plots' data script; also when ``report DIR``
    rebuilds the page from the folder's files."""
    import dataclasses

    system = parse_scenario(ROOT / "scenarios" / "case_b.toml").system
    torque = f"ctrl1.{_EVIL}"
    metrics = dataclasses.replace(system.metrics, torques=(torque,),
                                  errors=system.metrics.errors[:1])
    paper = dataclasses.replace(system.paper, figures=(), values=())
    system = dataclasses.replace(system, metrics=metrics, paper=paper)
    t = np.arange(0.0, 2.0 + 1e-9, 1e-3)
    outcomes = []
    for name in ("table2", "pid"):
        d = np.zeros(len(t), dtype=[("time", "f8"), ("ref1.q_ref", "f8"), ("arm.q1", "f8"),
                                    (torque, "f8")])
        d["time"] = t
        d["ref1.q_ref"] = 0.7
        d["arm.q1"] = 0.7 * (1 - np.exp(-3 * t)) + (name == "pid") * 0.01 * np.sin(t)
        d[torque] = np.sin(9 * t) * (2 if name == "pid" else 1)
        outcomes.append(VariantOutcome(name, f"{name} {_EVIL}", d, True, None, 0.1,
                                       compute_metrics(d, system.metrics)))
    out = tmp_path / "run"
    out.mkdir()
    write_results(system, outcomes, out, echo=lambda s: None)
    rebuilt = tmp_path / "rebuilt"
    import shutil
    shutil.copytree(out, rebuilt)
    (rebuilt / REPORT_FILE).unlink()
    # metrics.json is anyone's to edit: an error signal named with markup
    doc = json.loads((rebuilt / "metrics.json").read_text())
    for entry in doc["variants"].values():
        entry["metrics"]["errors"] = {f"joint{_EVIL}": entry["metrics"]["errors"]["joint1"]}
    (rebuilt / "metrics.json").write_text(json.dumps(doc))
    assert main(["report", str(rebuilt)]) == 0
    for folder in (out, rebuilt):
        page = _parse(folder / REPORT_FILE)   # ids, links, attributes, scripts: ours
        assert "svg" not in page.tags and len(page.scripts) == 5   # class, 2 BokehJS, data, ours
        text = " ".join(page.text)
        assert f"pid {_EVIL}" in text and torque in text
        assert (f"joint{_EVIL}" in text) == (folder == rebuilt)
        data = _live_data(folder / REPORT_FILE)
        labels = {ln["label"] for f in data["figures"] for p in f["panels"]
                  for ln in p["lines"]} | {p["tag"] for f in data["figures"]
                                           for p in f["panels"]}
        assert f"pid {_EVIL}" in labels     # the same string, back from the JSON
        assert any(torque in f["title"] for f in data["figures"])


def _margins_document(name: str) -> dict:
    """A margins.json of one variant, joint and point, each named ``name``-ish."""
    point = {"gain_margin_db": 6.1, "gain_margin_hz": 3.2, "phase_margin_deg": 45.0,
             "phase_margin_hz": 1.1, "delay_margin_s": 0.01, "ms": 1.7, "ms_hz": 2.0,
             "linearity_max_db": 0.1, "linearity_max_deg": 1.0, "linear": False}
    return {"scenario": f"case {name}",
            "multisine": {"amplitude": 0.5, "f_min_hz": 0.1, "f_max_hz": 250.0,
                          "frequencies": 200},
            "variants": {f"v{name}": {"label": f"L{name}", f"j{name}": {f"p{name}": point}}}}


def test_every_string_of_a_run_folder_and_its_scenario_stays_text(tmp_path):
    """What ``report DIR`` reads from files anyone may edit -- a variant's label, status,
    error and CSV error, the scenario's name and the version in metrics.json, a torque
    named as an FMU variable may be, the margins' variant, joint and point, a file's name
    -- and what the scenario gives -- an instance's parameters and FMU, an event's target
    -- reach the page as text, in the markup, its attributes and its links."""
    import dataclasses
    import urllib.parse

    from cam_cosim.scenario.system import Event

    out, _ = _case_b_run(tmp_path)
    doc = json.loads((out / "metrics.json").read_text())
    for name, entry in doc["variants"].items():
        entry["label"] = f"{name} {_EVIL}"
        if not entry.get("complete"):
            entry["status"] = f"failed {_EVIL}"
            entry["error"] = f"boom {_EVIL}"
        entry["csv_error"] = f"disk {_EVIL}"
        entry["metrics"]["torques"] = {f"ctrl1.{_EVIL}": t
                                       for t in entry["metrics"]["torques"].values()}
    doc["scenario"] = f"case {_EVIL}"
    doc["cam_cosim_version"] = f"9{_EVIL}"
    (out / "metrics.json").write_text(json.dumps(doc))
    (out / "margins").mkdir()
    (out / "margins" / "margins.json").write_text(json.dumps(_margins_document(_EVIL)))
    planted = f"file {_EVIL}.txt".replace("/", "_")
    (out / planted).write_text("x")
    system = parse_scenario(ROOT / "scenarios" / "case_b.toml").system
    fmu = f"ctrl {_EVIL}.fmu".replace("/", "_")
    instances = dict(system.instances, ctrl1=dataclasses.replace(
        system.instances["ctrl1"], fmu=f"/x/{fmu}",
        parameters={f"k{_EVIL}": 1.5, "mode": _EVIL}))
    events = (*system.events, Event(1.0, f"ctrl1.{_EVIL}", 2))
    system = dataclasses.replace(system, instances=instances, events=events)
    page = _parse(write_report(out, system))   # ids, links, attributes, scripts: ours
    assert "svg" not in page.tags
    text = " ".join(page.text)
    for shown in (f"pid {_EVIL}", f"failed {_EVIL}", f"boom {_EVIL}", f"disk {_EVIL}",
                  f"ctrl1.{_EVIL}", f"case {_EVIL}", f"9{_EVIL}", f"L{_EVIL}", f"j{_EVIL}",
                  f"p{_EVIL}", planted, f"k{_EVIL} = 1.5", f"mode = {_EVIL}", fmu,
                  f"t = 1 s: ctrl1.{_EVIL} = 2"):
        assert shown in text, shown
    assert f"./{urllib.parse.quote(planted)}" in page.hrefs


def test_the_margins_page_keeps_its_names_text(tmp_path):
    """A ``cam-cosim margins`` folder's page, from a margins.json anyone may edit."""
    from cam_cosim.margins.results import write_margins

    write_margins(tmp_path, _margins_document(_EVIL), plots=False)
    page = _parse(tmp_path / REPORT_FILE)
    assert "svg" not in page.tags and not page.scripts
    text = " ".join(page.text)
    assert all(s in text for s in (f"case {_EVIL}", f"L{_EVIL}", f"j{_EVIL}", f"p{_EVIL}"))
    assert "not linear" in text and "6.10 @ 3.2" in text


def test_every_string_of_a_sweep_and_a_tuning_folder_stays_text(tmp_path):
    """sweep.json's names, variants and ranking, summary.md and report.md, a figure's
    file name (its caption, alt text and link), and a tuning's algorithms as summary.json
    names them reach the page as text."""
    from cam_cosim.output.plots import new_figure

    sweep = tmp_path / "sweep"
    (sweep / "plots").mkdir(parents=True)
    (sweep / "sweep.json").write_text(json.dumps(
        {"scenario": str(ROOT / "scenarios" / "case_b.toml"), "points": 3,
         "names": [f"arm.{_EVIL}"], "variants": ["pid", _EVIL], "rank_by": f"r{_EVIL}"}))
    (sweep / "summary.md").write_text(f"# Sweep\n\n## Per {_EVIL}\n\n| a {_EVIL} | b |\n"
                                      f"|---|---|\n| **{_EVIL}** | `{_EVIL}` |\n\n"
                                      f"p {_EVIL}\n\n#### deep {_EVIL}\n")
    _resolved_copy(ROOT / "scenarios" / "case_b.toml", sweep)
    fig, ax = new_figure()
    ax.plot([0, 1], [1, 0])
    figure = f"heatmap_{_EVIL}.png".replace("/", "_")
    fig.savefig(sweep / "plots" / figure)
    tune = _tune_folder(tmp_path, ["issa"])
    summary = json.loads((tune / "summary.json").read_text())
    summary["algorithms"][f"a{_EVIL}"] = {"best": 1.0}
    (tune / "summary.json").write_text(json.dumps(summary))
    (tune / "report.md").write_text(f"# T\n\n## H {_EVIL}\n\n| **x{_EVIL}** | `{_EVIL}` |\n")
    for folder in (sweep, tune):
        page = _parse(write_report(folder))
        assert "svg" not in page.tags and not page.scripts
        text = " ".join(page.text)
        if folder == sweep:
            assert all(s in text for s in (f"arm.{_EVIL}", f"pid, {_EVIL}", f"r{_EVIL}",
                                           f"Per {_EVIL}", f"p {_EVIL}", f"deep {_EVIL}",
                                           f"plots/{figure}"))
            (img,) = page.images
            assert img["data-file"] == f"plots/{figure}" and figure[8:-4] in img["alt"]
        else:
            assert f"issa, a{_EVIL}" in text and f"H {_EVIL}" in text and f"x{_EVIL}" in text


def test_html_escapes_every_value_for_text_and_quoted_attributes_and_keeps_its_own_markup():
    """The page's one way of putting a value into markup: a value is escaped (quotes too,
    so a quoted attribute cannot be left), braces in a value are text, not fields; only
    markup the report made (``_markup``) is kept as it is."""
    from cam_cosim.output.report import _html, _markup

    assert (_html("<b title=\"{}\">{}</b>", 'a" onload="x', "<i>{0}{x.__class__}</i>")
            == "<b title=\"a&#34; onload=&#34;x\">&lt;i&gt;{0}{x.__class__}&lt;/i&gt;</b>")
    assert _html("<p>{} {{literal}}</p>", _markup("<i>ours</i>")) == \
        "<p><i>ours</i> {literal}</p>"


def test_the_variants_table_gives_each_variants_worst_sensitivity_peak_from_margins_json():
    from cam_cosim.output.report import _worst_ms

    doc = {"variants": {
        "pid": {"label": "PID", "joint1": {"hold0": {"ms": 1.5, "linear": True},
                                          "hold45": {"ms": 1.9, "linear": True}},
                "joint2": {"hold0": {"ms": 1.2, "linear": True}}},
        "fntsmc": {"joint1": {"hold0": {"ms": 4.4, "linear": False}}},
        # what a folder's file may hold instead of numbers is left out, never shown
        "odd": {"joint1": {"hold0": {"ms": "<b>9</b>"}, "hold45": {"ms": True},
                           "x": {"ms": float("inf")}}, "joint2": [1, 2]},
    }}
    assert _worst_ms(doc, "pid") == (1.9, True)
    assert _worst_ms(doc, "fntsmc") == (4.4, False)
    assert _worst_ms(doc, "odd") is None
    assert _worst_ms(doc, "absent") is None and _worst_ms([1], "pid") is None
