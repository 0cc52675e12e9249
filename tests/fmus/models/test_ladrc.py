"""Tests of the discrete LADRC (cam_cosim_fmus.models.ladrc)."""

import math

import numpy as np
import pytest

from cam_cosim_fmus.models.ladrc import ladrc_coefficients, ladrc_step
from cam_cosim_fmus.models.leso import leso_correct, leso_initial, leso_predict


def _closed_loop(c, b_true, h, t_end, q_ref=1.0, load=0.0):
    """LADRC on ddq = b_true*tau + load_accel (exact for held torque and constant load).

    Returns times, q, tau and the disturbance estimates z3.
    """
    n = int(round(t_end / h))
    q = dq = 0.0
    state = ()
    qs, taus, z3s = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        qs[k] = q
        tau, state, z = ladrc_step(c, state, q_ref, 0.0, 0.0, q)
        taus[k], z3s[k] = tau, z[2]
        a = b_true * tau + load
        q += h * dq + 0.5 * a * h * h
        dq += a * h
    return h * np.arange(n), qs, taus, z3s


@pytest.mark.parametrize("b0_ratio", [1.0, 0.5, 1.6])
def test_zero_steady_state_error_under_constant_disturbance(b0_ratio):
    # The LESO's extended state acts as integral action, even with a wrong b0.
    h, b_true, load = 1e-3, 1.0 / 0.03, -40.0       # load: -1.2 N.m on 0.03 kg.m2
    c = ladrc_coefficients(b0_ratio * b_true, 20.0, 100.0, 1e9, h)
    _, q, tau, z3 = _closed_loop(c, b_true, h, 3.0, load=load)
    assert abs(q[-1] - 1.0) < 1e-6
    # At rest b0*tau + z3 = 0 and the real plant has b_true*tau + load = 0.
    assert tau[-1] == pytest.approx(-load / b_true, rel=1e-6)


def test_with_exact_model_the_error_is_critically_damped_at_wc():
    # z exact => dde + 2 wc de + wc^2 e = 0: q = 1 - (1 + wc t) exp(-wc t). A fast
    # observer makes the estimate nearly exact after its own short transient.
    h, b0, wc = 1e-4, 10.0, 10.0
    c = ladrc_coefficients(b0, wc, 400.0, 1e9, h)
    t, q, _, _ = _closed_loop(c, b0, h, 1.0)
    expected = 1.0 - (1.0 + wc * t) * np.exp(-wc * t)
    assert np.max(np.abs(q - expected)) < 5e-3
    assert np.max(q) < 1.0 + 1e-3      # no overshoot, as critical damping predicts


def test_observer_fed_saturated_torque_keeps_estimating_the_true_disturbance():
    h, b_true, load = 1e-3, 1.0 / 0.03, -40.0
    tau_max = 2.0                      # 1.2 N.m of it goes to the load
    c = ladrc_coefficients(b_true, 20.0, 100.0, tau_max, h)
    t, q, tau, z3 = _closed_loop(c, b_true, h, 3.0, load=load)
    saturated = np.abs(tau) == tau_max
    assert saturated[:170].all()       # a long saturated phase at the start of the step
    # Once the observer's own transient (poles exp(-wo h), ~15/wo) is over, z3 is the true
    # disturbance although the command is clamped: the observer saw the applied torque.
    after_transient = t > 0.15
    assert np.max(np.abs(z3[saturated & after_transient] - load)) < 2e-3
    assert np.max(q) < 1.0 + 1e-6      # and no windup overshoot on leaving saturation
    assert abs(q[-1] - 1.0) < 1e-6


def test_step_equals_leso_functions_and_law():
    # ladrc_step inlines the LESO for speed; check it against the public functions.
    h = 1e-3
    c = ladrc_coefficients(25.0, 15.0, 300.0, 2.0, h)
    leso_c = c[:7]
    kp, kd, inv_b0, tau_max = c[7:]
    rng = np.random.default_rng(3)
    state = ()
    zbar = None
    for _ in range(200):
        q_ref, dq_ref, ddq_ref, q = rng.normal(size=4)
        tau, state, z = ladrc_step(c, state, q_ref, dq_ref, ddq_ref, q)
        zbar = leso_initial(q) if zbar is None else zbar
        z_ref = leso_correct(leso_c, zbar, q)
        u = (kp * (q_ref - z_ref[0]) + kd * (dq_ref - z_ref[1]) + ddq_ref - z_ref[2]) * inv_b0
        u = min(tau_max, max(-tau_max, u))
        zbar = leso_predict(leso_c, z_ref, u)
        assert tau == u and z == z_ref and state == zbar
    assert kp == 15.0 ** 2 and kd == 2.0 * 15.0


@pytest.mark.parametrize("bad", [dict(b0=0.0), dict(wc=-1.0), dict(wo=0.0),
                                 dict(tau_max=-1.0), dict(h=-1e-3), dict(b0=math.inf)])
def test_invalid_coefficients_raise(bad):
    args = dict(b0=10.0, wc=10.0, wo=50.0, tau_max=1.0, h=1e-3)
    args.update(bad)
    with pytest.raises(ValueError):
        ladrc_coefficients(**args)
