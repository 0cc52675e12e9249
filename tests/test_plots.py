"""Plots: every figure is drawn with labelled axes and the variants' labels in its legend."""

from __future__ import annotations

import numpy as np
import pytest

from cam_cosim.plots import plot_results, result_figures
from cam_cosim.system import ErrorSignal, Metrics, PlotGroup, Plots


def _run(n, offset):
    d = np.zeros(n, dtype=[("time", "f8"), ("ref.q", "f8"), ("arm.q", "f8"), ("c.tau", "f8"),
                           ("c.x[1]/y", "f8")])
    d["time"] = np.linspace(0.0, 2.0, n)
    d["ref.q"] = 1.0
    d["arm.q"] = 1.0 - np.exp(-3 * d["time"]) + offset
    d["c.tau"] = np.cos(d["time"])
    d["c.x[1]/y"] = d["time"]
    return d


METRICS = Metrics(errors=(ErrorSignal("joint1", "ref.q", "arm.q"),), window=(0.5, 2.0),
                  torques=("c.tau", "c.x[1]/y"), unit_scale=180 / np.pi, unit_label="deg")
RESULTS = {"a": _run(201, 0.0), "b": _run(50, 0.01)}
LABELS = {"a": "FNTSMC-LESO", "b": "PID (FAILED at t = 1 s)"}


def test_every_figure_has_labelled_axes_a_title_and_the_variants_in_its_legend():
    figures = dict(result_figures(RESULTS, METRICS, LABELS))
    assert sorted(figures) == ["joint1_angle.png", "joint1_error.png",
                               "joint1_error_window.png", "torque_c_tau.png",
                               "torque_c_x_1__y.png"]
    for name, fig in figures.items():
        (ax,) = fig.axes
        assert ax.get_xlabel() == "time (s)", name
        assert ax.get_ylabel(), name
        assert ax.get_title(), name
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "FNTSMC-LESO" in legend and "PID (FAILED at t = 1 s)" in legend, name
    assert figures["joint1_angle.png"].axes[0].get_ylabel() == "angle (deg)"
    assert "reference" in [t.get_text() for t in
                           figures["joint1_angle.png"].axes[0].get_legend().get_texts()]
    assert figures["torque_c_tau.png"].axes[0].get_ylabel() == "torque (N·m)"


def test_the_errors_are_drawn_in_the_metrics_unit():
    figures = dict(result_figures(RESULTS, METRICS, LABELS))
    line = figures["joint1_error.png"].axes[0].get_lines()[0]
    expected = (RESULTS["a"]["ref.q"] - RESULTS["a"]["arm.q"]) * 180 / np.pi
    np.testing.assert_allclose(line.get_ydata(), expected)
    window = figures["joint1_error_window.png"].axes[0].get_lines()[0]
    assert window.get_xdata().min() >= 0.5


def test_an_error_with_its_own_unit_and_window_is_drawn_in_those():
    metrics = Metrics(errors=(ErrorSignal("joint1", "ref.q", "arm.q"),
                              ErrorSignal("x", "ref.q", "arm.q", window=(1.0, 1.5), unit="m")),
                      window=(0.5, 2.0), unit_scale=180 / np.pi, unit_label="deg")
    figures = dict(result_figures(RESULTS, metrics, LABELS))
    assert figures["x_value.png"].axes[0].get_ylabel() == "value (m)"
    line = figures["x_error.png"].axes[0].get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), RESULTS["a"]["ref.q"] - RESULTS["a"]["arm.q"])
    window = figures["x_error_window.png"].axes[0].get_lines()[0].get_xdata()
    assert window.min() >= 1.0 and window.max() <= 1.5
    assert figures["joint1_angle.png"].axes[0].get_ylabel() == "angle (deg)"


def test_plot_groups_have_a_panel_per_signal_and_the_trajectory_equal_scales():
    plots = Plots(groups=(PlotGroup("both", ("arm.q", "ref.q"), ("ref.q", "ref.q"), "deg"),
                          PlotGroup("one", ("c.tau",))),
                  trajectory=("arm.q", "ref.q", "c.tau"),
                  trajectory_reference=("ref.q", "ref.q", "ref.q"))
    figures = dict(result_figures(RESULTS, METRICS, LABELS, plots))
    assert list(figures)[-3:] == ["both.png", "one.png", "trajectory_3d.png"]
    both = figures["both.png"].axes
    assert len(both) == 2 and both[0].get_ylabel() == "arm.q (deg)"
    lines = both[0].get_lines()
    assert lines[0].get_linestyle() == "--"   # the reference first, once
    np.testing.assert_allclose(lines[1].get_ydata(), np.degrees(RESULTS["a"]["arm.q"]))
    assert [t.get_text() for t in both[0].get_legend().get_texts()] == [
        "reference (ref.q)", "FNTSMC-LESO", "PID (FAILED at t = 1 s)"]
    assert figures["one.png"].axes[0].get_ylabel() == "c.tau"
    ax = figures["trajectory_3d.png"].axes[0]
    spans = [hi - lo for lo, hi in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    assert max(spans) == pytest.approx(min(spans))
    assert len(ax.get_lines()) == 3   # reference and two variants


def test_plot_results_writes_each_figure_as_png(tmp_path):
    written = plot_results(RESULTS, METRICS, tmp_path / "plots", LABELS)
    assert [p.name for p in written] == [name for name, _ in
                                         result_figures(RESULTS, METRICS, LABELS)]
    for path in written:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_a_variant_without_the_signals_is_left_out():
    other = np.zeros(3, dtype=[("time", "f8"), ("x.y", "f8")])
    figures = dict(result_figures({"a": RESULTS["a"], "z": other}, METRICS, LABELS))
    legend = [t.get_text() for t in figures["joint1_angle.png"].axes[0].get_legend().get_texts()]
    assert legend == ["reference", "FNTSMC-LESO", "metrics window"]


def test_a_tiny_trace_beside_a_large_one_gets_a_panel_of_its_own_and_is_seen():
    t = np.linspace(0.0, 2.0, 401)
    runs = {}
    for name, size in (("small", 1e-3), ("large", 1.0)):
        d = np.zeros(len(t), dtype=[("time", "f8"), ("ref.q", "f8"), ("arm.q", "f8"),
                                    ("c.tau", "f8"), ("c.x[1]/y", "f8")])
        d["time"] = t
        d["arm.q"] = -size * np.sin(6 * t)       # e = size * sin(6 t)
        d["c.tau"] = size * np.cos(6 * t)
        runs[name] = d
    figures = dict(result_figures(runs, METRICS, {"small": "tiny", "large": "big"},
                                  captions={"joint1_error.png": "Fig. 9: errors"}))
    colors = {}
    for name in ("joint1_error.png", "joint1_error_window.png", "torque_c_tau.png"):
        axes = figures[name].axes
        assert len(axes) == 2, name                  # one panel per variant
        assert axes[0].get_shared_x_axes().joined(axes[0], axes[1])
        for ax in axes:
            line = ax.get_lines()[0]
            y = np.asarray(line.get_ydata())
            lo, hi = ax.get_ylim()
            # Each trace fills most of its own panel: the tiny one is not a flat line.
            assert (y.max() - y.min()) > 0.5 * (hi - lo), (name, line.get_label())
            colors.setdefault(line.get_label(), line.get_color())
            assert colors[line.get_label()] == line.get_color()   # one colour per variant
    assert figures["joint1_error.png"].axes[0].get_title().startswith("Fig. 9: errors")
    # Traces of one size share one panel; the metrics window is shaded.
    same = dict(result_figures(RESULTS, METRICS, LABELS))["joint1_error.png"]
    assert len(same.axes) == 1
    assert any(p.get_label() == "metrics window" for p in same.axes[0].patches)


def test_overlaid_the_larger_trace_goes_behind_the_smaller():
    small, big = _run(201, 0.0), _run(201, 0.0)
    big["c.tau"] = 3.0 * big["c.tau"]    # three times larger: overlaid, not in panels
    figures = dict(result_figures({"small": small, "big": big}, METRICS,
                                  {"small": "small", "big": "big"}))
    (ax,) = figures["torque_c_tau.png"].axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert lines["big"].get_zorder() < lines["small"].get_zorder()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[:2] == ["small", "big"]    # the legend keeps the variants' order
