"""The robust gain sets keep the margin they were tuned for (docs/cases.md, "Robust gains").

For every variant of ``case_b.toml`` whose controllers take a gains file tuned under a
margin condition (``[tuning-provenance] ms_max``), on the native FMUs:

* its loops, measured through the FMUs by ``cam-cosim margins`` at Case B's holds (Case C's
  hover is the 0 deg hold: docs/cases.md), have a sensitivity peak Ms of at most that
  ``ms_max`` at every joint and point;
* it cycles on at most 2 % of the 200 Monte Carlo arms of ``case_b_montecarlo.toml``.

That they are smooth in Cases A, B and C is ``tests/test_smooth_gains.py``'s contract (every
tuned variant).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import cam_cosim
from cam_cosim.fmi import native_build
from cam_cosim.scenario.parse import read_scenario
from cam_cosim.scenario.toml_writer import PROVENANCE_TABLE
from cam_cosim.tuning import sweeps

from test_smooth_gains import parameter_files

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not native_build.native_available(),
                       reason="no C compiler: the native FMUs cannot be built here"),
]

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
#: The largest share of the Monte Carlo arms a robust variant may cycle on.
MONTE_CARLO_SHARE = 0.02


def _robust() -> dict[str, float]:
    """Variant of case_b.toml -> the ``ms_max`` its controllers' gains were tuned for."""
    system = read_scenario(SCENARIOS / "case_b.toml")
    out = {}
    for variant in system.variants:
        limits = set()
        for name, inst in system.with_variant(variant).instances.items():
            if name.startswith("ctrl"):
                for gains in parameter_files(inst):
                    provenance = tomllib.loads(gains.read_text()).get(PROVENANCE_TABLE, {})
                    if "ms_max" in provenance:
                        limits.add(float(provenance["ms_max"]))
        if limits:
            out[variant] = min(limits)
    return out


ROBUST = _robust()


def test_case_b_ships_robust_variants():
    assert {"fntsmc_leso_robust", "ladrc_robust"} <= set(ROBUST), ROBUST


@pytest.mark.parametrize("variant", sorted(ROBUST))
def test_a_robust_variant_keeps_its_sensitivity_peak(variant, tmp_path, session_cache):
    scenario = cam_cosim.load_scenario(SCENARIOS / "case_b.toml", fmus="native",
                                       variants=[variant])
    doc = cam_cosim.api.measure_margins(scenario, tmp_path / "m", variants=[variant],
                                        plots=False, progress=False, page=False,
                                        echo=lambda s: None)
    entry = doc["variants"][variant]
    peaks = {(joint, point): m["ms"] for joint, points in entry.items() if joint != "label"
             for point, m in points.items()}
    assert set(p for _, p in peaks) == {"hold0", "hold45"} and len(peaks) == 4, peaks
    worst = max(peaks.values())
    assert worst <= ROBUST[variant], peaks


@pytest.mark.parametrize("variant", sorted(ROBUST))
def test_a_robust_variant_is_smooth_on_the_monte_carlo_arms(variant, tmp_path,
                                                            session_cache):
    scenario = cam_cosim.load_scenario(SCENARIOS / "case_b_montecarlo.toml", fmus="native",
                                       variants=[variant])
    report = cam_cosim.sweep(scenario, tmp_path / "mc", workers=2, progress=False,
                             plots=False, variants=[variant], echo=lambda s: None)
    assert report.failed == 0 and report.jobs == 200
    header, rows = sweeps.read_points(tmp_path / "mc" / sweeps.POINTS_FILE)
    smooth = sweeps._smooth(rows, header, scenario.system.metrics)
    cycling = int((~smooth).sum())
    assert cycling <= MONTE_CARLO_SHARE * len(rows), f"{cycling} of {len(rows)} arms"
