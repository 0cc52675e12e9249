"""One FMI 2.0 co-simulation instance: the only module that speaks FMI.

:class:`FmuSlave` wraps one :class:`fmpy.fmi2.FMU2Slave` (used to load the shared library)
and calls the FMI C functions itself; every function returning an ``fmi2Status`` goes through
the single chokepoint :meth:`FmuSlave._call` (``fmi2Instantiate``, which returns a pointer, is
checked where it is called), which turns a status worse than ``fmi2Warning`` into
:class:`~cam_cosim.errors.FmuCallError` carrying the instance name, the FMI function name, the
status, the simulation time (s) and the messages the FMU logged for this instance (a Python FMU
built with PythonFMU reports an exception raised inside ``do_step`` as ``fmi2Fatal`` plus a log
message holding the exception text, so that text ends up in the error).

The slave knows nothing of connections or scenarios: it exposes snake_case methods named after
the FMI functions and batched getters/setters working on :class:`RealBuffer` objects, whose value
references and values live in arrays allocated once, so the master's hot loop calls the raw
``fmi2GetReal``/``fmi2SetReal`` function pointers without converting or allocating anything.

FMU archives are read and extracted by :mod:`cam_cosim.fmi.fmu_files` (safely, once per file
content per process). Nothing from the archive is executed except the FMU's shared library,
which is what loading an FMU means.

After ``fmi2Fatal`` the standard allows no further call on an instance, and PythonFMU 0.7's
error path has already released the instance's Python objects (a later ``fmi2FreeInstance`` or
``fmi2Reset`` would release them twice and corrupt the interpreter's memory), so such an
instance is abandoned, never freed; :meth:`FmuSlave.reset` then instantiates a new one.

All times are in seconds.
"""

from __future__ import annotations

import atexit
import ctypes
import logging
import os
import threading
import weakref
from collections import deque
from ctypes import POINTER, byref, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from fmpy import calloc, free
from fmpy.fmi2 import FMU2Slave, printLogMessage

try:   # fmpy's native logger proxy: missing on some platforms (then messages arrive unformatted)
    from fmpy.logging import addLoggerProxy
except Exception:  # pragma: no cover - an odd platform
    addLoggerProxy = None

from .. import interrupts
from ..errors import FmuCallError, Interrupted, SimulationError
from .fmu_files import extract_fmu, fmu_digest, model_description

__all__ = [
    "FmuSlave",
    "FmuState",
    "RealBuffer",
]

_log = logging.getLogger("cam_cosim.fmu")

# Where an FMU's log messages go, by the instance name the FMU reports. Every message
# arrives through one logger (fmpy's logger proxy keeps a single pointer to the logger it
# was given last, whichever instance logs: see _route_log), so messages are routed by the
# name passed to the callback rather than by the callback they arrive through. Each slave instantiates under a
# process-unique name (``ctrl1#7``) so that two executions with the same instance names
# cannot take each other's messages.
_LOG_SINKS: dict[str, deque] = {}
_INSTANCE_SERIAL = iter(range(1, 1 << 62))
# The same messages by the componentEnvironment each slave passes (its serial), for an FMU
# that reports a name other than the one it was given (a container names its inner FMUs).
_ENV_SINKS: dict[int, deque] = {}

# Instances not freed yet. At interpreter exit they are freed while Python still works: an
# FMU that lives inside this interpreter (pythonfmu) must release its objects, and stop
# calling our logger, before the interpreter is torn down.
_LIVE: "weakref.WeakSet[FmuSlave]" = weakref.WeakSet()


@atexit.register
def _free_live_instances() -> None:
    for slave in list(_LIVE):
        try:
            slave.free()
        except Exception:  # noqa: BLE001 -- exiting anyway; nothing sensible to report
            pass

# FMI 2.0 status codes (fmi2Status).
_OK, _WARNING, _DISCARD, _ERROR, _FATAL, _PENDING = range(6)

_fmi2Component = c_void_p
_VR_P = POINTER(c_uint)
_REAL_P = POINTER(c_double)
_INT_P = POINTER(c_int)

_LoggerType = ctypes.CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
_AllocateType = ctypes.CFUNCTYPE(c_void_p, c_size_t, c_size_t)
_FreeType = ctypes.CFUNCTYPE(None, c_void_p)
_StepFinishedType = ctypes.CFUNCTYPE(None, c_void_p, c_int)


class _CallbackFunctions(ctypes.Structure):
    """``fmi2CallbackFunctions`` (FMI 2.0 standard, section 2.1.5)."""

    _fields_ = [
        ("logger", _LoggerType),
        ("allocateMemory", _AllocateType),
        ("freeMemory", _FreeType),
        ("stepFinished", _StepFinishedType),
        ("componentEnvironment", c_void_p),
    ]


_LEVELS = {_OK: logging.DEBUG, _WARNING: logging.WARNING, _DISCARD: logging.WARNING}


def _route_log(env, instance_name, status, category, message) -> None:
    """The FMI logger of every slave: a message goes to the slave it is about.

    fmpy's logger proxy (which formats the variadic message) keeps one logger for the whole
    process: the one registered last. So it is this function, for every slave, for the life
    of the process, and also what FMUs instantiated elsewhere with fmpy's default callbacks
    reach through the proxy: their messages are printed as fmpy prints them.
    """
    # Runs inside the FMU's C code: it must never raise.
    try:
        reported = (instance_name or b"").decode("utf-8", "replace")
        sink = _LOG_SINKS.get(reported)
        if sink is None:
            sink = _ENV_SINKS.get(env or 0)
        if sink is None:
            printLogMessage(env, instance_name or b"", status, category or b"", message or b"")
            return
        text = (message or b"").decode("utf-8", "replace")
        label = FmuCallError.STATUS_NAMES.get(status, str(status))
        sink.append(f"[{label}] {text}")
        _log.log(_LEVELS.get(status, logging.DEBUG), "%s: [%s] %s",
                 reported.split("#", 1)[0], label, text)
    except Exception:  # pragma: no cover - nothing sensible to do inside a callback
        pass


_ROUTER = _LoggerType(_route_log)


# Return type and argument types of every FMI 2.0 function this module calls. Declared here
# rather than borrowed from fmpy's private tables, so the hot path depends on nothing but the
# standard's C signatures.
_PROTOTYPES: dict[str, tuple[object, tuple[object, ...]]] = {
    "fmi2Instantiate": (c_void_p, (c_char_p, c_int, c_char_p, c_char_p,
                                   POINTER(_CallbackFunctions), c_int, c_int)),
    "fmi2FreeInstance": (None, (_fmi2Component,)),
    "fmi2SetupExperiment": (c_int, (_fmi2Component, c_int, c_double, c_double, c_int, c_double)),
    "fmi2EnterInitializationMode": (c_int, (_fmi2Component,)),
    "fmi2ExitInitializationMode": (c_int, (_fmi2Component,)),
    "fmi2Terminate": (c_int, (_fmi2Component,)),
    "fmi2Reset": (c_int, (_fmi2Component,)),
    "fmi2GetReal": (c_int, (_fmi2Component, _VR_P, c_size_t, _REAL_P)),
    "fmi2SetReal": (c_int, (_fmi2Component, _VR_P, c_size_t, _REAL_P)),
    "fmi2GetInteger": (c_int, (_fmi2Component, _VR_P, c_size_t, _INT_P)),
    "fmi2SetInteger": (c_int, (_fmi2Component, _VR_P, c_size_t, _INT_P)),
    "fmi2GetBoolean": (c_int, (_fmi2Component, _VR_P, c_size_t, _INT_P)),
    "fmi2SetBoolean": (c_int, (_fmi2Component, _VR_P, c_size_t, _INT_P)),
    "fmi2GetString": (c_int, (_fmi2Component, _VR_P, c_size_t, POINTER(c_char_p))),
    "fmi2SetString": (c_int, (_fmi2Component, _VR_P, c_size_t, POINTER(c_char_p))),
    "fmi2DoStep": (c_int, (_fmi2Component, c_double, c_double, c_int)),
    "fmi2GetFMUstate": (c_int, (_fmi2Component, POINTER(c_void_p))),
    "fmi2SetFMUstate": (c_int, (_fmi2Component, c_void_p)),
    "fmi2FreeFMUstate": (c_int, (_fmi2Component, POINTER(c_void_p))),
    "fmi2SerializedFMUstateSize": (c_int, (_fmi2Component, c_void_p, POINTER(c_size_t))),
    "fmi2SerializeFMUstate": (c_int, (_fmi2Component, c_void_p, POINTER(c_char), c_size_t)),
    "fmi2DeSerializeFMUstate": (c_int, (_fmi2Component, POINTER(c_char), c_size_t,
                                        POINTER(c_void_p))),
}

_STATE_FUNCTIONS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")
_SERIALIZE_FUNCTIONS = ("fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
                        "fmi2DeSerializeFMUstate")


# --------------------------------------------------------------------------------------------
# Buffers and states
# --------------------------------------------------------------------------------------------


class RealBuffer:
    """Value references and Real values for one batched ``fmi2GetReal``/``fmi2SetReal``.

    The arrays are allocated once; the ctypes pointers handed to the FMU point into them, so a
    get or set allocates nothing. ``values`` may be a view into a larger array (the master lays
    all instances' outputs out in one flat array this way).

    Parameters
    ----------
    value_references : sequence of int
        FMI value references, in the order of ``values``.
    values : numpy.ndarray, optional
        A contiguous float64 array (or view) of the same length to read into / write from.
        Allocated (zeros) when omitted.

    Attributes
    ----------
    vrs : numpy.ndarray of uint32
    values : numpy.ndarray of float64
    """

    __slots__ = ("vrs", "values", "vr_ptr", "value_ptr", "size")

    def __init__(self, value_references: Sequence[int], values: np.ndarray | None = None):
        self.vrs = np.ascontiguousarray(np.asarray(value_references, dtype=np.uint32))
        if values is None:
            values = np.zeros(len(self.vrs), dtype=np.float64)
        if (values.dtype != np.float64 or values.ndim != 1 or len(values) != len(self.vrs)
                or not values.flags.c_contiguous):
            raise ValueError("values must be a contiguous 1-D float64 array of the same length "
                             "as value_references")
        self.values = values
        self.vr_ptr = self.vrs.ctypes.data_as(_VR_P)
        self.value_ptr = values.ctypes.data_as(_REAL_P)
        self.size = c_size_t(len(self.vrs))

    def __len__(self) -> int:
        return len(self.vrs)


class FmuState:
    """An opaque FMU state (``fmi2FMUstate``) owned by one :class:`FmuSlave`.

    Release it with :meth:`FmuSlave.free_state` (or let :meth:`FmuSlave.free` do so).
    """

    __slots__ = ("pointer", "owner")

    def __init__(self, owner: "FmuSlave"):
        self.pointer = c_void_p()
        self.owner = owner


def _encode_strings(values: Iterable[str]) -> list[bytes]:
    return [str(v).encode("utf-8") for v in values]


# --------------------------------------------------------------------------------------------
# The slave
# --------------------------------------------------------------------------------------------


class FmuSlave:
    """One FMI 2.0 co-simulation instance of an FMU file.

    Construction extracts the FMU (cached) and loads its shared library; :meth:`instantiate`
    creates the instance. Call order follows the FMI 2.0 state machine::

        instantiate -> setup_experiment -> [set start values]
          -> enter_initialization_mode -> [set/get] -> exit_initialization_mode
          -> (set_real, do_step, get_real)* -> terminate -> (reset -> setup_experiment ...)
          -> free -> close

    Parameters
    ----------
    fmu_path : path-like
        The ``.fmu`` file.
    name : str
        Instance name (used as ``instanceName`` and in every error).
    logging_on : bool, optional
        Passed to ``fmi2Instantiate``. On by default because PythonFMU only forwards an
        exception's text to the logger when logging is on; messages are kept in a bounded
        queue, so a chatty FMU costs little.
    log_capacity : int, optional
        How many recent log messages to keep for error reports.

    Attributes
    ----------
    name : str
    path : Path
    model_description : fmpy.model_description.ModelDescription
    state : str
        One of ``"loaded"``, ``"instantiated"``, ``"initialization"``, ``"step"``,
        ``"terminated"``, ``"error"``, ``"fatal"``, ``"freed"``, ``"closed"``.
    time : float or None
        Last communication point (s) reached or set up, used in error messages.
    """

    def __init__(self, fmu_path: str | os.PathLike, name: str, *, logging_on: bool = True,
                 log_capacity: int = 50):
        self.name = name
        self.path = Path(fmu_path)
        self.model_description = md = model_description(self.path)
        self.logging_on = bool(logging_on)
        self.log_messages: deque[str] = deque(maxlen=log_capacity)
        self.time: float | None = None
        self.state = "loaded"
        self._component = c_void_p()
        self._states: list[FmuState] = []
        self._abandoned = 0  # instances left alone after fmi2Fatal (see free())

        copy = 0
        self._digest = fmu_digest(self.path)
        if md.coSimulation.canBeInstantiatedOnlyOncePerProcess:
            copy = _claim_copy(self._digest)
        self._copy = copy
        unzip = extract_fmu(self.path, copy=copy)
        try:
            self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=name)
        except Exception as e:  # fmpy raises bare Exception when the library is missing
            _release_copy(self._digest, copy)
            raise SimulationError(f"instance '{name}': cannot load the FMU's shared library "
                                  f"({e})", instance=name) from e
        self._resource_uri = Path(unzip, "resources").as_uri().encode("utf-8")

        dll = self._fmu.dll
        self._functions: dict[str, object] = {}
        for fname, (restype, argtypes) in _PROTOTYPES.items():
            try:
                self._functions[fname] = ctypes.CFUNCTYPE(restype, *argtypes)((fname, dll))
            except AttributeError:
                if fname not in _STATE_FUNCTIONS + _SERIALIZE_FUNCTIONS:
                    self._unload()
                    raise SimulationError(f"instance '{name}': the FMU's library lacks {fname}",
                                          instance=name) from None
        f = self._functions
        # Bound once: the hot loop reaches the C function pointers without a dict look-up.
        self._get_real_fn = f["fmi2GetReal"]
        self._set_real_fn = f["fmi2SetReal"]
        self._do_step_fn = f["fmi2DoStep"]
        self._callbacks = self._make_callbacks()

    # -- capabilities -----------------------------------------------------------------------

    @property
    def can_get_and_set_state(self) -> bool:
        """Whether the FMU declares ``canGetAndSetFMUstate`` and exports the functions."""
        return bool(self.model_description.coSimulation.canGetAndSetFMUstate) and all(
            n in self._functions for n in _STATE_FUNCTIONS)

    @property
    def can_serialize_state(self) -> bool:
        """Whether the FMU declares ``canSerializeFMUstate`` and exports the functions."""
        return (self.can_get_and_set_state
                and bool(self.model_description.coSimulation.canSerializeFMUstate)
                and all(n in self._functions for n in _SERIALIZE_FUNCTIONS))

    # -- the chokepoint ---------------------------------------------------------------------

    def _call(self, function: str, fn, *args) -> int:
        """Call an FMI function; raise :class:`FmuCallError` on a status worse than warning."""
        status = fn(*args)
        if status > _WARNING:
            self._fail(function, status)
        return status

    def _fail(self, function: str, status: int):
        signum = interrupts.pending()
        if signum is not None:
            # A second Ctrl-C raised inside a Python FMU comes back as a bad status: it is
            # the interrupt, not a model failure.
            self.state = "fatal" if status == _FATAL else "error"
            interrupts.check()
            raise Interrupted(signum)
        if status == _FATAL:
            self.state = "fatal"
        elif self.state != "fatal":
            # Discard from doStep leaves the slave in stepFailed; treated like error: the
            # master cannot go on, and fmi2Reset is the way back either way.
            self.state = "error"
        raise FmuCallError(self.name, function, status, self.time, list(self.log_messages))

    def _make_callbacks(self) -> _CallbackFunctions:
        self._env = next(_INSTANCE_SERIAL)
        _ENV_SINKS[self._env] = self.log_messages
        cb = _CallbackFunctions()
        cb.logger = _ROUTER
        cb.allocateMemory = _AllocateType(calloc)
        cb.freeMemory = _FreeType(free)
        cb.componentEnvironment = self._env
        try:
            # The FMI logger is variadic (printf-style); fmpy's native proxy formats the
            # message before our Python logger sees it. The proxy keeps one logger for the
            # whole process, ours from now on: a router that lives as long as the process.
            addLoggerProxy(byref(cb))
        except Exception as e:  # pragma: no cover - proxy library missing on odd platforms
            _log.debug("no logger proxy (%s): messages arrive unformatted", e)
        return cb

    # -- lifecycle --------------------------------------------------------------------------

    def instantiate(self, visible: bool = False) -> None:
        """Create the instance (``fmi2Instantiate``, co-simulation)."""
        if self.state not in ("loaded", "freed"):
            raise SimulationError(f"instance '{self.name}': instantiate in state {self.state}; "
                                  "free it first",
                                  instance=self.name)
        self._fmi_name = f"{self.name}#{next(_INSTANCE_SERIAL)}"
        _LOG_SINKS[self._fmi_name] = self.log_messages
        ptr = self._functions["fmi2Instantiate"](
            self._fmi_name.encode("utf-8"), 1, self.model_description.guid.encode("utf-8"),
            self._resource_uri, byref(self._callbacks), int(bool(visible)),
            int(self.logging_on))
        if not ptr:
            self.state = "freed"
            interrupts.check()
            raise FmuCallError(self.name, "fmi2Instantiate", _FATAL, None,
                               list(self.log_messages))
        self._component = c_void_p(ptr)
        self.state = "instantiated"
        self.time = None
        _LIVE.add(self)

    def setup_experiment(self, start: float, stop: float | None = None,
                         tolerance: float | None = None) -> None:
        """``fmi2SetupExperiment`` with start time (s), optional stop time (s) and tolerance."""
        self.time = float(start)
        self._call("fmi2SetupExperiment", self._functions["fmi2SetupExperiment"],
                   self._component, int(tolerance is not None), float(tolerance or 0.0),
                   float(start), int(stop is not None), float(stop if stop is not None else 0.0))

    def enter_initialization_mode(self) -> None:
        """``fmi2EnterInitializationMode``."""
        self._call("fmi2EnterInitializationMode", self._functions["fmi2EnterInitializationMode"],
                   self._component)
        self.state = "initialization"

    def exit_initialization_mode(self) -> None:
        """``fmi2ExitInitializationMode``: the slave is then ready to step."""
        self._call("fmi2ExitInitializationMode", self._functions["fmi2ExitInitializationMode"],
                   self._component)
        self.state = "step"

    def do_step(self, t: float, h: float) -> None:
        """``fmi2DoStep`` from communication point ``t`` (s) over ``h`` (s).

        ``noSetFMUStatePriorToCurrentPoint`` is true: the master never rolls back.
        """
        self.time = t  # a failing step is reported at its start time
        self._call("fmi2DoStep", self._do_step_fn, self._component, t, h, 1)
        self.time = t + h

    def terminate(self) -> None:
        """``fmi2Terminate``."""
        self._call("fmi2Terminate", self._functions["fmi2Terminate"], self._component)
        self.state = "terminated"

    def reset(self) -> None:
        """``fmi2Reset``: back to the instantiated state with the FMU's own start values.

        Every value set before (parameters included) is lost; the caller re-applies them.
        After ``fmi2Fatal`` the standard allows no further call on the instance, so the old
        instance is abandoned (see :meth:`free`) and a new one is instantiated instead.
        """
        if self.state == "fatal":
            self.free()
            self.instantiate()
            return
        self._free_states()
        self._call("fmi2Reset", self._functions["fmi2Reset"], self._component)
        self.state = "instantiated"
        self.time = None

    def free(self) -> None:
        """``fmi2FreeInstance`` (the library stays loaded, so :meth:`instantiate` may follow).

        An instance that returned ``fmi2Fatal`` is abandoned instead of freed: FMI 2.0 allows
        no further call on it, and PythonFMU 0.7 has by then already released the instance's
        Python objects, so ``fmi2FreeInstance`` would release them a second time and corrupt
        the interpreter's memory. The few bytes of the abandoned instance stay allocated, and
        its library stays loaded until the process ends.
        """
        if self.state in ("loaded", "freed", "closed"):
            return
        if self.state == "fatal":
            self._abandoned += 1
            for st in self._states:
                st.pointer = c_void_p()
            self._states.clear()
        else:
            self._free_states()
            self._functions["fmi2FreeInstance"](self._component)
        _LOG_SINKS.pop(getattr(self, "_fmi_name", None), None)
        _LIVE.discard(self)
        self._component = c_void_p()
        self.state = "freed"

    def close(self) -> None:
        """Free the instance if needed and unload the shared library. Idempotent."""
        if self.state == "closed":
            return
        self.free()
        self._unload()

    def _unload(self) -> None:
        try:
            if not self._abandoned:
                self._fmu.freeLibrary()
        finally:
            _release_copy(self._digest, self._copy)
            if not self._abandoned:   # an abandoned instance may still log
                _ENV_SINKS.pop(getattr(self, "_env", None), None)
            self.state = "closed"

    def __enter__(self) -> "FmuSlave":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"FmuSlave({self.name!r}, {str(self.path)!r}, state={self.state!r})"

    # -- Real values: the hot path ----------------------------------------------------------

    def get_real(self, buffer: RealBuffer) -> np.ndarray:
        """Batched ``fmi2GetReal`` into ``buffer.values``; returns ``buffer.values``."""
        self._call("fmi2GetReal", self._get_real_fn, self._component, buffer.vr_ptr, buffer.size,
                   buffer.value_ptr)
        return buffer.values

    def set_real(self, buffer: RealBuffer) -> None:
        """Batched ``fmi2SetReal`` from ``buffer.values``."""
        self._call("fmi2SetReal", self._set_real_fn, self._component, buffer.vr_ptr, buffer.size,
                   buffer.value_ptr)

    # -- other values: set-up and events, not the hot path ----------------------------------

    def get_real_values(self, vrs: Sequence[int]) -> np.ndarray:
        """Return Real values of the given value references (allocates; not for hot loops)."""
        buf = RealBuffer(vrs)
        if len(buf):
            self.get_real(buf)
        return buf.values

    def set_real_values(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        """Set Real values by value reference (allocates; not for hot loops)."""
        if len(vrs):
            self.set_real(RealBuffer(vrs, np.array(values, dtype=np.float64)))

    def _int_call(self, function: str, vrs: Sequence[int], values: Sequence[int] | None):
        n = len(vrs)
        vr = (c_uint * n)(*vrs)
        val = (c_int * n)(*values) if values is not None else (c_int * n)()
        if n:
            self._call(function, self._functions[function], self._component, vr, n, val)
        return list(val)

    def get_integer(self, vrs: Sequence[int]) -> list[int]:
        """``fmi2GetInteger`` (also for Enumeration variables)."""
        return self._int_call("fmi2GetInteger", vrs, None)

    def set_integer(self, vrs: Sequence[int], values: Sequence[int]) -> None:
        """``fmi2SetInteger`` (also for Enumeration variables)."""
        self._int_call("fmi2SetInteger", vrs, [int(v) for v in values])

    def get_boolean(self, vrs: Sequence[int]) -> list[bool]:
        """``fmi2GetBoolean``."""
        return [bool(v) for v in self._int_call("fmi2GetBoolean", vrs, None)]

    def set_boolean(self, vrs: Sequence[int], values: Sequence[bool]) -> None:
        """``fmi2SetBoolean``."""
        self._int_call("fmi2SetBoolean", vrs, [1 if v else 0 for v in values])

    def get_string(self, vrs: Sequence[int]) -> list[str]:
        """``fmi2GetString``."""
        n = len(vrs)
        val = (c_char_p * n)()
        if n:
            self._call("fmi2GetString", self._functions["fmi2GetString"], self._component,
                       (c_uint * n)(*vrs), n, val)
        return [(v or b"").decode("utf-8", "replace") for v in val]

    def set_string(self, vrs: Sequence[int], values: Sequence[str]) -> None:
        """``fmi2SetString``."""
        n = len(vrs)
        if n:
            self._call("fmi2SetString", self._functions["fmi2SetString"], self._component,
                       (c_uint * n)(*vrs), n, (c_char_p * n)(*_encode_strings(values)))

    # -- FMU state --------------------------------------------------------------------------

    def _require(self, ok: bool, what: str) -> None:
        if not ok:
            raise SimulationError(f"instance '{self.name}': the FMU does not support {what}",
                                  instance=self.name)

    def get_state(self) -> FmuState:
        """Capture the FMU state (``fmi2GetFMUstate``).

        Raises
        ------
        SimulationError
            If the FMU does not declare ``canGetAndSetFMUstate``.
        """
        self._require(self.can_get_and_set_state, "getting and setting its state")
        st = FmuState(self)
        self._call("fmi2GetFMUstate", self._functions["fmi2GetFMUstate"], self._component,
                   byref(st.pointer))
        self._states.append(st)
        return st

    def set_state(self, state: FmuState) -> None:
        """Restore a state captured by :meth:`get_state` (``fmi2SetFMUstate``)."""
        self._require(self.can_get_and_set_state, "getting and setting its state")
        if state.owner is not self or not state.pointer:
            raise ValueError("state does not belong to this instance or was freed")
        self._call("fmi2SetFMUstate", self._functions["fmi2SetFMUstate"], self._component,
                   state.pointer)

    def free_state(self, state: FmuState) -> None:
        """Release a state (``fmi2FreeFMUstate``)."""
        if state.pointer and state.owner is self:
            self._call("fmi2FreeFMUstate", self._functions["fmi2FreeFMUstate"], self._component,
                       byref(state.pointer))
            state.pointer = c_void_p()
        if state in self._states:
            self._states.remove(state)

    def _free_states(self) -> None:
        for st in list(self._states):
            try:
                self.free_state(st)
            except FmuCallError:
                st.pointer = c_void_p()
        self._states.clear()

    def serialize_state(self, state: FmuState) -> bytes:
        """Serialize a state to bytes (fmi2SerializedFMUstateSize, fmi2SerializeFMUstate)."""
        self._require(self.can_serialize_state, "serializing its state")
        size = c_size_t()
        self._call("fmi2SerializedFMUstateSize", self._functions["fmi2SerializedFMUstateSize"],
                   self._component, state.pointer, byref(size))
        buf = ctypes.create_string_buffer(size.value)
        self._call("fmi2SerializeFMUstate", self._functions["fmi2SerializeFMUstate"],
                   self._component, state.pointer, buf, size)
        return buf.raw

    def deserialize_state(self, data: bytes) -> FmuState:
        """Rebuild a state from :meth:`serialize_state` bytes (``fmi2DeSerializeFMUstate``)."""
        self._require(self.can_serialize_state, "serializing its state")
        st = FmuState(self)
        buf = ctypes.create_string_buffer(bytes(data), len(data))
        self._call("fmi2DeSerializeFMUstate", self._functions["fmi2DeSerializeFMUstate"],
                   self._component, buf, len(data), byref(st.pointer))
        self._states.append(st)
        return st


# Private copies for FMUs that may be instantiated only once per process.
_lock = threading.Lock()
_copies_in_use: dict[str, set[int]] = {}


def _claim_copy(digest: str) -> int:
    with _lock:
        used = _copies_in_use.setdefault(digest, set())
        i = 0
        while i in used:
            i += 1
        used.add(i)
        return i


def _release_copy(digest: str, copy: int) -> None:
    with _lock:
        _copies_in_use.get(digest, set()).discard(copy)
