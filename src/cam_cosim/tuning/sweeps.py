"""Parameter sweeps and Monte Carlo studies: every swept variant at every point.

A scenario's ``[sweep]`` table gives the points (:class:`~cam_cosim.scenario.system.SweepSpec`): a
grid, explicit points, or a seeded Monte Carlo draw. :func:`run_sweep` runs every variant
at every point on the tuner's evaluators (this process, local worker processes, or a Dask
cluster), each run a fresh reset of FMUs instantiated once per worker, and writes into the
output folder:

* ``sweep.json`` -- what the sweep is (scenario, points, variants, a digest of the systems
  and FMUs); a folder holding another sweep is refused, ``--resume`` continues this one.
* ``points.csv`` -- one row per (point, variant), in job order (points in order, the
  variants of a point together), appended and flushed as each finishes: the point, its
  parameter values, ``status`` (``ok``, or ``failed: <reason>`` for an FMU error or a
  non-finite value; a run that limit-cycles is finished, not failed; ``interrupted`` for
  the run in progress at Ctrl-C or SIGTERM, run again by ``--resume``), the wall time and
  every metric of ``[metrics]``. Values are written with ``repr`` (bit-exact).
* ``summary.md`` -- per variant, the mean, percentiles and worst of each metric, the
  failures, and where the ranking of the variants changes; ``summary.json`` -- when it
  finished and with which cam-cosim; ``plots/`` -- a box plot of every variant's score
  over the points, and a heat map per variant for a two-parameter grid (and of the best
  variant), a line per variant for a one-parameter grid, a heat map of every point and
  variant for explicit points; ``report.html`` -- the summary and the figures on one
  self-contained page (:mod:`cam_cosim.output.report`).

The ranking score of a run is the sum of ``rank_by`` (RMSE by default) over the error
signals reported in the ``[metrics]`` unit (errors with a unit of their own, such as a
position in metres beside angles in degrees, are left out of the sum); a failed run ranks
last. Every run is a pure function of its point and variant, so the result is the same
whatever the number of workers, and a resumed sweep ends with the same file as one that
was never interrupted.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy.special import ndtr, ndtri

from ..engine.evaluators import make_evaluator
from ..engine.execution import Execution
from ..errors import CamCosimError, Interrupted, Problem, StateFileError, UsageError
from ..output.metrics import (ERROR_METRICS, TORQUE_METRICS, compute_metrics, ringing_note,
                              torque_flag)
from ..output.plots import new_figure, save_figure
from ..output.progress import progress_bar
from ..output.report import RESOLVED_FILE, sweep_report
from ..output.results import run_stamp
from ..output.results_folder import ResultsFolder
from ..safe_io import (atomic_writer, command_inputs, input_file, make_folder, open_log,
                       read_capped, write_file)
from ..scenario.resolve import ResolvedSystem, Scenario
from ..scenario.schema import MAX_SWEEP_POINTS
from ..scenario.system import Distribution, Metrics, SweepSpec
from ..scenario.toml_writer import dump_scenario
from ..scenario.variables import typed_value
from ..state_files import SweepSettings, check_point_row, read_state
from .tuning_store import system_digest

__all__ = ["sweep_points", "SweepTask", "PointResult", "SweepReport", "run_sweep",
           "metric_columns", "read_points", "read_sweep_settings", "summarize",
           "target_distances",
           "SETTINGS_FILE", "POINTS_FILE", "FORMAT"]

SETTINGS_FILE = "sweep.json"
POINTS_FILE = "points.csv"
SUMMARY_FILE = "summary.md"
FORMAT = "cam-cosim sweep/1"
STATUS_OK = "ok"
#: The status of the run in progress when a sweep was interrupted (run again on resume).
STATUS_INTERRUPTED = "interrupted"
_FIXED = ("point", "name", "variant", "status", "wall_s")


# --------------------------------------------------------------------------- the points


def _draw(rng: np.random.Generator, d: Distribution, n: int) -> np.ndarray:
    if d.kind == "uniform":
        return rng.uniform(d.a, d.b, n)
    if d.kind == "loguniform":
        return 10.0 ** rng.uniform(math.log10(d.a), math.log10(d.b), n)
    if d.lo is None:
        return rng.normal(d.a, d.b, n)
    # Truncated normal by inverting the CDF: exact, and one uniform draw per sample.
    u = rng.uniform(ndtr((d.lo - d.a) / d.b), ndtr((d.hi - d.a) / d.b), n)
    return np.clip(d.a + d.b * ndtri(u), d.lo, d.hi)


def sweep_points(spec: SweepSpec) -> tuple[list[str], list[str], np.ndarray]:
    """The points of a sweep.

    Returns
    -------
    names : list of str
        The swept ``instance.parameter`` names (the columns).
    labels : list of str
        One name per point: ``g0000 ...`` (grid), the points' own names, ``mc0000 ...``
        (Monte Carlo).
    values : numpy.ndarray, shape (points, names)
        The values; NaN where an explicit point leaves a parameter as the scenario has it.
        Booleans become 0.0 and 1.0 (the task gives them back their FMU type). A Monte
        Carlo draw takes each parameter's column in the order of ``distributions`` from
        one ``numpy.random.default_rng(seed)``.
    """
    names = list(spec.names)
    if spec.grid:
        rows = list(itertools.product(*(values for _, values in spec.grid)))
        values = np.array([[float(v) for v in row] for row in rows], dtype=float)
        return names, [f"g{i:04d}" for i in range(len(rows))], values
    if spec.points:
        values = np.full((len(spec.points), len(names)), np.nan)
        for i, (_, pairs) in enumerate(spec.points):
            for name, v in pairs:
                values[i, names.index(name)] = float(v)
        return names, [label for label, _ in spec.points], values
    rng = np.random.default_rng(spec.seed)
    values = np.column_stack([_draw(rng, d, spec.samples) for _, d in spec.distributions]) \
        if spec.distributions else np.zeros((spec.samples, 0))
    return names, [f"mc{i:04d}" for i in range(spec.samples)], values


def metric_columns(metrics: Metrics) -> list[str]:
    """The metric columns of ``points.csv``: ``<error>.<metric>`` and ``<torque>.<metric>``
    (peak, reversals per second, chatter; :data:`cam_cosim.scenario.system.TORQUE_METRICS`)."""
    return ([f"{e.name}.{k}" for e in metrics.errors for k in ERROR_METRICS]
            + [f"{t}.{k}" for t in metrics.torques for k in TORQUE_METRICS])


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class PointResult:
    """One (point, variant) run: ``status``, wall time (s) and the metric values in the
    order of :func:`metric_columns` (NaN when failed)."""

    status: str
    wall: float
    values: tuple[float, ...]


def _one_line(exc) -> str:
    return " | ".join(str(exc).splitlines()) or type(exc).__name__


class SweepTask:
    """Picklable: run one variant at one point (what an evaluator runs).

    ``x`` is ``(variant index, value of each swept name...)``; NaN leaves a parameter as
    the scenario has it. Each process instantiates a variant's FMUs once, on first use,
    and resets them between runs.

    Parameters
    ----------
    variants : Mapping[str, ResolvedSystem]
        The swept variants, in order.
    names : sequence of str
        The swept ``instance.parameter`` names.
    """

    def __init__(self, variants: Mapping[str, ResolvedSystem], names: Sequence[str]):
        self.variants = dict(variants)
        self.names = list(names)
        self._order = list(self.variants)
        self._executions: dict[str, Execution] = {}
        first = next(iter(self.variants.values()))
        self.columns = metric_columns(first.system.metrics)

    def __getstate__(self):
        return {"variants": self.variants, "names": self.names}

    def __setstate__(self, state):
        self.__init__(state["variants"], state["names"])

    def evaluate(self, x: Sequence[float], cutoff: float = math.inf) -> PointResult:
        """Run variant ``x[0]`` with the point ``x[1:]``; never raises for the point's fault.

        ``cutoff`` is accepted for the evaluators' interface and ignored: a sweep runs
        every point to the end.
        """
        name = self._order[int(x[0])]
        resolved = self.variants[name]
        start = time.perf_counter()
        nan = (math.nan,) * len(self.columns)
        execution = self._executions.get(name)
        if execution is None:
            try:
                execution = self._executions[name] = Execution(resolved)
            except CamCosimError as exc:
                return PointResult(f"failed: cannot set up {name!r}: {_one_line(exc)}",
                                   time.perf_counter() - start, nan)
        parameters = {n: typed_value(resolved.index.variable(n), v)
                      for n, v in zip(self.names, x[1:]) if not math.isnan(v)}
        try:
            result = execution.run(parameters=parameters)
        except CamCosimError as exc:
            return PointResult(f"failed: {_one_line(exc)}", time.perf_counter() - start, nan)
        wall = time.perf_counter() - start
        if not result.complete:
            return PointResult(f"failed: {_one_line(result.error)}", wall, nan)
        try:
            m = compute_metrics(result.data, resolved.system.metrics)
        except ArithmeticError as exc:   # a diverged run's numbers: the point's fault
            return PointResult(f"failed: its metrics: {type(exc).__name__}: {exc}", wall,
                               nan)
        values = []
        for column in self.columns:
            signal, _, key = column.rpartition(".")
            group = m["torques"] if key in TORQUE_METRICS else m["errors"]
            values.append(float(group[signal][key]))
        return PointResult(STATUS_OK, wall, tuple(values))

    def close(self) -> None:
        """Free this process's FMU instances."""
        for execution in self._executions.values():
            execution.close()
        self._executions.clear()


# --------------------------------------------------------------------------- the files


def _fingerprint(scenario_path: str, variants: Mapping[str, ResolvedSystem],
                 names: Sequence[str], labels: Sequence[str], values: np.ndarray,
                 rank_by: str) -> dict:
    digest = hashlib.sha256(values.tobytes())
    digest.update(json.dumps([list(names), list(labels)]).encode())
    for name, resolved in variants.items():
        digest.update(f"{name}:{system_digest(resolved)}\n".encode())
    return {"format": FORMAT, "scenario": scenario_path, "variants": list(variants),
            "names": list(names), "points": len(labels), "rank_by": rank_by,
            "sha256": digest.hexdigest()}


def _header(names: Sequence[str], columns: Sequence[str]) -> list[str]:
    return list(_FIXED) + list(names) + list(columns)


def read_points(path: Path) -> tuple[list[str], list[list[str]]]:
    """``(header, rows)`` of a ``points.csv``; a last line cut short (the process killed
    while writing it) is left out. A regular file under its cap
    (:func:`cam_cosim.safe_io.input_file`), else a :class:`StateFileError`."""
    checked, problem = input_file(path, "state")
    if problem is not None:
        raise StateFileError([Problem(str(path), "<file>", problem)])
    text = read_capped(checked, "state").decode("utf-8", "replace")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        return [], []
    return rows[0], rows[1:]


def _read_settings(out_dir: Path) -> dict | None:
    """The folder's ``sweep.json`` through its schema
    (:class:`cam_cosim.state_files.SweepSettings`); None when there is none."""
    path = out_dir / SETTINGS_FILE
    if not os.path.lexists(path):
        return None
    return read_state(path, SweepSettings).model_dump(exclude_unset=True)


def read_sweep_settings(out_dir: Path) -> dict:
    """The ``sweep.json`` of a sweep folder (for ``--resume``).

    Raises
    ------
    UsageError
        If the folder holds no sweep.
    """
    saved = _read_settings(Path(out_dir))
    if saved is None or saved.get("format") != FORMAT:
        raise UsageError.single("--resume", f"{out_dir} is not a sweep folder (no "
                                            f"{SETTINGS_FILE})")
    return saved


# --------------------------------------------------------------------------- summary


@dataclass
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir : Path
    jobs : int
        Runs in the sweep (points x variants).
    done_before : int
        Runs found done in the folder (resumed).
    failed : int
        Runs whose status is not ``ok``.
    summary : str
        The text of ``summary.md``.
    plots : list of Path
    """

    out_dir: Path
    jobs: int
    done_before: int = 0
    failed: int = 0
    summary: str = ""
    plots: list[Path] = field(default_factory=list)


def _scores(rows, header, metrics: Metrics, rank_by: str) -> np.ndarray:
    cols = [header.index(f"{e.name}.{rank_by}") for e in metrics.errors if e.unit is None]
    out = np.full(len(rows), np.inf)
    for i, row in enumerate(rows):
        if row[3] == STATUS_OK and cols:
            value = sum(float(row[c]) for c in cols)
            out[i] = value if math.isfinite(value) else np.inf
    return out


def _smooth(rows, header, metrics: Metrics) -> np.ndarray:
    """Per row, whether every torque of the run is smooth: no limit cycle, and not at its
    limit for a tenth of the window (:func:`cam_cosim.output.metrics.torque_flag`)."""
    keys = ("limit_cycle_hz", "ripple_rms", "saturated_fraction")
    cols = [{k: header.index(f"{t}.{k}") for k in keys if f"{t}.{k}" in header}
            for t in metrics.torques]
    out = np.ones(len(rows), dtype=bool)
    for i, row in enumerate(rows):
        for c in cols:
            if torque_flag({k: float(row[j]) for k, j in c.items()}) is not None:
                out[i] = False
    return out


def _ringing(rows, header, metrics: Metrics) -> np.ndarray:
    """Per row, whether a torque of the run rings down over the window, as
    :func:`cam_cosim.output.metrics.ringing_note` says: an oscillation that decays, of a
    ripple a cycle would be flagged at, and no limit cycle."""
    keys = ("limit_cycle_hz", "ripple_rms", "saturated_fraction", "oscillation_hz",
            "oscillation_rate_per_s")
    cols = [{k: header.index(f"{t}.{k}") for k in keys if f"{t}.{k}" in header}
            for t in metrics.torques]
    out = np.zeros(len(rows), dtype=bool)
    for i, row in enumerate(rows):
        out[i] = any(ringing_note({k: float(row[j]) for k, j in c.items()}) is not None
                     for c in cols)
    return out


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.4g}"


def target_distances(rows, header, target: Sequence[tuple[str, float]]) -> np.ndarray:
    """Per row, how far its metrics are from ``target``: the root mean square, over the
    targets, of ``log10(ours / target)`` -- in decades (0.3 is a factor of 2 off on
    average); infinite for a failed run or a missing or non-positive value."""
    out = np.full(len(rows), np.inf)
    cols = [header.index(name) for name, _ in target]
    goals = np.array([v for _, v in target], dtype=float)
    for i, r in enumerate(rows):
        if r[3] != STATUS_OK:
            continue
        ours = np.array([float(r[c]) for c in cols])
        if np.all(np.isfinite(ours)) and np.all(ours > 0):
            out[i] = float(np.sqrt(np.mean(np.log10(ours / goals) ** 2)))
    return out


def _target_section(rows, header, names, values_of_row, target, torques) -> list[str]:
    d = target_distances(rows, header, target)
    order = np.argsort(d, kind="stable")
    torque_cols = [(t, k) for t in torques for k in ("ripple_rms", "reversals_per_s", "chatter_rms")
                   if f"{t}.{k}" in header]
    lines = ["", "## Distance to the target", "",
             "Target: " + ", ".join(f"`{n}` = {v:g}" for n, v in target)
             + ". Distance: the root mean square over the targets of log10(ours / target),"
               " in decades (0 is on target, 0.3 a factor 2 off on average, 1 a factor 10).",
             "", "| rank | point | variant | distance | "
             + " | ".join(f"`{n}`" for n, _ in target) + " | "
             + " | ".join(f"`{t}` {k}" for t, k in torque_cols) + " | "
             + " | ".join(f"`{n}`" for n in names) + " |",
             "|---" * (4 + len(target) + len(torque_cols) + len(names)) + "|"]
    for rank, i in enumerate(order[:25], start=1):
        r = rows[i]
        lines.append(f"| {rank} | {r[1]} | {r[2]} | {_fmt(d[i])} | "
                     + " | ".join(_fmt(float(r[header.index(n)])) for n, _ in target) + " | "
                     + " | ".join(_fmt(float(r[header.index(f'{t}.{k}')]))
                                  for t, k in torque_cols) + " | "
                     + " | ".join(_fmt(v) for v in values_of_row(i)) + " |")
    # Which parameter moves the distance most: the spread of the best distance per value.
    lines += ["", "Effect of each parameter: the best distance reached at each of its values "
                  "(over everything else; a parameter moved together with an earlier one is "
                  "not repeated).", "", "| parameter | value: best distance |", "|---|---|"]
    table = np.array([values_of_row(i) for i in range(len(rows))], dtype=float).reshape(
        len(rows), len(names))
    for j in _axes_of(table, names):
        n = names[j]
        col = table[:, j]
        cells = []
        for v in np.unique(col[np.isfinite(col)]):
            sel = col == v
            cells.append(f"{v:g}: {_fmt(float(np.min(d[sel])))}")
        lines.append(f"| `{n}` | " + ", ".join(cells) + " |")
    by_variant = {}
    for i, r in enumerate(rows):
        by_variant[r[2]] = min(by_variant.get(r[2], np.inf), d[i])
    lines.append("| variant | " + ", ".join(f"{v}: {_fmt(x)}" for v, x in by_variant.items())
                 + " |")
    return lines


def summarize(header: Sequence[str], rows: Sequence[Sequence[str]], variants: Sequence[str],
              labels: Mapping[str, str], names: Sequence[str], metrics: Metrics,
              rank_by: str, title: str,
              target: Sequence[tuple[str, float]] = ()) -> tuple[str, dict]:
    """``summary.md`` of a sweep's rows, and the per-point scores for the plots.

    Returns
    -------
    text : str
    data : dict
        ``{"points": [label...], "scores": array (points, variants), "values": array
        (points, names)}``.
    """
    header = list(header)
    n_var = len(variants)
    n_points = len(rows) // n_var
    rows = list(rows[: n_points * n_var])
    scores = _scores(rows, header, metrics, rank_by).reshape(n_points, n_var)
    smooth = _smooth(rows, header, metrics).reshape(n_points, n_var)
    did_fail = np.array([r[3] != STATUS_OK for r in rows]).reshape(n_points, n_var)
    point_labels = [rows[i * n_var][1] for i in range(n_points)]
    values = np.array([[float(rows[i * n_var][len(_FIXED) + j]) for j in range(len(names))]
                       for i in range(n_points)]).reshape(n_points, len(names))
    unit = metrics.unit_label
    lines = [f"# Sweep of {title}", "",
             f"{n_points} points x {n_var} variants = {len(rows)} runs; parameters: "
             + (", ".join(f"`{n}`" for n in names) or "none") + ".",
             f"Ranking score: the sum of `{rank_by}` over "
             + ", ".join(f"`{e.name}`" for e in metrics.errors if e.unit is None)
             + f" ({unit}); a run whose torques are not smooth (a limit cycle, or at "
             "the limit for a tenth of the window: marked *) ranks after the smooth ones, "
             "and a failed run last.", ""]
    shown = [(e.name, k, e.unit or unit) for e in metrics.errors
             for k in dict.fromkeys((rank_by, "max_abs_error"))]
    lines += ["## Per variant", "",
              "| variant | metric | mean | median | p90 | worst | failed |",
              "|---|---|---|---|---|---|---|"]
    for j, v in enumerate(variants):
        mine = rows[j::n_var]
        failed = sum(r[3] != STATUS_OK for r in mine)
        for signal, key, u in shown:
            col = header.index(f"{signal}.{key}")
            x = np.array([float(r[col]) for r in mine if r[3] == STATUS_OK])
            x = x[np.isfinite(x)]
            stats = ((float(np.mean(x)), float(np.median(x)), float(np.percentile(x, 90)),
                      float(np.max(x))) if len(x) else (math.nan,) * 4)
            lines.append(f"| {labels.get(v, v)} | {signal} {key} [{u}] | "
                         + " | ".join(_fmt(s) for s in stats) + f" | {failed} |")
        for t in metrics.torques:
            col = header.index(f"{t}.peak_abs")
            x = np.array([float(r[col]) for r in mine if r[3] == STATUS_OK])
            x = x[np.isfinite(x)]
            if len(x):
                lines.append(f"| {labels.get(v, v)} | {t} peak abs | {_fmt(np.mean(x))} | "
                             f"{_fmt(np.median(x))} | {_fmt(np.percentile(x, 90))} | "
                             f"{_fmt(np.max(x))} | {failed} |")
    # The ranking at each point (the smooth runs first, a failed run last), and where it
    # is not the usual one.
    orders = [tuple(np.lexsort((scores[i], ~smooth[i], did_fail[i]))) for i in range(n_points)]
    wins = np.bincount([o[0] for o in orders], minlength=n_var)
    usual = max(set(orders), key=orders.count) if orders else ()

    def ranking(o, i=None):
        return ", ".join(labels.get(variants[k], variants[k])
                         + ("*" if i is not None and not smooth[i, k] else "") for k in o)

    lines += ["", "## Ranking", "",
              f"Most common ranking (best first): {ranking(usual)}, at {orders.count(usual)} "
              f"of {n_points} points.", "",
              "| variant | best at | not smooth (*) | failed runs |", "|---|---|---|---|"]
    for j, v in enumerate(variants):
        failed = sum(r[3] != STATUS_OK for r in rows[j::n_var])
        rough = int(np.sum(~smooth[:, j]))
        lines.append(f"| {labels.get(v, v)} | {wins[j]} | {rough} | {failed} |")
    ringing = (_ringing(rows, header, metrics).reshape(n_points, n_var) & smooth)
    if ringing.any():
        lines += ["", "Runs whose torques ring down over the window (an oscillation that "
                  "decays: no limit cycle, counted smooth): "
                  + ", ".join(f"{labels.get(v, v)} {int(np.sum(ringing[:, j]))}"
                              for j, v in enumerate(variants)) + "."]
    changed = [i for i, o in enumerate(orders) if o != usual]
    lines += ["", f"The ranking differs from that at {len(changed)} point(s)"
              + (":" if changed else "."), ""]
    if changed:
        lines += ["| point | " + " | ".join(f"`{n}`" for n in names) + " | ranking | "
                  + " | ".join(labels.get(v, v) for v in variants) + " |",
                  "|---" * (2 + len(names) + n_var) + "|"]
        for i in changed[:200]:
            lines.append(f"| {point_labels[i]} | "
                         + " | ".join(_fmt(values[i, j]) for j in range(len(names)))
                         + f" | {ranking(orders[i], i)} | "
                         + " | ".join(_fmt(s) for s in scores[i]) + " |")
        if len(changed) > 200:
            lines.append(f"| ... {len(changed) - 200} more in points.csv |")
    if target:
        lines += _target_section(rows, header, names,
                                 lambda i: values[i // n_var], target, metrics.torques)
    failures = [(r[0], r[1], r[2], r[3]) for r in rows if r[3] != STATUS_OK]
    if failures:
        lines += ["", "## Failed runs", "", "| point | variant | status |", "|---|---|---|"]
        lines += [f"| {name} | {v} | {s} |" for _, name, v, s in failures[:100]]
    return "\n".join(lines) + "\n", {"points": point_labels, "scores": scores,
                                     "values": values}


def _axes_of(values: np.ndarray, names: Sequence[str]) -> list[int]:
    """Columns that are axes of their own: a column that splits the rows exactly as an
    earlier one does (two parameters moved together, such as both joints' gains) is left
    out."""
    seen, keep = set(), []
    for j in range(len(names)):
        col = values[:, j]
        codes = tuple(np.unique(np.where(np.isfinite(col), col, np.inf),
                                return_inverse=True)[1].ravel().tolist())
        if codes not in seen:
            seen.add(codes)
            keep.append(j)
    return keep


def _distance_map(data: dict, names, variants, labels):
    """The distance to the target over the two axes that move it most (the best over
    everything else at each pair of values; the variants are an axis too), or None with
    fewer than two axes."""
    d = data["distances"].ravel()                  # (point, variant) rows
    n_points, n_var = data["distances"].shape
    values = np.repeat(data["values"], n_var, axis=0)
    axis_names = list(names)
    if n_var > 1:
        values = np.column_stack([values, np.tile(np.arange(n_var, dtype=float), n_points)])
        axis_names.append("variant")
    spread = {}
    for j in _axes_of(values, axis_names):
        col = values[:, j]
        u = np.unique(col[np.isfinite(col)])
        best = [np.min(d[col == v]) for v in u]
        finite = [x for x in best if np.isfinite(x)]
        if len(u) > 1 and finite:
            spread[j] = max(finite) - min(finite)
    top = sorted(spread, key=lambda j: -spread[j])[:2]
    if len(top) < 2:
        return None
    a, b = top

    def ticks(j, u):
        if axis_names[j] == "variant":
            return [labels.get(variants[int(x)], variants[int(x)]) for x in u]
        return [f"{x:.4g}" for x in u]

    ua = np.unique(values[:, a][np.isfinite(values[:, a])])
    ub = np.unique(values[:, b][np.isfinite(values[:, b])])
    grid = np.full((len(ua), len(ub)), np.nan)
    for i, x in enumerate(ua):
        for k, y in enumerate(ub):
            sel = (values[:, a] == x) & (values[:, b] == y)
            if sel.any() and np.isfinite(d[sel]).any():
                grid[i, k] = np.min(d[sel])
    fig, ax = new_figure(6.8, 4.8)
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r")
    ax.set_xticks(range(len(ub)), ticks(b, ub), fontsize=8)
    ax.set_yticks(range(len(ua)), ticks(a, ua), fontsize=8)
    ax.set_xlabel(axis_names[b])
    ax.set_ylabel(axis_names[a])
    for (i, k), s in np.ndenumerate(grid):
        ax.text(k, i, "-" if not np.isfinite(s) else f"{s:.2f}", ha="center", va="center",
                fontsize=7, color="w")
    fig.colorbar(image, ax=ax, label="distance to the target (decades, best over the rest)")
    ax.set_title("distance to the target over the two axes that move it most", fontsize=9)
    return fig


def _annotate(ax, grid: np.ndarray, text) -> None:
    """Each cell's value written in it (``text(i, k, value)``), if there are few enough
    cells to read."""
    if grid.size > 400:
        return
    for (i, k), s in np.ndenumerate(grid):
        ax.text(k, i, text(i, k, s), ha="center", va="center", fontsize=7, color="w")


def _boxplot(scores: np.ndarray, variants, labels, what: str):
    """The spread of each variant's score over the points."""
    fig, ax = new_figure(7.0, 3.8)
    cols = [scores[:, j][np.isfinite(scores[:, j])] for j in range(len(variants))]
    ax.boxplot(cols)   # tick labels set apart: boxplot's keyword was renamed in mpl 3.9
    ax.set_xticks(range(1, len(variants) + 1), [labels.get(v, v) for v in variants],
                  rotation=20 if len(variants) > 3 else 0, ha="right" if len(variants) > 3
                  else "center", fontsize=8)
    ax.set_ylabel(what)
    ax.grid(True, axis="y", alpha=0.3)
    return fig


def _points_heatmap(scores: np.ndarray, points, variants, labels, what: str):
    """The score at every point (rows) for every variant (columns)."""
    fig, ax = new_figure(7.0, min(9.0, 1.6 + 0.28 * len(points)))
    image = ax.imshow(scores, aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(variants)), [labels.get(v, v) for v in variants], fontsize=8,
                  rotation=20 if len(variants) > 3 else 0,
                  ha="right" if len(variants) > 3 else "center")
    if len(points) <= 60:
        ax.set_yticks(range(len(points)), points, fontsize=7)
    ax.set_ylabel("point")
    _annotate(ax, scores, lambda i, k, s: "failed" if not np.isfinite(s) else f"{s:.3g}")
    fig.colorbar(image, ax=ax, label=what)
    return fig


def _plots(spec: SweepSpec, data: dict, variants, labels, names, unit, out_dir: Path):
    """The sweep's figures: a box plot of every variant's score over the points (two or
    more points), and a heat map -- per variant over a two-parameter grid (with the best variant
    at each grid point), or of every point and variant for explicit points --, or a line per
    variant along a one-parameter grid. Captions:
    :func:`cam_cosim.output.report.sweep_captions`."""
    make_folder(out_dir)
    scores = np.where(np.isfinite(data["scores"]), data["scores"], np.nan)
    written = []
    what = f"score: sum of {spec.rank_by} ({unit})"
    if spec.mode == "grid" and len(spec.grid) == 2:
        (n1, v1), (n2, v2) = spec.grid
        finite = scores[np.isfinite(scores)]
        # One colour scale for every variant: the maps compare at a glance.
        vmin, vmax = (float(finite.min()), float(finite.max())) if len(finite) else (0, 1)
        for j, v in enumerate(variants):
            fig, ax = new_figure(6.0, 4.6)
            grid = scores[:, j].reshape(len(v1), len(v2))
            image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis",
                              vmin=vmin, vmax=vmax)
            ax.set_xticks(range(len(v2)), [f"{x:g}" for x in v2])
            ax.set_yticks(range(len(v1)), [f"{x:g}" for x in v1])
            ax.set_xlabel(n2)
            ax.set_ylabel(n1)
            _annotate(ax, grid, lambda a, b, s: "failed" if not np.isfinite(s) else f"{s:.3g}")
            fig.colorbar(image, ax=ax, label=what)
            ax.set_title(f"{labels.get(v, v)}", fontsize=10)
            written.append((f"heatmap_{v}.png", fig))
        # Which variant is best where: the ranking's changes on the grid.
        fig, ax = new_figure(6.0, 4.6)
        best = np.where(np.isfinite(scores).any(axis=1),
                        np.argmin(np.where(np.isfinite(scores), scores, np.inf), axis=1), -1)
        grid = best.reshape(len(v1), len(v2)).astype(float)
        ax.imshow(np.where(grid < 0, np.nan, grid), origin="lower", aspect="auto",
                  cmap="tab10", vmin=0, vmax=9)
        ax.set_xticks(range(len(v2)), [f"{x:g}" for x in v2])
        ax.set_yticks(range(len(v1)), [f"{x:g}" for x in v1])
        ax.set_xlabel(n2)
        ax.set_ylabel(n1)
        for (a, b), k in np.ndenumerate(grid):
            text = "all failed" if k < 0 else labels.get(variants[int(k)], variants[int(k)])
            ax.text(b, a, text, ha="center", va="center", fontsize=7)
        ax.set_title(f"best variant (lowest {what})", fontsize=9)
        written.append(("heatmap_best.png", fig))
    elif spec.mode == "grid" and len(spec.grid) == 1:
        (n1, v1), = spec.grid
        fig, ax = new_figure(7.0, 3.8)
        for j, v in enumerate(variants):
            ax.plot(v1, scores[:, j], "o-", label=labels.get(v, v))
        ax.set_xlabel(n1)
        ax.set_ylabel(what)
        ax.grid(True, alpha=0.3)
        fig.legend(loc="outside lower center", ncols=min(4, len(variants)), fontsize=8.5,
                   frameon=False)
        written.append(("score.png", fig))
    elif spec.mode != "montecarlo":
        written.append(("heatmap_points.png", _points_heatmap(scores, data["points"],
                                                              variants, labels, what)))
    if len(data["points"]) > 1:
        written.append(("boxplot.png", _boxplot(scores, variants, labels, what)))
    if "distances" in data:
        fig = _distance_map(data, names, variants, labels)
        if fig is not None:
            written.append(("heatmap_target_distance.png", fig))
    paths = []
    for name, fig in written:
        save_figure(fig, out_dir / name)
        paths.append(out_dir / name)
    return paths


# --------------------------------------------------------------------------- driver


def run_sweep(scenario: Scenario, out_dir: str | os.PathLike, *, workers: int | None = None,
              scheduler=None, resume: bool = False, progress: bool = True,
              plots: bool = True, echo: Callable[[str], None] = print,
              variants: Sequence[str] | None = None, samples: int | None = None,
              points: int | None = None) -> SweepReport:
    """Run every swept variant at every point of the scenario's ``[sweep]``.

    Parameters
    ----------
    scenario : Scenario
        Loaded with :func:`cam_cosim.load_scenario` (its variants resolved for running).
    out_dir : path
        The sweep folder (created; or, with ``resume``, the folder to continue).
    workers : int, optional
        Local worker processes (default one per core; 1: this process).
    scheduler : str or distributed.Client, optional
        Run on this Dask cluster instead.
    resume : bool
        Continue the sweep in ``out_dir``; its runs already done are kept.
    progress : bool
        A progress bar on a terminal, a line per finished run elsewhere
        (:mod:`cam_cosim.output.progress`).
    plots : bool
        Write the PNG plots.
    echo : callable
    variants : sequence of str, optional
        Sweep these variants instead of ``[sweep] variants`` (``--variant``).
    samples : int, optional
        A Monte Carlo sweep draws this many points instead of ``samples`` (``--samples``;
        the first draws are the same: one generator, column by column, so a smaller study
        is not a prefix of a larger one unless it has one parameter).
    points : int, optional
        A grid or explicit points: run only the first ``points`` points (``--points``).

    Returns
    -------
    SweepReport

    Raises
    ------
    UsageError
        If the scenario has no ``[sweep]``, a variant to sweep was not loaded, the folder
        holds another sweep (or, without ``resume``, this one), or the evaluator cannot
        start.
    """

    spec = scenario.system.sweep
    if spec is None:
        raise UsageError.single("sweep", f"{scenario.system.file} has no [sweep] table")
    if samples is not None:
        if spec.mode != "montecarlo":
            raise UsageError.single("--samples", "the sweep is not a Monte Carlo study "
                                                 "(use --points for a grid or points)")
        if not 1 <= int(samples) <= MAX_SWEEP_POINTS:
            raise UsageError.single("--samples", f"expected an integer from 1 to "
                                                 f"{MAX_SWEEP_POINTS}, got {samples}")
        spec = replace(spec, samples=int(samples))
    if points is not None:
        if spec.mode == "montecarlo":
            raise UsageError.single("--points", "a Monte Carlo study takes --samples")
        if not 1 <= int(points):
            raise UsageError.single("--points", f"expected an integer >= 1, got {points}")
    wanted = list(variants or ()) or list(spec.variants) or list(scenario.variants)
    missing = [v for v in wanted if v not in scenario.variants]
    if missing:
        raise UsageError.single("sweep.variants", f"variant(s) {', '.join(missing)} not "
                                                  "loaded")
    variants = {v: scenario.variants[v] for v in wanted}
    names, labels, values = sweep_points(spec)
    if points is not None and int(points) < len(labels):
        # The first points of a grid are no grid: from here on they are explicit points
        # (summarized and plotted as such), named as in the grid.
        labels, values = labels[:int(points)], values[:int(points)]
        spec = replace(spec, grid=(), points=tuple(
            (label, tuple((n, v) for n, v in zip(names, row) if not math.isnan(v)))
            for label, row in zip(labels, values)))
    out_dir = Path(out_dir)
    source = scenario.system.file
    fp = _fingerprint(source, variants, names, labels, values, spec.rank_by)
    task = SweepTask(variants, names)
    header = _header(names, task.columns)
    folder = ResultsFolder(out_dir, "sweep", key="--resume" if resume else "--out",
                           inputs=command_inputs(scenario.system))
    folder.check()   # before anything is read from it or built
    saved = _read_settings(out_dir) if out_dir.is_dir() else None
    done_rows: list[list[str]] = []
    if saved is not None:
        if saved != fp:
            raise UsageError.single("--out", f"{out_dir} holds another sweep (of "
                                             f"{saved.get('scenario')}, {saved.get('points')} "
                                             "points); choose another folder")
        if not resume:
            raise UsageError.single("--out", f"{out_dir} holds this sweep already; use "
                                             f"--resume {out_dir} to continue it")
        got_header, done_rows = read_points(out_dir / POINTS_FILE) \
            if (out_dir / POINTS_FILE).exists() else ([], [])
        # Runs interrupted are not done: from the first of them on, everything runs again.
        cut = next((k for k, row in enumerate(done_rows)
                    if len(row) > 3 and row[3] == STATUS_INTERRUPTED), None)
        if cut is not None:
            done_rows = done_rows[:cut]
        if got_header and got_header != header:
            raise UsageError.single("--resume", f"{out_dir / POINTS_FILE} has other columns "
                                                "than this sweep")
        for k, row in enumerate(done_rows):
            check_point_row(out_dir / POINTS_FILE, k + 2, row, len(header))
            i, j = divmod(k, len(wanted))
            if k >= len(labels) * len(wanted) or row[:3] != [str(i), labels[i], wanted[j]]:
                raise UsageError.single("--resume", f"{out_dir / POINTS_FILE} line {k + 2} is "
                                                    "not the run this sweep has there")
    elif resume:
        raise UsageError.single("--resume", f"{out_dir} is not a sweep folder (no "
                                            f"{SETTINGS_FILE})")
    evaluator = make_evaluator(task, workers, scheduler)   # may refuse the scheduler
    jobs = [(i, j) for i in range(len(labels)) for j in range(len(variants))]
    done = len(done_rows)
    held = contextlib.ExitStack()
    try:
        held.enter_context(folder.held())   # one sweep at a time in a folder
        if saved is None:
            write_file(out_dir / SETTINGS_FILE, json.dumps(fp, indent=2))
        # What was swept, in the folder (the report reads nothing outside it).
        write_file(out_dir / RESOLVED_FILE, dump_scenario(scenario.system))
        # Rewrite the rows kept (drops a line cut short), then append.
        path = out_dir / POINTS_FILE
        with atomic_writer(path, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(header)
            w.writerows(done_rows)
        remaining = jobs[done:]
        if remaining:
            X = np.array([[j] + list(values[i]) for i, j in remaining], dtype=float)
            results = evaluator.imap(X, [math.inf] * len(X))
            bar = progress_bar(len(X), f"sweep {scenario.name}", "run", enabled=progress)
            with bar, open_log(path, newline="", encoding="utf-8") as f:
                w = csv.writer(f, lineterminator="\n")
                written = 0
                try:
                    for (i, j), res in zip(remaining, results):
                        w.writerow([i, labels[i], wanted[j], res.status, repr(res.wall)]
                                   + [repr(float(v)) for v in values[i]]
                                   + [repr(float(v)) for v in res.values])
                        written += 1
                        f.flush()
                        os.fsync(f.fileno())
                        bar.set_postfix_str(f"{labels[i]} {wanted[j]}: {res.status}")
                        bar.update(1)
                except Interrupted:
                    # The run in progress is marked (never failed); --resume runs it again.
                    if written < len(remaining):
                        i, j = remaining[written]
                        w.writerow([i, labels[i], wanted[j], STATUS_INTERRUPTED, "nan"]
                                   + [repr(float(v)) for v in values[i]]
                                   + ["nan"] * len(task.columns))
                        f.flush()
                    echo(f"sweep interrupted after {done + written} of {len(jobs)} runs; "
                         f"cam-cosim sweep --resume {out_dir} continues it")
                    raise
    finally:
        evaluator.close()
        held.close()
    header, rows = read_points(out_dir / POINTS_FILE)
    text, data = summarize(header, rows, wanted, scenario.labels, names,
                           scenario.system.metrics, spec.rank_by, scenario.name,
                           spec.target)
    if spec.target:
        data["distances"] = target_distances(rows, header, spec.target).reshape(
            len(data["points"]), len(wanted))
    failed = sum(r[3] != STATUS_OK for r in rows)
    write_file(out_dir / SUMMARY_FILE, text)
    write_file(out_dir / "summary.json", json.dumps(
        {**run_stamp(), "runs": len(jobs), "failed": failed}, indent=2))
    report = SweepReport(out_dir=out_dir, jobs=len(jobs), done_before=done, failed=failed,
                         summary=text)
    if plots:
        report.plots = _plots(spec, data, wanted, scenario.labels, names,
                              scenario.system.metrics.unit_label, out_dir / "plots")
    sweep_report(out_dir, scenario.system)
    echo(f"{len(jobs)} runs ({done} done before), {report.failed} failed; results in "
         f"{out_dir} (open report.html)")
    return report
