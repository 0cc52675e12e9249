"""The quadrotor and its arm: the monolithic model, and the co-simulation converging to it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cam_cosim_fmus.models import aerial_manipulator as am
from cam_cosim_fmus.models import cable_manipulator as cm
from cam_cosim_fmus.models import quadrotor as qd

R_O = (0.02, 0.0, -0.05)
BODY_MASS = qd.AIRFRAME_MASS + 2 * 0.165 + 0.05   # the links ride on the arm's side


def _zero_g(rigid):
    # Softer cables than the default (1/100 of the stiffness): the same physics, a slower
    # cable mode, so that the reference integrator needs fewer steps.
    arm = dataclasses.replace(cm.DEFAULT_ARM, g=0.0, rigid=rigid, Ks1=cm.DEFAULT_ARM.Ks1 / 100,
                              Ks2=cm.DEFAULT_ARM.Ks2 / 100, Kd1=cm.DEFAULT_ARM.Kd1 / 10,
                              Kd2=cm.DEFAULT_ARM.Kd2 / 10)
    return dataclasses.replace(qd.DEFAULT_QUADROTOR, g=0.0, m=BODY_MASS), arm


def _torques(t):
    return (1.5 * math.sin(5.0 * t), -0.8 * math.cos(3.0 * t))


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "cable"])
def test_internal_torques_keep_the_momentum_of_the_whole_vehicle(rigid):
    """No gravity, no thrust: the motors' torques are internal, so the linear momentum and
    the angular momentum of body and links stay what they were while both move."""
    quad, arm = _zero_g(rigid)
    x0 = np.zeros(20)
    x0[2] = 10.0
    x0[9:12] = (0.3, -0.2, 0.1)
    x0[12:14] = x0[16:18] = (0.4, -0.3)

    def f(t, x):
        return am.derivatives(x, (0.0,) * 4, _torques(t), (0.0, 0.0), quad, arm, R_O)

    sol = solve_ivp(f, (0.0, 0.4), x0, method="DOP853", rtol=1e-10, atol=1e-11,
                    dense_output=True)
    assert sol.status == 0
    start = np.concatenate(am.momenta(x0, quad, arm, R_O))
    for t in np.linspace(0.0, 0.4, 9):
        np.testing.assert_allclose(np.concatenate(am.momenta(sol.sol(t), quad, arm, R_O)),
                                   start, atol=1e-9)
    assert np.max(np.abs(sol.y[6:9, -1])) > 0.01   # the body did turn in reaction


def test_hovering_with_the_arm_needs_the_arm_weight_and_the_arm_tilts_nothing_hanging():
    quad = dataclasses.replace(qd.DEFAULT_QUADROTOR, m=BODY_MASS)
    arm = dataclasses.replace(cm.DEFAULT_ARM, rigid=True)
    weight = (BODY_MASS + arm.m1 + arm.m2) * quad.g
    w = math.sqrt(weight / (4 * quad.k_t))
    x = np.zeros(20)
    x[2] = 5.0
    (g1, g2) = cm.gravity_vector((0.0, 0.0), arm)   # hanging: no torque needed
    d = am.derivatives(x, (w,) * 4, (g1, g2), (0.0, 0.0), quad,
                       arm, (0.0, 0.0, -0.05))
    np.testing.assert_allclose(d[3:6], 0.0, atol=1e-12)    # hovering
    np.testing.assert_allclose(d[9:12], 0.0, atol=1e-12)
    np.testing.assert_allclose(d[14:16], 0.0, atol=1e-12)
    # too little thrust for the arm too: it sinks by the arm's share
    light = math.sqrt(BODY_MASS * quad.g / (4 * quad.k_t))
    d = am.derivatives(x, (light,) * 4, (0.0, 0.0), (0.0, 0.0), quad, arm, (0.0, 0.0, -0.05))
    assert d[5] == pytest.approx(-(arm.m1 + arm.m2) * quad.g / (BODY_MASS + arm.m1 + arm.m2))


def coupled_scenario(step: float, stop: float, rigid: bool = True,
                     algorithm: str = "jacobi") -> str:
    """The quadrotor and its arm coupled both ways through the FMUs, in zero g, the motors
    driven open loop by two torque sources (disturbance FMUs)."""
    wiring = [(f"quad.{a}", f"arm.base_{a}") for a in
              ("ax", "ay", "az", "phi", "theta", "psi", "wx", "wy", "wz", "dwx", "dwy", "dwz")]
    wiring += [(f"arm.reaction_{c}", f"quad.{c}") for c in ("fx", "fy", "fz", "mx", "my",
                                                            "mz")]
    wiring += [("src1.tau", "arm.u1"), ("src2.tau", "arm.u2")]
    connections = "\n".join(f'[[connections]]\nfrom = "{a}"\nto = "{b}"' for a, b in wiring)
    arm = _zero_g(rigid)[1]
    # A TOML inline table must stay on one line.
    arm_parameters = ", ".join(
        f"{k} = {v!r}" for k, v in {
            "coupled": 1, "rigid": int(rigid), "g": 0.0, "q1_0": 0.4, "q2_0": -0.3,
            "mount_x": R_O[0], "mount_y": R_O[1], "mount_z": R_O[2], "tau_ext1": 0.0,
            "tau_ext2": 0.0, "Ks1": arm.Ks1, "Ks2": arm.Ks2, "Kd1": arm.Kd1,
            "Kd2": arm.Kd2}.items())
    return f"""
[simulation]
stop = {stop!r}
step = {step!r}
algorithm = "{algorithm}"

[instances.quad]
fmu = "quadrotor"
parameters = {{ g = 0.0, m = {BODY_MASS!r}, z0 = 10.0, w1 = 0.0, w2 = 0.0, w3 = 0.0, w4 = 0.0 }}

[instances.arm]
fmu = "manipulator"
parameters = {{ {arm_parameters} }}

[instances.src1]
fmu = "disturbance"
parameters = {{ mode = 1, amplitude = 1.5, omega = 5.0, phase = {-math.pi / 2!r} }}

[instances.src2]
fmu = "disturbance"
parameters = {{ mode = 1, amplitude = 0.8, omega = 3.0, phase = {math.pi!r} }}

{connections}

[record]
variables = ["arm.q1", "arm.q2", "arm.dq1", "arm.dq2", "quad.x", "quad.y", "quad.z", "quad.vx",
             "quad.vy", "quad.vz", "quad.phi", "quad.theta", "quad.psi", "quad.wx", "quad.wy",
             "quad.wz"]
"""

_STATE = ("quad.x", "quad.y", "quad.z", "quad.vx", "quad.vy", "quad.vz", "quad.phi",
          "quad.theta", "quad.psi", "quad.wx", "quad.wy", "quad.wz", "arm.q1", "arm.q2",
          "arm.dq1", "arm.dq2", "arm.q1", "arm.q2", "arm.dq1", "arm.dq2")   # rigid: qm = q


def _monolithic(stop, rigid=True):
    quad, arm = _zero_g(rigid)
    x0 = np.zeros(20)
    x0[2] = 10.0
    x0[12:14] = x0[16:18] = (0.4, -0.3)

    def f(t, x):
        return am.derivatives(x, (0.0,) * 4, _torques(t), (0.0, 0.0), quad, arm, R_O)

    sol = solve_ivp(f, (0.0, stop), x0, method="DOP853", rtol=1e-10, atol=1e-11)
    return sol.y[:, -1], x0


@pytest.mark.integration
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_the_coupled_co_simulation_converges_to_the_monolithic_model(tmp_path, cli_cache,
                                                                      algorithm):
    import cam_cosim

    stop = 0.4
    ref, start = _monolithic(stop)
    keys = [12, 13, 6, 7, 8]
    motion = float(np.max(np.abs(ref[keys] - start[keys])))
    quad, arm = _zero_g(True)
    errors, drifts = [], []
    for step in (4e-3, 2e-3, 1e-3):
        path = tmp_path / f"c_{step}.toml"
        path.write_text(coupled_scenario(step, stop, algorithm=algorithm))
        out = cam_cosim.run(cam_cosim.load_scenario(path))
        assert out.complete, out.error
        d = out.data
        got = np.array([d["arm.q1"][-1], d["arm.q2"][-1], d["quad.phi"][-1],
                        d["quad.theta"][-1], d["quad.psi"][-1]])
        errors.append(float(np.max(np.abs(got - ref[keys]))))
        # The whole vehicle's momenta, from the FMUs' records: zero at the start (at rest),
        # and the motors' torques are internal.
        lin, ang = zip(*(am.momenta([d[name][k] for name in _STATE], quad, arm, R_O)
                         for k in range(len(d))))
        drifts.append(float(np.max(np.abs(np.concatenate([lin, ang])))))
    # The links' own momentum is of order m v ~ 0.2 kg x 1 m/s: the drift is a small part
    # of it and shrinks with the step (first order, as the coupling's splitting).
    assert drifts[2] < 0.01 and 1.6 < drifts[1] / drifts[2] < 2.4
    # First order: halving the step halves the error (the splitting of the coupling and the
    # torques' zero-order hold both are O(h)); an error that levelled off instead would
    # mean the co-simulation converges to some other model.
    assert 1.8 < errors[0] / errors[1] < 2.2 and 1.8 < errors[1] / errors[2] < 2.2
    assert errors[2] < 0.05 * motion
