"""The loops measured through the native FMUs against the analytic loop (python-control's
margins of the cable arm linearized at the hold under the discretized PID and LADRC)."""

import pytest

import cam_cosim
from cam_cosim.margins.analytic import scenario_margins
from cam_cosim.margins.measure import measure_variant

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("variant", ["pid", "ladrc"])
def test_measured_margins_match_the_analytic_loop(variant):
    scenario = cam_cosim.load_scenario("scenarios/case_b.toml", variants=[variant],
                                       fmus="native")
    resolved = scenario.variant(variant)
    spec = resolved.system.margins
    measured, problems = measure_variant(resolved, spec, variant=variant)
    assert not problems
    for name, _settle, pairs in spec.points:
        theory = scenario_margins(resolved, dict(pairs))
        for joint, expected in zip(spec.joints, theory):
            m = measured[joint.name][name]
            got = m.margins
            assert got.gain_margin_db == pytest.approx(expected.gain_margin_db, abs=0.5)
            assert got.phase_margin_deg == pytest.approx(expected.phase_margin_deg, abs=3.0)
            assert got.gain_margin_hz == pytest.approx(expected.gain_margin_hz, rel=0.02)
            assert got.phase_margin_hz == pytest.approx(expected.phase_margin_hz, rel=0.02)
            # the measurement is linear where it is read: half the amplitude, same loop
            assert m.deviation_db.max() < 0.5 and m.deviation_deg.max() < 3.0
