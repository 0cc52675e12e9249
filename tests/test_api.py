"""The public Python API, as a notebook would use it."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import cam_cosim

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
CASE_B = ROOT / "tests" / "data" / "case_b_1ms" / "case_b_cable.toml"


def test_the_public_names_are_exported():
    for name in ("load_scenario", "run", "run_scenario", "tune", "build_fmus", "Scenario",
                 "InputError", "ScenarioError", "UsageError", "SimulationError"):
        assert name in cam_cosim.__all__ and hasattr(cam_cosim, name)


def test_load_run_one_variant_and_read_its_data_and_metrics(cli_cache):
    scenario = cam_cosim.load_scenario(CASE_B, overrides={"ctrl1.tau_max": 4.0}, stop=1.5,
                                       variants=["pid", "ladrc"])
    assert list(scenario.variants) == ["pid", "ladrc"]
    assert scenario.labels["pid"] == "PID"
    pid = cam_cosim.run(scenario, "pid")
    assert pid.complete and pid.error is None
    assert pid.data.dtype.names[0] == "time" and pid.data["time"][-1] == pytest.approx(1.5)
    assert np.abs(pid.data["ctrl1.tau"]).max() <= 4.0     # the override took effect
    rmse = pid.metrics["errors"]["joint1"]["rmse"]
    assert pid.metrics["unit"] == "deg" and 0.0 < rmse < 90.0
    again = cam_cosim.run(scenario, "pid", parameters={"ctrl1.kp": 10.0})
    assert not np.array_equal(again.data["ctrl1.tau"], pid.data["ctrl1.tau"])
    with pytest.raises(cam_cosim.UsageError, match="unknown variant"):
        cam_cosim.run(scenario, "nope")
    with pytest.raises(cam_cosim.ScenarioError, match="below the minimum"):
        cam_cosim.run(scenario, "pid", parameters={"ctrl1.kp": -1.0})


def test_run_scenario_writes_the_folder(tmp_path, cli_cache):
    scenario = cam_cosim.load_scenario(CASE_B, stop=1.2, variants=["pid"])
    lines = []
    report = cam_cosim.run_scenario(scenario, tmp_path / "out", plots=False,
                                    echo=lines.append)
    assert not report.failed and report.outcomes[0].csv == tmp_path / "out" / "pid.csv"
    assert (tmp_path / "out" / "metrics.json").is_file()
    assert any("RMSE" in line for line in lines)


def test_bad_input_raises_one_error_with_every_problem(tmp_path, cli_cache):
    bad = tmp_path / "case_b.toml"
    shutil.copytree(ROOT / "scenarios" / "gains", tmp_path / "gains")
    bad.write_text(CASE_B.read_text().replace("step = 1e-3", "step = -1.0")
                   .replace('qf = 0.7853981633974483, t_step', 'qff = 1.0, t_step', 1))
    with pytest.raises(cam_cosim.InputError) as info:
        cam_cosim.load_scenario(bad)
    keys = {p.key for p in info.value.problems}
    assert {"simulation.step", "instances.ref1.parameters.qff"} <= keys
    assert isinstance(info.value, ValueError)


def test_tune_and_build(tmp_path, cli_cache):
    scenario = cam_cosim.load_scenario(ROOT / "tests" / "data" / "case_a_1ms_rigid.toml", stop=1.2,
                                       run=False, tuning=True)
    report = cam_cosim.tune(scenario, tmp_path / "tune", ["issa"], population=3,
                            iterations=1, runs=1, workers=1, progress=False,
                            echo=lambda *_: None)
    best = report.best("issa")
    assert best.n_evaluations == 6 and np.isfinite(best.fun)
    assert (tmp_path / "tune" / "tuned_issa.toml").is_file()
    built, problems = cam_cosim.build_fmus(tmp_path / "fmus", validate=True)
    assert set(built) == set(cam_cosim.fmi.fmu_build.BUILTIN_FMUS)
    assert all(found == [] for found in problems.values())


def test_fmu_info_keeps_an_explicit_set_and_maps_a_bare_name(cli_cache):
    """``info native:pid --fmus pythonfmu`` describes the native pid; ``--fmus`` sets what
    a bare name means."""
    from cam_cosim.fmi.fmu_build import ensure_built
    asked = []

    def build(name):
        asked.append(name)
        return ensure_built(name)

    assert cam_cosim.api.fmu_info("native:pid", fmus="pythonfmu", build=build).fmu_set == "native"
    assert cam_cosim.api.fmu_info("pid", fmus="native", build=build).fmu_set == "native"
    assert cam_cosim.api.fmu_info("pid", build=build).fmu_set == "pythonfmu"
    assert asked == ["native:pid", "native:pid", "pid"]
