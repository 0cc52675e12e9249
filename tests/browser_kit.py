"""Look at report.html as a person does: in headless Chromium, at a given window width.

Used by tests/output/test_report_browser.py (no sideways scroll at 800 and 1400 px, every image
decoded, the figures' width, the contents' anchors, a figure enlarged from the keyboard)
and to make the screenshots of docs/img from current runs::

    python tests/browser_kit.py docs/img      # runs Case B, a sweep and a tuning (native
                                              # FMUs), and writes report_{run,sweep,tune}.png

The browser is Debian's ``chromium`` with its ``chromedriver`` (``apt-get install -y
chromium chromium-driver``), driven through selenium; it starts with a fresh profile and
no network use of its own (the switches of :data:`CHROMIUM_SWITCHES`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

__all__ = ["find_browser", "browser", "PageFacts", "page_facts", "enlarge_by_keyboard",
           "screenshot", "make_screenshots", "CHROMIUM_SWITCHES"]

#: Headless, no sandbox (CI runs as root), and nothing that would reach the network.
CHROMIUM_SWITCHES = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                     "--no-first-run", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync",
                     "--disable-dev-shm-usage")

_BROWSERS = ("chromium", "chromium-browser")
_DRIVERS = ("chromedriver",)


def find_browser() -> tuple[str, str] | str:
    """``(chromium, chromedriver)`` paths, or why there is no browser to drive (a str)."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    found = [next((p for p in map(shutil.which, names) if p), None)
             for names in (_BROWSERS, _DRIVERS)]
    if None in found:
        return ("no headless Chromium: Debian's chromium and chromium-driver are not "
                "installed (apt-get install -y chromium chromium-driver; .ci/run does)")
    return found[0], found[1]


@contextlib.contextmanager
def browser(hide_scrollbars: bool = False) -> Iterator[object]:
    """A selenium Chrome driver of headless Chromium, quit on exit.

    Raises
    ------
    RuntimeError
        If there is no browser (:func:`find_browser` says why).
    """
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    found = find_browser()
    if isinstance(found, str):
        raise RuntimeError(found)
    chromium, chromedriver = found
    profile = tempfile.mkdtemp(prefix="cam-cosim-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for switch in CHROMIUM_SWITCHES + (("--hide-scrollbars",) if hide_scrollbars else ()):
        options.add_argument(switch)
    options.add_argument(f"--user-data-dir={profile}")
    driver = webdriver.Chrome(options=options, service=Service(chromedriver))
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@dataclass
class PageFacts:
    """What a page looks like at one window width (CSS pixels)."""

    width: int               # the window's
    client_width: int        # the page's viewport, less its scrollbar
    scroll_width: int        # the page's: more than client_width is a sideways scroll
    height: int
    images: list[dict]       # per <img>: complete, natural and shown size, top
    anchors: list[dict]      # per contents link: href, whether its target exists


_FACTS_JS = """
const d = document.documentElement;
const images = [...document.images].map(img => {
  const r = img.getBoundingClientRect();
  return {complete: img.complete, naturalWidth: img.naturalWidth,
          naturalHeight: img.naturalHeight, width: r.width, top: r.top + window.scrollY,
          file: img.dataset.file || ''};
});
const anchors = [...document.querySelectorAll('nav.contents a')].map(a => ({
  href: a.getAttribute('href'),
  exists: !!document.getElementById(a.getAttribute('href').slice(1))}));
return {client: d.clientWidth, scroll: d.scrollWidth, height: d.scrollHeight,
        images: images, anchors: anchors};
"""


def page_facts(driver, page: Path, width: int, height: int = 900) -> PageFacts:
    """Open ``page`` in a window ``width`` px wide and measure it."""
    driver.set_window_size(width, height)
    driver.get(Path(page).resolve().as_uri())
    got = driver.execute_script(_FACTS_JS)
    return PageFacts(width, got["client"], got["scroll"], got["height"], got["images"],
                     got["anchors"])


def follow_anchor(driver, href: str) -> dict:
    """Click the contents link to ``href``: where the page went, and where its target is."""
    from selenium.webdriver.common.by import By

    driver.execute_script("window.scrollTo(0, 0)")
    link = driver.find_element(By.CSS_SELECTOR, f"nav.contents a[href='{href}']")
    link.click()
    return driver.execute_script(
        "const t = document.getElementById(arguments[0].slice(1));"
        "return {hash: location.hash, top: t.getBoundingClientRect().top, "
        "scrolled: window.scrollY, max: document.documentElement.scrollHeight - innerHeight};",
        href)


def enlarge_by_keyboard(driver, max_tabs: int = 400) -> dict:
    """Tab from the top of the page to the first figure's link, press Enter, measure the
    enlarged figure, then follow its close link (by Enter too)."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    driver.execute_script("window.scrollTo(0, 0); document.activeElement.blur();")
    tabs = 0
    while tabs < max_tabs:
        ActionChains(driver).send_keys(Keys.TAB).perform()
        tabs += 1
        if driver.execute_script("return document.activeElement.classList.contains('zoom')"):
            break
    else:
        return {"reached": False, "tabs": tabs}
    ActionChains(driver).send_keys(Keys.ENTER).perform()
    state_js = ("const f = document.querySelector('figure:target');"
                "if (!f) return {hash: location.hash, open: false};"
                "const img = f.querySelector('img').getBoundingClientRect();"
                "return {hash: location.hash, open: getComputedStyle(f).position === 'fixed',"
                "img_width: img.width, img_height: img.height, "
                "view_width: innerWidth, view_height: innerHeight};")
    opened = driver.execute_script(state_js)
    driver.execute_script("document.querySelector('figure:target a.close').focus()")
    ActionChains(driver).send_keys(Keys.ENTER).perform()
    closed = driver.execute_script(state_js)
    return {"reached": True, "tabs": tabs, "opened": opened, "closed": closed}


def screenshot(driver, page: Path, out: Path, width: int = 1400,
               parts: tuple[tuple[str, int], ...] = (("main", 1900),)) -> Path:
    """A PNG of ``page`` at ``width``: for each ``(CSS selector, height)`` of ``parts``,
    the page from that element's top, that high, stacked (a grey rule between)."""
    from PIL import Image

    driver.set_window_size(width, 1000)
    driver.get(Path(page).resolve().as_uri())
    full = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(width, min(full, 30000))
    tops = [driver.execute_script(
        "const e = document.querySelector(arguments[0]);"
        "return e ? e.getBoundingClientRect().top + window.scrollY : null;", sel)
        for sel, _ in parts]
    with tempfile.TemporaryDirectory() as tmp:
        whole = Path(tmp) / "page.png"
        driver.save_screenshot(str(whole))
        image = Image.open(whole).convert("RGB")
    scale = image.width / width
    pieces = []
    for (sel, height), top in zip(parts, tops):
        if top is None:
            continue
        y0 = max(0, int((top - 8) * scale))
        pieces.append(image.crop((0, y0, image.width, min(image.height,
                                                           y0 + int(height * scale)))))
    rule = 6
    out_image = Image.new("RGB", (image.width, sum(p.height for p in pieces)
                                  + rule * (len(pieces) - 1)), (200, 205, 210))
    y = 0
    for p in pieces:
        out_image.paste(p, (0, y))
        y += p.height + rule
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # A page is flat colours and text: 128 colours without dithering lose nothing visible
    # and a third of the bytes.
    out_image.quantize(colors=128, method=Image.Quantize.MEDIANCUT,
                       dither=Image.Dither.NONE).save(out, optimize=True)
    return out


def _cam_cosim(*args: str, cwd: Path) -> None:
    print("+ cam-cosim " + " ".join(args), file=sys.stderr)
    subprocess.run([sys.executable, "-m", "cam_cosim.cli", *args, "--no-progress"],
                   cwd=cwd, check=True, stdout=subprocess.DEVNULL)


def make_screenshots(out_dir: Path, root: Path | None = None) -> list[Path]:
    """Run Case B, a sweep of Case B's plants and a short FNTSMC-LESO tuning (the shipped
    procedure, a small budget) on the native FMUs,
    and write one screenshot per page kind (``report_run.png``, ``report_sweep.png``,
    ``report_tune.png``) into ``out_dir``."""
    root = root or Path(__file__).resolve().parents[1]
    scenarios = root / "scenarios"
    with tempfile.TemporaryDirectory(prefix="cam-cosim-shots-") as tmp:
        tmp = Path(tmp)
        _cam_cosim("run", str(scenarios / "case_b.toml"), "--fmus", "native",
                   "--out", str(tmp / "run"), cwd=tmp)
        _cam_cosim("sweep", str(scenarios / "case_b.toml"), "--fmus", "native",
                   "--out", str(tmp / "sweep"), cwd=tmp)
        _cam_cosim("tune", str(scenarios / "tuning_fntsmc_leso.toml"), "--fmus", "native",
                   "--compare", "issa,ssa,abc", "--runs", "3", "--population", "10",
                   "--iterations", "8", "--out", str(tmp / "tune"), cwd=tmp)
        out = []
        with browser(hide_scrollbars=True) as driver:
            out.append(screenshot(driver, tmp / "run" / "report.html",
                                  Path(out_dir) / "report_run.png",
                                  parts=(("main", 1750), ("#figures", 1250))))
            out.append(screenshot(driver, tmp / "sweep" / "report.html",
                                  Path(out_dir) / "report_sweep.png",
                                  parts=(("main", 1300), ("#figures", 1100))))
            out.append(screenshot(driver, tmp / "tune" / "report.html",
                                  Path(out_dir) / "report_tune.png",
                                  parts=(("main", 1500), ("#figures", 800))))
    return out


if __name__ == "__main__":  # pragma: no cover - a maintainer's tool
    if len(sys.argv) != 2:
        sys.exit(f"usage: {sys.argv[0]} OUT_DIR   (e.g. docs/img)")
    os.environ.setdefault("MPLBACKEND", "Agg")
    for path in make_screenshots(Path(sys.argv[1])):
        print(path)
