"""The compiled stepping lane: the Jacobi master's plain steps, run in C.

With native FMUs a macro step costs the FMUs about a microsecond, and the Python loop of
:meth:`cam_cosim.engine.algorithm.JacobiAlgorithm.simulate` -- a ctypes call per FMI function,
numpy transfers, the bookkeeping -- becomes most of the step (docs/performance.md). The
lane is that loop in C (``engine/jacobi_lane.c``): it calls the FMUs' ``fmi2GetReal``,
``fmi2SetReal`` and ``fmi2DoStep`` through the pointers the slaves already hold, on the
algorithm's own ``outputs`` and ``inputs`` arrays, with the same order of calls and the same
arithmetic (transfers, gains and offsets, rates, step shortening, the time grid), so the
results are the same bit for bit.

It is a fast path, not a second master: Python keeps the steps where something of Python's
happens -- scenario events, the observer's samples and rows (the recorder, the tuning
objective and its cutoffs), the final point -- and hands the steps in between to the lane.
It is used when every slave is an :class:`~cam_cosim.fmi.slave.FmuSlave` of a native FMU (a
pythonfmu FMU gains nothing from it: its cost is inside the FMU), or a wrapper of one that
hands the lane its work as a :class:`LaneInjection` (the margins' injection: a precomputed
input sequence set on one input before each step, and the inputs kept); ``CAM_COSIM_LANE=0`` turns
it off, and it is off, saying nothing, where no C compiler is there to build it.

The library is compiled on demand (:func:`cam_cosim.fmi.native_build.find_compiler`, the native
FMUs' flags) into ``$CAM_COSIM_CACHE/lane/<key>/``, stored with its digest and verified
before it is loaded (:mod:`cam_cosim.fmi.build_cache`).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import sys
import tempfile
import threading
from dataclasses import dataclass
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import BuildError, SimulationError
from ..fmi.build_cache import cached, discard, store
from ..fmi.fmu_catalog import cache_dir
from ..fmi.native_build import (NoCompilerError, cflags, compile_shared_library, find_compiler,
                                shared_library_suffix)
from ..fmi.native_interface import GENERATION_TOOL

__all__ = ["LANE_OK", "LANE_FMI_ERROR", "LANE_NON_FINITE", "FUNCTION_NAMES", "lane_enabled",
           "lane_library", "library_file", "JacobiLane", "LaneInjection"]

LANE_OK, LANE_FMI_ERROR, LANE_NON_FINITE = 0, 1, 2
#: FMI function names by the lane's function codes.
FUNCTION_NAMES = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep")

_SOURCE = Path(__file__).resolve().parent / "jacobi_lane.c"
_LOCK = threading.Lock()
_LIBRARY: list = []       # [ctypes.CDLL] once loaded, [None] once found impossible

_I64P = POINTER(c_int64)
_U32P = POINTER(c_uint)
_F64P = POINTER(c_double)
_VPP = POINTER(c_void_p)


@dataclass(frozen=True)
class LaneInjection:
    """Known input sequences the lane sets on one instance, step by step.

    What a wrapping slave's ``lane_injection()`` gives the lane (the margins' injection,
    :class:`cam_cosim.margins.measure.InjectionSlave`): for the wrapped instance's ``j``-th
    step (``j = count[0]``, which the lane advances after each step), ``values[j]`` is set
    on ``value_references`` (one ``fmi2SetReal``) before the step while ``begin <= j < end``;
    and, after its inputs are set, while ``j < end``, ``kept[j]`` gets the inputs
    ``watched_vrs`` just set.

    Attributes
    ----------
    slave : FmuSlave
        The wrapped native slave the lane calls.
    value_references : tuple of int
        The injected inputs (none: nothing is set).
    values : numpy.ndarray of float64, shape (end, len(value_references))
    begin, end : int
    count : numpy.ndarray of int64, shape (1,)
        Shared with the wrapper, which the Python loop advances alike.
    watched_vrs : sequence of int
    kept : numpy.ndarray of float64, shape (end, len(watched_vrs))
    """

    slave: object
    value_references: tuple
    values: np.ndarray
    begin: int
    end: int
    count: np.ndarray
    watched_vrs: tuple
    kept: np.ndarray


class _LanePlan(ctypes.Structure):
    """``LanePlan`` of jacobi_lane.c, field for field."""

    _fields_ = [
        ("n_units", c_int64), ("components", _VPP), ("get_real", _VPP),
        ("set_real", _VPP), ("do_step", _VPP), ("rate", _I64P), ("read", _I64P),
        ("out_offset", _I64P), ("out_count", _I64P), ("out_vrs", _U32P),
        ("in_offset", _I64P), ("in_count", _I64P), ("in_vrs", _U32P),
        ("outputs", _F64P), ("n_outputs", c_int64), ("inputs", _F64P), ("n_inputs", c_int64),
        ("src_index", _I64P), ("gain", _F64P), ("offset", _F64P), ("identity", c_int64),
        ("nanoseconds", c_int64), ("start", c_double), ("step", c_double),
        ("start_ns", c_int64), ("step_ns", c_int64), ("n", c_int64),
        ("record", c_int64), ("rows", _F64P), ("row_stride", c_int64), ("row_pos", _I64P),
        ("n_row_pos", c_int64), ("row_flags", POINTER(ctypes.c_ubyte)), ("row", c_int64),
        ("sample_flags", POINTER(POINTER(ctypes.c_ubyte))), ("lazy", _I64P),
        ("stage", _F64P), ("out_col", _I64P), ("other_count", _I64P),
        ("other_offset", _I64P), ("other_col", _I64P), ("other_vrs", _U32P),
        ("inj_unit", c_int64), ("inj_n", c_int64), ("inj_vrs", _U32P), ("inj_values", _F64P),
        ("inj_begin", c_int64), ("inj_end", c_int64), ("inj_count", _I64P),
        ("keep_count", c_int64), ("keep_pos", _I64P), ("kept", _F64P),
        ("fail_k", c_int64), ("fail_unit", c_int64), ("fail_function", c_int64),
        ("fail_status", c_int64),
    ]


def lane_enabled() -> bool:
    """Whether the lane may be used (``CAM_COSIM_LANE`` is not ``0``)."""
    return os.environ.get("CAM_COSIM_LANE", "1").strip() not in ("0", "off", "no", "false")


def _build(folder: Path, cc: list[str]) -> Path:
    name = f"cam_cosim_lane{shared_library_suffix()}"
    with tempfile.TemporaryDirectory(prefix="cam_cosim_lane_") as tmp:
        out = compile_shared_library(cc, [_SOURCE], [], Path(tmp) / name,
                                     "the stepping lane")
        return store(folder, out)


def _load(path: Path):
    """The library at ``path``, its functions typed; OSError if it cannot be loaded."""
    lib = ctypes.CDLL(str(path))
    lib.lane_run.restype = c_int
    lib.lane_run.argtypes = (POINTER(_LanePlan), c_int64, c_int64, c_int, c_int)
    lib.lane_plan_size.restype = c_size_t
    if lib.lane_plan_size() != ctypes.sizeof(_LanePlan):
        raise BuildError("the stepping lane's plan layout differs from lane.py's")
    return lib


def _folder(cc: list[str]) -> Path:
    h = hashlib.sha256(_SOURCE.read_bytes())
    h.update(" ".join(cc + list(cflags())).encode())
    return cache_dir() / "lane" / h.hexdigest()[:12]


def library_file(cc: list[str]) -> Path:
    """The lane library in the cache for the compiler ``cc``, verified, or built now."""
    folder = _folder(cc)
    return (cached(folder, f"cam_cosim_lane{shared_library_suffix()}", "library")
            or _build(folder, cc))


def lane_library():
    """The loaded lane library, built on first use; None where no C compiler is there.

    The cached library is verified against its stored digest before it is loaded
    (:func:`cam_cosim.fmi.build_cache.cached`: a truncated or garbage file is removed and
    rebuilt, never mapped); one that still does not load is rebuilt once. A compiler that
    fails leaves the lane off with a warning: the Python loop gives the same results.
    """
    with _LOCK:
        if _LIBRARY:
            return _LIBRARY[0]
        try:
            cc = find_compiler()
        except NoCompilerError:
            _LIBRARY.append(None)
            return None
        folder = _folder(cc)
        lib = None
        try:
            for attempt in range(2):
                path = library_file(cc)
                try:
                    lib = _load(path)
                    break
                except OSError as exc:
                    if attempt:
                        raise BuildError(f"the stepping lane {path} does not load: "
                                         f"{exc}") from None
                    print(f"warning: cached library {path} does not load ({exc}); removed "
                          "and rebuilt", file=sys.stderr)
                    discard(folder)
        except (BuildError, SimulationError) as exc:
            print(f"warning: the compiled stepping lane is off: {exc}", file=sys.stderr)
        _LIBRARY.append(lib)
        return lib


def _address(fn) -> int:
    return ctypes.cast(fn, c_void_p).value


def _injection_of(slave):
    """The :class:`~cam_cosim.engine.lane.LaneInjection` a slave asks the lane to run
    (an injecting wrapper's ``lane_injection()``), or None."""
    hook = getattr(type(slave), "lane_injection", None)
    return None if hook is None else hook(slave)


def _native_of(slave):
    """The slave whose FMU the lane calls: a wrapper's wrapped slave, else the slave."""
    injection = _injection_of(slave)
    return slave if injection is None else injection.slave


def _all_native(slaves) -> bool:
    if sum(_injection_of(s) is not None for s in slaves) > 1:
        return False   # the lane runs one injection
    for s in map(_native_of, slaves):
        md = getattr(s, "model_description", None)
        if md is None or getattr(md, "generationTool", None) != GENERATION_TOOL:
            return False
        if not hasattr(s, "_component") or not hasattr(s, "_get_real_fn"):
            return False
    return True


class JacobiLane:
    """A Jacobi algorithm's step plan, bound to the lane library.

    Built by :meth:`for_algorithm` (None when the lane does not apply). The arrays it hands
    to C are the algorithm's own ``outputs`` and ``inputs`` and copies of the value
    references and links; re-bind it when the algorithm lays out its buffers again.
    """

    def __init__(self, lib, algorithm, start: float, step: float, n: int, grid) -> None:
        units = algorithm._units
        self._lib = lib
        self._algorithm = algorithm
        self._keep = []   # every array C points into, alive as long as the plan

        def arr(values, dtype):
            a = np.ascontiguousarray(np.asarray(values, dtype=dtype))
            self._keep.append(a)
            return a

        def ptr(a, ctype):
            return a.ctypes.data_as(POINTER(ctype))

        out_offset = [u.out_slice.start if u.out_buf is not None else 0 for u in units]
        out_count = [len(u.out_buf) if u.out_buf is not None else 0 for u in units]
        read = [1 if u.read_buf is not None else 0 for u in units]
        in_offset = [u.in_slice.start if u.in_buf is not None else 0 for u in units]
        in_count = [len(u.in_buf) if u.in_buf is not None else 0 for u in units]
        # vrs laid out like outputs[] / inputs[] (each unit's slice at its offset)
        flat_out = np.zeros(len(algorithm.outputs), dtype=np.uint32)
        flat_in = np.zeros(len(algorithm.inputs), dtype=np.uint32)
        for u in units:
            if u.out_buf is not None:
                flat_out[u.out_slice] = u.out_buf.vrs
            if u.in_buf is not None:
                flat_in[u.in_slice] = u.in_buf.vrs
        n_units = len(units)
        natives = [_native_of(u.slave) for u in units]
        components = (c_void_p * n_units)(*[s._component.value for s in natives])
        gets = (c_void_p * n_units)(*[_address(s._get_real_fn) for s in natives])
        sets = (c_void_p * n_units)(*[_address(s._set_real_fn) for s in natives])
        steps = (c_void_p * n_units)(*[_address(s._do_step_fn) for s in natives])
        self._keep += [components, gets, sets, steps]
        flat_out, flat_in = arr(flat_out, np.uint32), arr(flat_in, np.uint32)
        plan = _LanePlan()
        plan.n_units = n_units
        plan.components = ctypes.cast(components, _VPP)
        plan.get_real = ctypes.cast(gets, _VPP)
        plan.set_real = ctypes.cast(sets, _VPP)
        plan.do_step = ctypes.cast(steps, _VPP)
        plan.rate = ptr(arr([u.rate for u in units], np.int64), c_int64)
        plan.read = ptr(arr(read, np.int64), c_int64)
        plan.out_offset = ptr(arr(out_offset, np.int64), c_int64)
        plan.out_count = ptr(arr(out_count, np.int64), c_int64)
        plan.out_vrs = ptr(flat_out, c_uint)
        plan.in_offset = ptr(arr(in_offset, np.int64), c_int64)
        plan.in_count = ptr(arr(in_count, np.int64), c_int64)
        plan.in_vrs = ptr(flat_in, c_uint)
        self._keep += [algorithm.outputs, algorithm.inputs]
        plan.outputs = ptr(algorithm.outputs, c_double)
        plan.n_outputs = len(algorithm.outputs)
        plan.inputs = ptr(algorithm.inputs, c_double)
        plan.n_inputs = len(algorithm.inputs)
        plan.src_index = ptr(arr(algorithm._src_index, np.int64), c_int64)
        plan.gain = ptr(arr(algorithm._gain, np.float64), c_double)
        plan.offset = ptr(arr(algorithm._offset, np.float64), c_double)
        plan.identity = int(algorithm._identity)
        plan.nanoseconds = int(not grid.uniform)
        plan.start = float(start)
        plan.step = float(step)
        if not grid.uniform:
            plan.start_ns = int(grid._start_ns)
            plan.step_ns = int(grid._step_ns)
        plan.n = int(n)
        empty = (POINTER(ctypes.c_ubyte) * n_units)()
        self._keep.append(empty)
        plan.sample_flags = empty
        plan.inj_unit = -1
        for i, u in enumerate(units):
            injection = _injection_of(u.slave)
            if injection is not None:
                self._bind_injection(plan, i, u, injection, arr)
        self._plan = plan
        self._plan_ref = ctypes.byref(plan)
        self._run = lib.lane_run

    def _bind_injection(self, plan, i: int, unit, injection, arr) -> None:
        vrs = unit.in_buf.vrs if unit.in_buf is not None else np.zeros(0, dtype=np.uint32)
        pos = []
        for vr in injection.watched_vrs:
            hit = np.nonzero(vrs == vr)[0]
            if not hit.size:
                raise SimulationError("a watched plant input is not set by a connection")
            pos.append(unit.in_slice.start + int(hit[0]))
        for a, dtype in ((injection.values, np.float64), (injection.count, np.int64),
                         (injection.kept, np.float64)):
            if a.dtype != dtype or not a.flags.c_contiguous or not a.flags.writeable:
                raise ValueError("an injection's arrays must be C-contiguous and writeable")
        self._keep += [injection.values, injection.count, injection.kept]
        plan.inj_unit = i
        inj_vrs = arr(injection.value_references or [0], np.uint32)
        plan.inj_n = len(injection.value_references)
        plan.inj_vrs = inj_vrs.ctypes.data_as(POINTER(ctypes.c_uint32))
        plan.inj_values = injection.values.ctypes.data_as(POINTER(c_double))
        plan.inj_begin = int(injection.begin)
        plan.inj_end = int(injection.end)
        plan.inj_count = injection.count.ctypes.data_as(POINTER(c_int64))
        keep_pos = arr(pos or [0], np.int64)
        plan.keep_count = len(pos)
        plan.keep_pos = keep_pos.ctypes.data_as(POINTER(c_int64))
        plan.kept = injection.kept.ctypes.data_as(POINTER(c_double))

    @classmethod
    def for_algorithm(cls, algorithm, start: float, step: float, n: int,
                      grid) -> "JacobiLane | None":
        """The lane for this run of ``algorithm``, or None where it does not apply."""
        if not lane_enabled() or not _all_native(algorithm.slaves):
            return None
        lib = lane_library()
        if lib is None:
            return None
        return cls(lib, algorithm, start, step, n, grid)

    def run(self, k_begin: int, k_end: int, first_pre_done: bool, last_pre_only: bool,
            time) -> None:
        """Run steps ``k_begin .. k_end - 1`` (see jacobi_lane.c's ``lane_run``).

        ``time(k)`` gives ``t_k`` for messages. Raises what the Python loop would raise at
        the same call: :class:`~cam_cosim.errors.FmuCallError` through the slave's own
        chokepoint, or :class:`~cam_cosim.errors.NonFiniteOutputError`.
        """
        status = self._run(self._plan_ref, k_begin, k_end, int(first_pre_done),
                           int(last_pre_only))
        alg = self._algorithm
        if status == LANE_OK:
            t = time(k_end)
            for s in alg.slaves:
                s.time = t
            return
        p = self._plan
        t = time(p.fail_k)
        if status == LANE_NON_FINITE:
            if p.fail_unit >= 0:
                alg._check_unit(alg._units[p.fail_unit], t)
            alg._check_all(t)
            raise AssertionError("the lane saw a non-finite output that Python did not")
        slave = alg.slaves[p.fail_unit]
        slave.time = t
        slave._fail(FUNCTION_NAMES[p.fail_function], int(p.fail_status))

    def record_into(self, rows, row_flags: bytes, sample_flags: Sequence[bytes | None],
                    lazy: Sequence[bool]) -> None:
        """Sample and write the rows of the steps the lane runs, in the recorder's place.

        Parameters
        ----------
        rows : cam_cosim.engine.observer.LaneRows
            What :meth:`cam_cosim.engine.observer.Recorder.direct_rows` gives.
        row_flags : bytes
            Indexed by ``k``: a row at ``t_k``.
        sample_flags : sequence
            Per instance, None or the steps at which it is sampled.
        lazy : sequence of bool
            Per instance: its outputs are read only for the recorder (when sampled).
        """
        flat = rows.flat
        if flat.dtype != np.float64 or flat.ndim != 2 or not flat.flags.c_contiguous:
            raise ValueError("rows must be a C-contiguous 2-D float64 array")
        pos = np.ascontiguousarray(np.asarray(rows.positions, dtype=np.int64))
        cols = np.ascontiguousarray(np.asarray(rows.out_columns, dtype=np.int64))
        flags = np.frombuffer(bytes(row_flags), dtype=np.uint8).copy()
        self._keep += [flat, pos, cols, flags]
        p = self._plan
        n_units = p.n_units
        p.rows = flat.ctypes.data_as(POINTER(c_double))
        p.row_stride = flat.shape[1]
        p.row_pos = pos.ctypes.data_as(POINTER(c_int64))
        p.n_row_pos = len(pos)
        p.out_col = cols.ctypes.data_as(POINTER(c_int64))
        p.row_flags = flags.ctypes.data_as(POINTER(ctypes.c_ubyte))
        p.row = int(rows.row)
        if rows.stage is not None:
            self._keep.append(rows.stage)
            p.stage = rows.stage.ctypes.data_as(POINTER(c_double))
        table = (POINTER(ctypes.c_ubyte) * n_units)()
        for i, f in enumerate(sample_flags):
            if f is not None and 1 in f:
                a = np.frombuffer(bytes(f), dtype=np.uint8).copy()
                self._keep.append(a)
                table[i] = a.ctypes.data_as(POINTER(ctypes.c_ubyte))
        counts, offsets, columns, vrs = [], [], [], []
        for other in rows.others:
            if other is None:
                counts.append(0)
                offsets.append(len(vrs))
                columns.append(0)
            else:
                counts.append(len(other[0]))
                offsets.append(len(vrs))
                columns.append(int(other[1]))
                vrs.extend(int(v) for v in other[0])
        arrays = [np.array(counts, dtype=np.int64), np.array(offsets, dtype=np.int64),
                  np.array(columns, dtype=np.int64), np.array(vrs or [0], dtype=np.uint32),
                  np.array([int(bool(x)) for x in lazy], dtype=np.int64)]
        self._keep += arrays + [table]
        p.sample_flags = table
        p.other_count = arrays[0].ctypes.data_as(POINTER(c_int64))
        p.other_offset = arrays[1].ctypes.data_as(POINTER(c_int64))
        p.other_col = arrays[2].ctypes.data_as(POINTER(c_int64))
        p.other_vrs = arrays[3].ctypes.data_as(POINTER(c_uint))
        p.lazy = arrays[4].ctypes.data_as(POINTER(c_int64))
        p.record = 1

    @property
    def row(self) -> int:
        """The next row index the lane writes (with :meth:`record_into`)."""
        return int(self._plan.row)

    def set_row(self, row: int) -> None:
        """The row index the next row written by the lane gets."""
        self._plan.row = int(row)

    def control_points(self, row_flags: Sequence, sample_any: np.ndarray | None,
                       n: int) -> np.ndarray:
        """Sorted step indices in ``0..n-1`` where the observer must be called."""
        flags = np.frombuffer(bytes(row_flags[:n]), dtype=np.uint8).astype(bool)
        if sample_any is not None:
            flags = flags | sample_any[:n]
        return np.flatnonzero(flags)
