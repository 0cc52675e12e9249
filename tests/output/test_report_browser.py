"""report.html in a real browser (headless Chromium), at 800 and 1400 px: no sideways
scroll, every image decoded, figures at least 600 px wide (two to a row at 1400 px, one
at 800), every contents link lands on its heading, and a figure is enlarged and closed
from the keyboard. The run, sweep and tuning pages all pass.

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


@pytest.fixture(scope="module")
def run_page(tmp_path_factory):
    out, _ = _case_b_run(tmp_path_factory.mktemp("browser"))
    return out / "report.html"


@pytest.mark.parametrize("width", WIDTHS)
def test_the_run_page_fits_the_window_and_shows_every_figure_wide(driver, run_page, width):
    facts = page_facts(driver, run_page, width)
    assert facts.scroll_width <= facts.client_width, \
        f"{facts.scroll_width} px wide in a {facts.client_width} px window"
    assert len(facts.images) >= 6
    for img in facts.images:
        assert img["complete"] and img["naturalWidth"] > 0, img["file"]   # decoded
        assert img["naturalWidth"] >= 1200, img["file"]   # sharp when enlarged
        assert img["width"] >= 600, (img["file"], img["width"])
    # One figure to a row at 800 px, two at 1400 px.
    rows: dict[int, int] = {}
    for img in facts.images:
        rows[round(img["top"] / 50)] = rows.get(round(img["top"] / 50), 0) + 1
    assert max(rows.values()) == (1 if width == 800 else 2)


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


def test_a_figure_is_enlarged_and_closed_from_the_keyboard(driver, run_page):
    page_facts(driver, run_page, 1400)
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
