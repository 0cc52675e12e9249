"""The FMU-side base classes, used directly (no FMU built): declarations, units, ranges,
the model description they write, the fast Real access and the internal-state save."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import UNITS, CamFmu, FmuModelError, JointControllerFmu


class Demo(CamFmu):
    """A gain with an internal accumulator."""

    description = "demo"
    default_experiment = DefaultExperiment(0.0, 1.0, 0.01)
    state_attributes = ("_acc",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("k", 0.1 + 0.2, "N.m/rad", "gain", vmin=0.0, vmax=10.0)
        self.add_parameter("mode", 1, "1", "a mode", vmin=0, vmax=2, integer=True)
        self.add_input("u", 0.0, "rad", "input angle")
        self.add_output("y", 0.0, "N.m", "k * u")
        self._acc = [0.0]

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u
        self._acc[0] += step_size
        return True


def vr(slave, name):
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


def test_every_variable_needs_a_known_unit_and_a_description():
    d = Demo(instance_name="d")
    with pytest.raises(KeyError, match="furlong"):
        d.add_input("x", 0.0, "furlong", "distance")
    with pytest.raises(ValueError, match="description"):
        d.add_input("z", 0.0, "m", "")
    assert "N.m" in UNITS and UNITS["N.m"] == {"kg": 1, "m": 2, "s": -2}


def test_check_range_refuses_values_outside_the_declared_bounds():
    d = Demo(instance_name="d")
    d.check_range()
    d.k = 11.0
    with pytest.raises(FmuModelError, match="above its maximum"):
        d.check_range()
    d.k = float("nan")
    with pytest.raises(FmuModelError, match="not finite"):
        d.check_range()


def test_fast_real_access_matches_the_attributes_and_falls_back_for_other_types():
    d = Demo(instance_name="d")
    d.set_real([vr(d, "u"), vr(d, "k")], [2.0, 3.0])
    d.do_step(0.0, 0.01)
    assert d.get_real([vr(d, "y"), vr(d, "u")]) == [6.0, 2.0]
    with pytest.raises(Exception):   # an Integer is not a Real: pythonfmu's own error
        d.get_real([vr(d, "mode")])


def test_the_model_description_declares_units_ranges_exact_starts_and_initial_unknowns():
    root = Demo(instance_name="d").to_xml()
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    assert set(units) == {"N.m", "N.m/rad", "rad"}
    assert units["N.m"].find("BaseUnit").attrib == {"kg": "1", "m": "2", "s": "-2"}
    variables = {sv.get("name"): (i, sv) for i, sv in
                 enumerate(root.find("ModelVariables"), start=1)}
    k = variables["k"][1][0]
    assert float(k.get("start")) == 0.1 + 0.2   # repr: exact to the last bit
    assert (k.get("unit"), k.get("min"), k.get("max")) == ("N.m/rad", "0.0", "10.0")
    mode = variables["mode"][1][0]
    assert (mode.tag, mode.get("min"), mode.get("max")) == ("Integer", "0", "2")
    unknowns = [int(u.get("index")) for u in root.find("ModelStructure/InitialUnknowns")]
    assert unknowns == [variables["y"][0]]
    ET.tostring(root)   # well formed


def test_the_fmu_state_covers_internal_attributes_and_is_independent_of_them():
    d = Demo(instance_name="d")
    d.u = 1.0
    d.do_step(0.0, 0.5)
    saved = d._get_fmu_state()
    d.do_step(0.5, 0.5)
    d.k = 5.0
    assert d._acc == [1.0]
    d._set_fmu_state(saved)
    assert d._acc == [0.5] and d.k == 0.1 + 0.2
    d.do_step(0.5, 0.25)
    assert saved["___acc"] == [0.5]   # restoring copied it: the saved state is untouched


class Counting(JointControllerFmu):
    """A joint controller whose coefficient function counts its calls."""

    description = "counting"
    default_experiment = DefaultExperiment(0.0, 1.0, 0.001)
    coefficient_parameters = ("kp",)
    calls = []

    @staticmethod
    def make_coefficients(kp, h):
        if kp < 0:
            raise ValueError("kp must be >= 0")
        Counting.calls.append((kp, h))
        return (kp * h,)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("kp", 2.0, "N.m/rad", "gain")
        self.add_slot_interface("not used")

    def do_step(self, current_time, step_size):
        (c,) = self.coefficients(step_size, current_time)
        self.tau = c * (self.q_ref - self.q)
        return True


def test_joint_controller_coefficients_are_cached_on_parameters_and_step():
    Counting.calls.clear()
    c = Counting(instance_name="c")
    names = {v.name for v in c.vars.values()}
    assert {"q_ref", "dq_ref", "ddq_ref", "q", "dq", "tau"} <= names
    c.exit_initialization_mode()           # validates with the default step
    c.q_ref = 1.0
    for _ in range(3):
        c.do_step(0.0, 0.001)
    assert Counting.calls == [(2.0, 0.001)]
    c.kp = 3.0
    c.do_step(0.001, 0.001)
    c.do_step(0.002, 0.002)
    assert Counting.calls == [(2.0, 0.001), (3.0, 0.001), (3.0, 0.002)]
    c.kp = -1.0
    with pytest.raises(FmuModelError, match="t = 0.003 s: kp must be >= 0"):
        c.do_step(0.003, 0.001)


def test_a_step_that_differs_by_an_ulp_keeps_the_coefficients():
    # libcosim's integer-nanosecond grid gives 1 ms steps that differ in the last bit.
    Counting.calls.clear()
    c = Counting(instance_name="c")
    c.exit_initialization_mode()
    for k in range(100):
        c.do_step(k * 1e-3, (k + 1) * 1e-3 - k * 1e-3)
    assert Counting.calls == [(2.0, 0.001)]
    c.do_step(0.1, 1.001e-3)   # a different step: recomputed
    assert Counting.calls[-1] == (2.0, 1.001e-3) and len(Counting.calls) == 2
