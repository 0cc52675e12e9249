"""The tuning objective of one candidate: run the system, integrate the tracking errors.

A candidate is a vector of FMU parameters named ``instance.parameter`` in the scenario's
``[tune]`` table. :class:`TuningObjective` sets it as per-run parameters and runs the very
same co-simulation master as ``cam-cosim run`` (:class:`cam_cosim.engine.execution.Execution`),
instantiating the FMUs once per process and resetting them between evaluations.

Objective (``objective =``), summed over the ``[metrics]`` error signals, over the tuning
window (default: the whole run), ``t`` the absolute simulation time in s and ``e`` the
tracking error ``reference - measured`` in the signals' own unit (rad for joint angles):

* ``"itae"`` (default): ∫ t·|e| dt, what the paper's text calls ITAE;
* ``"itse"``: ∫ t·e² dt, what the paper's eq. (47) prints;
* ``"iae"``: ∫ |e| dt;

plus, when ``effort_weight`` w > 0, ``w · Σ ∫ τ² dt`` over the ``[metrics]`` torque signals
(N²·m²·s), and, when ``saturation_weight`` w_s > 0, ``w_s · Σ ∫ 1[|τ| >= τ_sat] dt``: the
time (s) each torque spends at or above ``saturation_level`` τ_sat, the trapezoid of the
indicator on the recorded samples (a torque pinned at its limit for 2 s of the window adds
2 w_s). It penalises sustained saturation -- bang-bang chatter and a limit cycle at the
torque limit count as time saturated -- and its integrand is >= 0, so early stopping stays
exact with it.

Quadrature. The trapezoidal rule on the recorded grid, with linearly interpolated samples at
window edges between samples (as :mod:`cam_cosim.output.metrics`). The interval terms are summed in
fixed blocks of :data:`BLOCK` intervals (numpy's sum within a block), and the block sums one
after the other. Every term is >= 0 (``t >= 0``), and floating-point addition is monotone, so
the running value after any number of whole blocks is an exact lower bound of the final
value. That is what makes early stopping exact (:class:`ObjectiveMonitor`): a candidate
stopped once its running value exceeds its cutoff would have ended above the cutoff too.

Early stopping. :meth:`TuningObjective.evaluate` takes a ``cutoff``: the value the candidate
must beat to change anything the optimizer decides (see :mod:`cam_cosim.tuning.optimize`). The
run's recorder then checks the running value every :data:`BLOCK` rows and stops the run as
soon as it exceeds the cutoff; the evaluation is ``stopped``: its value is the running value
(a lower bound, capped at the penalty), not a failure.

Penalties. A candidate whose run fails gets the value ``penalty`` (default 1e6) and a status
other than ``ok``:

* ``error: ...``: the master refused the candidate's values before running (e.g. a value
  outside the variable's declared ``min``/``max``);
* ``failed: ...``: the run stopped early: an FMU error, a non-finite output, initial values
  not settling, or a run over ``time_limit`` seconds of wall time;
* ``non-finite objective``;
* ``diverged: ...``: a finite objective ``>= penalty``, capped at ``penalty`` so that a failed
  run never looks better than a completed one.

What is *not* a candidate's fault -- an FMU that cannot be loaded or instantiated -- raises
:class:`~cam_cosim.errors.TuningSetupError` instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from ..engine.execution import Execution
from ..errors import CamCosimError, ScenarioError, TuningSetupError
from ..output.metrics import restrict_to_window, window_mask, window_tolerance
from ..scenario.resolve import ResolvedSystem
from ..scenario.system import Metrics, TuneSpec

__all__ = ["Evaluation", "Condition", "TuningObjective", "ObjectiveMonitor",
           "objective_value", "aggregate_values", "cutoffs_apply", "BLOCK", "STATUS_OK",
           "STATUS_STOPPED"]

#: Intervals per block of the objective's sum, and rows between two online checks.
BLOCK = 64

#: Status of a finished evaluation, and the prefix of one stopped at its cutoff.
STATUS_OK = "ok"
STATUS_STOPPED = "stopped"


@dataclass(frozen=True)
class Evaluation:
    """One evaluated candidate.

    Attributes
    ----------
    value : float
        The objective; for a ``stopped`` evaluation a lower bound (>= its cutoff); for a
        penalised one the penalty.
    status : str
        ``ok``, ``stopped at t=... s: objective >= ...`` or why it was penalised.
    wall_time : float
        Wall-clock time (s).
    simulated : float
        Simulated time (s) the run covered (less than the horizon when stopped or failed).
    """

    value: float
    status: str
    wall_time: float
    simulated: float = 0.0

    @property
    def stopped(self) -> bool:
        """Whether the run was stopped at its cutoff (``value`` is a lower bound)."""
        return self.status.startswith(STATUS_STOPPED)

    @property
    def penalised(self) -> bool:
        """Whether the candidate failed and got the penalty."""
        return not (self.status == STATUS_OK or self.stopped)


class Condition(NamedTuple):
    """One condition a robust candidate is scored on.

    Attributes
    ----------
    label : str
        The ``[sweep]`` point's name, or the variant's name.
    values : Mapping[str, object]
        ``{"instance.parameter": value}`` applied with the candidate's values (a sweep
        point's); empty for a variant.
    system : ResolvedSystem or None
        The system run (a ``[compare]`` variant's); None: the tuned system.
    """

    label: str
    values: Mapping[str, object]
    system: ResolvedSystem | None = None


def _integrand(kind: str, t: np.ndarray, e: np.ndarray, level: float = 0.0) -> np.ndarray:
    if kind == "saturated":
        return (np.abs(e) >= level).astype(float)
    if kind == "itae":
        return t * np.abs(e)
    if kind == "itse":
        return t * e * e
    if kind == "iae":
        return np.abs(e)
    if kind == "ise":
        return e * e
    raise ValueError(f"unknown integrand {kind!r}")


def _terms(kind: str, t: np.ndarray, f: np.ndarray, level: float) -> np.ndarray:
    """The trapezoid's terms of ``integrand(kind)`` on consecutive samples."""
    g = _integrand(kind, t, f, level)
    return 0.5 * (g[1:] + g[:-1]) * np.diff(t)


def _blocked_integral(t: np.ndarray, f: np.ndarray, kind: str, window, whole: bool,
                      level: float = 0.0) -> float:
    """Trapezoid of ``integrand(kind)`` over the window, summed block by block.

    ``whole``: the final value (every interval, the last block partial); else only the
    whole blocks of the samples given (the running lower bound).
    """
    tw, fw = restrict_to_window(t, f, window)
    if tw.size < 2:
        return 0.0
    terms = _terms(kind, tw, fw, level)
    n = terms.size if whole else (terms.size // BLOCK) * BLOCK
    total = 0.0
    for a in range(0, n, BLOCK):
        total += float(terms[a:min(a + BLOCK, n)].sum())
    return total


def _total(columns, spec: TuneSpec, whole: bool) -> float:
    """Objective from ``(t, [(reference, measured)], [torque])`` columns, in fixed order."""
    t, pairs, torques = columns
    total = 0.0
    for ref, meas in pairs:
        total += _blocked_integral(t, ref - meas, spec.objective, spec.window, whole)
    if spec.effort_weight > 0.0:
        for tau in torques:
            total += spec.effort_weight * _blocked_integral(t, tau, "ise", spec.window, whole)
    if spec.saturation_weight > 0.0:
        for tau in torques:
            total += spec.saturation_weight * _blocked_integral(
                t, tau, "saturated", spec.window, whole, float(spec.saturation_level))
    return total


def cutoffs_apply(spec: TuneSpec, start: float) -> bool:
    """Whether the objective only grows with time, so that cutoffs are exact: every
    integrand is >= 0 when the integration starts at ``t >= 0``."""
    t0 = spec.window[0] if spec.window is not None else start
    return spec.objective == "iae" or t0 >= 0.0


def objective_value(data: np.ndarray, metrics: Metrics, spec: TuneSpec) -> float:
    """The tuning objective of one recorded run (see the module docstring).

    Parameters
    ----------
    data : structured ndarray
        Recorded run, ``time`` (s) first.
    metrics : Metrics
        Which error and torque signals.
    spec : TuneSpec
        The objective, window and effort weight.

    Returns
    -------
    float
        The objective (rad·s² for ITAE, rad²·s² for ITSE, rad·s for IAE, plus the weighted
        effort term).
    """
    columns = (data["time"],
               [(data[s.reference], data[s.measured]) for s in metrics.errors],
               [data[name] for name in metrics.torques])
    return _total(columns, spec, whole=True)


class ObjectiveMonitor:
    """Stops a run once its running objective exceeds a cutoff (a recorder's RowMonitor).

    Parameters
    ----------
    names : sequence of str
        The recorder's column names (``time`` first).
    metrics : Metrics
    spec : TuneSpec
    cutoff : float
        Stop once the running value (whole blocks only) is above this.

    Attributes
    ----------
    first : int
        Rows at the first check: when the first block of intervals is complete.
    every : int
        Rows between checks (:data:`BLOCK`): one more block each time.
    value : float
        The running value at the last check.
    """

    every = BLOCK

    def __init__(self, names: Sequence[str], metrics: Metrics, spec: TuneSpec,
                 cutoff: float, first_row: int = 0):
        col = {n: i for i, n in enumerate(names)}
        self._t = col["time"]
        self._pairs = [(col[s.reference], col[s.measured]) for s in metrics.errors]
        self._torques = [col[n] for n in metrics.torques]
        self._spec = spec
        self.cutoff = float(cutoff)
        self.value = 0.0
        self._running: list[_RunningIntegral] = []
        # Blocks count intervals from the window's first sample (row ``first_row``): check
        # when a block has just been completed.
        self.first = first_row + BLOCK + 1

    def check(self, rows: np.ndarray, n: int) -> bool:
        """True once the running objective of ``rows[:n]`` exceeds the cutoff.

        The value is :func:`_total` of ``rows[:n]`` with whole blocks only, bit for bit,
        but computed incrementally: a block's sum never changes once it is whole, so each
        check adds the blocks completed since the last one (O(BLOCK) per check instead of
        O(n), which with native FMUs was most of an evaluation's time).
        """
        if not self._running:
            spec = self._spec
            self._running = (
                [_RunningIntegral(spec.objective, spec.window, 1.0, (a, b))
                 for a, b in self._pairs]
                + ([_RunningIntegral("ise", spec.window, spec.effort_weight, (c,))
                    for c in self._torques] if spec.effort_weight > 0.0 else [])
                + ([_RunningIntegral("saturated", spec.window, spec.saturation_weight, (c,),
                                     float(spec.saturation_level))
                    for c in self._torques] if spec.saturation_weight > 0.0 else []))
        total = 0.0
        for r in self._running:
            part = r.advance(rows, n, self._t)
            total += part * r.weight   # 1.0 for the error terms: exact
        self.value = total
        return self.value > self.cutoff


class _RunningIntegral:
    """One term of :func:`_total` over growing rows, whole blocks only, incrementally.

    ``columns``: ``(reference, measured)`` (the signal is their difference) or
    ``(torque,)``. The block sums are those of :func:`_blocked_integral` on the rows so
    far, to the bit: a new block's terms are computed from the same samples with the same
    element-wise operations; where the window's edges make the restricted samples differ
    from the raw rows (an interpolated sample at ``t0``, rows near or past ``t1``), the
    full computation is done instead.
    """

    __slots__ = ("kind", "window", "weight", "columns", "level", "blocks",
                 "sum", "first", "lead", "end", "tol", "closed")

    def __init__(self, kind: str, window, weight: float, columns, level: float = 0.0):
        self.kind, self.window, self.weight = kind, window, weight
        self.columns, self.level = columns, level
        self.blocks = 0          # whole blocks summed so far
        self.sum = 0.0
        self.first = None        # index of the first row inside the window
        self.lead = 0            # 1: the restricted samples start with an interpolated t0
        self.end = window[1] if window is not None else math.inf
        self.tol = window_tolerance(window) if window is not None else 0.0
        self.closed = False      # the rows have passed the window: the sum is final

    def _signal(self, rows, lo, hi):
        c = self.columns
        return rows[lo:hi, c[0]] - rows[lo:hi, c[1]] if len(c) == 2 else rows[lo:hi, c[0]]

    def advance(self, rows: np.ndarray, n: int, tcol: int) -> float:
        if self.closed:
            return self.sum
        t = rows[:n, tcol]
        if self.first is None or not t[n - 1] < self.end - self.tol:
            value = self._full(rows, n, t)
            # Past t1 (and its tolerance) the restricted samples, and so the sum, are final.
            self.closed = bool(t[n - 1] > self.end + self.tol)
            return value
        m = n - self.first + self.lead          # restricted samples
        whole = (m - 1) // BLOCK
        for j in range(self.blocks, whole):
            a = j * BLOCK
            lo = self.first - self.lead + a     # row of restricted sample a
            if lo < self.first:
                return self._full(rows, n, t)
            terms = _terms(self.kind, rows[lo:lo + BLOCK + 1, tcol],
                           self._signal(rows, lo, lo + BLOCK + 1), self.level)
            self.sum += float(terms.sum())
            self.blocks = j + 1
        return self.sum

    def _full(self, rows, n, t) -> float:
        f = self._signal(rows, 0, n)
        tw, fw = restrict_to_window(t, f, self.window)
        if tw.size < 2:
            return 0.0
        if self.first is None and self.window is not None:
            inside = np.flatnonzero(window_mask(t, self.window))
            if inside.size:
                self.first = int(inside[0])
                self.lead = int(tw[0] != t[self.first])
        elif self.first is None:
            self.first, self.lead = 0, 0
        terms = _terms(self.kind, tw, fw, self.level)
        whole = terms.size // BLOCK
        for j in range(self.blocks, whole):
            a = j * BLOCK
            self.sum += float(terms[a:a + BLOCK].sum())
            self.blocks = j + 1
        return self.sum


def _one_line(exc) -> str:
    if isinstance(exc, ScenarioError):  # the problems without the "N problems in" header
        text = "; ".join(f"{p.key}: {p.message}" for p in exc.problems)
    else:
        text = " | ".join(str(exc).splitlines())
    return text[:300]


def aggregate_values(values: Sequence[float], how: str) -> float:
    """The score of a candidate from its conditions' objectives (``[tune] aggregate``).

    ``"mean"``, ``"max"`` or ``"pNN"``: the NN-th percentile, linearly interpolated
    between the sorted values (numpy's default method).
    """
    if how == "mean":
        return float(sum(values) / len(values))
    if how == "max":
        return float(max(values))
    return float(np.percentile(np.asarray(values, dtype=float), float(how[1:])))


class TuningObjective:
    """Picklable objective: run the system with a candidate's parameters, return the value.

    The :class:`~cam_cosim.engine.execution.Execution` is created on first use in each process and
    kept, so FMUs are instantiated once per worker and only reset between evaluations.

    Robust tuning (``[tune] conditions``): a candidate is run once per condition -- a set
    of parameter values applied with the candidate's (a ``[sweep]`` point), or another
    system (a ``[compare]`` variant) -- and its score is the conditions' objectives
    aggregated (``aggregate``: mean, worst case or a percentile). The conditions run one
    after the other (the points on the same instances, each variant on its own), and the
    cutoff stays exact: under ``mean`` a condition is stopped once the values so far
    already put the mean above the cutoff (every objective is >= 0); under ``max`` once
    one condition passes it; a percentile runs every condition to the end.

    Parameters
    ----------
    resolved : ResolvedSystem
        The system to tune, resolved for tuning (its ``tuned`` variables name the vector).
    spec : TuneSpec
    conditions : sequence of Condition or (label, values) pairs, optional
        Default one nominal condition ``("nominal", {})``.
    margin : MarginCondition, optional
        Adds its penalty (>= 0, :mod:`cam_cosim.tuning.margin_condition`) to the value of a
        candidate that finished its conditions (one stopped or penalised is not measured).
    """

    def __init__(self, resolved: ResolvedSystem, spec: TuneSpec,
                 conditions: Sequence[Condition | tuple] | None = None,
                 margin=None):
        self.resolved = resolved
        self.spec = spec
        self.margin = margin
        self.conditions = tuple(Condition(str(c[0]), dict(c[1]),
                                          c[2] if len(c) > 2 else None)
                                for c in (conditions or (("nominal", {}),)))
        self._executions: dict[int, Execution] = {}

    def _first_row(self, resolved: ResolvedSystem) -> int:
        """The first recorded row inside the tuning window (blocks count from there)."""
        sim = resolved.system.simulation
        row_step = sim.step * resolved.record_every
        t0 = self.spec.window[0] if self.spec.window is not None else sim.start
        return max(0, math.ceil((t0 - sim.start) / row_step - 1e-9))

    def __getstate__(self):
        return {"resolved": self.resolved, "spec": self.spec, "conditions": self.conditions,
                "margin": self.margin}

    def __setstate__(self, state):
        self.__init__(state["resolved"], state["spec"], state.get("conditions"),
                      state.get("margin"))

    def _get_execution(self, resolved: ResolvedSystem | None = None) -> Execution:
        resolved = self.resolved if resolved is None else resolved
        execution = self._executions.get(id(resolved))
        if execution is None:
            try:
                execution = Execution(resolved)
            except CamCosimError as exc:
                # Not the candidate's fault: every candidate would fail the same way.
                raise TuningSetupError(f"cannot set up '{resolved.system.name}' for "
                                       f"tuning: {exc}") from None
            self._executions[id(resolved)] = execution
        return execution

    def evaluate(self, x: Sequence[float], cutoff: float = math.inf) -> Evaluation:
        """Run one candidate; never raises for a failing candidate (see module docstring).

        Parameters
        ----------
        x : sequence of float
            Parameter values, in the order of ``spec.names``.
        cutoff : float
            Stop the run once the objective (the aggregated score) is sure to exceed this
            (``inf``: never).

        Raises
        ------
        TuningSetupError
            If the FMUs cannot be loaded or instantiated.
        """
        tuned = {name: float(v) for name, v in zip(self.spec.names, x)}
        ev = self._conditions(tuned, float(cutoff))
        if self.margin is None or ev.status != STATUS_OK:
            return ev
        start = time.perf_counter()
        extra, said, met = self.margin.penalty(tuned, self.spec.penalty, ev.value)
        wall = ev.wall_time + time.perf_counter() - start
        return Evaluation(min(ev.value + extra, self.spec.penalty),
                          STATUS_OK if met else f"margin: {said}", wall, ev.simulated)

    def _conditions(self, tuned: dict, cutoff: float) -> Evaluation:
        """The candidate on its conditions (see :meth:`evaluate`)."""
        if len(self.conditions) == 1:
            label, values, system = self.conditions[0]
            return self._run_one({**values, **tuned}, cutoff, system)
        how, n = self.spec.aggregate, len(self.conditions)
        done: list[float] = []
        wall = simulated = 0.0
        for label, values, system in self.conditions:
            if how == "mean":
                own_cut = n * cutoff - sum(done)
            elif how == "max":
                own_cut = cutoff
            else:
                own_cut = math.inf
            ev = self._run_one({**values, **tuned}, own_cut, system)
            wall += ev.wall_time
            simulated += ev.simulated / n
            if ev.penalised:
                return Evaluation(self.spec.penalty, f"{ev.status} (condition {label})", wall,
                                  simulated)
            if ev.stopped:
                bound = (sum(done) + ev.value) / n if how == "mean" else ev.value
                return Evaluation(min(bound, self.spec.penalty),
                                  f"{ev.status} (condition {label})", wall, simulated)
            done.append(ev.value)
        return Evaluation(aggregate_values(done, how), STATUS_OK, wall, simulated)

    def _run_one(self, parameters: Mapping[str, object], cutoff: float,
                 system: ResolvedSystem | None = None) -> Evaluation:
        """One run of ``system`` (default the tuned one) with ``parameters``, stopped once
        its own objective passes ``cutoff``."""
        resolved = self.resolved if system is None else system
        execution = self._get_execution(resolved)
        start = time.perf_counter()
        spec = self.spec
        monitor = None
        metrics = resolved.system.metrics
        if math.isfinite(cutoff) and cutoffs_apply(spec, resolved.system.simulation.start):
            names = ["time"] + [v.qualified for v in execution.resolved.recorded]
            monitor = ObjectiveMonitor(names, metrics, spec, cutoff,
                                       self._first_row(resolved))
        try:
            result = execution.run(parameters=parameters, time_limit=spec.time_limit,
                                   monitor=monitor)
        except CamCosimError as exc:
            return Evaluation(spec.penalty, f"error: {_one_line(exc)}",
                              time.perf_counter() - start)
        wall = time.perf_counter() - start
        t = result.data["time"]
        simulated = float(t[-1] - t[0]) if len(t) else 0.0
        if result.stopped_at is not None:
            bound = min(monitor.value, spec.penalty)
            return Evaluation(bound, f"{STATUS_STOPPED} at t={result.stopped_at:.6g} s: "
                                     f"objective > {monitor.value!r} > cutoff {cutoff!r}",
                              wall, simulated)
        if not result.complete:
            return Evaluation(spec.penalty, f"failed: {_one_line(result.error)}", wall,
                              simulated)
        value = objective_value(result.data, metrics, spec)
        if not math.isfinite(value):
            return Evaluation(spec.penalty, "non-finite objective", wall, simulated)
        if value >= spec.penalty:
            return Evaluation(spec.penalty, f"diverged: objective {value!r} >= penalty", wall,
                              simulated)
        return Evaluation(value, STATUS_OK, wall, simulated)

    def __call__(self, x) -> float:
        return self.evaluate(x).value

    def close(self) -> None:
        """Free this process's FMU instances (a later evaluation creates them again)."""
        executions, self._executions = self._executions, {}
        for execution in executions.values():
            execution.close()
        if self.margin is not None and hasattr(self.margin, "close"):
            self.margin.close()
