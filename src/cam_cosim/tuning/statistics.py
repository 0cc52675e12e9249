"""Which optimizer is better, and by how much: rank-sum tests with a Holm correction.

The paper runs each algorithm 10 times and reports the best run. Whether one algorithm
beats another is a question about all the runs: :func:`compare_runs` takes the final
objective of every run of every algorithm and, for each pair of algorithms, gives

* the two-sided Wilcoxon rank-sum (Mann-Whitney U) test's p-value, exact for small samples
  without ties (:func:`scipy.stats.mannwhitneyu`, ``method="auto"``);
* the p-value adjusted by Holm's step-down method over all the pairs compared, which
  keeps the chance of any false claim among them at most the level;
* the Vargha-Delaney effect size ``A12 = P(a < b) + P(a = b) / 2``: the probability that a
  run of the first algorithm ends lower (better) than a run of the second, 0.5 for no
  difference; 0.71 or more (0.29 or less) is conventionally "large".
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Mapping, Sequence

import numpy as np
from scipy.stats import mannwhitneyu

__all__ = ["Comparison", "holm", "vargha_delaney", "compare_runs"]


@dataclass(frozen=True)
class Comparison:
    """One pair of algorithms: ``a`` against ``b`` (objectives: lower is better)."""

    a: str
    b: str
    median_a: float
    median_b: float
    p: float
    p_holm: float
    a12: float

    def as_dict(self) -> dict:
        return {"a": self.a, "b": self.b, "median_a": self.median_a,
                "median_b": self.median_b, "p": self.p, "p_holm": self.p_holm,
                "a12": self.a12}


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of ``m`` p-values (same order as given).

    The ``k``-th smallest p (from 0) is multiplied by ``m - k``, made non-decreasing along
    the order, and capped at 1.
    """
    p = np.asarray(p_values, dtype=float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * p[i]))
        adjusted[i] = running
    return adjusted.tolist()


def vargha_delaney(a: Sequence[float], b: Sequence[float]) -> float:
    """``A12``: the probability that a value of ``a`` is below one of ``b`` (ties half)."""
    x = np.asarray(a, dtype=float)[:, None]
    y = np.asarray(b, dtype=float)[None, :]
    return float((np.count_nonzero(x < y) + 0.5 * np.count_nonzero(x == y)) / (x.size * y.size))


def compare_runs(values: Mapping[str, Sequence[float]]) -> list[Comparison]:
    """Every pair of algorithms, in the order given, tested on their runs' final objectives.

    Parameters
    ----------
    values : mapping of str to sequence of float
        Per algorithm, the final objective of each run (at least two runs each; lower is
        better). Penalised runs count as their penalty: a failure is a bad result.

    Returns
    -------
    list of Comparison
        One per pair ``(a, b)`` with ``a`` before ``b`` in ``values``; empty with fewer
        than two algorithms.
    """
    names = [n for n in values if len(values[n]) >= 2]
    pairs = list(combinations(names, 2))
    raw = [float(mannwhitneyu(values[a], values[b], alternative="two-sided").pvalue)
           for a, b in pairs]
    adjusted = holm(raw) if raw else []
    return [Comparison(a, b, float(np.median(values[a])), float(np.median(values[b])), p, q,
                       vargha_delaney(values[a], values[b]))
            for (a, b), p, q in zip(pairs, raw, adjusted)]
