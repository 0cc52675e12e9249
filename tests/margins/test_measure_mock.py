"""The measurement through the master on pure-Python slaves with a known loop: a sampled
double integrator under a discrete PD, the master's Jacobi delay included."""

import math

import numpy as np
import pytest

from cam_cosim.margins.measure import measure_variant
from cam_cosim.scenario.resolve import resolve
from cam_cosim.scenario.system import (Connection, Instance, MarginJoint, MarginsSpec, Record,
                                       Simulation, System)
from cam_cosim.margins.response import loop_margins
from cosim_testkit import MockSlave, MockVar

J, H = 0.05, 1e-3          # kg.m^2, s
KP, KD = 2.0, 0.4           # N.m/rad, N.m.s/rad


class DoubleIntegrator(MockSlave):
    """``J ddq = u - tau_m``, exact over a step with the input held (ZOH)."""

    SPEC = (MockVar("u", "input"), MockVar("tau_m", "input"),
            MockVar("u_max", "parameter", "fixed", 5.0), MockVar("q0", "parameter", "fixed", 0.0),
            MockVar("q", "output"), MockVar("dq", "output"))

    def on_init(self):
        self["q"] = self["q0"]

    def step(self, t, h):
        a = (self["u"] - self["tau_m"]) / J
        self["q"] = self["q"] + h * self["dq"] + 0.5 * h * h * a
        self["dq"] = self["dq"] + h * a


class PD(MockSlave):
    """``u_k = -(KP q_k + KD (q_k - q_{k-1}) / h)``, published at once (as the FMUs)."""

    SPEC = (MockVar("q", "input"), MockVar("u", "output"))

    def on_init(self):
        self._prev = None

    def step(self, t, h):
        q = self["q"]
        prev = q if self._prev is None else self._prev
        self["u"] = -(KP * q + KD * (q - prev) / h)
        self._prev = q


def _system():
    classes = {"plant": DoubleIntegrator, "pd": PD}
    system = System(simulation=Simulation(0.0, 1.0, H),
                    instances={n: Instance(n, "mock") for n in classes},
                    connections=(Connection("plant.q", "pd.q"), Connection("pd.u", "plant.u")),
                    record=Record(("plant.q",)))
    variables = {n: c(n).variables for n, c in classes.items()}
    resolved = resolve(system, variables=variables, build=None)
    return resolved, (lambda inst: classes[inst.name](inst.name))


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
