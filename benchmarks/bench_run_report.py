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
all of its zoomable plots drawn. ``--parts`` also times, ``--pairs`` times, each part of
what the report adds, each time in a fresh process on a folder the run wrote (medians,
CPU): matplotlib's import, the figures described, drawn (laid out, then rasterised) and
written as PNGs, the page; then the same figures drawn again on the figures kept (as
the run draws a shape's second figure) with and without their texts, and matplotlib's
import with ``Artist.set``'s generated docstrings left out (a measurement of where the
floor is: cam-cosim never does this).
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


def _parts_child(folder: Path, leave_docstrings: bool) -> None:
    """In a fresh process: print the CPU (s) of each part of the report of ``folder``
    (what ``run`` adds once its results are written), as JSON."""
    clock = time.process_time
    from cam_cosim.output import report
    from cam_cosim.output import results  # noqa: F401  (what run --no-plots has loaded)
    from cam_cosim.output.csv_files import read_csv

    doc = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    system, _ = report._system_of(folder, None)
    data = {n: read_csv(folder / e["csv"])[0] for n, e in doc["variants"].items()}
    labels = {n: e["label"] for n, e in doc["variants"].items()}
    parts = {}
    start = clock()
    if leave_docstrings:   # measured only: what matplotlib's import costs without them
        import matplotlib.artist
        matplotlib.artist.Artist._update_set_signature_and_docstring = classmethod(
            lambda cls: None)
    import matplotlib
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    from cam_cosim.output import plots
    parts["import_s"] = clock() - start
    if leave_docstrings:
        print(json.dumps(parts))
        return
    start = clock()
    specs = plots.figure_specs(data, system.metrics, labels, system.plots,
                               system.paper.captions() if system.paper else None)
    parts["specs_s"] = clock() - start
    # As plots.write_figures draws them (its hinting, its figures and legends kept).
    hinting = {"text.hinting": plots.PNG_TEXT_HINTING}
    reuse: dict = {}
    legends: dict = {}
    for what in ("render_s", "draw_s", "png_s"):
        parts[what] = 0.0
    with tempfile.TemporaryDirectory(prefix="bench-parts-") as tmp, \
            matplotlib.rc_context(hinting):
        for name, spec in specs:
            start = clock()
            fig = plots.render_figure(spec, reuse) if isinstance(spec, plots.TraceFigure) \
                else spec()
            parts["render_s"] += clock() - start
            start = clock()
            pixels = plots.figure_image(fig, legends)
            parts["draw_s"] += clock() - start
            start = clock()
            plots.write_png(pixels, Path(tmp) / name, fig.get_dpi(), plots.PNG_COLORS)
            parts["png_s"] += clock() - start
    start = clock()
    report.write_report(folder, system, figures=specs)
    parts["page_s"] = clock() - start
    for texts, key in ((True, "again_draw_s"), (False, "again_draw_without_texts_s")):
        parts[key] = 0.0
        with matplotlib.rc_context(hinting):
            for name, spec in specs:
                if not isinstance(spec, plots.TraceFigure):
                    continue
                fig = plots.render_figure(spec, reuse)
                if not texts:
                    for artist in [*fig.texts, *fig.legends,
                                   *(t for ax in fig.axes for t in ax.texts)]:
                        artist.set_visible(False)
                    for ax in fig.axes:
                        ax.tick_params(labelleft=False, labelbottom=False)
                        ax.xaxis.label.set_visible(False)
                        ax.yaxis.label.set_visible(False)
                        ax.yaxis.offsetText.set_visible(False)
                start = clock()
                plots.figure_image(fig, {})
                parts[key] += clock() - start
    parts["figures"] = len(specs)
    print(json.dumps(parts))


def _parts(folder: Path, repeat: int) -> dict[str, float]:
    """The medians of :func:`_parts_child`, each run in a fresh process."""
    runs = []
    for leave in (False, True):
        for _ in range(repeat):
            argv = [sys.executable, __file__, "--parts-of", str(folder)] \
                + (["--leave-docstrings"] if leave else [])
            got = subprocess.run(argv, capture_output=True, text=True, env=_ENV)
            if got.returncode != 0:
                raise SystemExit(f"{' '.join(argv)} failed:\n{got.stderr[-2000:]}")
            doc = json.loads(got.stdout.strip().splitlines()[-1])
            runs.append({("import_without_docstrings_s" if leave and k == "import_s" else k): v
                         for k, v in doc.items()})
    keys = dict.fromkeys(k for r in runs for k in r)
    return {k: statistics.median(r[k] for r in runs if k in r) for k in keys}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--cases", default="b,c")
    parser.add_argument("--browser", action="store_true",
                        help="also time report.html opening in headless Chromium")
    parser.add_argument("--parts", action="store_true",
                        help="also time each part of the report, in fresh processes")
    parser.add_argument("--parts-of", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--leave-docstrings", action="store_true", help=argparse.SUPPRESS)
    add_json_argument(parser)
    args = parser.parse_args(argv)
    if args.parts_of is not None:
        _parts_child(args.parts_of, args.leave_docstrings)
        return 0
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
            if args.parts:
                got = _parts(Path(tmp) / f"{case}-full-0", args.pairs)
                for name, value in got.items():
                    figures[f"{key}.parts.{name}"] = round(value, 3)
                added = sum(got[k] for k in ("import_s", "specs_s", "render_s", "draw_s",
                                             "png_s", "page_s"))
                figures[f"{key}.parts.sum_s"] = round(added, 3)
                print(f"{key}: the report's parts (CPU, medians of {args.pairs} fresh "
                      f"processes): import of matplotlib {got['import_s']:.2f} s (without "
                      f"Artist.set's docstrings {got['import_without_docstrings_s']:.2f}), "
                      f"figures described {got['specs_s']:.2f}, laid out {got['render_s']:.2f}"
                      f", drawn {got['draw_s']:.2f}, PNGs {got['png_s']:.2f}, page "
                      f"{got['page_s']:.2f}: {added:.2f} s for {int(got['figures'])} figures;"
                      f" drawn again {got['again_draw_s']:.2f} s, without their texts "
                      f"{got['again_draw_without_texts_s']:.2f} s")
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
