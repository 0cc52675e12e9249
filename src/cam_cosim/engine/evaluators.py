"""Where tuning candidates (and sweep points) are evaluated: this process, local worker
processes or a Dask cluster.

An evaluator takes a batch of rows (a candidate's parameter values; a sweep's variant and point)
with one cutoff each, and yields the task's result per row -- an
:class:`~cam_cosim.tuning.objective.Evaluation` of a
:class:`~cam_cosim.tuning.objective.TuningObjective`, a
:class:`~cam_cosim.tuning.sweeps.PointResult` of a :class:`~cam_cosim.tuning.sweeps.SweepTask`
-- in row order, as soon as it and all earlier rows are done. A task is any picklable object
with ``evaluate(x, cutoff)`` and ``close()``. Evaluators draw no random numbers and change no
value: the result of a tuning is the same whatever evaluates it, and whatever the number of
workers.

* :class:`SerialEvaluator` evaluates in this process.
* :class:`ProcessPoolEvaluator` evaluates on local worker processes (``spawn``: they start
  clean, with no FMU library state inherited). Each worker instantiates the FMUs once and
  resets them between evaluations. Workers die with their parent: each one watches its
  parent process and exits as soon as it is gone (a killed tuner leaves no worker behind).
  Workers ignore Ctrl-C (a terminal sends it to the whole process group): the parent is
  interrupted, and terminates its workers at once rather than waiting for their runs.
* :class:`DaskEvaluator` evaluates on a Dask distributed cluster. The scheduler address is
  input: its form is checked (:func:`check_scheduler_address`) and the connection is tried
  with a short timeout before anything is written, so that a wrong address is one clear
  message, not a wait and a traceback.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import pickle
import re
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Iterator, Protocol, Sequence

import numpy as np

from .. import interrupts
from ..errors import CamCosimError, Interrupted, SimulationError, UsageError

__all__ = ["Task", "Evaluator", "SerialEvaluator", "ProcessPoolEvaluator", "DaskEvaluator",
           "make_evaluator", "check_scheduler_address", "CONNECT_TIMEOUT_S",
           "PARENT_CHECK_S"]

#: Seconds allowed to connect to a Dask scheduler.
CONNECT_TIMEOUT_S = 5.0
#: How often (s) a worker process checks that its parent still lives.
PARENT_CHECK_S = 0.5
#: Local worker processes at most (each holds its own FMU instances).
MAX_WORKERS = 256

_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


class Task(Protocol):
    """What an evaluator runs: a picklable object evaluating one row at a time
    (:class:`~cam_cosim.tuning.objective.TuningObjective`, a sweep's
    :class:`~cam_cosim.tuning.sweeps.SweepTask`, the runner's variants)."""

    def evaluate(self, x: Sequence[float], cutoff: float) -> Any:
        """The result of row ``x``; ``cutoff`` is the value past which it cannot matter."""

    def close(self) -> None:
        """Free this process's FMU instances."""


class Evaluator(Protocol):
    """Evaluates batches of candidates (see the module docstring)."""

    def imap(self, X: np.ndarray, cutoffs: Sequence[float]) -> Iterator[Any]:
        """Evaluate every row of ``X`` with its cutoff, yielding results in row order."""

    def close(self) -> None:
        """Release workers and FMU instances."""


class SerialEvaluator:
    """Evaluate in this process."""

    def __init__(self, objective: Task):
        self.objective = objective

    def imap(self, X: np.ndarray, cutoffs: Sequence[float]) -> Iterator[Any]:
        """Evaluate every row of ``X`` with its cutoff, in order."""
        return (self.objective.evaluate(x, c) for x, c in zip(X, cutoffs))

    def close(self) -> None:
        """Free this process's FMU instances."""
        self.objective.close()


# ---- local processes -------------------------------------------------------------------

_WORKER_OBJECTIVE: Task | None = None


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_CHECK_S)
        if os.getppid() != parent:
            # The parent is gone (killed): nobody will read our results. Exit at once,
            # without the interpreter's shutdown (which could wait on the dead parent).
            os._exit(3)


def _pool_init(objective: Task, parent: int) -> None:
    global _WORKER_OBJECTIVE
    interrupts.ignore_in_worker()
    _WORKER_OBJECTIVE = objective
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="cam-cosim-parent-watch").start()


def _pool_eval(args) -> Any:
    x, cutoff = args
    return _WORKER_OBJECTIVE.evaluate(x, cutoff)


class ProcessPoolEvaluator:
    """Evaluate on local worker processes, results in row order.

    Parameters
    ----------
    objective : Task
        Sent once to each worker at start-up.
    workers : int
        Number of processes (>= 2; use :class:`SerialEvaluator` for one).
    """

    def __init__(self, objective: Task, workers: int):
        self.objective = objective
        self.workers = int(workers)
        self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                         initializer=_pool_init,
                                         initargs=(objective, os.getpid()))

    def imap(self, X: np.ndarray, cutoffs: Sequence[float]) -> Iterator[Any]:
        """Evaluate every row of ``X`` with its cutoff, yielding in row order."""
        with interrupts.workers_start_deaf():   # submitting starts the workers
            results = self._pool.map(_pool_eval, [(tuple(map(float, x)), float(c))
                                                  for x, c in zip(X, cutoffs)])
        try:
            yield from results
        except BrokenProcessPool:
            signum = interrupts.received()
            if signum is not None:   # a SIGTERM to the process group took the workers too
                raise Interrupted(signum) from None
            raise SimulationError("a worker process died (killed, or out of memory); "
                                  "the evaluations finished so far are kept") from None
        except (Exception, KeyboardInterrupt):
            self._abandon = True
            raise

    def submit(self, x, cutoff: float = float("inf")):
        """Evaluate one row on a worker: a :class:`concurrent.futures.Future` of its result
        (``BrokenProcessPool`` from ``result()`` when a worker died)."""
        with interrupts.workers_start_deaf():   # submitting may start a worker
            return self._pool.submit(_pool_eval, (tuple(map(float, x)), float(cutoff)))

    def abandon(self) -> None:
        """What an error or an interrupt in the caller does: :meth:`close` then stops the
        workers at once, without waiting for their runs."""
        self._abandon = True

    _abandon = False

    def close(self) -> None:
        """Stop the worker processes (at once, without waiting for their runs, after an
        interrupt or an error)."""
        if self._pool is not None:
            if self._abandon or interrupts.received() is not None:
                # The pool's own shutdown would wait for the runs in progress.
                for process in list((getattr(self._pool, "_processes", None) or {}).values()):
                    try:
                        process.terminate()
                    except (OSError, AttributeError):
                        pass
                self._pool.shutdown(wait=True, cancel_futures=True)
            else:
                self._pool.shutdown(cancel_futures=True)
            self._pool = None
        self.objective.close()


# ---- Dask ------------------------------------------------------------------------------

# One objective per (tuning, worker thread): a Dask worker may run several tasks at once in
# threads, and one Execution must never be stepped by two threads.
_DASK_OBJECTIVES: dict[tuple[str, int], Task] = {}


def _dask_eval(key: str, objective_bytes: bytes, x, cutoff: float) -> Any:
    slot = (key, threading.get_ident())
    obj = _DASK_OBJECTIVES.get(slot)
    if obj is None:
        obj = _DASK_OBJECTIVES[slot] = pickle.loads(objective_bytes)
    return obj.evaluate(x, cutoff)


def _dask_forget(key: str) -> int:
    """Free a tuning's FMU instances on this worker; return how many objectives were freed."""
    mine = [slot for slot in list(_DASK_OBJECTIVES) if slot[0] == key]
    for slot in mine:
        obj = _DASK_OBJECTIVES.pop(slot, None)
        if obj is not None:
            try:
                obj.close()
            except CamCosimError:
                pass  # freeing is best effort: the worker process may live on regardless
    return len(mine)


def check_scheduler_address(address: str) -> str:
    """Check the form of a Dask scheduler address; return it.

    Accepted: ``SCHEME://HOST:PORT`` with a scheme of Dask's (``tcp``, ``tls``, ``ws``,
    ``wss``, ``ucx``), ``HOST:PORT`` (tcp), or ``inproc://...``.

    Raises
    ------
    UsageError
        For anything else (``http://...``, no port, a port over 65535).
    """
    text = str(address).strip()
    form = ("expected a Dask scheduler address 'tcp://HOST:PORT' (or tls://, ws://, wss://, "
            "ucx://, inproc://)")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme == "inproc" and rest:
        return text
    if scheme not in _SCHEMES:
        raise UsageError.single("--scheduler", f"{form}; the scheme {scheme!r} of "
                                               f"{text!r} is not one of them")
    match = _HOST_PORT.match(rest)
    if not match or not 0 < int(match.group(2)) < 65536:
        raise UsageError.single("--scheduler", f"{form}, got {text!r}")
    return text


class DaskEvaluator:
    """Evaluate on a Dask distributed cluster.

    Each Dask worker thread keeps one :class:`~cam_cosim.tuning.objective.TuningObjective` (and so
    one set of FMU instances) per tuning, keyed by a hash of the pickled objective;
    :meth:`close` frees them.

    Parameters
    ----------
    objective : Task
    address : str or distributed.Client
        Scheduler address (``tcp://host:8786``) or an existing client.
    timeout : float, optional
        Seconds allowed to connect (default :data:`CONNECT_TIMEOUT_S`).

    Raises
    ------
    UsageError
        If the address is malformed or no scheduler answers there within ``timeout``.
    """

    def __init__(self, objective: Task, address, timeout: float | None = None):
        # distributed is imported only here: it is slow to import, and only a tuning on a
        # cluster needs it.
        from distributed import Client

        self._own = not isinstance(address, Client)
        timeout = CONNECT_TIMEOUT_S if timeout is None else float(timeout)
        if self._own:
            text = check_scheduler_address(address)
            try:
                self.client = Client(text, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise UsageError.single("--scheduler", f"no Dask scheduler answered at "
                                        f"{text!r} within {timeout:g} s "
                                        f"({type(exc).__name__})") from None
        else:
            self.client = address
        self._blob = pickle.dumps(objective)
        self._key = hashlib.sha256(self._blob).hexdigest()[:16]
        [self._blob_future] = self.client.scatter([self._blob], broadcast=True)

    def imap(self, X: np.ndarray, cutoffs: Sequence[float]) -> Iterator[Any]:
        """Evaluate every row of ``X`` on the cluster, yielding results in row order."""
        futures = [self.client.submit(_dask_eval, self._key, self._blob_future,
                                      tuple(map(float, x)), float(c), pure=False)
                   for x, c in zip(X, cutoffs)]
        try:
            for fut in futures:
                yield fut.result()
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:  # interrupted: do not leave the cluster busy with a dead batch
                self.client.cancel(pending)

    def close(self) -> None:
        """Free the FMU instances on the workers; close the client if this evaluator opened it."""
        try:
            self.client.run(_dask_forget, self._key)
        except Exception:  # noqa: BLE001 -- a worker already gone has nothing left to free
            pass
        if self._own:
            self.client.close()


def make_evaluator(objective: Task, workers: int | None = None,
                   scheduler=None) -> Evaluator:
    """The evaluator for the settings: Dask with ``scheduler``, else ``workers`` processes
    (default one per core), serial for one.

    Raises
    ------
    UsageError
        For a bad scheduler address, or no scheduler there.
    """
    if scheduler is not None:
        return DaskEvaluator(objective, scheduler)
    cores = os.cpu_count() or 1
    if workers is not None and workers > MAX_WORKERS:
        raise UsageError.single("--workers", f"{workers} worker processes is more than "
                                             f"{MAX_WORKERS}; this machine has {cores} cores")
    if workers is not None and workers > cores:
        print(f"warning: --workers {workers} is more than this machine's {cores} cores; "
              "the runs will share them", file=sys.stderr)
    n = workers or cores
    return SerialEvaluator(objective) if n <= 1 else ProcessPoolEvaluator(objective, n)
