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
