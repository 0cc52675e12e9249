"""Drive a native FMU and its pythonfmu twin side by side, and say where they differ.

Used by tests/fmus/test_native.py (property tests: random parameters and inputs, many steps) and
handy at a prompt while writing a C twin::

    python tests/native_twin_kit.py pid 20      # 20 random cases of the pid twin

Both FMUs run through cam-cosim's own importer (:class:`cam_cosim.fmi.slave.FmuSlave`), the same
calls in the same order; every Real variable of both is read after initialization and after
every step, and the two records must be equal (NaN equal to NaN).
"""

from __future__ import annotations

import json
import math
import re
import struct
import sys
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cam_cosim.errors import FmuCallError
from cam_cosim.fmi.fmu_build import ensure_built
from cam_cosim.fmi.native_build import ensure_native
from cam_cosim.fmi.slave import FmuSlave
from cam_cosim_fmus.models.quadrotor import DEFAULT_QUADROTOR

__all__ = ["TwinCase", "PROFILES", "random_case", "extreme_case", "run_twin", "compare",
           "first_difference", "state_layout", "fuzz_native_states", "fuzz_python_states",
           "state_parity"]


@dataclass
class TwinCase:
    """One run: parameter values, a step size, a number of steps and the inputs per step."""

    parameters: dict
    h: float
    steps: int
    inputs: Callable[[int], dict]  # step k -> {input name: value}, set before step k
    start: float = 0.0
    description: str = ""


@dataclass
class Profile:
    """How to draw random cases of one FMU.

    ``parameters(rng, declared)`` returns the parameter values to set (``declared`` maps
    each parameter to its start value); ``input_scale`` is the size of each input's random
    walk per step (default ``default_scale``); ``steps`` and ``steps_sizes`` the horizon.
    """

    parameters: Callable[[np.random.Generator, dict], dict] | None = None
    input_scale: dict = field(default_factory=dict)
    default_scale: float = 0.1
    input_offset: dict = field(default_factory=dict)
    steps: int = 300
    step_sizes: tuple = (1e-3, 1e-4, 5e-4)
    start_times: tuple = (0.0,)  # TwinCase.start, drawn (last) only if there are several


def _scaled(rng, declared, low=0.5, high=1.5, skip=()):
    out = {}
    for name, start in declared.items():
        if name in skip or isinstance(start, int):
            continue
        out[name] = float(start) * float(rng.uniform(low, high)) if start else 0.0
    return out


def _pid_parameters(rng, declared):
    p = _scaled(rng, declared)
    p["kff"] = float(rng.uniform(-0.1, 0.1))
    p["use_dq"] = int(rng.integers(0, 2))
    return p


def _sometimes_refused(rng, p, refusals, rate=0.15):
    # With probability rate, overwrite with one parameter set the FMU must refuse (by
    # check_range or by the model), so that both twins' error paths and messages compare.
    if rng.uniform() < rate:
        p.update(refusals[int(rng.integers(0, len(refusals)))])
    return p


def _instant(rng, low, high):
    # A switching time: random, or one that a communication point t + h hits exactly, or an
    # ulp early (0.34 and 0.45 from start 0.3 s: the TIME_TOLERANCE branch).
    return float(rng.choice([rng.uniform(low, high), 0.0, 0.3, 0.34, 0.45, 0.5]))


def _joint_reference_parameters(rng, declared):
    p = {"mode": int(rng.integers(0, 2)), "q0": float(rng.uniform(-1.5, 1.5)),
         "qf": float(rng.uniform(-1.5, 1.5)), "t_step": _instant(rng, -0.05, 0.8),
         "t0": _instant(rng, -0.3, 0.6), "duration": float(rng.uniform(0.02, 0.5))}
    return _sometimes_refused(rng, p, [
        {"mode": 2}, {"mode": -1}, {"mode": 1, "duration": 0.0}, {"duration": -0.5},
        {"q0": math.nan}, {"mode": 0, "duration": 0.0}])  # the last one is accepted


def _disturbance_parameters(rng, declared):
    sigma = float(rng.choice([0.0, rng.uniform(0.0, 3.0), 1.0]))
    p = {"mode": int(rng.integers(0, 3)), "amplitude": float(rng.uniform(-3.0, 3.0)),
         "omega": float(rng.uniform(0.0, 60.0)), "phase": float(rng.uniform(-4.0, 4.0)),
         "offset": float(rng.choice([0.0, rng.uniform(-1.0, 1.0)])), "sigma": sigma,
         "seed": int(rng.choice([0, 1, -1, 42, 2**31 - 1, -2**31,
                                 int(rng.integers(-2**31, 2**31))])),
         "clip": float(rng.choice([0.0, rng.uniform(0.1, 1.5) * max(sigma, 0.1)])),
         "t_on": _instant(rng, -0.05, 0.8)}
    return _sometimes_refused(rng, p, [
        {"mode": 3}, {"mode": -1}, {"sigma": -1.0}, {"clip": -0.1},
        {"amplitude": math.inf}])


def _flight_reference_parameters(rng, declared):
    p = {"x_hold": float(rng.uniform(-3.0, 3.0)), "y_hold": float(rng.uniform(-3.0, 3.0)),
         "psi_hold": float(rng.uniform(-3.0, 3.0)),
         "z_hover": float(rng.choice([0.0, rng.uniform(0.0, 5.0)])),
         "t_takeoff": _instant(rng, -0.2, 0.6), "T_climb": float(rng.uniform(0.02, 0.5))}
    return _sometimes_refused(rng, p, [
        {"T_climb": 0.0}, {"T_climb": -1.0}, {"z_hover": -1.0}, {"x_hold": math.nan}])


def _log_scaled(rng, start, low, high):
    return float(start) * float(math.exp(rng.uniform(math.log(low), math.log(high))))


def _torque_limit(rng):
    # Mostly a limit the random errors cross both ways (clamped above, below, and not);
    # sometimes 0 (every torque clamped, -0.0 on the negative side) or -0.0.
    return float(rng.choice([0.0, -0.0, _log_scaled(rng, 1.0, 0.05, 50.0),
                             _log_scaled(rng, 1.0, 0.05, 50.0), _log_scaled(rng, 1.0, 0.5, 50.0),
                             _log_scaled(rng, 1.0, 0.5, 50.0), 1e3]))


def _ladrc_parameters(rng, declared):
    p = {"b0": _log_scaled(rng, declared["b0"], 0.3, 3.0),
         "wc": _log_scaled(rng, declared["wc"], 0.25, 4.0),
         "wo": _log_scaled(rng, declared["wo"], 0.3, 20.0), "tau_max": _torque_limit(rng)}
    # Refused by the coefficient function (LADRC b0, wc; LESO wo), or by check_range.
    return _sometimes_refused(rng, p, [
        {"b0": 0.0}, {"wc": 0.0}, {"wo": 0.0}, {"tau_max": -1.0}, {"wo": math.inf},
        {"b0": -0.0}],
        rate=0.2)


def _fntsmc_parameters(rng, declared):
    p = {"mbar": _log_scaled(rng, declared["mbar"], 0.3, 3.0),
         "wo": _log_scaled(rng, declared["wo"], 0.2, 4.0),
         "beta": _log_scaled(rng, declared["beta"], 0.2, 5.0),
         "gamma": float(rng.choice([1.0, rng.uniform(1.0, 2.0), rng.uniform(1.0, 2.0)])),
         "k1": float(rng.choice([0.0, _log_scaled(rng, declared["k1"], 0.1, 10.0),
                                 _log_scaled(rng, declared["k1"], 0.1, 10.0)])),
         "k2": float(rng.choice([0.0, _log_scaled(rng, declared["k2"], 0.01, 3.0),
                                 _log_scaled(rng, declared["k2"], 0.01, 3.0)])),
         "p": float(rng.choice([1.0, rng.uniform(0.02, 1.0), rng.uniform(0.02, 1.0)])),
         "tau_max": _torque_limit(rng),
         "literal_eq22": int(rng.integers(0, 2)), "sig_tanh": int(rng.integers(0, 2)),
         "use_dq": int(rng.integers(0, 2))}
    # Refused by the coefficient function (FNTSMC ranges, LESO wo, b0 = 1/mbar = inf), or
    # by check_range (below a declared minimum, an integer switch above its maximum).
    return _sometimes_refused(rng, p, [
        {"gamma": 2.0}, {"p": 0.0}, {"mbar": 0.0}, {"beta": 0.0}, {"wo": 0.0},
        {"mbar": 1e-310}, {"k1": -1.0}, {"use_dq": 2}, {"gamma": 0.5}], rate=0.2)


#: Hover rotor speed of the default quadrotor (rad/s): m g = 4 k_t w^2.
_Q = DEFAULT_QUADROTOR
_W_HOVER = math.sqrt(_Q.m * _Q.g / (4.0 * _Q.k_t))


def _quadrotor_parameters(rng, declared):
    # Rotor commands walk around the hover speed (input_offset below): the vehicle lifts
    # off or stays on the ground depending on m, k_t and the fz walk, and lands again.
    p = _scaled(rng, declared, 0.9, 1.1, skip=("w_min", "w_max", "tau_rotor", "h_max"))
    p["w_min"] = float(rng.choice([0.0, rng.uniform(0.9, 0.98) * _W_HOVER]))
    p["w_max"] = float(rng.uniform(1.02, 1.1) * _W_HOVER)
    p["tau_rotor"] = float(rng.choice([0.0, rng.uniform(0.005, 0.04)]))
    p["h_max"] = float(rng.choice([3e-4, 1e-3, 2e-3, 4e-3, 1e-2]))  # below and above h
    p["z0"] = float(rng.choice([0.0, rng.uniform(0.0, 3.0)]))
    p["x0"], p["y0"] = (float(v) for v in rng.uniform(-5.0, 5.0, 2))
    p["psi0"] = float(rng.uniform(-4.0, 4.0))
    # The last two fail in the first steps: 1/m overflows (state non-finite), and RK4 is
    # unstable on the rotor lag until an angle is infinite (math.sin: math domain error).
    return _sometimes_refused(rng, p, [
        {"m": 0.0}, {"g": -1.0}, {"h_max": 0.0}, {"w_min": 2000.0},
        {"m": 5e-324, "z0": 1.0}, {"tau_rotor": 1e-5, "h_max": 1e-2}], rate=0.2)


def _manipulator_parameters(rng, declared):
    # Physical parameters around the defaults, flexible or rigid joints, planar or coupled
    # to a moving base, random start angles and mount point; h_max below h (several RK4
    # substeps; 1e-3/3 is h/3 up to an ulp, the substep slack) or above it (one substep).
    p = _scaled(rng, declared, 0.8, 1.25)
    p.update(rigid=int(rng.integers(0, 2)), coupled=int(rng.integers(0, 2)),
             q1_0=float(rng.uniform(-1.5, 1.5)), q2_0=float(rng.uniform(-1.5, 1.5)),
             mount_x=float(rng.uniform(-0.05, 0.05)), mount_y=float(rng.uniform(-0.05, 0.05)),
             h_max=float(rng.choice([declared["h_max"] * rng.uniform(0.8, 1.25), 1e-4,
                                     1e-3 / 3.0, 2e-3])))
    if rng.uniform() < 0.25:
        # A cable far too stiff for RK4 at h_max: the state of the flexible arm blows up,
        # the error path of a non-finite state or of math.sin(inf) ("math domain error").
        p["Ks1"] *= 1e5
        p["rigid"] = 0
    return _sometimes_refused(rng, p, [
        {"m1": 0.0}, {"h_max": 0.0}, {"lc1": 0.3}, {"lc2": 0.0, "I2": 0.0}, {"Kd1": -0.1},
        {"rigid": 2}, {"g": math.nan}], rate=0.3)


def _autopilot_parameters(rng, declared):
    # Integrator limits from 0 (clamped at once) up, some integral gains 0 (no clamp),
    # tilt limits from small to near pi/2, rotor limits that saturate the inverse mixer, and
    # landed thresholds crossed by the z walk (input_offset below).
    p = _scaled(rng, declared, 0.7, 1.4)
    for name in ("ki_x", "ki_y", "ki_z", "ki_phi", "ki_theta", "ki_psi"):
        if rng.uniform() < 0.2:
            p[name] = 0.0
    p["a_int_max"] = float(rng.choice([0.0, rng.uniform(0.1, 3.0)]))
    p["alpha_int_max"] = float(rng.choice([0.0, rng.uniform(1.0, 20.0)]))
    p["tilt_max"] = float(rng.uniform(0.1, 1.5))
    p["w_min"] = float(rng.choice([0.0, rng.uniform(300.0, 800.0)]))
    p["w_max"] = float(rng.uniform(1000.0, 1300.0))
    p["z_landed"] = float(rng.choice([0.0, 0.02, rng.uniform(0.0, 0.5)]))
    if rng.uniform() < 0.15:  # landed throughout, no yaw terms: U4 = 0, the mixer's y == 0
        p.update(kd_psi=0.0, ki_psi=0.0, Iyy_est=p["Ixx_est"], z_landed=5.0)
    return _sometimes_refused(rng, p, [
        {"m_est": 0.0}, {"tilt_max": 0.0}, {"w_min": 2000.0}, {"kp_x": -1.0}])


#: Per-FMU ways of drawing cases; an FMU without an entry gets the defaults.
PROFILES: dict[str, Profile] = {
    "pid": Profile(parameters=_pid_parameters, input_scale={"ddq_ref": 1.0}),
    # z walks from 0.3 m through z_landed; psi_ref - psi passes +-pi; x, y errors exceed the
    # tilt limit; phi, theta reach the tilt floor of the thrust
    "autopilot": Profile(parameters=_autopilot_parameters, steps=300,
                         step_sizes=(1e-3, 5e-3, 1e-2), default_scale=0.05,
                         input_scale={"z_ref": 0.03, "z": 0.03, "psi_ref": 0.15, "psi": 0.15,
                                      "az_ref": 0.2, "phi": 0.02, "theta": 0.02},
                         input_offset={"z_ref": 0.3, "z": 0.3}),
    # u beyond u_max (5 N.m) within ~100 steps; attitudes up to ~0.3 rad
    "manipulator": Profile(parameters=_manipulator_parameters, input_scale={
        "u1": 0.5, "u2": 0.5, "base_ax": 0.5, "base_ay": 0.5, "base_az": 0.5,
        "base_phi": 0.015, "base_theta": 0.015, "base_psi": 0.015, "base_dwx": 1.0,
        "base_dwy": 1.0, "base_dwz": 1.0,
        # motor-side loads: random walks like tau_ext's (the default 0.1 N.m per step)
        "tau_m1": 0.1, "tau_m2": 0.1}),
    "quadrotor": Profile(parameters=_quadrotor_parameters, steps=400,
                         step_sizes=(1e-3, 2e-3, 5e-3),
                         input_scale={"w1": 1.5, "w2": 1.5, "w3": 1.5, "w4": 1.5,
                                      "fx": 0.1, "fy": 0.1, "fz": 0.3,
                                      "mx": 0.002, "my": 0.002, "mz": 0.002},
                         input_offset={f"w{i}": 0.985 * _W_HOVER for i in range(1, 5)}),
    # horizons 0.3 s and 0.6 s from start 0 or 0.3 s: the switching times above fall inside
    "joint_reference": Profile(parameters=_joint_reference_parameters, steps=300,
                               step_sizes=(1e-3, 2e-3), start_times=(0.0, 0.3)),
    "disturbance": Profile(parameters=_disturbance_parameters, steps=300,
                           step_sizes=(1e-3, 2e-3), start_times=(0.0, 0.3)),
    "flight_reference": Profile(parameters=_flight_reference_parameters, steps=300,
                                step_sizes=(1e-3, 2e-3), start_times=(0.0, 0.3)),
    # Joint-sized random walks: per step 0.02 rad of q and q_ref, 0.2 rad/s of rates, 2
    # rad/s2 of ddq_ref; wo*h from 0.003 to 10 over the step sizes.
    "ladrc": Profile(parameters=_ladrc_parameters,
                     step_sizes=(1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3, 5e-3),
                     input_scale={"q_ref": 0.02, "q": 0.02, "dq_ref": 0.2, "dq": 0.2,
                                  "ddq_ref": 2.0}),
    "fntsmc_leso": Profile(parameters=_fntsmc_parameters,
                           step_sizes=(1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3, 5e-3),
                           input_scale={"q_ref": 0.02, "q": 0.02, "dq_ref": 0.2, "dq": 0.2,
                                        "ddq_ref": 2.0}),
}


def _declared_parameters(slave: FmuSlave) -> dict:
    out = {}
    for v in slave.model_description.modelVariables:
        if v.causality == "parameter":
            out[v.name] = int(v.start) if v.type == "Integer" else float(v.start)
    return out


def random_case(name: str, seed: int) -> TwinCase:
    """A random case of the built-in FMU ``name``, a pure function of ``seed``."""
    rng = np.random.default_rng(seed)
    profile = PROFILES.get(name, Profile())
    probe = FmuSlave(ensure_built(name), "probe")
    try:
        declared = _declared_parameters(probe)
        inputs = [v.name for v in probe.model_description.modelVariables
                  if v.causality == "input" and v.type == "Real"]
    finally:
        probe.close()
    params = (profile.parameters or (lambda r, d: _scaled(r, d, 0.8, 1.25)))(rng, declared)
    h = float(rng.choice(profile.step_sizes))
    steps = profile.steps
    scales = np.array([profile.input_scale.get(i, profile.default_scale) for i in inputs])
    offsets = np.array([profile.input_offset.get(i, 0.0) for i in inputs])
    walk = np.cumsum(rng.normal(size=(steps + 1, len(inputs))) * scales, axis=0) + offsets
    table = {k: dict(zip(inputs, map(float, walk[k]))) for k in range(steps + 1)}
    starts = profile.start_times
    start = float(rng.choice(starts)) if len(starts) > 1 else float(starts[0])
    return TwinCase(params, h, steps, table.__getitem__, start=start,
                    description=f"{name} seed {seed}")


def run_twin(path, case: TwinCase, *, name="twin", state_check: int | None = None):
    """Run one FMU through a case; return (record, status text or None).

    The record has one row per communication point (after initialization, then after each
    step), every Real variable in value-reference order. A failing call ends the record and
    its message is returned. ``state_check = k`` saves the FMU state after step ``k``, runs
    20 steps, restores the state (through serialize/deserialize) and runs them again, so the
    record holds the replayed rows.
    """
    slave = FmuSlave(path, name)
    md = slave.model_description
    reals = [v for v in md.modelVariables if v.type == "Real"]
    by_name = {v.name: v for v in md.modelVariables}
    vrs = [v.valueReference for v in reals]
    rows = []
    error = None
    try:
        _initialize(slave, by_name, case)
        rows.append(slave.get_real_values(vrs).copy())
        k = 0
        saved = None
        while k < case.steps:
            _set(slave, by_name, case.inputs(k))
            t = case.start + k * case.h
            slave.do_step(t, case.h)
            k += 1
            rows.append(slave.get_real_values(vrs).copy())
            if state_check is not None and k == state_check and saved is None:
                state = slave.get_state()
                data = slave.serialize_state(state)
                slave.free_state(state)
                saved = (k, data, len(rows))
            elif saved is not None and saved[1] is not None and k == saved[0] + 20:
                restored = slave.deserialize_state(saved[1])
                slave.set_state(restored)
                slave.free_state(restored)
                k = saved[0]
                del rows[saved[2]:]
                saved = (k, None, None)
    except FmuCallError as exc:
        error = " | ".join(exc.log) if exc.log else str(exc)
    finally:
        slave.close()
    return (np.array(rows) if rows else np.zeros((0, len(vrs)))), [v.name for v in reals], error


def _initialize(slave, by_name, case: TwinCase) -> None:
    """Instantiate and initialize with the case's parameters and first inputs."""
    slave.instantiate()
    slave.setup_experiment(case.start)
    _set(slave, by_name, case.parameters)
    slave.enter_initialization_mode()
    _set(slave, by_name, case.inputs(0))
    slave.exit_initialization_mode()


def _set(slave, by_name, values: dict):
    reals = [(by_name[n].valueReference, float(v)) for n, v in values.items()
             if by_name[n].type == "Real"]
    ints = [(by_name[n].valueReference, int(v)) for n, v in values.items()
            if by_name[n].type == "Integer"]
    if reals:
        slave.set_real_values([r for r, _ in reals], [v for _, v in reals])
    if ints:
        slave.set_integer([r for r, _ in ints], [v for _, v in ints])


def first_difference(a: np.ndarray, b: np.ndarray, names: list[str]) -> str | None:
    """Where two records first differ (NaN equal to NaN), or None if they are equal."""
    if a.shape != b.shape:
        return f"records of {a.shape[0]} and {b.shape[0]} rows"
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    if same.all():
        return None
    row, col = np.argwhere(~same)[0]
    x, y = a[row, col], b[row, col]
    ulps = abs(int(np.float64(x).view(np.int64)) - int(np.float64(y).view(np.int64)))
    return (f"row {row}, {names[col]}: python {x!r}, native {y!r} "
            f"({ulps} ulp{'s' if ulps != 1 else ''}; {int((~same).sum())} values differ)")


def compare(name: str, case: TwinCase, state_check: int | None = None) -> str | None:
    """Run both twins through a case; None if identical, else what differs."""
    py, names, py_error = run_twin(ensure_built(name), case, name="py",
                                   state_check=state_check)
    c, _, c_error = run_twin(ensure_native(name), case, name="c", state_check=state_check)
    if (py_error is None) != (c_error is None):
        return f"python error {py_error!r}, native error {c_error!r}"
    diff = first_difference(py, c, names)
    if diff:
        return diff
    if py_error is not None and not _same_message(py_error, c_error):
        return f"messages differ: python {py_error!r}, native {c_error!r}"
    return None


def _same_message(py: str, c: str) -> bool:
    # pythonfmu wraps the exception text; the native message must be contained in it. The
    # importer's "[Error] " label is dropped: a check_range error is raised, not logged, by
    # the Python FMU, so its text appears only inside pythonfmu's "FmuModelError('...')".
    return re.sub(r"^\[\w+\] ", "", c.split(" | ")[-1].strip()) in py


# --------------------------------------------------------------------------- hostile input

#: Values a hostile host or a damaged file gives a Real, and an Integer.
EXTREME_REALS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324, 0.0, -0.0,
                 1e-300, 1e300, -1.0)
EXTREME_INTEGERS = (-2**31, 2**31 - 1, -1, 0, 1, 2, 3)
#: Communication steps a hostile host may ask for (s): tiny, huge, the FMU's limit.
EXTREME_STEPS = (1e-9, 1e-3, 0.5, 1e3, 1e6)


def extreme_case(name: str, seed: int) -> TwinCase:
    """A random case of ``name`` (:func:`random_case`) with one to three parameters set to
    extreme values (:data:`EXTREME_REALS`, :data:`EXTREME_INTEGERS`) and, sometimes, an
    extreme step: both twins must refuse it with the same message, or run it to the same
    bits."""
    case = random_case(name, seed)
    rng = np.random.default_rng(10_000 + seed)
    params = dict(case.parameters)
    declared = list(params)
    for key in rng.choice(declared, size=min(len(declared), int(rng.integers(1, 4))),
                          replace=False):
        if isinstance(params[key], int):
            params[key] = int(rng.choice(EXTREME_INTEGERS))
        else:
            params[key] = float(rng.choice(EXTREME_REALS))
    h = float(rng.choice(EXTREME_STEPS)) if rng.uniform() < 0.3 else case.h
    changed = {k: v for k, v in params.items() if repr(v) != repr(case.parameters[k])}
    return TwinCase(params, h, min(case.steps, 60), case.inputs, case.start,
                    f"{case.description} (extreme: {changed}, h = {h:g})")


def _started(path, name: str, case: TwinCase, steps: int = 5):
    """An instance of the FMU at ``path`` run ``steps`` steps into ``case``."""
    slave = FmuSlave(path, name)
    by_name = {v.name: v for v in slave.model_description.modelVariables}
    _initialize(slave, by_name, case)
    for k in range(steps):
        _set(slave, by_name, case.inputs(k))
        slave.do_step(case.start + k * case.h, case.h)
    return slave, by_name


def _startable(name: str, seed: int, get) -> tuple:
    """The first random case from ``seed`` on that the FMU accepts: ``(case, slave,
    by_name)``, the instance five steps into it."""
    for s in range(seed, seed + 100):
        case = random_case(name, s)
        try:
            return (case, *_started(get(name), "fuzz", case))
        except FmuCallError:
            continue
    raise AssertionError(f"no case of {name} from seed {seed} on starts")


def _steps_after(slave, by_name, case: TwinCase, first: int, n: int = 10) -> str | None:
    """Step on from a restored state: None, or the message of the call that failed."""
    try:
        for k in range(first, first + n):
            _set(slave, by_name, case.inputs(k))
            slave.do_step(case.start + k * case.h, case.h)
    except FmuCallError as exc:
        return " | ".join(exc.log) if exc.log else str(exc)
    return None


def state_layout(slave) -> dict[str, tuple[int, str]]:
    """Where each variable lies in a native twin's serialized state: ``{name: (byte
    offset, "d" or "i")}``, from the C layout of ``SavedState`` (fmi2_skeleton.c: a 52-byte
    header, then ``CamVariables`` in value-reference order, doubles 8-aligned, fmi2Integer
    4 bytes), checked against the size of ``CamVariables`` the header records."""
    fields, offset = {}, 0
    for v in sorted(slave.model_description.modelVariables, key=lambda v: v.valueReference):
        kind, size = ("d", 8) if v.type == "Real" else ("i", 4)
        offset = (offset + size - 1) // size * size
        fields[v.name] = (offset, kind)
        offset += size
    struct_size = (offset + 7) // 8 * 8
    state = slave.get_state()
    blob = slave.serialize_state(state)
    slave.free_state(state)
    recorded = struct.unpack_from("<I", blob, 4)[0]
    if recorded != struct_size:
        raise AssertionError(f"the kit's layout gives {struct_size} bytes of variables, the "
                             f"state says {recorded}")
    base = 56   # the header (52 bytes) padded to CamVariables' alignment (8)
    return {n: (base + o, k) for n, (o, k) in fields.items()}


def _native_refusal(message: str) -> bool:
    # fmi2Error with a message: "restored state: ...", "not a serialized state", or the
    # model refusing the restored parameters as at initialization
    return message.startswith("[Error] ") and len(message) > len("[Error] ")


def fuzz_native_states(name: str, seed: int, rounds: int = 20) -> list[str]:
    """Restore damaged serialized states into a native twin: random bytes after the header,
    extreme values in the variables, in the internal state's doubles and 64-bit integers,
    the phase and the start time. Each must be refused (``fmi2Error`` with a message) or
    accepted and then step on, or fail, with a message -- never crash (run
    under ASan and UBSan by the sanitizer test). Returns what went wrong, empty if nothing.
    """
    rng = np.random.default_rng(seed)
    case, slave, by_name = _startable(name, seed, ensure_native)
    found: list[str] = []
    try:
        layout = state_layout(slave)
        state = slave.get_state()
        good = bytearray(slave.serialize_state(state))
        slave.free_state(state)
        # after the variables: phase (int), start time (double), the model's state
        internal = max(o + (8 if k == "d" else 4) for o, k in layout.values())
        for r in range(rounds):
            blob = bytearray(good)
            how = int(rng.integers(0, 5))
            if how == 0:      # a variable set to an extreme value
                var = str(rng.choice(list(layout)))
                off, kind = layout[var]
                if kind == "d":
                    struct.pack_into("<d", blob, off, float(rng.choice(EXTREME_REALS)))
                else:
                    struct.pack_into("<i", blob, off, int(rng.choice(EXTREME_INTEGERS)))
            elif how == 1:    # a double of the internal state
                off = internal + 8 * int(rng.integers(0, max(1, (len(blob) - internal) // 8)))
                off = min(off, len(blob) - 8)
                struct.pack_into("<d", blob, off, float(rng.choice(EXTREME_REALS)))
            elif how == 2:    # a 64-bit integer of the internal state (counters, flags)
                off = internal + 8 * int(rng.integers(0, max(1, (len(blob) - internal) // 8)))
                off = min(off, len(blob) - 8)
                struct.pack_into("<q", blob, off, int(rng.choice([2**63 - 1, -2**63, -1, 2,
                                                                   2**53 + 1])))
            elif how == 3:    # random bytes anywhere after the header
                for _ in range(int(rng.integers(1, 9))):
                    blob[int(rng.integers(52, len(blob)))] = int(rng.integers(0, 256))
            else:             # the phase, or the start time
                struct.pack_into("<i", blob, internal, int(rng.choice([-1, 5, 99, 2**31 - 1])))
            try:
                restored = slave.deserialize_state(bytes(blob))
                try:
                    slave.set_state(restored)
                finally:
                    slave.free_state(restored)
            except FmuCallError as exc:
                message = exc.log[-1] if exc.log else str(exc)
                if not _native_refusal(message):
                    found.append(f"{name} seed {seed} round {r}: refused without a message: "
                                 f"{message!r}")
                continue
            failure = _steps_after(slave, by_name, case, 5)
            if failure is not None and not failure.split(" | ")[-1].startswith("[Error] "):
                found.append(f"{name} seed {seed} round {r}: accepted, then {failure!r}")
            slave.reset()   # back to a usable instance (fmi2Error never kills a twin)
            slave.close()
            slave, by_name = _started(ensure_native(name), "fuzz", case)
    finally:
        slave.close()
    return found


def fuzz_python_states(name: str, seed: int, rounds: int = 10) -> list[str]:
    """The same for the pythonfmu twin, whose serialized state is JSON: a variable of a
    wrong type, non-finite or out of range, a key added or missing, an internal attribute
    of another shape or with a NaN. Each must be refused with a "restored state" message
    logged, or accepted and step on (or fail) with a message. Returns what went wrong."""
    rng = np.random.default_rng(seed)
    case, slave, by_name = _startable(name, seed, ensure_built)
    found: list[str] = []
    for r in range(rounds):
        if slave is None:
            slave, by_name = _started(ensure_built(name), "fuzz", case)
        try:
            state = slave.get_state()
            doc = json.loads(slave.serialize_state(state))
            slave.free_state(state)
            key = str(rng.choice(list(doc)))
            how = int(rng.integers(0, 4))
            if how == 0:
                doc[key] = [float(rng.choice(EXTREME_REALS)), "x", None, True,
                            2**80][int(rng.integers(0, 5))]
            elif how == 1:
                doc.pop(key)
            elif how == 2:
                doc["check_range"] = 1   # an attribute that is no variable
            else:
                doc[key] = [math.nan] * int(rng.integers(0, 20))
            text = json.dumps(doc).encode()
            try:
                restored = slave.deserialize_state(text)
                slave.set_state(restored)
                slave.free_state(restored)
            except FmuCallError as exc:
                if not any("restored state: " in line for line in exc.log):
                    found.append(f"{name} seed {seed} round {r}: refused without a message: "
                                 f"{exc.log!r}")
                continue
            failure = _steps_after(slave, by_name, case, 5)
            if failure is not None and "Error" not in failure:
                found.append(f"{name} seed {seed} round {r}: accepted, then {failure!r}")
        finally:
            slave.close()
            slave = None
    return found


def state_parity(name: str) -> list[str]:
    """Both twins refuse the same damaged variable of a restored state with the same
    message: every Real set to NaN, every bounded Integer set past its maximum, in turn.
    Returns the differences."""
    case, native, _ = _startable(name, 0, ensure_native)
    found: list[str] = []
    python, _ = _started(ensure_built(name), "py", case)
    try:
        layout = state_layout(native)
        state = native.get_state()
        c_good = bytearray(native.serialize_state(state))
        native.free_state(state)
        state = python.get_state()
        py_good = json.loads(python.serialize_state(state))
        python.free_state(state)
        for v in native.model_description.modelVariables:
            if v.type == "Real":
                bad = math.nan
            elif v.max is not None:
                bad = int(v.max) + 1
            else:
                continue
            blob = bytearray(c_good)
            off, kind = layout[v.name]
            struct.pack_into("<d" if kind == "d" else "<i", blob, off, bad)
            doc = dict(py_good, **{v.name: bad})
            messages = []
            for slave, data in ((native, bytes(blob)), (python, json.dumps(doc).encode())):
                try:
                    restored = slave.deserialize_state(data)
                    slave.set_state(restored)
                    slave.free_state(restored)
                    messages.append(None)
                except FmuCallError as exc:
                    said = [line for line in exc.log if "restored state" in line]
                    messages.append(said[-1] if said else str(exc))
                    if slave is python:   # pythonfmu's Fatal ends the instance
                        python.close()
                        python, _ = _started(ensure_built(name), "py", case)
            c, py = messages
            if c is None or py is None or c.split("] ", 1)[-1] != py.split("] ", 1)[-1]:
                found.append(f"{name}.{v.name}: native {c!r}, python {py!r}")
    finally:
        native.close()
        python.close()
    return found


if __name__ == "__main__":  # pragma: no cover - a developer's tool
    fmu = sys.argv[1]
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    bad = 0
    for seed in range(count):
        case = random_case(fmu, seed)
        result = compare(fmu, case, state_check=case.steps // 2)
        print(f"{case.description} (h = {case.h:g}): {result or 'identical'}")
        bad += result is not None
    sys.exit(1 if bad else 0)
