"""report.html in a real browser (headless Chromium), at 800 and 1400 px: no sideways
scroll, every image decoded, figures at least 600 px wide (two to a row at 1400 px, one
at 800), every contents link lands on its heading, and a figure is enlarged and closed
from the keyboard. The run, sweep and tuning pages all pass. The run page's time traces
are zoomable plots that replace their PNGs: zoomed into 0.2 s of a torque, they draw
every recorded sample of the window, and so each cycle of its 22 Hz ripple.

The browser is Debian's chromium and chromium-driver, which .ci/run installs (and then sets
CAM_COSIM_BROWSER=required, so that a missing browser fails instead of skipping). One
small run folder is made once for the module, from recorded rows (no FMU is run); the
browser work takes a few seconds.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from cam_cosim.output.report import write_report

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from browser_kit import (browser, enlarge_by_keyboard, find_browser,  # noqa: E402
                         follow_anchor, page_facts)
from test_report import ROOT, _case_b_run, _tune_folder  # noqa: E402

_FOUND = find_browser()
if isinstance(_FOUND, str):
    if os.environ.get("CAM_COSIM_BROWSER") == "required":
        raise RuntimeError(f"CAM_COSIM_BROWSER=required, but {_FOUND}")
    pytest.skip(_FOUND, allow_module_level=True)

WIDTHS = (800, 1400)


@pytest.fixture(scope="module")
def driver():
    with browser() as d:
        yield d


RIPPLE_HZ = 22.0


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out, _ = _case_b_run(tmp_path_factory.mktemp("browser"), ripple_hz=RIPPLE_HZ)
    return out


@pytest.fixture(scope="module")
def run_page(run_folder):
    return run_folder / "report.html"


_LIVE_JS = """
const done = arguments[arguments.length - 1];
camCosimLive.showAll().then(ok => done({ok: ok, plots: [...document.querySelectorAll('.live')]
  .map(e => { const r = e.getBoundingClientRect();
              return {id: e.id, drawn: e.dataset.drawn === '1', width: r.width,
                      top: r.top + window.scrollY}; }),
  png_shown: [...document.querySelectorAll('.has-live .png')].filter(
    e => getComputedStyle(e).display !== 'none').length}));
"""


@pytest.mark.parametrize("width", WIDTHS)
def test_the_run_page_fits_the_window_and_shows_every_figure_wide(driver, run_page, width):
    facts = page_facts(driver, run_page, width)
    assert len(facts.images) >= 6
    for img in facts.images:
        assert img["complete"] and img["naturalWidth"] > 0, img["file"]   # decoded
        assert img["naturalWidth"] >= 1200, img["file"]   # sharp when enlarged
    # Where scripts run, every time trace is a zoomable plot in place of its PNG.
    live = driver.execute_async_script(_LIVE_JS)
    assert all(live["ok"]) and len(live["plots"]) == len(facts.images)
    assert live["png_shown"] == 0
    for plot in live["plots"]:
        assert plot["drawn"] and plot["width"] >= 600, plot
    scroll, client = driver.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.clientWidth]")
    assert scroll <= client, f"{scroll} px wide in a {client} px window"
    # One figure to a row at 800 px, two at 1400 px.
    rows: dict[int, int] = {}
    for plot in live["plots"]:
        rows[round(plot["top"] / 50)] = rows.get(round(plot["top"] / 50), 0) + 1
    assert max(rows.values()) == (1 if width == 800 else 2)


_ZOOM_JS = """
const [file, start, end, done] = arguments;
const link = [...document.querySelectorAll('figcaption a')].find(a => a.textContent === file);
const id = link.closest('figure').querySelector('.live').id;
camCosimLive.show(id).then(() => {
  const f = camCosimLive.figures[id];
  f.range.setv({start: start, end: end});   // as the zoom tools set it
  requestAnimationFrame(() => requestAnimationFrame(() => requestAnimationFrame(() =>
    done({start: f.range.start, end: f.range.end,
          lines: f.lines.map(([s]) => ({x: Array.from(s.data.x), y: Array.from(s.data.y)}))}))));
});
"""


def _maxima(y) -> int:
    """Local maxima of a sampled trace: its cycles."""
    y = np.asarray(y)
    return int(np.sum((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])))


def test_a_torque_zoomed_to_a_fifth_of_a_second_draws_every_sample_and_each_cycle(
        driver, run_folder, run_page):
    from cam_cosim.output.results import read_csv

    page_facts(driver, run_page, 1400)
    lo, hi = 2.0, 2.2
    got = driver.execute_async_script(_ZOOM_JS, "plots/torque_ctrl1_tau.png", lo, hi)
    assert (got["start"], got["end"]) == (lo, hi)
    rows = read_csv(run_folder / "pid.csv")[0]
    window = (rows["time"] >= lo) & (rows["time"] <= hi)
    t, y = rows["time"][window], rows["ctrl1.tau"][window]
    # the PID variant's line: the one of its samples
    (line,) = [ln for ln in got["lines"] if len(ln["x"]) and
               np.allclose(np.interp(t, ln["x"], ln["y"]), y, atol=1e-4)]
    x = np.asarray(line["x"])
    inside = (x >= lo - 1e-6) & (x <= hi + 1e-6)   # (time is stored to ~4e-8 s)
    # every recorded sample of the window, each drawn (and at most one beyond either edge)
    assert np.count_nonzero(inside) == len(t) and len(x) <= len(t) + 2
    np.testing.assert_allclose(x[inside], t, atol=1e-6)
    cycles = _maxima(y)
    assert abs(cycles - RIPPLE_HZ * (hi - lo)) < 1   # 4.4 cycles: 4 or 5 peaks
    assert _maxima(np.asarray(line["y"])[inside]) == cycles


def test_every_contents_link_lands_on_its_heading(driver, run_page):
    facts = page_facts(driver, run_page, 1400)
    hrefs = [a["href"] for a in facts.anchors]
    assert {"#against-the-paper", "#metrics", "#figures", "#files"} <= set(hrefs)
    assert all(a["exists"] for a in facts.anchors), facts.anchors
    for href in hrefs:
        went = follow_anchor(driver, href)
        assert went["hash"] == href
        # The heading is at the top of the window, or the page is scrolled to its end.
        assert abs(went["top"]) <= 20 or went["scrolled"] >= went["max"] - 1, (href, went)


def test_a_figure_is_enlarged_and_closed_from_the_keyboard(driver, tmp_path):
    # (a PNG figure without a zoomable twin: the tuning's convergence)
    page_facts(driver, write_report(_tune_folder(tmp_path, ["issa"])), 1400)
    got = enlarge_by_keyboard(driver)
    assert got["reached"], f"no figure link within {got['tabs']} tabs"
    opened, closed = got["opened"], got["closed"]
    assert opened["open"] and opened["hash"].startswith("#fig-")
    # Enlarged: as wide as the window allows (or as high, for a tall figure).
    assert (opened["img_width"] >= 0.85 * opened["view_width"]
            or opened["img_height"] >= 0.8 * opened["view_height"]), opened
    assert not closed["open"] and closed["hash"].startswith("#at-fig-")


def test_the_tuning_and_sweep_pages_fit_800_px_and_decode_their_images(driver, tmp_path):
    tune = _tune_folder(tmp_path, ["issa", "ssa", "abc"])
    sweep = tmp_path / "sweep"
    (sweep / "plots").mkdir(parents=True)
    (sweep / "sweep.json").write_text(json.dumps(
        {"scenario": str(ROOT / "scenarios" / "case_b.toml"), "points": 2,
         "names": ["arm.Ks1"], "variants": ["pid"], "rank_by": "rmse"}))
    wide = "| " + " | ".join(f"column {i} of a wide table" for i in range(12)) + " |\n"
    (sweep / "summary.md").write_text("# Sweep\n\n## Per variant\n\n" + wide
                                      + "|---" * 12 + "|\n" + wide)
    shutil.copy(tune / "convergence.png", sweep / "plots" / "boxplot.png")
    for folder in (tune, sweep):
        facts = page_facts(driver, write_report(folder), 800)
        assert facts.scroll_width <= facts.client_width, folder.name
        assert facts.images and all(i["complete"] and i["naturalWidth"] > 0
                                    for i in facts.images)
        assert facts.anchors and all(a["exists"] for a in facts.anchors)


def test_without_scripts_the_run_page_shows_its_pngs(driver, run_page):
    driver.execute_cdp_cmd("Emulation.setScriptExecutionDisabled", {"value": True})
    try:
        facts = page_facts(driver, run_page, 1400)
        shown = driver.execute_script(
            "return [[...document.querySelectorAll('.has-live .png')].filter("
            "e => getComputedStyle(e).display !== 'none').length,"
            " [...document.querySelectorAll('.live')].filter("
            "e => getComputedStyle(e).display !== 'none').length,"
            " document.documentElement.classList.contains('cc-live')]")
    finally:
        driver.execute_cdp_cmd("Emulation.setScriptExecutionDisabled", {"value": False})
    assert shown == [len(facts.images), 0, False], shown
    assert all(img["width"] >= 600 and img["complete"] for img in facts.images)
