"""The measurement through the master on pure-Python slaves with a known loop: a sampled
double integrator under a discrete PD, the master's Jacobi delay included."""

import math

import numpy as np
import pytest

from cam_cosim.margins.measure import measure_variant
from cam_cosim.margins.response import loop_margins
from cam_cosim.scenario.system import MarginJoint, MarginsSpec
from margins_kit import H, J, KD, KP, pd_loop_system as _system

def _exact(f_hz):
    z = np.exp(2j * math.pi * f_hz * H)
    plant = H * H * (z + 1.0) / (2.0 * J * (z - 1.0) ** 2)        # ZOH of 1 / (J s^2)
    controller = KP + KD * (1.0 - 1.0 / z) / H                    # u = -C q
    return controller * plant / z                                 # the master's z^-1


def test_the_measured_loop_is_the_exact_sampled_loop():
    resolved, make = _system()
    spec = MarginsSpec(joints=(MarginJoint("j", "plant.u", "plant.tau_m", -1.0,
                                           "plant.u_max", "margins.joints[0]"),),
                       points=(("rest", None, ()),), settle=0.5, amplitude=0.01,
                       f_min=0.5, f_max=100.0, frequencies=60, transient_periods=2)
    measured, problems = measure_variant(resolved, spec, make_slave=make)
    assert problems == []
    m = measured["j"]["rest"]
    exact = _exact(m.frequencies_hz)
    np.testing.assert_allclose(m.loop, exact, rtol=1e-6)
    want = loop_margins(m.frequencies_hz, exact)
    assert m.margins.phase_margin_deg == pytest.approx(want.phase_margin_deg, abs=1e-6)
    assert m.margins.gain_margin_db == pytest.approx(want.gain_margin_db, abs=1e-6)
    # linear: the half-amplitude loop is the same to round-off
    assert m.deviation_db.max() < 1e-6 and m.deviation_deg.max() < 1e-6


def test_an_amplitude_at_the_limit_is_refused():
    resolved, make = _system()
    spec = MarginsSpec(joints=(MarginJoint("j", "plant.u", "plant.tau_m", -1.0,
                                           "plant.u_max", "margins.joints[0]"),),
                       points=(("rest", None, (("plant.u_max", 0.01),)),), settle=0.5,
                       amplitude=0.05, f_min=1.0, f_max=100.0, frequencies=40)
    measured, problems = measure_variant(resolved, spec, make_slave=make)
    assert measured["j"] == {}
    assert len(problems) == 1 and "never saturates" in problems[0].message


def test_a_point_not_reached_is_refused():
    resolved, make = _system()
    # The loop starts away from rest (q = 1 rad) and is given 10 ms to settle.
    spec = MarginsSpec(joints=(MarginJoint("j", "plant.u", "plant.tau_m", -1.0, None,
                                           "margins.joints[0]"),),
                       points=(("far", 0.01, (("plant.q0", 1.0),)),), amplitude=0.01,
                       f_min=1.0, f_max=100.0, frequencies=40)
    measured, problems = measure_variant(resolved, spec, make_slave=make)
    assert len(problems) == 1 and "does not reach point 'far'" in problems[0].message
