"""Each joint's loop measured through the FMUs, at each operating point of ``[margins]``.

The loop is broken at the plant input the controller drives (``arm.u1``): the master adds a
multisine ``d`` to it through the plant's injection input (``arm.tau_m1``, a load torque on
the motor side of the cable, subtracted after the saturation: ``sign = -1``), so the plant
receives ``v = u + d``; the other joints' loops stay closed and untouched. Nothing of the
controller is used but what it sends the plant, so any FMU that fits the slot is measured
alike. ``L = -U / V`` (:func:`~cam_cosim.margins.response.two_signal_response`).

A measurement of one joint at one point is a run of the variant: the point's parameters
applied, ``settle`` seconds to reach the point (the plant inputs must have stopped moving
over the last quarter of a second, or the point is refused as not reached), then
``transient_periods`` periods of the multisine for the loop to reach its periodic steady
state (a number: a fraction of a period is a partial period), then ``periods`` periods
measured. It runs twice, at the amplitude and at half of
it: the two responses' largest difference is the linearity check, per point.

The injection is the master's: the plant's slave is wrapped (:class:`InjectionSlave`) so
that before each of its steps the injection input gets ``d_k / sign`` and the plant input
set by the connections is kept, sample by sample. On native FMUs the compiled stepping lane
runs these steps, the injection included (the wrapper hands it a
:class:`~cam_cosim.engine.lane.LaneInjection`: the precomputed sequence, the step counter
and the array the inputs are kept in), with the same calls in the same order as the Python
loop, so the same numbers bit for bit (``tests/margins/test_lane_injection.py``) at a
fraction of the cost (``benchmarks/bench_margins.py``).

Times in s, frequencies in Hz, the injection in the plant input's unit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..engine.execution import Execution
from ..engine.lane import LaneInjection
from ..errors import Problem, SimulationError
from ..fmi.slave import FmuSlave, RealBuffer
from ..scenario.resolve import ResolvedSystem, check_values
from ..scenario.system import MarginJoint, MarginsSpec
from .response import (Margins, design_multisine, interleaved_multisines,
                       linearity_deviation, loop_margins, sensitivity_peak,
                       two_signal_response)

__all__ = ["InjectionSlave", "LoopMeasurement", "LoopMeter", "measure_variant",
           "check_margins_spec", "transient_steps", "PeakReading", "TOGETHER_SCALES",
           "PEAK_SCREEN",
           "SETTLED_WINDOW_S", "SETTLED_FRACTION", "LIMIT_FRACTION"]

#: The plant inputs are checked for having stopped moving over this last stretch of the
#: settling time (s).
SETTLED_WINDOW_S = 0.25
#: ... to within this fraction of the injection's amplitude (peak to peak).
SETTLED_FRACTION = 0.1
#: An injection that drives the plant input beyond this fraction of its limit saturates.
LIMIT_FRACTION = 0.98
#: :meth:`LoopMeter.peaks_together` searches between the points only the minima of
#: ``|1 + L|`` within this factor of the least at the points
#: (:func:`~.response.sensitivity_peak`'s ``screen``).
PEAK_SCREEN = 1.5
#: The amplitudes (fractions of ``[margins] amplitude``) :meth:`LoopMeter.peaks_together`
#: tries in turn at a point where the injection saturates.
TOGETHER_SCALES = (1.0, 0.25, 0.0625)


@dataclass(frozen=True)
class PeakReading:
    """One loop's sensitivity peak as :meth:`LoopMeter.peaks_together` reads it.

    Attributes
    ----------
    ms : float
        ``max |1 / (1 + L)|`` (:func:`~.response.sensitivity_peak`).
    ms_hz : float
        Its frequency (Hz).
    scale : float
        The fraction of ``[margins] amplitude`` it was measured at.
    loop_at_f_max : float
        ``|L|`` at the highest tone: at 1 or more the loop's gain crossover lies above the
        measured band, and ``ms`` says nothing of it.
    """

    ms: float
    ms_hz: float
    scale: float
    loop_at_f_max: float


class InjectionSlave:
    """A plant's slave with injections added before each of its steps.

    Everything but ``set_real`` and ``do_step`` goes to the wrapped slave. ``set_real``
    passes the connections' values on and keeps the plant inputs watched
    (``watched_vrs``), one row per step; ``do_step`` sets each injection input ``i`` to
    ``d_i[j] / sign_i`` for the ``j``-th step since the injection began (0 before and
    after), all of them in one ``set_real``.

    Parameters
    ----------
    slave : FmuSlave
        The plant's slave.
    watched_vrs : sequence of int
        Value references of the plant inputs kept (each joint's break point).
    """

    def __init__(self, slave, watched_vrs):
        self._slave = slave
        self._watched = np.asarray(watched_vrs, dtype=np.uint32)
        self._where = None
        self._count = np.zeros(1, dtype=np.int64)   # the steps so far, shared with the lane
        self.configure((), 0, (), 0, 0)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)   # never mistaken for a native slave by the lane
        return getattr(self._slave, name)

    def configure(self, injection_vrs, begin: int, signs, n_steps: int,
                  signal_period: int, signals: np.ndarray | None = None) -> None:
        """Before a run: inject column ``i`` of ``signals`` (one period, shape
        ``(signal_period, len(injection_vrs))``, repeated) through ``injection_vrs[i]``
        from this slave's step number ``begin`` on; keep ``n_steps`` rows of the watched
        inputs. ``injected`` is then what reaches the plant input of each injection
        (``d``, shape ``(n_steps, len(injection_vrs))``)."""
        vrs = tuple(int(v) for v in injection_vrs)
        self._vrs = vrs
        self._inj = RealBuffer(list(vrs)) if vrs else None
        self._begin = int(begin)
        self._end = int(n_steps)
        self._period = int(signal_period)
        sign = np.asarray(signs, dtype=float).reshape(len(vrs))
        # What the injection inputs get at each step of the run: 0, then the signals.
        self._values = np.zeros((int(n_steps), len(vrs)))
        if signals is not None and vrs and n_steps > begin:
            one = np.asarray(signals, dtype=float).reshape(self._period, len(vrs))
            reps = -(-(n_steps - begin) // self._period)
            self._values[begin:] = np.tile(one, (reps, 1))[:n_steps - begin] / sign
        self.injected = self._values * sign
        self.kept = np.zeros((int(n_steps), len(self._watched)))
        self._count[0] = 0

    def lane_injection(self):
        """What the compiled lane runs in this wrapper's place (a
        :class:`~cam_cosim.engine.lane.LaneInjection`)."""
        return LaneInjection(self._slave, self._vrs, self._values,
                             self._begin if self._vrs else self._end, self._end,
                             self._count, tuple(int(v) for v in self._watched), self.kept)

    def set_real(self, buffer) -> None:
        self._slave.set_real(buffer)
        if self._where is None:
            where = []
            for vr in self._watched:
                hit = np.nonzero(buffer.vrs == vr)[0]
                where.append(int(hit[0]) if hit.size else -1)
            self._where = np.array(where)
            if (self._where < 0).any():
                raise SimulationError("a watched plant input is not set by a connection")
        j = int(self._count[0])
        if j < self._end:
            buffer.values.take(self._where, out=self.kept[j])

    def do_step(self, t: float, h: float) -> None:
        j = int(self._count[0])
        inj = self._inj
        if inj is not None and self._begin <= j < self._end:
            inj.values[:] = self._values[j]
            self._slave.set_real(inj)
        self._slave.do_step(t, h)
        self._count[0] = j + 1


@dataclass
class LoopMeasurement:
    """One joint's loop at one operating point.

    Attributes
    ----------
    frequencies_hz : numpy.ndarray
    loop : numpy.ndarray of complex
        ``L`` at the amplitude.
    loop_half : numpy.ndarray of complex
        ``L`` at half of it.
    margins : Margins
        Of ``loop``.
    deviation_db, deviation_deg : numpy.ndarray
        Per frequency, the linearity check (:func:`.response.linearity_deviation`).
    peak_input : float
        The largest ``|v|`` the plant received while injected.
    wall_s, cpu_s : float
        What the two runs cost.
    """

    frequencies_hz: np.ndarray
    loop: np.ndarray
    loop_half: np.ndarray
    margins: Margins
    deviation_db: np.ndarray
    deviation_deg: np.ndarray
    peak_input: float
    wall_s: float = 0.0
    cpu_s: float = 0.0


def check_margins_spec(resolved: ResolvedSystem, spec: MarginsSpec | None,
                       source: str) -> list[Problem]:
    """What keeps ``spec`` from being measured on ``resolved``: no table or no point, a
    point's value its variable does not take, a break point that is not a connected Real
    input, an injection input the plant lacks, a limit that is not a parameter of it."""
    if spec is None:
        return [Problem(source, "margins", "the scenario declares no operating points: "
                                           "expected a table [margins] with joints and "
                                           "points (docs/scenario_format.md)")]
    problems = []
    if not spec.points:
        problems.append(Problem(source, "margins.points", "expected at least one operating "
                                                          "point"))
    if not spec.joints:
        problems.append(Problem(source, "margins.joints", "expected at least one joint"))
    index = resolved.index
    for i, (name, _settle, pairs) in enumerate(spec.points):
        problems += check_values(index, dict(pairs), source, f"margins.points[{i}].")
    connected = {c.target for c in resolved.system.connections}
    for joint in spec.joints:
        inst = joint.plant_input.partition(".")[0]
        for what, name, role in (("plant_input", joint.plant_input, "input"),
                                 ("injection", joint.injection, "input"),
                                 ("limit", joint.limit, "parameter")):
            if name is None:
                continue
            if name.partition(".")[0] != inst:
                problems.append(Problem(source, f"{joint.key}.{what}",
                                        f"{name!r} is not a variable of the plant instance "
                                        f"{inst!r} of plant_input"))
                continue
            var = index.find(name)
            if var is None:
                fmu = (resolved.system.instances[inst].fmu
                       if inst in resolved.system.instances else "no such instance")
                problems.append(Problem(source, f"{joint.key}.{what}",
                                        f"the plant {inst!r} ({fmu}) has no variable "
                                        f"{name.partition('.')[2]!r}: the loop cannot be "
                                        f"broken there"))
            elif var.type != "Real" or var.causality != role:
                problems.append(Problem(source, f"{joint.key}.{what}",
                                        f"{name!r} is a {var.type} {var.causality}; "
                                        f"expected a Real {role}"))
            elif what == "plant_input" and name not in connected:
                problems.append(Problem(source, f"{joint.key}.plant_input",
                                        f"{name!r} is driven by no connection: expected "
                                        f"the input the controller's output drives"))
        first = spec.joints[0].plant_input.partition(".")[0]
        if inst != first:
            problems.append(Problem(source, f"{joint.key}.plant_input",
                                    f"every joint must break the loop at the same plant "
                                    f"instance ({first!r})"))
        if joint.injection in connected:
            problems.append(Problem(source, f"{joint.key}.injection",
                                    f"{joint.injection!r} is driven by a connection: "
                                    f"the injection needs a free input"))
    return problems


def transient_steps(spec: MarginsSpec, period_steps: int) -> int:
    """The injection's steps before the measured periods: ``transient_periods`` periods,
    rounded to whole steps (the signal is periodic, so the measured periods begin at any
    step of it and still hold whole periods of every tone)."""
    return int(round(spec.transient_periods * period_steps))


def _run_point(execution: Execution, overrides: Mapping[str, object], stop: float,
               pname: str) -> None:
    """One injected run of a point; a run that stops early raises its error."""
    result = execution.run(parameters=overrides, stop=stop)
    if not result.complete:
        raise result.error if result.error is not None else SimulationError(
            f"the run of point {pname!r} stopped early")


def _limit_value(resolved: ResolvedSystem, name: str, overrides: Mapping[str, object]):
    if name in overrides:
        return float(overrides[name])
    var = resolved.index.variable(name)
    for sv in resolved.start_values.get(var.instance, ()):
        if sv.variable.name == var.name:
            return float(sv.value)
    return float(var.start)


def _factory(resolved: ResolvedSystem, plant: str, watched: list[int], holder: dict,
             make_slave=None):
    def make(instance):
        slave = (FmuSlave(resolved.fmu_paths[instance.name], instance.name)
                 if make_slave is None else make_slave(instance))
        if instance.name == plant:
            slave = InjectionSlave(slave, watched)
            holder["plant"] = slave
        return slave
    return make


class LoopMeter:
    """The FMUs of one system held for measuring its loops, again and again.

    :func:`measure_variant` builds one for a single measurement; the tuning's margin
    condition (:mod:`cam_cosim.tuning.margin_condition`) keeps one per worker, so the FMUs
    are instantiated once and only reset between candidates. Close it (or use it as a
    context manager) to free them.

    Parameters
    ----------
    resolved : ResolvedSystem
    spec : MarginsSpec
        Checked by :func:`check_margins_spec` first (its problems are the caller's).
    make_slave : callable, optional
        As for :func:`measure_variant`.
    """

    def __init__(self, resolved: ResolvedSystem, spec: MarginsSpec, make_slave=None):
        self.resolved, self.spec = resolved, spec
        index = resolved.index
        self.plant = spec.joints[0].plant_input.partition(".")[0]
        watched = [index.variable(j.plant_input).value_reference for j in spec.joints]
        sim = resolved.system.simulation
        rate = resolved.rates[list(resolved.names).index(self.plant)]
        self.h = sim.step * rate
        self.signal = design_multisine(spec.f_min, spec.f_max, spec.frequencies, self.h,
                                       spec.amplitude)
        self._together = None   # peaks_together's multisines, made at its first call
        self._holder: dict = {}
        self.execution = Execution(resolved, slave_factory=_factory(
            resolved, self.plant, watched, self._holder, make_slave))

    def measure(self, *, variant: str = "", source: str = "",
                tick: Callable[[str], None] | None = None,
                parameters: Mapping[str, object] | None = None,
                linearity: bool = True, ms_only: bool = False) -> tuple[dict, list[Problem]]:
        """Every joint at every point (see :func:`measure_variant`, which it does); with
        ``ms_only`` each measurement's margins hold only the sensitivity peak
        (:func:`~cam_cosim.margins.response.sensitivity_peak`: the same ``ms``, the other
        margins NaN), what the tuning's margin condition needs."""
        spec = self.spec
        problems: list[Problem] = []
        out: dict = {j.name: {} for j in spec.joints}
        run = _Runner(self.execution, self._holder["plant"], self.signal, spec,
                      self.resolved, self.resolved.index, self.h, variant, source, tick,
                      (1.0, 0.5) if linearity else (1.0,),
                      sensitivity_peak if ms_only else loop_margins)
        for pname, settle, pairs in spec.points:
            for ji, joint in enumerate(spec.joints):
                got, problem = run.joint(ji, joint, pname, spec.settle if settle is None
                                         else settle, {**(parameters or {}), **dict(pairs)})
                if problem is not None:
                    problems.append(problem)
                    if problem.key.startswith("margins.points"):
                        break   # not reached: the same for every joint
                else:
                    out[joint.name][pname] = got
        return out, problems

    def peaks_together(self, parameters: Mapping[str, object] | None = None
                       ) -> tuple[dict, list[Problem]]:
        """Every joint's sensitivity peak at every point, the joints injected together:
        one run a point, where :meth:`measure` runs one a joint and point.

        Each joint gets its own multisine, ``[margins] frequencies`` tones of the band,
        none of them another joint's (:func:`~.response.interleaved_multisines`): around a
        linear loop each joint's tones then carry only its own loop, ``L_i = -U_i / V_i``
        with the other joints' loops closed, as :meth:`measure` has it (around a loop that
        is not linear the joints' tones mix). So that each joint's tones are as dense as
        :meth:`measure`'s, the period is ``J / f_min`` for ``J`` joints (the lowest tone
        ``f_min / J``): a point costs ``settle + transient + periods * J / f_min``
        seconds, where :meth:`measure` costs ``J`` times ``settle + transient + periods /
        f_min`` (``transient`` is ``transient_periods / f_min`` in both). A point where the
        injection saturates is measured again at the smaller amplitudes of
        :data:`TOGETHER_SCALES`. No linearity check, and only the sensitivity peak
        (:func:`~.response.sensitivity_peak`). What the tuning's margin condition runs
        (:mod:`cam_cosim.tuning.margin_condition`).

        Returns
        -------
        readings : dict
            ``{joint name: {point name: PeakReading}}``.
        problems : list of Problem
            Points not reached, injections that saturate at every amplitude tried (an
            unstable loop at the point; such a point's readings are left out).
        """
        spec, h = self.spec, self.h
        slave = self._holder["plant"]
        if self._together is None:
            parts = len(spec.joints)
            self._together = interleaved_multisines(spec.f_min / parts, spec.f_max,
                                                    spec.frequencies, parts, h,
                                                    spec.amplitude)
        signals = self._together
        period = signals[0].period_steps
        index = self.resolved.index
        vrs = tuple(index.variable(j.injection).value_reference for j in spec.joints)
        signs = tuple(j.sign for j in spec.joints)
        out: dict = {j.name: {} for j in spec.joints}
        problems: list[Problem] = []
        for pname, settle, pairs in spec.points:
            settle = spec.settle if settle is None else settle
            overrides = {**(parameters or {}), **dict(pairs)}
            begin = int(round(settle / h))
            first = begin + transient_steps(spec, period // len(spec.joints))
            n_plant = first + spec.periods * period
            stop = self.resolved.system.simulation.start + n_plant * h
            measured = slice(first, n_plant)
            limits = [None if j.limit is None else _limit_value(self.resolved, j.limit,
                                                                overrides)
                      for j in spec.joints]
            for attempt, scale in enumerate(TOGETHER_SCALES):
                slave.configure(vrs, begin, signs, n_plant, period,
                                np.column_stack([s.period_signal(scale) for s in signals]))
                _run_point(self.execution, overrides, stop, pname)
                u = slave.kept
                if attempt == 0:
                    problem = _unreached(u, begin, h, spec.amplitude, pname, settle)
                    if problem is not None:
                        problems.append(problem)
                        break
                peaks = np.max(np.abs(u[begin:]), axis=0)
                hit = [ji for ji, lim in enumerate(limits)
                       if lim is not None and peaks[ji] >= LIMIT_FRACTION * lim]
                if not hit:
                    for ji, joint in enumerate(spec.joints):
                        loop = two_signal_response(u[measured, ji],
                                                   slave.injected[measured, ji], signals[ji])
                        peak = sensitivity_peak(signals[ji].frequencies_hz, loop,
                                                screen=PEAK_SCREEN)
                        out[joint.name][pname] = PeakReading(peak.ms, peak.ms_hz, scale,
                                                             float(abs(loop[-1])))
                    break
                if attempt == len(TOGETHER_SCALES) - 1:
                    j = spec.joints[hit[0]]
                    # how soon the torque reaches its limit: an unstable loop, how unstable
                    at = min(int(np.argmax(np.abs(u[begin:, ji]) >= LIMIT_FRACTION
                                           * limits[ji])) for ji in hit)
                    problems.append(Problem(
                        "", "margins.amplitude",
                        f"{j.name} at {pname!r}: the injection drives the torque to "
                        f"{peaks[hit[0]]:.3g}, at its limit {limits[hit[0]]:g} ({j.limit}), "
                        f"{at * h:.3g} s after it starts, even at {scale:g} of the "
                        f"amplitude"))
        return out, problems

    def close(self) -> None:
        """Free the FMU instances."""
        self.execution.close()

    def __enter__(self) -> "LoopMeter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def measure_variant(resolved: ResolvedSystem, spec: MarginsSpec, *, variant: str = "",
                    source: str = "", tick: Callable[[str], None] | None = None,
                    make_slave=None, parameters: Mapping[str, object] | None = None,
                    linearity: bool = True) -> tuple[dict, list[Problem]]:
    """Measure every joint of ``spec`` at every point on one variant.

    Parameters
    ----------
    resolved : ResolvedSystem
        The variant.
    spec : MarginsSpec
    variant, source : str
        For the messages.
    tick : callable, optional
        Called after each run with what ran.
    make_slave : callable, optional
        ``make_slave(instance) -> slave`` instead of an :class:`FmuSlave` of the
        instance's FMU (pure-Python test slaves).
    parameters : mapping, optional
        ``{"instance.parameter": value}`` for every run (a tuning candidate's gains); a
        point's own values win.
    linearity : bool
        Run each measurement again at half the amplitude (the linearity check); without it
        one run each, half the cost, and the deviations are NaN.

    Returns
    -------
    results : dict
        ``{joint name: {point name: LoopMeasurement}}``.
    problems : list of Problem
        Points not reached, injections that saturate (the measurement of such a point is
        left out).
    """
    problems = check_margins_spec(resolved, spec, source)
    if problems:
        return {}, problems
    with LoopMeter(resolved, spec, make_slave) as meter:
        return meter.measure(variant=variant, source=source, tick=tick,
                             parameters=parameters, linearity=linearity)


class _Runner:
    """The two runs (the amplitude and half of it) of one joint at one point."""

    def __init__(self, ex, slave, signal, spec, resolved, index, h, variant, source, tick,
                 scales, arithmetic=loop_margins):
        self.ex, self.slave, self.signal, self.spec = ex, slave, signal, spec
        self.scales, self.arithmetic = scales, arithmetic
        self.resolved, self.index, self.h = resolved, index, h
        self.variant, self.source, self.tick = variant, source, tick

    def joint(self, ji: int, joint: MarginJoint, pname: str, settle: float,
              overrides: dict) -> tuple[LoopMeasurement | None, Problem | None]:
        spec, signal, slave, h = self.spec, self.signal, self.slave, self.h
        begin = int(round(settle / h))
        first = begin + transient_steps(spec, signal.period_steps)
        n_plant = first + spec.periods * signal.period_steps
        stop = self.resolved.system.simulation.start + n_plant * h
        measured = slice(first, n_plant)
        limit = (None if joint.limit is None
                 else _limit_value(self.resolved, joint.limit, overrides))
        inj_vr = self.index.variable(joint.injection).value_reference
        responses, peak, wall, cpu = [], 0.0, 0.0, 0.0
        for scale in self.scales:
            slave.configure((inj_vr,), begin, (joint.sign,), n_plant, signal.period_steps,
                            signal.period_signal(scale))
            w0, c0 = time.perf_counter(), time.process_time()
            _run_point(self.ex, overrides, stop, pname)
            wall += time.perf_counter() - w0
            cpu += time.process_time() - c0
            if self.tick is not None:
                self.tick(f"{self.variant} {joint.name} {pname}")
            u = slave.kept
            if scale == 1.0:
                problem = _unreached(u, begin, h, spec.amplitude, pname, settle,
                                     self.variant, self.source)
                if problem is not None:
                    return None, problem
            peak = max(peak, float(np.max(np.abs(u[begin:]))))
            if limit is not None and peak >= LIMIT_FRACTION * limit:
                return None, Problem(
                    self.source, "margins.amplitude",
                    f"variant {self.variant!r}, {joint.name} at {pname!r}: the injection "
                    f"drives a torque to {peak:.3g}, at its limit {limit:g} ({joint.limit}): "
                    f"expected an amplitude that never saturates")
            responses.append(two_signal_response(u[measured, ji], slave.injected[measured, 0],
                                                 signal))
        full = responses[0]
        half = responses[1] if len(responses) > 1 else np.full_like(full, np.nan)
        dev_db, dev_deg = linearity_deviation(full, half)
        return LoopMeasurement(signal.frequencies_hz, full, half,
                               self.arithmetic(signal.frequencies_hz, full), dev_db, dev_deg,
                               peak, wall, cpu), None


def _unreached(u, begin: int, h: float, amplitude: float, pname: str, settle: float,
               variant: str = "", source: str = "") -> Problem | None:
    """A problem when the plant inputs ``u`` (one row a step of ``h`` s) still move at the
    end of the settling time (step ``begin``), against the injection's ``amplitude``."""
    w = int(round(SETTLED_WINDOW_S / h))
    lo = max(0, begin - w)
    moving = float(np.max(np.ptp(u[lo:begin], axis=0))) if begin > lo else math.inf
    tol = SETTLED_FRACTION * amplitude
    if moving <= tol:
        return None
    return Problem(source, f"margins.points[{pname}]",
                   f"variant {variant!r}: the loop does not reach point {pname!r} "
                   f"in {settle:g} s: the plant inputs still move by {moving:.3g} (peak "
                   f"to peak over the last {SETTLED_WINDOW_S:g} s) against {tol:.3g} "
                   f"allowed; give it a longer settle, or a point the loop holds")
