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
