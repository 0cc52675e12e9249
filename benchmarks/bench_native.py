"""Native (C) FMUs against pythonfmu FMUs, and the master's share of a step.

Usage::

    python benchmarks/bench_native.py [--stop 2] [--repeat 3] [--tuning] [--cli] [--json PATH]

For Case B (its first variant, at 0.1 ms), Case C, the coupled Case C and one Case A tuning
evaluation (the Case A system of tuning_fntsmc_leso.toml, 5 s at 0.1 ms), measured in the same
run, best of ``--repeat`` reused executions, interleaved:

* ``pythonfmu``: the pythonfmu FMUs on the Python master;
* ``native, python master``: the native FMUs on the Python master (``use_lane = False``);
* ``native, lane``: the native FMUs on the compiled stepping lane (the default).

The targets are checked on the native lane over each case's full horizon (5 s, 35 s), since
the native FMUs' cost per simulated second depends on the phase of the case.

It prints us per base step, the real-time factor (simulated seconds per wall second), the
speed-up over pythonfmu, and the master's share of a step on native FMUs,
``1 - lane / python master``: the part of a Python-master step that is the master's work
rather than the FMUs' (a lower bound: the lane's own bookkeeping is counted as FMU time).

``--tuning`` also times a full ISSA run of the shipped tuning procedure
(``tuning_fntsmc_leso.toml``: N = 20, T = 50, three conditions at 0.1 ms, 2 workers) on the
native FMUs (target 72 s: the 50 runs of the campaign of docs/cases.md within an hour on a
2-core machine); ``--cli`` times ``cam-cosim run scenarios/case_b.toml --fmus
native`` (all seven variants, plots included, FMUs already built; target 10 s).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

from cam_cosim.engine import algorithm  # noqa: E402
from cam_cosim.engine.execution import Execution  # noqa: E402
from cam_cosim.scenario.load import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
CASES = (("case_b", "case_b.toml", False), ("case_c", "case_c.toml", False),
         ("case_c_coupled", "case_c_coupled.toml", False),
         ("tuning_evaluation", "tuning_fntsmc_leso.toml", True))
ARMS = ("pythonfmu", "native, python master", "native, lane")
#: Wall seconds of one run of the shipped tuning procedure: the campaign's 50 runs in an hour.
TUNING_TARGET_S = 72.0
#: Real-time factor targets of issue 18 (native, lane).
TARGETS = {"case_b": 50.0, "case_c": 50.0, "case_c_coupled": 20.0}


def _resolved(path: Path, tuning: bool, fmus: str):
    if tuning:
        return load_scenario(path, run=False, tuning=True, fmus=fmus).tuning
    scenario = load_scenario(path, fmus=fmus)
    return scenario.variant(next(iter(scenario.variants)))


def _timed(execution: Execution, stop: float, lane: bool) -> float:
    algorithm.JacobiAlgorithm.use_lane = lane
    try:
        t0 = time.perf_counter()
        execution.run(stop=stop, raise_errors=True)
        return time.perf_counter() - t0
    finally:
        algorithm.JacobiAlgorithm.use_lane = True


def full_tuning(workers: int) -> float:
    """Wall seconds of ``cam-cosim tune tuning_fntsmc_leso.toml`` (ISSA, N 20, T 50: the
    shipped procedure, three conditions at 0.1 ms) on native FMUs."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cam_cosim.cli", "tune",
                        str(SCENARIOS / "tuning_fntsmc_leso.toml"), "--algorithm", "issa",
                        "--population", "20", "--iterations", "50", "--runs", "1",
                        "--workers", str(workers), "--fmus", "native", "--no-progress",
                        "--out", str(Path(tmp) / "t")], check=True, capture_output=True)
        return time.perf_counter() - t0


def cli_case_b() -> float:
    """Wall seconds of ``cam-cosim run scenarios/case_b.toml --fmus native`` (plots on)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cam_cosim.cli", "run",
                        str(SCENARIOS / "case_b.toml"), "--fmus", "native",
                        "--out", str(Path(tmp) / "b")], check=True, capture_output=True)
        return time.perf_counter() - t0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=2.0,
                        help="simulated seconds per run of B and C (default 2)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    parser.add_argument("--tuning", action="store_true",
                        help="also time a full ISSA run of the shipped tuning procedure on native FMUs")
    parser.add_argument("--cli", action="store_true",
                        help="also time `cam-cosim run scenarios/case_b.toml --fmus native`")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    if args.repeat < 1 or not args.stop > 0:
        parser.error("--repeat must be >= 1 and --stop > 0")
    figures = Figures("bench_native")
    figures["stop_s"] = args.stop

    runs = {}
    for name, file, tuning in CASES:
        py = _resolved(SCENARIOS / file, tuning, "pythonfmu")
        c = _resolved(SCENARIOS / file, tuning, "native")
        stop = py.system.simulation.stop if tuning else args.stop
        runs[name] = (stop, py.system.simulation.step,
                      {"pythonfmu": (Execution(py), False),
                       "native, python master": (Execution(c), False),
                       "native, lane": (Execution(c), True)})
    times = {(name, arm): [] for name in runs for arm in ARMS}
    try:
        for name, (stop, _, arms) in runs.items():   # warm-up: instantiate, build the lane
            for arm, (execution, lane) in arms.items():
                _timed(execution, min(stop, 0.01), lane)
        for _ in range(args.repeat):
            for name, (stop, _, arms) in runs.items():
                for arm, (execution, lane) in arms.items():
                    times[(name, arm)].append(_timed(execution, stop, lane))
    finally:
        for _, _, arms in runs.values():
            for execution, _ in arms.values():
                execution.close()

    # The native lane over each case's full horizon: the cost per simulated second of the
    # native FMUs depends on the phase (take-off, hover, the arm's motion), so the target is
    # measured over the whole case, not the first seconds.
    full = {}
    for name, file, tuning in CASES:
        if tuning:
            continue
        resolved = _resolved(SCENARIOS / file, False, "native")
        stop = resolved.system.simulation.stop
        with Execution(resolved) as execution:
            _timed(execution, 0.01, True)
            full[name] = (stop, min(_timed(execution, stop, True) for _ in range(args.repeat)))

    print(f"B and C: {args.stop:g} s simulated per run; the Case A evaluation: its 5 s; best "
          f"of {args.repeat}, interleaved")
    header = (f"{'case':<18} {'FMUs':<22} {'us/step':>9} {'RTF':>9} {'speed-up':>9}")
    print(header)
    print("-" * len(header))
    ok_all = True
    for name, (stop, step, _) in runs.items():
        n = round(stop / step)
        base = min(times[(name, "pythonfmu")])
        for arm in ARMS:
            wall = min(times[(name, arm)])
            rtf = stop / wall
            key = f"{name}.{arm.replace(', ', '_').replace(' ', '_')}"
            print(f"{name:<18} {arm:<22} {wall / n * 1e6:>9.2f} {rtf:>9.1f} "
                  f"{base / wall:>8.1f}x")
            figures[f"{key}.us_per_step"] = wall / n * 1e6
            figures[f"{key}.real_time_factor"] = rtf
            figures[f"{key}.speedup_over_pythonfmu"] = base / wall
            figures[f"{key}.wall_s"] = wall
        master = 1.0 - min(times[(name, "native, lane")]) / min(
            times[(name, "native, python master")])
        print(f"{'':<18} master's share of a Python-master step on native FMUs: "
              f"{master * 100:.0f} %")
        figures[f"{name}.master_share_of_python_master_step"] = master
        if name in TARGETS:
            horizon, wall = full[name]
            rtf = horizon / wall
            ok = rtf >= TARGETS[name]
            ok_all &= ok
            print(f"{'':<18} native, lane, full {horizon:g} s: {wall:.3f} s, {rtf:.1f}x real "
                  f"time; target {TARGETS[name]:g}x: {'PASS' if ok else 'MISS'}")
            figures[f"{name}.native_lane_full_horizon_s"] = horizon
            figures[f"{name}.native_lane_full_horizon_wall_s"] = wall
            figures[f"{name}.native_lane_full_horizon_rtf"] = rtf
            figures[f"{name}.target_rtf"] = TARGETS[name]
            figures[f"{name}.target_met"] = bool(ok)
    if args.cli:
        wall = cli_case_b()
        ok = wall <= 10.0
        print(f"\ncam-cosim run scenarios/case_b.toml --fmus native (7 variants, plots): "
              f"{wall:.1f} s, target 10 s: {'PASS' if ok else 'MISS'}")
        figures["cli_case_b_native.wall_s"] = wall
        figures["cli_case_b_native.target_met"] = bool(ok)
    if args.tuning:
        workers = min(2, os.cpu_count() or 1)
        wall = full_tuning(workers)
        ok = wall <= TUNING_TARGET_S
        print(f"\nfull ISSA run of tuning_fntsmc_leso.toml (N 20, T 50, three conditions at "
              f"0.1 ms) on native FMUs, {workers} workers: {wall:.1f} s, target "
              f"{TUNING_TARGET_S:g} s: {'PASS' if ok else 'MISS'}")
        figures["full_tuning_native.wall_s"] = wall
        figures["full_tuning_native.workers"] = workers
        figures["full_tuning_native.target_met"] = bool(ok)
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
