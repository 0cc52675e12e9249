"""Every scenario shipped in scenarios/ is valid against the built-in FMUs."""

from __future__ import annotations

from pathlib import Path

import pytest

from cam_cosim.scenario import load_scenario

pytestmark = pytest.mark.integration

SCENARIOS = sorted((Path(__file__).resolve().parents[1] / "scenarios").glob("*.toml"))
SCENARIOS = [p for p in SCENARIOS if p.name != "example_gains.toml"]


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_shipped_scenario_checks_clean(path, cli_cache):
    scenario = load_scenario(path, strict=path.stem.startswith("case_"), tuning=None)
    assert scenario.system.instances and scenario.variants
    if path.stem.startswith("case_"):
        assert scenario.warnings == ()   # the paper's cases leave no input unconnected


# Each "*_wide" twin differs from its base only in its name and in the upper bounds it
# widens (docs/cases.md, "Wider bounds"); anything else would make the comparison unfair.
WIDE = {"case_a_1ms_wide": ("case_a_1ms", {"ctrl1.wo": 10000.0, "ctrl2.wo": 10000.0}),
        "case_a_ladrc_1ms_wide": ("case_a_ladrc_1ms", {"ctrl1.wo": 10000.0,
                                                       "ctrl2.wo": 10000.0}),
        "case_a_pid_1ms_wide": ("case_a_pid_1ms", {"ctrl1.ki": 1e5, "ctrl2.ki": 1e5,
                                                   "ctrl1.kd": 100.0, "ctrl2.kd": 100.0})}


@pytest.mark.parametrize("wide", sorted(WIDE))
def test_wide_twins_differ_from_their_base_only_in_the_widened_bounds(wide):
    import tomllib
    folder = SCENARIOS[0].parent
    base, widened = WIDE[wide]
    a = tomllib.loads((folder / f"{base}.toml").read_text())
    b = tomllib.loads((folder / f"{wide}.toml").read_text())
    assert b["simulation"].pop("name") == wide and a["simulation"].pop("name") == base
    pa, pb = a["tune"].pop("parameters"), b["tune"].pop("parameters")
    assert a == b and list(pa) == list(pb)
    for name in pa:
        expected = list(pa[name])
        if name in widened:
            assert widened[name] > expected[1]
            expected[1] = widened[name]
        assert list(pb[name]) == expected, name


def test_the_paper_setting_study_runs_a_point_and_scores_it_against_the_paper(cli_cache):
    """scenarios/paper_setting_study.toml: one point of the study, on the native FMUs where
    there is a compiler (its runs are what the study is), shortened."""
    import cam_cosim
    from cam_cosim.metrics import compute_metrics
    from cam_cosim.native_build import native_available
    from cam_cosim.sweeps import sweep_points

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
