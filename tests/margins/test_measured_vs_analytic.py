"""The loops measured through the native FMUs against the analytic loop (python-control's
margins of the cable arm linearized at the hold under the discretized PID and LADRC)."""

import dataclasses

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
    # One run per joint and point (the linearity check, a second run at half the
    # amplitude, is left out here: the analytic loop is the check).
    measured, problems = measure_variant(resolved, spec, variant=variant, linearity=False)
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
            assert got.delay_margin_s == pytest.approx(expected.delay_margin_s, rel=0.05)


def test_the_pythonfmu_fmus_measure_what_their_native_twins_measure():
    got = {}
    for fmus in ("native", "pythonfmu"):
        scenario = cam_cosim.load_scenario("scenarios/case_b.toml", variants=["pid"],
                                           fmus=fmus)
        resolved = scenario.variant("pid")
        full = resolved.system.margins
        spec = dataclasses.replace(full, joints=full.joints[:1], points=full.points[-1:])
        measured, problems = measure_variant(resolved, spec, linearity=False)
        assert not problems
        got[fmus] = measured[spec.joints[0].name][spec.points[0][0]]
    a, b = got["native"].margins, got["pythonfmu"].margins
    assert abs(a.gain_margin_db - b.gain_margin_db) < 1e-6
    assert abs(a.phase_margin_deg - b.phase_margin_deg) < 1e-6
    assert abs(a.ms - b.ms) < 1e-6
