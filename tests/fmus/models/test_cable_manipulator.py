"""Physics checks of the cable-driven arm model (cam_cosim_fmus.models.cable_manipulator)."""

from __future__ import annotations

import dataclasses
import math
import random
from pathlib import Path

import numpy as np
import pytest

from cam_cosim_fmus.models import cable_manipulator as cm
from cam_cosim_fmus.models.integrators import substep_count

P = cm.DEFAULT_ARM
UNDAMPED = dataclasses.replace(P, D1=0.0, D2=0.0, Kd1=0.0, Kd2=0.0)


def _random_states(n, seed=1):
    rng = random.Random(seed)
    for _ in range(n):
        yield tuple(rng.uniform(-3.0, 3.0) for _ in range(8))


def _com_kinematics(q, dq, p):
    """COM positions and velocities (body x, z) from the geometry alone."""
    q1, q2 = q
    dq1, dq2 = dq
    q12, dq12 = q1 + q2, dq1 + dq2
    r1 = (-p.lc1 * math.sin(q1), -p.lc1 * math.cos(q1))
    v1 = (-p.lc1 * math.cos(q1) * dq1, p.lc1 * math.sin(q1) * dq1)
    r2 = (-p.l1 * math.sin(q1) - p.lc2 * math.sin(q12),
          -p.l1 * math.cos(q1) - p.lc2 * math.cos(q12))
    v2 = (-p.l1 * math.cos(q1) * dq1 - p.lc2 * math.cos(q12) * dq12,
          p.l1 * math.sin(q1) * dq1 + p.lc2 * math.sin(q12) * dq12)
    return r1, v1, r2, v2


def test_inertia_matrix_is_symmetric_positive_definite_and_matches_kinetic_energy():
    for x in _random_states(200):
        q, dq = (x[0], x[1]), (x[2], x[3])
        (m11, m12), (m21, m22) = cm.inertia_matrix(q, P)
        assert m12 == m21
        assert m11 > 0.0 and m11 * m22 - m12 * m21 > 0.0
        # Kinetic energy from the COM velocities and link spins, independently of M.
        _, v1, _, v2 = _com_kinematics(q, dq, P)
        t_geom = 0.5 * (P.m1 * (v1[0] ** 2 + v1[1] ** 2) + P.I1 * dq[0] ** 2
                        + P.m2 * (v2[0] ** 2 + v2[1] ** 2) + P.I2 * (dq[0] + dq[1]) ** 2)
        t_m = 0.5 * (m11 * dq[0] ** 2 + 2.0 * m12 * dq[0] * dq[1] + m22 * dq[1] ** 2)
        assert t_m == pytest.approx(t_geom, rel=1e-12, abs=1e-15)


def test_dM_dt_minus_2C_is_skew_symmetric():
    eps = 1e-6
    for x in _random_states(200, seed=2):
        q, dq = (x[0], x[1]), (x[2], x[3])
        plus = cm.inertia_matrix((q[0] + eps * dq[0], q[1] + eps * dq[1]), P)
        minus = cm.inertia_matrix((q[0] - eps * dq[0], q[1] - eps * dq[1]), P)
        dm = [[(plus[i][j] - minus[i][j]) / (2 * eps) for j in range(2)] for i in range(2)]
        c = cm.coriolis_matrix(q, dq, P)
        n = [[dm[i][j] - 2.0 * c[i][j] for j in range(2)] for i in range(2)]
        scale = max(1e-12, max(abs(v) for row in dm for v in row))
        for i in range(2):
            for j in range(2):
                assert abs(n[i][j] + n[j][i]) <= 1e-7 * scale


def test_gravity_is_the_gradient_of_the_potential_energy_and_restoring():
    def potential(q):
        r1, _, r2, _ = _com_kinematics(q, (0.0, 0.0), P)
        return P.g * (P.m1 * r1[1] + P.m2 * r2[1])

    eps = 1e-6
    for x in _random_states(100, seed=3):
        q = (x[0], x[1])
        g = cm.gravity_vector(q, P)
        d1 = (potential((q[0] + eps, q[1])) - potential((q[0] - eps, q[1]))) / (2 * eps)
        d2 = (potential((q[0], q[1] + eps)) - potential((q[0], q[1] - eps))) / (2 * eps)
        assert g[0] == pytest.approx(d1, abs=1e-8)
        assert g[1] == pytest.approx(d2, abs=1e-8)
    # Hanging straight down is the bottom of the potential: small positive angles give a
    # positive G, which on the left-hand side of eq. (11) accelerates the links back.
    g1, g2 = cm.gravity_vector((0.1, 0.05), P)
    assert g1 > 0.0 and g2 > 0.0


def test_energy_rate_equals_power_of_inputs_and_dampers():
    """dE/dt along the vector field equals u.dqm - tau_ext.dq - dissipation, eq. (11)-(12)."""
    rng = random.Random(4)
    eps = 1e-6
    for _ in range(200):
        q1, q2 = rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0)
        # Cable twists of a few degrees: what loads up to u_max produce (5/40 rad at most).
        x = (q1, q2, rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0),
             q1 + rng.uniform(-0.1, 0.1), q2 + rng.uniform(-0.1, 0.1),
             rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0))
        u = (rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0))
        tau = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
        f = cm.derivatives(x, u, tau, P)
        e_plus = cm.energy(tuple(a + eps * b for a, b in zip(x, f)), P)
        e_minus = cm.energy(tuple(a - eps * b for a, b in zip(x, f)), P)
        de_dt = (e_plus - e_minus) / (2 * eps)
        assert de_dt == pytest.approx(cm.power(x, u, tau, P), rel=1e-6, abs=1e-6)


def _swinging():
    rest = cm.equilibrium_state(0.8, -0.5, UNDAMPED)
    return (rest[0], rest[1], 2.0, -3.0, rest[4], rest[5], 2.0, -3.0)


@pytest.mark.parametrize("x0, h_max, bound", [
    # Links swinging from q = (0.8, -0.5) rad at (2, -3) rad/s with the cables carrying
    # gravity, at the default internal step: the energy is mostly in the links' motion and
    # the cables vibrate a little. Measured relative drift over 5 s: 2e-8.
    (_swinging(), None, 1e-6),
    # Cables twisted by 0.2-0.3 rad (cable torques ~25 N.m, beyond any real load): the
    # 81 Hz mode holds most of the energy. Measured at 0.25 ms: 9e-5 (at 0.5 ms: 4e-3).
    ((0.8, -0.5, 0.5, -1.0, 0.6, -0.2, 0.0, 0.0), 2.5e-4, 3e-4),
], ids=["swinging-default-step", "twisted-cables-0.25ms"])
def test_undamped_unforced_arm_conserves_energy(x0, h_max, bound):
    p = UNDAMPED if h_max is None else dataclasses.replace(UNDAMPED, h_max=h_max)
    e0 = cm.energy(x0, p)
    x = x0
    worst = 0.0
    for _ in range(5000):  # 5 s at 1 ms
        x, _ = cm.step(x, 0.0, 0.0, 0.0, 0.0, 1e-3, p)
        worst = max(worst, abs(cm.energy(x, p) - e0))
    assert worst / e0 < bound


def test_rk4_converges_with_fourth_order():
    x0 = (0.8, -0.5, 0.5, -1.0, 0.75, -0.45, 0.0, 0.0)

    def final(h_max):
        p = dataclasses.replace(P, h_max=h_max)
        x = x0
        for _ in range(100):  # 0.2 s in 2 ms communication steps
            x, _ = cm.step(x, 1.0, -0.5, 0.3, 0.0, 2e-3, p)
        return np.array(x)

    ref = final(1e-5)
    e1 = np.max(np.abs(final(1e-3) - ref))
    e2 = np.max(np.abs(final(5e-4) - ref))
    assert e1 / e2 > 12.0  # 16 for an exact fourth-order method


def test_static_cable_deflection_is_gravity_over_stiffness():
    q0 = (0.6, 0.4)
    g = cm.gravity_vector(q0, P)
    # The documented initial state is an equilibrium when the motors supply u = G(q0).
    f = cm.derivatives(cm.equilibrium_state(*q0, P), g, (0.0, 0.0), P)
    assert max(abs(v) for v in f) < 1e-12
    # Start with untwisted cables, hold u = G(q0): the links sag until the cables carry the
    # weight, then everything settles with qm - q = G(q) / Ks.
    x = (q0[0], q0[1], 0.0, 0.0, q0[0], q0[1], 0.0, 0.0)
    for _ in range(20000):  # 20 s
        x, _ = cm.step(x, g[0], g[1], 0.0, 0.0, 1e-3, P)
    q = (x[0], x[1])
    g_final = cm.gravity_vector(q, P)
    assert x[4] - x[0] == pytest.approx(g_final[0] / P.Ks1, rel=1e-6)
    assert x[5] - x[1] == pytest.approx(g_final[1] / P.Ks2, rel=1e-6)
    assert max(abs(v) for v in (x[2], x[3], x[6], x[7])) < 1e-7
    assert q == pytest.approx(q0, abs=1e-6)


def _modes(p):
    mass, stiff = (np.array(a) for a in cm.linearized_matrices(0.0, 0.0, p))
    w2, vec = np.linalg.eig(np.linalg.solve(mass, stiff))
    order = np.argsort(w2.real)
    return np.sqrt(w2.real[order]), vec.real[:, order], mass


def _measured_frequency(p, mode):
    """Excite one linear mode of the undamped arm and time its zero crossings (rad/s)."""
    omega, vec, mass = _modes(p)
    shape = vec[:, mode] * 1e-4 / np.max(np.abs(vec[:, mode]))
    x = (shape[0], shape[1], 0.0, 0.0, shape[2], shape[3], 0.0, 0.0)
    h = 2.0 * math.pi / omega[mode] / 200.0  # 200 samples per period
    weights = mass @ vec[:, mode]  # modal coordinate = weights . (q1, q2, qm1, qm2)
    crossings = []
    prev = float(weights @ shape)
    for k in range(1, 4001):  # 20 periods
        x, _ = cm.step(x, 0.0, 0.0, 0.0, 0.0, h, p)
        cur = float(weights @ np.array((x[0], x[1], x[4], x[5])))
        if (prev > 0.0) != (cur > 0.0):
            crossings.append((k - 1 + prev / (prev - cur)) * h)
        prev = cur
    period = 2.0 * (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    return 2.0 * math.pi / period, omega[mode]


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_linearized_mode_frequencies_match_the_nonlinear_model(mode):
    measured, predicted = _measured_frequency(UNDAMPED, mode)
    assert measured == pytest.approx(predicted, rel=2e-3)


def test_default_internal_step_resolves_the_fastest_cable_mode():
    omega, _, _ = _modes(P)
    # Documented design rule: h_max * omega_max <= 0.3 (RK4 is stable up to 2.8; at 0.3 its
    # frequency error is 7e-5 and its numerical damping ratio 2e-5).
    assert P.h_max * omega[-1] <= 0.3
    # At the default 1 ms communication step the FMU takes whole substeps of h_max.
    assert substep_count(1e-3, P.h_max) == 2


def test_substeps_are_equivalent_to_shorter_communication_steps():
    x0 = cm.equilibrium_state(0.3, -0.2, P)
    p = dataclasses.replace(P, h_max=1e-3)
    once, _ = cm.step(x0, 0.7, -0.2, 0.1, 0.0, 3e-3, p)
    thrice = x0
    for _ in range(3):
        thrice, _ = cm.step(thrice, 0.7, -0.2, 0.1, 0.0, 1e-3, p)
    assert once == pytest.approx(thrice, rel=1e-14, abs=1e-15)


def test_motor_torque_saturates_at_u_max():
    x0 = cm.equilibrium_state(0.0, 0.0, P)
    big, _ = cm.step(x0, 50.0, -50.0, 0.0, 0.0, 1e-3, P)
    limit, _ = cm.step(x0, P.u_max, -P.u_max, 0.0, 0.0, 1e-3, P)
    assert big == limit
    inside, _ = cm.step(x0, 0.5 * P.u_max, 0.0, 0.0, 0.0, 1e-3, P)
    assert inside != limit


def test_tau_ext_opposes_positive_motion_and_u_drives_it():
    x0 = cm.equilibrium_state(0.0, 0.0, P)
    ddq1, ddq2, ddqm1, _ = cm.accelerations(x0, (0.0, 0.0), (0.5, 0.0), P)
    assert ddq1 < 0.0
    _, _, ddqm1, _ = cm.accelerations(x0, (0.5, 0.0), (0.0, 0.0), P)
    assert ddqm1 == pytest.approx(0.5 / P.J1)


def test_u_max_rejects_the_papers_disturbance_with_margin():
    """Case A adds N = 2 cos(pi t) N.m per joint; gravity needs at most G at horizontal."""
    g = cm.gravity_vector((0.5 * math.pi, 0.0), P)
    assert P.u_max > 2.0 + max(abs(v) for v in g)


@pytest.mark.parametrize("bad", [dict(m1=0.0), dict(lc1=0.3), dict(Ks2=-1.0),
                                 dict(h_max=0.0), dict(J1=float("nan"))])
def test_invalid_parameters_are_rejected(bad):
    with pytest.raises(ValueError):
        dataclasses.replace(P, **bad)


def test_end_effector_hangs_below_joint_1():
    x_ee, z_ee = cm.end_effector((0.0, 0.0), P)
    assert x_ee == 0.0 and z_ee == pytest.approx(-(P.l1 + P.l2))
    x_ee, _ = cm.end_effector((0.3, 0.0), P)
    assert x_ee < 0.0  # positive about +y swings the arm towards body -x


# --------------------------------------------------------------------------- rigid joints
RIGID = dataclasses.replace(P, rigid=True)
RIGID_UNDAMPED = dataclasses.replace(RIGID, D1=0.0, D2=0.0)


def test_rigid_energy_rate_equals_power_of_inputs_and_motor_damping():
    """eq. (13): dE/dt = u.dq - tau_ext.dq - D dq^2, with E holding the motor inertia."""
    rng = random.Random(5)
    eps = 1e-6
    for _ in range(200):
        q1, q2, w1, w2 = (rng.uniform(-3.0, 3.0) for _ in range(4))
        x = (q1, q2, w1, w2, q1, q2, w1, w2)
        u = (rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0))
        tau = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
        f = cm.derivatives(x, u, tau, RIGID)
        assert f[6:] == f[2:4]   # the motors turn with the links
        plus = cm.energy(tuple(a + eps * b for a, b in zip(x, f)), RIGID)
        minus = cm.energy(tuple(a - eps * b for a, b in zip(x, f)), RIGID)
        assert (plus - minus) / (2 * eps) == pytest.approx(cm.power(x, u, tau, RIGID),
                                                           rel=1e-6, abs=1e-6)


def test_rigid_undamped_unforced_arm_conserves_energy():
    x = (0.8, -0.5, 2.0, -3.0, 0.8, -0.5, 2.0, -3.0)
    e0 = cm.energy(x, RIGID_UNDAMPED)
    worst = 0.0
    for _ in range(5000):   # 5 s at 1 ms
        x, _ = cm.step(x, 0.0, 0.0, 0.0, 0.0, 1e-3, RIGID_UNDAMPED)
        assert x[4:6] == x[0:2] and x[6:] == x[2:4]
        worst = max(worst, abs(cm.energy(x, RIGID_UNDAMPED) - e0))
    assert worst / e0 < 1e-9   # measured 3e-14


def test_rigid_step_is_eq_13_integrated():
    """One small step agrees with (M + J) ddq = u - D dq - C dq - G - tau_ext solved directly."""
    q, dq, u, te = (0.4, 0.9), (1.0, -2.0), (1.2, -0.7), (0.3, -0.1)
    (m11, m12), (_, m22) = cm.inertia_matrix(q, RIGID)
    mj = np.array([[m11 + RIGID.J1, m12], [m12, m22 + RIGID.J2]])
    c = np.array(cm.coriolis_matrix(q, dq, RIGID)) @ np.array(dq)
    rhs = (np.array(u) - np.array([RIGID.D1, RIGID.D2]) * np.array(dq) - c
           - np.array(cm.gravity_vector(q, RIGID)) - np.array(te))
    np.testing.assert_allclose(cm.rigid_accelerations(q, dq, u, te, RIGID),
                               np.linalg.solve(mj, rhs), rtol=1e-12)
    x = (*q, *dq, *q, *dq)
    assert cm.accelerations(x, u, te, RIGID) == (*cm.rigid_accelerations(q, dq, u, te, RIGID),
                                                 *cm.rigid_accelerations(q, dq, u, te, RIGID))


def _trajectory(p, seconds=0.4, h=1e-3):
    """Link angles under a torque profile from rest at q = (0.3, -0.2)."""
    x = cm.equilibrium_state(0.3, -0.2, p)
    out = []
    for k in range(int(round(seconds / h))):
        t = k * h
        x, _ = cm.step(x, 1.5 * math.sin(7 * t), -0.8 * math.cos(5 * t), 0.2, 0.0, h, p)
        out.append(x[:2])
    return np.array(out)


def test_the_flexible_arm_converges_to_the_rigid_one_as_the_cables_stiffen():
    rigid = _trajectory(RIGID)
    errors = []
    for factor in (1.0, 10.0, 100.0, 1000.0):
        # Stiffer cables, the same damping ratio (Kd ~ sqrt(Ks)), an internal step that
        # resolves the faster cable mode (omega ~ sqrt(Ks)).
        stiff = dataclasses.replace(P, Ks1=P.Ks1 * factor, Ks2=P.Ks2 * factor,
                                    Kd1=P.Kd1 * math.sqrt(factor),
                                    Kd2=P.Kd2 * math.sqrt(factor),
                                    h_max=P.h_max / math.sqrt(factor))
        errors.append(float(np.max(np.abs(_trajectory(stiff) - rigid))))
    # The gap shrinks about as 1/Ks (the cable's static twist is torque / Ks).
    assert errors[0] > errors[1] > errors[2] > errors[3]
    for a, b in zip(errors, errors[1:]):
        assert a / b > 5.0
    assert errors[-1] < 1e-5   # measured 2.6e-3, 2.6e-4, 2.6e-5, 2.6e-6 rad


# ------------------------------------------------------------ motor-side load torque tau_m
def _hold(x, u, steps, tau_ext=(0.0, 0.0), tau_m=(0.0, 0.0), p=P, h=1e-3):
    """``steps`` steps of ``h`` with constant inputs; the states after each step."""
    out = []
    for _ in range(steps):
        x, _ = cm.step(x, u[0], u[1], tau_ext[0], tau_ext[1], h, p, tau_m=tau_m)
        out.append(x)
    return np.array(out)


def test_motor_side_torque_settles_like_a_reduced_u_but_acts_through_the_cable():
    """eq. (12): tau_m is subtracted from u. At equilibrium (links held by u = G(q0)) a
    constant tau_m deflects the links as much as the same torque on the link side, eq. (11)
    (statics: G(q) = u - tau_m - tau_ext), but the cable carries u - tau_m instead of u, and
    the transient differs: a link-side load accelerates the links at once, a motor-side one
    only the motors, the links following through the cable."""
    q0 = (0.6, 0.4)
    g0 = cm.gravity_vector(q0, P)
    x0 = cm.equilibrium_state(*q0, P)
    t = (0.05, 0.02)   # G(q) = G(q0) - t has a solution near q0 (|G2| < m2 lc2 g)
    motor = _hold(x0, g0, 20000, tau_m=t)                      # 20 s: the sag settles
    # The same torque subtracted from u (inside the limits): the same numbers, bit for bit.
    assert np.array_equal(motor[:2000], _hold(x0, (g0[0] - t[0], g0[1] - t[1]), 2000))
    link = _hold(x0, g0, 20000, tau_ext=t)
    # Both settle at rest where G(q) = G(q0) - t, q away from q0.
    for end, twist in ((motor[-1], (0.0, 0.0)), (link[-1], t)):
        q = (end[0], end[1])
        g = cm.gravity_vector(q, P)
        assert g == pytest.approx((g0[0] - t[0], g0[1] - t[1]), abs=1e-8)
        assert max(abs(v) for v in (end[2], end[3], end[6], end[7])) < 1e-7
        # The cable twist carries G(q) (motor side) or G(q) + tau_ext (link side).
        assert end[4] - end[0] == pytest.approx((g[0] + twist[0]) / P.Ks1, rel=1e-6)
        assert end[5] - end[1] == pytest.approx((g[1] + twist[1]) / P.Ks2, rel=1e-6)
    assert motor[-1][:2] == pytest.approx(link[-1][:2], abs=1e-9)   # measured 5e-12 rad
    assert min(abs(motor[-1][0] - q0[0]), abs(motor[-1][1] - q0[1])) > 0.1    # a real sag
    # The transients differ: at the instant the load is applied the motor-side torque
    # leaves the links' accelerations unchanged and decelerates the motors by t / J.
    a0 = cm.accelerations(x0, g0, (0.0, 0.0), P)
    am = cm.accelerations(x0, g0, (0.0, 0.0), P, tau_m=t)
    al = cm.accelerations(x0, g0, t, P)
    assert am[:2] == a0[:2] and al[:2] != a0[:2]
    assert am[2] - a0[2] == pytest.approx(-t[0] / P.J1)
    assert am[3] - a0[3] == pytest.approx(-t[1] / P.J2)
    assert al[2:] == a0[2:]
    # ... and over the first 0.1 s the link angles differ (measured 4.8e-4 rad: the stiff
    # cable passes the motor-side load on within a few ms of its 81 Hz mode).
    early = np.max(np.abs(motor[:100, :2] - link[:100, :2]))
    assert early > 1e-4


def test_motor_side_torque_is_applied_after_the_saturation():
    x0 = cm.equilibrium_state(0.3, -0.2, P)
    t = (1.0, -0.5)
    for p in (P, RIGID):
        loaded = cm.accelerations(x0 if p is P else cm.equilibrium_state(0.3, -0.2, p),
                                  (50.0, -50.0), (0.0, 0.0), p, tau_m=t)
        reduced = cm.accelerations(x0 if p is P else cm.equilibrium_state(0.3, -0.2, p),
                                   (p.u_max - t[0], -p.u_max - t[1]), (0.0, 0.0), p)
        assert loaded == reduced
        stepped, _ = cm.step(x0, 50.0, -50.0, 0.0, 0.0, 1e-3, p, tau_m=t)
        assert stepped == cm.step(x0, p.u_max - t[0], -p.u_max - t[1], 0.0, 0.0, 1e-3, p)[0]


def test_rigid_motor_side_and_link_side_torques_are_the_same():
    """eq. (13): motor and link are one body, so tau_m acts as tau_ext does (up to the
    rounding of a different order of the same subtractions)."""
    rng = random.Random(8)
    for _ in range(200):
        q = (rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0))
        dq = (rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0))
        u = (rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0))
        t = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
        motor = cm.rigid_accelerations(q, dq, u, (0.0, 0.0), RIGID, tau_m=t)
        link = cm.rigid_accelerations(q, dq, u, t, RIGID)
        assert motor == pytest.approx(link, rel=1e-12, abs=1e-12)
        x = (*q, *dq, *q, *dq)
        assert cm.accelerations(x, u, (0.0, 0.0), RIGID, tau_m=t) == (*motor, *motor)
    x = cm.equilibrium_state(0.3, -0.2, RIGID)
    np.testing.assert_allclose(_hold(x, (0.4, -0.3), 500, tau_m=(0.2, 0.1), p=RIGID),
                               _hold(x, (0.4, -0.3), 500, tau_ext=(0.2, 0.1), p=RIGID),
                               rtol=1e-10, atol=1e-12)


def test_energy_rate_with_a_motor_side_torque():
    """dE/dt = (u - tau_m).dqm - tau_ext.dq - dissipation, flexible and rigid."""
    rng = random.Random(9)
    eps = 1e-6
    for p in (P, RIGID):
        for _ in range(100):
            q1, q2 = rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0)
            w1, w2 = rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)
            x = ((q1, q2, w1, w2, q1, q2, w1, w2) if p.rigid else
                 (q1, q2, w1, w2, q1 + rng.uniform(-0.1, 0.1), q2 + rng.uniform(-0.1, 0.1),
                  rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)))
            u = (rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 4.0))
            tau = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
            tau_m = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
            f = cm.derivatives(x, u, tau, p, tau_m=tau_m)
            plus = cm.energy(tuple(a + eps * b for a, b in zip(x, f)), p)
            minus = cm.energy(tuple(a - eps * b for a, b in zip(x, f)), p)
            assert (plus - minus) / (2 * eps) == pytest.approx(
                cm.power(x, u, tau, p, tau_m=tau_m), rel=1e-6, abs=1e-6)


def test_zero_motor_side_torque_is_bit_identical_to_none():
    rng = random.Random(10)
    base = ((0.5, -0.3, -9.7), (1.0, 0.4, -0.6), (0.3, -0.8, 0.2), (2.0, -1.0, 0.5))
    zero = (0.0, 0.0)
    for p in (P, RIGID):
        for x in _random_states(50, seed=11):
            if p.rigid:
                x = (*x[:4], *x[:4])
            u = (rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0))
            te = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
            assert cm.accelerations(x, u, te, p, tau_m=zero) == cm.accelerations(x, u, te, p)
            assert (cm.accelerations(x, u, te, p, base, tau_m=zero)
                    == cm.accelerations(x, u, te, p, base))
            assert cm.derivatives(x, u, te, p, tau_m=zero) == cm.derivatives(x, u, te, p)
            assert cm.power(x, u, te, p, tau_m=zero) == cm.power(x, u, te, p)
            assert (cm.rigid_accelerations(x[:2], x[2:4], u, te, p, tau_m=zero)
                    == cm.rigid_accelerations(x[:2], x[2:4], u, te, p))
            for b in (None, base):
                assert (cm.step(x, *u, *te, 2e-3, p, base=b, tau_m=zero)
                        == cm.step(x, *u, *te, 2e-3, p, base=b))


def test_the_cable_modes_table_of_models_md_is_what_the_script_prints(capsys):
    """docs/models.md gives the cable modes at each case's hold; they are the damped
    eigenvalues of the linearised arm that docs/data/cable_modes/cable_modes.py prints."""
    import runpy
    root = Path(__file__).resolve().parents[3]
    script = runpy.run_path(str(root / "docs" / "data" / "cable_modes" / "cable_modes.py"))
    (w1, _, z1), (w2, _, _) = script["cable_modes"](math.radians(45), math.radians(45))
    assert w1 == pytest.approx(137.3, abs=0.05) and z1 == pytest.approx(0.18, abs=0.005)
    assert w2 == pytest.approx(383.4, abs=0.05)
    # at q = 0 the table's cable modes are modes 3 and 4 of the undamped arm above
    omega, _, _ = _modes(cm.DEFAULT_ARM)
    (a, _, _), (b, _, _) = script["cable_modes"](0.0, 0.0)
    assert (a, b) == pytest.approx((omega[2], omega[3]))
    script["main"]()
    printed = capsys.readouterr().out.splitlines()[2:]
    text = (root / "docs" / "models.md").read_text()
    for line in printed:
        label, first, second = (c.strip() for c in line.strip("|").split("|"))
        cells = [c.replace("zeta", "ζ") for c in (first, second)]
        assert all(c in text for c in cells), line
