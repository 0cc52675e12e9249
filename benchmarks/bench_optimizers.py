"""Compare SSA, ISSA (and its ablations) and ABC under one evaluation budget.

Usage::

    python benchmarks/bench_optimizers.py [--seeds 20] [--dim 8] [--budget 1020]
                                          [--population 20] [--shifted] [--rotated]

Every algorithm gets the same number of objective evaluations (``--budget``, initial
population included; the default 1020 is the paper's SSA/ISSA setting N = 20, T_max = 50).
SSA and ISSA run their schedules over ``ceil((budget - N) / N)`` iterations; ABC runs until
the budget is spent. For each function the table gives the median, best and worst final
value over the seeds and the two-sided Wilcoxon rank-sum p-value of each algorithm against
SSA (``p < 0.05``: the difference is significant; look at the medians for its sign).

``--shifted`` adds the same functions with their minimizer moved away from the origin, which
shows whether an operator profits from the optimum being at ``x = 0``; ``--rotated`` adds them
rotated about the minimizer (non-separable), which shows whether an operator profits from
moving one coordinate at a time.

The output is a Markdown table, ready for ``docs/optimizers.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import ranksums

from benchmark_functions import (BENCHMARKS, BenchmarkFunction, random_rotation, rotated,
                                 shifted)

try:
    from cam_cosim.tuning.optimize import minimize
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from cam_cosim.tuning.optimize import minimize

ALGORITHMS = {
    "SSA": dict(algorithm="ssa"),
    "ISSA": dict(algorithm="issa"),
    "ISSA-cloud-only": dict(algorithm="issa", weight=False),
    "ISSA-weight-only": dict(algorithm="issa", cloud=False),
    "ISSA-printed-eq55": dict(algorithm="issa", follower="printed"),
    "ABC (limit 5)": dict(algorithm="abc", limit=5),
    "ABC (limit SN*D)": dict(algorithm="abc", limit=None),  # filled in by run()
}
"""Label -> keyword arguments of :func:`cam_cosim.tuning.optimize.minimize`."""

SHIFT_SEED = 2024
ROTATION_SEED = 7


def shifted_functions(dimension: int) -> list[BenchmarkFunction]:
    """The benchmark functions with the minimizer moved by up to 40 % of the half-width.

    Parameters
    ----------
    dimension : int
        Number of dimensions.

    Returns
    -------
    list of BenchmarkFunction
        One shifted function per entry of ``BENCHMARKS``, same box, fixed shift.
    """
    rng = np.random.default_rng(SHIFT_SEED)
    out = []
    for fn in BENCHMARKS.values():
        centre = fn.minimizer(dimension)
        half = 0.5 * (fn.high - fn.low)
        target = rng.uniform(-0.4 * half, 0.4 * half, size=dimension)
        out.append(shifted(fn, target - centre))
    return out


def rotated_functions(dimension: int) -> list[BenchmarkFunction]:
    """The benchmark functions rotated about their minimizer by one fixed random rotation.

    Parameters
    ----------
    dimension : int
        Number of dimensions.

    Returns
    -------
    list of BenchmarkFunction
        One rotated function per entry of ``BENCHMARKS``.
    """
    matrix = random_rotation(dimension, ROTATION_SEED)
    return [rotated(fn, matrix) for fn in BENCHMARKS.values()]


def run(functions: list[BenchmarkFunction], dimension: int, seeds: int, budget: int,
        population: int) -> dict[str, dict[str, np.ndarray]]:
    """Final best value of every algorithm, function and seed.

    Parameters
    ----------
    functions : list of BenchmarkFunction
        The functions.
    dimension : int
        Number of dimensions.
    seeds : int
        Runs per algorithm and function; seed ``k`` is used for run ``k``.
    budget : int
        Objective evaluations per run, initial population included.
    population : int
        Population size (salps, or food sources for ABC).

    Returns
    -------
    dict
        ``results[function][algorithm]`` is an array of ``seeds`` final values.
    """
    results: dict[str, dict[str, np.ndarray]] = {}
    for fn in functions:
        results[fn.name] = {}
        for label, kwargs in ALGORITHMS.items():
            if kwargs.get("limit", 0) is None:
                # Karaboga's usual setting: limit = SN * D.
                kwargs = {**kwargs, "limit": population * dimension}
            values = []
            for seed in range(seeds):
                res = minimize(fn.function, fn.bounds(dimension), population=population,
                               iterations=None, max_evaluations=budget, seed=seed, **kwargs)
                if res.n_evaluations != budget:
                    raise RuntimeError(f"{label} used {res.n_evaluations} evaluations, "
                                       f"not {budget}")
                values.append(res.fun)
            results[fn.name][label] = np.array(values)
    return results


def table(results: dict[str, dict[str, np.ndarray]]) -> str:
    """Markdown table: median, best, worst and rank-sum p-value against SSA.

    Parameters
    ----------
    results : dict
        As returned by :func:`run`.

    Returns
    -------
    str
        The table.
    """
    lines = ["| function | algorithm | median | best | worst | p vs SSA |",
             "|---|---|---:|---:|---:|---:|"]
    for fname, by_alg in results.items():
        reference = by_alg["SSA"]
        for label, values in by_alg.items():
            p = "" if label == "SSA" else f"{ranksums(values, reference).pvalue:.2g}"
            lines.append(f"| {fname} | {label} | {np.median(values):.3g} | "
                         f"{np.min(values):.3g} | {np.max(values):.3g} | {p} |")
    return "\n".join(lines)


def verdict(results: dict[str, dict[str, np.ndarray]]) -> str:
    """One line per function: is ISSA better than SSA (median and p < 0.05)?

    Parameters
    ----------
    results : dict
        As returned by :func:`run`.

    Returns
    -------
    str
        The summary.
    """
    lines = []
    for fname, by_alg in results.items():
        issa, ssa = by_alg["ISSA"], by_alg["SSA"]
        p = ranksums(issa, ssa).pvalue
        if p >= 0.05:
            word = "no significant difference"
        elif np.median(issa) < np.median(ssa):
            word = "ISSA better"
        else:
            word = "ISSA worse"
        lines.append(f"- {fname}: {word} (median {np.median(issa):.3g} vs "
                     f"{np.median(ssa):.3g}, p = {p:.2g})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code, 0 on success.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="runs per cell (default 20)")
    parser.add_argument("--dim", type=int, default=8, help="dimensions (default 8)")
    parser.add_argument("--budget", type=int, default=1020,
                        help="objective evaluations per run (default 1020 = 20 * (1 + 50))")
    parser.add_argument("--population", type=int, default=20,
                        help="salps / food sources (default 20)")
    parser.add_argument("--shifted", action="store_true",
                        help="also run the functions with the minimizer moved off the origin")
    parser.add_argument("--rotated", action="store_true",
                        help="also run the functions rotated about the minimizer")
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error("--seeds must be at least 2 for a rank-sum test")

    functions = list(BENCHMARKS.values())
    if args.shifted:
        functions += shifted_functions(args.dim)
    if args.rotated:
        functions += rotated_functions(args.dim)
    start = time.perf_counter()
    results = run(functions, args.dim, args.seeds, args.budget, args.population)
    elapsed = time.perf_counter() - start
    print(f"{args.dim}-D, {args.seeds} seeds, {args.budget} evaluations per run, "
          f"population {args.population}; final best value (minimum 0)\n")
    print(table(results))
    print("\nISSA vs SSA (two-sided Wilcoxon rank-sum, 5 %):")
    print(verdict(results))
    print(f"\n({elapsed:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
