"""The margins' injection on the compiled stepping lane against the Python loop: the same
measurement, bit for bit, on Case B's native FMUs.

Each measurement runs twice: with the lane (the default: the plant's
:class:`~cam_cosim.margins.measure.InjectionSlave` hands it a
:class:`~cam_cosim.engine.lane.LaneInjection`) and with ``JacobiAlgorithm.use_lane =
False``, where Python sets the injection before every step. Everything measured is
compared with ``==``: the plant inputs kept at every step, ``L`` at both amplitudes, the
margins.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.engine import algorithm
from cam_cosim.fmi import native_build
from cam_cosim.margins.measure import LoopMeter, measure_variant
from cosim_testkit import lane_spy

pytestmark = pytest.mark.skipif(not native_build.native_available(),
                                reason="no C compiler: no native FMUs and no lane here")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def case_b(session_cache):
    scenario = cam_cosim.load_scenario(ROOT / "scenarios" / "case_b.toml",
                                       variants=["pid"], fmus="native")
    resolved = scenario.variant("pid")
    full = resolved.system.margins
    # Joint 1 at both holds, a shorter settle (the PID loop settles well within it).
    return resolved, dataclasses.replace(full, joints=full.joints[:1], settle=1.5)


def test_the_lane_measures_what_the_python_loop_measures_bit_for_bit(case_b, monkeypatch):
    resolved, spec = case_b
    used = lane_spy(monkeypatch)
    with LoopMeter(resolved, spec) as meter:
        slave = meter._holder["plant"]
        kept_fast = []
        got_fast, problems = meter.measure(variant="pid", tick=lambda _w: kept_fast.append(
            (slave.kept.copy(), slave.injected.copy(), int(slave._count[0]))))
        assert not problems
        assert used and all(used), "the lane was not used for the injected runs"
        monkeypatch.setattr(algorithm.JacobiAlgorithm, "use_lane", False)
        kept_slow = []
        got_slow, problems = meter.measure(variant="pid", tick=lambda _w: kept_slow.append(
            (slave.kept.copy(), slave.injected.copy(), int(slave._count[0]))))
        assert not problems
    assert len(kept_fast) == len(kept_slow) == 2 * len(spec.points)
    for (kf, inf_, nf), (ks, ins, ns) in zip(kept_fast, kept_slow):
        assert nf == ns == len(kf)      # every step of the plant counted
        np.testing.assert_array_equal(inf_, ins)
        np.testing.assert_array_equal(kf, ks)
        assert np.ptp(kf[-len(kf) // 2:, 0]) > 0   # the injection moved the plant input
    for point in ("hold0", "hold45"):
        fast, slow = got_fast["joint1"][point], got_slow["joint1"][point]
        np.testing.assert_array_equal(fast.loop, slow.loop)
        np.testing.assert_array_equal(fast.loop_half, slow.loop_half)
        assert fast.margins == slow.margins
        assert fast.peak_input == slow.peak_input


def test_a_held_meter_measures_again_what_a_fresh_measurement_does(case_b, monkeypatch):
    """A meter measured again (its FMUs reset, not re-instantiated: the tuning's margin
    condition) gives the same numbers as a fresh measurement, lane or not."""
    resolved, spec = case_b
    one = dataclasses.replace(spec, points=spec.points[:1])
    fresh, _ = measure_variant(resolved, one, linearity=False)
    with LoopMeter(resolved, one) as meter:
        meter.measure(linearity=False)
        again, _ = meter.measure(linearity=False)
        peak_only, _ = meter.measure(linearity=False, ms_only=True)
    a, b = fresh["joint1"]["hold0"], again["joint1"]["hold0"]
    np.testing.assert_array_equal(a.loop, b.loop)
    # the tuning's Ms alone is the full arithmetic's, on a measured loop
    c = peak_only["joint1"]["hold0"]
    assert (c.margins.ms, c.margins.ms_hz) == (a.margins.ms, a.margins.ms_hz)
    monkeypatch.setattr(algorithm.JacobiAlgorithm, "use_lane", False)
    slow, _ = measure_variant(resolved, one, linearity=False)
    np.testing.assert_array_equal(a.loop, slow["joint1"]["hold0"].loop)
