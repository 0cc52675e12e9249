"""Sweep throughput: 1 and 2 local workers, a Dask LocalCluster, and the cost per point.

Usage::

    python benchmarks/bench_sweep.py [--points 20] [--stop 5.0] [--repeat 2] [--json PATH]

A grid over the cable arm's cable stiffness (Case B on the cable profile, 1 ms, the
hand-tuned FNTSMC-LESO and PID, ``--stop`` seconds) is swept, in one run:

* **1 worker** and **2 workers**: :func:`cam_cosim.sweep` on local processes;
* **Dask**: the same on a ``distributed.LocalCluster`` of 2 single-threaded worker
  processes.

Prints the throughput (runs per second) of each, the parallel efficiency
``throughput(2) / (2 * throughput(1))`` (target >= 0.9), the overhead per run of the 1-worker
sweep over the bare evaluations, and whether the 2-worker and Dask sweeps wrote exactly the
1-worker sweep's ``points.csv`` (wall times aside). The efficiency is split into the runs'
own slowdown when two run at once and the scheduling and idle time, and a pure-Python loop
is timed alone and two at once, the machine's own limit on a 2-worker speedup.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

import cam_cosim  # noqa: E402
from cam_cosim.engine.execution import Execution  # noqa: E402
from cam_cosim.tuning.sweeps import SweepTask, sweep_points  # noqa: E402
from cam_cosim.scenario.toml_writer import dump_document  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _scenario(folder: Path, points: int, stop: float) -> Path:
    import tomllib
    source = ROOT / "tests" / "data" / "case_b_1ms" / "case_b_cable.toml"
    doc = tomllib.loads(source.read_text())
    doc["simulation"]["stop"] = stop
    doc["metrics"]["window"] = [0.0, stop]
    for inst in doc["instances"].values():       # parameter files relative to the source
        if "parameters_file" in inst:
            inst["parameters_file"] = str(source.parent / inst["parameters_file"])
    for variant in doc.get("compare", {}).values():
        for inst in variant.get("instances", {}).values():
            if "parameters_file" in inst:
                inst["parameters_file"] = str(source.parent / inst["parameters_file"])
    factors = [1.0 + 0.5 * i for i in range(points)]
    doc["sweep"] = {"grid": {"arm.Ks1": [125.69347283428334 * f for f in factors]},
                    "variants": ["fntsmc_leso_hand", "pid_hand"]}
    path = folder / "bench_sweep.toml"
    path.write_text(dump_document(doc))
    return path


def _rows(out: Path) -> list[list[str]]:
    with (out / "points.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    wall = rows[0].index("wall_s")
    return [r[:wall] + r[wall + 1:] for r in rows]


def _busy(out: Path) -> float:
    """The runs' own wall times, summed (what points.csv records per run)."""
    with (out / "points.csv").open(newline="") as fh:
        return sum(float(r["wall_s"]) for r in csv.DictReader(fh))


def _spin(n: int) -> float:
    """A pure-Python loop, no memory traffic to speak of; its wall time (s)."""
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x = (x + i * i) % 1000003
    return time.perf_counter() - t0


def _concurrency_slowdown(n: int = 4_000_000, repeat: int = 3) -> float:
    """How much slower the same CPU-bound loop runs in each of 2 processes at once than in
    one process alone: the machine's own limit on a 2-worker speedup (best of ``repeat``)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as pool:
        list(pool.map(_spin, [1000, 1000]))                      # both started
        alone = min(pool.submit(_spin, n).result() for _ in range(repeat))
        together = min(max(pool.map(_spin, [n, n])) for _ in range(repeat))
    return together / alone


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=20)
    parser.add_argument("--stop", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=2, help="interleaved repetitions (best)")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    figures = Figures("bench_sweep")
    quiet = lambda *_: None  # noqa: E731
    workers = {"workers_1": 1, "workers_2": 2, "dask_2": 2}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scenario = cam_cosim.load_scenario(_scenario(tmp, args.points, args.stop))
        spec = scenario.system.sweep
        variants = {v: scenario.variants[v] for v in spec.variants}
        names, _, values = sweep_points(spec)
        n = len(values) * len(variants)
        SweepTask(variants, names).evaluate((0, *values[0]))   # warm: extraction, imports
        t0 = time.perf_counter()
        for resolved in variants.values():   # once per process and variant
            Execution(resolved).close()
        setup = time.perf_counter() - t0
        from distributed import LocalCluster
        best: dict[str, tuple[float, Path]] = {}
        # Interleaved, best of --repeat: the machine's speed drifts by up to 2x.
        for r in range(args.repeat):
            for name in ("workers_1", "workers_2"):
                out = tmp / f"{name}_{r}"
                t0 = time.perf_counter()
                cam_cosim.sweep(scenario, out, workers=workers[name], progress=False,
                                plots=False, echo=quiet)
                wall = time.perf_counter() - t0
                if wall < best.get(name, (float("inf"),))[0]:
                    best[name] = (wall, out)
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                out = tmp / f"dask_2_{r}"
                t0 = time.perf_counter()
                cam_cosim.sweep(scenario, out, scheduler=cluster.scheduler_address,
                                progress=False, plots=False, echo=quiet)
                wall = time.perf_counter() - t0
                if wall < best.get("dask_2", (float("inf"),))[0]:
                    best["dask_2"] = (wall, out)
        reference = _rows(tmp / "workers_1_0")
        same = {name: all(_rows(tmp / f"{name}_{r}") == reference for r in range(args.repeat))
                for name in ("workers_2", "dask_2")}
        overhead = {name: (workers[name] * wall - _busy(out)) / n
                    for name, (wall, out) in best.items()}
        busy = {name: _busy(out) for name, (_, out) in best.items()}
    slowdown = _concurrency_slowdown()
    print(f"{n} runs ({args.points} points x {len(variants)} variants, {args.stop} s each), "
          f"best of {args.repeat} interleaved")
    figures["runs"] = n
    for name, (wall, _) in best.items():
        figures[f"{name}.wall_s"] = wall
        figures[f"{name}.runs_per_s"] = n / wall
        figures[f"{name}.overhead_per_run_s"] = overhead[name]
        print(f"  {name:10s} {wall:8.2f} s   {n / wall:6.2f} runs/s   scheduling and idle "
              f"per run {1e3 * overhead[name]:7.1f} ms")
    efficiency = best["workers_1"][0] / (2 * best["workers_2"][0])
    figures["parallel_efficiency"] = efficiency
    figures["parallel_efficiency_target_met"] = efficiency >= 0.9
    figures["setup_s"] = setup
    figures["same_result.workers_2"] = same["workers_2"]
    figures["same_result.dask"] = same["dask_2"]
    # The efficiency splits into the runs' own slowdown with two at once (their summed wall
    # times, 1 worker over 2) and the scheduling and idle time.
    runs_ratio = busy["workers_1"] / busy["workers_2"]
    figures["runs_slowdown_2_workers"] = 1.0 / runs_ratio
    figures["efficiency_if_scheduling_were_free"] = runs_ratio * (
        best["workers_1"][0] / busy["workers_1"])
    figures["cpu_loop_slowdown_2_processes"] = slowdown
    print(f"  parallel efficiency (2 workers): {efficiency:.3f}   (target >= 0.9)")
    print(f"    the runs themselves take {1.0 / runs_ratio:.3f}x as long two at once; "
          f"with free scheduling the efficiency would be "
          f"{figures['efficiency_if_scheduling_were_free']:.3f}")
    print(f"    a pure-Python loop takes {slowdown:.3f}x as long in each of 2 processes at "
          "once as alone (the machine's own limit)")
    print(f"  setting up the instances of {len(variants)} variants: {setup:.2f} s (once per "
          "process)")
    print(f"  same points.csv as 1 worker: 2 workers {same['workers_2']}, Dask LocalCluster "
          f"{same['dask_2']}")
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
