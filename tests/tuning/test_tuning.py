"""Tests of :mod:`cam_cosim.tuning.tuning`: determinism across workers and Dask, checkpoint/resume,
penalties, the evaluation log, the output files and the ``tune`` subcommand.

The FMU tests tune a short version of Case A (the same seven FMUs and wiring, stop = 0.3 s,
about 20 ms per evaluation) on a tiny budget (population 4, 3 iterations). The bounds of
``ctrl1.beta`` reach below its declared minimum 0, so that about a third of the candidates
are penalised and every test also covers penalties. Results are compared with ``==``: the
claim under test is that the same seed gives the *same* computation, bit for bit, whatever
evaluates it.
"""

from __future__ import annotations

import csv
import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from dataclasses import replace

from cam_cosim.cli import main
from cam_cosim.errors import ScenarioError, UsageError
from cam_cosim.scenario.load import load_scenario
from cam_cosim.scenario.parse import read_scenario
from cam_cosim.scenario.system import TuneSpec
from cam_cosim.scenario.toml_writer import write_parameter_file
from cam_cosim.tuning.objective import Evaluation, TuningObjective, objective_value
from cam_cosim.tuning.tuning import tune
from cam_cosim.tuning.tuning_store import EvaluationLog

ROOT = Path(__file__).resolve().parents[2]

# Case A's controller parameters (a subset of its [tune] table, same bounds except beta's).
TUNED = {"ctrl1.wo": [10.0, 1000.0], "ctrl1.beta": [-0.25, 0.5], "ctrl1.k1": [0.1, 100.0],
         "ctrl2.wo": [10.0, 1000.0], "ctrl2.k2": [0.1, 500.0]}
GAINS = "mbar = {mbar}, wo = 60.0, beta = 0.02, k1 = 30.0, k2 = 5.0"


def _instances(ctrl1: str, ctrl2: str) -> str:
    return f"""
[instances.arm]
fmu = "manipulator"
[instances.ref1]
fmu = "joint_reference"
parameters = {{ mode = 0, q0 = 0.0, qf = 1.0471975511965976, t_step = 0.0 }}
[instances.ref2]
fmu = "joint_reference"
parameters = {{ mode = 0, q0 = 0.0, qf = -1.0471975511965976, t_step = 0.0 }}
[instances.dist1]
fmu = "disturbance"
parameters = {{ mode = 1, amplitude = 2.0, omega = 3.141592653589793 }}
[instances.dist2]
fmu = "disturbance"
parameters = {{ mode = 1, amplitude = 2.0, omega = 3.141592653589793 }}
[instances.ctrl1]
fmu = "fntsmc_leso"
{ctrl1}
[instances.ctrl2]
fmu = "fntsmc_leso"
{ctrl2}
"""


def _wiring() -> str:
    lines = []
    for j in (1, 2):
        pairs = [(f"ref{j}.q_ref", f"ctrl{j}.q_ref"), (f"ref{j}.dq_ref", f"ctrl{j}.dq_ref"),
                 (f"ref{j}.ddq_ref", f"ctrl{j}.ddq_ref"), (f"arm.q{j}", f"ctrl{j}.q"),
                 (f"arm.dq{j}", f"ctrl{j}.dq"), (f"ctrl{j}.tau", f"arm.u{j}"),
                 (f"dist{j}.tau", f"arm.tau_ext{j}")]
        lines += [f'[[connections]]\nfrom = "{a}"\nto = "{b}"' for a, b in pairs]
    return "\n".join(lines)


def scenario_text(tuned=TUNED, tune_extra: str = "", record_extra=(), ctrl1=None,
                  ctrl2=None, with_tune: bool = True) -> str:
    """Case A's system, stop = 0.3 s, with a [tune] table over ``tuned``."""
    ctrl1 = ctrl1 or f"parameters = {{ {GAINS.format(mbar=0.029)} }}"
    ctrl2 = ctrl2 or f"parameters = {{ {GAINS.format(mbar=0.021)} }}"
    record = ["ref1.q_ref", "ref2.q_ref", "arm.q1", "arm.q2", "ctrl1.tau", "ctrl2.tau",
              *record_extra]
    text = f"""
[simulation]
name = "case_a_short"
start = 0.0
stop = 0.3
step = 1e-3
algorithm = "jacobi"
{_instances(ctrl1, ctrl2)}
{_wiring()}

[record]
variables = {json.dumps(record)}

[metrics]
errors = [
    {{ name = "joint1", reference = "ref1.q_ref", measured = "arm.q1" }},
    {{ name = "joint2", reference = "ref2.q_ref", measured = "arm.q2" }},
]
torques = ["ctrl1.tau", "ctrl2.tau"]
"""
    if with_tune:
        params = ", ".join(f'"{k}" = [{lo!r}, {hi!r}]' for k, (lo, hi) in tuned.items())
        text += f"""
[tune]
parameters = {{ {params} }}
objective = "itae"
population = 4
iterations = 3
runs = 1
seed = 3
{tune_extra}
"""
    return text


def quiet(*_args):
    """An ``echo`` that prints nothing."""


@pytest.fixture(scope="module")
def case(tmp_path_factory, fmu_cache):
    """``(scenario path, Scenario, TuneSpec)`` of the short Case A, loaded for tuning, FMUs
    from the session cache."""
    path = tmp_path_factory.mktemp("scenario") / "case_a_short.toml"
    path.write_text(scenario_text())
    return path, load_for_tuning(path, fmu_cache), None


def load_for_tuning(path, fmu_cache):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CAM_COSIM_CACHE", str(fmu_cache))
        return load_scenario(path, run=False, tuning=True)


def spec_of(case):
    return case[1].tuning.system.tune


@pytest.fixture(scope="module")
def reference(case, tmp_path_factory):
    """An uninterrupted ISSA + ABC tuning on 1 worker: ``(TuneReport, out_dir, echoed)``."""
    out = tmp_path_factory.mktemp("reference")
    echoed = []
    report = tune(case[1], out, ["issa", "abc"], workers=1, progress=False,
                  echo=echoed.append)
    return report, out, echoed


def outcome_key(report, algorithm="issa"):
    """Everything a run's result is made of, except wall times."""
    return [(r.seed, r.x, r.fun, r.history, r.n_evaluations, r.n_penalised, r.n_stopped)
            for r in report.runs[algorithm]]


def log_rows(out_dir: Path):
    """Rows of ``evaluations.csv`` without the wall-time column."""
    with (out_dir / "evaluations.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    return [row[:-2] + row[-1:] for row in rows]


# --------------------------------------------------------------------------- pure parts
def test_evaluation_log_round_trips_bit_identically_and_drops_a_cut_last_line(tmp_path):
    names = ("a.x", "b.y")
    rng = np.random.default_rng(7)
    X = rng.uniform(-1.0, 1.0, size=(5, 2)) * np.array([1e-7, 3e5])
    evals = [Evaluation(float(v), "ok", 0.1) for v in rng.standard_normal(5) / 3.0]
    log = EvaluationLog(tmp_path / "e.csv", names)
    for x, ev in zip(X, evals):
        log.append("issa", 0, 1, x, ev)
    log.append("issa", 0, 2, X[0], Evaluation(99.0, "ok", 0.0))  # already logged: ignored
    log.sync()
    log.close()
    with (tmp_path / "e.csv").open("a") as fh:  # a row cut short by a killed process
        fh.write("issa,0,3,0.12")
    again = EvaluationLog(tmp_path / "e.csv", names)
    assert len(again.cache) == 5
    for x, ev in zip(X, evals):
        assert again.get("issa", 0, x).value == ev.value  # bit-identical through the CSV
    assert again.get("issa", 1, X[0]) is None  # keyed by run
    again.append("ssa", 0, 0, X[1], evals[1])
    again.close()
    rows = list(csv.reader((tmp_path / "e.csv").open(newline="")))
    assert rows[0] == ["algorithm", "run", "iteration", "a.x", "b.y", "objective", "status",
                       "wall_time_s", "simulated_s"]
    assert len(rows) == 1 + 6 and all(len(r) == 9 for r in rows)


def test_evaluation_log_refuses_another_tunings_columns(tmp_path):
    EvaluationLog(tmp_path / "e.csv", ("a.x",)).close()
    with pytest.raises(ScenarioError, match="expected columns"):
        EvaluationLog(tmp_path / "e.csv", ("a.x", "a.y"))


def test_parameter_file_reads_back_exactly(tmp_path):
    import tomllib

    x = [0.1 + 0.2, 1.0 / 3.0, 123456.789e-3]
    write_parameter_file(tmp_path / "p.toml", ["c1.k", "c2.k", "c1.w"], x, comment="a\nb")
    doc = tomllib.loads((tmp_path / "p.toml").read_text())
    assert doc == {"c1": {"k": x[0], "w": x[2]}, "c2": {"k": x[1]}}


def test_parameter_file_keeps_the_untuned_parameters_of_the_tuned_instances(tmp_path):
    import tomllib

    write_parameter_file(tmp_path / "p.toml", ["c1.k"], [2.5],
                         fixed={"c1": {"mbar": 0.029, "mode": 1, "on": True, "k": 9.0}})
    doc = tomllib.loads((tmp_path / "p.toml").read_text())
    # the tuned value wins over the one the scenario had; the others are kept as they were
    assert doc == {"c1": {"mbar": 0.029, "mode": 1, "on": True, "k": 2.5}}


# --------------------------------------------------------------------------- determinism
@pytest.mark.integration
def test_same_seed_same_result_on_one_and_two_workers(case, reference, tmp_path):
    scenario, spec = case[1], spec_of(case)
    ref, ref_dir, _ = reference
    one = tune(scenario, tmp_path / "w1", ["issa"], workers=1, progress=False, echo=quiet)
    two = tune(scenario, tmp_path / "w2", ["issa"], workers=2, progress=False, echo=quiet)
    assert outcome_key(one) == outcome_key(ref)
    assert outcome_key(two) == outcome_key(ref)
    # The same evaluations, logged in the same order.
    ref_issa = [r for r in log_rows(ref_dir) if r[0] != "abc"]
    assert log_rows(tmp_path / "w2") == ref_issa
    assert len(ref_issa) > 1 + spec.population
    # ... and the seed matters.
    other = tune(scenario, tmp_path / "seed", ["issa"], seed=spec.seed + 1, workers=1,
                 progress=False, echo=quiet)
    assert other.runs["issa"][0].x != ref.runs["issa"][0].x


@pytest.mark.integration
@pytest.mark.parametrize("processes", [True, False], ids=["2-processes", "1-process-2-threads"])
def test_dask_local_cluster_gives_the_local_result(case, reference, tmp_path, processes):
    distributed = pytest.importorskip("distributed")
    ref, _, _ = reference
    # Two threads in one process exercise the one-objective-per-thread rule: sharing one
    # set of FMU instances between concurrent tasks would corrupt the runs.
    kwargs = ({"n_workers": 2, "threads_per_worker": 1} if processes
              else {"n_workers": 1, "threads_per_worker": 2})

    def alive():  # nested, so that Dask ships it by value to the workers
        from cam_cosim.engine import evaluators

        return len(evaluators._DASK_OBJECTIVES)

    with distributed.LocalCluster(processes=processes, dashboard_address=None,
                                  **kwargs) as cluster, distributed.Client(cluster) as client:
        report = tune(case[1], tmp_path / "dask", ["issa"], scheduler=client,
                      progress=False, echo=quiet)
        assert sum(client.run(alive).values()) == 0  # close() freed the workers' FMUs
    assert outcome_key(report) == outcome_key(ref)


# --------------------------------------------------------------------------- resume
def _interrupt_after(monkeypatch, n_calls: int):
    """Make the in-process objective raise KeyboardInterrupt at call ``n_calls``; return the
    list of evaluated points (the interrupted call not included)."""
    real = TuningObjective.evaluate
    calls = []
    state = {"armed": True}

    def evaluate(self, x, cutoff=math.inf):
        if state["armed"] and len(calls) + 1 == n_calls:
            raise KeyboardInterrupt
        calls.append(tuple(float(v) for v in x))
        return real(self, x, cutoff)

    monkeypatch.setattr(TuningObjective, "evaluate", evaluate)
    return calls, state


@pytest.mark.integration
def test_resume_after_interrupt_equals_uninterrupted_run_without_recomputing(
        case, reference, tmp_path, monkeypatch):
    scenario, spec = case[1], spec_of(case)
    ref, ref_dir, _ = reference
    out = tmp_path / "cut"
    # ISSA costs 4 + 3 * 4 = 16 evaluations; stop in the middle of ABC's second batch.
    calls, state = _interrupt_after(monkeypatch, 16 + 4 + 3)
    with pytest.raises(KeyboardInterrupt):
        tune(scenario, out, ["issa", "abc"], workers=1, progress=False, echo=quiet)
    logged = {tuple(map(float, r[3:3 + len(spec.names)])) for r in log_rows(out)[1:]
              if r[0] == "abc"}
    assert len(logged) == 4 + 2  # ABC's initial population and 2 of its first batch
    assert (out / "issa" / "run_00" / "result.json").exists()
    checkpoint = json.loads((out / "abc" / "run_00" / "checkpoint.json").read_text())
    assert checkpoint["optimizer"]["iteration"] == 0
    assert checkpoint["n_penalised"] > 0  # so that the resumed count is tested too

    calls.clear()
    state["armed"] = False
    resumed = tune(scenario, out, ["issa", "abc"], workers=1, progress=False, echo=quiet)
    for alg in ("issa", "abc"):
        assert outcome_key(resumed, alg) == outcome_key(ref, alg)
    assert not logged & set(calls), "an evaluation logged before the interruption was redone"
    ref_rows = [r for r in log_rows(ref_dir)[1:] if r[0] == "abc"]
    assert len(calls) == len(ref_rows) - len(logged)
    assert log_rows(out) == log_rows(ref_dir)


@pytest.mark.integration
def test_out_dir_of_another_tuning_is_refused(case, reference, tmp_path):
    _, ref_dir, _ = reference
    with pytest.raises(UsageError, match="--population.*population = 4, not 5"):
        tune(case[1], ref_dir, ["issa"], population=5, workers=1, progress=False,
             echo=quiet)


# --------------------------------------------------------------------------- penalties
@pytest.mark.integration
def test_failing_candidates_are_penalised_and_the_instance_recovers(case):
    system = case[1].tuning
    spec = TuneSpec(names=("ctrl1.beta", "ctrl1.k1"), bounds=((0.0, 0.5), (0.1, 100.0)),
                    penalty=123.0)
    objective = TuningObjective(system, spec)
    good = objective.evaluate([0.02, 30.0])
    assert good.status == "ok" and 0.0 < good.value < spec.penalty
    # beta = 0 is within the declared range (>= 0) but the FMU rejects it at initialization
    rejected = objective.evaluate([0.0, 30.0])
    assert rejected.value == spec.penalty
    assert rejected.status.startswith("failed:")
    assert "ctrl1" in rejected.status and "fmi2ExitInitializationMode" in rejected.status
    # below the declared minimum: refused by the master before running
    refused = objective.evaluate([-0.1, 30.0])
    assert refused.value == spec.penalty
    assert refused.status.startswith("error:") and "minimum" in refused.status
    # after failures the reused instances give exactly the value of a fresh set
    again = objective.evaluate([0.02, 30.0])
    fresh = TuningObjective(system, spec)
    assert again.status == "ok" and again.value == good.value == fresh([0.02, 30.0])
    objective.close()
    fresh.close()

    slow = TuningObjective(system, replace(spec, time_limit=1e-9))
    late = slow.evaluate([0.02, 30.0])
    assert late.value == spec.penalty and "wall-time limit" in late.status
    capped = TuningObjective(system, replace(spec, penalty=1e-9))
    diverged = capped.evaluate([0.02, 30.0])
    assert diverged.value == 1e-9 and diverged.status.startswith("diverged:")
    slow.close()
    capped.close()


@pytest.mark.integration
def test_tuning_goes_on_past_penalised_candidates(reference):
    report, out, echoed = reference
    spec = report.spec
    assert any("ctrl1.beta" in w and "declared range" in w for w in echoed)
    rows = list(csv.DictReader((out / "evaluations.csv").open(newline="")))
    for alg in ("issa", "abc"):
        run = report.runs[alg][0]
        mine = [r for r in rows if r["algorithm"] == alg]
        bad = [r for r in mine if r["status"] not in ("ok",)
               and not r["status"].startswith("stopped")]
        ok = [r for r in mine if r["status"] == "ok"]
        stopped = [r for r in mine if r["status"].startswith("stopped")]
        assert bad and ok, "the seed should give both kinds of candidates"
        assert run.n_stopped == len(stopped)
        assert all(float(r["objective"]) > run.fun for r in stopped)
        # below beta's declared minimum: refused, penalised, logged with why
        assert all(float(r["ctrl1.beta"]) < 0.0 and float(r["objective"]) == spec.penalty
                   and r["status"].startswith("error:") and "minimum" in r["status"]
                   for r in bad)
        assert all(float(r["ctrl1.beta"]) >= 0.0 and float(r["objective"]) < spec.penalty
                   for r in ok)
        assert run.n_penalised == len(bad) and len(mine) == run.n_evaluations
        assert run.fun == min(float(r["objective"]) for r in ok)
        # it went on until the budget (the same for every algorithm) was spent
        assert run.n_evaluations == spec.population * (spec.iterations + 1)


@pytest.mark.integration
def test_a_tuning_where_every_run_times_out_finishes_and_says_so(tmp_path, fmu_cache):
    # 1e-9 s: every run is stopped by the watchdog at its first check (step 256 of 300)
    tuned = {k: [max(lo, 0.001), hi] for k, (lo, hi) in TUNED.items()}
    path = tmp_path / "slow.toml"
    path.write_text(scenario_text(tuned, tune_extra="time_limit = 1e-9"))
    report = tune(load_for_tuning(path, fmu_cache), tmp_path / "out", ["issa"], population=2,
                  iterations=1, workers=1, progress=False, echo=quiet)
    tmp_path = tmp_path / "out"
    run = report.runs["issa"][0]
    assert run.fun == report.spec.penalty and run.n_penalised == run.n_evaluations == 4
    rows = list(csv.DictReader((tmp_path / "evaluations.csv").open(newline="")))
    assert len(rows) == 4
    assert all(r["status"].startswith("failed:") and "wall-time limit" in r["status"]
               for r in rows)
    assert "every issa candidate was penalised" in (tmp_path / "report.md").read_text()


@pytest.mark.integration
def test_a_name_that_cannot_be_tuned_stops_before_anything_is_written(tmp_path, cli_cache,
                                                                      capsys):
    for name, why in (("ctrl1.kk1", "no variable 'kk1'"), ("ctrl1.use_dq", "Integer")):
        path = tmp_path / f"{name}.toml"
        path.write_text(scenario_text({**TUNED, name: [0.0, 1.0]}))
        with pytest.raises(ScenarioError, match=why):
            load_scenario(path, run=False, tuning=True)
        out = tmp_path / f"out_{name}"
        assert main(_cli_args(path, out)) == 2
        assert why in capsys.readouterr().err
        assert not out.exists()


# --------------------------------------------------------------------------- log, outputs
@pytest.mark.integration
def test_log_has_one_row_per_distinct_evaluation_and_reproduces(case, reference):
    system = case[1].tuning
    report, out, _ = reference
    spec = report.spec
    rows = list(csv.DictReader((out / "evaluations.csv").open(newline="")))
    keys = [(r["algorithm"], r["run"], tuple(r[n] for n in spec.names)) for r in rows]
    assert len(keys) == len(set(keys))
    for alg in ("issa", "abc"):
        run = report.runs[alg][0]
        mine = [r for r in rows if r["algorithm"] == alg]
        assert len(mine) <= run.n_evaluations
        assert {r["status"] for r in mine} <= {"ok"} | {
            r["status"] for r in mine if r["status"].startswith(("error:", "stopped at t="))}
        # the best row holds the run's result exactly
        best = min(mine, key=lambda r: float(r["objective"]))
        assert [float(best[n]) for n in spec.names] == run.x
        assert float(best["objective"]) == run.fun
        assert int(best["iteration"]) <= spec.iterations
    # logged evaluations, recomputed, give the logged values bit for bit; a stopped one,
    # run to the end, ends above its logged lower bound and above its cutoff
    objective = TuningObjective(system, spec)
    stopped = [r for r in rows if r["status"].startswith("stopped")]
    assert stopped, "the reference tuning should stop some candidates"
    for row in rows[::7] + stopped[:4]:
        x = [float(row[n]) for n in spec.names]
        if row["status"].startswith("stopped"):
            cutoff = float(row["status"].rsplit("cutoff ", 1)[1])
            again = objective.evaluate(x, cutoff)
            assert (again.value, again.status) == (float(row["objective"]), row["status"])
            full = objective.evaluate(x)
            assert full.status != "ok" or full.value >= float(row["objective"]) > cutoff
        else:
            got = objective.evaluate(x)
            assert (got.value, got.status) == (float(row["objective"]), row["status"])
    objective.close()


@pytest.mark.integration
def test_outputs_and_tuned_parameter_file_drive_a_scenario(case, reference, tmp_path,
                                                           fmu_cache, monkeypatch):
    from cam_cosim.engine.execution import Execution
    from cam_cosim.fmi.fmu_build import ensure_built

    spec = spec_of(case)
    report, out, _ = reference
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["algorithms"]) == {"issa", "abc"}
    assert summary["algorithms"]["issa"]["best"] == report.best("issa").fun
    assert summary["parameters"] == list(spec.names)
    assert "| issa |" in (out / "report.md").read_text()
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "tuned_abc.toml").is_file()

    best = report.best("issa")
    tuned = out / "tuned_issa.toml"
    # the file says what produced it: scenario, control step, seed, budget, objective
    import tomllib
    from cam_cosim.scenario.toml_writer import PROVENANCE_TABLE
    prov = tomllib.loads(tuned.read_text())[PROVENANCE_TABLE]
    assert prov["scenario"] == "case_a_short"
    assert prov["algorithm"] == "issa" and prov["seed"] == best.seed
    assert prov["seeds"] == [r.seed for r in report.runs["issa"]]
    assert (prov["population"], prov["iterations"]) == (spec.population, spec.iterations)
    assert prov["evaluations"] == best.n_evaluations and prov["value"] == best.fun
    assert prov["objective"] == spec.objective
    assert prov["step_s"] == 1e-3       # the scenario's step; the controllers' rate is 1
    # The tuned file holds only the tuned gains; mbar (not tuned) stays inline.
    text = scenario_text(
        ctrl1=f'parameters_file = "{tuned}"\nparameters = {{ mbar = 0.029, k2 = 5.0 }}',
        ctrl2=f'parameters_file = "{tuned}"\n'
              'parameters = { mbar = 0.021, beta = 0.02, k1 = 30.0 }',
        record_extra=spec.names, with_tune=False)
    path = tmp_path / "tuned.toml"
    path.write_text(text)
    monkeypatch.setenv("CAM_COSIM_CACHE", str(fmu_cache))
    system = read_scenario(path, build=ensure_built)
    for name, value in zip(spec.names, best.x):
        inst, param = name.split(".")
        assert system.instances[inst].parameters[param] == value
    with Execution(system) as ex:
        result = ex.run(raise_errors=True)
    for name, value in zip(spec.names, best.x):
        assert np.all(result.data[name] == value), name  # what the FMUs actually used
    assert objective_value(result.data, system.metrics, TuneSpec()) == best.fun


# --------------------------------------------------------------------------- CLI
def _cli_args(scenario, out, *extra):
    return ["tune", str(scenario), "--population", "4", "--iterations", "2", "--runs", "1",
            "--workers", "1", "--no-progress", "--out", str(out), *extra]


@pytest.mark.integration
def test_cli_tune_writes_the_folder_and_resumes(case, tmp_path, cli_cache, monkeypatch,
                                                 capsys):
    scenario = case[0]
    assert main(_cli_args(scenario, tmp_path / "full", "--compare", "issa,abc")) == 0
    full = tmp_path / "full"
    for name in ("summary.json", "report.md", "convergence.png", "tuned_issa.toml",
                 "tuned_abc.toml", "evaluations.csv", "tune.json"):
        assert (full / name).is_file(), name
    assert json.loads((full / "tune.json").read_text())["algorithms"] == ["issa", "abc"]
    capsys.readouterr()

    calls, state = _interrupt_after(monkeypatch, 12 + 6)
    assert main(_cli_args(scenario, tmp_path / "cut", "--compare", "issa,abc")) == 130
    assert "interrupted" in capsys.readouterr().err
    state["armed"] = False
    n_before = len(calls)
    assert main(["tune", str(scenario), "--resume", str(tmp_path / "cut"), "--workers", "1",
                 "--no-progress"]) == 0
    assert len(calls) - n_before == len(log_rows(full)) - 1 - (12 + 5)
    got = json.loads((tmp_path / "cut" / "summary.json").read_text())["algorithms"]
    want = json.loads((full / "summary.json").read_text())["algorithms"]
    for alg in ("issa", "abc"):
        assert got[alg]["x"] == want[alg]["x"] and got[alg]["best"] == want[alg]["best"]


@pytest.mark.integration
def test_cli_bad_input_exits_2_with_a_message(case, tmp_path, cli_cache, capsys):
    scenario = case[0]
    assert main(_cli_args(scenario, tmp_path / "a", "--compare", "issa,pso")) == 2
    err = capsys.readouterr().err
    assert "--compare" in err and "pso" in err and "issa, ssa, abc" in err
    assert not (tmp_path / "a").exists()

    no_tune = tmp_path / "no_tune.toml"
    no_tune.write_text(scenario_text(with_tune=False))
    assert main(_cli_args(no_tune, tmp_path / "b")) == 2
    assert "a [tune] table is needed" in capsys.readouterr().err

    assert main(_cli_args(scenario, tmp_path / "c", "--population", "1")) == 2
    assert "--population" in capsys.readouterr().err

    assert main(["tune", str(scenario), "--resume", str(tmp_path), "--no-progress"]) == 2
    assert "not a tuning folder" in capsys.readouterr().err


def test_log_scaled_parameters_are_searched_in_log10_and_reported_as_values():
    spec = TuneSpec(names=("c.a", "c.b"), bounds=((10.0, 1000.0), (-1.0, 1.0)),
                    scales=("log", "linear"))
    assert spec.search_bounds() == [(1.0, 3.0), (-1.0, 1.0)]
    U = np.array([[1.0, -1.0], [2.0, 0.25], [3.0, 1.0]])
    X = spec.to_values(U)
    np.testing.assert_allclose(X[:, 0], [10.0, 100.0, 1000.0], rtol=1e-15)
    np.testing.assert_array_equal(X[:, 1], U[:, 1])
    assert X[:, 0].max() <= 1000.0 and X[:, 0].min() >= 10.0
    # uniform in the optimizer's coordinates = log-uniform in the value
    rng = np.random.default_rng(0)
    values = spec.to_values(np.column_stack([rng.uniform(1, 3, 4000), np.zeros(4000)]))[:, 0]
    assert 0.45 < np.mean(values < 100.0) < 0.55


def test_log_scale_bounds_are_validated(tmp_path):
    text = (ROOT / "scenarios" / "case_a.toml").read_text()
    start = text.index("parameters = {", text.index("\n[tune]\n"))
    end = text.index("\n", start)
    bad = (text[:start] + 'parameters = { "ctrl1.wo" = [0.0, 100.0, "log"], '
           '"ctrl1.k1" = [1.0, 10.0, "cubic"], "ctrl1.k2" = [1.0, 10.0, "log"] }' + text[end:])
    (tmp_path / "gains").mkdir()
    for f in (ROOT / "scenarios" / "gains").glob("*.toml"):
        (tmp_path / "gains" / f.name).write_text(f.read_text())
    path = tmp_path / "a.toml"
    path.write_text(bad)
    with pytest.raises(ScenarioError) as info:
        read_scenario(path)
    problems = {p.key.replace('"', ""): p.message for p in info.value.problems}
    assert set(problems) == {"tune.parameters.ctrl1.wo", "tune.parameters.ctrl1.k1"}
    assert "lo > 0" in problems["tune.parameters.ctrl1.wo"]
    assert "log" in problems["tune.parameters.ctrl1.k1"]


@pytest.mark.integration
def test_cli_resume_refuses_settings_that_contradict_the_tuning(case, tmp_path, cli_cache,
                                                                capsys):
    out = tmp_path / "r"
    assert main(_cli_args(case[0], out)) == 0
    files = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(["tune", "--resume", str(out), "--population", "9", "--seed", "3",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--population" in err and "population = 4, not 9" in err
    assert "--seed" not in err   # 3 is the seed it has
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == files
    # What it was started with, asked for again or not at all, resumes (nothing to do).
    assert main(["tune", "--resume", str(out), "--population", "4", "--workers", "1",
                 "--no-progress"]) == 0


@pytest.mark.integration
def test_cutoffs_change_nothing_but_the_time(case, reference, tmp_path, capsys):
    ref, ref_dir, _ = reference   # cutoffs on (the default)
    stopped = sum(r.n_stopped for runs in ref.runs.values() for r in runs)
    assert stopped > 0, "the comparison would be vacuous"
    plain = tune(case[1], tmp_path / "plain", ["issa", "abc"], workers=1, cutoffs=False,
                 progress=False, echo=quiet)
    for alg in ("issa", "abc"):
        a, b = ref.runs[alg][0], plain.runs[alg][0]
        assert (a.x, a.fun, a.n_evaluations) == (b.x, b.fun, b.n_evaluations)
        # the same sequence of food sources (the best point after every iteration)
        assert [(h["best"], h["food_source"]) for h in a.history] == \
               [(h["best"], h["food_source"]) for h in b.history]
        assert b.n_stopped == 0 and a.simulated_fraction <= b.simulated_fraction
        assert (ref_dir / f"tuned_{alg}.toml").read_text() == \
               (tmp_path / "plain" / f"tuned_{alg}.toml").read_text()
    assert ref.runs["issa"][0].simulated_fraction < plain.runs["issa"][0].simulated_fraction
    # and the command line's --no-cutoff is that switch
    out = tmp_path / "cli"
    assert main(_cli_args(case[0], out, "--no-cutoff")) == 0
    rows = list(csv.DictReader((out / "evaluations.csv").open(newline="")))
    assert rows and not any(r["status"].startswith("stopped") for r in rows)


# --------------------------------------------------------------------------- robust tuning
ROBUST_SWEEP = """
[sweep]
points = [
    { name = "nominal" },
    { name = "heavy", "arm.m2" = 0.104, "dist1.amplitude" = 3.0 },
    { name = "calm", "dist1.amplitude" = 0.0, "dist2.amplitude" = 0.0 },
]
"""


@pytest.fixture(scope="module")
def robust_cases(tmp_path_factory, fmu_cache):
    """The short Case A scored on three plants, aggregated as mean, max and p50."""
    out = {}
    for how in ("mean", "max", "p50"):
        path = tmp_path_factory.mktemp("robust") / f"robust_{how}.toml"
        path.write_text(scenario_text(tune_extra=f'conditions = "sweep"\naggregate = "{how}"')
                        + ROBUST_SWEEP)
        out[how] = load_for_tuning(path, fmu_cache)
    return out


@pytest.mark.parametrize("how", ["mean", "max", "p50"])
def test_a_robust_score_aggregates_the_conditions_objectives(robust_cases, how):
    from cam_cosim.tuning.tuning import tuning_conditions
    scenario = robust_cases[how]
    resolved, spec = scenario.tuning, scenario.tuning.system.tune
    conditions = tuning_conditions(resolved, spec)
    assert [c.label for c in conditions] == ["nominal", "heavy", "calm"]
    assert conditions[1].values == {"arm.m2": 0.104, "dist1.amplitude": 3.0}
    assert all(c.system is None for c in conditions)   # points run on the tuned system
    x = [60.0, 0.02, 30.0, 60.0, 5.0]
    robust = TuningObjective(resolved, spec, conditions)
    each = [TuningObjective(resolved, spec, [c]).evaluate(x).value for c in conditions]
    assert len(set(each)) == 3            # the conditions are different plants
    expected = {"mean": sum(each) / 3, "max": max(each), "p50": sorted(each)[1]}[how]
    got = robust.evaluate(x)
    assert got.status == "ok" and got.value == pytest.approx(expected, rel=1e-15)
    # A cutoff below the score stops it, with a lower bound above the cutoff; mean and max
    # stop early, a percentile cannot.
    cut = 0.5 * expected
    stopped = robust.evaluate(x, cutoff=cut)
    if how == "p50":
        assert stopped.status == "ok" and stopped.value == got.value
    else:
        assert stopped.stopped and cut < stopped.value <= got.value
        assert stopped.simulated < got.simulated
    for o in [robust]:
        o.close()


def test_robust_tuning_with_cutoffs_equals_without(robust_cases, tmp_path):
    scenario = robust_cases["mean"]
    a = tune(scenario, tmp_path / "cut", ["issa"], workers=1, progress=False, echo=quiet)
    b = tune(scenario, tmp_path / "plain", ["issa"], workers=1, cutoffs=False,
             progress=False, echo=quiet)
    ra, rb = a.runs["issa"][0], b.runs["issa"][0]
    assert (ra.x, ra.fun) == (rb.x, rb.fun) and ra.n_stopped > 0 == rb.n_stopped
    assert [h["food_source"] for h in ra.history] == [h["food_source"] for h in rb.history]
    assert "aggregated as mean" in (tmp_path / "cut" / "report.md").read_text()
    parts = json.loads((tmp_path / "cut" / "summary.json").read_text())[
        "algorithms"]["issa"]["per_condition"]
    assert list(parts) == ["nominal", "heavy", "calm"]
    assert sum(p["value"] for p in parts.values()) / 3 == pytest.approx(ra.fun, rel=1e-15)
    fp = json.loads((tmp_path / "cut" / "fingerprint.json").read_text())
    assert [p[0] for p in fp["settings"]["condition_points"]] == ["nominal", "heavy", "calm"]


def test_robust_tuning_input_is_checked(tmp_path, fmu_cache):
    no_sweep = tmp_path / "no_sweep.toml"
    no_sweep.write_text(scenario_text(tune_extra='conditions = "sweep"\naggregate = "p100"'))
    with pytest.raises(ScenarioError) as info:
        load_for_tuning(no_sweep, fmu_cache)
    text = str(info.value)
    assert "tune.aggregate" in text and "percentile" in text
    overlap = tmp_path / "overlap.toml"
    overlap.write_text(scenario_text(tune_extra='conditions = "sweep"')
                       + '[sweep]\ngrid = { "ctrl1.wo" = [50.0, 70.0] }\n')
    with pytest.raises(ScenarioError) as info:
        load_for_tuning(overlap, fmu_cache)
    assert "ctrl1.wo both tuned and swept" in str(info.value)
    missing = tmp_path / "missing.toml"
    missing.write_text(scenario_text(tune_extra='conditions = "sweep"'))
    with pytest.raises(ScenarioError) as info:
        load_for_tuning(missing, fmu_cache)
    assert "no [sweep] table" in str(info.value)


# ----------------------------------------------------------- robust tuning over variants
ROBUST_VARIANTS = """
[compare.posture_a]
label = "Case A's posture"

[compare.posture_b]
label = "Case B's posture, a heavier disturbance"
instances.ref1 = { fmu = "joint_reference", parameters = { mode = 0, q0 = 0.0, qf = 0.7853981633974483, t_step = 0.0 } }
instances.ref2 = { fmu = "joint_reference", parameters = { mode = 0, q0 = 0.0, qf = 0.7853981633974483, t_step = 0.0 } }
instances.dist1 = { fmu = "disturbance", parameters = { mode = 1, amplitude = 3.0, omega = 3.141592653589793 } }
"""


@pytest.fixture(scope="module")
def variant_cases(tmp_path_factory, fmu_cache):
    """The short Case A scored on two variants (two postures), as mean and max; and each
    variant tuned alone, the reference the robust score must equal."""
    out = {}
    folder = tmp_path_factory.mktemp("robust_variants")
    for key, extra in (("mean", 'conditions = ["posture_a", "posture_b"]'),
                       ("max", 'conditions = ["posture_b", "posture_a"]\naggregate = "max"'),
                       ("a", 'variant = "posture_a"'), ("b", 'variant = "posture_b"')):
        path = folder / f"variants_{key}.toml"
        path.write_text(scenario_text(tune_extra=extra) + ROBUST_VARIANTS)
        out[key] = load_for_tuning(path, fmu_cache)
    return out


@pytest.mark.parametrize("how", ["mean", "max"])
def test_a_robust_score_over_variants_aggregates_each_variant_tuned_alone(variant_cases,
                                                                          how):
    from cam_cosim.tuning.tuning import tuning_conditions
    scenario = variant_cases[how]
    resolved, spec = scenario.tuning, scenario.tuning.system.tune
    conditions = tuning_conditions(resolved, spec, scenario.tuning_variants)
    order = ["posture_a", "posture_b"] if how == "mean" else ["posture_b", "posture_a"]
    assert [c.label for c in conditions] == order
    assert all(c.values == {} and c.system is scenario.tuning_variants[c.label]
               for c in conditions)
    x = [60.0, 0.02, 30.0, 60.0, 5.0]
    alone = {}
    for key, name in (("a", "posture_a"), ("b", "posture_b")):
        single = variant_cases[key]
        objective = TuningObjective(single.tuning, single.tuning.system.tune)
        alone[name] = objective.evaluate(x).value
        objective.close()
    assert alone["posture_a"] != alone["posture_b"]   # the variants are different systems
    expected = (sum(alone.values()) / 2 if how == "mean" else max(alone.values()))
    robust = TuningObjective(resolved, spec, conditions)
    got = robust.evaluate(x)
    assert got.status == "ok" and got.value == pytest.approx(expected, rel=1e-15)
    # the pickled objective (what a worker gets) scores the same
    again = pickle.loads(pickle.dumps(robust)).evaluate(x)
    assert again.value == got.value
    stopped = robust.evaluate(x, cutoff=0.5 * expected)
    assert stopped.stopped and 0.5 * expected < stopped.value <= got.value
    robust.close()


def test_robust_tuning_over_variants_runs_and_records_its_conditions(variant_cases,
                                                                     tmp_path):
    scenario = variant_cases["mean"]
    a = tune(scenario, tmp_path / "cut", ["issa"], workers=1, progress=False, echo=quiet)
    b = tune(scenario, tmp_path / "plain", ["issa"], workers=1, cutoffs=False,
             progress=False, echo=quiet)
    ra, rb = a.runs["issa"][0], b.runs["issa"][0]
    assert (ra.x, ra.fun) == (rb.x, rb.fun)
    report = (tmp_path / "cut" / "report.md").read_text()
    assert "the variants posture_a, posture_b, aggregated as mean" in report
    # the report breaks the best score into its conditions, which aggregate to it
    parts = json.loads((tmp_path / "cut" / "summary.json").read_text())[
        "algorithms"]["issa"]["per_condition"]
    assert list(parts) == ["posture_a", "posture_b"]
    assert all(p["status"] == "ok" for p in parts.values())
    assert sum(p["value"] for p in parts.values()) / 2 == pytest.approx(ra.fun, rel=1e-15)
    assert "| posture_b |" in report and "Best candidate on each condition alone" in report
    fp = json.loads((tmp_path / "cut" / "fingerprint.json").read_text())
    points = fp["settings"]["condition_points"]
    assert [p[0] for p in points] == ["posture_a", "posture_b"]
    assert len(points[1]) == 3 and points[1][2] != points[0][2]   # each system's digest
    assert fp["settings"]["conditions"] == ["posture_a", "posture_b"]


def test_robust_tuning_over_variants_input_is_checked(tmp_path, fmu_cache):
    cases = {
        "unknown": ('conditions = ["posture_a", "nowhere"]', "tune.conditions[1]",
                    "expected the name of a [compare] variant"),
        "twice": ('conditions = ["posture_a", "posture_a"]', "tune.conditions[1]",
                  "listed twice"),
        "empty": ("conditions = []", "tune.conditions", "a list of [compare] variant names"),
        "both": ('conditions = ["posture_a"]\nvariant = "posture_b"', "tune.variant",
                 "drop `variant`"),
    }
    for name, (extra, key, message) in cases.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(scenario_text(tune_extra=extra) + ROBUST_VARIANTS)
        with pytest.raises(ScenarioError) as info:
            load_for_tuning(path, fmu_cache)
        text = str(info.value)
        assert key in text and message in text, (name, text)
    # A tuned parameter one listed variant lacks (its slot holds another FMU) is named with
    # that variant.
    path = tmp_path / "lacking.toml"
    path.write_text(scenario_text(tune_extra='conditions = ["posture_a", "pid_slots"]')
                    + ROBUST_VARIANTS + """
[compare.pid_slots]
instances.ctrl1 = { fmu = "pid", parameters = { kp = 100.0 } }
""")
    with pytest.raises(ScenarioError) as info:
        load_for_tuning(path, fmu_cache)
    text = str(info.value)
    assert "tune.parameters" in text and "pid_slots" in text and "ctrl1.wo" in text


def test_the_saturation_term_is_checked_and_adds_the_time_at_the_limit(case, tmp_path,
                                                                        fmu_cache):
    bad = {"saturation_weight = 1.0": ("tune.saturation_level", "needs the level"),
           "saturation_weight = 1.0\nsaturation_level = 0.0": ("tune.saturation_level",
                                                               "a positive number"),
           "saturation_weight = -1.0\nsaturation_level = 4.0": ("tune.saturation_weight",
                                                                "a number >= 0")}
    for i, (extra, (key, message)) in enumerate(bad.items()):
        path = tmp_path / f"bad_{i}.toml"
        path.write_text(scenario_text(tune_extra=extra))
        with pytest.raises(ScenarioError) as info:
            load_for_tuning(path, fmu_cache)
        assert key in str(info.value) and message in str(info.value), extra
    # On the short Case A the term adds the seconds each torque spends at |tau| >= 4.99 N.m
    # (both controllers saturate at 5 N.m in the first step), as counted from the run's own
    # recorded torques.
    from cam_cosim.engine.execution import Execution
    system, spec = case[1].tuning, spec_of(case)
    x = [60.0, 0.02, 30.0, 60.0, 5.0]
    weighted = replace(spec, saturation_weight=1.0, saturation_level=4.99)
    plain_value = TuningObjective(system, spec).evaluate(x).value
    value = TuningObjective(system, weighted).evaluate(x).value
    with Execution(system) as ex:
        d = ex.run(parameters=dict(zip(spec.names, x))).data
    seconds = sum(float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(d["time"])))
                  for g in ((np.abs(d[n]) >= 4.99).astype(float)
                            for n in ("ctrl1.tau", "ctrl2.tau")))
    assert seconds > 0.0
    assert value - plain_value == pytest.approx(seconds, rel=1e-9)


@pytest.mark.integration
def test_cli_tune_set_is_recorded_and_resumed_with_the_same_values(case, tmp_path, cli_cache,
                                                                   capsys):
    """``tune --set``: the override reaches the tuned system, the tuned file's provenance
    records it, ``--resume`` reuses it, and a resume with other values is refused."""
    import tomllib
    from cam_cosim.scenario.toml_writer import PROVENANCE_TABLE
    scenario, out = case[0], tmp_path / "set"
    assert main(_cli_args(scenario, out, "--set", "arm.m2=0.09")) == 0
    prov = tomllib.loads((out / "tuned_issa.toml").read_text())[PROVENANCE_TABLE]
    assert prov["overrides"] == {"arm.m2": 0.09}
    assert json.loads((out / "tune.json").read_text())["overrides"] == {"arm.m2": 0.09}
    plain = tmp_path / "plain"
    assert main(_cli_args(scenario, plain)) == 0
    assert "overrides" not in tomllib.loads((plain / "tuned_issa.toml").read_text())[
        PROVENANCE_TABLE]
    # a heavier link 2 is another system: another result
    assert (out / "tuned_issa.toml").read_text() != (plain / "tuned_issa.toml").read_text()
    capsys.readouterr()
    assert main(["tune", "--resume", str(out), "--runs", "2", "--workers", "1",
                 "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["runs"] == 2
    assert main(["tune", "--resume", str(out), "--set", "arm.m2=0.1", "--no-progress"]) == 2
    assert "was tuned with --set arm.m2=0.09" in capsys.readouterr().err


@pytest.mark.integration
def test_cli_tune_records_a_simulation_override_as_given_and_resumes_with_it(case, tmp_path,
                                                                            cli_cache, capsys):
    """``tune --set simulation.stop=...``: a ``[simulation]`` override is recorded as given
    (in tune.json and the provenance), a resume without ``--set`` keeps it and one that
    repeats it is accepted."""
    import tomllib
    from cam_cosim.scenario.toml_writer import PROVENANCE_TABLE
    scenario, out = case[0], tmp_path / "sim"
    assert main(_cli_args(scenario, out, "--set", "simulation.stop=0.2")) == 0
    assert json.loads((out / "tune.json").read_text())["overrides"] == {"simulation.stop": 0.2}
    prov = tomllib.loads((out / "tuned_issa.toml").read_text())[PROVENANCE_TABLE]
    assert prov["overrides"] == {"simulation.stop": 0.2}
    capsys.readouterr()
    assert main(["tune", "--resume", str(out), "--runs", "2", "--workers", "1",
                 "--no-progress"]) == 0
    assert main(["tune", "--resume", str(out), "--runs", "3", "--workers", "1",
                 "--set", "simulation.stop=0.2", "--no-progress"]) == 0
    assert json.loads((out / "summary.json").read_text())["runs"] == 3
