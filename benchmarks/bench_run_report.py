"""What a run's figures and report cost: ``cam-cosim run CASE --fmus native`` against the
same with ``--no-plots``, in CPU time, and what its report.html weighs and takes to open.

Usage::

    python benchmarks/bench_run_report.py [--pairs 3] [--cases b,c] [--browser] [--json PATH]

For each case (``scenarios/case_b.toml``, ``scenarios/case_c.toml``), ``--pairs`` interleaved
pairs of the two commands run as subprocesses (the FMUs built beforehand, by a first run
that is not counted, which also fills a bytecode cache in the temporary folder: the
commands run with Python's bytecode cached, as an installed package has it, even where
``PYTHONDONTWRITEBYTECODE`` is set); each one's CPU time is its user + system time,
children included (``os.wait4``). ``--no-plots``'s CPU beyond its simulations: less the
variants' own times (metrics.json's ``wall_time_s``; the target: at most 1 s for Case B). Printed: the median of each, the median of the per-pair ratios
``with report / --no-plots`` (the target: at most 1.5 for Case B), the CPU beyond
``--no-plots`` and its parts (the PNGs, the page), and report.html's size and its parts
(the PNGs, BokehJS, the plots' samples). ``--browser`` also opens each report.html in
headless Chromium (tests/browser_kit.py) three times: the time to its load event, and to
all of its zoomable plots drawn.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

ROOT = Path(__file__).resolve().parents[1]


def _env(pycache: Path) -> dict:
    """The commands' environment: Python's bytecode cached (in ``pycache``), as an
    installed package has it, whatever ``PYTHONDONTWRITEBYTECODE`` says here (without
    it every command compiles cam-cosim's sources again: 0.2 s of CPU each)."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    return env


_ENV: dict | None = None


def _cpu(argv: list[str]) -> float:
    """User + system CPU (s) of a command and its children."""
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=_ENV)
    _, status, usage = os.wait4(proc.pid, 0)
    err = proc.stderr.read().decode(errors="replace")
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(argv)} failed:\n{err[-2000:]}")
    return usage.ru_utime + usage.ru_stime


def _command(case: str, out: Path, plots: bool) -> list[str]:
    scenario = ROOT / "scenarios" / f"case_{case}.toml"
    return ([sys.executable, "-m", "cam_cosim.cli", "run", str(scenario),
             "--fmus", "native", "--out", str(out), "--no-progress"]
            + ([] if plots else ["--no-plots"]))


def _simulated(out: Path) -> float:
    """The variants' own simulation times (s, the sum of metrics.json's wall times)."""
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    return sum(v["wall_time_s"] for v in doc["variants"].values())


def _page_parts(page: Path) -> dict[str, float]:
    """report.html's size (MB) and its parts."""
    text = page.read_text(encoding="utf-8")
    png = sum(len(m) for m in re.findall(r"data:image/png;base64,[A-Za-z0-9+/=]+", text))
    data = re.search(r'<script type="application/json" id="cc-live-data">(.*?)</script>',
                     text, re.S)
    scripts = re.findall(r"<script>\n(.*?)\n</script>", text, re.S)
    bokeh = sum(len(s) for s in scripts if "Bokeh" in s[:2000] or "bokeh" in s[:200])
    size = len(text.encode("utf-8"))
    return {"page_MB": size / 1e6, "png_MB": png / 1e6, "bokehjs_MB": bokeh / 1e6,
            "samples_MB": (len(data.group(1)) if data else 0) / 1e6}


def _open_times(page: Path, repeat: int = 3) -> tuple[list[float], list[float]]:
    """Seconds to the load event and to every zoomable plot drawn, in headless Chromium."""
    sys.path.insert(0, str(ROOT / "tests"))
    from browser_kit import browser

    loads, drawn = [], []
    with browser() as driver:
        driver.set_window_size(1400, 1000)
        for _ in range(repeat):
            start = time.perf_counter()
            driver.get(page.resolve().as_uri())
            loads.append(driver.execute_script(
                "const t = performance.timing; return t.loadEventEnd - t.navigationStart")
                / 1000.0)
            if driver.execute_script("return !!window.camCosimLive"):
                ok = driver.execute_async_script(
                    "const done = arguments[0]; camCosimLive.showAll().then(done)")
                if not all(ok):
                    raise SystemExit(f"{page}: a zoomable plot failed")
            drawn.append(time.perf_counter() - start)
    return loads, drawn


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--cases", default="b,c")
    parser.add_argument("--browser", action="store_true",
                        help="also time report.html opening in headless Chromium")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    figures = Figures("bench_run_report")
    figures["pairs"] = args.pairs
    global _ENV
    with tempfile.TemporaryDirectory(prefix="bench-run-report-") as tmp:
        _ENV = _env(Path(tmp) / "pycache")
        for case in args.cases.split(","):
            key = f"case_{case}"
            _cpu(_command(case, Path(tmp) / f"{case}-warm", True))   # FMUs built, caches warm
            full, bare, ratios, sims = [], [], [], []
            for i in range(args.pairs):
                f = _cpu(_command(case, Path(tmp) / f"{case}-full-{i}", True))
                b = _cpu(_command(case, Path(tmp) / f"{case}-bare-{i}", False))
                full.append(f)
                bare.append(b)
                ratios.append(f / b)
                sims.append(_simulated(Path(tmp) / f"{case}-bare-{i}"))
            figures[f"{key}.cpu_with_report_s"] = round(statistics.median(full), 3)
            figures[f"{key}.cpu_no_plots_s"] = round(statistics.median(bare), 3)
            figures[f"{key}.ratio"] = round(statistics.median(ratios), 3)
            figures[f"{key}.ratios"] = str([round(r, 3) for r in ratios])
            figures[f"{key}.cpu_beyond_no_plots_s"] = round(
                statistics.median(f - b for f, b in zip(full, bare)), 3)
            figures[f"{key}.simulations_s"] = round(statistics.median(sims), 3)
            figures[f"{key}.no_plots_beyond_simulations_s"] = round(
                statistics.median(b - s for b, s in zip(bare, sims)), 3)
            parts = _page_parts(Path(tmp) / f"{case}-full-0" / "report.html")
            for name, value in parts.items():
                figures[f"{key}.{name}"] = round(value, 3)
            print(f"{key}: CPU with report {figures[f'{key}.cpu_with_report_s']:.2f} s, "
                  f"--no-plots {figures[f'{key}.cpu_no_plots_s']:.2f} s (medians of "
                  f"{args.pairs} interleaved pairs): ratio {figures[f'{key}.ratio']:.2f} "
                  f"(pairs {figures[f'{key}.ratios']}), "
                  f"{figures[f'{key}.cpu_beyond_no_plots_s']:.2f} s beyond --no-plots")
            print(f"{key}: --no-plots {figures[f'{key}.no_plots_beyond_simulations_s']:.2f} s "
                  f"beyond its simulations' own {figures[f'{key}.simulations_s']:.2f} s "
                  "(the sum of their wall times in metrics.json; median of the pairs)")
            print(f"{key}: report.html {parts['page_MB']:.2f} MB: PNGs {parts['png_MB']:.2f}, "
                  f"BokehJS {parts['bokehjs_MB']:.2f}, samples {parts['samples_MB']:.2f}")
            if args.browser:
                loads, drawn = _open_times(Path(tmp) / f"{case}-full-0" / "report.html")
                figures[f"{key}.browser_load_s"] = round(statistics.median(loads), 3)
                figures[f"{key}.browser_all_plots_s"] = round(statistics.median(drawn), 3)
                print(f"{key}: headless Chromium: load event {statistics.median(loads):.2f} s,"
                      f" every plot drawn {statistics.median(drawn):.2f} s (medians of 3: "
                      f"{[round(x, 2) for x in loads]}, {[round(x, 2) for x in drawn]})")
    if "case_b.ratio" in figures.values:
        print(f"target: Case B with report at most 1.5x --no-plots: "
              f"{'met' if figures['case_b.ratio'] <= 1.5 else 'missed'} "
              f"({figures['case_b.ratio']:.2f}x)")
        beyond = figures["case_b.no_plots_beyond_simulations_s"]
        print(f"target: Case B --no-plots at most 1 s beyond its simulations: "
              f"{'met' if beyond <= 1.0 else 'missed'} ({beyond:.2f} s)")
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
