"""A margin condition for tuning: the candidate's loops measured, a penalty beyond ``Ms``.

A candidate's gains are set in the runs of :func:`cam_cosim.margins.measure.measure_variant`
at every ``[margins]`` operating point; its worst sensitivity peak over the joints and
points, ``Ms``, is scored against ``ms_max``:

    penalty = weight * max(0, Ms - ms_max)            (a soft constraint, weight > 0)

``weight = inf`` makes it a hard constraint: a candidate above ``ms_max`` gets the tuning's
``penalty`` value. A candidate whose loops cannot be measured (a point not reached, an
injection that saturates, a failed run) gets the penalty too. The penalty is >= 0, so added
to a candidate's objective after its conditions it keeps their early stopping exact (a
candidate stopped at its cutoff is not measured at all).

What it costs: each joint and point one run of ``settle + (transient_periods + periods) /
f_min`` seconds (no linearity check). On native FMUs the runs go on the compiled stepping
lane, the injection included (:mod:`cam_cosim.engine.lane`); the FMUs are instantiated once
per worker process (:class:`~cam_cosim.margins.measure.LoopMeter`) and reset between
candidates. ``benchmarks/bench_margins.py`` measures the cost against the conditions'
(docs/performance.md, "The margin condition of a tuning").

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

__all__ = ["margin_penalty", "MarginCondition", "margin_condition_of"]


def margin_penalty(ms: float, ms_max: float, weight: float, penalty: float) -> float:
    """``weight * max(0, ms - ms_max)``, at most ``penalty``; ``penalty`` for a non-finite
    ``ms`` (not measured) and, with ``weight = inf``, for any ``ms > ms_max``.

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
    """
    if not math.isfinite(ms):
        return penalty
    excess = ms - ms_max
    if excess <= 0.0:
        return 0.0
    return penalty if math.isinf(weight) else min(penalty, weight * excess)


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
        Passed to :func:`~cam_cosim.margins.measure.measure_variant` (test slaves).
    linearity : bool
        Also measure at half the amplitude (twice the cost; the tuning does not use it).
    """

    def __init__(self, resolved: ResolvedSystem, spec: MarginsSpec, ms_max: float = 2.0,
                 weight: float = math.inf, make_slave=None, linearity: bool = False):
        if not ms_max > 1.0:
            raise ValueError(f"ms_max must be > 1, got {ms_max!r}")
        if not weight > 0.0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self.resolved, self.spec = resolved, spec
        self.ms_max, self.weight = float(ms_max), float(weight)
        self.make_slave = make_slave
        self.linearity = bool(linearity)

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

    def worst_ms(self, parameters: Mapping[str, object]) -> tuple[float, str]:
        """The candidate's worst ``Ms`` over the joints and points (inf when a loop cannot
        be measured), and where it is (or why not)."""
        try:
            measured, problems = self._get_meter().measure(parameters=parameters,
                                                           linearity=self.linearity,
                                                           ms_only=True)
        except CamCosimError as exc:
            return math.inf, f"not measured: {exc}"
        if problems:
            return math.inf, f"not measured: {problems[0].message}"
        worst, where = -math.inf, ""
        for joint, points in measured.items():
            for point, m in points.items():
                if m.margins.ms > worst:
                    worst, where = m.margins.ms, f"{joint} at {point}"
        return worst, where

    def close(self) -> None:
        """Free this process's FMU instances (a later measurement creates them again)."""
        meter = self.__dict__.pop("_meter", None)
        if meter is not None:
            meter.close()

    def penalty(self, parameters: Mapping[str, object], penalty: float) -> tuple[float, str]:
        """``(margin_penalty(...), status)`` of a candidate."""
        ms, where = self.worst_ms(parameters)
        value = margin_penalty(ms, self.ms_max, self.weight, penalty)
        return value, (f"Ms {ms:.3g} ({where})" if math.isfinite(ms) else where)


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
