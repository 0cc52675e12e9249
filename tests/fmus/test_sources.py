"""Tests of the joint reference and disturbance sources (cam_cosim_fmus.models.joint_reference,
cam_cosim_fmus.models.disturbance)."""

import math

import numpy as np
import pytest
from scipy import integrate, stats

from cam_cosim_fmus.models.disturbance import disturbance_torque, gaussian_sample, uniform_sample
from cam_cosim_fmus.models.joint_reference import (
    cycloidal_reference,
    joint_reference,
    step_reference,
)

Q0, QF, T0, DUR = 0.2, -1.0, 0.5, 2.0


def test_cycloid_endpoints_and_rest_outside_the_motion():
    for t in (-1.0, T0):
        assert cycloidal_reference(t, Q0, QF, T0, DUR) == (Q0, 0.0, 0.0)
    for t in (T0 + DUR, 10.0):
        assert cycloidal_reference(t, Q0, QF, T0, DUR) == (QF, 0.0, 0.0)
    q, dq, ddq = cycloidal_reference(T0 + 0.5 * DUR, Q0, QF, T0, DUR)
    assert q == pytest.approx(0.5 * (Q0 + QF))
    assert dq == pytest.approx(2.0 * (QF - Q0) / DUR)        # peak rate, twice the mean
    assert ddq == pytest.approx(0.0, abs=1e-12)


def test_cycloid_is_continuous_at_both_ends():
    eps = 1e-7
    for edge in (T0, T0 + DUR):
        before = np.array(cycloidal_reference(edge - eps, Q0, QF, T0, DUR))
        after = np.array(cycloidal_reference(edge + eps, Q0, QF, T0, DUR))
        # q and dq are C1 at the ends (jump O(eps^2)), ddq is continuous (jump O(eps)).
        assert np.all(np.abs(after - before) < [1e-12, 1e-10, 1e-5])


def test_cycloid_derivatives_are_consistent():
    # Integral of dq_ref over the motion is the angle change; of ddq_ref it is 0; and the
    # rate matches a central difference of the angle everywhere.
    dq_int, _ = integrate.quad(lambda t: cycloidal_reference(t, Q0, QF, T0, DUR)[1],
                               T0, T0 + DUR)
    ddq_int, _ = integrate.quad(lambda t: cycloidal_reference(t, Q0, QF, T0, DUR)[2],
                                T0, T0 + DUR)
    assert dq_int == pytest.approx(QF - Q0, rel=1e-10)
    assert ddq_int == pytest.approx(0.0, abs=1e-10)
    d = 1e-6
    for t in np.linspace(T0 - 0.1, T0 + DUR + 0.1, 41):
        q_p, dq_p, _ = cycloidal_reference(t + d, Q0, QF, T0, DUR)
        q_m, dq_m, _ = cycloidal_reference(t - d, Q0, QF, T0, DUR)
        _, dq, ddq = cycloidal_reference(t, Q0, QF, T0, DUR)
        assert (q_p - q_m) / (2 * d) == pytest.approx(dq, abs=1e-6)
        assert (dq_p - dq_m) / (2 * d) == pytest.approx(ddq, abs=1e-5)


def test_step_switches_at_t_step_even_an_ulp_early():
    t_step = 0.1
    assert step_reference(0.099, 0.0, 1.0, t_step) == (0.0, 0.0, 0.0)
    assert step_reference(t_step, 0.0, 1.0, t_step) == (1.0, 0.0, 0.0)
    # A communication point computed as t_k + h may land an ulp before t_step (e.g.
    # 0.7 + 0.1 < 0.8); it must still count as t_step, not switch one step late.
    assert 0.7 + 0.1 < 0.8
    assert step_reference(0.7 + 0.1, 0.0, 1.0, 0.8)[0] == 1.0
    assert step_reference(math.nextafter(t_step, 0.0), 0.0, 1.0, t_step)[0] == 1.0


def test_joint_reference_dispatch():
    assert joint_reference(1.0, 0, Q0, QF, 0.5, T0, DUR) == step_reference(1.0, Q0, QF, 0.5)
    assert joint_reference(1.0, 1, Q0, QF, 0.5, T0, DUR) == cycloidal_reference(
        1.0, Q0, QF, T0, DUR)
    with pytest.raises(ValueError):
        joint_reference(1.0, 2, Q0, QF, 0.5, T0, DUR)
    with pytest.raises(ValueError):
        cycloidal_reference(1.0, Q0, QF, T0, 0.0)


N_SAMPLES = 20000


def test_gaussian_noise_statistics():
    x = np.array([gaussian_sample(42, k) for k in range(N_SAMPLES)])
    se = 1.0 / math.sqrt(N_SAMPLES)
    assert abs(np.mean(x)) < 4.0 * se
    assert abs(np.std(x) - 1.0) < 4.0 * se / math.sqrt(2.0)   # s.e. of a std: 1/sqrt(2n)
    # Distribution and independence: deterministic (seeded), so no flakiness.
    assert stats.kstest(x, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 4.0 * se
    u = np.array([uniform_sample(42, k) for k in range(N_SAMPLES)])
    assert u.min() >= 0.0 and u.max() < 1.0
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_noise_is_reproducible_and_counter_based():
    a = [gaussian_sample(7, k) for k in range(100)]
    b = [gaussian_sample(7, k) for k in reversed(range(100))][::-1]
    assert a == b                                   # order of evaluation does not matter
    other = np.array([gaussian_sample(8, k) for k in range(N_SAMPLES // 4)])
    same = np.array([gaussian_sample(7, k) for k in range(N_SAMPLES // 4)])
    assert abs(np.corrcoef(same, other)[0, 1]) < 4.0 / math.sqrt(len(same))
    assert gaussian_sample(-1, 3) == gaussian_sample(2 ** 64 - 1, 3)  # seed taken mod 2^64


def _torque(t, k=0, **kw):
    args = dict(mode=0, amplitude=2.0, omega=math.pi, phase=0.0, offset=0.0, sigma=1.0,
                seed=0, clip=0.0, t_on=0.0)
    args.update(kw)
    return disturbance_torque(t, k, **args)


def test_disturbance_modes():
    assert _torque(0.3) == 0.0
    assert _torque(0.3, mode=1) == pytest.approx(2.0 * math.cos(math.pi * 0.3))
    assert _torque(0.3, mode=1, phase=0.5, offset=-0.1) == pytest.approx(
        2.0 * math.cos(math.pi * 0.3 + 0.5) - 0.1)
    assert _torque(0.3, k=5, mode=2, sigma=0.5, seed=3, offset=1.0) == pytest.approx(
        1.0 + 0.5 * gaussian_sample(3, 5))
    with pytest.raises(ValueError):
        _torque(0.3, mode=3)


def test_disturbance_t_on_and_clip():
    assert _torque(0.999, mode=1, t_on=1.0) == 0.0
    assert _torque(1.0 - 1e-13, mode=1, t_on=1.0) == pytest.approx(2.0 * math.cos(math.pi))
    clipped = [_torque(0.0, k=k, mode=2, sigma=1.0, clip=1.5, offset=0.2) for k in range(2000)]
    assert max(clipped) == pytest.approx(1.7) and min(clipped) == pytest.approx(-1.3)
    assert all(-1.3 - 1e-12 <= v <= 1.7 + 1e-12 for v in clipped)
