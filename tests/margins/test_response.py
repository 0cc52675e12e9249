"""The margin arithmetic on loops with known answers."""

import math

import numpy as np
import pytest

from cam_cosim.margins.response import (design_multisine, linearity_deviation, loop_margins,
                                        sensitivity_peak, two_signal_response)


def _pd_double_integrator(f_hz, kp=1.0, kd=1.0, delay=0.0):
    s = 2j * math.pi * f_hz
    return (kp + kd * s) / s ** 2 * np.exp(-s * delay)


def test_double_integrator_under_pd_has_the_textbook_margins():
    # |L| = sqrt(1 + w^2) / w^2 = 1 at w^2 = (1 + sqrt 5) / 2; PM = atan(w); no phase
    # crossover: GM infinite; DM = PM / w.
    f = np.geomspace(0.01, 10.0, 400)
    m = loop_margins(f, _pd_double_integrator(f))
    wc = math.sqrt((1.0 + math.sqrt(5.0)) / 2.0)
    assert m.phase_margin_deg == pytest.approx(math.degrees(math.atan(wc)), abs=1e-3)
    assert m.phase_margin_hz == pytest.approx(wc / (2 * math.pi), rel=1e-4)
    assert m.delay_margin_s == pytest.approx(math.atan(wc) / wc, rel=1e-4)
    assert math.isinf(m.gain_margin_db)
    # Ms: |1 + L|^-1 peaks where d/dw |s^2 + s + 1|^2 / |s^2| ... found on a dense grid.
    dense = np.geomspace(0.01, 10.0, 200_000)
    ms = np.max(1.0 / np.abs(1.0 + _pd_double_integrator(dense)))
    assert m.ms == pytest.approx(ms, rel=1e-4)


def test_a_delay_gives_the_gain_margin_at_the_phase_crossover():
    delay = 0.2
    f = np.geomspace(0.01, 10.0, 400)
    m = loop_margins(f, _pd_double_integrator(f, delay=delay))
    # phase -180 + atan(w) - w T = -180: atan(w) = w T, by bisection
    lo, hi = 1.0, 20.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if math.atan(mid) > mid * delay else (lo, mid)
    w180 = 0.5 * (lo + hi)
    gm = -20 * math.log10(math.sqrt(1 + w180 ** 2) / w180 ** 2)
    assert m.gain_margin_db == pytest.approx(gm, abs=1e-3)
    assert m.gain_margin_hz == pytest.approx(w180 / (2 * math.pi), rel=1e-4)
    wc = math.sqrt((1.0 + math.sqrt(5.0)) / 2.0)
    pm = math.degrees(math.atan(wc) - wc * delay)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / wc, rel=1e-4)


def test_the_multisine_has_distinct_harmonics_and_its_peak():
    s = design_multisine(0.5, 250.0, 200, 1e-4, 0.1)
    assert len(s.harmonics) == 200 and np.all(np.diff(s.harmonics) > 0)
    assert s.frequencies_hz[0] == pytest.approx(0.5)
    assert s.frequencies_hz[-1] == pytest.approx(250.0)
    assert np.max(np.abs(s.period_signal())) == pytest.approx(0.1)
    assert np.max(np.abs(s.period_signal(0.5))) == pytest.approx(0.05)
    with pytest.raises(ValueError):
        design_multisine(0.5, 6000.0, 50, 1e-4, 0.1)


def test_two_signal_method_recovers_a_sampled_loop_exactly():
    # A discrete plant and controller simulated sample by sample: v = u + d, the plant
    # y_{k+1} = a y_k + b v_k, the controller u_k = -g y_k with a one-sample delay:
    # L(z) = g z^-1 b / (z - a) (negative feedback), known in closed form.
    a, b, g, h = 0.99, 0.05, 3.0, 1e-3
    s = design_multisine(1.0, 200.0, 60, h, 0.1)
    n = s.period_steps
    d = np.tile(s.period_signal(), 3)
    y, u_prev, u = 0.0, 0.0, np.zeros(len(d))
    for k in range(len(d)):
        u[k] = u_prev             # what the plant receives now: last sample's output
        v = u[k] + d[k]
        u_prev = -g * y
        y = a * y + b * v
    loop = two_signal_response(u[n:], d[n:], s)
    z = np.exp(2j * math.pi * s.frequencies_hz * h)
    exact = g * b / (z * (z - a))
    # After one period the transient is below 0.99^1000 = 4e-5 of its start.
    np.testing.assert_allclose(loop, exact, rtol=1e-3)
    gain, phase = linearity_deviation(loop, exact)
    assert gain.max() < 0.01 and phase.max() < 0.1


@pytest.mark.parametrize("delay, noise", [(0.0, 0.0), (0.2, 0.0), (0.05, 0.02)])
def test_the_sensitivity_peak_alone_is_loop_margins_own_bit_for_bit(delay, noise):
    """The tuning's Ms (sensitivity_peak) is the number loop_margins reports, on smooth
    loops and on a measured-like one whose |1 + L| has many local minima."""
    f = np.geomspace(0.5, 250.0, 200)
    loop = _pd_double_integrator(f, kp=40.0, kd=2.0, delay=delay / 20.0)
    rng = np.random.default_rng(4)
    loop = loop * (1.0 + noise * (rng.standard_normal(f.size)
                                  + 1j * rng.standard_normal(f.size)))
    full, alone = loop_margins(f, loop), sensitivity_peak(f, loop)
    assert (alone.ms, alone.ms_hz) == (full.ms, full.ms_hz)
    assert math.isnan(alone.gain_margin_db) and math.isnan(alone.phase_margin_deg)
