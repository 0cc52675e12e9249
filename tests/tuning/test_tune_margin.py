"""The margin condition from a scenario: ``[tune] ms_max`` / ``margin_weight`` read and
checked, applied by ``cam-cosim tune`` to every finished candidate, kept exact with early
stopping, held in the fingerprint (resume refuses a changed ``ms_max``) and recorded in the
tuned file's ``[tuning-provenance]``.

The system is the short Case A of ``test_tuning`` with one joint's loop measured at one
hold (a short settle, 40 tones from 2 Hz): about 0.1-0.5 s a candidate on the pythonfmu FMUs.
Its candidates fall on both sides of ``Ms = 2`` and some saturate the injection, so the
hard constraint, the soft penalty and a loop that cannot be measured are all exercised.
"""

from __future__ import annotations

import csv
import math
import tomllib

import pytest

from cam_cosim.errors import ScenarioError, UsageError
from cam_cosim.scenario.load import load_scenario
from cam_cosim.tuning.margin_condition import margin_condition_of, margin_penalty
from cam_cosim.tuning.objective import STATUS_OK, TuningObjective
from cam_cosim.tuning.tuning import tune

from test_tuning import quiet, scenario_text

MARGINS = """
[margins]
joints = [ { name = "joint1", plant_input = "arm.u1", injection = "arm.tau_m1", sign = -1, limit = "arm.u_max" } ]
points = [ { name = "hold0", "ref1.qf" = 0.0, "ref2.qf" = 0.0, "dist1.mode" = 0, "dist2.mode" = 0 } ]
settle = 0.5
amplitude = 0.1
f_min = 2.0
f_max = 200.0
frequencies = 40
"""

# Below, above Ms = 2, and one whose injection saturates the torque (not measured).
CANDIDATES = ([20.0, 0.02, 3.0, 20.0, 5.0], [60.0, 0.02, 30.0, 60.0, 5.0],
              [300.0, 0.02, 30.0, 300.0, 5.0])


# The tuning's search: Ms runs from 1.5 to 10 over these bounds, about half of it <= 2.
SEARCH = {"ctrl1.wo": [10.0, 80.0], "ctrl1.k1": [1.0, 40.0]}


def _load(tmp_path, fmu_cache, tune_extra: str, margins: str = MARGINS, name="s.toml",
          tuned=None):
    path = tmp_path / name
    text = (scenario_text(tune_extra=tune_extra) if tuned is None
            else scenario_text(tuned=tuned, tune_extra=tune_extra))
    path.write_text(text + margins)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CAM_COSIM_CACHE", str(fmu_cache))
        return load_scenario(path, run=False, tuning=True)


def _problems(exc) -> dict:
    return {p.key: p.message for p in exc.value.problems}


@pytest.mark.parametrize("extra, key, words", [
    ("ms_max = 1.0", "tune.ms_max", "> 1"),
    ("ms_max = \"2\"", "tune.ms_max", "> 1"),
    ("ms_max = 2.0\nmargin_weight = 0.0", "tune.margin_weight", "positive"),
    ("margin_weight = 3.0", "tune.margin_weight", "ms_max"),
])
def test_bad_margin_keys_are_refused_by_name(tmp_path, fmu_cache, extra, key, words):
    with pytest.raises(ScenarioError) as exc:
        _load(tmp_path, fmu_cache, extra)
    problems = _problems(exc)
    assert key in problems and words in problems[key]


def test_ms_max_needs_operating_points(tmp_path, fmu_cache):
    with pytest.raises(ScenarioError) as exc:
        _load(tmp_path, fmu_cache, "ms_max = 2.0", margins="")
    assert "[margins]" in _problems(exc)["tune.ms_max"]


def test_no_ms_max_no_margin_condition(tmp_path, fmu_cache):
    scenario = _load(tmp_path, fmu_cache, "")
    spec = scenario.tuning.system.tune
    assert spec.ms_max is None and margin_condition_of(scenario.tuning, spec) is None


@pytest.mark.parametrize("extra, weight", [("ms_max = 2.0", math.inf),
                                           ("ms_max = 2.0\nmargin_weight = 0.5", 0.5)])
def test_the_objective_adds_the_measured_penalty_exactly(tmp_path, fmu_cache, extra, weight):
    """On the FMUs: the score is the conditions' value plus margin_penalty of the
    candidate's measured Ms (a hard constraint: the penalty), nothing else."""
    scenario = _load(tmp_path, fmu_cache, extra)
    resolved, spec = scenario.tuning, scenario.tuning.system.tune
    margin = margin_condition_of(resolved, spec)
    assert margin.ms_max == 2.0 and margin.weight == weight
    with_margin = TuningObjective(resolved, spec, margin=margin)
    plain = TuningObjective(resolved, spec)
    seen = set()
    try:
        for x in CANDIDATES:
            base = plain.evaluate(x)
            got = with_margin.evaluate(x)
            ms, _ = margin.worst_ms(dict(zip(spec.names, x)))
            assert base.status == STATUS_OK
            extra_value = margin_penalty(ms, 2.0, weight, spec.penalty, base.value)
            assert got.value == min(base.value + extra_value, spec.penalty)
            assert (got.status == STATUS_OK) == (math.isfinite(ms) and (
                ms <= 2.0 or not math.isinf(weight)))
            if not got.status == STATUS_OK:
                assert got.status.startswith("margin: ")
            seen.add("inf" if not math.isfinite(ms) else ("over" if ms > 2.0 else "under"))
    finally:
        with_margin.close()
        plain.close()
    assert seen == {"inf", "over", "under"}, "the candidates no longer cover every case"


def test_a_stopped_candidate_keeps_its_bound(tmp_path, fmu_cache):
    """Early stopping stays exact: a candidate stopped at its cutoff is not measured, and
    its bound is the conditions' bound (the margin term is >= 0, so it could only add)."""
    scenario = _load(tmp_path, fmu_cache, "ms_max = 2.0")
    resolved, spec = scenario.tuning, scenario.tuning.system.tune
    objective = TuningObjective(resolved, spec, margin=margin_condition_of(resolved, spec))
    try:
        full = objective.evaluate(CANDIDATES[0])
        assert full.status == STATUS_OK
        base = TuningObjective(resolved, spec).evaluate(CANDIDATES[0]).value
        stopped = objective.evaluate(CANDIDATES[0], cutoff=base / 4)
        assert stopped.stopped and base / 4 < stopped.value <= full.value
    finally:
        objective.close()


def test_tune_honours_ms_max_records_it_and_refuses_a_changed_one(tmp_path, fmu_cache):
    scenario = _load(tmp_path, fmu_cache, "ms_max = 2.0", tuned=SEARCH)
    out = tmp_path / "out"
    echoed = []
    report = tune(scenario, out, ["issa"], population=6, iterations=1, workers=1,
                  progress=False, echo=echoed.append)
    assert any("margin condition" in line and "Ms <= 2" in line for line in echoed)
    rows = list(csv.DictReader((out / "evaluations.csv").open(newline="")))
    assert any(r["status"].startswith("margin: ") for r in rows)
    best = report.best("issa")
    assert best.fun < scenario.tuning.system.tune.penalty
    doc = tomllib.loads((out / "tuned_issa.toml").read_text())
    prov = doc["tuning-provenance"]
    assert prov["ms_max"] == 2.0 and prov["margin_weight"] == "constraint"
    assert prov["margin_points"] == ["hold0"]
    assert 1.0 < prov["ms"] <= 2.0 and prov["ms_where"] == "joint1 at hold0"
    assert "Margin condition: Ms <= 2" in (out / "report.md").read_text()
    # The folder is a tuning with ms_max = 2: another ms_max is another tuning.
    other = _load(tmp_path, fmu_cache, "ms_max = 3.0", name="s3.toml", tuned=SEARCH)
    def state():   # the folder's own marker (its file list, rewritten when held) aside
        return {p: p.read_bytes() for p in out.rglob("*")
                if p.is_file() and p.name != ".cam-cosim-folder.json"}

    files = state()
    with pytest.raises(UsageError, match="ms_max"):
        tune(other, out, ["issa"], population=6, iterations=1, workers=1, progress=False,
             echo=quiet)
    assert state() == files


def test_a_margins_table_the_tuned_system_cannot_measure_is_refused_before_anything_runs(
        tmp_path, fmu_cache, cli_cache, capsys):
    """`cam-cosim tune` with ms_max and an injection the plant lacks: exit 2, the key
    named, no output folder."""
    from cam_cosim.cli import main

    path = tmp_path / "bad.toml"
    path.write_text(scenario_text(tuned=SEARCH, tune_extra="ms_max = 2.0")
                    + MARGINS.replace('"arm.tau_m1"', '"arm.tau_mx"'))
    out = tmp_path / "out"
    assert main(["tune", str(path), "--workers", "1", "--no-progress", "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert "margins.joints[0].injection" in err and "tau_mx" in err
    assert not out.exists()
