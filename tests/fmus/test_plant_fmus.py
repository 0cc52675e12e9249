"""Build-then-simulate checks of the plant, autopilot and flight-reference FMUs.

Each FMU is stepped with fmpy's FMU2Slave and compared with the pure functions it wraps;
the FMU state is saved, serialized and restored; fmi2Reset is checked to drop parameters
(pythonfmu re-creates the slave), so that an importer must apply them again.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from cam_cosim_fmus.models import autopilot as ap
from cam_cosim_fmus.models import cable_manipulator as cm
from cam_cosim_fmus.models import flight_reference as fr
from cam_cosim_fmus.models import quadrotor as qd

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = pytest.mark.integration

H = 1e-3
NAMES = ("manipulator", "quadrotor", "autopilot", "flight_reference")


class Fmu:
    """An extracted FMU: model description, value references, slave factory."""

    def __init__(self, path, unzip_dir):
        self.path = path
        self.md = fmpy.read_model_description(str(path))
        self.dir = fmpy.extract(str(path), unzipdir=str(unzip_dir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.count = 0

    def start(self, parameters=None, inputs=None):
        """Instantiate and initialize with parameters (before) and inputs (in init mode)."""
        self.count += 1
        slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                          modelIdentifier=self.md.coSimulation.modelIdentifier,
                          instanceName=f"inst{self.count}")
        slave.instantiate()
        self.initialize(slave, parameters, inputs)
        return slave

    def initialize(self, slave, parameters=None, inputs=None):
        slave.setupExperiment(startTime=0.0)
        self.set(slave, parameters or {})
        slave.enterInitializationMode()
        self.set(slave, inputs or {})
        slave.exitInitializationMode()

    def set(self, slave, values):
        if values:
            slave.setReal([self.vr[n] for n in values], list(values.values()))

    def get(self, slave, names=None):
        names = names or self.outputs
        return dict(zip(names, slave.getReal([self.vr[n] for n in names])))

    def run(self, slave, k0, n, inputs=None):
        """Steps k0 .. k0+n-1 (t = k H), inputs(t) set before each; outputs after each."""
        out = []
        for k in range(k0, k0 + n):
            t = k * H
            if inputs is not None:
                self.set(slave, inputs(t))
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            out.append(tuple(self.get(slave).values()))
        return out


@pytest.fixture(scope="module")
def fmus(builtin_fmu, tmp_path_factory):
    root = tmp_path_factory.mktemp("plant_fmus")
    return {name: Fmu(builtin_fmu(name), root / name) for name in NAMES}


# ---------------------------------------------------------------- per-FMU test cases
def _arm_inputs(t):
    return {"u1": 0.4 + 0.8 * math.sin(2.0 * math.pi * t), "u2": -0.3 * math.cos(5.0 * t),
            "tau_ext1": 0.2 * math.cos(math.pi * t), "tau_ext2": 0.1}


def _arm_reference(params, n):
    p = dataclasses.replace(cm.DEFAULT_ARM, **{k: v for k, v in params.items()
                                              if not k.endswith("_0")})
    x = cm.equilibrium_state(params.get("q1_0", 0.0), params.get("q2_0", 0.0), p)
    out = []
    for k in range(n):
        i = _arm_inputs(k * H)
        x, ddq = cm.step(x, i["u1"], i["u2"], i["tau_ext1"], i["tau_ext2"], H, p)
        out.append(x + ddq + cm.end_effector((x[0], x[1]), p))
    return out


def _quad_inputs(t):
    wh = qd.hover_speed(qd.DEFAULT_QUADROTOR)
    return {"w1": wh + 30.0 * math.sin(3.0 * t), "w2": wh - 10.0, "w3": wh + 5.0 * t,
            "w4": wh, "fx": 0.3, "fy": -0.2 * t, "fz": 1.0, "mx": 0.001, "my": 0.0,
            "mz": -0.002 * math.cos(t)}


def _quad_reference(params, n):
    initial = {"x0", "y0", "z0", "psi0"}
    p = dataclasses.replace(qd.DEFAULT_QUADROTOR,
                            **{k: v for k, v in params.items() if k not in initial})
    i0 = _quad_inputs(0.0)
    x = qd.initial_state(params.get("x0", 0.0), params.get("y0", 0.0), params.get("z0", 0.0),
                         params.get("psi0", 0.0), (i0["w1"], i0["w2"], i0["w3"], i0["w4"]), p)
    out = []
    for k in range(n):
        i = _quad_inputs(k * H)
        w, f, m = (i["w1"], i["w2"], i["w3"], i["w4"]), (i["fx"], i["fy"], i["fz"]), \
            (i["mx"], i["my"], i["mz"])
        x = qd.step(x, w, f, m, H, p)
        d = qd.derivatives(x, tuple(min(max(v, p.w_min), p.w_max) for v in w), f, m, p)
        out.append(qd.outputs(x) + d[3:6] + d[9:12])   # and the accelerations
    assert len(out[0]) == 18
    return out


_AP_REFS = ("x_ref", "y_ref", "z_ref", "psi_ref", "vz_ref", "az_ref")
_AP_MEAS = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz")


def _ap_inputs(t):
    ref = (0.2, -0.1, 1.5, 0.3, 0.1 * math.cos(t), -0.1 * math.sin(t))
    meas = (0.1 * t, -0.05, 1.0 + 0.2 * t, 0.1, 0.0, 0.2, 0.02 * math.sin(7 * t),
            -0.01, 0.25, 0.1 * math.cos(7 * t), 0.05, -0.02)
    return dict(zip(_AP_REFS + _AP_MEAS, ref + meas))


def _ap_reference(params, n):
    p = dataclasses.replace(ap.DEFAULT_AUTOPILOT, **params)

    def split(i):
        return tuple(i[k] for k in _AP_REFS), tuple(i[k] for k in _AP_MEAS)

    s, _, _ = ap.autopilot_step(ap.INITIAL_STATE, *split(_ap_inputs(0.0)), 0.0, p)
    out = []
    for k in range(n):
        s, w, info = ap.autopilot_step(s, *split(_ap_inputs(k * H)), H, p)
        out.append(w + info)
    return out


def _fr_reference(params, n):
    p = dataclasses.replace(fr.DEFAULT_FLIGHT_REFERENCE, **params)
    return [fr.flight_reference(k * H + H, p) for k in range(n)]


CASES = {
    # name: (inputs(t) or None, non-default parameters, pure reference, a bad parameter)
    "manipulator": (_arm_inputs, {"q1_0": 0.4, "q2_0": -0.3, "m2": 0.09}, _arm_reference,
                    {"lc1": 0.5}),
    "quadrotor": (_quad_inputs, {"z0": 1.0, "psi0": 0.2, "tau_rotor": 0.03},
                  _quad_reference, {"m": -1.0}),
    "autopilot": (_ap_inputs, {"kp_z": 20.0, "m_est": 1.9}, _ap_reference,
                  {"tilt_max": 1.6}),
    "flight_reference": (None, {"z_hover": 3.0, "t_takeoff": 0.01, "T_climb": 0.2},
                         _fr_reference, {"T_climb": 0.0}),
}


@pytest.mark.parametrize("name", NAMES)
def test_validate_fmu_finds_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name].path)) == []


@pytest.mark.parametrize("name", NAMES)
def test_fmu_matches_the_pure_model(fmus, name):
    inputs, params, reference, _ = CASES[name]
    f = fmus[name]
    slave = f.start(params, inputs(0.0) if inputs else None)
    n = 300
    got = f.run(slave, 0, n, inputs)
    slave.terminate()
    slave.freeInstance()
    want = reference(params, n)
    worst = max(abs(a - b) for g, w in zip(got, want) for a, b in zip(g, w))
    assert worst <= 1e-12


@pytest.mark.parametrize("name", NAMES)
def test_fmu_state_round_trip_continues_bit_identically(fmus, name):
    inputs, params, _, _ = CASES[name]
    f = fmus[name]
    slave = f.start(params, inputs(0.0) if inputs else None)
    f.run(slave, 0, 100, inputs)
    state = slave.getFMUstate()
    blob = slave.serializeFMUstate(state)
    first = f.run(slave, 100, 100, inputs)
    slave.setFMUstate(state)
    again = f.run(slave, 100, 100, inputs)
    restored = slave.deSerializeFMUstate(blob)
    slave.setFMUstate(restored)
    from_bytes = f.run(slave, 100, 100, inputs)
    slave.freeFMUstate(state)
    slave.freeFMUstate(restored)
    slave.terminate()
    slave.freeInstance()
    assert again == first
    assert from_bytes == first


@pytest.mark.parametrize("name", NAMES)
def test_reset_drops_parameters_until_they_are_applied_again(fmus, name):
    inputs, params, _, _ = CASES[name]
    f = fmus[name]
    first_inputs = inputs(0.0) if inputs else None
    default = f.start(None, first_inputs)
    defaults_run = f.run(default, 0, 50, inputs)
    default.terminate()
    default.freeInstance()

    slave = f.start(params, first_inputs)
    with_params = f.run(slave, 0, 50, inputs)
    assert with_params != defaults_run
    slave.reset()
    f.initialize(slave, None, first_inputs)
    assert f.run(slave, 0, 50, inputs) == defaults_run  # the parameters were dropped
    slave.reset()
    f.initialize(slave, params, first_inputs)
    assert f.run(slave, 0, 50, inputs) == with_params  # ... and take effect when re-applied
    slave.terminate()
    slave.freeInstance()


@pytest.mark.parametrize("name", NAMES)
def test_bad_parameter_fails_initialization(fmus, name):
    _, _, _, bad = CASES[name]
    f = fmus[name]
    f.count += 1
    slave = FMU2Slave(guid=f.md.guid, unzipDirectory=f.dir,
                      modelIdentifier=f.md.coSimulation.modelIdentifier,
                      instanceName=f"bad{f.count}")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    f.set(slave, bad)
    slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()
    # No fmi2FreeInstance: after fmi2Fatal the standard allows no further call, and
    # pythonfmu 0.7 has already released the instance's Python objects (freeing it again
    # corrupts the interpreter's heap). The instance is deliberately leaked.


def test_units_and_ranges_are_declared(fmus):
    md = fmus["manipulator"].md
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["Ks1"].unit == "N.m/rad" and by_name["tau_ext1"].unit == "N.m"
    assert float(by_name["m1"].min) == 0.0
    assert by_name["q1"].causality == "output" and by_name["q1"].initial == "calculated"
    assert by_name["m1"].variability == "fixed"


def test_take_off_through_the_fmus_matches_the_pure_closed_loop(fmus):
    """flight_reference -> autopilot -> quadrotor, Jacobi at 1 ms, 6 s."""
    ref_p = {"z_hover": 1.0, "t_takeoff": 0.5, "T_climb": 3.0}
    fref, fap, fq = fmus["flight_reference"], fmus["autopilot"], fmus["quadrotor"]
    r = fref.start(ref_p)
    q = fq.start()
    state = ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz"]
    a = fap.start(None, {**fref.get(r), **fq.get(q, state)})
    n = 6000
    z_fmu = []
    for k in range(n):
        t = k * H
        ys_r, ys_a = fref.get(r), fap.get(a, ["w1", "w2", "w3", "w4"])
        ys_q = fq.get(q, ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy",
                          "wz"])
        fq.set(q, ys_a)
        fap.set(a, {**ys_r, **ys_q})
        for slave in (r, a, q):
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        z_fmu.append(fq.get(q, ["z"])["z"])
    for slave in (r, a, q):
        slave.terminate()
        slave.freeInstance()

    rp = dataclasses.replace(fr.DEFAULT_FLIGHT_REFERENCE, **ref_p)
    x = qd.initial_state()
    ref = fr.flight_reference(0.0, rp)
    s, w, _ = ap.autopilot_step(ap.INITIAL_STATE, ref, qd.outputs(x), 0.0)
    z_pure = []
    for k in range(n):
        meas = qd.outputs(x)
        x = qd.step(x, w, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), H)
        s, w, _ = ap.autopilot_step(s, ref, meas, H)
        ref = fr.flight_reference(k * H + H, rp)
        z_pure.append(x[2])
    assert max(abs(a - b) for a, b in zip(z_fmu, z_pure)) <= 1e-12
    assert abs(z_fmu[-1] - 1.0) < 2e-3  # 2.5 s after the end of the climb


def test_declared_start_values_are_exact(fmus):
    """The model description's start values are the defaults the model uses, to the bit."""
    from cam_cosim_fmus.models.cable_manipulator import DEFAULT_ARM

    md = fmus["manipulator"].md
    starts = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    for name in ("I1", "I2", "Ks1", "Ks2", "Kd1", "Kd2", "J1"):
        assert float(starts[name]) == getattr(DEFAULT_ARM, name), name


def test_the_rigid_arm_is_the_same_fmu_with_the_same_interface(fmus):
    arm = fmus["manipulator"]
    names = {v.name: (v.causality, v.variability) for v in arm.md.modelVariables}
    assert names["rigid"] == ("parameter", "fixed")
    flexible = arm.start({"q1_0": 0.4, "q2_0": -0.3})
    # The Integer parameter is set before initialization; then compare with the pure model.
    rigid = FMU2Slave(guid=arm.md.guid, unzipDirectory=arm.dir,
                      modelIdentifier=arm.md.coSimulation.modelIdentifier,
                      instanceName="rigid_arm")
    rigid.instantiate()
    rigid.setupExperiment(startTime=0.0)
    rigid.setInteger([arm.vr["rigid"]], [1])
    arm.set(rigid, {"q1_0": 0.4, "q2_0": -0.3})
    rigid.enterInitializationMode()
    rigid.exitInitializationMode()
    got = arm.run(rigid, 0, 300, _arm_inputs)
    p = dataclasses.replace(cm.DEFAULT_ARM, rigid=True)
    x = cm.equilibrium_state(0.4, -0.3, p)
    for k, row in enumerate(got):
        i = _arm_inputs(k * H)
        x, ddq = cm.step(x, i["u1"], i["u2"], i["tau_ext1"], i["tau_ext2"], H, p)
        values = dict(zip(arm.outputs, row))
        assert (values["q1"], values["q2"]) == (x[0], x[1])
        assert (values["qm1"], values["qm2"], values["dqm1"], values["dqm2"]) == \
               (values["q1"], values["q2"], values["dq1"], values["dq2"])
        assert (values["ddq1"], values["ddq2"]) == ddq
    flex = arm.run(flexible, 0, 300, _arm_inputs)
    assert [len(r) for r in flex] == [len(r) for r in got]   # the same outputs
    assert flex[-1][0] != got[-1][0]                          # but another plant
    for s in (rigid, flexible):
        s.terminate()
        s.freeInstance()


def test_motor_side_torques_are_optional_inputs_declared_last(fmus):
    """tau_m1, tau_m2 came after everything else: no older value reference moved; they act
    as cm.step's tau_m (after the saturation), also on ddq at initialization."""
    from cam_cosim.fmi.fmu_files import optional_inputs

    arm = fmus["manipulator"]
    by_vr = sorted(arm.md.modelVariables, key=lambda v: v.valueReference)
    assert [v.name for v in by_vr[-2:]] == ["tau_m1", "tau_m2"]
    assert all(v.causality == "input" and v.unit == "N.m" and float(v.start) == 0.0
               for v in by_vr[-2:])
    assert {"tau_m1", "tau_m2"} <= optional_inputs(arm.path)

    def inputs(t):
        return {**_arm_inputs(t), "u1": 6.0, "tau_m1": 0.3 * math.sin(3.0 * t),
                "tau_m2": -0.2}

    for rigid in (0, 1):
        slave = FMU2Slave(guid=arm.md.guid, unzipDirectory=arm.dir,
                          modelIdentifier=arm.md.coSimulation.modelIdentifier,
                          instanceName=f"tau_m_{rigid}")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.setInteger([arm.vr["rigid"]], [rigid])
        arm.set(slave, {"q1_0": 0.4, "q2_0": -0.3})
        slave.enterInitializationMode()
        arm.set(slave, inputs(0.0))
        slave.exitInitializationMode()
        p = dataclasses.replace(cm.DEFAULT_ARM, rigid=bool(rigid))
        x = cm.equilibrium_state(0.4, -0.3, p)
        i = inputs(0.0)
        ddq0 = cm.accelerations(x, (i["u1"], i["u2"]), (i["tau_ext1"], i["tau_ext2"]), p,
                                tau_m=(i["tau_m1"], i["tau_m2"]))[:2]
        assert tuple(arm.get(slave, ["ddq1", "ddq2"]).values()) == ddq0
        got = arm.run(slave, 0, 200, inputs)
        slave.terminate()
        slave.freeInstance()
        for k, row in enumerate(got):
            i = inputs(k * H)
            x, ddq = cm.step(x, i["u1"], i["u2"], i["tau_ext1"], i["tau_ext2"], H, p,
                             tau_m=(i["tau_m1"], i["tau_m2"]))
            assert row[:10] == x + ddq
