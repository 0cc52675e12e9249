"""Closed-loop and unit checks of the autopilot and the flight reference.

The closed loops use the pure functions and reproduce a Jacobi co-simulation at 1 ms: in
each step the plant moves with the command computed from the previous step's
measurements (one step of delay, as with the FMUs).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from cam_cosim_fmus.models import autopilot as ap
from cam_cosim_fmus.models import flight_reference as fr
from cam_cosim_fmus.models import quadrotor as qd

H = 1e-3
A = ap.DEFAULT_AUTOPILOT
Q = qd.DEFAULT_QUADROTOR
R = fr.DEFAULT_FLIGHT_REFERENCE


def closed_loop(seconds, app=A, qp=Q, frp=R, f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)):
    """Return [(t, plant state, reference)] at every communication point after 0."""
    x = qd.initial_state(p=qp)
    s = ap.INITIAL_STATE
    s, w, _ = ap.autopilot_step(s, fr.flight_reference(0.0, frp), qd.outputs(x), 0.0, app)
    log = []
    for k in range(int(round(seconds / H))):
        t = k * H
        meas = qd.outputs(x)
        x = qd.step(x, w, f_ext, m_ext, H, qp)
        s, w, _ = ap.autopilot_step(s, fr.flight_reference(t, frp), meas, H, app)
        t_next = (k + 1) * H
        log.append((t_next, x, fr.flight_reference(t_next, frp)))
    return log


def test_takes_off_to_hover_and_holds():
    log = closed_loop(12.0)
    # On the ground until the reference leaves it (t_takeoff = 1 s).
    assert all(x[2] == 0.0 for t, x, _ in log if t < R.t_takeoff)
    # Tracks the 5 s quintic climb within 5 mm (measured 1.3 mm).
    assert max(abs(x[2] - r[2]) for _, x, r in log) < 5e-3
    # Holds z_hover within 1 mm from 2 s after the climb (measured 0.23 mm), no drift.
    late = [x for t, x, _ in log if t > R.t_takeoff + R.T_climb + 2.0]
    assert max(abs(x[2] - R.z_hover) for x in late) < 1e-3
    assert max(abs(v) for x in late for v in x[3:6]) < 1e-3


def test_holds_position_and_heading_against_disturbances_and_model_error():
    """Side force 1 N, body torques, an 8 % low mass estimate, x/y/yaw set-points."""
    frp = fr.FlightReferenceParameters(x_hold=0.5, y_hold=-0.3, psi_hold=0.5)
    app = dataclasses.replace(A, m_est=0.92 * Q.m)
    log = closed_loop(20.0, app=app, frp=frp, f_ext=(1.0, 0.5, 0.0),
                      m_ext=(0.02, -0.01, 0.005))
    # Tilt stays well inside tilt_max on the way (measured 0.29 rad for |phi| + |theta|).
    assert max(max(abs(x[6]), abs(x[7])) for _, x, _ in log) < A.tilt_max
    late = [x for t, x, _ in log if t > 15.0]
    # The integrators remove the steady errors (measured 6e-5 m and 2e-4 rad).
    assert max(abs(x[0] - 0.5) for x in late) < 2e-3
    assert max(abs(x[1] + 0.3) for x in late) < 2e-3
    assert max(abs(x[2] - 2.0) for x in late) < 2e-3
    assert max(abs(x[8] - 0.5) for x in late) < 2e-3


def test_hover_command_is_the_hover_speed_of_the_mass_estimate():
    meas = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ref = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0)
    s, w, info = ap.autopilot_step(ap.INITIAL_STATE, ref, meas, H, A)
    assert info[0] == pytest.approx(A.m_est * A.g, rel=1e-12)
    hover = qd.hover_speed(dataclasses.replace(Q, m=A.m_est, g=A.g))
    assert w == pytest.approx((hover,) * 4, rel=1e-12)
    assert s == ap.INITIAL_STATE  # no error, nothing integrated


def test_initialization_sample_does_not_integrate():
    meas = (0.1, -0.2, 1.0, 0.0, 0.0, 0.0, 0.01, 0.02, 0.1, 0.0, 0.0, 0.0)
    ref = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0)
    s, _, _ = ap.autopilot_step(ap.INITIAL_STATE, ref, meas, 0.0, A)
    assert s == ap.INITIAL_STATE
    s, _, _ = ap.autopilot_step(ap.INITIAL_STATE, ref, meas, H, A)
    assert s[2] == pytest.approx(1.0 * H)  # z error 1 m over 1 ms


def test_tilt_command_is_limited_and_points_towards_the_target():
    meas = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    _, _, info = ap.autopilot_step(ap.INITIAL_STATE, (50.0, 0.0, 2.0, 0.0, 0.0, 0.0),
                                   meas, H, A)
    assert info[5] == pytest.approx(A.tilt_max, rel=1e-12)  # +theta tilts thrust to +x
    _, _, info = ap.autopilot_step(ap.INITIAL_STATE, (0.0, 50.0, 2.0, 0.0, 0.0, 0.0),
                                   meas, H, A)
    assert info[4] == pytest.approx(-A.tilt_max, rel=1e-12)  # -phi tilts thrust to +y
    # With the vehicle yawed by 90 degrees, a target along +x needs a roll, not a pitch.
    meas_yawed = meas[:8] + (0.5 * math.pi,) + meas[9:]
    _, _, info = ap.autopilot_step(ap.INITIAL_STATE, (1.0, 0.0, 2.0, 0.5 * math.pi, 0.0, 0.0),
                                   meas_yawed, H, A)
    assert info[4] > 0.0 and abs(info[5]) < 1e-12


def test_yaw_error_takes_the_short_way_round():
    assert ap.wrap_angle(2.0 * math.pi - 0.1) == pytest.approx(-0.1)
    meas = (0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, -math.pi + 0.1, 0.0, 0.0, 0.0)
    _, _, info = ap.autopilot_step(ap.INITIAL_STATE, (0.0, 0.0, 2.0, math.pi - 0.1, 0.0, 0.0),
                                   meas, H, A)
    assert info[3] < 0.0  # the error is -0.2 rad, not +6.08 rad


def test_landed_vehicle_keeps_level_and_integrates_nothing():
    meas = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ref = (1.0, 1.0, 0.5, 1.0, 0.0, 0.0)
    s, _, info = ap.autopilot_step(ap.INITIAL_STATE, ref, meas, H, A)
    assert s == ap.INITIAL_STATE
    assert info[4] == 0.0 and info[5] == 0.0 and info[3] == 0.0
    assert info[0] > A.m_est * A.g  # but it climbs


def test_papers_table3_gains_do_not_fly_this_airframe():
    """Table 3 read as force/torque gains: the vehicle does not reach and hold z_hover."""
    ixx, izz, m = A.Ixx_est, A.Izz_est, A.m_est
    table3 = dict(kp_x=120 / m, ki_x=4 / m, kd_x=0.01 / m, kp_y=100 / m, ki_y=5 / m,
                  kd_y=0.01 / m, kp_z=320 / m, ki_z=1 / m, kd_z=0.001 / m,
                  kp_phi=10 / ixx, ki_phi=3 / ixx, kd_phi=0.001 / ixx,
                  kp_theta=10 / ixx, ki_theta=3 / ixx, kd_theta=0.001 / ixx,
                  kp_psi=60 / izz, ki_psi=1 / izz, kd_psi=0.001 / izz)
    log = closed_loop(10.0, app=dataclasses.replace(A, **table3), m_ext=(0.01, 0.0, 0.0))
    late = [x for t, x, _ in log if t > 8.0]
    assert max(abs(x[2] - R.z_hover) for x in late) > 0.5


# ---------------------------------------------------------------------------- reference
def test_flight_reference_climbs_smoothly_then_holds():
    p = fr.FlightReferenceParameters(x_hold=1.0, y_hold=-2.0, psi_hold=0.3, z_hover=3.0,
                                     t_takeoff=2.0, T_climb=4.0)
    assert fr.flight_reference(0.0, p) == (1.0, -2.0, 0.0, 0.3, 0.0, 0.0)
    assert fr.flight_reference(2.0, p)[2:] == (0.0, 0.3, 0.0, 0.0)
    assert fr.flight_reference(6.0, p)[2:] == (3.0, 0.3, 0.0, 0.0)
    assert fr.flight_reference(4.0, p)[2] == pytest.approx(1.5)  # symmetric climb
    eps = 1e-6
    prev = -1.0
    for i in range(1, 400):
        t = 2.0 + 4.0 * i / 400
        z, vz, az = (fr.flight_reference(t, p)[k] for k in (2, 4, 5))
        assert z > prev
        prev = z
        zp, vp = (fr.flight_reference(t + eps, p)[k] for k in (2, 4))
        zm, vm = (fr.flight_reference(t - eps, p)[k] for k in (2, 4))
        assert vz == pytest.approx((zp - zm) / (2 * eps), rel=1e-6, abs=1e-8)
        assert az == pytest.approx((vp - vm) / (2 * eps), rel=1e-5, abs=1e-6)


@pytest.mark.parametrize("bad", [dict(z_hover=-1.0), dict(T_climb=0.0),
                                 dict(t_takeoff=float("nan"))])
def test_flight_reference_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        dataclasses.replace(R, **bad)


@pytest.mark.parametrize("bad", [dict(kp_z=-1.0), dict(tilt_max=2.0), dict(m_est=0.0)])
def test_autopilot_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        dataclasses.replace(A, **bad)
