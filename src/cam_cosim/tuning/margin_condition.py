"""A margin condition for tuning: the candidate's loops measured, a penalty beyond ``Ms``.

A candidate's gains are set in the runs of
:meth:`cam_cosim.margins.measure.LoopMeter.peaks_together` at every ``[margins]`` operating
point (all joints injected at once, each on its own tones); its worst sensitivity peak
over the joints and points, ``Ms``, is scored against ``ms_max``:

    penalty = weight * max(0, Ms - ms_max)            (a soft constraint, weight > 0)

``weight = inf`` makes it a hard constraint, graded, so that a swarm that has found no
feasible candidate yet still moves towards one (a flat penalty leaves it nothing to
follow). A candidate above ``ms_max`` is scored

    penalty * (INFEASIBLE + (UNMEASURED - INFEASIBLE) * x / (1 + x)),   x = Ms - ms_max,

in ``[INFEASIBLE, UNMEASURED) * penalty``, after every candidate that meets the constraint;
one whose loops cannot be measured (a point not reached; an injection that drives the
torque to its limit at every amplitude tried: an unstable loop at the point, often one
that chatters at the limit; a loop gain still >= 1 at ``f_max``) is scored

    penalty * (UNMEASURED + (1 - UNMEASURED) * J / (1 + J)),   J its conditions' objective,

in ``[UNMEASURED, 1) * penalty``, before every candidate that failed its conditions (the
penalty). (Its objective is what tells such candidates apart: under the shipped
objective, whose time-at-limit term grows with the chatter. How long the torque takes to
reach its limit does not: on PID's random candidates it is about 1 ms for every one.) In a
soft constraint a candidate that cannot be measured gets the penalty. The penalty is >= 0, so added to a candidate's objective after its
conditions it keeps their early stopping exact (a candidate stopped at its cutoff is not
measured at all).

What it costs: one run a point, of ``settle + (transient_periods + periods) / f_min``
seconds (no linearity check), and the sensitivity peaks. On native FMUs the runs go on the
compiled stepping lane, the injection included (:mod:`cam_cosim.engine.lane`); the FMUs are
instantiated once per worker process (:class:`~cam_cosim.margins.measure.LoopMeter`) and
reset between candidates. ``benchmarks/bench_margins.py`` measures the cost against the
conditions' (docs/performance.md, "The margin condition of a tuning").

It is applied from the scenario by ``[tune] ms_max`` (and ``margin_weight``, else a hard
constraint): :func:`margin_condition_of`.
"""

from __future__ import annotations

import math
from typing import Mapping

from ..errors import CamCosimError
from ..margins.measure import LoopMeter, check_margins_spec
from ..scenario.resolve import ResolvedSystem
from ..scenario.system import MarginsSpec

__all__ = ["margin_penalty", "MarginCondition", "margin_condition_of", "INFEASIBLE",
           "UNMEASURED", "usable_below"]

#: A hard constraint scores a measured candidate above ``ms_max`` from this fraction of
#: the penalty up (module docstring) ...
INFEASIBLE = 0.5
#: ... and one it cannot measure from this fraction up.
UNMEASURED = 0.75


def usable_below(spec) -> float:
    """The value below which a tuning's best candidate is a usable result: the penalty,
    or under a hard margin constraint (``[tune] ms_max`` without ``margin_weight``) the
    least value of a candidate that violates it.

    Parameters
    ----------
    spec : TuneSpec
    """
    hard = spec.ms_max is not None and spec.margin_weight is None
    return spec.penalty * INFEASIBLE if hard else spec.penalty


def margin_penalty(ms: float, ms_max: float, weight: float, penalty: float,
                   objective: float = math.inf) -> float:
    """``weight * max(0, ms - ms_max)``, at most ``penalty``; ``penalty`` for a non-finite
    ``ms`` (not measured). With ``weight = inf`` (a hard constraint), graded as the module
    docstring says: ``penalty * (INFEASIBLE + (UNMEASURED - INFEASIBLE) * x / (1 + x))``
    with ``x = ms - ms_max`` above ``ms_max``, ``penalty * (UNMEASURED + (1 - UNMEASURED)
    * J / (1 + J))`` with ``J = objective`` where ``ms`` is not finite.

    Parameters
    ----------
    ms : float
        The worst sensitivity peak (1).
    ms_max : float
        The largest allowed (1), > 1.
    weight : float
        Objective units per unit of ``Ms`` above ``ms_max``, > 0 (``inf``: a constraint).
    penalty : float
        The tuning's penalty value (``[tune] penalty``).
    objective : float
        The candidate's objective on its conditions (>= 0; inf: unknown).
    """
    hard = math.isinf(weight)
    if not math.isfinite(ms):
        if not hard:
            return penalty
        j = max(0.0, float(objective)) if math.isfinite(objective) else math.inf
        grade = 1.0 if math.isinf(j) else j / (1.0 + j)
        return penalty * (UNMEASURED + (1.0 - UNMEASURED) * grade)
    excess = ms - ms_max
    if excess <= 0.0:
        return 0.0
    if hard:
        return penalty * (INFEASIBLE + (UNMEASURED - INFEASIBLE) * excess / (1.0 + excess))
    return min(penalty, weight * excess)


class MarginCondition:
    """The margin condition of a tuning (picklable: it holds the system and the spec).

    Parameters
    ----------
    resolved : ResolvedSystem
        The system the loops are measured on (its ``[margins]`` joints and points).
    spec : MarginsSpec
    ms_max, weight : float
        As for :func:`margin_penalty`.
    make_slave : callable, optional
        Passed to :class:`~cam_cosim.margins.measure.LoopMeter` (test slaves).
    """

    def __init__(self, resolved: ResolvedSystem, spec: MarginsSpec, ms_max: float = 2.0,
                 weight: float = math.inf, make_slave=None):
        if not ms_max > 1.0:
            raise ValueError(f"ms_max must be > 1, got {ms_max!r}")
        if not weight > 0.0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self.resolved, self.spec = resolved, spec
        self.ms_max, self.weight = float(ms_max), float(weight)
        self.make_slave = make_slave

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_meter"}

    def __setstate__(self, state):
        self.__dict__.update(state)

    def _get_meter(self) -> LoopMeter:
        meter = self.__dict__.get("_meter")
        if meter is None:
            problems = check_margins_spec(self.resolved, self.spec, "")
            if problems:
                raise CamCosimError("; ".join(f"{p.key}: {p.message}" for p in problems))
            meter = self._meter = LoopMeter(self.resolved, self.spec, self.make_slave)
        return meter

    def worst_ms(self, parameters: Mapping[str, object],
                 separately: bool = False) -> tuple[float, str]:
        """The candidate's worst ``Ms`` over the joints and points (inf when a loop cannot
        be measured), and where it is (or why not).

        As the tuning measures it (:meth:`LoopMeter.peaks_together`), or with
        ``separately`` as ``cam-cosim margins`` does (one joint at a time, on every tone;
        :meth:`LoopMeter.measure`, no linearity check): what a tuning reports of its best
        candidates."""
        try:
            meter = self._get_meter()
            if separately:
                measured, problems = meter.measure(parameters=parameters, linearity=False,
                                                   ms_only=True)
                readings = {j: {p: (m.margins.ms, 0.0) for p, m in pts.items()}
                            for j, pts in measured.items()}
            else:
                measured, problems = meter.peaks_together(parameters)
                readings = {j: {p: (r.ms, r.loop_at_f_max) for p, r in pts.items()}
                            for j, pts in measured.items()}
        except CamCosimError as exc:
            return math.inf, f"not measured: {exc}"
        if problems:
            return math.inf, f"not measured: {problems[0].message}"
        worst, where = -math.inf, ""
        for joint, points in readings.items():
            for point, (ms, top) in points.items():
                if top >= 1.0:
                    return math.inf, (f"not measured: {joint} at {point}: the loop gain is "
                                      f"{top:.3g} at f_max {self.spec.f_max:g} Hz, its "
                                      f"crossover above the measured band")
                if ms > worst:
                    worst, where = ms, f"{joint} at {point}"
        return worst, where

    def close(self) -> None:
        """Free this process's FMU instances (a later measurement creates them again)."""
        meter = self.__dict__.pop("_meter", None)
        if meter is not None:
            meter.close()

    def penalty(self, parameters: Mapping[str, object], penalty: float,
                objective: float = math.inf) -> tuple[float, str, bool]:
        """``(margin_penalty(...), status, met)`` of a candidate whose conditions gave
        ``objective``: ``met`` is False where it is not measured, and under a hard
        constraint where its ``Ms`` is above ``ms_max``."""
        ms, where = self.worst_ms(parameters)
        value = margin_penalty(ms, self.ms_max, self.weight, penalty, objective)
        met = math.isfinite(ms) and (ms <= self.ms_max or not math.isinf(self.weight))
        return value, (f"Ms {ms:.3g} ({where})" if math.isfinite(ms) else where), met


def margin_condition_of(resolved: ResolvedSystem, spec) -> MarginCondition | None:
    """The margin condition ``[tune] ms_max`` asks for on ``resolved`` (None without one).

    Parameters
    ----------
    resolved : ResolvedSystem
        The tuned system; its ``[margins]`` joints and points are measured.
    spec : TuneSpec
        ``ms_max`` and ``margin_weight`` (None: a hard constraint).
    """
    if spec.ms_max is None:
        return None
    weight = math.inf if spec.margin_weight is None else spec.margin_weight
    return MarginCondition(resolved, resolved.system.margins, ms_max=spec.ms_max,
                           weight=weight)
