"""The quadrotor and its arm as one system: the monolithic reference of the coupled mode.

The co-simulation couples two FMUs through their interfaces -- the quadrotor's
accelerations into the arm, the arm's reaction wrench into the quadrotor -- each step
using the other's values of the previous communication point. This module writes the same
physics as one set of differential equations, solved simultaneously: it is what the
co-simulation converges to as its step shrinks, and the tests and the Case C study compare
the two.

Bodies: the quadrotor (mass ``m``, principal inertia ``diag(Ixx, Iyy, Izz)`` about its centre
of mass, thrust and rotor torques of the X mixer, :mod:`cam_cosim_fmus.models.quadrotor`) and the
two links of the arm (:mod:`cam_cosim_fmus.models.arm_base`: Newton-Euler on the moving base,
joint 1 at ``r_O`` in body coordinates). At every instant the unknowns ``(a_C, dw, ddq)`` --
the centre of mass's inertial acceleration, the body's angular acceleration, the joint
accelerations -- satisfy

* ``m a_C = R (0, 0, U1) - m g e_z + R F(a_C, dw, ddq) + f_ext`` (inertial),
* ``I dw + w x I w = (U2, U3, U4) + T_O + r_O x F + m_ext`` (body),
* the joints' equations on the moving base (rigid, eq. 13, or flexible, eq. 11-12),

with ``(F, T_O)`` the arm's reaction (:func:`cam_cosim_fmus.models.arm_base.reaction_wrench`).
All of it is affine in the unknowns, so one 8x8 linear solve per evaluation gives them.
The rotors are ideal (their speeds are the commands) and there is no ground: the vehicle is
in the air.

State ``(x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz, q1, q2, dq1, dq2, qm1, qm2,
dqm1, dqm2)`` (m, m/s, rad, rad/s; with rigid joints ``qm = q``).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from . import arm_base
from .cable_manipulator import ArmParameters, accelerations
from .quadrotor import QuadrotorParameters, mixer

__all__ = ["derivatives", "momenta", "rotation"]


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """``R_IB`` (body to inertial) of ZYX Euler angles."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return np.array([[ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
                     [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
                     [-st, sf * ct, cf * ct]])


def _residual(z, x, R, w_rot, u, tau_ext, f_ext, m_ext, quad: QuadrotorParameters,
              arm: ArmParameters, r_o):
    """The equations' residual at the unknowns ``z = (a_C, dw, ddq)``."""
    a_c, dw, ddq = z[0:3], z[3:6], z[6:8]
    w = x[9:12]
    q, dq = (x[12], x[13]), (x[14], x[15])
    g_b = tuple(R.T @ np.array([0.0, 0.0, -arm.g]))
    a_c_b = R.T @ a_c
    a_o = tuple(a_c_b + np.cross(dw, r_o) + np.cross(w, np.cross(w, r_o)))
    base = (g_b, a_o, tuple(w), tuple(dw))
    # The vector forms: the monolithic reference does not share the FMU's scalar code.
    force, moment = arm_base.reaction_wrench_vector(q, dq, tuple(ddq), arm, base, tau_ext)
    force = np.array(force)
    moment = np.array(moment) + np.cross(r_o, force)
    U = mixer(*w_rot, quad.k_t, quad.k_m, quad.l)
    inertia = np.array([quad.Ixx, quad.Iyy, quad.Izz])
    res_t = quad.m * a_c - (R @ np.array([0.0, 0.0, U[0]]) - quad.m * quad.g *
                            np.array([0.0, 0.0, 1.0]) + R @ force + np.array(f_ext))
    res_r = inertia * dw + np.cross(w, inertia * w) - (np.array(U[1:]) + moment
                                                       + np.array(m_ext))
    bf = arm_base.base_forces_vector(q, dq, arm, base)
    joints = accelerations(tuple(x[12:20]), tuple(u),
                           (tau_ext[0] - bf[0], tau_ext[1] - bf[1]), arm)
    return np.concatenate([res_t, res_r, np.array(ddq) - np.array(joints[:2])]), joints


def derivatives(x: Sequence[float], w_rot: Sequence[float], u: Sequence[float],
                tau_ext: Sequence[float], quad: QuadrotorParameters, arm: ArmParameters,
                r_o: Sequence[float], f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)):
    """State derivative of the quadrotor with its arm (see the module docstring).

    Parameters
    ----------
    x : sequence of 20 float
        State.
    w_rot : sequence of 4 float
        Rotor speeds (rad/s).
    u, tau_ext : sequence of 2 float
        Motor torques and external load torques on the joints (N.m).
    quad : QuadrotorParameters
        The quadrotor; ``m`` and the inertia without the arm's links.
    arm : ArmParameters
    r_o : sequence of 3 float
        Joint 1 in body coordinates from the quadrotor's centre of mass (m).
    f_ext, m_ext : sequence of 3 float
        Further force (inertial) and moment (body) on the quadrotor.

    Returns
    -------
    numpy.ndarray, shape (20,)
    """
    x = np.asarray(x, dtype=float)
    r_o = np.asarray(r_o, dtype=float)
    phi, theta, psi = x[6], x[7], x[8]
    R = rotation(phi, theta, psi)
    args = (x, R, w_rot, u, tuple(tau_ext), f_ext, m_ext, quad, arm, r_o)
    # The residual is affine in the accelerations: its value at 0 and its columns give them.
    zero = np.zeros(8)
    r0, _ = _residual(zero, *args)
    A = np.empty((8, 8))
    for k in range(8):
        e = zero.copy()
        e[k] = 1.0
        A[:, k] = _residual(e, *args)[0] - r0
    z = np.linalg.solve(A, -r0)
    _, joints = _residual(z, *args)
    wx, wy, wz = x[9], x[10], x[11]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    tq = wy * sf + wz * cf
    euler = (wx + tq * st / ct, wy * cf - wz * sf, tq / ct)
    motors = (x[14], x[15], z[6], z[7]) if arm.rigid else (x[18], x[19], joints[2], joints[3])
    return np.concatenate([x[3:6], z[0:3], euler, z[3:6], x[14:16], z[6:8], motors])


def momenta(x: Sequence[float], quad: QuadrotorParameters, arm: ArmParameters,
            r_o: Sequence[float]):
    """Linear momentum (N.s) and angular momentum about the inertial origin (N.m.s) of the
    quadrotor and its links (the rotors' spin left out, as in the model), inertial frame."""
    x = np.asarray(x, dtype=float)
    R = rotation(x[6], x[7], x[8])
    c, v, w = x[0:3], x[3:6], x[9:12]
    r_o = np.asarray(r_o, dtype=float)
    inertia = np.diag([quad.Ixx, quad.Iyy, quad.Izz])
    lin = quad.m * v
    ang = np.cross(c, quad.m * v) + R @ (inertia @ w)
    kin = arm_base.link_kinematics((x[12], x[13]), (x[14], x[15]), (0.0, 0.0), arm)
    for (r, dr, _, d, dth, _), m, i_link in zip(kin, (arm.m1, arm.m2), (arm.I1, arm.I2)):
        rb = r_o + np.array(r)
        pos = c + R @ rb
        vel = v + R @ (np.cross(w, rb) + np.array(dr))
        big_w = w + np.array([0.0, dth, 0.0])
        d = np.array(d)
        h_body = i_link * (big_w - d * (d @ big_w))
        lin = lin + m * vel
        ang = ang + np.cross(pos, m * vel) + R @ h_body
    return lin, ang
