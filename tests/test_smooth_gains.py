"""The shipped tuned gains are smooth in every case they ship in (docs/cases.md).

For every variant of a shipped case whose controllers take a tuned gains file
(``[tuning-provenance] method = "tuned"``), run at the full horizon on the native FMUs:

* a Case A or Case B (a step and its hold): a torque ripple (RMS above 5 Hz over the
  metrics window) of at most 0.1 N.m, at most 1 % of the window at the torque limit;
* a Case C (the cycloid under noise): a ripple of at most 1.5 N.m (the noise alone brings
  0.5 N.m), at most 5 % of the window at the limit;
* and no limit cycle flagged (:func:`cam_cosim.output.metrics.limit_cycle`).

Table 2's gains are exempt: on our arm they limit-cycle, and the flag must say so.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import cam_cosim
from cam_cosim.fmi import native_build
from cam_cosim.output.metrics import limit_cycle_note
from cam_cosim.scenario.parse import read_scenario
from cam_cosim.scenario.toml_writer import PROVENANCE_TABLE

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not native_build.native_available(),
                       reason="no C compiler: the native FMUs cannot be built here"),
]

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
#: The contract per kind of case: (largest ripple N.m, largest fraction at the limit).
CONTRACT = {"step": (0.1, 0.01), "cycloid": (1.5, 0.05)}
CASES = {"case_a.toml": "step", "case_b.toml": "step", "case_c.toml": "cycloid",
         "case_c_coupled.toml": "cycloid", "rigid/case_b.toml": "step",
         "rigid/case_b_undisturbed.toml": "step", "rigid/case_c.toml": "cycloid",
         "rigid/case_c_coupled.toml": "cycloid"}


def _methods(path: Path) -> dict[str, set[str]]:
    """Per variant, the provenance methods of the gains files its controller slots take
    (the scenario as the parser reads it: what it extends merged in)."""
    system = read_scenario(path)
    out = {}
    for variant in system.variants:
        methods = set()
        for name, inst in system.with_variant(variant).instances.items():
            if name.startswith("ctrl"):
                for gains in parameter_files(inst):
                    methods.add(tomllib.loads(gains.read_text()).get(PROVENANCE_TABLE, {})
                                .get("method", "none"))
        out[variant] = methods
    return out


def parameter_files(instance) -> set[Path]:
    """The parameters files an instance's values came from."""
    return {Path(o.file) for o in instance.origins.values() if o.file != "command line"
            and not o.key.startswith(("instances.", "compare."))}


@pytest.fixture(scope="module")
def outcomes(session_cache):
    cache = {}

    def run(scenario: str, variant: str):
        key = (scenario, variant)
        if key not in cache:
            loaded = cam_cosim.load_scenario(SCENARIOS / scenario, fmus="native",
                                             variants=[variant])
            cache[key] = cam_cosim.run(loaded, variant)
        return cache[key]
    return run


TUNED = [(s, v) for s in CASES for v, m in _methods(SCENARIOS / s).items() if m == {"tuned"}]
TABLE2 = [(s, v) for s in ("case_b.toml", "case_c.toml") for v, m in
          _methods(SCENARIOS / s).items() if v == "table2"]


def test_the_contract_covers_every_controller_of_the_paper_cases():
    variants = {v for s, v in TUNED if s in ("case_b.toml", "case_c.toml")}
    assert {"fntsmc_leso", "ladrc", "pid"} <= variants


@pytest.mark.parametrize("scenario, variant", TUNED, ids=[f"{s[:-5]}-{v}" for s, v in TUNED])
def test_a_shipped_tuned_variant_is_smooth(scenario, variant, outcomes):
    out = outcomes(scenario, variant)
    assert out.complete, out.error
    ripple_max, at_limit_max = CONTRACT[CASES[scenario]]
    for name, torque in out.metrics["torques"].items():
        assert limit_cycle_note(torque) is None, f"{name}: {limit_cycle_note(torque)}"
        assert torque["ripple_rms"] <= ripple_max, name
        assert torque["saturated_fraction"] <= at_limit_max, name


@pytest.mark.parametrize("scenario, variant", TABLE2, ids=[s[:-5] for s, _ in TABLE2])
def test_table2_limit_cycles_on_our_arm_and_the_flag_says_so(scenario, variant, outcomes):
    out = outcomes(scenario, variant)
    notes = [limit_cycle_note(t) for t in out.metrics["torques"].values()]
    assert all(n is not None and n.startswith("limit cycle") for n in notes), notes
