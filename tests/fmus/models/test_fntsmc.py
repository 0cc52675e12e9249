"""Tests of the FNTSMC-LESO law (cam_cosim_fmus.models.fntsmc): the equivalent-control
derivation, finite-time reaching and sliding, the paper's literal eq. (22), and the
discrete controller with its LESO."""

import math

import numpy as np
import pytest

from cam_cosim_fmus.models.fntsmc import (
    fntsmc_coefficients,
    fntsmc_law,
    fntsmc_reaching_budget,
    fntsmc_step,
    fntsmc_surface,
    sig,
    sig_tanh,
)
from cam_cosim_fmus.models.leso import leso_correct, leso_initial, leso_predict

BETA, GAMMA = 0.5, 1.5      # a slow surface, so that the continuous tests resolve it well


def _surface_rate(e, de, ddq_ref, x3, f_hat, mbar, beta, gamma, k1, k2, p, literal):
    """ds/dt of eq. (21) on the plant ddq = u/mbar + x3 under the law (exact algebra)."""
    u, _ = fntsmc_law(e, de, ddq_ref, f_hat, mbar, beta, gamma, k1, k2, p, literal)
    dde = ddq_ref - (u / mbar + x3)
    return de + beta * gamma * abs(de) ** (gamma - 1.0) * dde


def test_sig():
    assert sig(-4.0, 0.5) == -2.0 and sig(4.0, 0.5) == 2.0 and sig(0.0, 0.5) == 0.0
    assert sig_tanh(-4.0, 0.5) == pytest.approx(-2.0 * math.tanh(4.0))
    # Near zero the printed tanh form behaves like sig(x)^(a+1), not sig(x)^a.
    assert sig_tanh(1e-3, 0.5) == pytest.approx(sig(1e-3, 1.5), rel=1e-6)
    assert fntsmc_surface(0.2, -0.3, 0.5, 1.5) == pytest.approx(0.2 - 0.5 * 0.3 ** 1.5)


def test_correct_equivalent_control_turns_ds_into_the_modulated_reaching_law():
    # With z3 = x3: ds/dt = -phi (k1 s + k2 sig(s)^p), phi = beta gamma |de|^(gamma-1)/mbar,
    # at any state; an estimation error d = x3 - f_hat adds -beta gamma |de|^(gamma-1) d.
    rng = np.random.default_rng(7)
    mbar, k1, k2, p = 0.03, 9.55, 40.0, 0.5
    for _ in range(200):
        e, de, ddq_ref, x3, d = rng.normal(size=5) * (0.5, 2.0, 5.0, 50.0, 3.0)
        s = fntsmc_surface(e, de, BETA, GAMMA)
        phi = BETA * GAMMA * abs(de) ** (GAMMA - 1.0) / mbar
        reaching = -phi * (k1 * s + k2 * sig(s, p))
        rate = _surface_rate(e, de, ddq_ref, x3, x3, mbar, BETA, GAMMA, k1, k2, p, 0)
        assert rate == pytest.approx(reaching, rel=1e-9, abs=1e-9)
        rate_d = _surface_rate(e, de, ddq_ref, x3, x3 - d, mbar, BETA, GAMMA, k1, k2, p, 0)
        assert rate_d == pytest.approx(reaching - BETA * GAMMA * abs(de) ** (GAMMA - 1) * d,
                                       rel=1e-9, abs=1e-9)


def test_literal_eq22_leaves_a_rate_term_in_ds():
    # c_eq = beta*gamma instead of 1/(beta*gamma) leaves (1 - (beta gamma)^2) de in ds/dt.
    rng = np.random.default_rng(8)
    mbar, k1, k2, p = 0.03, 9.55, 40.0, 0.5
    bg = BETA * GAMMA
    for _ in range(200):
        e, de, ddq_ref, x3 = rng.normal(size=4) * (0.5, 2.0, 5.0, 50.0)
        correct = _surface_rate(e, de, ddq_ref, x3, x3, mbar, BETA, GAMMA, k1, k2, p, 0)
        literal = _surface_rate(e, de, ddq_ref, x3, x3, mbar, BETA, GAMMA, k1, k2, p, 1)
        assert literal - correct == pytest.approx((1.0 - bg * bg) * de, rel=1e-9, abs=1e-9)


def _continuous_step_response(mbar, beta, gamma, k1, k2, p, literal, e0, de0, t_end, h):
    """RK4 of the continuous loop ddq = u/mbar + x3(t) with the law fed the exact x3.

    q_ref = 1 (dq_ref = ddq_ref = 0); x3 = -2 cos(pi t)/mbar, i.e. N = 2 cos(pi t) N.m
    (Case A). The third state integrates phi = beta gamma |de|^(gamma-1)/mbar (theta).
    Returns an array of rows (t, e, de, theta, s).
    """
    def rhs(t, q, dq):
        x3 = -2.0 * math.cos(math.pi * t) / mbar
        e, de = 1.0 - q, -dq
        u, _ = fntsmc_law(e, de, 0.0, x3, mbar, beta, gamma, k1, k2, p, literal)
        return dq, u / mbar + x3, beta * gamma * abs(de) ** (gamma - 1.0) / mbar

    n = int(round(t_end / h))
    out = np.empty((n + 1, 5))
    y = (1.0 - e0, -de0, 0.0)
    for k in range(n + 1):
        t = k * h
        e, de = 1.0 - y[0], -y[1]
        out[k] = (t, e, de, y[2], fntsmc_surface(e, de, beta, gamma))
        if k == n:
            break
        a = rhs(t, y[0], y[1])
        b = rhs(t + 0.5 * h, y[0] + 0.5 * h * a[0], y[1] + 0.5 * h * a[1])
        c = rhs(t + 0.5 * h, y[0] + 0.5 * h * b[0], y[1] + 0.5 * h * b[1])
        d = rhs(t + h, y[0] + h * c[0], y[1] + h * c[1])
        y = tuple(yi + h / 6.0 * (ai + 2.0 * bi + 2.0 * ci + di)
                  for yi, ai, bi, ci, di in zip(y, a, b, c, d))
    return out


def test_surface_reached_in_the_derived_finite_time_then_error_in_finite_time():
    mbar, k1, k2, p = 1.0, 2.0, 5.0, 0.5
    out = _continuous_step_response(mbar, BETA, GAMMA, k1, k2, p, 0, 1.0, 0.0, 2.2, 4e-5)
    t, e, de, theta, s = out.T
    s0 = s[0]
    theta_star = fntsmc_reaching_budget(s0, k1, k2, p)
    # Reaching phase: w = |s|^(1-p) follows the reaching law in the modulated time theta.
    reached = int(np.argmax(np.abs(s) < 1e-6))
    assert reached > 0
    w0 = abs(s0) ** (1.0 - p)
    w_pred = (w0 + k2 / k1) * np.exp(-(1.0 - p) * k1 * theta[:reached]) - k2 / k1
    np.testing.assert_allclose(np.abs(s[:reached]) ** (1.0 - p), w_pred, atol=1e-6)
    # ... so s reaches 0 when theta reaches theta* (|s| = 1e-6 is w = 1e-3 before it).
    assert theta[reached] == pytest.approx(theta_star, abs=1e-3)
    assert np.all(np.abs(s[reached:]) < 1e-5)         # and stays on the surface
    # Sliding phase: de = -sig(e/beta)^(1/gamma) brings e to 0 in
    # T_e = |e_r|^(1-1/gamma) beta^(1/gamma) / (1 - 1/gamma).
    e_r = e[reached]
    t_e = abs(e_r) ** (1.0 - 1.0 / GAMMA) * BETA ** (1.0 / GAMMA) / (1.0 - 1.0 / GAMMA)
    assert np.all(np.abs(e[t > t[reached] + 1.01 * t_e]) < 1e-6)
    assert np.all(np.abs(e[t < t[reached] + 0.9 * t_e]) > 1e-4)


def test_reaching_budget_limits():
    assert fntsmc_reaching_budget(0.0, 2.0, 5.0, 0.5) == 0.0
    # k1 -> 0 is the pure terminal law: |s0|^(1-p)/((1-p) k2).
    assert fntsmc_reaching_budget(0.7, 0.0, 5.0, 0.5) == pytest.approx(
        fntsmc_reaching_budget(0.7, 1e-9, 5.0, 0.5), rel=1e-6)
    assert fntsmc_reaching_budget(0.7, 0.0, 5.0, 0.5) == pytest.approx(0.7 ** 0.5 / 2.5)


def test_without_reaching_terms_correct_law_holds_s_literal_drifts():
    # k1 = k2 = 0: the correct equivalent control keeps s constant; the literal one gives
    # ds/dt = (1 - (beta gamma)^2) de, i.e. s - s0 = (1 - (beta gamma)^2)(e - e0).
    mbar, e0, de0 = 1.0, 0.5, 1.0
    bg = BETA * GAMMA
    correct = _continuous_step_response(mbar, BETA, GAMMA, 0.0, 0.0, 0.5, 0, e0, de0, 0.5,
                                        1e-4)
    literal = _continuous_step_response(mbar, BETA, GAMMA, 0.0, 0.0, 0.5, 1, e0, de0, 0.5,
                                        1e-4)
    s0 = fntsmc_surface(e0, de0, BETA, GAMMA)
    assert np.max(np.abs(correct[:, 4] - s0)) < 1e-6
    drift = literal[:, 4] - s0
    np.testing.assert_allclose(drift, (1.0 - bg * bg) * (literal[:, 1] - e0), atol=1e-6)
    assert np.max(np.abs(drift)) > 0.05


def _discrete_loop(c, mbar, h, t_end, q_ref=1.0, n_amp=2.0):
    """FNTSMC-LESO at sample time h on u = mbar ddq + N, N = n_amp cos(pi t) (exact)."""
    n = int(round(t_end / h))
    q = dq = 0.0
    state = ()
    rows = np.empty((n, 6))
    w = math.pi
    for k in range(n):
        t = k * h
        tau, state, z, s = fntsmc_step(c, state, q_ref, 0.0, 0.0, q, dq)
        rows[k] = (t, q_ref - q, tau, s, z[2], -n_amp * math.cos(w * t) / mbar)
        # Exact integration of ddq = (tau - n_amp cos(w t))/mbar over the step.
        a = tau / mbar
        c_amp = n_amp / mbar
        dv = a * h - c_amp * (math.sin(w * (t + h)) - math.sin(w * t)) / w
        dx = (dq * h + 0.5 * a * h * h
              + c_amp * ((math.cos(w * (t + h)) - math.cos(w * t)) / w ** 2
                         + math.sin(w * t) * h / w))
        q += dx
        dq += dv
    return rows.T


@pytest.mark.parametrize("h", [1e-3, 2.5e-4])
def test_discrete_fntsmc_leso_reaches_the_surface_in_the_derived_time(h):
    # Case A disturbance on the project arm's joint-1 inertia, paper's beta and wo, k2
    # reduced from Table 2 (394.7 chatters at this inertia and step, see the docs); no
    # torque limit, so that the reaching law is not cut off.
    mbar, k1, k2, p, beta, gamma = 0.03, 9.55, 40.0, 0.5, 0.045, 1.5
    c = fntsmc_coefficients(mbar, 500.25, beta, gamma, k1, k2, p, 1e9, 0, 0, 0, h)
    t, e, tau, s, z3, x3 = _discrete_loop(c, mbar, h, 1.0)
    de = np.concatenate([[0.0], np.diff(e) / h])
    theta = np.cumsum(beta * gamma * np.abs(de) ** (gamma - 1.0) / mbar) * h
    t_pred = t[int(np.argmax(theta >= fntsmc_reaching_budget(s[0], k1, k2, p)))]
    k_cross = int(np.argmax(s <= 0.0))
    assert k_cross > 0
    assert abs(t[k_cross] - t_pred) <= 3.0 * h
    # After reaching, the sampled loop keeps s in a quasi-sliding band that shrinks faster
    # than h (observed: about h^1.9; 0.019 rad at 1 ms).
    band = np.max(np.abs(s[k_cross:]))
    assert band < 0.02 * (h / 1e-3) ** 1.8
    # Sliding phase: e reaches 0 about T_e after reaching (continuous-time result).
    e_r = e[k_cross]
    t_e = abs(e_r) ** (1.0 - 1.0 / gamma) * beta ** (1.0 / gamma) / (1.0 - 1.0 / gamma)
    assert np.all(np.abs(e[t > t[k_cross] + 1.05 * t_e]) < 1e-3)
    assert np.all(np.abs(e[t < t[k_cross] + 0.8 * t_e]) > 1e-3)


def test_discrete_fntsmc_leso_tracking_with_cosine_disturbance_is_bounded():
    mbar, h = 0.03, 1e-3
    for tau_max in (1e9, 5.0):
        c = fntsmc_coefficients(mbar, 500.25, 0.045, 1.5, 9.55, 40.0, 0.5, tau_max, 0, 0, 0,
                                h)
        t, e, tau, s, z3, x3 = _discrete_loop(c, mbar, h, 3.0)
        settled = t > 1.5
        # The LESO carries the 2 N.m disturbance (uncompensated it would cost ~2/k1 =
        # 0.2 rad); what is left is the observer's lag, 3*omega/wo of x3.
        assert np.max(np.abs(e[settled])) < 1e-4
        assert np.max(np.abs(z3[settled] - x3[settled])) < 3.5 * math.pi / 500.25 * np.max(
            np.abs(x3))
        assert np.max(np.abs(tau[settled])) < 2.5


def test_literal_and_tanh_variants_also_settle_but_differ():
    mbar, h = 0.03, 1e-3
    results = {}
    for literal, tanh_mode in ((0, 0), (1, 0), (0, 1)):
        c = fntsmc_coefficients(mbar, 500.25, 0.045, 1.5, 9.55, 40.0, 0.5, 5.0, literal,
                                tanh_mode, 0, h)
        t, e, tau, *_ = _discrete_loop(c, mbar, h, 3.0)
        results[(literal, tanh_mode)] = e
        assert np.max(np.abs(e[t > 2.0])) < 1e-2
    assert np.max(np.abs(results[(1, 0)] - results[(0, 0)])) > 1e-3
    assert np.max(np.abs(results[(0, 1)] - results[(0, 0)])) > 1e-3


@pytest.mark.parametrize("literal, tanh_mode, use_dq", [(0, 0, 0), (1, 0, 1), (0, 1, 0),
                                                         (1, 1, 1)])
def test_step_equals_leso_functions_and_law(literal, tanh_mode, use_dq):
    # fntsmc_step inlines sig() and the LESO for speed; check it against the public API.
    h, mbar, beta, gamma, k1, k2, p, tau_max = 1e-3, 0.05, 0.045, 1.5, 9.55, 60.0, 0.5, 3.0
    c = fntsmc_coefficients(mbar, 300.0, beta, gamma, k1, k2, p, tau_max, literal, tanh_mode,
                            use_dq, h)
    leso_c = c[:7]
    rng = np.random.default_rng(11)
    state = ()
    zbar = None
    for _ in range(200):
        q_ref, dq_ref, ddq_ref, q, dq = rng.normal(size=5) * (1.0, 1.0, 5.0, 1.0, 1.0)
        tau, state, z, s = fntsmc_step(c, state, q_ref, dq_ref, ddq_ref, q, dq)
        zbar = leso_initial(q) if zbar is None else zbar
        z_ref = leso_correct(leso_c, zbar, q)
        de = dq_ref - (dq if use_dq else z_ref[1])
        u, s_ref = fntsmc_law(q_ref - q, de, ddq_ref, z_ref[2], mbar, beta, gamma, k1, k2, p,
                              literal, tanh_mode)
        u = min(tau_max, max(-tau_max, u))
        zbar = leso_predict(leso_c, z_ref, u)
        assert tau == pytest.approx(u, rel=1e-14, abs=1e-14)
        assert s == pytest.approx(s_ref, rel=1e-14, abs=1e-15)
        assert z == z_ref
        np.testing.assert_allclose(state, zbar, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("bad", [dict(gamma=2.0), dict(gamma=0.9), dict(p=0.0), dict(p=1.5),
                                 dict(mbar=0.0), dict(beta=0.0), dict(k2=-1.0),
                                 dict(literal_eq22=2), dict(use_tanh=-1), dict(wo=0.0)])
def test_invalid_coefficients_raise(bad):
    args = dict(mbar=0.03, wo=500.0, beta=0.045, gamma=1.5, k1=9.55, k2=394.7, p=0.5,
                tau_max=5.0, literal_eq22=0, use_tanh=0, use_dq=0, h=1e-3)
    args.update(bad)
    with pytest.raises(ValueError):
        fntsmc_coefficients(**args)
