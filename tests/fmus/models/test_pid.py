"""Tests of the discrete joint PID (cam_cosim_fmus.models.pid)."""

import math

import numpy as np
import pytest
from scipy import signal

from cam_cosim_fmus.models.pid import pid_coefficients, pid_step


def _closed_loop(c, inertia, h, t_end, q_ref=1.0, load=0.0, plant_limit=math.inf,
                 ref=None):
    """PID on the double integrator J*ddq = tau_applied - load, tau held over each step.

    The plant is integrated exactly (piecewise-constant torque). Returns times, q, tau.
    """
    n = int(round(t_end / h))
    qs, taus = np.empty(n + 1), np.empty(n)
    q = dq = 0.0
    state = ()
    qs[0] = q
    for k in range(n):
        r, dr, ddr = ref(k * h) if ref else (q_ref, 0.0, 0.0)
        tau, state = pid_step(c, state, r, dr, ddr, q, dq)
        taus[k] = tau
        applied = min(plant_limit, max(-plant_limit, tau))
        a = (applied - load) / inertia
        q += h * dq + 0.5 * a * h * h
        dq += a * h
        qs[k + 1] = q
    return h * np.arange(n + 1), qs, taus


@pytest.mark.parametrize("kp, kd", [(5.0, 0.3), (20.0, 0.6)])
def test_pd_on_double_integrator_matches_second_order_formulas(kp, kd):
    # Derivative on the measured rate, dq_ref = 0 (step): closed loop kp/(J s^2 + kd s + kp)
    # with wn = sqrt(kp/J), zeta = kd/(2 sqrt(kp J)).
    inertia, h = 0.05, 1e-4
    wn = math.sqrt(kp / inertia)
    zeta = kd / (2.0 * math.sqrt(kp * inertia))
    overshoot = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    t_peak = math.pi / (wn * math.sqrt(1.0 - zeta * zeta))
    c = pid_coefficients(kp, 0.0, kd, 0.0, 1e9, 0.0, 1, h)
    t, q, _ = _closed_loop(c, inertia, h, 2.0 * t_peak)
    i = int(np.argmax(q))
    assert q[i] - 1.0 == pytest.approx(overshoot, rel=0.01)
    assert t[i] == pytest.approx(t_peak, rel=0.005)


def test_filtered_derivative_step_response_matches_continuous_model():
    # Rate from the filtered derivative of q (use_dq = 0): the continuous closed loop is
    # q/r = kp (tf s + 1) / (J s^2 (tf s + 1) + kd s + kp (tf s + 1)).
    inertia, kp, kd, tf, h = 0.05, 5.0, 0.3, 0.01, 1e-4
    c = pid_coefficients(kp, 0.0, kd, tf, 1e9, 0.0, 0, h)
    t, q, _ = _closed_loop(c, inertia, h, 1.0)
    num = [kp * tf, kp]
    den = [inertia * tf, inertia, kd + kp * tf, kp]
    _, q_ct = signal.step((num, den), T=t)
    assert np.max(np.abs(q - q_ct)) < 1e-3   # O(h) sampling error only
    # ...and the filter matters: it is not the unfiltered second-order response.
    _, q_2nd = signal.step(([kp], [inertia, kd, kp]), T=t)
    assert np.max(np.abs(q - q_2nd)) > 2e-2


@pytest.mark.parametrize("tf", [0.0, 2e-3, 0.02])
def test_backward_euler_filter_on_a_ramp(tf):
    # q = a*t_k: w_k = a*(1 - r^k) with r = tf/(tf + h), exactly (w_0 = 0).
    h, slope = 1e-3, 0.7
    c = pid_coefficients(0.0, 0.0, 1.0, tf, 1e9, 0.0, 0, h)
    r = tf / (tf + h)
    state = ()
    for k in range(50):
        tau, state = pid_step(c, state, 0.0, 0.0, 0.0, slope * k * h, 0.0)
        # tau = kd*(0 - w) with kd = 1
        assert -tau == pytest.approx(slope * (1.0 - r ** k), rel=1e-12, abs=1e-15)


def test_integral_action_removes_constant_load():
    inertia, h = 0.03, 1e-3
    c = pid_coefficients(10.0, 5.0, 0.6, 0.005, 50.0, 0.0, 0, h)
    _, q, tau = _closed_loop(c, inertia, h, 15.0, q_ref=0.5, load=1.5)
    assert abs(q[-1] - 0.5) < 1e-4
    assert tau[-1] == pytest.approx(1.5, rel=1e-3)
    # Without the integrator the load leaves an error of load/kp.
    c_pd = pid_coefficients(10.0, 0.0, 0.6, 0.005, 50.0, 0.0, 0, h)
    _, q_pd, _ = _closed_loop(c_pd, inertia, h, 15.0, q_ref=0.5, load=1.5)
    assert 0.5 - q_pd[-1] == pytest.approx(1.5 / 10.0, rel=1e-3)


def test_integral_frozen_while_saturated_in_the_error_direction():
    c = pid_coefficients(10.0, 5.0, 0.0, 0.0, 2.0, 0.0, 1, 1e-3)
    state = ()
    tau, state = pid_step(c, state, 1.0, 0.0, 0.0, 0.0, 0.0)   # u = 10 > 2: saturated
    assert tau == 2.0 and state[0] == 0.0
    tau, state = pid_step(c, state, 1.0, 0.0, 0.0, 0.0, 0.0)
    assert state[0] == 0.0
    # Error of the other sign while the output is saturated high: integrate (unwinds).
    state = (3.0, 0.0, 0.0)
    tau, state = pid_step(c, state, -0.05, 0.0, 0.0, 0.0, 0.0)  # u = -0.5 + 3 = 2.5 > 2
    assert tau == 2.0 and state[0] == pytest.approx(3.0 - 5.0 * 0.05 * 1e-3)


def test_anti_windup_limits_overshoot_under_actuator_saturation():
    # Same plant limit; a PID that knows it (tau_max = limit) against one that does not.
    inertia, h, limit = 0.03, 1e-3, 1.0
    aware = pid_coefficients(10.0, 20.0, 0.6, 0.005, limit, 0.0, 0, h)
    unaware = pid_coefficients(10.0, 20.0, 0.6, 0.005, 1e9, 0.0, 0, h)
    _, q_aw, tau_aw = _closed_loop(aware, inertia, h, 6.0, q_ref=1.0, plant_limit=limit)
    _, q_wu, _ = _closed_loop(unaware, inertia, h, 6.0, q_ref=1.0, plant_limit=limit)
    assert np.max(np.abs(tau_aw)) == pytest.approx(limit)
    assert np.max(q_aw) - 1.0 < 0.5 * (np.max(q_wu) - 1.0)
    assert abs(q_aw[-1] - 1.0) < 1e-3


def test_acceleration_feedforward_cancels_the_tracking_error():
    inertia, h, dist, dur = 0.03, 1e-4, 1.0, 1.0

    def cycloid(t):
        x = min(max(t / dur, 0.0), 1.0)
        a = 2.0 * math.pi * x
        return (dist * (x - math.sin(a) / (2.0 * math.pi)), dist / dur * (1.0 - math.cos(a)),
                dist * 2.0 * math.pi / dur ** 2 * math.sin(a))

    errors = {}
    for kff in (0.0, inertia):
        c = pid_coefficients(10.0, 0.0, 0.6, 0.0, 1e9, kff, 1, h)
        t, q, _ = _closed_loop(c, inertia, h, dur, ref=cycloid)
        errors[kff] = np.max(np.abs(np.array([cycloid(tk)[0] for tk in t]) - q))
    assert errors[inertia] < 0.01 * errors[0.0]


@pytest.mark.parametrize("bad", [dict(kp=-1.0), dict(tf=-1e-3), dict(tau_max=-1.0),
                                 dict(h=0.0), dict(use_dq=2), dict(kd=math.nan)])
def test_invalid_coefficients_raise(bad):
    args = dict(kp=1.0, ki=1.0, kd=1.0, tf=0.0, tau_max=1.0, kff=0.0, use_dq=0, h=1e-3)
    args.update(bad)
    with pytest.raises(ValueError):
        pid_coefficients(**args)
