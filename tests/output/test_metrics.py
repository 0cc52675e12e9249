"""Tests of the tracking metrics against closed-form results."""

from __future__ import annotations

import math

import numpy as np
import numpy.lib.recfunctions  # noqa: F401 (append_fields)
import pytest

from cam_cosim.errors import ScenarioError
from cam_cosim.output import metrics as mt
from cam_cosim.scenario.system import ErrorSignal, Metrics


def grid(t0: float, t1: float, n: int) -> np.ndarray:
    """Communication points t0 + k*h, k = 0..n, as the recorder produces them."""
    return t0 + (t1 - t0) / n * np.arange(n + 1)


# --------------------------------------------------------------------------- integrals


def test_integrals_of_decaying_exponential():
    T = 5.0
    t = grid(0.0, T, 50_000)
    e = np.exp(-t)
    assert mt.iae(t, e) == pytest.approx(1 - math.exp(-T), rel=1e-8)
    assert mt.ise(t, e) == pytest.approx((1 - math.exp(-2 * T)) / 2, rel=1e-8)
    assert mt.itae(t, e) == pytest.approx(1 - (1 + T) * math.exp(-T), rel=1e-8)
    assert mt.itse(t, e) == pytest.approx(0.25 - (2 * T + 1) / 4 * math.exp(-2 * T), rel=1e-8)
    # |e| and e^2 do not depend on the sign of the error.
    assert mt.itae(t, -e) == pytest.approx(mt.itae(t, e))
    assert mt.itse(t, -e) == pytest.approx(mt.itse(t, e))


def test_window_keeps_absolute_time_weight_and_interpolates_edges():
    t = grid(0.0, 5.0, 20_000)
    e = np.exp(-t)
    # Edges deliberately off the grid (h = 2.5e-4).
    a, b = 1.00013, 3.99991
    expected_itae = (1 + a) * math.exp(-a) - (1 + b) * math.exp(-b)  # int_a^b t e^-t dt
    assert mt.itae(t, e, (a, b)) == pytest.approx(expected_itae, rel=1e-7)
    # Measured from the window start the value would differ a lot: guard the convention.
    shifted = math.exp(-a) * (1 - (1 + (b - a)) * math.exp(-(b - a)))
    assert abs(mt.itae(t, e, (a, b)) - shifted) > 0.1
    assert mt.iae(t, e, (a, b)) == pytest.approx(math.exp(-a) - math.exp(-b), rel=1e-7)
    expected_itse = ((2 * a + 1) * math.exp(-2 * a) - (2 * b + 1) * math.exp(-2 * b)) / 4
    assert mt.itse(t, e, (a, b)) == pytest.approx(expected_itse, rel=1e-7)


def test_window_inside_one_sample_interval_and_outside_the_record():
    t = np.array([0.0, 1.0, 2.0])
    e = np.array([0.0, 2.0, 2.0])
    # Linear between samples: e = 2t on [0, 1], so int_0.25^0.75 2t dt = 0.5.
    assert mt.iae(t, e, (0.25, 0.75)) == pytest.approx(0.5)
    assert math.isnan(mt.iae(t, e, (3.0, 4.0)))
    # The part of a window beyond the record is not extrapolated.
    assert mt.iae(t, e, (1.0, 10.0)) == pytest.approx(2.0)


def test_window_edges_tolerate_grid_rounding():
    t = 0.1 * np.arange(11)  # t[3] = 0.30000000000000004
    mask = mt.window_mask(t, (0.3, 0.7))
    assert np.flatnonzero(mask).tolist() == [3, 4, 5, 6, 7]
    assert mt.window_mask(t, None).all()


def test_mismatched_shapes_rejected():
    with pytest.raises(ValueError, match="one length"):
        mt.iae([0.0, 1.0], [1.0])


# --------------------------------------------------------------------------- sample statistics


def test_sinusoid_statistics():
    A, f = 0.7, 2.0
    t = np.arange(4000) / 4000 * (3 / f)  # three whole periods, endpoint excluded
    e = A * np.sin(2 * math.pi * f * t + 0.3)
    assert mt.rmse(e) == pytest.approx(A / math.sqrt(2), rel=1e-10)
    assert mt.mean_abs_error(e) == pytest.approx(2 * A / math.pi, rel=1e-5)
    assert mt.max_abs_error(e) == pytest.approx(A, rel=1e-6)
    assert mt.peak_abs(-3 * e) == pytest.approx(3 * A, rel=1e-6)
    for fn in (mt.rmse, mt.mean_abs_error, mt.max_abs_error, mt.peak_abs):
        assert math.isnan(fn([]))


# --------------------------------------------------------------------------- step metrics


def second_order_step(zeta: float, wn: float, t: np.ndarray) -> np.ndarray:
    wd = wn * math.sqrt(1 - zeta ** 2)
    phi = math.acos(zeta)
    return 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2) * np.sin(wd * t + phi)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot(zeta):
    t = grid(0.0, 20.0, 200_000)
    y = second_order_step(zeta, 3.0, t)
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    assert mt.overshoot(y, target=1.0, initial=0.0) == pytest.approx(expected, rel=1e-6)
    # The same response scaled and shifted: a step down from 2 to 2 - 0.5.
    assert mt.overshoot(2 - 0.5 * y, target=1.5, initial=2.0) == pytest.approx(expected,
                                                                              rel=1e-6)


def test_overshoot_of_monotone_response_is_zero():
    t = grid(0.0, 10.0, 1000)
    assert mt.overshoot(1 - np.exp(-t), 1.0) == 0.0
    assert math.isnan(mt.overshoot([1.0, 1.0], 1.0, 1.0))


@pytest.mark.parametrize("band", [0.02, 0.05])
def test_first_order_settling_time(band):
    tau = 0.4
    t = grid(0.0, 5.0, 50_000)
    y = 1 - np.exp(-t / tau)
    expected = tau * math.log(1 / band)  # exp(-t/tau) = band
    assert mt.settling_time(t, y, 1.0, 0.0, band) == pytest.approx(expected, rel=1e-6)
    # Measured from the step, wherever the record starts; any direction of step.
    ts = t + 7.0
    assert mt.settling_time(ts, 3 - 2 * y, 1.0, 3.0, band) == pytest.approx(expected,
                                                                          rel=1e-6)


def test_settling_time_edge_cases():
    t = grid(0.0, 1.0, 10)
    assert mt.settling_time(t, np.ones_like(t), 1.0, 0.0) == 0.0
    assert mt.settling_time(t, 0.5 * np.ones_like(t), 1.0, 0.0) == math.inf
    assert math.isnan(mt.settling_time(t, np.ones_like(t), 1.0, 1.0))


def test_a_response_that_enters_the_band_only_in_the_last_samples_is_not_settled():
    # Case B's 4.997 s in a 5 s run: the last entry into the band, 3 ms before the end,
    # says nothing about staying there.
    t = grid(0.0, 5.0, 5001)
    y = np.where(t < 4.997, 1.0 + 0.5 * np.sin(40 * t), 1.0)
    assert mt.settling_time(t, y, 1.0, 0.0) == math.inf
    # Inside for 5 % of the record (0.25 s) it counts; a shorter hold can be asked for.
    late = np.where(t < 4.7, 1.3, 1.0)
    assert mt.settling_time(t, late, 1.0, 0.0) == pytest.approx(4.7, abs=2e-3)
    assert mt.settling_time(t, y, 1.0, 0.0, hold=0.0) == pytest.approx(4.997, abs=2e-3)
    assert mt.SETTLING_HOLD_FRACTION == 0.05


def test_step_start():
    assert mt.step_start(np.full(5, 0.7)) == 0
    assert mt.step_start([0.0, 0.0, 0.0, 1.0, 1.0]) == 3
    assert mt.step_start(np.linspace(0.0, 1.0, 5)) is None
    assert mt.step_start([0.0, 1.0, 0.0, 1.0]) is None
    assert mt.step_start([]) is None


# --------------------------------------------------------------------------- compute_metrics


def recorded(t: np.ndarray, **columns) -> np.ndarray:
    names = ["time"] + list(columns)
    data = np.zeros(t.size, dtype=[(n, "f8") for n in names])
    data["time"] = t
    for name, values in columns.items():
        data[name] = values
    return data


def case(zeta=0.5, step_rad=math.pi / 4):
    t = grid(0.0, 10.0, 10_000)
    y = step_rad * second_order_step(zeta, 4.0, t)
    tau = 5 * np.sin(3 * t) * np.exp(-t) - 0.5
    return t, y, tau, recorded(t, **{"ref.q1_ref": np.full(t.size, step_rad), "arm.q1": y,
                                    "arm.tau1": tau, "ref.traj": np.sin(t)})


def test_an_error_with_its_own_window_is_measured_there_and_the_others_in_the_common_one():
    t, y, tau, data = case()
    m = Metrics(errors=(ErrorSignal("a", "ref.q1_ref", "arm.q1", window=(0.5, 2.0)),
                        ErrorSignal("b", "ref.q1_ref", "arm.q1")), window=(1.0, 5.0))
    out = mt.compute_metrics(data, m)
    e = math.pi / 4 - y
    for name, (lo, hi) in (("a", (0.5, 2.0)), ("b", (1.0, 5.0))):
        inside = (t >= lo) & (t <= hi)
        got = out["errors"][name]
        assert got["rmse"] == pytest.approx(math.sqrt(np.mean(e[inside] ** 2)), rel=1e-12)
        assert got["iae"] == pytest.approx(mt.iae(t, e, (lo, hi)), rel=1e-12)
    assert out["errors"]["a"]["window"] == [0.5, 2.0] and "window" not in out["errors"]["b"]
    assert out["errors"]["a"]["rmse"] != out["errors"]["b"]["rmse"]


def test_an_error_with_its_own_unit_is_reported_in_it_and_the_table_says_so():
    t, y, tau, data = case()
    m = Metrics(errors=(ErrorSignal("a", "ref.q1_ref", "arm.q1", unit="m"),
                        ErrorSignal("b", "ref.q1_ref", "arm.q1")), window=(1.0, 5.0),
                unit_scale=180 / math.pi, unit_label="deg")
    out = mt.compute_metrics(data, m)
    a, b = out["errors"]["a"], out["errors"]["b"]
    assert a["unit"] == "m" and "unit" not in b
    assert b["rmse"] == pytest.approx(a["rmse"] * 180 / math.pi, rel=1e-12)
    table = mt.format_table({"v": out})
    assert "RMSE [m]" in table and "RMSE [deg]" in table


def test_compute_metrics_step_in_degrees():
    t, y, tau, data = case()
    m = Metrics(errors=(ErrorSignal("q1", "ref.q1_ref", "arm.q1"),), window=(1.0, 5.0),
                torques=("arm.tau1",), settling_band=0.02, unit_scale=180 / math.pi,
                unit_label="deg")
    out = mt.compute_metrics(data, m)
    assert out["unit"] == "deg" and out["window"] == [1.0, 5.0]
    q1 = out["errors"]["q1"]
    assert set(q1) == set(mt.ERROR_METRICS)
    e_deg = np.degrees(math.pi / 4 - y)
    inside = (t >= 1.0) & (t <= 5.0)
    assert q1["rmse"] == pytest.approx(math.sqrt(np.mean(e_deg[inside] ** 2)), rel=1e-12)
    assert q1["max_abs_error"] == pytest.approx(np.max(np.abs(e_deg[inside])), rel=1e-12)
    assert q1["itae"] == pytest.approx(mt.itae(t, e_deg, (1.0, 5.0)), rel=1e-12)
    expected_os = 100 * math.exp(-0.5 * math.pi / math.sqrt(1 - 0.25))
    assert q1["overshoot_percent"] == pytest.approx(expected_os, rel=1e-4)
    assert 0.5 < q1["settling_time"] < 3.0
    # Torques are reported in their own unit, over the whole run (the peak is before 1 s).
    assert out["torques"]["arm.tau1"]["peak_abs"] == pytest.approx(np.max(np.abs(tau)))
    assert np.argmax(np.abs(tau)) < 1000


def test_compute_metrics_radians_and_no_window():
    t, y, _, data = case()
    m = Metrics(errors=(ErrorSignal("q1", "ref.q1_ref", "arm.q1"),))
    q1 = mt.compute_metrics(data, m)["errors"]["q1"]
    assert q1["iae"] == pytest.approx(mt.iae(t, math.pi / 4 - y), rel=1e-12)
    assert q1["rmse"] == pytest.approx(mt.rmse(math.pi / 4 - y), rel=1e-12)


def test_compute_metrics_trajectory_has_no_step_metrics():
    _, _, _, data = case()
    m = Metrics(errors=(ErrorSignal("e", "ref.traj", "arm.q1"),))
    e = mt.compute_metrics(data, m)["errors"]["e"]
    assert math.isnan(e["overshoot_percent"]) and math.isnan(e["settling_time"])
    assert math.isfinite(e["rmse"])


def test_compute_metrics_late_step():
    t = grid(0.0, 4.0, 4000)
    ref = np.where(t >= 1.0, 2.0, 0.5)
    y = np.where(t >= 1.0, 2.0 - 1.5 * np.exp(-(t - 1.0) / 0.2), 0.5)
    data = recorded(t, **{"r.q": ref, "p.q": y})
    out = mt.compute_metrics(data, Metrics(errors=(ErrorSignal("q", "r.q", "p.q"),)))
    assert out["errors"]["q"]["settling_time"] == pytest.approx(0.2 * math.log(50), rel=1e-4)
    assert out["errors"]["q"]["overshoot_percent"] == 0.0


def test_compute_metrics_run_stopped_before_window():
    t = grid(0.0, 0.5, 50)
    data = recorded(t, **{"r.q": np.ones(t.size), "p.q": np.zeros(t.size)})
    out = mt.compute_metrics(data, Metrics(errors=(ErrorSignal("q", "r.q", "p.q"),),
                                           window=(1.0, 5.0)))
    assert math.isnan(out["errors"]["q"]["rmse"]) and math.isnan(out["errors"]["q"]["itae"])


def test_compute_metrics_missing_signal():
    _, _, _, data = case()
    m = Metrics(errors=(ErrorSignal("q1", "ref.q1_ref", "arm.q9"),))
    with pytest.raises(ScenarioError) as info:
        mt.compute_metrics(data, m)
    (p,) = info.value.problems
    assert p.key == "metrics.errors[0].measured" and "'arm.q9'" in p.message


def test_format_table():
    _, _, _, data = case(zeta=0.5)
    _, _, _, data2 = case(zeta=0.9)
    m = Metrics(errors=(ErrorSignal("q1", "ref.q1_ref", "arm.q1"),
                        ErrorSignal("e", "ref.traj", "arm.q1")),
                window=(1.0, 5.0), torques=("arm.tau1",), unit_scale=180 / math.pi,
                unit_label="deg")
    a, b = mt.compute_metrics(data, m), mt.compute_metrics(data2, m)
    text = mt.format_table({"PID": a, "FNTSMC-LESO": b})
    lines = text.splitlines()
    assert "[1, 5] s" in lines[0]
    header = next(line for line in lines if line.startswith("signal, metric"))
    assert header.split()[2:] == ["PID", "FNTSMC-LESO"]
    rmse_row = lines[lines.index("q1") + 1]
    assert rmse_row.split()[:2] == ["RMSE", "[deg]"]
    assert rmse_row.split()[-2:] == [f"{a['errors']['q1']['rmse']:.4g}",
                                     f"{b['errors']['q1']['rmse']:.4g}"]
    assert any("MAE (max |e|) [deg]" in line for line in lines)
    # The trajectory's overshoot does not apply in any variant: one line says so.
    assert not any(line.strip().startswith("overshoot") for line in
                   lines[lines.index("e"):lines.index("arm.tau1")])
    assert any(line.startswith("does not apply (-) in any variant: e: overshoot [%]")
               for line in lines)
    assert "peak |u| [N m]" in lines[lines.index("arm.tau1") + 1]
    assert mt.format_table({}) == "(no metrics)"


def test_the_table_fits_100_columns_and_summarises_rows_of_zeros():
    # Case C's shape: five variants with long names and labels, errors that are zero in
    # every variant (the uncoupled quadrotor's x, y and attitude), one limit-cycling.
    t, y, tau, data = case()
    data = np.lib.recfunctions.append_fields(data, ["quad.x", "flight.x_ref"],
                                             [np.zeros(t.size), np.zeros(t.size)],
                                             usemask=False)
    m = Metrics(errors=(ErrorSignal("q1", "ref.q1_ref", "arm.q1"),
                        ErrorSignal("x", "flight.x_ref", "quad.x", unit="m"),
                        ErrorSignal("y", "flight.x_ref", "quad.x", unit="m")),
                window=(1.0, 5.0), torques=("arm.tau1",), saturation_level=4.9,
                unit_scale=180 / math.pi, unit_label="deg")
    calm = mt.compute_metrics(data, m)
    data["arm.tau1"] = np.clip(8.0 * np.sin(2 * np.pi * 20.0 * t), -5.0, 5.0)
    cycling = mt.compute_metrics(data, m)
    names = ["table2", "fntsmc_leso", "ladrc", "pid", "table2_noise_1ms", "pid_robust_worst"]
    runs = {n: (cycling if n == "table2" else calm) for n in names}
    labels = {n: f"{n.upper()} with a long label that says a lot about it" for n in names}
    text = mt.format_table(runs, labels=labels, flags={"pid": "FAILED"})
    lines = text.splitlines()
    assert max(map(len, lines)) <= 100
    assert mt.format_table(runs, width=72).count("\n") > 0
    assert max(map(len, mt.format_table(runs, width=72).splitlines())) <= 72
    # x and y are zero throughout: no row of theirs, one line naming them.
    assert "x" not in lines and "y" not in lines
    assert "zero in every variant, every metric: x, y" in lines
    # Six columns do not fit 100 characters beside the labels: two blocks, each headed.
    heads = [i for i, line in enumerate(lines) if line.startswith("signal, metric")]
    assert len(heads) == 2
    first = lines[heads[0]].split()[2:]
    second = lines[heads[1]].split()[2:]
    assert first + second == names and len(first) >= 4   # every one, once
    # Flagged beside its numbers: the limit cycle under its name, the failure too.
    flags = lines[heads[0] + 1]
    assert flags.split()[:2] == ["limit", "cycle"]
    assert "FAILED" in " ".join(lines[heads[0] + 1:heads[0] + 2] + lines[heads[1] + 1:])
    assert any(line.startswith("LIMIT CYCLE  table2: arm.tau1") for line in lines)
    # The variants' labels are listed above, folded.
    assert lines[2].startswith("variants: table2 = TABLE2 with a long label")


@pytest.mark.parametrize("freq, amp", [(18.7, 0.3), (2.25, 1.5), (7.0, 1e-4)])
def test_dominant_oscillation_finds_a_sinusoid_on_a_trend(freq, amp):
    t = np.arange(0.0, 5.0 + 5e-4, 1e-3)
    e = amp * np.sin(2 * np.pi * freq * t + 0.4) + 0.3 - 0.1 * t
    hz, a = mt.dominant_oscillation(t, e, (1.0, 5.0))
    assert hz == pytest.approx(freq, rel=0.01)
    assert a == pytest.approx(amp, rel=0.05)


def test_dominant_oscillation_of_nothing_is_nan():
    t = np.linspace(0.0, 1.0, 101)
    assert mt.dominant_oscillation(t, 2.0 * t + 1.0) == (pytest.approx(math.nan,
                                                                         nan_ok=True), 0.0)
    hz, a = mt.dominant_oscillation(t[:10], t[:10])
    assert math.isnan(hz) and a == 0.0


def test_chatter_counts_an_alternating_torque_and_not_a_smooth_one():
    h = 1e-4
    t = np.arange(0, 1.0 + h / 2, h)
    alternating = 4.0 * (-1.0) ** np.arange(len(t))
    assert mt.torque_reversals(t, alternating) == pytest.approx(1 / h, rel=1e-3)
    assert mt.torque_chatter_rms(t, alternating) == pytest.approx(8.0)
    smooth = 3.0 * np.sin(2 * np.pi * 2.0 * t)          # 2 Hz: 4 reversals a second
    assert mt.torque_reversals(t, smooth) == pytest.approx(4.0, abs=1.01)
    assert mt.torque_chatter_rms(t, smooth) < 1e-5
    # the same alternation recorded at every tenth step is hidden: the reason to count on a
    # recording at the control step
    assert mt.torque_chatter_rms(t[::10], alternating[::10]) == 0.0
    assert mt.torque_reversals(t[::10], alternating[::10]) == 0.0
    constant = np.full(len(t), 2.0) + 1e-13 * (-1.0) ** np.arange(len(t))
    assert mt.torque_reversals(t, constant) == 0.0       # rounding noise is not chatter
    assert math.isnan(mt.torque_reversals(t[:2], smooth[:2]))
    window = (0.5, 1.0)
    assert mt.torque_reversals(t, smooth, window) == pytest.approx(4.0, abs=2.1)
    # a controller at 1 ms recorded at 0.1 ms: each value held over ten samples
    held = np.repeat(4.0 * (-1.0) ** np.arange(len(t) // 10 + 1), 10)[:len(t)]
    assert mt.torque_reversals(t, held) == pytest.approx(1000.0, rel=1e-2)
    assert mt.torque_chatter_rms(t, held) == pytest.approx(8.0)


def test_ripple_sees_a_limit_cycle_that_the_chatter_counts_pass():
    h = 1e-4
    t = np.arange(0, 5.0 + h / 2, h)
    window = (1.0, 5.0)
    # a 41 Hz oscillation between the limits: smooth from sample to sample
    cycle = 0.3 + 4.5 * np.sin(2 * np.pi * 41.0 * t)
    assert mt.torque_chatter_rms(t, cycle, window) < 0.05
    assert mt.torque_ripple(t, cycle, window) == pytest.approx(4.5 / math.sqrt(2), rel=1e-3)
    # the paper's disturbance, followed, on a drift: no ripple
    follow = -2.0 * np.cos(np.pi * t) + 0.2 * t
    assert mt.torque_ripple(t, follow, window) < 1e-4
    # alternation at every step: about its amplitude
    alternating = 4.0 * (-1.0) ** np.arange(len(t))
    assert mt.torque_ripple(t, alternating, window) == pytest.approx(4.0, rel=1e-3)
    # below the cutoff nothing counts, above it all of it
    assert mt.torque_ripple(t, np.sin(2 * np.pi * 3.0 * t), window) < 0.015   # ~1 % leaks
    assert mt.torque_ripple(t, np.sin(2 * np.pi * 3.0 * t), window, cutoff=2.0) == \
        pytest.approx(1 / math.sqrt(2), rel=0.01)
    assert math.isnan(mt.torque_ripple(t[:3], cycle[:3]))


def _resonance_driven_by_held_noise(t, f0=22.0, zeta=0.2, hold=0.1, seed=3):
    """A lightly damped mode (f0 Hz, damping ratio zeta) driven by Gaussian noise held for
    `hold` s: what a smooth controller's torque looks like under Case C's noise."""
    from scipy.signal import lsim
    rng = np.random.default_rng(seed)
    steps = int(round(hold / (t[1] - t[0])))
    noise = np.repeat(rng.normal(size=len(t) // steps + 1), steps)[:len(t)]
    w = 2 * np.pi * f0
    _, y, _ = lsim(([w * w], [1.0, 2 * zeta * w, w * w]), noise, t)
    return y


def test_limit_cycle_flags_a_sustained_narrow_band_oscillation():
    h = 1e-3
    t = np.arange(0, 5.0 + h / 2, h)
    window = (1.0, 5.0)
    # a 22 Hz cycle clipped at the 5 N.m limit (nearly a square wave), on a slow follow
    cycle = np.clip(8.0 * np.sin(2 * np.pi * 22.0 * t), -5.0, 5.0) - 0.5 * np.cos(np.pi * t)
    hz, ripple = mt.limit_cycle(t, cycle, window)
    assert hz == pytest.approx(22.0, abs=0.3)
    assert ripple == pytest.approx(mt.torque_ripple(t, cycle, window))
    assert mt.saturated_fraction(t, cycle, 4.9, window) > 0.3
    # a cycle whose frequency a slow disturbance modulates (22 +- 1 Hz at 0.5 Hz) still is one
    phase = 2 * np.pi * (22.0 * t + np.sin(np.pi * t) / np.pi)
    assert mt.limit_cycle(t, np.clip(8.0 * np.sin(phase), -5.0, 5.0), window) is not None
    # a small sine is a cycle too, if it is above the floor
    assert mt.limit_cycle(t, 0.3 * np.sin(2 * np.pi * 41.0 * t), window)[0] == \
        pytest.approx(41.0, abs=0.3)


def test_limit_cycle_passes_smooth_noisy_and_decaying_torques():
    h = 1e-3
    t = np.arange(0, 25.0 + h / 2, h)
    window = (5.0, 25.0)
    # a step response that settles, and the paper's disturbance followed
    assert mt.limit_cycle(t, 2.0 * (1 - np.exp(-5 * t)) - 2 * np.cos(np.pi * t), window) is None
    # below the floor: a sustained but tiny cycle is not flagged
    assert mt.limit_cycle(t, 0.05 * np.sin(2 * np.pi * 22.0 * t), window) is None
    # a broadband response of a resonance to held noise: large ripple, not a cycle
    for seed, zeta in ((3, 0.2), (4, 0.1), (5, 0.05), (6, 0.02)):
        noisy = _resonance_driven_by_held_noise(t, zeta=zeta, seed=seed)
        assert mt.torque_ripple(t, noisy, window) > mt.LIMIT_CYCLE_MIN_RIPPLE
        assert mt.limit_cycle(t, noisy, window) is None
    # a large ringing that decays over the window is a transient
    ring = 4.0 * np.exp(-(t - 5.0) / 2.0) * np.sin(2 * np.pi * 10.0 * t)
    assert mt.torque_ripple(t, ring, window) > 0.5
    assert mt.limit_cycle(t, ring, window) is None
    assert mt.limit_cycle(t[:10], ring[:10]) is None


def test_saturated_fraction_counts_samples_at_the_level():
    t = np.arange(10) * 0.1
    u = np.array([0.0, 5.0, -5.0, 4.9, -4.89, 1.0, 5.0, 0.0, 0.0, 0.0])
    assert mt.saturated_fraction(t, u, 4.9) == pytest.approx(0.4)
    assert mt.saturated_fraction(t, u, 4.9, (0.0, 0.25)) == pytest.approx(2 / 3)
    assert math.isnan(mt.saturated_fraction(t, u, None))
    assert math.isnan(mt.saturated_fraction(t, u, 4.9, (2.0, 3.0)))


def test_the_table_and_the_flag_say_which_variant_cycles():
    h = 1e-3
    t = np.arange(0, 5.0 + h / 2, h)
    ref = np.full(t.size, 0.5)
    smooth = ref - 0.5 * np.exp(-10 * t)
    data = np.zeros(t.size, dtype=[("time", float), ("ref.q", float), ("arm.q", float),
                                   ("c.tau", float)])
    data["time"], data["ref.q"], data["arm.q"] = t, ref, smooth
    m = Metrics(errors=(ErrorSignal("q", "ref.q", "arm.q"),), window=(1.0, 5.0),
                torques=("c.tau",), saturation_level=4.9)
    calm = mt.compute_metrics(data, m)
    data["c.tau"] = np.clip(8.0 * np.sin(2 * np.pi * 20.0 * t), -5.0, 5.0)
    cycling = mt.compute_metrics(data, m)
    assert math.isnan(calm["torques"]["c.tau"]["limit_cycle_hz"])
    assert calm["torques"]["c.tau"]["saturated_fraction"] == 0.0
    assert cycling["torques"]["c.tau"]["limit_cycle_hz"] == pytest.approx(20.0, abs=0.3)
    note = mt.limit_cycle_note(cycling["torques"]["c.tau"])
    assert note.startswith("limit cycle 20 Hz, ripple 4") and "at the limit" in note
    assert mt.limit_cycle_note(calm["torques"]["c.tau"]) is None
    # no cycle, but at the limit a fifth of the time: flagged as such
    assert mt.limit_cycle_note({"limit_cycle_hz": math.nan, "ripple_rms": 4.7,
                                "saturated_fraction": 0.2}) == \
        "at the limit 20 % of the time, ripple 4.7 N m"
    assert mt.limit_cycle_note({"limit_cycle_hz": math.nan, "ripple_rms": 1.0,
                                "saturated_fraction": 0.05}) is None
    lines = mt.format_table({"calm": calm, "cycling": cycling}).splitlines()
    flags = [line for line in lines if line.startswith("LIMIT CYCLE")]
    assert len(flags) == 1 and "cycling: c.tau limit cycle 20 Hz" in flags[0]


def test_torque_and_variant_flags_name_what_is_not_smooth():
    """A cycle outranks riding the limit; a tenth of the window at the limit is the edge;
    NaN metrics (a failed run) flag nothing."""
    cycle = {"limit_cycle_hz": 22.0, "ripple_rms": 4.8, "saturated_fraction": 0.0}
    riding = {"limit_cycle_hz": math.nan, "ripple_rms": 4.7,
              "saturated_fraction": mt.SATURATED_FLAG_FRACTION}
    almost = dict(riding, saturated_fraction=0.99 * mt.SATURATED_FLAG_FRACTION)
    nan = {k: math.nan for k in cycle}
    assert [mt.torque_flag(t) for t in (cycle, riding, almost, nan)] == [
        "limit cycle", "at the limit", None, None]
    assert mt.variant_flag({"torques": {"a": riding, "b": cycle}}) == "limit cycle"
    assert mt.variant_flag({"torques": {"a": riding, "b": almost}}) == "at the limit"
    assert mt.variant_flag({"torques": {"a": almost}}) is None
    assert mt.variant_flag({}) is None
    # the note says the same as the flag
    assert mt.limit_cycle_note(riding).startswith("at the limit 10 %")
    assert mt.limit_cycle_note(almost) is None


# --------------------------------------------------------------------------- growth, decay

def _ring(t, amplitude, rate, hz=22.0, t0=1.0):
    """A sine of ``hz`` whose envelope is ``amplitude * exp(rate (t - t0))``, clipped at
    the 5 N.m limit."""
    return np.clip(amplitude * np.exp(rate * (t - t0)) * np.sin(2 * np.pi * hz * t),
                   -5.0, 5.0)


def test_a_growing_oscillation_is_a_limit_cycle_whatever_its_amplitude():
    h = 1e-3
    t = np.arange(0, 5.0 + h / 2, h)
    window = (1.0, 5.0)
    for amplitude, rate in ((0.6, 0.47), (1e-3, 0.5), (0.02, 0.1), (0.5, 1.2)):
        u = _ring(t, amplitude, rate) - 0.5 * np.cos(np.pi * t)
        trend = mt.oscillation_trend(t, u, window)
        assert trend.kind == "growing", (amplitude, rate)
        if amplitude * math.exp(4 * rate) < 5.0:       # not clipped: the rate is measured
            assert trend.rate == pytest.approx(rate, rel=0.05)
        hz, ripple = mt.limit_cycle(t, u, window)
        assert hz == pytest.approx(22.0, abs=0.3)
    # tiny and growing: below the old size floor, flagged all the same
    assert mt.torque_ripple(t, _ring(t, 1e-3, 0.5), window) < mt.LIMIT_CYCLE_MIN_RIPPLE
    # a growth that reaches the limit at 2.5 s and then holds it is one too
    assert mt.limit_cycle(t, _ring(t, 0.3, 2.0), window) is not None


def test_ringing_that_decays_is_not_a_limit_cycle_and_its_rate_is_reported():
    h = 1e-3
    t = np.arange(0, 5.0 + h / 2, h)
    window = (1.0, 5.0)
    for amplitude, rate in ((0.7, -0.17), (0.9, -0.04), (2.0, -0.35), (4.0, -1.2)):
        u = _ring(t, amplitude, rate)
        assert mt.torque_ripple(t, u, window) > mt.LIMIT_CYCLE_MIN_RIPPLE
        trend = mt.oscillation_trend(t, u, window)
        assert trend.kind == "decaying" and trend.rate == pytest.approx(rate, rel=0.05)
        assert mt.limit_cycle(t, u, window) is None
    data = np.zeros(t.size, dtype=[("time", float), ("c.tau", float)])
    data["time"], data["c.tau"] = t, _ring(t, 0.7, -0.17)
    m = Metrics(window=window, torques=("c.tau",), saturation_level=4.9)
    torque = mt.compute_metrics(data, m)["torques"]["c.tau"]
    assert math.isnan(torque["limit_cycle_hz"]) and mt.torque_flag(torque) is None
    assert torque["oscillation_hz"] == pytest.approx(22.0, abs=0.3)
    assert torque["oscillation_rate_per_s"] == pytest.approx(-0.17, rel=0.05)
    assert mt.ringing_note(torque) == ("ringing 22 Hz decaying at 0.17 /s (half-life 4.1 s)"
                                       ", ripple 0.37 N m")   # 0.7 sqrt((1 - e^-1.36) / 2.72)
    lines = mt.limit_cycle_lines({"ringing": {"torques": {"c.tau": torque}}})
    assert lines == ["DECAYING  ringing: c.tau " + mt.ringing_note(torque)
                     + " (not a limit cycle)"]
    # a smooth loop's residue rings down too, and is said nothing of
    small = dict(torque, ripple_rms=0.5 * mt.LIMIT_CYCLE_MIN_RIPPLE)
    assert mt.ringing_note(small) is None


def test_a_constant_cycle_is_steady_and_noise_has_no_trend():
    h = 1e-3
    t = np.arange(0, 25.0 + h / 2, h)
    window = (5.0, 25.0)
    cycle = np.clip(8.0 * np.sin(2 * np.pi * 22.0 * t), -5.0, 5.0)
    trend = mt.oscillation_trend(t, cycle, window)
    assert trend.kind == "steady" and abs(trend.rate) < mt.TREND_MIN_RATE
    assert mt.limit_cycle(t, cycle, window) is not None
    data = np.zeros(t.size, dtype=[("time", float), ("c.tau", float)])
    data["time"], data["c.tau"] = t, cycle
    torque = mt.compute_metrics(data, Metrics(window=window, torques=("c.tau",)))
    torque = torque["torques"]["c.tau"]
    assert math.isnan(torque["oscillation_rate_per_s"]) and math.isnan(torque["oscillation_hz"])
    assert mt.limit_cycle_note(torque).startswith("limit cycle 22 Hz, ripple")
    # a resonance driven by held noise: neither growing nor decaying, and no cycle
    for seed, zeta in ((3, 0.2), (4, 0.1), (5, 0.05), (6, 0.02)):
        noisy = _resonance_driven_by_held_noise(t, zeta=zeta, seed=seed)
        trend = mt.oscillation_trend(t, noisy, window)
        assert trend.kind == "steady", (seed, zeta, trend)
        assert mt.limit_cycle(t, noisy, window) is None
    # nothing above the cutoff: nothing to judge
    assert mt.oscillation_trend(t, 2.0 * (1 - np.exp(-5 * t)), window) is None
    assert mt.oscillation_trend(t[:10], cycle[:10]) is None


def test_a_growing_cycle_says_so_in_its_note():
    torque = {"limit_cycle_hz": 24.7, "ripple_rms": 2.2, "saturated_fraction": 0.03,
              "oscillation_hz": 24.7, "oscillation_rate_per_s": 0.47}
    assert mt.limit_cycle_note(torque) == ("limit cycle 24.7 Hz, growing at 0.47 /s, "
                                           "ripple 2.2 N m, at the limit 3 % of the time")
    assert mt.ringing_note(torque) is None


# --------------------------------------------------------------------------- the Monte Carlo arms

#: Arms of ``scenarios/case_b_montecarlo.toml`` (the draw's row) whose flag a 5 s window
#: misjudged before the envelope's trend decided it, replayed to 20 s (docs/cases.md,
#: "Margin"): PID on arms 104 and 199 grows from 0.6 N.m at 1 s to a cycle between the
#: limits at 4.5 s (ripple 2.2 N.m in the 1-5 s window), and holds it; these LADRC and
#: PID arms ring at 17-23 Hz and decay (at 0.16-0.35 /s) to below 0.06 N.m by 20 s.
GROWING = [("pid", 104), ("pid", 199)]
DECAYING = [("ladrc", i) for i in (12, 50, 70, 122, 150, 157, 173)] + \
    [("pid", i) for i in (36, 63, 69, 167)]


@pytest.fixture(scope="module")
def montecarlo_arm(session_cache):
    from cam_cosim.fmi import native_build
    if not native_build.native_available():
        pytest.skip("no C compiler: the native FMUs cannot be built here")
    import cam_cosim
    from cam_cosim.tuning.sweeps import sweep_points
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "scenarios" / "case_b_montecarlo.toml"
    scenario = cam_cosim.load_scenario(path, fmus="native", variants=["ladrc", "pid"])
    names, _, values = sweep_points(scenario.system.sweep)

    def run(variant: str, arm: int):
        return cam_cosim.run(scenario, variant, parameters=dict(zip(names, values[arm])))
    return run


@pytest.mark.integration
@pytest.mark.parametrize("variant, arm", GROWING, ids=[f"{v}-{i}" for v, i in GROWING])
def test_a_monte_carlo_arm_that_grows_into_a_cycle_is_flagged(montecarlo_arm, variant, arm):
    out = montecarlo_arm(variant, arm)
    assert out.complete, out.error
    for name, torque in out.metrics["torques"].items():
        assert torque["ripple_rms"] > 1.0, name
        assert mt.torque_flag(torque) == "limit cycle", name
        assert torque["oscillation_rate_per_s"] > 0.3, name
        assert "growing at" in mt.limit_cycle_note(torque), name


@pytest.mark.integration
@pytest.mark.parametrize("variant, arm", DECAYING, ids=[f"{v}-{i}" for v, i in DECAYING])
def test_a_monte_carlo_arm_that_rings_down_is_decaying_not_a_cycle(montecarlo_arm,
                                                                    variant, arm):
    out = montecarlo_arm(variant, arm)
    assert out.complete, out.error
    assert mt.variant_flag(out.metrics) is None
    notes = [mt.ringing_note(torque) for torque in out.metrics["torques"].values()]
    assert any(notes), "the ringing is not reported"
    for torque in out.metrics["torques"].values():
        rate = torque["oscillation_rate_per_s"]
        assert -0.4 < rate < -0.14, rate


@pytest.mark.parametrize("amplitude", [1e152, 1e300, 1e305, 4e307])
def test_the_dominant_oscillation_of_a_diverged_error_is_read_not_raised(amplitude):
    """A Monte Carlo arm whose loop diverges leaves errors of 1e300 and more: the FFT and
    the peak's interpolation overflowed there (math range error, the whole sweep lost).
    Scaled by a power of two, it reads the same frequency and the amplitude scaled."""
    t = np.linspace(0.0, 5.0, 50_001)
    shape = np.sin(2 * np.pi * 22.3 * t) * np.exp(-(t - 2.5) ** 2)
    f1, a1 = mt.dominant_oscillation(t, shape)
    f, a = mt.dominant_oscillation(t, amplitude * shape)
    assert f == pytest.approx(f1, rel=1e-12) and f == pytest.approx(22.3, rel=1e-4)
    assert math.isfinite(a) and a == pytest.approx(amplitude * a1, rel=1e-9)


def test_the_peak_is_interpolated_only_where_its_bin_is_a_peak(monkeypatch):
    """The dominant bin is searched from bin 2 on; where bin 1 is far higher (a drift the
    detrend left), the parabola through bins 1-3 has its vertex far off and its value
    overflowed (math range error: a Monte Carlo sweep lost). The bin's own value is read."""
    n = 4096
    t = np.arange(n) * 1e-3
    e = np.sin(2 * np.pi * 3.0 * t)
    spectrum = np.full(n // 2 + 1, 1e-310)
    spectrum[1:4] = (math.exp(700.0), 1.0, math.exp(-700.1))   # bin 1 >> bin 2 > bin 3
    monkeypatch.setattr(mt.np.fft, "rfft", lambda x: spectrum.astype(complex))
    hz, amplitude = mt.dominant_oscillation(t, e)
    window = np.hanning(n).sum()
    assert hz == pytest.approx(2.0 / ((t[-1] - t[0]) / (n - 1) * n), rel=1e-12)   # bin 2
    assert amplitude == pytest.approx(2.0 / window, rel=1e-12)
