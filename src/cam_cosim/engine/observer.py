"""Recording: chosen variables into one preallocated structured array.

:class:`Recorder` is the observer of a run (it implements
:class:`cam_cosim.engine.algorithm.Observer`). It only reads. Its result is one numpy structured
array whose first field is ``time`` (s) and whose other fields are named ``instance.variable``
(all float64: Integer, Enumeration and Boolean values are stored exactly as 0/1 or whole
numbers). The array is allocated once, for every row the run can produce; a run that fails
returns the rows recorded up to the failure.

Rows are written at ``t = start + j * every * step`` for ``j = 0, 1, ...`` up to the stop time
(the stop time itself only when it falls on that grid). An instance is sampled when it is
due (see :mod:`cam_cosim.engine.algorithm`), after its inputs have been set and before it steps; a
slower instance (``rate > 1``) shows the values of its last communication point between its
steps. Its recorded outputs are the values the algorithm read at that communication point
and passed along the connections; for an output with direct feed-through of an instance
whose outputs feed connections, that is the value before that point's inputs were set.

Columns are grouped by instance (in declaration order); within an instance come the Real
outputs, the other Real variables, then Integer/Enumeration and Boolean variables, each in
model-description order. Recorded Real outputs are read by the algorithm together with the
connected ones, checked for NaN/inf like them, and copied from the algorithm's buffer
(:meth:`Recorder.bind`); the recorder itself reads only the other recorded variables.

A :class:`RowMonitor` given to the recorder looks at the rows written so far every
``monitor.every`` rows and may end the run (the online tuning objective,
:mod:`cam_cosim.tuning.objective`). Writing results to files is :mod:`cam_cosim.output.results`'
job.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Protocol, Sequence

import numpy as np

from ..fmi.slave import RealBuffer
from ..scenario.variables import Variable

__all__ = ["Recorder", "RowMonitor", "LaneRows", "empty_result"]


class RowMonitor(Protocol):
    """Looks at the rows a :class:`Recorder` has written and may stop the run.

    Attributes
    ----------
    first : int
        Rows written at the first call of :meth:`check` (>= 1).
    every : int
        Rows between two calls of :meth:`check` (>= 1).
    """

    first: int
    every: int

    def check(self, rows: np.ndarray, n: int) -> bool:
        """``rows[:n]`` are written (a 2-D float64 array, columns as
        :attr:`Recorder.names`); return True to stop the run now."""


def _layout(variables: Sequence[Variable], instances: Sequence[str]) -> tuple[tuple, list]:
    """The recorder's columns (``time``, then per instance its Real outputs, other Reals,
    Integers and Booleans) and, per instance, those four groups of variables."""
    pos = {name: i for i, name in enumerate(instances)}
    groups: list[list[Variable]] = [[] for _ in instances]
    for v in variables:
        groups[pos[v.instance]].append(v)
    names = ["time"]
    layout = []
    for vs in groups:
        reals_out = [v for v in vs if v.type == "Real" and v.causality == "output"]
        reals_other = [v for v in vs if v.type == "Real" and v.causality != "output"]
        ints = [v for v in vs if v.type in ("Integer", "Enumeration")]
        bools = [v for v in vs if v.type == "Boolean"]
        layout.append((reals_out, reals_other, ints, bools))
        names += [v.qualified for v in reals_out + reals_other + ints + bools]
    return tuple(names), layout


def empty_result(variables: Sequence[Variable], instances: Sequence[str]) -> np.ndarray:
    """A result with the recorder's columns and no row (a run that recorded nothing:
    lost with its worker, or interrupted there)."""
    names, _ = _layout(variables, instances)
    return np.zeros(0, dtype=[(nm, np.float64) for nm in names])


@functools.lru_cache(maxsize=64)
def _row_flags(n: int, every: int) -> bytes:
    """Indexed by ``k`` in ``0..n``: a row at ``t_k`` (every ``every`` base steps)."""
    return (np.arange(n + 1) % every == 0).astype(np.uint8).tobytes()


@functools.lru_cache(maxsize=256)
def _sample_flags(n: int, every: int, rate: int) -> bytes:
    """Indexed by ``k``: sample an instance of ``rate`` due at ``k``.

    It is read if a row falls before its next communication point (the final point ``n``
    is handled by the algorithm's finish). A pure function of its arguments, cached: a
    tuning runs the same layout thousands of times.
    """
    ks = np.arange(n + 1)
    next_row = -(-ks // every) * every   # next row at or after k
    flags = (ks % rate == 0) & (next_row < np.minimum(ks + rate, n))
    flags[n] = n % every == 0
    return flags.astype(np.uint8).tobytes()


class LaneRows(NamedTuple):
    """The recorder's rows as a compiled lane writes them (:meth:`Recorder.direct_rows`).

    Attributes
    ----------
    flat : numpy.ndarray
        The rows, 2-D float64, time first.
    stage : numpy.ndarray or None
        The staging row, when a row is more than the outputs (None: the outputs go
        straight into columns ``1..m``).
    positions, out_columns : numpy.ndarray
        ``row[out_columns[j]] = values[positions[j]]`` at each row.
    row, n_rows, next_check : int
        The next row index, the rows there are, the row count at which the monitor must
        look (-1: never; :meth:`Recorder.commit` writes that row itself).
    others : tuple
        Per instance, None or ``(value references, column)``: its other recorded Reals,
        read at its samples into ``stage[column:]``.
    """

    flat: np.ndarray
    stage: np.ndarray | None
    positions: np.ndarray
    out_columns: np.ndarray
    row: int
    n_rows: int
    next_check: int
    others: tuple


def _offset_in(base: np.ndarray, view: np.ndarray) -> int:
    """Index in ``base`` where the 1-D view ``view`` starts."""
    return (view.ctypes.data - base.ctypes.data) // base.itemsize


class _InstanceColumns:
    __slots__ = ("slave", "name", "out_stage", "out_pos", "other", "int_vrs", "int_slice",
                 "bool_vrs", "bool_slice")


class Recorder:
    """Observer writing chosen variables into one preallocated structured array.

    Recorded Real outputs are not read again: the algorithm reads them together with the
    connected outputs (one batched get per instance, see :mod:`cam_cosim.engine.algorithm`), checks
    them for NaN/inf and hands the recorder its output array (:meth:`bind`), from
    which the recorder copies them into the staging row (instance by instance in
    :meth:`sample`, or all at once in :meth:`commit`). The recorder reads only the other
    recorded variables (Real parameters, inputs and locals; Integer, Enumeration and
    Boolean variables), and only when it samples.

    Parameters
    ----------
    variables : sequence of Variable
        What to record (see :func:`cam_cosim.scenario.variables.select_variables`).
    instances : sequence of str
        Instance names in declaration order (the algorithm's indices).
    slaves : sequence
        The slaves, same order; read with ``get_real``/``get_integer``/``get_boolean``.
    n_steps : int
        Base steps in the run.
    every : int, optional
        Record every ``every`` base steps (the interval divided by the base step).
    rates : sequence of int, optional
        Instance rates (default all 1), to know when each instance must be read.
    monitor : RowMonitor, optional
        Called once ``monitor.first`` rows are written, then every ``monitor.every`` rows;
        a True answer makes :meth:`commit` return True, which stops the run.

    Attributes
    ----------
    real_outputs : tuple of tuple(int, int, str)
        ``(instance index, value reference, variable name)`` of the recorded Real outputs,
        in column order: what the algorithm must read for the recorder.
    needs_sample : tuple of bool
        Per instance: it has recorded variables besides Real outputs, which :meth:`sample`
        reads. With the outputs copied at commit (``bind(..., at_commit=True)``),
        :meth:`sample` does nothing for the other instances and need not be called.
    sample_flags : list of bytes
        Per instance, indexed by step ``k`` in ``0..n_steps``: sample it when it is due at
        ``k``.
    row_flags : bytes
        Indexed by ``k``: write a row at ``t_k``.
    """

    def __init__(self, variables: Sequence[Variable], instances: Sequence[str],
                 slaves: Sequence, n_steps: int, every: int = 1,
                 rates: Sequence[int] | None = None, monitor: RowMonitor | None = None):
        n = int(n_steps)
        every = int(every)
        if every < 1:
            raise ValueError("every must be >= 1")
        if n < 0:
            raise ValueError("n_steps must be >= 0")
        rates = [1] * len(instances) if rates is None else list(rates)
        names, layout = _layout(variables, instances)
        self.names = names
        self.n_rows = n // every + 1
        self.every = every
        self.n_steps = n
        self.data = np.zeros(self.n_rows, dtype=[(nm, np.float64) for nm in names])
        # All fields are float64, so the structured array is also a plain 2-D float array.
        self._flat = self.data.view(np.float64).reshape(self.n_rows, len(names))
        self._stage = np.zeros(len(names))
        self._row = 0
        self._monitor = monitor
        if monitor is not None and (int(monitor.every) < 1 or int(monitor.first) < 1):
            raise ValueError("monitor.first and monitor.every must be >= 1")
        # Row count at which the monitor looks next (never, without a monitor).
        self._next_check = int(monitor.first) if monitor is not None else -1
        self._take = None
        self._commit_pos = None
        self._direct = False

        self._columns: list[_InstanceColumns | None] = []
        real_outputs = []
        out_columns: list[int] = []
        c = 1
        for i, (ro, rr, ints, bools) in enumerate(layout):
            if not (ro or rr or ints or bools):
                self._columns.append(None)
                continue
            col = _InstanceColumns()
            col.slave = slaves[i]
            col.name = instances[i]
            col.out_stage = self._stage[c:c + len(ro)] if ro else None
            col.out_pos = None
            real_outputs += [(i, v.value_reference, v.name) for v in ro]
            out_columns += range(c, c + len(ro))
            c += len(ro)
            col.other = RealBuffer([v.value_reference for v in rr],
                                   self._stage[c:c + len(rr)]) if rr else None
            c += len(rr)
            col.int_vrs = [v.value_reference for v in ints]
            col.int_slice = slice(c, c + len(ints))
            c += len(ints)
            col.bool_vrs = [v.value_reference for v in bools]
            col.bool_slice = slice(c, c + len(bools))
            c += len(bools)
            self._columns.append(col)
        self.real_outputs = tuple(real_outputs)
        # Staging-row columns of real_outputs, for the copy at commit.
        self._out_columns = np.array(out_columns, dtype=np.intp)
        self._commit_values = np.zeros(len(real_outputs))
        self._bound = not real_outputs
        self.needs_sample = tuple(col is not None and (col.other is not None or bool(col.int_vrs)
                                                       or bool(col.bool_vrs))
                                  for col in self._columns)

        self.row_flags = _row_flags(n, every)
        self.sample_flags: list[bytes] = [
            bytes(n + 1) if col is None else _sample_flags(n, every, rates[i])
            for i, col in enumerate(self._columns)]

    @property
    def rows(self) -> int:
        """Rows written so far."""
        return self._row

    def bind(self, values: np.ndarray, positions: Sequence[int],
                     at_commit: bool = False) -> None:
        """Tell the recorder where the algorithm keeps the recorded Real outputs.

        Parameters
        ----------
        values : numpy.ndarray
            The algorithm's 1-D float64 array of outputs read (kept, not copied).
        positions : sequence of int
            ``values[positions[j]]`` is :attr:`real_outputs` ``[j]``.
        at_commit : bool
            False: :meth:`sample` copies instance ``i``'s outputs. True: :meth:`commit`
            copies every recorded output in one operation, and :meth:`sample` reads only the
            other variables (see :attr:`needs_sample`). Right when, at each row, ``values``
            holds every instance's outputs of its last communication point at or before the
            row's time (Jacobi, whose instances step after the row is written); not for
            Gauss-Seidel, whose instances step, and are read, one after the other.
        """
        pos = np.asarray(positions, dtype=np.intp)
        if pos.shape != (len(self.real_outputs),):
            raise ValueError(f"expected {len(self.real_outputs)} positions, got {pos.shape}")
        if len(pos) and not (0 <= pos.min() and pos.max() < len(values)):
            raise ValueError("a position lies outside the values array")
        self._take = values.take
        self._commit_pos = pos if at_commit and len(pos) else None
        # The recorded Real outputs fill columns 1..m and nothing else is recorded: commit
        # copies them straight into the row, without the staging row.
        m = len(pos)
        self._direct = (self._commit_pos is not None and not any(self.needs_sample)
                        and np.array_equal(self._out_columns, np.arange(1, m + 1))
                        and len(self.names) == m + 1)
        self._out_block = self._flat[:, 1:m + 1]
        self._times = self._flat[:, 0]
        j = 0
        for col in self._columns:
            if col is not None and col.out_stage is not None:
                m = len(col.out_stage)
                col.out_pos = None if at_commit else pos[j:j + m]
                j += m
        self._bound = True

    def sample(self, i: int, t: float) -> None:
        """Take instance ``i``'s recorded values at ``t`` (s) into the staging row.

        Copies its recorded Real outputs from the algorithm's array (unless they are copied at
        :meth:`commit`) and reads its other recorded variables.
        """
        col = self._columns[i]
        if col is None:
            return
        if col.out_pos is not None:
            # mode="clip": with out= given, take neither allocates nor buffers.
            self._take(col.out_pos, out=col.out_stage, mode="clip")
        if col.other is not None:
            col.slave.get_real(col.other)
        if col.int_vrs:
            self._stage[col.int_slice] = col.slave.get_integer(col.int_vrs)
        if col.bool_vrs:
            self._stage[col.bool_slice] = col.slave.get_boolean(col.bool_vrs)

    def commit(self, t: float) -> bool:
        """Write the staging row as the next row, at time ``t`` (s).

        Returns
        -------
        bool
            True when the monitor asks to stop the run (checked every ``monitor.every``
            rows); False otherwise.

        Raises
        ------
        RuntimeError
            If Real outputs are recorded and :meth:`bind` was not called.
        IndexError
            If every preallocated row is written.
        """
        row = self._row
        if row >= self.n_rows:
            raise IndexError("recorder is full")
        if not self._bound:
            raise RuntimeError("recorder: Real outputs are recorded but bind was "
                               "not called")
        if self._direct:
            self._take(self._commit_pos, out=self._out_block[row], mode="clip")
            self._times[row] = t
        else:
            if self._commit_pos is not None:
                self._take(self._commit_pos, out=self._commit_values, mode="clip")
                self._stage.put(self._out_columns, self._commit_values)
            self._stage[0] = t
            self._flat[row] = self._stage
        self._row = row + 1
        if self._row == self._next_check:
            self._next_check += self._monitor.every
            return bool(self._monitor.check(self._flat, self._row))
        return False

    def direct_rows(self) -> "LaneRows | None":
        """What a compiled stepping lane needs to sample and write rows in the place of
        :meth:`sample` and :meth:`commit`.

        Only for Real columns with the outputs copied at commit (``bind(...,
        at_commit=True)``): a row is the time, ``values[positions]`` in ``out_columns`` and
        the other recorded Reals (parameters, inputs) as last sampled. None when an Integer
        or Boolean variable is recorded, or the outputs are copied at sampling.
        """
        if not self._bound or (self.real_outputs and self._commit_pos is None):
            return None
        if any(col is not None and (col.int_vrs or col.bool_vrs) for col in self._columns):
            return None
        others = tuple(None if col is None or col.other is None
                       else (col.other.vrs, _offset_in(self._stage, col.other.values))
                       for col in self._columns)
        positions = (self._commit_pos if self._commit_pos is not None
                     else np.zeros(0, dtype=np.intp))
        return LaneRows(self._flat, None if self._direct else self._stage, positions,
                        self._out_columns, self._row, self.n_rows, self._next_check, others)

    def rows_written(self, count: int) -> None:
        """``count`` rows were written past :attr:`rows` by a lane (see :meth:`direct_rows`)."""
        row = self._row + int(count)
        if row > self.n_rows or (self._next_check > 0 and row >= self._next_check):
            raise RuntimeError("the lane wrote past the rows it was given")
        self._row = row

    def result(self) -> np.ndarray:
        """The rows written so far (a view of the preallocated array)."""
        return self.data[:self._row]
