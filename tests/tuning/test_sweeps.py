"""Sweeps: the points, the [sweep] table's checks, and running, resuming and summarizing."""

from __future__ import annotations

import csv
import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.cli import main
from cam_cosim.errors import ScenarioError, StateFileError, UsageError
from cam_cosim.scenario.parse import parse_scenario, read_scenario
from cam_cosim.scenario.system import Distribution, SweepSpec
from cam_cosim.tuning import sweeps as sw
from cosim_testkit import short_case_b



# --------------------------------------------------------------------------- points


def test_a_grid_is_every_combination_the_first_parameter_slowest():
    spec = SweepSpec(grid=(("a.x", (1.0, 2.0)), ("b.y", (10, 20, 30))))
    names, labels, values = sw.sweep_points(spec)
    assert names == ["a.x", "b.y"] and labels[0] == "g0000" and len(labels) == 6
    np.testing.assert_array_equal(values, [[1, 10], [1, 20], [1, 30], [2, 10], [2, 20],
                                           [2, 30]])


def test_explicit_points_leave_what_they_do_not_set():
    spec = SweepSpec(points=(("nominal", ()), ("stiff", (("a.k", 5.0),)),
                             ("rigid", (("a.rigid", True), ("a.k", 1.0)))))
    names, labels, values = sw.sweep_points(spec)
    assert names == ["a.k", "a.rigid"] and labels == ["nominal", "stiff", "rigid"]
    assert np.isnan(values[0]).all() and values[1, 0] == 5.0 and np.isnan(values[1, 1])
    assert list(values[2]) == [1.0, 1.0]


def test_monte_carlo_draws_are_the_seeds_and_stay_in_their_support():
    spec = SweepSpec(samples=4000, seed=3, distributions=(
        ("a.u", Distribution("uniform", 1.0, 2.0)),
        ("a.l", Distribution("loguniform", 1e-3, 1e1)),
        ("a.n", Distribution("normal", 5.0, 2.0)),
        ("a.t", Distribution("normal", 0.0, 1.0, -0.5, 2.0))))
    names, labels, v = sw.sweep_points(spec)
    assert labels[-1] == "mc3999" and v.shape == (4000, 4)
    np.testing.assert_array_equal(v, sw.sweep_points(spec)[2])   # same seed, same draw
    assert not np.array_equal(v, sw.sweep_points(SweepSpec(
        samples=4000, seed=4, distributions=spec.distributions))[2])
    assert v[:, 0].min() >= 1.0 and v[:, 0].max() <= 2.0
    assert abs(np.mean(v[:, 0]) - 1.5) < 0.02
    logs = np.log10(v[:, 1])
    assert logs.min() >= -3 and logs.max() <= 1 and abs(np.mean(logs) + 1.0) < 0.1
    assert abs(np.mean(v[:, 2]) - 5.0) < 0.1 and abs(np.std(v[:, 2]) - 2.0) < 0.1
    assert v[:, 3].min() >= -0.5 and v[:, 3].max() <= 2.0
    # the truncated normal's mean (standard result for [a, b] = [-0.5, 2])
    from scipy.stats import truncnorm

    assert abs(np.mean(v[:, 3]) - truncnorm.mean(-0.5, 2.0)) < 0.03


# --------------------------------------------------------------------------- the table

def _scenario(tmp_path: Path, sweep: str, stop: float = 0.2) -> Path:
    """Case B on the cable arm, shortened, with its gains files, plus a [sweep] table."""
    return short_case_b(tmp_path, textwrap.dedent(sweep), stop)


def _problems(path, **kw):
    with pytest.raises(ScenarioError) as info:
        cam_cosim.load_scenario(path, **kw)
    return info.value.problems


def _find(problems, key, *fragments):
    for p in problems:
        if p.key == key and all(f in p.message for f in fragments):
            return p
    pytest.fail(f"no problem at {key!r} with {fragments}:\n" + "\n".join(map(str, problems)))


def test_the_three_forms_parse_and_round_trip(tmp_path):
    from cam_cosim.scenario.toml_writer import dump_scenario

    forms = {
        "grid": '[sweep]\ngrid = { "arm.Ks1" = [50.0, 100.0], "arm.rigid" = [0, 1] }\n'
                'variants = ["pid_hand"]\nrank_by = "itae"\n',
        "points": '[sweep]\npoints = [{ name = "soft", "arm.Ks1" = 50.0 }, '
                  '{ name = "rigid", "arm.rigid" = 1 }]\n',
        "mc": '[sweep]\nsamples = 5\nseed = 2\ndistributions = { "arm.m1" = ["uniform", 0.07, '
              '0.13], "arm.J1" = ["normal", 0.02, 0.002, 0.014, 0.026] }\n',
    }
    for form, text in forms.items():
        system = read_scenario(_scenario(tmp_path, text))
        again = tmp_path / f"{form}.toml"
        again.write_text(dump_scenario(system))
        assert read_scenario(again).sweep == system.sweep, form
    s = read_scenario(_scenario(tmp_path, forms["grid"])).sweep
    assert s.mode == "grid" and s.variants == ("pid_hand",) and s.rank_by == "itae"
    s = read_scenario(_scenario(tmp_path, forms["mc"])).sweep
    assert s.mode == "montecarlo" and s.samples == 5 and s.distributions[1][1].hi == 0.026


def test_sweep_table_problems_all_at_once(tmp_path):
    path = _scenario(tmp_path, """
    [sweep]
    grid = { "arm.Ks1" = [1.0, 1.0], "nodot" = [1.0], "arm.D1" = [], "arm.m1" = ["a"] }
    points = [{ name = "x" }]
    variants = ["ghost", "pid_hand", "pid_hand"]
    rank_by = "overshoot_percent"
    colour = 1
    """)
    problems = _problems(path)
    _find(problems, "sweep", "exactly one of", "grid, points")
    _find(problems, 'sweep.grid."arm.Ks1"', "repeat")
    _find(problems, "sweep.grid.nodot", "instance.parameter")
    _find(problems, 'sweep.grid."arm.D1"', "non-empty")
    _find(problems, 'sweep.grid."arm.m1"[0]', "finite number")
    _find(problems, "sweep.variants[0]", "unknown variant 'ghost'")
    _find(problems, "sweep.variants[2]", "given twice")
    _find(problems, "sweep.rank_by", "'overshoot_percent'")
    _find(problems, "sweep.colour", "unknown key")
    path = _scenario(tmp_path, """
    [sweep]
    samples = 0
    distributions = { "arm.m1" = ["uniform", 2.0, 1.0], "arm.m2" = ["loguniform", 0.0, 1.0], "arm.J1" = ["normal", 0.0, -1.0], "arm.J2" = ["beta", 1, 2] }
    """)
    problems = _problems(path)
    _find(problems, "sweep.samples", "integer >= 1")
    _find(problems, 'sweep.distributions."arm.m1"', "lo < hi")
    _find(problems, 'sweep.distributions."arm.m2"', "lo > 0")
    _find(problems, 'sweep.distributions."arm.J1"', "sd > 0")
    _find(problems, 'sweep.distributions."arm.J2"', "uniform")
    _find(_problems(_scenario(tmp_path, '[sweep]\ndistributions = { "arm.m1" = '
                                        '["uniform", 0.1, 0.2] }\n')),
          "sweep.samples", "missing")


def test_swept_values_are_checked_against_the_fmus(tmp_path):
    path = _scenario(tmp_path, """
    [sweep]
    grid = { "arm.m1" = [0.1, -1.0], "arm.q1" = [0.0], "arm.nope" = [1.0] }
    """)
    problems = _problems(path)
    _find(problems, 'sweep.grid."arm.m1"[1]', "minimum")
    _find(problems, 'sweep.grid."arm.q1"', "cannot be set")
    _find(problems, 'sweep.grid."arm.nope"', "no variable")
    path = _scenario(tmp_path, """
    [sweep]
    samples = 3
    distributions = { "arm.m1" = ["normal", 0.1, 0.01], "arm.m2" = ["uniform", -0.1, 0.1], "arm.rigid" = ["uniform", 0.0, 1.0] }
    """)
    problems = _problems(path)
    _find(problems, 'sweep.distributions."arm.m1"', "whole real line", "give bounds")
    _find(problems, 'sweep.distributions."arm.m2"', "[-0.1, 0.1]")
    _find(problems, 'sweep.distributions."arm.rigid"', "only Real")


# --------------------------------------------------------------------------- running

GRID = """
[sweep]
grid = { "arm.Ks1" = [60.0, 125.7], "arm.D1" = [0.03, 0.08] }
variants = ["fntsmc_leso_hand", "pid_hand"]
"""


def _rows(out: Path):
    with open(out / "points.csv", newline="") as f:
        rows = list(csv.reader(f))
    wall = rows[0].index("wall_s")
    return [r[:wall] + r[wall + 1:] for r in rows[:1]][0], \
        [r[:wall] + r[wall + 1:] for r in rows[1:]]


@pytest.mark.integration
def test_a_sweep_is_the_same_on_one_or_two_workers_and_resumes_to_the_same(tmp_path,
                                                                           cli_cache):
    scenario = cam_cosim.load_scenario(_scenario(tmp_path, GRID))
    one = cam_cosim.sweep(scenario, tmp_path / "one", workers=1, progress=False,
                          echo=lambda s: None)
    two = cam_cosim.sweep(scenario, tmp_path / "two", workers=2, progress=False,
                          echo=lambda s: None)
    assert one.jobs == two.jobs == 8 and one.failed == 0
    header, rows = _rows(tmp_path / "one")
    assert _rows(tmp_path / "two") == (header, rows)
    assert [r[:3] for r in rows[:3]] == [["0", "g0000", "fntsmc_leso_hand"],
                                         ["0", "g0000", "pid_hand"],
                                         ["1", "g0001", "fntsmc_leso_hand"]]
    # every run's metrics are those of a plain run at that point
    alone = cam_cosim.run(scenario, "pid_hand", parameters={"arm.Ks1": 60.0, "arm.D1": 0.08})
    col = header.index("joint1.rmse")
    assert float(rows[3][col]) == alone.metrics["errors"]["joint1"]["rmse"]
    assert (tmp_path / "one" / "summary.md").read_text() == \
        (tmp_path / "two" / "summary.md").read_text()
    assert {p.name for p in one.plots} == {"heatmap_fntsmc_leso_hand.png",
                                           "heatmap_pid_hand.png", "heatmap_best.png",
                                           "boxplot.png"}
    # Interrupted: three runs done and a line cut short; resuming ends with the same file.
    lines = (tmp_path / "one" / "points.csv").read_text().splitlines(keepends=True)
    part = tmp_path / "part"
    part.mkdir()
    (part / "sweep.json").write_text((tmp_path / "one" / "sweep.json").read_text())
    (part / "points.csv").write_text("".join(lines[:4]) + lines[4][:20])
    with pytest.raises(UsageError, match="--resume"):
        cam_cosim.sweep(scenario, part, workers=1, progress=False)
    again = cam_cosim.sweep(scenario, part, workers=2, resume=True, progress=False,
                            echo=lambda s: None)
    assert again.done_before == 3
    assert _rows(part) == (header, rows)
    # a points.csv that lies (a word for a number, a short row) is refused before anything
    # runs, naming the file, the line and the column, and left as it was
    for damaged, says in ((re.sub(r",ok,[^,]*,", ",ok,word,", lines[2], count=1),
                           "line 3: numbers.0: expected a number, got a string 'word'"),
                          ("0,g0000,pid_hand\n", "line 3: expected")):
        lying = tmp_path / f"lying{len(says)}"
        lying.mkdir()
        (lying / "sweep.json").write_text((tmp_path / "one" / "sweep.json").read_text())
        (lying / "points.csv").write_text(lines[0] + lines[1] + damaged)
        before = (lying / "points.csv").read_bytes()
        with pytest.raises(StateFileError, match=says):
            cam_cosim.sweep(scenario, lying, workers=1, resume=True, progress=False)
        assert (lying / "points.csv").read_bytes() == before
    # another sweep in that folder is refused
    other = cam_cosim.load_scenario(_scenario(tmp_path, GRID.replace("0.08", "0.09")))
    with pytest.raises(UsageError, match="holds another sweep"):
        cam_cosim.sweep(other, part, resume=True, progress=False)


@pytest.mark.integration
def test_a_failing_point_is_recorded_with_its_reason_and_the_sweep_goes_on(tmp_path,
                                                                         cli_cache):
    # lc1 > l1 is refused by the arm model when the FMU leaves initialization
    text = '[sweep]\npoints = [{ name = "bad", "arm.lc1" = 0.3 }, { name = "good" }]\n' \
           'variants = ["pid_hand"]\n'
    scenario = cam_cosim.load_scenario(_scenario(tmp_path, text))
    report = cam_cosim.sweep(scenario, tmp_path / "out", workers=1, progress=False,
                             echo=lambda s: None)
    header, rows = _rows(tmp_path / "out")
    status = header.index("status")
    assert rows[0][status].startswith("failed:") and "centre of" in rows[0][status]
    assert math.isnan(float(rows[0][header.index("joint1.rmse")]))
    assert rows[1][status] == "ok" and report.failed == 1
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "## Failed runs" in summary and "| bad | pid_hand | failed:" in summary


@pytest.mark.integration
def test_cli_sweep(tmp_path, cli_cache, capsys):
    path = _scenario(tmp_path, '[sweep]\ngrid = { "arm.D1" = [0.03, 0.06] }\n'
                               'variants = ["pid_hand"]\n', stop=0.1)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    assert (out / "plots" / "score.png").is_file()
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["sweep", "--resume", str(out), "--no-progress"]) == 0
    assert "2 runs (2 done before)" in capsys.readouterr().out
    plain = tmp_path / "plain.toml"
    plain.write_text(path.read_text().split("[sweep]")[0])
    assert main(["sweep", str(plain), "--out", str(tmp_path / "x")]) == 2
    assert "no [sweep] table" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    parse_scenario(path)   # the file itself is untouched


@pytest.mark.integration
def test_a_monte_carlo_sweep_writes_its_box_plot(tmp_path, cli_cache):
    path = _scenario(tmp_path, '[sweep]\nsamples = 3\nseed = 1\n'
                               'distributions = { "arm.m1" = ["uniform", 0.07, 0.13] }\n'
                               'variants = ["pid_hand", "fntsmc_leso_hand"]\n', stop=0.05)
    report = cam_cosim.sweep(cam_cosim.load_scenario(path), tmp_path / "out", workers=1,
                             progress=False, echo=lambda s: None)
    names = {p.name for p in report.plots}
    assert "boxplot.png" in names
    assert (tmp_path / "out" / "plots" / "boxplot.png").stat().st_size > 1000


# --------------------------------------------------------------------------- the target


def test_a_target_parses_round_trips_and_names_its_problems(tmp_path):
    from cam_cosim.scenario.toml_writer import dump_scenario

    good = '[sweep]\npoints = [{ name = "a", "arm.Ks1" = 50.0 }]\n' \
           'target = { "joint1.rmse" = 0.492, "joint2.max_abs_error" = 0.3 }\n'
    system = read_scenario(_scenario(tmp_path, good))
    assert system.sweep.target == (("joint1.rmse", 0.492), ("joint2.max_abs_error", 0.3))
    again = tmp_path / "again.toml"
    again.write_text(dump_scenario(system))
    assert read_scenario(again).sweep == system.sweep
    bad = '[sweep]\npoints = [{ name = "a", "arm.Ks1" = 50.0 }]\n' \
          'target = { "joint9.rmse" = 1.0, "joint1.speed" = 1.0, "joint2.rmse" = -1.0 }\n'
    problems = _problems(_scenario(tmp_path, bad))
    _find(problems, 'sweep.target."joint9.rmse"', "joint1, joint2")
    _find(problems, 'sweep.target."joint1.speed"', "rmse")
    _find(problems, 'sweep.target."joint2.rmse"', "positive number")


def test_target_distances_are_decades_and_failures_rank_last():
    header = ["point", "name", "variant", "status", "wall_s", "j1.rmse", "j2.rmse"]
    rows = [["0", "a", "v", "ok", "1", "0.492", "0.161"],        # on target
            ["1", "b", "v", "ok", "1", "4.92", "0.0161"],        # one decade each way
            ["2", "c", "v", "failed: x", "1", "nan", "nan"],
            ["3", "d", "v", "ok", "1", "0.0", "0.161"]]          # log of 0: no distance
    d = sw.target_distances(rows, header, (("j1.rmse", 0.492), ("j2.rmse", 0.161)))
    assert d[0] == 0.0
    assert d[1] == pytest.approx(1.0)
    assert math.isinf(d[2]) and math.isinf(d[3])


def test_tied_parameters_are_one_axis():
    values = np.array([[1.0, 10.0, 5.0], [2.0, 20.0, 5.0], [1.0, 10.0, 6.0],
                       [np.nan, np.nan, 6.0]])
    assert sw._axes_of(values, ["a", "b", "c"]) == [0, 2]


@pytest.mark.integration
def test_cli_sweep_tried_small_stop_variant_samples_and_points(tmp_path, cli_cache, capsys):
    mc = _scenario(tmp_path, '[sweep]\nsamples = 50\nseed = 1\n'
                             'distributions = { "arm.m1" = ["uniform", 0.07, 0.13] }\n',
                   stop=0.2)
    out = tmp_path / "mc"
    assert main(["sweep", str(mc), "--out", str(out), "--workers", "1", "--no-progress",
                 "--no-plots", "--samples", "2", "--variant", "pid_hand",
                 "--stop", "0.1"]) == 0
    header, rows = sw.read_points(out / "points.csv")
    assert [(r[1], r[2]) for r in rows] == [("mc0000", "pid_hand"), ("mc0001", "pid_hand")]
    # the first two draws of the 50-sample study, at the shorter stop
    full = sw.sweep_points(read_scenario(mc).sweep)[2][:2]
    assert [float(r[5]) for r in rows] == list(full[:, 0])
    assert main(["sweep", str(mc), "--out", str(tmp_path / "bad"), "--points", "2",
                 "--no-progress"]) == 2
    assert "--samples" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    grid = _scenario(tmp_path, '[sweep]\ngrid = { "arm.D1" = [0.03, 0.06, 0.09], '
                               '"arm.D2" = [0.02, 0.05] }\nvariants = ["pid_hand"]\n',
                     stop=0.1)
    out = tmp_path / "grid"
    assert main(["sweep", str(grid), "--out", str(out), "--workers", "1", "--no-progress",
                 "--points", "3"]) == 0
    header, rows = sw.read_points(out / "points.csv")
    assert [r[1] for r in rows] == ["g0000", "g0001", "g0002"]
    # The first points are no grid: a heat map of the points and variants, and a box plot.
    assert (out / "plots" / "heatmap_points.png").is_file()
    assert (out / "plots" / "boxplot.png").is_file()


def test_a_run_that_is_not_smooth_ranks_after_the_smooth_ones_and_is_marked():
    """The summary's ranking: a limit-cycling or saturated run ranks after every smooth
    run whatever its error, a failed run last; the ranking table counts and marks them."""
    from cam_cosim.scenario.system import ErrorSignal, Metrics
    metrics = Metrics(errors=(ErrorSignal("j1", "r.q", "a.q"),), torques=("c.tau",),
                      saturation_level=4.9)
    columns = sw.metric_columns(metrics)
    header = list(sw._FIXED) + ["arm.Kd1"] + columns

    def row(point, variant, rmse, cycle_hz=math.nan, at_limit=0.0, status="ok"):
        values = {c: "nan" for c in columns}
        values.update({"j1.rmse": str(rmse), "c.tau.limit_cycle_hz": str(cycle_hz),
                       "c.tau.ripple_rms": "4.0" if cycle_hz == cycle_hz else "0.01",
                       "c.tau.saturated_fraction": str(at_limit)})
        return [str(point), f"p{point}", variant, status, "0.1", "0.35"] + \
            [values[c] for c in columns]
    rows = [row(0, "cycling", 0.6), row(0, "smooth", 0.5), row(0, "saturated", 0.3),
            row(1, "cycling", 0.6), row(1, "smooth", 0.5), row(1, "saturated", 0.3),
            row(2, "cycling", 0.1, cycle_hz=22.0), row(2, "smooth", 0.5),
            row(2, "saturated", 0.2, at_limit=0.4)]
    text, data = sw.summarize(header, rows, ["cycling", "smooth", "saturated"], {},
                              ["arm.Kd1"], metrics, "rmse", "test")
    assert "Most common ranking (best first): saturated, smooth, cycling, at 2 of 3" in text
    assert "| cycling | 0 | 1 | 0 |" in text and "| saturated | 2 | 1 | 0 |" in text
    assert "| smooth | 1 | 0 | 0 |" in text
    # at point 2 the smooth run is first although the others' errors are smaller
    assert "| smooth, cycling*, saturated* |" in text
    assert data["scores"][2, 0] == pytest.approx(0.1)
    # a failed run (no metrics, so no flag either) ranks after a cycling one, never first
    rows = [row(0, "failed", math.nan, status="error: boom"), row(0, "cycling", 0.1,
                                                                   cycle_hz=22.0)]
    text, _ = sw.summarize(header, rows, ["failed", "cycling"], {}, ["arm.Kd1"], metrics,
                           "rmse", "test")
    assert "Most common ranking (best first): cycling, failed, at 1 of 1" in text


@pytest.mark.integration
def test_a_point_whose_metrics_overflow_fails_alone(tmp_path, cli_cache, monkeypatch):
    """A diverged run's numbers can overflow a metric's arithmetic: that point is recorded
    as failed with the reason, the others are measured (it once lost the whole sweep)."""
    text = '[sweep]\npoints = [{ name = "diverged" }, { name = "good" }]\n' \
           'variants = ["pid_hand"]\n'
    scenario = cam_cosim.load_scenario(_scenario(tmp_path, text, stop=0.1))
    real, calls = sw.compute_metrics, []

    def overflowing(data, spec):
        calls.append(1)
        if len(calls) == 1:
            raise OverflowError("math range error")
        return real(data, spec)

    monkeypatch.setattr(sw, "compute_metrics", overflowing)
    report = cam_cosim.sweep(scenario, tmp_path / "out", workers=1, progress=False,
                             echo=lambda s: None)
    header, rows = _rows(tmp_path / "out")
    status = header.index("status")
    assert rows[0][status] == "failed: its metrics: OverflowError: math range error"
    assert rows[1][status] == "ok" and report.failed == 1
