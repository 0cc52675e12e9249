"""The tuning's measurement: every joint injected at once, each on its own tones
(:meth:`LoopMeter.peaks_together`), against one joint at a time (:meth:`LoopMeter.measure`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.engine import algorithm
from cam_cosim.fmi import native_build
from cam_cosim.margins.measure import TOGETHER_SCALES, LoopMeter
from cam_cosim.margins.response import design_multisine, interleaved_multisines
from cam_cosim.scenario.system import MarginJoint, MarginsSpec
from cosim_testkit import lane_spy
from margins_kit import two_axes_system

ROOT = Path(__file__).resolve().parents[2]


def _spec(**kw):
    joints = tuple(MarginJoint(f"j{i}", f"plant.u{i}", f"plant.tau_m{i}", -1.0, "plant.u_max",
                               f"margins.joints[{i - 1}]") for i in (1, 2))
    base = dict(joints=joints, points=(("rest", None, ()),), settle=0.5, amplitude=0.01,
                f_min=1.0, f_max=100.0, frequencies=60)
    base.update(kw)
    return MarginsSpec(**base)


def test_interleaved_multisines_deal_out_the_tones_of_one_design():
    whole = design_multisine(0.5, 250.0, 400, 1e-4, 0.1)
    parts = interleaved_multisines(0.5, 250.0, 200, 2, 1e-4, 0.1)
    assert len(parts) == 2 and all(len(p.harmonics) == 200 for p in parts)
    assert not set(parts[0].harmonics) & set(parts[1].harmonics)
    np.testing.assert_array_equal(np.sort(np.concatenate([p.harmonics for p in parts])),
                                  whole.harmonics)
    for p in parts:
        assert p.period_steps == whole.period_steps
        assert np.max(np.abs(p.period_signal())) == pytest.approx(0.1)
        assert p.frequencies_hz[0] <= 1.0 and p.frequencies_hz[-1] > 240.0   # the whole band
    alone = interleaved_multisines(0.5, 250.0, 200, 1, 1e-4, 0.1)[0]
    np.testing.assert_array_equal(alone.period_signal(),
                                  design_multisine(0.5, 250.0, 200, 1e-4, 0.1).period_signal())


def test_a_linear_coupled_loop_reads_together_what_it_reads_one_joint_at_a_time():
    resolved, make = two_axes_system()
    spec = _spec(f_min=0.25, frequencies=100)   # a grid that resolves the peaks (3 Hz)
    # lightly damped loops (zeta about 0.2 and 0.3), one per joint, coupled by the spring
    gains = {"pd1.kp": 20.0, "pd1.kd": 0.4, "pd2.kp": 10.0, "pd2.kd": 0.4}
    with LoopMeter(resolved, spec, make) as meter:
        together, problems = meter.peaks_together(gains)
        assert not problems
        alone, problems = meter.measure(linearity=False, ms_only=True, parameters=gains)
        assert not problems
    for joint in ("j1", "j2"):
        t, a = together[joint]["rest"], alone[joint]["rest"].margins
        assert t.scale == 1.0 and t.loop_at_f_max < 1.0
        assert 1.05 < a.ms < 10.0                      # a real peak, not a flat loop
        assert t.ms == pytest.approx(a.ms, rel=0.01)
        assert t.ms_hz == pytest.approx(a.ms_hz, rel=0.05)


def test_a_point_that_saturates_is_measured_again_at_a_smaller_amplitude():
    resolved, make = two_axes_system()
    spec = _spec()
    with LoopMeter(resolved, spec, make) as meter:
        meter.peaks_together()
        peak = float(np.max(np.abs(meter._holder["plant"].kept), axis=0).max())
        # a limit the full amplitude reaches and a quarter of it does not
        limit = 0.5 * peak / 0.98
        got, problems = meter.peaks_together({"plant.u_max": limit})
        assert not problems
        reading = got["j1"]["rest"]
        assert reading.scale == TOGETHER_SCALES[1]
        full, _ = meter.peaks_together()
        assert reading.ms == pytest.approx(full["j1"]["rest"].ms, rel=1e-6)   # linear
        # a limit no amplitude tried stays under: a problem, nothing read
        got, problems = meter.peaks_together({"plant.u_max": 1e-9})
        assert got == {"j1": {}, "j2": {}}
        assert problems and problems[0].key == "margins.amplitude"
        assert "even at 0.0625 of the amplitude" in problems[0].message


@pytest.mark.skipif(not native_build.native_available(),
                    reason="no C compiler: no native FMUs and no lane here")
def test_the_lane_injects_both_joints_as_the_python_loop_does(session_cache, monkeypatch):
    scenario = cam_cosim.load_scenario(ROOT / "scenarios" / "case_b.toml",
                                       variants=["ladrc_robust"], fmus="native")
    resolved = scenario.variant("ladrc_robust")
    spec = dataclasses.replace(resolved.system.margins, settle=1.0, transient_periods=0.25,
                               points=resolved.system.margins.points[:1])
    used = lane_spy(monkeypatch)
    with LoopMeter(resolved, spec) as meter:
        slave = meter._holder["plant"]
        fast = meter.peaks_together()
        kept_fast, injected_fast = slave.kept.copy(), slave.injected.copy()
        assert used and all(used), "the lane was not used for the injected run"
        monkeypatch.setattr(algorithm.JacobiAlgorithm, "use_lane", False)
        slow = meter.peaks_together()
        np.testing.assert_array_equal(kept_fast, slave.kept)
        np.testing.assert_array_equal(injected_fast, slave.injected)
    assert injected_fast.shape[1] == 2 and np.all(np.ptp(injected_fast, axis=0) > 0)
    assert fast == slow
