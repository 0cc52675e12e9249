"""The arm on a moving base: what the quadrotor's motion does to the arm, and what the arm
does to the quadrotor (the coupling the paper's Remark 1 leaves out).

The arm's two links move in the body x-z plane, their joints turning about body +y, the
joint-1 axis at the mount point ``O`` (body coordinates ``r_O`` from the quadrotor's centre of
mass). The base (the quadrotor body) moves: ``a_O`` is the inertial acceleration of ``O``,
``w`` and ``dw`` the body's angular velocity and acceleration, ``g_b`` gravity, all in body
coordinates. Each link is a slender rod (inertia ``I`` about any axis through its centre of
mass perpendicular to it, none about its axis), so its inertia tensor about its centre of
mass is ``I (E - d d^T)`` with ``d`` the unit vector along it.

Newton-Euler, per link ``i`` with centre of mass at ``r_i(q)`` from ``O``:

* inertial acceleration ``A_i = a_O + dw x r_i + w x (w x r_i) + 2 w x dr_i + ddr_i``;
* angular velocity ``W_i = w + dth_i y`` (``th_1 = q1``, ``th_2 = q1 + q2``), angular
  acceleration ``dW_i = dw + ddth_i y + w x (dth_i y)``;
* rate of its angular momentum ``dH_i = I_i dW_i + W_i x (I_i W_i)``.

The joints' equations are the projections of these on the joint coordinates (the links'
Jacobians): with the base at rest and ``g_b = (0, 0, -g)`` they are the planar
``M ddq + C dq + G`` of :mod:`cam_cosim_fmus.models.cable_manipulator`; a moving base adds the
generalized forces :func:`base_forces` (``- J^T m (a_O - g_b - g0 + rotation terms)``, on the
right-hand side of the joint equations). The wrench the arm exerts on the body is minus the
wrench the body exerts on the links (:func:`reaction_wrench`): the links' momentum balance,
``F = -(sum m_i (A_i - g_b))`` and, about ``O``, ``T = -(sum (r_i x m_i (A_i - g_b) + dH_i)
- tau_ext)``. It holds the torques the motors deliver to the links through the cables (the
motors' stators sit on the body): the motor reactions. The rotors' own spin momentum
(``J / N`` per joint, ``N`` the gear ratio) is neglected, as the flexible-joint model's rotor
kinetic energy from the link motion is.

Everything here is pure functions of plain floats, used by the manipulator FMU, the
monolithic reference model (:mod:`cam_cosim_fmus.models.aerial_manipulator`) and the tests.
"""

from __future__ import annotations

import math
from typing import Tuple

__all__ = ["Base", "BASE_AT_REST", "link_kinematics", "base_forces", "reaction_wrench",
           "base_forces_vector", "reaction_wrench_vector", "cross"]

Vec = Tuple[float, float, float]
#: Base motion ``(g_b, a_O, w, dw)``, each a 3-vector in body coordinates (m/s^2, m/s^2,
#: rad/s, rad/s^2): gravity, inertial acceleration of the mount point, body angular
#: velocity and acceleration.
Base = Tuple[Vec, Vec, Vec, Vec]


def cross(a: Vec, b: Vec) -> Vec:
    """``a x b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(*vs: Vec) -> Vec:
    return (sum(v[0] for v in vs), sum(v[1] for v in vs), sum(v[2] for v in vs))


def _scale(s: float, v: Vec) -> Vec:
    return (s * v[0], s * v[1], s * v[2])


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def link_kinematics(q, dq, ddq, p):
    """Positions, relative velocities and relative accelerations of the links' centres of
    mass in the body frame, from ``O`` (m, m/s, m/s^2), and their directions.

    Parameters
    ----------
    q, dq, ddq : (float, float)
        Joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
    p : ArmParameters

    Returns
    -------
    list of (r, dr, ddr, d, dth, ddth)
        Per link: position, velocity, acceleration of its centre of mass relative to the
        body, its unit direction, and its absolute angle rate and acceleration about y.
    """
    q1, q12 = q[0], q[0] + q[1]
    w1, w12 = dq[0], dq[0] + dq[1]
    a1, a12 = ddq[0], ddq[0] + ddq[1]
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
    d1, d12 = (-s1, 0.0, -c1), (-s12, 0.0, -c12)
    # d/dth of (-sin th, 0, -cos th) is (-cos th, 0, sin th); its derivative (sin th, 0, cos th)
    t1, t12 = (-c1, 0.0, s1), (-c12, 0.0, s12)
    n1, n12 = (s1, 0.0, c1), (s12, 0.0, c12)
    r1 = _scale(p.lc1, d1)
    v1 = _scale(p.lc1 * w1, t1)
    acc1 = _add(_scale(p.lc1 * a1, t1), _scale(p.lc1 * w1 * w1, n1))
    r2 = _add(_scale(p.l1, d1), _scale(p.lc2, d12))
    v2 = _add(_scale(p.l1 * w1, t1), _scale(p.lc2 * w12, t12))
    acc2 = _add(_scale(p.l1 * a1, t1), _scale(p.l1 * w1 * w1, n1),
                _scale(p.lc2 * a12, t12), _scale(p.lc2 * w12 * w12, n12))
    return [(r1, v1, acc1, d1, w1, a1), (r2, v2, acc2, d12, w12, a12)]


def _link_terms(q, dq, ddq, p, base):
    """Per link: ``m (A - g_b)`` and ``dH`` (body coordinates)."""
    g_b, a_o, w, dw = base
    out = []
    for (r, dr, ddr, d, dth, ddth), m, inertia in zip(link_kinematics(q, dq, ddq, p),
                                                     (p.m1, p.m2), (p.I1, p.I2)):
        acc = _add(a_o, cross(dw, r), cross(w, cross(w, r)), _scale(2.0, cross(w, dr)), ddr,
                   _scale(-1.0, g_b))
        big_w = (w[0], w[1] + dth, w[2])
        big_dw = _add(dw, (0.0, ddth, 0.0), cross(w, (0.0, dth, 0.0)))

        def tensor(v):   # slender rod: I (v - d (d . v))
            k = _dot(d, v)
            return _scale(inertia, (v[0] - d[0] * k, v[1] - d[1] * k, v[2] - d[2] * k))

        dh = _add(tensor(big_dw), cross(big_w, tensor(big_w)))
        out.append((r, _scale(m, acc), dh))
    return out


def base_forces_vector(q, dq, p, base: Base) -> Tuple[float, float]:
    """:func:`base_forces` by the vector algebra of the module docstring: the reference
    the scalar form is checked against (about 15 times slower). Same parameters, units and
    result.
    """
    g_b, a_o, w, dw = base
    planar = ((0.0, 0.0, -p.g), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = []
    for which in (base, planar):
        # Projection of the links' inertial terms (ddq = 0) on the joints: link 1 moves with
        # q1 only; link 2 with q1 (about O) and q2 (about joint 2).
        terms = _link_terms(q, dq, (0.0, 0.0), p, which)
        (r1, f1, h1), (r2, f2, h2) = terms
        p2 = _scale(p.l1, (-math.sin(q[0]), 0.0, -math.cos(q[0])))   # joint 2 from O
        m1 = _add(cross(r1, f1), h1, cross(r2, f2), h2)[1]            # about joint 1 (y)
        rel = (r2[0] - p2[0], r2[1] - p2[1], r2[2] - p2[2])
        m2 = _add(cross(rel, f2), h2)[1]                                # about joint 2 (y)
        out.append((m1, m2))
    # What the planar model already holds (its C dq + G) is removed; the rest goes to the
    # right-hand side.
    return (out[1][0] - out[0][0], out[1][1] - out[0][1])


def reaction_wrench_vector(q, dq, ddq, p, base: Base, tau_ext=(0.0, 0.0)):
    """The force and the moment about ``O`` the arm exerts on the body (body coordinates),
    by the vector algebra of the module docstring (the reference :func:`reaction_wrench` is
    checked against).

    Parameters
    ----------
    q, dq, ddq : (float, float)
        Joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
    p : ArmParameters
    base : Base
        ``(g_b, a_O, w, dw)`` in body coordinates.
    tau_ext : (float, float)
        The external load torques of eq. (11) (left-hand side): the environment's torques
        on the links, which the body does not carry.

    Returns
    -------
    force : (float, float, float)
        N, on the body, at ``O``.
    moment : (float, float, float)
        N.m, on the body, about ``O``.
    """
    terms = _link_terms(q, dq, ddq, p, base)
    force = _scale(-1.0, _add(*(f for _, f, _ in terms)))
    moment = _add(*(_add(cross(r, f), h) for r, f, h in terms))
    # The environment's torques on the links (-tau_ext1 in total about y) are not the body's.
    moment = (-moment[0], -(moment[1] + tau_ext[0]), -moment[2])
    return force, moment


#: A base at rest, level, in the arm's default gravity (fill in ``g``): for tests.
BASE_AT_REST: Base = ((0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


# ---------------------------------------------------------------------------------------
# The same two functions written out in scalars for the planar arm (r, dr, ddr and the
# links' directions have no y component), for the FMU's inner loop: ``base_forces`` runs at
# every Runge-Kutta stage. With r = (rx, 0, rz), dr = (vx, 0, vz) and the base's
# (w, dw), each term of the vector forms reduces to a few products; a slender rod's
# ``dH = I [dW - d (d . dW)] - I k (W x d)`` with ``k = d . W``.


def _link_states(q, dq, ddq, p):
    """Per link ``(rx, rz, vx, vz, ax, az, dx, dz, dth, ddth)`` in body coordinates from O."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    w1, w12 = dq[0], dq[0] + dq[1]
    a1, a12 = ddq[0], ddq[0] + ddq[1]
    lc1, l1, lc2 = p.lc1, p.l1, p.lc2
    # r = l d, d = (-sin th, 0, -cos th); dr = l dth (-cos th, 0, sin th);
    # ddr = l ddth (-cos th, 0, sin th) + l dth^2 (sin th, 0, cos th)
    link1 = (-lc1 * s1, -lc1 * c1, -lc1 * w1 * c1, lc1 * w1 * s1,
             lc1 * (-a1 * c1 + w1 * w1 * s1), lc1 * (a1 * s1 + w1 * w1 * c1),
             -s1, -c1, w1, a1)
    link2 = (-l1 * s1 - lc2 * s12, -l1 * c1 - lc2 * c12,
             -l1 * w1 * c1 - lc2 * w12 * c12, l1 * w1 * s1 + lc2 * w12 * s12,
             l1 * (-a1 * c1 + w1 * w1 * s1) + lc2 * (-a12 * c12 + w12 * w12 * s12),
             l1 * (a1 * s1 + w1 * w1 * c1) + lc2 * (a12 * s12 + w12 * w12 * c12),
             -s12, -c12, w12, a12)
    return link1, link2


def base_forces(q, dq, p, base: Base) -> Tuple[float, float]:
    """Generalized forces (N.m) a moving base puts on the joints, beside the planar model.

    The planar model (:func:`cam_cosim_fmus.models.cable_manipulator.accelerations`) holds
    ``M ddq + C dq + G(g) = tau``, the base at rest under gravity ``g`` along body -z. On a
    moving base the joints' equations are ``M ddq + C dq + G(g) = tau + base_forces``, where
    ``base_forces`` is everything else of the Newton-Euler projection: the apparent gravity
    ``g_b - a_O`` against ``(0, 0, -g)``, the base's rotation (``dw``, centrifugal, Coriolis)
    and the links' gyroscopic moments. It does not depend on ``ddq``. Zero when the base
    is at rest and level (``base = BASE_AT_REST`` with ``g_b = (0, 0, -p.g)``).

    Parameters
    ----------
    q, dq : (float, float)
        Joint angles (rad) and rates (rad/s).
    p : ArmParameters
    base : Base
        ``(g_b, a_O, w, dw)`` in body coordinates.

    Returns
    -------
    (float, float)
    """
    (gx, _, gz), (aox, _, aoz), (wx, wy, wz), (_, dwy, _) = base
    # What differs from the planar model: the apparent gravity...
    ex, ez = aox - gx, aoz - gz - p.g
    wxx, wyy, wzz, wxz = wx * wx, wy * wy, wz * wz, wx * wz
    terms = []
    links = _link_states(q, dq, (0.0, 0.0), p)
    for rx, rz, vx, vz, _, _, dx, dz, _, _ in links:
        # ...plus dw x r, w x (w x r) and 2 w x dr (x and z components)
        fx = ex + dwy * rz - (wyy + wzz) * rx + wxz * rz + 2.0 * wy * vz
        fz = ez - dwy * rx + wxz * rx - (wxx + wyy) * rz - 2.0 * wy * vx
        k = dx * wx + dz * wz
        terms.append((fx, fz, dwy + k * (wx * dz - wz * dx)))
    (f1x, f1z, h1), (f2x, f2z, h2) = terms
    (r1x, r1z, *_), (r2x, r2z, *_) = links
    m1, m2, i1, i2 = p.m1, p.m2, p.I1, p.I2
    q1 = m1 * (r1z * f1x - r1x * f1z) + i1 * h1 + m2 * (r2z * f2x - r2x * f2z) + i2 * h2
    # Link 2 about joint 2: rho = r2 - l1 d1 = lc2 d12.
    rho_x, rho_z = r2x + p.l1 * math.sin(q[0]), r2z + p.l1 * math.cos(q[0])
    q2 = m2 * (rho_z * f2x - rho_x * f2z) + i2 * h2
    return (-q1, -q2)


def reaction_wrench(q, dq, ddq, p, base: Base, tau_ext=(0.0, 0.0)):
    """The force and the moment about ``O`` the arm exerts on the body (body coordinates).

    Minus the links' momentum balance: ``F = -sum m_i (A_i - g_b)`` and
    ``T = -(sum r_i x m_i (A_i - g_b) + dH_i) - T_env``, ``T_env = -tau_ext1`` about y
    being the environment's torque on the links, which the body does not carry.

    Parameters
    ----------
    q, dq, ddq : (float, float)
        Joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
    p : ArmParameters
    base : Base
        ``(g_b, a_O, w, dw)`` in body coordinates.
    tau_ext : (float, float)
        The external load torques of eq. (11) (left-hand side): the environment's torques
        on the links, which the body does not carry.

    Returns
    -------
    force : (float, float, float)
        N, on the body, at ``O``.
    moment : (float, float, float)
        N.m, on the body, about ``O``.
    """
    (gx, gy, gz), (aox, aoy, aoz), (wx, wy, wz), (dwx, dwy, dwz) = base
    ex, ey, ez = aox - gx, aoy - gy, aoz - gz
    wxx, wyy, wzz = wx * wx, wy * wy, wz * wz
    fx_t = fy_t = fz_t = mx_t = my_t = mz_t = 0.0
    for (rx, rz, vx, vz, ax, az, dx, dz, dth, ddth), m, inertia in zip(
            _link_states(q, dq, ddq, p), (p.m1, p.m2), (p.I1, p.I2)):
        # m (A - g_b): a_O - g_b + dw x r + w x (w x r) + 2 w x dr + ddr
        fx = m * (ex + dwy * rz - (wyy + wzz) * rx + wx * wz * rz + 2.0 * wy * vz + ax)
        fy = m * (ey + dwz * rx - dwx * rz + wy * (wz * rz + wx * rx)
                  + 2.0 * (wz * vx - wx * vz))
        fz = m * (ez - dwy * rx + wx * wz * rx - (wxx + wyy) * rz - 2.0 * wy * vx + az)
        # dH of the rod: W = w + dth y, dW = dw + ddth y + w x (dth y)
        big_wy = wy + dth
        dwx_l, dwy_l, dwz_l = dwx - wz * dth, dwy + ddth, dwz + wx * dth
        kd = dx * dwx_l + dz * dwz_l
        k = dx * wx + dz * wz
        hx = inertia * (dwx_l - dx * kd - k * big_wy * dz)
        hy = inertia * (dwy_l - k * (wz * dx - wx * dz))
        hz = inertia * (dwz_l - dz * kd + k * big_wy * dx)
        fx_t += fx
        fy_t += fy
        fz_t += fz
        # r x f with r = (rx, 0, rz)
        mx_t += -rz * fy + hx
        my_t += rz * fx - rx * fz + hy
        mz_t += rx * fy + hz
    return (-fx_t, -fy_t, -fz_t), (-mx_t, -(my_t + tau_ext[0]), -mz_t)
