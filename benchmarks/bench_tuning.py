"""Tuning throughput on Case A: parallel efficiency, and what stopping losing candidates saves.

Usage::

    python benchmarks/bench_tuning.py [--population 20] [--iterations 50] [--workers 2]
                                      [--evals 120] [--repeat 2] [--fmus native|pythonfmu]
                                      [--json PATH]

Measured in this run, on ``scenarios/case_a.toml`` (its own horizon and step, 5 s at 0.1 ms;
its ``[tune]``, the paper's procedure on Case A alone), on the native FMUs by default:

1. **Throughput.** Evaluations per second of one batch of ``--evals`` candidates (uniform
   in the ``[tune]`` search coordinates) in this process and on ``--workers`` worker
   processes, at the steady state: the FMUs instantiated and the batch run once before the
   clock starts; the parallel
   efficiency ``E = rate(workers) / (workers * rate(1))`` (target >= 0.9 on 2 workers).
2. **Cutoffs.** The same ISSA run (N = ``--population``, T = ``--iterations``, the
   scenario's seed) through :func:`cam_cosim.tuning.tuning.tune` on ``--workers`` workers, with
   cutoffs (a candidate's simulation stops once its running objective exceeds the best
   value before its batch) and without, start-up included, ``--repeat`` times each,
   interleaved; the best time of each is compared. Reported: both wall
   times and the speedup, the mean fraction of the horizon simulated per evaluation, the
   evaluations stopped, and whether the results are identical: the same best point and
   value, the same food source after every iteration, the same tuned TOML.

Target: a full ISSA run (N = 20, T = 50) in at most 60 s on 2 workers, with cutoffs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

from cam_cosim.engine.evaluators import ProcessPoolEvaluator, SerialEvaluator  # noqa: E402
from cam_cosim.tuning.objective import TuningObjective  # noqa: E402
from cam_cosim.scenario.load import load_scenario  # noqa: E402
from cam_cosim.tuning.tuning import tune, tuning_spec  # noqa: E402

CASE_A = Path(__file__).resolve().parents[1] / "scenarios" / "case_a.toml"
FULL_RUN_TARGET_S = 60.0
EFFICIENCY_TARGET = 0.9


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def throughput(objective: TuningObjective, X: np.ndarray, workers: int):
    """``(eval/s, start-up s, evaluations)`` of ``workers`` processes on ``X``.

    Start-up (worker processes, FMU instantiation) is one warm-up evaluation per worker,
    outside the timed batch; then the batch runs once untimed, so that every worker has
    evaluated (a worker still starting may leave both warm-up evaluations to the other), and
    the timed batch is the second: the steady-state rate a tuning's iterations see.
    """
    t0 = time.perf_counter()
    pool = SerialEvaluator(objective) if workers == 1 else \
        ProcessPoolEvaluator(objective, workers)
    inf = np.full(len(X), np.inf)
    try:
        list(pool.imap(np.repeat(X[:1], workers, axis=0), inf[:workers]))
        startup = time.perf_counter() - t0
        list(pool.imap(X, inf))
        t1 = time.perf_counter()
        results = list(pool.imap(X, inf))
        elapsed = time.perf_counter() - t1
    finally:
        pool.close()
    return len(X) / elapsed, startup, results


def timed_tuning(scenario, out: Path, cutoffs: bool, population: int, iterations: int,
                 workers: int):
    t0 = time.perf_counter()
    report = tune(scenario, out, ["issa"], population=population, iterations=iterations,
                  runs=1, workers=workers, cutoffs=cutoffs, progress=False,
                  echo=lambda *_: None)
    return time.perf_counter() - t0, report.runs["issa"][0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--population", type=int, default=20)
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--evals", type=int, default=120,
                        help="candidates in the throughput batch (default 120: a native "
                             "evaluation is about 40 ms, and a shorter batch measures noise)")
    parser.add_argument("--repeat", type=int, default=2,
                        help="ISSA runs with and without cutoffs, interleaved; the best of "
                             "each is compared (default 2)")
    parser.add_argument("--fmus", choices=("native", "pythonfmu"), default="native",
                        help="the set of built-in FMUs (default native)")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    if (args.evals < 2 or args.workers < 2 or args.population < 2 or args.iterations < 1
            or args.repeat < 1):
        parser.error("--evals, --workers and --population must be at least 2, "
                     "--iterations and --repeat at least 1")
    figures = Figures("bench_tuning")

    scenario = load_scenario(CASE_A, run=False, tuning=True, fmus=args.fmus)
    resolved = scenario.tuning
    spec = tuning_spec(scenario)
    sim = resolved.system.simulation
    print(f"Case A: {CASE_A.name} ({args.fmus} FMUs), {sim.stop - sim.start:g} s at h = {sim.step:g} s "
          f"({resolved.n_steps} steps), {len(resolved.names)} FMUs, {len(spec.names)} tuned "
          f"parameters, objective {spec.objective}")
    figures["steps"] = resolved.n_steps

    # 1. throughput and parallel efficiency
    rng = np.random.default_rng(spec.seed)
    lo, hi = np.array(spec.search_bounds()).T
    X = spec.to_values(rng.uniform(lo, hi, size=(args.evals, len(lo))))
    objective = TuningObjective(resolved, spec)
    rate1, startup1, res1 = throughput(objective, X, 1)
    rate_n, startup_n, res_n = throughput(objective, X, args.workers)
    same = [a.value for a in res1] == [b.value for b in res_n]
    efficiency = rate_n / (args.workers * rate1)
    print(f"\nthroughput over {len(X)} candidates, FMUs already instantiated:")
    print(f"  1 worker : {rate1:6.2f} eval/s  ({1e3 / rate1:6.1f} ms/eval)")
    print(f"  {args.workers} workers: {rate_n:6.2f} eval/s  ({1e3 / rate_n:6.1f} ms/eval; "
          f"start-up {startup_n:.2f} s)")
    print(f"  the same objective values on 1 and {args.workers} workers: {same}")
    print(f"  parallel efficiency: {efficiency:.3f} (target >= {EFFICIENCY_TARGET})  "
          f"{verdict(efficiency >= EFFICIENCY_TARGET)}")
    figures.values.update({"throughput.rate_1": rate1, "throughput.rate_n": rate_n,
                           "throughput.workers": args.workers,
                           "throughput.efficiency": efficiency,
                           "throughput.same_values": same})

    # 2. the same ISSA run with and without cutoffs
    print(f"\nISSA, N = {args.population}, T = {args.iterations}, seed {spec.seed}, on "
          f"{args.workers} workers (start-up included):")
    with tempfile.TemporaryDirectory(prefix="bench_tuning_") as tmp:
        tmp = Path(tmp)
        times = {True: [], False: []}
        for r in range(args.repeat):   # interleaved, so that a slow spell hits both
            for cutoffs in (True, False):
                s, result = timed_tuning(scenario, tmp / f"{cutoffs}_{r}", cutoffs,
                                         args.population, args.iterations, args.workers)
                times[cutoffs].append(s)
                if cutoffs:
                    cut = result
                else:
                    full = result
        with_s, without_s = min(times[True]), min(times[False])
        same_toml = ((tmp / f"True_{args.repeat - 1}" / "tuned_issa.toml").read_text()
                     == (tmp / f"False_{args.repeat - 1}" / "tuned_issa.toml").read_text())
    same_sources = ([h["food_source"] for h in cut.history]
                    == [h["food_source"] for h in full.history])
    identical = (cut.x == full.x and cut.fun == full.fun and same_sources and same_toml)
    each = {c: ", ".join(f"{t:.1f}" for t in times[c]) for c in times}
    print(f"  without cutoffs: {without_s:7.1f} s (best of {each[False]}), "
          f"{full.n_evaluations} evaluations, mean simulated fraction "
          f"{full.simulated_fraction:.3f}")
    print(f"  with cutoffs   : {with_s:7.1f} s (best of {each[True]}), {cut.n_stopped} of "
          f"{cut.n_evaluations} stopped early, mean simulated fraction "
          f"{cut.simulated_fraction:.3f}")
    print(f"  speedup {without_s / with_s:.2f}x; best {cut.fun:.9g} vs {full.fun:.9g}; "
          f"identical results (best point and value, food sources, tuned TOML): {identical}")
    ok = with_s <= FULL_RUN_TARGET_S
    full_budget = args.population == 20 and args.iterations == 50
    print(f"  target: a full ISSA run (N = 20, T = 50) in at most {FULL_RUN_TARGET_S:g} s on "
          f"2 workers: {with_s:.1f} s  "
          + (verdict(ok) if full_budget and args.workers == 2
             else "(not judged: another budget or worker count)"))
    figures.values.update({
        "cutoffs.population": args.population, "cutoffs.iterations": args.iterations,
        "cutoffs.workers": args.workers, "cutoffs.with_s": with_s,
        "cutoffs.with_s_each": times[True], "cutoffs.without_s_each": times[False],
        "cutoffs.without_s": without_s, "cutoffs.speedup": without_s / with_s,
        "cutoffs.evaluations": cut.n_evaluations, "cutoffs.stopped": cut.n_stopped,
        "cutoffs.simulated_fraction_with": cut.simulated_fraction,
        "cutoffs.simulated_fraction_without": full.simulated_fraction,
        "cutoffs.identical": identical, "cutoffs.best": cut.fun,
        "cutoffs.target_s": FULL_RUN_TARGET_S,
        "cutoffs.target_met": bool(ok and full_budget and args.workers == 2)})
    figures.write(args.json)
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
