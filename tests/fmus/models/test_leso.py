"""Tests of the discrete LESO (cam_cosim_fmus.models.leso): pole placement, convergence to a
constant disturbance, tracking of a sinusoidal one, and why forward Euler is not used."""

import math

import numpy as np
import pytest

from cam_cosim_fmus.models.leso import (
    leso_continuous_gains,
    leso_correct,
    leso_disturbance_transfer,
    leso_euler_error_matrix,
    leso_euler_step,
    leso_initial,
    leso_predict,
    leso_zoh_coefficients,
    leso_zoh_error_matrix,
)


def _run_on_exact_plant(wo, b0, h, n, f_of_t, u_of_k, z0=None):
    """Observe ddq = b0*u + f(t) sampled from the exact solution (u held over each step).

    ``f_of_t`` returns ``(f, F1, F2)``: f(t) and its first and second antiderivatives
    (F1(0) = F2(0) = 0), so that q(t) = integral of dq is exact for any f.
    Returns the times, the true (q, dq, f) and the current estimates z_k.
    """
    c = leso_zoh_coefficients(wo, b0, h)
    times = h * np.arange(n)
    true = np.empty((n, 3))
    est = np.empty((n, 3))
    q_u = dq_u = 0.0  # contribution of the held torque, integrated exactly
    zbar = None
    for k in range(n):
        t = times[k]
        f, f1, f2 = f_of_t(t)
        q, dq = q_u + f2, dq_u + f1
        true[k] = (q, dq, f)
        if zbar is None:
            zbar = leso_initial(q) if z0 is None else z0
        z = leso_correct(c, zbar, q)
        est[k] = z
        u = u_of_k(k)
        zbar = leso_predict(c, z, u)
        a = b0 * u
        q_u += h * dq_u + 0.5 * a * h * h
        dq_u += a * h
    return times, true, est


@pytest.mark.parametrize("h", [1e-3, 1e-4])
@pytest.mark.parametrize("wo", [10.0, 142.14, 500.25, 1000.0, 3000.0])
def test_discrete_poles_sit_at_exp_minus_wo_h(wo, h):
    beta = math.exp(-wo * h)
    m = np.array(leso_zoh_error_matrix(wo, h))
    # The characteristic polynomial is (z - beta)^3; its coefficients are well conditioned,
    # unlike the three eigenvalues of a triple root.
    np.testing.assert_allclose(np.poly(m), np.poly([beta, beta, beta]), rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(m) - beta)) < 1e-4
    assert max(abs(np.linalg.eigvals(m))) < 1.0


def test_error_matrix_describes_the_implemented_observer():
    # The pole test is only meaningful if the matrix is the one the correct/predict code
    # realises: propagate an initial estimation error through the real functions.
    wo, b0, h = 1000.0, 20.0, 1e-3
    m = np.array(leso_zoh_error_matrix(wo, h))
    f = -3.0

    def const(t):
        return f, f * t, 0.5 * f * t * t

    _, true, est = _run_on_exact_plant(wo, b0, h, 12, const, lambda k: 0.3 * math.sin(k),
                                       z0=(0.01, -0.5, 2.0))
    err = true - est
    for k in range(len(err) - 1):
        np.testing.assert_allclose(err[k + 1], m @ err[k], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("wo", [50.0, 500.25, 1000.0])
def test_converges_to_constant_disturbance(wo):
    h, b0, f = 1e-3, 1.0 / 0.03, -2.0 / 0.03   # f = -N/Mbar for N = 2 N.m, Mbar = 0.03

    def const(t):
        return f, f * t, 0.5 * f * t * t

    times, true, est = _run_on_exact_plant(wo, b0, h, int(40.0 / (wo * h)) + 1, const,
                                           lambda k: 0.5)
    assert abs(est[-1, 2] - f) < 1e-6 * abs(f)
    assert abs(est[-1, 1] - true[-1, 1]) < 1e-6
    # Starting from zero disturbance estimate, the error decays like the triple pole.
    assert abs(est[0, 2] - f) == pytest.approx(abs(f))


@pytest.mark.parametrize("wo, omega", [(50.0, 5.0), (142.14, 20.0), (500.25, math.pi)])
def test_tracks_sinusoidal_disturbance_as_the_bandwidth_predicts(wo, omega):
    h, b0, amp = 1e-3, 10.0, 3.0

    def sine(t):
        return (amp * math.sin(omega * t), amp * (1.0 - math.cos(omega * t)) / omega,
                amp * (t / omega - math.sin(omega * t) / omega ** 2))

    n = int(round((20.0 / wo + 4.0 * math.pi / omega) / h))
    times, true, est = _run_on_exact_plant(wo, b0, h, n, sine, lambda k: 0.0)
    settled = times > 20.0 / wo
    g = leso_disturbance_transfer(wo, omega)
    # Least-squares fit of z3 = a sin + b cos over whole periods at steady state.
    basis = np.column_stack([np.sin(omega * times[settled]), np.cos(omega * times[settled])])
    (a, b), *_ = np.linalg.lstsq(basis, est[settled, 2], rcond=None)
    measured = complex(a, b) / amp            # z3/f as a phasor (sin reference)
    assert abs(measured) == pytest.approx(abs(g), rel=1e-3)
    assert math.atan2(b, a) == pytest.approx(np.angle(g), abs=2.0 * omega * h)
    err_amp = np.max(np.abs(est[settled, 2] - true[settled, 2]))
    # |1 - G| ~ 3 omega/wo is the error amplitude the bandwidth allows; sampling shifts the
    # phase by about omega*h/2, which matters once omega*h is comparable to 3*omega/wo.
    assert abs(err_amp - abs(1.0 - g) * amp) <= (omega * h + 1e-3) * amp
    assert err_amp < 3.2 * omega / wo * amp


def test_continuous_gains_are_eq19():
    assert leso_continuous_gains(10.0) == (30.0, 300.0, 1000.0)


def test_forward_euler_poles_are_one_minus_wo_h():
    h = 1e-3
    for wo in (100.0, 500.25, 1000.0, 2500.0):
        m = np.array(leso_euler_error_matrix(wo, h))
        np.testing.assert_allclose(np.poly(m), np.poly([1.0 - wo * h] * 3), rtol=1e-9,
                                   atol=1e-9)
    # At wo = 1000 rad/s, h = 1 ms Euler puts the poles at 0 (deadbeat) instead of
    # exp(-1) = 0.37: the discrete observer no longer has the bandwidth it was tuned for.
    rho = max(abs(np.linalg.eigvals(np.array(leso_euler_error_matrix(1000.0, h)))))
    assert rho < 0.01 < math.exp(-1.0) - 0.3


@pytest.mark.parametrize("wo, h", [(2500.0, 1e-3), (1000.0, 3e-3)])
def test_forward_euler_diverges_where_zoh_converges(wo, h):
    # wo*h > 2 puts Euler's poles outside the unit circle: e.g. wo = 1000 rad/s on a
    # controller stepped every 3 ms (rate 3 of a 1 ms master). The ZOH observer is fine.
    b0, f = 10.0, -5.0
    n = 60
    z_euler = (0.0, 0.0, 0.0)
    c = leso_zoh_coefficients(wo, b0, h)
    zbar = (0.0, 0.0, 0.0)
    for k in range(n):
        t = k * h
        q = 0.5 * f * t * t
        z_euler = leso_euler_step(wo, b0, h, z_euler, q, 0.0)
        z = leso_correct(c, zbar, q)
        zbar = leso_predict(c, z, 0.0)
    assert abs(z[2] - f) < 1e-6
    assert abs(z_euler[2] - f) > 1e6


def test_invalid_arguments_raise():
    with pytest.raises(ValueError):
        leso_zoh_coefficients(0.0, 1.0, 1e-3)
    with pytest.raises(ValueError):
        leso_zoh_coefficients(100.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        leso_zoh_coefficients(100.0, math.inf, 1e-3)
