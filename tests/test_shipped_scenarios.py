"""Every scenario shipped in scenarios/ is valid against the built-in FMUs."""

from __future__ import annotations

from pathlib import Path

import pytest

from cam_cosim.scenario.load import load_scenario

pytestmark = pytest.mark.integration

SCENARIOS = sorted((Path(__file__).resolve().parents[1] / "scenarios").glob("*.toml"))
SCENARIOS = [p for p in SCENARIOS if p.name != "example_gains.toml"]


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_shipped_scenario_checks_clean(path, cli_cache):
    scenario = load_scenario(path, strict=path.stem.startswith("case_"), tuning=None)
    assert scenario.system.instances and scenario.variants
    if path.stem.startswith("case_"):
        assert scenario.warnings == ()   # the paper's cases leave no input unconnected


def test_the_paper_setting_study_runs_a_point_and_scores_it_against_the_paper(cli_cache):
    """scenarios/paper_setting_study.toml: one point of the study, on the native FMUs where
    there is a compiler (its runs are what the study is), shortened."""
    import cam_cosim
    from cam_cosim.output.metrics import compute_metrics
    from cam_cosim.fmi.native_build import native_available
    from cam_cosim.tuning.sweeps import sweep_points

    path = Path(__file__).resolve().parents[1] / "scenarios" / "paper_setting_study.toml"
    scenario = cam_cosim.load_scenario(path, fmus="native" if native_available() else None)
    spec = scenario.system.sweep
    assert dict(spec.target) == {"joint1.rmse": 0.492, "joint2.rmse": 0.161}
    names, labels, values = sweep_points(spec)
    assert len(labels) == 756 and list(scenario.variants) == ["step_1ms", "step_05ms",
                                                                "step_01ms"]
    point = labels.index("cable_ks2_kd2_tanh_m0p3_none")
    params = {n: v for n, v in zip(names, values[point]) if v == v}
    params = {n: (int(v) if n.endswith(("rigid", "sig_tanh")) else v) for n, v in params.items()}
    run = cam_cosim.run(scenario, "step_1ms", parameters=params, stop=1.5)
    assert run.complete
    m = compute_metrics(run.data, scenario.variant("step_1ms").system.metrics)
    assert m["errors"]["joint1"]["rmse"] > 0
    # the recording is at the finest control step, where the chatter is counted
    assert run.data["time"][1] - run.data["time"][0] == pytest.approx(1e-4)
    assert m["torques"]["ctrl1.tau"]["reversals_per_s"] >= 0


def _value(resolved, qualified):
    """A parameter as the run sees it: the scenario's value, else the FMU's start value."""
    instance, name = qualified.split(".", 1)
    given = resolved.system.instances[instance].parameters
    return given[name] if name in given else resolved.index.variable(qualified).start


# The paper profile (docs/cases.md, "The paper's setting, measured"): the printed equations,
# the cable arm of eq. (11)-(12) at the estimates of docs/models.md, the printed tanh of
# eq. (20), M_bar the joint-side inertia, a 0.1 ms control step. A change is deliberate.
@pytest.mark.parametrize("case", ["case_a", "case_b", "case_c"])
def test_the_shipped_cases_run_the_paper_profile(case, cli_cache):
    from cam_cosim_fmus.models.cable_manipulator import ArmParameters

    folder = SCENARIOS[0].parent
    scenario = load_scenario(folder / f"{case}.toml", tuning=None)
    estimates = ArmParameters()
    for name, resolved in scenario.variants.items():
        assert _value(resolved, "arm.rigid") in (0, False), (case, name)
        for p in ("Ks1", "Ks2", "Kd1", "Kd2"):
            assert _value(resolved, f"arm.{p}") == pytest.approx(getattr(estimates, p))
        step = resolved.system.simulation.step
        for inst in ("arm", "ctrl1", "ctrl2"):
            assert resolved.system.instances[inst].rate * step == pytest.approx(1e-4)
        if resolved.system.instances["ctrl1"].fmu.endswith("fntsmc_leso"):
            for j, mbar in ((1, 0.029), (2, 0.021)):
                assert _value(resolved, f"ctrl{j}.sig_tanh") == 1, (case, name)
                assert _value(resolved, f"ctrl{j}.mbar") == pytest.approx(mbar)
        dist = resolved.system.instances["dist1"].parameters
        if case == "case_b" and name != "table2_disturbed":
            assert dist["mode"] == 0, name            # "the other conditions all set as zeros"
        elif case == "case_c":
            assert dist["mode"] == 2 and dist["sigma"] == 1.0
        else:
            assert dist["mode"] == 1 and dist["amplitude"] == 2.0
        links = {(c.source, c.target) for c in resolved.system.connections}
        assert ("dist1.tau", "arm.tau_ext1") in links and ("dist2.tau", "arm.tau_ext2") in links
        if resolved.system.instances["ctrl1"].fmu.endswith("fntsmc_leso"):
            # the FMU's own default is the printed form too
            assert resolved.index.variable("ctrl1.sig_tanh").start == 1
