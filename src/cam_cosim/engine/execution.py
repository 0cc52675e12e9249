"""Lifecycle of a co-simulation: instantiate once, run many times, close.

:class:`Execution` owns the slaves (one :class:`~cam_cosim.fmi.slave.FmuSlave` per instance),
the master algorithm (:mod:`cam_cosim.engine.algorithm`), the recorder
(:mod:`cam_cosim.engine.observer`) and the scenario events. It runs a
:class:`~cam_cosim.scenario.resolve.ResolvedSystem` -- a system that has been checked once, by
:func:`cam_cosim.scenario.resolve.resolve` -- and instantiates every FMU once. Each
:meth:`Execution.run`:

1. resets every instance if it ran before (``fmi2Reset``; PythonFMU's reset re-creates the
   Python model object, so every parameter must be applied again -- and is);
2. ``fmi2SetupExperiment(start, stop)``;
3. applies the instance parameters, updated with the run's overrides, in the FMI 2.0 phases
   their variables allow: those with ``causality = input`` or ``initial`` exact/approx before
   ``fmi2EnterInitializationMode``, the others right after it;
4. propagates initial values along the connections in zero-time passes until the outputs
   settle (:class:`~cam_cosim.errors.InitializationError` otherwise), then
   ``fmi2ExitInitializationMode``;
5. steps from start to stop (``t_k = start + k * step``), applying each ``[[events]]`` entry
   before the first step with ``t_k >= time`` (``fmi2Set*`` on a tunable parameter or input),
   checking every output read for NaN/inf, recording;
6. ``fmi2Terminate``.

A run may also end early on purpose: a monitor given to :meth:`Execution.run` (the online
tuning objective) stops it at a communication point; the result then has ``stopped_at`` set
and ``complete`` false, and is not an error.

A fault (an FMI call failing, a Python exception inside an FMU, a non-finite output, initial
values not settling, the wall-time limit) never loses the recorded data: the run returns a
:class:`RunResult` with ``complete=False``, the typed error, and the rows recorded up to the
fault; :meth:`RunResult.raise_for_error` (or ``run(..., raise_errors=True)``) raises it. The
next run resets the instances and starts afresh (an instance that returned ``fmi2Fatal`` is
replaced by a new one, see :meth:`cam_cosim.fmi.slave.FmuSlave.reset`).

Per-run parameter overrides (``run(parameters={"ctrl1.k1": 3.0})``) apply to that run only.
:meth:`Execution.close` (or leaving the ``with`` block) terminates and frees the instances.

Times are in seconds; values are in the FMUs' units.
"""

from __future__ import annotations

import logging
import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from .. import interrupts
from ..errors import CamCosimError, Interrupted, Problem, ScenarioError, SimulationError
from ..fmi.slave import FmuSlave
from ..scenario.resolve import ResolvedSystem, check_values, resolve
from ..scenario.system import Instance, System
from ..scenario.variables import Variable
from .algorithm import FixedStepAlgorithm, TimeGrid, make_algorithm
from .observer import Recorder, RowMonitor

__all__ = ["Execution", "RunResult", "DEFAULT_INIT_PASSES"]

_log = logging.getLogger(__name__)

#: Default maximum number of zero-time passes to settle initial values.
DEFAULT_INIT_PASSES = 50

# How often (in base steps) the wall-time limit is checked at most; a power of two is not
# needed, this just keeps the check's cost far below one step's.
_WATCHDOG_EVERY = 256
# How often (in base steps) a deferred signal is honoured at most without a wall-time
# limit: rare enough not to split the compiled lane's runs much.
_INTERRUPT_EVERY = 2048
# Wall time (s) aimed at between two such safe points: the steps between them are counted
# from the time the last ones took, so that a Ctrl-C is answered within about this even
# when one step takes long (a tiny h_max: up to the FMU's substep limit per step).
_SAFE_POINT_S = 0.05


@dataclass(frozen=True)
class RunResult:
    """The outcome of one run.

    Attributes
    ----------
    data : numpy.ndarray
        Structured array, field ``time`` (s) first, then ``instance.variable`` fields; the
        rows recorded (all of them, or those up to the fault).
    complete : bool
        True when the run reached the stop time.
    error : SimulationError or None
        What stopped an incomplete run.
    wall_time : float
        Wall-clock duration of the run (s).
    stopped_at : float or None
        The communication point (s) where a monitor stopped the run on purpose (then
        ``complete`` is False and ``error`` None).
    """

    data: np.ndarray
    complete: bool
    error: SimulationError | None = None
    wall_time: float = 0.0
    stopped_at: float | None = None

    @property
    def status(self) -> str:
        """``"complete"``, ``"stopped"`` (by a monitor) or ``"failed"``."""
        if self.complete:
            return "complete"
        return "stopped" if self.stopped_at is not None else "failed"

    def raise_for_error(self) -> "RunResult":
        """Raise :attr:`error` if the run is incomplete; return self otherwise."""
        if self.error is not None:
            raise self.error
        return self


class _Schedule:
    """Scenario events (the manipulator) and the wall-time watchdog, by step index.

    Implements the algorithm's events protocol: ``next_k`` and ``apply(k) -> next_k``.
    """

    def __init__(self, entries: Sequence[tuple[int, Callable[[], None]]], n_steps: int,
                 deadline: float | None, start: float, step: float):
        self._entries = sorted(entries, key=lambda e: e[0])
        self._pos = 0
        self._deadline = deadline
        self._start, self._step = start, step
        self._most = _WATCHDOG_EVERY if deadline is not None else _INTERRUPT_EVERY
        self._next_watch = 1   # then as many steps as _SAFE_POINT_S allows (_pace)
        self._watched = (0, _time.perf_counter())
        self._far = n_steps + 1
        self.next_k = self._compute_next()

    def _compute_next(self) -> int:
        nxt = self._entries[self._pos][0] if self._pos < len(self._entries) else self._far
        return min(nxt, self._next_watch)

    def _pace(self, k: int, now: float) -> int:
        """Steps to the next safe point: what ``_SAFE_POINT_S`` held of the last ones,
        growing at most fourfold, between 1 and ``_most``."""
        k0, t0 = self._watched
        self._watched = (k, now)
        done = max(k - k0, 1)
        fit = int(_SAFE_POINT_S * done / (now - t0)) if now > t0 else self._most
        return max(1, min(fit, 4 * done, self._most))

    def apply(self, k: int) -> int:
        if k >= self._next_watch:
            now = _time.perf_counter()
            self._next_watch = k + self._pace(k, now)
            interrupts.check()   # a safe point: between FMU calls
            if self._deadline is not None and now > self._deadline:
                t = self._start + k * self._step
                raise SimulationError(f"wall-time limit exceeded at t={t:.6g} s", time=t)
        while self._pos < len(self._entries) and self._entries[self._pos][0] <= k:
            self._entries[self._pos][1]()
            self._pos += 1
        self.next_k = self._compute_next()
        return self.next_k


def _event_step(t: float, start: float, step: float) -> int:
    """Index of the first communication point ``t_k >= t`` (tolerating round-off)."""
    x = (t - start) / step
    return max(0, math.ceil(x - 1e-9 * max(1.0, abs(x))))


def _setter(slave, var: Variable, value) -> Callable[[], None]:
    vr = [var.value_reference]
    if var.type == "Real":
        return lambda: slave.set_real_values(vr, [float(value)])
    if var.type in ("Integer", "Enumeration"):
        return lambda: slave.set_integer(vr, [int(value)])
    if var.type == "Boolean":
        return lambda: slave.set_boolean(vr, [bool(value)])
    return lambda: slave.set_string(vr, [str(value)])


@dataclass
class _Settings:
    """Values for one instance in one FMI phase, grouped by type for batched calls."""

    real: tuple[list[int], list[float]] = field(default_factory=lambda: ([], []))
    integer: tuple[list[int], list[int]] = field(default_factory=lambda: ([], []))
    boolean: tuple[list[int], list[bool]] = field(default_factory=lambda: ([], []))
    string: tuple[list[int], list[str]] = field(default_factory=lambda: ([], []))

    def add(self, var: Variable, value) -> None:
        if var.type == "Real":
            group, value = self.real, float(value)
        elif var.type in ("Integer", "Enumeration"):
            group, value = self.integer, int(value)
        elif var.type == "Boolean":
            group, value = self.boolean, bool(value)
        else:
            group, value = self.string, str(value)
        group[0].append(var.value_reference)
        group[1].append(value)

    def apply(self, slave) -> None:
        if self.real[0]:
            slave.set_real_values(*self.real)
        if self.integer[0]:
            slave.set_integer(*self.integer)
        if self.boolean[0]:
            slave.set_boolean(*self.boolean)
        if self.string[0]:
            slave.set_string(*self.string)


class Execution:
    """Instantiate a resolved system's FMUs once and run it, possibly many times.

    Parameters
    ----------
    system : ResolvedSystem or System
        A resolved system (see :func:`cam_cosim.scenario.resolve.resolve`); a plain
        :class:`~cam_cosim.scenario.system.System` is resolved here.
    strict : bool
        With a plain System: unconnected inputs are errors instead of warnings.
    slave_factory : callable, optional
        ``slave_factory(instance) -> slave`` replaces :class:`~cam_cosim.fmi.slave.FmuSlave`; the
        slave must also provide ``variables`` (a sequence of
        :class:`~cam_cosim.scenario.variables.Variable`) and the FmuSlave lifecycle methods. Used to
        test the master with pure-Python slaves (give a plain System then).
    max_init_passes : int
        Zero-time passes allowed for initial values to settle.
    logging_on : bool
        Passed to every FMU's ``fmi2Instantiate`` (FMU messages go to the ``cam_cosim.fmu``
        logger and into error reports).

    Attributes
    ----------
    resolved : ResolvedSystem
    system : System
    warnings : tuple of Problem
        The resolution's warnings.
    slaves : dict
        Instance name to slave, in declaration order.
    algorithm : FixedStepAlgorithm

    Raises
    ------
    ScenarioError
        If a plain System has errors.
    BuildError
        If a built-in FMU cannot be built.
    SimulationError
        If an FMU cannot be loaded or instantiated (already created instances are freed).
    """

    def __init__(self, system: ResolvedSystem | System, strict: bool = False, *,
                 slave_factory: Callable[[Instance], object] | None = None,
                 max_init_passes: int = DEFAULT_INIT_PASSES, logging_on: bool = True):
        self.max_init_passes = int(max_init_passes)
        self.slaves: dict[str, object] = {}
        self._closed = False
        self._ran = False
        try:
            with interrupts.deferred():
                self._set_up(system, strict, slave_factory, logging_on)
        except BaseException:
            with interrupts.deferred():
                self._release()
            raise

    def _set_up(self, system, strict, slave_factory, logging_on) -> None:
        if isinstance(system, ResolvedSystem):
            if slave_factory is not None:
                self.slaves = {n: slave_factory(system.system.instances[n])
                               for n in system.names}
            resolved = system
        else:
            supplied = None
            if slave_factory is not None:
                self.slaves = {n: slave_factory(inst)
                               for n, inst in system.instances.items()}
                supplied = {n: tuple(s.variables) for n, s in self.slaves.items()}
            resolved = resolve(system, strict=strict, variables=supplied)
        self.resolved = resolved
        self.system = resolved.system
        self.warnings = resolved.warnings
        self.index = resolved.index
        # Each instance's communication step (s): what a setting's substep limit is
        # checked against (check_values).
        self._steps = {name: resolved.system.simulation.step * rate
                       for name, rate in zip(resolved.names, resolved.rates)}
        for name in resolved.names:
            if name not in self.slaves:
                self.slaves[name] = FmuSlave(resolved.fmu_paths[name], name,
                                             logging_on=logging_on)
        for slave in self.slaves.values():
            if slave.state in ("loaded", "freed"):
                slave.instantiate()
        self._compile()

    # -- set-up -----------------------------------------------------------------------------

    def _compile(self) -> None:
        resolved = self.resolved
        names = list(resolved.names)
        self._names = names
        self._slave_list = [self.slaves[n] for n in names]
        self.links = list(resolved.links)
        self._rates = list(resolved.rates)
        self._recorded = list(resolved.recorded)
        position = {n: i for i, n in enumerate(names)}
        # The recorded Real outputs are read by the algorithm with the connected ones (one
        # batched get per instance and step); the recorder copies them from its buffer.
        observed = [(position[v.instance], v.value_reference, v.name)
                    for v in self._recorded if v.type == "Real" and v.causality == "output"]
        self.algorithm: FixedStepAlgorithm = make_algorithm(
            self.system.simulation.algorithm, self._slave_list, self.links, self._rates,
            observed)
        self._every = resolved.record_every
        self._events = [(ev.time, _setter(self.slaves[ev.variable.instance], ev.variable,
                                          ev.value)) for ev in resolved.events]

    def _settings(self, overrides: Mapping[str, object]):
        """Per instance: (before-initialization settings, during-initialization settings)."""
        values: dict[str, dict[str, tuple[Variable, object]]] = {
            n: {sv.variable.name: (sv.variable, sv.value)
                for sv in self.resolved.start_values.get(n, ())} for n in self._names}
        for qname, value in overrides.items():
            var = self.index.variable(qname)
            values[var.instance][var.name] = (var, value)
        plan = {}
        for n in self._names:
            before, during = _Settings(), _Settings()
            for var, value in values[n].values():
                (before if var.settable_in_instantiated else during).add(var, value)
            plan[n] = (before, during)
        return plan

    # -- running ----------------------------------------------------------------------------

    def run(self, parameters: Mapping[str, object] | None = None, stop: float | None = None,
            *, time_limit: float | None = None, raise_errors: bool = False,
            monitor: RowMonitor | None = None) -> RunResult:
        """Run the system once.

        Parameters
        ----------
        parameters : Mapping[str, value], optional
            ``{"instance.variable": value}`` overriding the instances' parameters for this run
            only.
        stop : float, optional
            Stop time (s) instead of ``[simulation] stop``.
        time_limit : float, optional
            Wall-clock limit (s); a run over it stops with a :class:`SimulationError`
            (checked every few hundred steps).
        raise_errors : bool
            Raise the run's error instead of returning an incomplete result; the exception
            then carries the result as its ``result`` attribute.
        monitor : RowMonitor, optional
            Looks at the recorded rows as they are written and may stop the run
            (:class:`~cam_cosim.engine.observer.RowMonitor`).

        Returns
        -------
        RunResult

        Raises
        ------
        ScenarioError
            If an override names an unknown or unsettable variable or has a bad value, or the
            stop time leaves no step.
        """
        if self._closed:
            raise SimulationError("the execution is closed")
        wall0 = _time.perf_counter()
        sim = self.system.simulation
        overrides = dict(parameters or {})
        problems = check_values(self.index, overrides, "<run parameters>", steps=self._steps)
        start, h = sim.start, sim.step
        if stop is None:
            n = self.resolved.n_steps
        else:
            n = int(round((float(stop) - start) / h))
        if n < 1:
            problems.append(Problem("<run parameters>", "stop",
                                    f"stop {stop!r} s leaves no step after start {start!r} s"))
        if problems:
            raise ScenarioError(problems)
        plan = self._settings(overrides)
        recorder = Recorder(self._recorded, self._names, self._slave_list, n, self._every,
                            self._rates, monitor=monitor)
        error: SimulationError | None = None
        stopped_at = None
        try:
            with interrupts.deferred():
                k_stop = self._run(plan, recorder, start, h, n, start + n * h, time_limit,
                                   wall0)
            if k_stop is not None:
                stopped_at = start + k_stop * h
        except SimulationError as e:
            error = e
            _log.info("run stopped: %s", e)
        except Interrupted as e:
            # Not a failure: the rows so far go with the interrupt, for the caller to keep.
            e.result = RunResult(recorder.result(), False, None,
                                 _time.perf_counter() - wall0, None)
            raise
        result = RunResult(recorder.result(), error is None and stopped_at is None, error,
                           _time.perf_counter() - wall0, stopped_at)
        if error is not None and raise_errors:
            error.result = result
            raise error
        return result

    def initialization_values(self, parameters: Mapping[str, object] | None = None
                              ) -> dict[str, float]:
        """What each connected input is given before ``fmi2ExitInitializationMode``.

        Runs the start of a run -- reset if needed, ``fmi2SetupExperiment``, the start
        values, ``fmi2EnterInitializationMode``, the zero-time passes -- and stops there, in
        initialization mode (the next :meth:`run` resets the instances).

        Parameters
        ----------
        parameters : Mapping[str, value], optional
            Overrides, as for :meth:`run`.

        Returns
        -------
        dict
            ``{"instance.input": value}`` for every connected input: ``gain * source +
            offset`` of the source's output read in initialization mode, in the input's
            unit.

        Raises
        ------
        ScenarioError
            For bad overrides.
        SimulationError
            If an FMU call fails or the values do not settle.
        """
        if self._closed:
            raise SimulationError("the execution is closed")
        overrides = dict(parameters or {})
        problems = check_values(self.index, overrides, "<run parameters>", steps=self._steps)
        if problems:
            raise ScenarioError(problems)
        sim = self.system.simulation
        with interrupts.deferred():
            self._initialize(self._settings(overrides), sim.start, sim.stop)
        inputs, names = self.algorithm.inputs, self._names
        return {f"{names[ln.target]}.{ln.target_name}":
                float(inputs[self.algorithm.input_position(k)])
                for k, ln in enumerate(self.links)}

    def _initialize(self, plan, start, stop) -> None:
        """A run up to the end of the initialization passes (still in initialization
        mode)."""
        slaves = self._slave_list
        if self._ran:
            for s in slaves:
                s.reset()
        self._ran = True
        for s in slaves:
            s.setup_experiment(start, stop)
        for name, s in zip(self._names, slaves):
            plan[name][0].apply(s)
        for s in slaves:
            s.enter_initialization_mode()
        for name, s in zip(self._names, slaves):
            plan[name][1].apply(s)
        self.algorithm.initialize(start, self.max_init_passes)

    def _run(self, plan, recorder, start, h, n, stop, time_limit, wall0) -> int | None:
        slaves = self._slave_list
        self._initialize(plan, start, stop)
        for s in slaves:
            s.exit_initialization_mode()
        self.algorithm.read_outputs(start)
        entries = [(_event_step(t, start, h), fn) for t, fn in self._events]
        deadline = None if time_limit is None else wall0 + float(time_limit)
        schedule = _Schedule(entries, n, deadline, start, h)
        # An output turning inf or NaN is detected and reported as an error; the arithmetic
        # on it before that point must not leak numpy RuntimeWarnings.
        with np.errstate(invalid="ignore", over="ignore"):
            grid = TimeGrid(start, h, self.system.simulation.time_grid)
            k_stop = self.algorithm.simulate(start, h, n, recorder, schedule, grid)
        for s in slaves:
            s.terminate()
        return k_stop

    # -- closing ----------------------------------------------------------------------------

    def _release(self) -> None:
        for name, slave in self.slaves.items():
            try:
                # FMI 2.0 allows fmi2Terminate only once initialized; otherwise just free.
                if getattr(slave, "state", None) == "step":
                    slave.terminate()
            except CamCosimError as e:
                _log.warning("instance '%s': terminate failed while closing: %s", name, e)
            try:
                slave.close()
            except CamCosimError as e:
                _log.warning("instance '%s': close failed: %s", name, e)

    def close(self) -> None:
        """Terminate and free every instance and unload the FMUs. Idempotent."""
        if not self._closed:
            self._closed = True
            with interrupts.deferred():
                self._release()

    def __enter__(self) -> "Execution":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
