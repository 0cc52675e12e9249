"""Physics checks of the quadrotor plant and its mixer (cam_cosim_fmus.models.quadrotor)."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from cam_cosim_fmus.models import quadrotor as qd

P = qd.DEFAULT_QUADROTOR
IDEAL = dataclasses.replace(P, tau_rotor=0.0)
ZERO3 = (0.0, 0.0, 0.0)

# Rotor positions (body x, y) implied by the paper's eq. (8) signs, and spin directions
# (+1 counter-clockwise seen from above): 1 rear left, 2 rear right, 3 front right,
# 4 front left.
_D = P.l * math.sqrt(0.5)
ROTORS = ((-_D, _D, 1.0), (-_D, -_D, -1.0), (_D, -_D, 1.0), (_D, _D, -1.0))


def _fly(x, w, seconds, p=P, f_ext=ZERO3, m_ext=ZERO3, h=1e-3):
    for _ in range(int(round(seconds / h))):
        x = qd.step(x, w, f_ext, m_ext, h, p)
    return x


def _rotation(phi, theta, psi):
    """R_IB = Rz(psi) Ry(theta) Rx(phi), built from elementary rotations."""
    cx, sx = math.cos(phi), math.sin(phi)
    cy, sy = math.cos(theta), math.sin(theta)
    cz, sz = math.cos(psi), math.sin(psi)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def test_mixer_matches_rotor_geometry():
    """Torques of eq. (8) equal r_i x f_i plus the rotors' drag reactions."""
    rng = random.Random(1)
    for _ in range(50):
        w = [rng.uniform(0.0, P.w_max) for _ in range(4)]
        u1, u2, u3, u4 = qd.mixer(*w, P.k_t, P.k_m, P.l)
        torque = np.zeros(3)
        for (rx, ry, spin), wi in zip(ROTORS, w):
            f = P.k_t * wi * wi
            torque += np.cross([rx, ry, 0.0], [0.0, 0.0, f])
            # The air drags a rotor against its spin; the motor holding it up to speed
            # pushes the body the other way: -spin * k_m w^2 about body z.
            torque[2] += -spin * P.k_m * wi * wi
        assert u1 == pytest.approx(P.k_t * sum(v * v for v in w))
        assert (u2, u3, u4) == pytest.approx(tuple(torque), abs=1e-12)


def test_inverse_mixer_inverts_the_mixer():
    rng = random.Random(2)
    for _ in range(200):
        w = tuple(rng.uniform(P.w_min, P.w_max) for _ in range(4))
        u = qd.mixer(*w, P.k_t, P.k_m, P.l)
        back = qd.inverse_mixer(*u, P.k_t, P.k_m, P.l, P.w_min, P.w_max)
        assert back == pytest.approx(w, rel=1e-9, abs=1e-6)
        assert qd.mixer(*back, P.k_t, P.k_m, P.l) == pytest.approx(u, rel=1e-9, abs=1e-12)


def test_inverse_mixer_saturates_yaw_first_then_thrust():
    wh = qd.hover_speed(P)
    u1 = 4.0 * P.k_t * wh * wh
    roll = 0.5
    # A yaw demand far beyond what the rotors can give: roll and thrust survive.
    w = qd.inverse_mixer(u1, roll, 0.0, 50.0, P.k_t, P.k_m, P.l, P.w_min, P.w_max)
    got = qd.mixer(*w, P.k_t, P.k_m, P.l)
    assert all(P.w_min <= v <= P.w_max for v in w)
    assert got[1] == pytest.approx(roll, rel=1e-9)
    assert got[0] == pytest.approx(u1, rel=1e-9)
    assert 0.0 < got[3] < 50.0
    # Thrust beyond the maximum: the collective gives way, the roll torque does not.
    w = qd.inverse_mixer(40.0, roll, 0.0, 0.0, P.k_t, P.k_m, P.l, P.w_min, P.w_max)
    got = qd.mixer(*w, P.k_t, P.k_m, P.l)
    assert max(w) == pytest.approx(P.w_max)
    assert got[1] == pytest.approx(roll, rel=1e-9)
    assert got[0] < 4.0 * P.k_t * P.w_max ** 2


@pytest.mark.parametrize("sweep", ["yaw", "thrust", "roll"])
def test_inverse_mixer_is_continuous_through_saturation(sweep):
    wh = qd.hover_speed(P)
    hover = 4.0 * P.k_t * wh * wh
    n = 4000
    prev = None
    worst = 0.0
    for i in range(n + 1):
        a = i / n
        u = {"yaw": (hover, 0.3, -0.2, 2.0 * a),
             "thrust": (40.0 * a, 0.3, -0.2, 0.2),
             "roll": (hover, 6.0 * a - 3.0, 0.1, 0.2)}[sweep]
        w = qd.inverse_mixer(*u, P.k_t, P.k_m, P.l, P.w_min, P.w_max)
        assert all(P.w_min <= v <= P.w_max for v in w)
        s = [v * v for v in w]  # the mixer is linear in the squared speeds
        if prev is not None:
            worst = max(worst, max(abs(b - a) for a, b in zip(prev, s)))
        prev = s
    # One sample moves an unsaturated squared speed by about 400 (rad/s)^2; each sweep
    # crosses the limits, where a jump would be of order 1e5.
    assert worst < 2000.0


def _exact_squared_speed_change(du):
    t = du[0] / P.k_t
    r = du[1] / (math.sqrt(0.5) * P.k_t * P.l)
    p = du[2] / (math.sqrt(0.5) * P.k_t * P.l)
    y = 0.25 * du[3] / P.k_m
    return max(abs(v) for v in (0.25 * (t + r + p) - y, 0.25 * (t - r + p) + y,
                                0.25 * (t - r - p) - y, 0.25 * (t + r - p) + y))


def test_inverse_mixer_is_lipschitz_on_random_sweeps_through_saturation():
    """Straight lines between random demands, most far outside what the rotors can do."""
    rng = random.Random(7)
    n = 500
    for _ in range(100):
        a = [rng.uniform(0, 35), rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 1)]
        b = [rng.uniform(0, 35), rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 1)]
        unsaturated = _exact_squared_speed_change([(y - x) / n for x, y in zip(a, b)])
        prev = None
        for i in range(n + 1):
            u = [x + (y - x) * i / n for x, y in zip(a, b)]
            s = [v * v for v in qd.inverse_mixer(*u, P.k_t, P.k_m, P.l, P.w_min, P.w_max)]
            if prev is not None:
                # Measured worst ratio 2.6; a jump would be a ratio of hundreds.
                assert max(abs(q - p) for p, q in zip(prev, s)) <= 4.0 * unsaturated
            prev = s


def test_hover_speed_balances_weight_and_holds_altitude():
    wh = qd.hover_speed(P)
    assert 4.0 * P.k_t * wh * wh == pytest.approx(P.m * P.g, rel=1e-12)
    x = _fly(qd.initial_state(z0=3.0, w0=(wh,) * 4, p=P), (wh,) * 4, 2.0)
    assert x[2] == pytest.approx(3.0, abs=1e-9)
    assert max(abs(v) for v in x[3:12]) < 1e-9


def test_airframe_lifts_the_arm_with_margin():
    """Iris rotors (1100 rad/s max) lift 1.5 kg + the arm with thrust/weight 1.4."""
    assert qd.thrust_to_weight(P) > 1.35
    assert qd.hover_speed(P) < 0.9 * P.w_max


def test_free_fall_without_thrust_then_rests_on_the_ground():
    x = qd.initial_state(z0=10.0, p=P)
    for k in range(1, 1001):
        x = qd.step(x, (0.0,) * 4, ZERO3, ZERO3, 1e-3, P)
        t = k * 1e-3
        assert x[2] == pytest.approx(10.0 - 0.5 * P.g * t * t, abs=1e-9)
        assert x[5] == pytest.approx(-P.g * t, abs=1e-9)
    x = _fly(x, (0.0,) * 4, 1.0)  # hits the ground after 1.43 s
    assert x[2] == 0.0 and x[5] == 0.0


def test_ground_holds_the_vehicle_until_thrust_exceeds_weight():
    wh = qd.hover_speed(P)
    x = _fly(qd.initial_state(p=IDEAL), (0.95 * wh, 0.9 * wh, 0.95 * wh, wh), 1.0, p=IDEAL)
    assert x[2] == 0.0 and max(abs(v) for v in x[3:12]) == 0.0
    w = 1.05 * wh
    x = _fly(qd.initial_state(p=IDEAL), (w,) * 4, 1.0, p=IDEAL)
    a = (4.0 * P.k_t * w * w - P.m * P.g) / P.m
    assert x[2] == pytest.approx(0.5 * a, rel=1e-9)


def test_yaw_torque_sign():
    """Clockwise rotors 2 and 4 faster: the body yaws counter-clockwise (+psi)."""
    wh = qd.hover_speed(IDEAL)
    d = 20.0
    w = (wh - d, wh + d, wh - d, wh + d)
    u = qd.mixer(*w, P.k_t, P.k_m, P.l)
    assert u[3] > 0.0 and abs(u[1]) < 1e-12 and abs(u[2]) < 1e-12
    x = _fly(qd.initial_state(z0=5.0, p=IDEAL), w, 0.5, p=IDEAL)
    assert x[11] == pytest.approx(u[3] / P.Izz * 0.5, rel=1e-9)
    assert x[8] > 0.0 and abs(x[6]) < 1e-9 and abs(x[7]) < 1e-9


def test_roll_and_pitch_signs_move_the_vehicle_the_right_way():
    wh = qd.hover_speed(IDEAL)
    d = 5.0
    # Rear rotors (1, 2) faster: nose down (+theta), thrust tilts to +x.
    x = _fly(qd.initial_state(z0=5.0, p=IDEAL), (wh + d, wh + d, wh - d, wh - d), 0.3,
             p=IDEAL)
    assert x[7] > 0.0 and x[3] > 0.0
    # Left rotors (1, 4) faster: roll right (+phi), thrust tilts to -y.
    x = _fly(qd.initial_state(z0=5.0, p=IDEAL), (wh + d, wh - d, wh - d, wh + d), 0.3,
             p=IDEAL)
    assert x[6] > 0.0 and x[4] < 0.0


def test_torque_free_rotation_conserves_inertial_angular_momentum_and_energy():
    """Full Euler equations + ZYX kinematics: R_IB I w is constant without torques."""
    p = dataclasses.replace(IDEAL, Ixx=0.029, Iyy=0.041, Izz=0.055)  # distinct axes
    x = list(qd.initial_state(z0=100.0, p=p))
    x[9:12] = [1.0, 0.5, 0.8]
    x = tuple(x)
    inertia = np.diag([p.Ixx, p.Iyy, p.Izz])

    def invariants(s):
        w = np.array(s[9:12])
        return _rotation(*s[6:9]) @ inertia @ w, 0.5 * w @ inertia @ w

    l0, e0 = invariants(x)
    # Free fall, no thrust, for 1 s (stays clear of theta = +-90 deg).
    x = _fly(x, (0.0,) * 4, 1.0, p=p)
    l1, e1 = invariants(x)
    assert abs(x[7]) < 1.2
    assert np.allclose(l1, l0, rtol=0, atol=1e-9)
    assert e1 == pytest.approx(e0, rel=1e-9)


def test_rotor_lag_is_first_order_with_tau_rotor():
    p = dataclasses.replace(P, tau_rotor=0.02)
    x = qd.initial_state(z0=50.0, p=p)
    x = _fly(x, (800.0,) * 4, 0.02, p=p)
    assert x[12] == pytest.approx(800.0 * (1.0 - math.exp(-1.0)), rel=1e-7)
    # Commands are limited to [w_min, w_max] before the lag.
    x = _fly(qd.initial_state(z0=50.0, p=p), (5000.0,) * 4, 0.5, p=p)
    assert x[12] == pytest.approx(P.w_max, rel=1e-9)


def test_external_force_and_torque_enter_in_their_frames():
    m_g = P.m * P.g
    # An external upward force equal to the weight holds the vehicle without thrust.
    x = _fly(qd.initial_state(z0=2.0, psi0=0.7, p=IDEAL), (0.0,) * 4, 1.0, p=IDEAL,
             f_ext=(1.0, -0.5, m_g))
    assert x[2] == pytest.approx(2.0, abs=1e-9)
    assert x[3] == pytest.approx(1.0 / P.m, rel=1e-9)      # inertial frame, whatever psi
    assert x[4] == pytest.approx(-0.5 / P.m, rel=1e-9)
    # A body-x torque rolls the vehicle, whatever its heading.
    x = _fly(qd.initial_state(z0=2.0, psi0=0.7, p=IDEAL), (0.0,) * 4, 0.1, p=IDEAL,
             f_ext=(0.0, 0.0, m_g), m_ext=(0.01, 0.0, 0.0))
    assert x[9] == pytest.approx(0.01 / P.Ixx * 0.1, rel=1e-9)
    assert x[6] > 0.0 and abs(x[7]) < 1e-12


def test_thrust_direction_is_the_third_column_of_eq_7():
    rng = random.Random(3)
    for _ in range(20):
        phi, theta, psi = (rng.uniform(-1.0, 1.0) for _ in range(3))
        x = qd.initial_state(z0=5.0, psi0=psi, p=IDEAL)
        x = x[:6] + (phi, theta, psi) + x[9:]
        w = (600.0,) * 4
        f = qd.derivatives(x[:12] + w, w, ZERO3, ZERO3, IDEAL)
        thrust = 4.0 * P.k_t * 600.0 ** 2
        expected = _rotation(phi, theta, psi) @ np.array([0.0, 0.0, thrust]) / P.m
        expected[2] -= P.g
        assert f[3:6] == pytest.approx(tuple(expected), abs=1e-12)


@pytest.mark.parametrize("bad", [dict(m=0.0), dict(w_min=2000.0), dict(tau_rotor=-0.1),
                                 dict(Ixx=float("inf"))])
def test_invalid_parameters_are_rejected(bad):
    with pytest.raises(ValueError):
        dataclasses.replace(P, **bad)


def test_cannot_start_below_ground():
    with pytest.raises(ValueError):
        qd.initial_state(z0=-0.1)
