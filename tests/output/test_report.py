"""report.html: a page that parses, embeds every figure it names, shows metrics.json number
for number and the [paper] values as the scenario gives them; [paper] is validated."""

from __future__ import annotations

import base64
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
    """Checks nesting and collects the cells and images of a report."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.problems: list[str] = []
        self.cells: list[dict] = []
        self.images: list[dict] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "td" and "data-value" in attrs:
            self.cells.append(attrs)
        if tag == "img":
            self.images.append(attrs)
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
        self.text.append(data)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    assert not page.problems and not page.stack, (page.problems, page.stack)
    assert "<script" not in path.read_text(encoding="utf-8")
    return page


def _case_b_run(tmp_path) -> tuple[Path, object]:
    """A results folder of case_b's system with made-up rows (no FMU is run): three
    variants, one of them failed half way."""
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
