"""The tuning objective: the same quadrature as the metrics, summed in blocks so that the
running value is an exact lower bound of the final one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cam_cosim.output import metrics
from cam_cosim.scenario.system import ErrorSignal, Metrics, TuneSpec
from cam_cosim.tuning.objective import (BLOCK, Evaluation, ObjectiveMonitor, cutoffs_apply,
                                        objective_value)

METRICS = Metrics(errors=(ErrorSignal("j1", "r.a", "y.a"), ErrorSignal("j2", "r.b", "y.b")),
                  torques=("c.u",))


def _data(n, seed=0, h=1e-3):
    rng = np.random.default_rng(seed)
    d = np.zeros(n, dtype=[("time", "f8"), ("r.a", "f8"), ("y.a", "f8"), ("r.b", "f8"),
                           ("y.b", "f8"), ("c.u", "f8")])
    d["time"] = np.arange(n) * h
    for name in ("r.a", "y.a", "r.b", "y.b", "c.u"):
        d[name] = rng.standard_normal(n).cumsum() * 0.01
    return d


@pytest.mark.parametrize("kind, metric", [("itae", metrics.itae), ("itse", metrics.itse),
                                          ("iae", metrics.iae)])
@pytest.mark.parametrize("window", [None, (0.0, 0.9), (0.2, 0.7005), (0.1234, 1.0)])
def test_the_objective_is_the_metrics_integral(kind, metric, window):
    d = _data(1001)
    spec = TuneSpec(objective=kind, window=window)
    expected = sum(metric(d["time"], d[r] - d[y], window)
                   for r, y in (("r.a", "y.a"), ("r.b", "y.b")))
    assert objective_value(d, METRICS, spec) == pytest.approx(expected, rel=1e-13)
    weighted = TuneSpec(objective=kind, window=window, effort_weight=0.5)
    effort = 0.5 * metrics.ise(d["time"], d["c.u"], window)
    assert objective_value(d, METRICS, weighted) == pytest.approx(expected + effort,
                                                                  rel=1e-13)


@pytest.mark.parametrize("window", [None, (0.2, 0.7005), (0.1234, 1.0)])
def test_the_running_value_never_exceeds_the_final_value(window):
    spec = TuneSpec(objective="itae", window=window, effort_weight=0.25)
    names = ["time"] + list(_data(1).dtype.names[1:])
    for seed in range(20):
        d = _data(1001, seed)
        final = objective_value(d, METRICS, spec)
        rows = d.view(np.float64).reshape(len(d), len(names))
        monitor = ObjectiveMonitor(names, METRICS, spec, cutoff=math.inf)
        previous = 0.0
        for n in range(2, len(d) + 1, 7):
            monitor.check(rows, n)
            assert previous <= monitor.value <= final   # monotone, and a lower bound
            previous = monitor.value


@pytest.mark.parametrize("window", [None, (0.2, 0.7005), (0.1234, 0.5), (0.0, 0.25)])
def test_the_running_value_is_that_of_the_rows_so_far_however_often_it_is_checked(window):
    """Checked every few rows (incrementally, and once the rows pass the window's end
    without recomputing), the value equals, bit for bit, that of a monitor checked once."""
    spec = TuneSpec(objective="itae", window=window, effort_weight=0.25,
                    saturation_weight=1.0, saturation_level=0.5)
    names = ["time"] + list(_data(1).dtype.names[1:])
    d = _data(1001, 3)
    rows = d.view(np.float64).reshape(len(d), len(names))
    monitor = ObjectiveMonitor(names, METRICS, spec, cutoff=math.inf)
    for n in range(2, len(d) + 1, 3):
        monitor.check(rows, n)
        once = ObjectiveMonitor(names, METRICS, spec, cutoff=math.inf)
        once.check(rows, n)
        assert monitor.value == once.value, n


def test_the_monitor_stops_once_the_running_value_passes_the_cutoff():
    d = _data(1001)
    spec = TuneSpec(objective="itae")
    final = objective_value(d, METRICS, spec)
    names = ["time"] + list(d.dtype.names[1:])
    rows = d.view(np.float64).reshape(len(d), len(names))
    monitor = ObjectiveMonitor(names, METRICS, spec, cutoff=final / 2)
    assert monitor.first == BLOCK + 1 and monitor.every == BLOCK
    stops = [n for n in range(monitor.first, len(d) + 1, BLOCK) if monitor.check(rows, n)]
    assert stops and final / 2 < monitor.value <= final
    assert not ObjectiveMonitor(names, METRICS, spec, cutoff=final).check(rows, len(d))


def test_cutoffs_are_exact_only_for_an_objective_that_only_grows():
    assert cutoffs_apply(TuneSpec(objective="itae"), 0.0)
    assert cutoffs_apply(TuneSpec(objective="itae", window=(0.5, 1.0)), -1.0)
    assert not cutoffs_apply(TuneSpec(objective="itae"), -1.0)   # t < 0: t|e| < 0
    assert cutoffs_apply(TuneSpec(objective="iae"), -1.0)


def test_evaluation_statuses():
    assert Evaluation(1.0, "ok", 0.1).penalised is False
    stopped = Evaluation(2.0, "stopped at t=0.5 s: objective > 2.0 > cutoff 1.0", 0.1)
    assert stopped.stopped and not stopped.penalised
    assert Evaluation(1e6, "failed: boom", 0.1).penalised


def test_the_saturation_term_is_the_time_at_the_limit():
    # A torque at +-5 N.m on the 301 samples from 0.2 s to 0.5 s, 0 elsewhere: the trapezoid
    # of the indicator counts the 300 intervals inside and half of the one at each end,
    # 301 samples x 1 ms = 0.301 s.
    d = _data(1001)
    t = d["time"]
    d["c.u"] = np.where((t >= 0.2 - 1e-12) & (t <= 0.5 + 1e-12), 5.0, 0.0)
    d["c.u"][(t > 0.35)] *= -1.0                     # the sign does not matter
    plain = TuneSpec(objective="iae")
    spec = TuneSpec(objective="iae", saturation_weight=2.0, saturation_level=4.9)
    extra = objective_value(d, METRICS, spec) - objective_value(d, METRICS, plain)
    assert extra == pytest.approx(2.0 * 0.301, rel=1e-9)
    # only the window's part counts (from its edge at 0.4 s: 100 intervals and a half);
    # a level above the torque counts nothing
    windowed = TuneSpec(objective="iae", window=(0.4, 1.0), saturation_weight=1.0,
                        saturation_level=4.9)
    assert (objective_value(d, METRICS, windowed)
            - objective_value(d, METRICS, TuneSpec(objective="iae", window=(0.4, 1.0)))
            ) == pytest.approx(0.1005, rel=1e-9)
    high = TuneSpec(objective="iae", saturation_weight=1.0, saturation_level=5.1)
    assert objective_value(d, METRICS, high) == objective_value(d, METRICS, plain)


def test_the_running_value_with_the_saturation_term_is_a_lower_bound():
    spec = TuneSpec(objective="itae", saturation_weight=0.1, saturation_level=0.02)
    names = ["time"] + list(_data(1).dtype.names[1:])
    for seed in range(10):
        d = _data(1001, seed)
        final = objective_value(d, METRICS, spec)
        assert final > objective_value(d, METRICS, TuneSpec(objective="itae"))
        rows = d.view(np.float64).reshape(len(d), len(names))
        monitor = ObjectiveMonitor(names, METRICS, spec, cutoff=math.inf)
        previous = 0.0
        for n in range(2, len(d) + 1, 7):
            monitor.check(rows, n)
            assert previous <= monitor.value <= final
            previous = monitor.value
