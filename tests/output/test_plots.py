"""Plots: every figure is drawn with labelled axes, a title and one legend naming the
variants; small multiples for traces that chatter or would hide others; nothing drawn of
signals that are zero in every variant; PNGs sharp when enlarged."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from cam_cosim.output.plots import (OMITTED_FILE, panel_layout, plot_results, result_figures)
from cam_cosim.scenario.system import ErrorSignal, Metrics, PlotGroup, Plots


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


def _legend(fig) -> list[str]:
    """The labels of the figure's one legend (below its axes)."""
    assert not any(ax.get_legend() for ax in fig.axes)   # none inside or beside an axes
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def _title(fig) -> str:
    return fig._suptitle.get_text() if fig._suptitle is not None else ""


def test_every_figure_has_labelled_axes_a_title_and_the_variants_in_its_legend():
    figures = dict(result_figures(RESULTS, METRICS, LABELS))
    assert sorted(figures) == ["joint1_angle.png", "joint1_error.png",
                               "joint1_error_window.png", "torque_c_tau.png",
                               "torque_c_x_1__y.png"]
    for name, fig in figures.items():
        (ax,) = fig.axes
        assert ax.get_xlabel() == "time (s)", name
        assert ax.get_ylabel(), name
        assert _title(fig), name
        legend = _legend(fig)
        assert "FNTSMC-LESO" in legend and "PID (FAILED at t = 1 s)" in legend, name
    assert figures["joint1_angle.png"].axes[0].get_ylabel() == "angle (deg)"
    assert "reference" in _legend(figures["joint1_angle.png"])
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
    omitted = []
    figures = dict(result_figures(RESULTS, metrics, LABELS, omitted=omitted))
    assert figures["x_value.png"].axes[0].get_ylabel() == "value (m)"
    line = figures["x_error.png"].axes[0].get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), RESULTS["a"]["ref.q"] - RESULTS["a"]["arm.q"])
    window = figures["x_error_window.png"].axes[0].get_lines()[0].get_xdata()
    assert window.min() >= 1.0 and window.max() <= 1.5
    assert not omitted
    # A window the whole run's errors fill at the same scale adds nothing: left out,
    # saying why.
    wide = Metrics(errors=(ErrorSignal("x", "ref.q", "arm.q", window=(0.0, 2.0), unit="m"),))
    omitted = []
    figures = dict(result_figures(RESULTS, wide, LABELS, omitted=omitted))
    assert "x_error_window.png" not in figures and "x_error.png" in figures
    assert omitted == [{"figure": "x_error_window.png", "signal": "x",
                        "reason": "the whole-run figure shows the window at its own scale"}]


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
    np.testing.assert_allclose(lines[0].get_ydata(), np.degrees(RESULTS["a"]["arm.q"]))
    assert lines[-1].get_linestyle() == "--" and lines[-1].get_zorder() > lines[0].get_zorder()
    assert _legend(figures["both.png"]) == [
        "FNTSMC-LESO", "PID (FAILED at t = 1 s)", "reference (ref.q)"]
    assert figures["one.png"].axes[0].get_ylabel() == "c.tau"
    ax = figures["trajectory_3d.png"].axes[0]
    spans = [hi - lo for lo, hi in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    assert max(spans) == pytest.approx(min(spans))
    assert len(ax.get_lines()) == 3   # two variants and the reference, drawn last
    assert ax.get_lines()[-1].get_label() == "reference"


def test_plot_results_writes_each_figure_as_a_png_sharp_when_enlarged(tmp_path):
    written = plot_results(RESULTS, METRICS, tmp_path / "plots", LABELS)
    assert [p.name for p in written] == [name for name, _ in
                                         result_figures(RESULTS, METRICS, LABELS)]
    for path in written:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        width, height = struct.unpack(">II", data[16:24])
        assert width == 1400, path.name    # twice the ~700 px the report shows
    assert json.loads((tmp_path / "plots" / OMITTED_FILE).read_text()) == {"omitted": []}


def test_a_variant_without_the_signals_is_left_out():
    other = np.zeros(3, dtype=[("time", "f8"), ("x.y", "f8")])
    figures = dict(result_figures({"a": RESULTS["a"], "z": other}, METRICS, LABELS))
    assert _legend(figures["joint1_angle.png"]) == ["FNTSMC-LESO", "reference",
                                                    "metrics window"]


def _traces(**sizes):
    t = np.linspace(0.0, 2.0, 2001)
    runs = {}
    for name, (size, chatter) in sizes.items():
        d = np.zeros(len(t), dtype=[("time", "f8"), ("ref.q", "f8"), ("arm.q", "f8"),
                                    ("c.tau", "f8"), ("c.x[1]/y", "f8")])
        d["time"] = t
        wave = size * np.sin(3 * t) + chatter * np.sign(np.sin(2 * np.pi * 40 * t))
        d["arm.q"] = -wave        # e = wave
        d["c.tau"] = wave
        runs[name] = d
    return runs


def test_a_tiny_trace_beside_a_large_one_gets_a_panel_of_its_own_and_is_seen():
    runs = _traces(small=(1e-3, 0.0), large=(1.0, 0.0))
    figures = dict(result_figures(runs, METRICS, {"small": "tiny", "large": "big"},
                                  captions={"joint1_error.png": "Fig. 9: errors"}))
    colors = {}
    for name in ("joint1_error.png", "torque_c_tau.png"):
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
            assert ax.texts[0].get_text() == line.get_label()     # named in its panel
    assert _title(figures["joint1_error.png"]).startswith("Fig. 9: errors")
    # Traces of one size share one panel; the metrics window is shaded.
    same = dict(result_figures(RESULTS, METRICS, LABELS))["joint1_error.png"]
    assert len(same.axes) == 1
    assert any(p.get_label() == "metrics window" for p in same.axes[0].patches)


def test_a_trace_that_chatters_gets_a_panel_of_its_own_the_calm_ones_share_one():
    runs = _traces(calm=(1.0, 0.0), steady=(0.8, 0.0), chattering=(1.0, 0.3),
                   quiet=(0.9, 0.0))
    labels = {n: n for n in runs}
    figures = dict(result_figures(runs, METRICS, labels))
    for name in ("joint1_error.png", "torque_c_tau.png"):   # the same rule for both
        axes = figures[name].axes
        panels = [[line.get_label() for line in ax.get_lines()] for ax in axes]
        assert panels == [["calm", "steady", "quiet"], ["chattering"]], name
    # Measured over the metrics window: a chatter that stopped before it does not count.
    traces = [(n, d["time"], d["c.tau"], None) for n, d in runs.items()]
    assert panel_layout(traces, window=(0.5, 2.0)) == [[0, 1, 3], [2]]
    before = [(n, t, np.where(t < 0.4, y, np.sin(3 * t)), c) for n, t, y, c in traces]
    assert panel_layout(before, window=(0.5, 2.0)) == [[0, 1, 2, 3]]


def test_signals_zero_in_every_variant_draw_nothing_and_identical_traces_are_drawn_once():
    runs = {n: _run(201, 0.0) for n in ("a", "b", "c")}
    for d in runs.values():
        d["c.x[1]/y"] = 0.0
    metrics = Metrics(errors=(ErrorSignal("joint1", "ref.q", "arm.q"),
                              ErrorSignal("flat", "c.x[1]/y", "c.x[1]/y")),
                      window=(0.5, 2.0), torques=("c.tau", "c.x[1]/y"))
    plots = Plots(groups=(PlotGroup("pair", ("c.tau", "c.x[1]/y")),))
    omitted = []
    figures = dict(result_figures(runs, metrics, {"a": "A", "b": "B", "c": "C"}, plots,
                                  omitted=omitted))
    assert not any(n.startswith("flat_") for n in figures)
    assert "torque_c_x_1__y.png" not in figures
    assert len(figures["pair.png"].axes) == 1          # the zero signal has no panel
    reasons = {(o["figure"], o["signal"]) for o in omitted
               if o["reason"] == "zero in every variant"}
    assert reasons == {("flat_angle.png", "flat"), ("torque_c_x_1__y.png", "c.x[1]/y"),
                       ("pair.png", "c.x[1]/y")}
    # Three variants with the same samples: one line, one legend entry saying so.
    (ax,) = figures["torque_c_tau.png"].axes
    assert [line.get_label() for line in ax.get_lines()] == ["all 3 variants (identical)"]


def _boxes(fig):
    """The drawn figure's size, its panels and what is drawn around them: each panel's
    axes (its drawn tick labels, axis label and offset text, one box each), the title,
    the shared y label and the legend, as ``(what, display box, its panel or None)``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    parts = []
    for k, ax in enumerate(fig.axes):
        for what, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            box = axis.get_tightbbox(r)
            if box is not None and box.width > 0 and box.height > 0:
                parts.append((f"{what} axis of panel {k}", box, ax))
    for what, artist in (("title", fig._suptitle), ("y label", fig._supylabel),
                         ("legend", fig.legends[0] if fig.legends else None)):
        if artist is not None:
            parts.append((what, artist.get_window_extent(r), None))
    return canvas.get_width_height(), [ax.get_window_extent(r) for ax in fig.axes], parts


@pytest.mark.parametrize("level", [1.0, 1e5, 1e-6])
def test_the_laid_out_figures_keep_every_text_inside_and_off_the_other_panels(level):
    """The run's figures are laid out without constrained layout (plots._fit): every
    tick label, axis label, offset text (``1e5``, ``1e-6``), the title and the legend are
    inside the PNG, none on a panel it does not belong to, and the margins are tight."""
    t = np.linspace(0.0, 2.0, 401)
    runs = {}
    for k, amp in enumerate((1.0, 1e-3, 1.0, 1.0)):
        d = np.zeros(len(t), dtype=[("time", "f8"), ("ref.q", "f8"), ("arm.q", "f8"),
                                    ("c.tau", "f8"), ("c.x[1]/y", "f8")])
        d["time"] = t
        d["ref.q"] = level
        d["arm.q"] = level - level * amp * np.exp(-3 * t) * np.cos(8 * t + k)
        d["c.tau"] = level * (1 + amp * np.sin(40 * t + k))
        d["c.x[1]/y"] = t
        runs[f"variant_{k}"] = d
    figures = dict(result_figures(runs, METRICS))
    assert any(len(f.axes) > 1 for f in figures.values())   # panels are tried too
    for name, fig in figures.items():
        (w, h), axes, parts = _boxes(fig)
        for what, box, own in parts:
            assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= w + 1 and box.y1 <= h + 1, \
                (name, what, box, (w, h))
            for ax, abox in zip(fig.axes, axes):
                if ax is own:
                    continue
                inter = (min(box.x1, abox.x1) - max(box.x0, abox.x0),
                         min(box.y1, abox.y1) - max(box.y0, abox.y0))
                assert min(inter) <= 1, (name, what, "on another panel")
        edge = fig.dpi * 0.25   # px: a quarter of an inch
        assert min(b.x0 for _, b, _ in parts) < edge, name        # tight margins
        assert min(b.y0 for _, b, _ in parts) < edge, name
        assert h - max(b.y1 for _, b, _ in parts) < edge, name
        assert w - max(max(b.x1 for _, b, _ in parts), max(a.x1 for a in axes)) < edge, name


def test_a_figure_drawn_on_a_reused_one_has_the_pixels_of_a_new_one():
    """write_figures draws each figure on the last one of its shape (plots._blank): the
    PNG must be the one a new figure gives, whatever was drawn there before."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from cam_cosim.output.plots import TraceFigure, figure_specs, render_figure

    def pixels(fig):
        canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) \
            else FigureCanvasAgg(fig)
        canvas.draw()
        return bytes(canvas.buffer_rgba())

    specs = [s for runs, labels in ((RESULTS, LABELS),
                                    (_traces(small=(1e-3, 0.0), large=(1.0, 0.0)), None),
                                    (_traces(a=(2e5, 0.0), b=(1e2, 3.0)), None),
                                    (_traces(a=(1e-6, 0.0), b=(3e-6, 1e-6)), None))
             for _, s in figure_specs(runs, METRICS, labels)
             if isinstance(s, TraceFigure)]
    reuse: dict = {}
    shapes_seen = 0
    for spec in specs + specs[::-1]:
        before = len(reuse)
        drawn_again = pixels(render_figure(spec, reuse))
        shapes_seen += len(reuse) == before   # drawn on a figure drawn before
        assert drawn_again == pixels(render_figure(spec)), spec.title
    assert shapes_seen >= len(specs)


def _drawn(fig) -> bytes:
    """A figure's pixels as matplotlib draws it, whole."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return bytes(canvas.buffer_rgba())


def test_a_legend_drawn_before_is_not_drawn_again_and_the_figure_has_the_same_pixels():
    """write_figures keeps the pixels of each legend it draws (plots.figure_image): a
    figure whose legend has the same texts and handles in the same place gets them, and
    its pixels are those of the figure drawn whole; a legend differing in one handle's
    width, one label, or over pixels that are not the background is drawn."""
    from matplotlib.lines import Line2D

    from cam_cosim.output.plots import TraceFigure, figure_image, figure_specs, render_figure

    specs = [s for runs, labels in ((RESULTS, LABELS),
                                    (_traces(a=(1.0, 0.0), b=(1.2, 0.0)), None),
                                    (_traces(a=(1.0, 0.0), b=(1.2, 0.0)), {"a": "A"}))
             for _, s in figure_specs(runs, METRICS, labels) if isinstance(s, TraceFigure)]
    legends: dict = {}
    reuse: dict = {}
    with_legend = 0
    for spec in specs + specs:   # every legend drawn before, the second time
        fig = render_figure(spec, reuse)
        with_legend += bool(fig.legends)
        assert bytes(figure_image(fig, legends)) == _drawn(render_figure(spec)), spec.title
    assert 2 <= len(legends) <= with_legend // 2   # kept, and used for the second time
    # a handle drawn differently: a legend of its own
    spec = specs[0]
    fig = render_figure(spec, reuse)
    fig.axes[0].get_lines()[0].set_linewidth(3.0)
    from cam_cosim.output.plots import _legend_below
    fig.legends[0].remove()
    _legend_below(fig, outside=False).set_bbox_to_anchor(
        (0.5, 0.06 * fig.dpi / fig.bbox.height), transform=fig.transFigure)
    n = len(legends)
    assert bytes(figure_image(fig, legends)) == _drawn(fig)
    assert len(legends) == n + 1
    assert isinstance(fig.legends[0].legend_handles[0], Line2D)
    # something under the legend: the legend is drawn over it, nothing kept
    fig = render_figure(spec, reuse)
    box = fig.legends[0].get_window_extent(fig.canvas.get_renderer())
    fig.text((box.x0 + 2) / fig.bbox.width, (box.y0 + 2) / fig.bbox.height, "under")
    n = len(legends)
    assert bytes(figure_image(fig, legends)) == _drawn(fig)
    assert len(legends) == n


def test_the_run_s_figures_are_palette_pngs_that_look_like_the_figure(tmp_path):
    """A run's PNGs are written in a palette of PNG_COLORS (half the CPU, 40 % of the
    bytes), their glyphs drawn as PNG_TEXT_HINTING says: every pixel near the figure's
    own drawn so, the lines' antialiased edges moving most."""
    import matplotlib
    from PIL import Image

    from cam_cosim.output.plots import (PNG_COLORS, PNG_TEXT_HINTING, TraceFigure,
                                        figure_specs, render_figure, write_figures)

    runs = _traces(a=(1.0, 0.3), b=(1.2, 0.0), c=(0.8, 0.0))
    specs = figure_specs(runs, METRICS)
    written = write_figures(specs, tmp_path, [])
    for (name, spec), path in zip(specs, written):
        assert isinstance(spec, TraceFigure) and path.name == name
        with Image.open(path) as image:
            assert image.mode == "P" and len(image.getcolors(PNG_COLORS)) <= PNG_COLORS
            got = np.asarray(image.convert("RGB"), dtype=int)
        with matplotlib.rc_context({"text.hinting": PNG_TEXT_HINTING}):
            drawn = _drawn(render_figure(spec))
        exact = np.frombuffer(drawn, dtype=np.uint8).reshape(got.shape[0], got.shape[1],
                                                             4)[..., :3].astype(int)
        diff = np.abs(got - exact).max(axis=2)
        assert diff.mean() < 3.0, name                  # levels of 255
        assert np.mean(diff > 24) < 1e-3, name          # a few edge pixels at most


def test_traces_without_a_colour_take_the_cycle_from_its_start_on_a_reused_figure():
    """A trace without a colour of its own takes the axes' colour cycle: on a figure
    drawn before (whose traces took colours of the cycle too, or had their own), it
    starts again from the first colour, as on a new figure."""
    from cam_cosim.output.plots import Panel, Trace, TraceFigure, render_figure

    t = np.linspace(0.0, 1.0, 50)

    def spec(colors):
        return TraceFigure("t", "y", (Panel(tuple(Trace(f"v{k}", t, np.sin(t + k), c)
                                                  for k, c in enumerate(colors))),))

    reuse: dict = {}
    for colors in ((None, None, None), ("k", "r"), (None, None), ("k", None)):
        fig = render_figure(spec(colors), reuse)
        drawn = [line.get_color() for line in fig.axes[0].get_lines()]
        assert drawn == [line.get_color()
                         for line in render_figure(spec(colors)).axes[0].get_lines()]
        assert _drawn(fig) == _drawn(render_figure(spec(colors)))
    assert len(reuse) == 1


def test_a_legend_kept_is_the_same_pixels_in_figures_of_other_heights():
    """A legend at the bottom edge is the same pixels whatever the figure's height (the
    rows move by whole pixels): kept once, pasted into the others, each figure as drawn
    whole."""
    from cam_cosim.output.plots import Panel, Trace, TraceFigure, figure_image, render_figure

    t = np.linspace(0.0, 1.0, 200)
    traces = (Trace("v0", t, np.sin(3 * t), "C0"), Trace("v1", t, np.cos(3 * t), "C1"))
    legends: dict = {}
    for height in (3.3, 4.1, 5.37, 2.9):
        spec = TraceFigure("t", "y", (Panel(traces),), height=height)
        assert bytes(figure_image(render_figure(spec), legends)) == _drawn(render_figure(spec))
    assert len(legends) == 1
