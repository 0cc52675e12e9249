"""Fixed-step master algorithms: move Real values along connections and step the slaves.

An algorithm knows slaves only through their batched Real interface (``get_real(buffer)``,
``set_real(buffer)``, ``do_step(t, h)``, see :class:`Slave`) and value references; names are
resolved before it is built (:mod:`cam_cosim.scenario.system`). It owns no lifecycle: the execution
(:mod:`cam_cosim.engine.execution`) instantiates, initializes and terminates.

Call order
----------
1. **setup** -- the constructor. The Real outputs read from each instance -- the connected
   ones and the *observed* ones (those the recorder records) -- are laid out in one flat
   array ``outputs`` and the connected inputs in one flat array ``inputs`` (each instance's
   :class:`~cam_cosim.fmi.slave.RealBuffer` is a view into them), so one batched get and one
   batched set per instance and step move everything, the recorder copies its outputs from
   ``outputs`` instead of reading them again, and a connection ``to = gain * from + offset``
   is ``inputs = gain * outputs[src] + offset`` on flat arrays (numpy, no allocation). An
   instance with no connected input is never set; one with nothing to read is never read;
   one whose outputs are observed but none connected is read only when the observer
   samples it.
2. **initialize** -- :meth:`FixedStepAlgorithm.initialize`, called by the execution while every
   slave is in initialization mode: zero-time passes (get all outputs, transfer, set all
   inputs) until two successive reads of the outputs agree, so initial values travel along
   chains of direct feed-through; :class:`~cam_cosim.errors.InitializationError` if they do not
   settle. After ``fmi2ExitInitializationMode`` the execution calls
   :meth:`FixedStepAlgorithm.read_outputs` once.
3. **step** -- :meth:`FixedStepAlgorithm.simulate` runs macro steps ``k = 0 .. n-1`` at
   ``t_k = start + k * h`` (integer ``k``; time is never accumulated), then the final
   communication point ``t_n`` (outputs read, inputs set, recorded; no step). In each macro
   step, first the scenario events due at ``k`` are applied, then:

   * **Jacobi** (default): every instance due at ``k`` with connected outputs has its outputs
     read (values at ``t_k``); all outputs are checked for NaN/inf; all inputs are computed;
     every due instance gets its inputs set, is sampled by the observer (an instance whose
     outputs are only observed is read, and checked, just before), and steps
     ``fmi2DoStep(t_k, rate * h)``. Every instance sees the others' outputs of ``t_k``.
   * **Gauss-Seidel**: instances go in the order of the connection graph (see
     :func:`cam_cosim.scenario.links.gauss_seidel_order`); each due instance computes its inputs
     from the *current* outputs, has them set, is sampled, steps, and has its outputs read
     (values at the end of its step) and checked at once, so instances later in the order see
     them in the same macro step.

   Events are applied before the connections' values are set, so on a connected input the
   connection wins.

Multi-rate
----------
An instance with ``rate = r`` steps only when ``k % r == 0``, with one ``fmi2DoStep`` of
``r * h``; its inputs are sampled at its own step times, and between its steps other instances
(and the observer) see its outputs of its last communication point (zero-order hold). A step
that would pass ``t_n`` is shortened so that every instance ends exactly at ``t_n``.

Observer and events
-------------------
What the algorithm asks of the recorder and the scenario events are the protocols
:class:`Observer` and :class:`EventSchedule`; an observer may end a run early
(:meth:`Observer.commit` returning True, as the tuning objective does).

Units: times in seconds; values in the FMUs' own units (the connection's gain and offset
convert).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from ..errors import InitializationError, NonFiniteOutputError
from ..fmi.slave import RealBuffer
from ..scenario.links import Link, gauss_seidel_order
from .lane import JacobiLane

__all__ = [
    "Slave",
    "Observer",
    "EventSchedule",
    "TimeGrid",
    "FixedStepAlgorithm",
    "JacobiAlgorithm",
    "GaussSeidelAlgorithm",
    "make_algorithm",
]

# Steps the compiled lane runs in one call at most (a few tens of ms with native FMUs), so
# that Python handles a pending signal soon.
_LANE_CHUNK = 20_000

# Beyond this period (lcm of the rates, in base steps) the instances due at a step are
# computed on the fly instead of from a table.
_MAX_DUE_TABLE = 4096


class Slave(Protocol):
    """What an algorithm needs from a slave (:class:`~cam_cosim.fmi.slave.FmuSlave` or a mock)."""

    name: str

    def get_real(self, buffer: RealBuffer):
        """Read ``buffer.vrs`` into ``buffer.values``."""

    def set_real(self, buffer: RealBuffer) -> None:
        """Write ``buffer.values`` to ``buffer.vrs``."""

    def do_step(self, t: float, h: float) -> None:
        """Advance from ``t`` (s) over ``h`` (s)."""


@runtime_checkable
class Observer(Protocol):
    """What the algorithm needs from an observer (:class:`~cam_cosim.engine.observer.Recorder`).

    Attributes
    ----------
    real_outputs : sequence of tuple(int, int, str)
        ``(instance index, value reference, variable name)`` of the Real outputs the
        observer wants: the algorithm reads them with the connected ones (one batched get
        per instance and step) and checks them for NaN/inf.
    needs_sample : sequence of bool
        Per instance: whether :meth:`sample` still has something to read when the outputs
        are copied at commit (``bind(..., at_commit=True)``); instances without are not
        sampled then.
    sample_flags : sequence of bytes
        Per instance, indexed by step ``k`` in ``0..n``: sample it when it is due at ``k``.
    row_flags : bytes
        Indexed by ``k``: call :meth:`commit` at ``t_k``.
    """

    real_outputs: Sequence[tuple[int, int, str]]
    needs_sample: Sequence[bool]
    sample_flags: Sequence[bytes]
    row_flags: bytes

    def bind(self, values: np.ndarray, positions: Sequence[int], at_commit: bool) -> None:
        """Called once per run: ``values[positions[j]]`` holds ``real_outputs[j]`` as last
        read by the algorithm (kept, not copied). ``at_commit`` is True for Jacobi, where
        ``values`` holds every instance's outputs of the row's time whenever a row is
        committed, so the observer may copy them all then."""

    def sample(self, i: int, t: float) -> None:
        """Instance ``i``'s outputs of ``t`` (s) have been read and its inputs of ``t`` set,
        and it has not stepped yet: take what is to be recorded of it."""

    def commit(self, t: float) -> bool:
        """Write the row of communication point ``t`` (s). Return True to stop the run
        here (no further step is taken)."""


@runtime_checkable
class EventSchedule(Protocol):
    """Scenario events (and the wall-time watchdog), by step index.

    Attributes
    ----------
    next_k : int
        Step index of the next event, or a value past ``n``.
    """

    next_k: int

    def apply(self, k: int) -> int:
        """Apply what is due at step ``k`` (before its values are moved); return the new
        :attr:`next_k`."""


class _Unit:
    """Per-instance data bound once for the hot loop."""

    __slots__ = ("index", "slave", "out_buf", "read_buf", "in_buf", "rate", "out_zeros",
                 "out_slice", "in_slice", "src_index", "gain", "offset", "identity", "lazy",
                 "flags")

    def __init__(self, index, slave, rate):
        self.index = index
        self.slave = slave
        self.rate = rate
        self.out_buf = None   # every output read from this instance (connected + observed)
        self.read_buf = None  # out_buf if it is read whenever the instance is due, else None
        self.in_buf = None
        self.out_zeros = None
        self.out_slice = slice(0, 0)
        self.in_slice = slice(0, 0)
        self.src_index = None
        self.gain = None
        self.offset = None
        self.identity = True
        self.lazy = False     # outputs observed but none connected: read only when sampled
        self.flags = None     # the observer's sample flags for the current run


class TimeGrid:
    """The communication points ``t_k`` and step sizes of a run, from the integer ``k``.

    Parameters
    ----------
    start, step : float
        Start time and base step (s).
    kind : {"float", "nanoseconds"}
        ``"float"``: ``t_k = start + k*step``, a step of ``r`` base steps is ``r*step``.
        ``"nanoseconds"``: libcosim's clock, with start and step rounded to whole
        nanoseconds: ``t_k = (start_ns + k*step_ns) / 1e9`` and the step from ``t_k`` over
        ``r`` base steps ``t_{k+r} - t_k`` (libcosim's ``to_double_duration``), which varies
        by an ulp from step to step.
    """

    def __init__(self, start: float, step: float, kind: str = "float"):
        self.start, self.step, self.kind = float(start), float(step), kind
        if kind == "nanoseconds":
            self._start_ns, self._step_ns = round(start * 1e9), round(step * 1e9)
        elif kind != "float":
            raise ValueError(f"unknown time grid {kind!r}")

    def t(self, k: int) -> float:
        """The communication point of step ``k`` (s)."""
        if self.kind == "float":
            return self.start + k * self.step
        return (self._start_ns + k * self._step_ns) / 1e9

    @property
    def uniform(self) -> bool:
        """True when a step of ``r`` base steps has the same length wherever it starts."""
        return self.kind == "float"

    def h(self, k: int, r: int) -> float:
        """The length (s) of the ``r`` base steps from ``t_k``, as passed to ``fmi2DoStep``."""
        if self.kind == "float":
            return r * self.step
        return self.t(k + r) - self.t(k)


class FixedStepAlgorithm(ABC):
    """Common set-up of the fixed-step masters (see the module docstring for the call order).

    Parameters
    ----------
    slaves : sequence of Slave
        In declaration order; link indices refer to positions here.
    links : sequence of Link
        Resolved connections; each target input appears at most once (checked when the
        system is resolved, :func:`cam_cosim.scenario.resolve.resolve`).
    rates : sequence of int, optional
        Per instance, step every ``rate`` base steps (default all 1).
    observed : sequence of tuple(int, int, str), optional
        ``(instance index, value reference, variable name)`` of Real outputs to read besides
        the connected ones (what the recorder records), so that each instance is read with
        one batched get per communication point. An observer passed to :meth:`simulate`
        that asks for outputs not listed here extends the list (see :meth:`observe`).

    Attributes
    ----------
    outputs : numpy.ndarray
        Every output read (connected and observed), instance by instance (the last values
        read).
    inputs : numpy.ndarray
        All connected inputs, grouped by target instance (the last values computed).
    output_names : list of tuple(int, str)
        ``(instance index, variable name)`` of each entry of ``outputs``.
    """

    name = "fixed-step"
    #: Whether :meth:`simulate` may hand plain steps to the compiled lane
    #: (:mod:`cam_cosim.engine.lane`; it applies only when every slave is a native FMU).
    use_lane = True

    def __init__(self, slaves: Sequence[Slave], links: Sequence[Link],
                 rates: Sequence[int] | None = None,
                 observed: Sequence[tuple[int, int, str]] = ()):
        n = len(slaves)
        self.slaves = list(slaves)
        rates = [1] * n if rates is None else [int(r) for r in rates]
        if len(rates) != n or any(r < 1 for r in rates):
            raise ValueError("rates must hold one integer >= 1 per slave")
        self.rates = rates
        self.links = list(links)
        for ln in self.links:
            if not (0 <= ln.source < n and 0 <= ln.target < n):
                raise ValueError(f"link {ln} refers to an instance index outside 0..{n - 1}")
        self._order = self._step_order()
        self._period = math.lcm(*rates) if rates else 1
        self._lay_out(self._checked(observed))

    def _checked(self, observed) -> list[tuple[int, int, str]]:
        n = len(self.slaves)
        out = []
        for i, vr, vname in observed:
            if not 0 <= i < n:
                raise ValueError(f"observed output {vname!r} refers to instance index {i} "
                                 f"outside 0..{n - 1}")
            out.append((int(i), int(vr), str(vname)))
        return out

    def _lay_out(self, observed: list[tuple[int, int, str]]) -> None:
        """Build the flat arrays, the buffers and the due table for the outputs to read."""
        n = len(self.slaves)
        # Outputs: each (instance, vr) read once however many inputs it feeds and whether or
        # not it is also observed; an instance's connected outputs come first.
        wanted: list[list[tuple[int, str]]] = [[] for _ in range(n)]
        connected = [False] * n
        for ln in self.links:
            wanted[ln.source].append((ln.source_vr, ln.source_name))
            connected[ln.source] = True
        for i, vr, vname in observed:
            wanted[i].append((vr, vname))
        out_pos: dict[tuple[int, int], int] = {}
        self.output_names: list[tuple[int, str]] = []
        out_vrs: list[list[int]] = [[] for _ in range(n)]
        for i in range(n):
            for vr, vname in wanted[i]:
                if (i, vr) not in out_pos:
                    out_pos[(i, vr)] = len(self.output_names)
                    self.output_names.append((i, vname))
                    out_vrs[i].append(vr)
        self._observed = list(observed)
        self._out_pos = out_pos
        self.outputs = np.zeros(len(self.output_names))
        self._zeros = np.zeros(len(self.output_names))
        # Bound once: ndarray.take with out= and mode="clip" neither allocates nor buffers.
        self._take = self.outputs.take

        # Inputs: grouped by target instance, so each instance's inputs are one slice.
        by_target = sorted(range(len(self.links)), key=lambda k: self.links[k].target)
        ordered = [self.links[k] for k in by_target]
        self._in_pos = {k: j for j, k in enumerate(by_target)}
        self.inputs = np.zeros(len(ordered))
        self._src_index = np.array([out_pos[(ln.source, ln.source_vr)] for ln in ordered],
                                   dtype=np.intp)
        self._gain = np.array([ln.gain for ln in ordered], dtype=np.float64)
        self._offset = np.array([ln.offset for ln in ordered], dtype=np.float64)
        self._identity = bool(np.all(self._gain == 1.0) and np.all(self._offset == 0.0))

        self._units: list[_Unit] = []
        o = 0
        for i, slave in enumerate(self.slaves):
            u = _Unit(i, slave, self.rates[i])
            m = len(out_vrs[i])
            if m:
                u.out_slice = slice(o, o + m)
                u.out_buf = RealBuffer(out_vrs[i], self.outputs[o:o + m])
                u.out_zeros = self._zeros[o:o + m]
                u.lazy = not connected[i]
                u.read_buf = None if u.lazy else u.out_buf
            o += m
            self._units.append(u)
        a = 0
        while a < len(ordered):
            i = ordered[a].target
            b = a
            while b < len(ordered) and ordered[b].target == i:
                b += 1
            u = self._units[i]
            u.in_slice = slice(a, b)
            u.in_buf = RealBuffer([ln.target_vr for ln in ordered[a:b]], self.inputs[a:b])
            u.src_index = self._src_index[a:b]
            u.gain = self._gain[a:b]
            u.offset = self._offset[a:b]
            u.identity = bool(np.all(u.gain == 1.0) and np.all(u.offset == 0.0))
            a = b

        self._ordered_units = [self._units[i] for i in self._order]
        if self._period <= _MAX_DUE_TABLE:
            self._due_table = [self._entry(p) for p in range(self._period)]
        else:
            self._due_table = None

    def _lane(self, start: float, step: float, n: int, grid: TimeGrid):
        return None

    # -- hooks for subclasses ---------------------------------------------------------------

    def _step_order(self) -> list[int]:
        return list(range(len(self.slaves)))

    @property
    def order(self) -> list[int]:
        """Instance indices in the order they are stepped within a macro step."""
        return list(self._order)

    # -- observed outputs -------------------------------------------------------------------

    def observe(self, outputs: Sequence[tuple[int, int, str]]) -> bool:
        """Read these Real outputs too, from now on.

        Parameters
        ----------
        outputs : sequence of tuple(int, int, str)
            ``(instance index, value reference, variable name)``.

        Returns
        -------
        bool
            True if some were not read yet: the buffers were then laid out again (new
            ``outputs`` and ``inputs`` arrays holding zeros until the next read).
        """
        missing = [o for o in self._checked(outputs) if (o[0], o[1]) not in self._out_pos]
        if not missing:
            return False
        self._lay_out(self._observed + missing)
        return True

    def output_position(self, instance: int, value_reference: int) -> int:
        """Index in :attr:`outputs` of an output read from ``instance``.

        Raises
        ------
        KeyError
            If that output is neither connected nor observed.
        """
        return self._out_pos[(instance, value_reference)]

    def input_position(self, link: int) -> int:
        """Index in :attr:`inputs` of the input ``links[link]`` sets (what the master last
        gave it: ``gain * source + offset``, or the source itself for an identity link)."""
        return self._in_pos[link]

    def _attach(self, observer, start: float, at_commit: bool) -> None:
        """Make the observer's outputs part of the reads and tell it where they are.

        ``at_commit``: the observer may copy all recorded outputs when it writes a row (see
        ``Recorder.bind``); then only the instances it still has to read itself, or
        that are read only when sampled, are sampled.
        """
        requested = self._checked(observer.real_outputs)
        if self.observe(requested):
            self.read_outputs(start)  # the new buffers must hold the values at start
        observer.bind(self.outputs, [self._out_pos[(i, vr)] for i, vr, _ in requested],
                              at_commit)
        flags = observer.sample_flags
        for u in self._units:
            f = flags[u.index]
            if at_commit and not (u.lazy or observer.needs_sample[u.index]):
                f = bytes(len(f))
            u.flags = f

    # -- value transfer ---------------------------------------------------------------------

    def _entry(self, k: int) -> tuple[tuple[_Unit, ...], tuple[_Unit, ...], tuple[_Unit, ...]]:
        """Units due at step ``k``: all of them (in step order), those read, those set."""
        due = tuple(u for u in self._ordered_units if k % u.rate == 0)
        return (due, tuple(u for u in due if u.read_buf is not None),
                tuple(u for u in due if u.in_buf is not None))

    def _transfer_all(self) -> None:
        self._take(self._src_index, out=self.inputs, mode="clip")
        if not self._identity:
            np.multiply(self.inputs, self._gain, out=self.inputs)
            np.add(self.inputs, self._offset, out=self.inputs)

    # Non-finite detection: x . 0 is NaN exactly when x holds a NaN or an infinity (IEEE 754:
    # 0 * inf = NaN) and never overflows, so one dot product with zeros tests a whole buffer
    # without allocating (about 3x cheaper than isfinite().all() on short buffers);
    # np.isfinite then locates the culprit.

    def _check_all(self, t: float) -> None:
        if self.outputs.dot(self._zeros) != 0.0:
            self._raise_non_finite(int(np.argmin(np.isfinite(self.outputs))), t)

    def _check_unit(self, u: _Unit, t: float) -> None:
        vals = u.out_buf.values
        if vals.dot(u.out_zeros) != 0.0:
            self._raise_non_finite(u.out_slice.start + int(np.argmin(np.isfinite(vals))), t)

    def _read_unit(self, u: _Unit, t: float) -> None:
        u.slave.get_real(u.out_buf)
        self._check_unit(u, t)

    def _raise_non_finite(self, pos: int, t: float):
        i, vname = self.output_names[pos]
        raise NonFiniteOutputError(self.slaves[i].name, vname, float(self.outputs[pos]), t)

    def read_outputs(self, t: float) -> None:
        """Read every instance's outputs (connected and observed) and check them (at ``t`` (s))."""
        for u in self._units:
            if u.out_buf is not None:
                u.slave.get_real(u.out_buf)
        self._check_all(t)

    def write_inputs(self) -> None:
        """Compute every connected input from ``outputs`` and set it."""
        self._transfer_all()
        for u in self._units:
            if u.in_buf is not None:
                u.slave.set_real(u.in_buf)

    def initialize(self, t: float, max_passes: int = 50, rtol: float = 1e-12,
                   atol: float = 1e-12) -> int:
        """Propagate initial values along the connections (slaves in initialization mode).

        Each pass reads all outputs and sets all connected inputs. Outputs have settled when
        a read agrees with the previous one within ``rtol``/``atol``.

        Parameters
        ----------
        t : float
            Start time (s), for error messages.
        max_passes : int
            Give up after this many passes.
        rtol, atol : float
            Relative and absolute tolerance (output units) of the settling test.

        Returns
        -------
        int
            Passes used.

        Raises
        ------
        InitializationError
            If the outputs have not settled after ``max_passes`` passes (an algebraic loop
            that does not converge by fixed-point iteration).
        NonFiniteOutputError
            If an output is NaN or infinite.
        """
        previous = None
        for p in range(1, max_passes + 1):
            self.read_outputs(t)
            settled = previous is not None and np.allclose(self.outputs, previous,
                                                           rtol=rtol, atol=atol)
            self.write_inputs()
            if settled:
                return p
            previous = self.outputs.copy()
        moving = np.abs(self.outputs - previous)
        pos = int(np.argmax(moving))
        i, vname = self.output_names[pos]
        raise InitializationError(
            f"initial values did not settle along the connections within {max_passes} "
            f"zero-time passes (largest change {moving[pos]:.3g} at "
            f"'{self.slaves[i].name}.{vname}'); is there an algebraic loop?",
            instance=self.slaves[i].name, time=t)

    # -- stepping ---------------------------------------------------------------------------

    @abstractmethod
    def simulate(self, start: float, step: float, n_steps: int,
                 observer: Observer | None = None,
                 events: EventSchedule | None = None,
                 grid: TimeGrid | None = None) -> int | None:
        """Run ``n_steps`` macro steps from ``start`` (s) with base step ``step`` (s).

        Then handle the final communication point ``start + n_steps * step``. ``grid``
        gives the communication points and step sizes (default
        ``TimeGrid(start, step)``: ``t_k = start + k*step``). The slaves
        must have left initialization mode and :meth:`read_outputs` must have been called.

        Returns
        -------
        int or None
            None when the run reached ``t_n``; else the step index ``k`` whose row the
            observer's :meth:`~Observer.commit` answered True (the run stopped there).

        Raises
        ------
        SimulationError
            Whatever a slave or the non-finite check raises; the observer keeps the rows
            committed so far.
        """

    def _finish(self, t: float, n: int, observer, already_read: bool) -> None:
        if not already_read:
            self.read_outputs(t)
        self.write_inputs()
        if observer is not None:
            for u in self._units:
                if u.flags[n]:
                    if already_read and u.lazy:
                        self._read_unit(u, t)
                    observer.sample(u.index, t)
            if observer.row_flags[n]:
                observer.commit(t)


class JacobiAlgorithm(FixedStepAlgorithm):
    """Jacobi: all due instances read at ``t_k``, then all step (see module docstring)."""

    name = "jacobi"

    def _lane(self, start: float, step: float, n: int, grid: TimeGrid):
        return JacobiLane.for_algorithm(self, start, step, n, grid)

    def simulate(self, start: float, step: float, n_steps: int,
                 observer: Observer | None = None,
                 events: EventSchedule | None = None,
                 grid: TimeGrid | None = None) -> int | None:
        """Run ``n_steps`` Jacobi macro steps; see :meth:`FixedStepAlgorithm.simulate`."""
        n = int(n_steps)
        grid = grid if grid is not None else TimeGrid(start, step)
        tk, hr = grid.t, grid.h
        uniform = grid.uniform   # then t_k = start + k*step inline: no call per step
        sampling = False
        if observer is not None:
            self._attach(observer, start, True)
            sample, commit, row_flags = observer.sample, observer.commit, observer.row_flags
            # With the outputs copied at commit, only instances with something else to
            # record (or read only for the recorder) are ever sampled.
            sampling = any(1 in u.flags for u in self._units)   # memchr, not a loop
        next_event = events.next_k if events is not None else n + 1
        lane = self._lane(start, step, n, grid) if self.use_lane else None
        if lane is not None:
            return self._simulate_on_lane(lane, n, grid, observer, events, sampling)
        outputs, zeros, inputs = self.outputs, self._zeros, self.inputs
        take, src_index, identity = self._take, self._src_index, self._identity
        table, period = self._due_table, self._period
        # The hot loop calls bound methods held in tuples: per step and instance, nothing
        # is looked up. Steps before `tail` are never shortened (no step passes t_n).
        bound = None
        if table is not None:
            bound = [(tuple((u.slave.get_real, u.read_buf) for u in reads),
                      tuple((u.slave.set_real, u.in_buf) for u in sets),
                      tuple((u.slave.do_step, hr(0, u.rate)) for u in due), due)
                     for due, reads, sets in table]
        if not grid.uniform:
            bound = None   # step sizes vary from step to step: computed on each step
        tail = n - max(self.rates, default=1) + 1 if bound is not None else 0
        for k in range(n):
            t = start + k * step if uniform else tk(k)
            if k == next_event:
                next_event = events.apply(k)
            if k < tail:
                gets, puts, steps, due = bound[k % period]
            else:
                due, reads, sets = table[k % period] if table is not None else self._entry(k)
                gets = tuple((u.slave.get_real, u.read_buf) for u in reads)
                puts = tuple((u.slave.set_real, u.in_buf) for u in sets)
                steps = tuple((u.slave.do_step, hr(k, u.rate) if k + u.rate <= n
                               else hr(k, n - k)) for u in due)
            for get, buf in gets:
                get(buf)
            if outputs.dot(zeros) != 0.0:
                self._check_all(t)
            take(src_index, out=inputs, mode="clip")
            if not identity:
                np.multiply(inputs, self._gain, out=inputs)
                np.add(inputs, self._offset, out=inputs)
            for put, buf in puts:
                put(buf)
            if observer is not None:
                if sampling:
                    for u in due:
                        if u.flags[k]:
                            if u.lazy:
                                self._read_unit(u, t)
                            sample(u.index, t)
                if row_flags[k] and commit(t):
                    return k
            for do_step, hh in steps:
                do_step(t, hh)
        self._finish(tk(n), n, observer, already_read=False)
        return None


    def _simulate_on_lane(self, lane, n: int, grid: TimeGrid, observer, events,
                          sampling: bool) -> int | None:
        """:meth:`simulate` with the plain steps on the compiled lane.

        The steps where Python has something to do -- an event, the observer's samples or a
        row the observer must write itself -- go as in the Python loop: the event first,
        then the lane reads, checks, transfers and sets (its "pre" part), then the
        observer, then the steps go on in the lane up to the next such step. When the
        observer's rows are plain copies of the outputs read (``direct_rows``), the lane
        writes them itself, all but the rows where the observer's monitor must look. Same
        calls, same order, same values.
        """
        tk = grid.t
        next_event = events.next_k if events is not None else n + 1
        direct = None
        row_ks = None
        if observer is not None:
            sample, commit, row_flags = observer.sample, observer.commit, observer.row_flags
            # Rows the lane can sample and write itself: Real columns (the recorder says).
            rows_of = getattr(observer, "direct_rows", None)
            direct = rows_of() if rows_of is not None else None
            if direct is not None:
                lane.record_into(direct, row_flags, [u.flags for u in self._units],
                                 [u.lazy for u in self._units])
                row_ks = np.flatnonzero(np.frombuffer(bytes(row_flags), dtype=np.uint8)[:n])
                base = direct.row
                points = []
            else:
                sample_any = None
                if sampling:
                    sample_any = np.zeros(n + 1, dtype=bool)
                    for u in self._units:
                        sample_any |= np.frombuffer(bytes(u.flags), dtype=np.uint8).astype(bool)
                points = lane.control_points(row_flags, sample_any, n).tolist()
        else:
            points = []
        points.append(n)
        p = 0  # points[p] is the next observer point >= k

        def monitor_point() -> int:
            # The step of the row at which the monitor looks next: the observer writes it.
            next_check = observer.direct_rows().next_check
            j = next_check - 1 - base
            return int(row_ks[j]) if next_check > 0 and 0 <= j < len(row_ks) else n

        obs_point = monitor_point() if direct is not None else None
        k = 0
        pre_done = False
        while k < n:
            if k == next_event:
                next_event = events.apply(k)
            if direct is not None:
                point = obs_point
            else:
                while points[p] < k:
                    p += 1
                point = points[p]
            if point == k:
                t = tk(k)
                if not pre_done:
                    lane.run(k, k, False, True, tk)
                if sampling:
                    for u in self._units:
                        if k % u.rate == 0 and u.flags[k]:
                            if u.lazy:
                                self._read_unit(u, t)
                            sample(u.index, t)
                if row_flags[k] and commit(t):
                    return k
                pre_done = True
                if direct is not None:
                    lane.set_row(observer.rows)
                    obs_point = monitor_point()
                    point = obs_point
                else:
                    p += 1
                    point = points[p]
            # At most _LANE_CHUNK steps per call: a signal (Ctrl-C) is seen between calls.
            k_next = min(point, next_event, n, k + _LANE_CHUNK)
            # The pre part of the next observer point can go with this run, unless an
            # event comes first at that step.
            last_pre = k_next < n and k_next == point and k_next != next_event
            written = lane.row if direct is not None else 0
            try:
                lane.run(k, k_next, pre_done, last_pre, tk)
            finally:
                if direct is not None:
                    observer.rows_written(lane.row - written)
            pre_done = last_pre
            k = k_next
        self._finish(tk(n), n, observer, already_read=False)
        return None


class GaussSeidelAlgorithm(FixedStepAlgorithm):
    """Gauss-Seidel in connection-graph order (see :func:`gauss_seidel_order`)."""

    name = "gauss-seidel"

    def _step_order(self) -> list[int]:
        return gauss_seidel_order(len(self.slaves), self.links)

    def simulate(self, start: float, step: float, n_steps: int,
                 observer: Observer | None = None,
                 events: EventSchedule | None = None,
                 grid: TimeGrid | None = None) -> int | None:
        """Run ``n_steps`` Gauss-Seidel macro steps; see :meth:`FixedStepAlgorithm.simulate`.

        A row is committed at the end of its macro step (every instance sampled at ``t_k``
        before it stepped), so a stop requested at ``k`` leaves the slaves at ``t_{k+1}``.
        """
        n = int(n_steps)
        grid = grid if grid is not None else TimeGrid(start, step)
        tk, hr = grid.t, grid.h
        uniform = grid.uniform   # then t_k = start + k*step inline: no call per step
        if observer is not None:
            self._attach(observer, start, False)
            sample, commit, row_flags = observer.sample, observer.commit, observer.row_flags
        next_event = events.next_k if events is not None else n + 1
        take = self._take
        table, period = self._due_table, self._period
        for k in range(n):
            t = start + k * step if uniform else tk(k)
            if k == next_event:
                next_event = events.apply(k)
            due = table[k % period][0] if table is not None else self._entry(k)[0]
            for u in due:
                slave = u.slave
                ib = u.in_buf
                if ib is not None:
                    take(u.src_index, out=ib.values, mode="clip")
                    if not u.identity:
                        np.multiply(ib.values, u.gain, out=ib.values)
                        np.add(ib.values, u.offset, out=ib.values)
                    slave.set_real(ib)
                if observer is not None and u.flags[k]:
                    if u.lazy:
                        self._read_unit(u, t)
                    sample(u.index, t)
                r = u.rate
                if uniform:
                    hh = r * step if k + r <= n else (n - k) * step
                else:
                    hh = hr(k, r) if k + r <= n else hr(k, n - k)
                slave.do_step(t, hh)
                ob = u.read_buf
                if ob is not None:
                    slave.get_real(ob)
                    if ob.values.dot(u.out_zeros) != 0.0:
                        self._check_unit(u, t + hh)
            if observer is not None and row_flags[k] and commit(t):
                return k
        self._finish(tk(n), n, observer, already_read=True)
        return None


def make_algorithm(name: str, slaves: Sequence[Slave], links: Sequence[Link],
                   rates: Sequence[int] | None = None,
                   observed: Sequence[tuple[int, int, str]] = ()) -> FixedStepAlgorithm:
    """Build the algorithm named in ``[simulation] algorithm``.

    Parameters
    ----------
    name : str
        ``"jacobi"`` or ``"gauss-seidel"``.
    slaves, links, rates, observed
        As for :class:`FixedStepAlgorithm`.

    Raises
    ------
    ValueError
        For another name.
    """
    classes = {"jacobi": JacobiAlgorithm, "gauss-seidel": GaussSeidelAlgorithm}
    try:
        cls = classes[name]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; expected one of "
                         f"{', '.join(classes)}") from None
    return cls(slaves, links, rates, observed)
