"""Interrupts (Ctrl-C, SIGTERM): never a model failure, always honoured at a safe point.

A pythonfmu FMU runs its model's Python code in our interpreter, so a ``KeyboardInterrupt``
raised by Python's default SIGINT handler can land inside ``do_step``; pythonfmu then
returns ``fmi2Fatal`` and the interrupt would read as a model failure. Here:

* :func:`deferred` wraps every stretch of FMU calls (instantiation, a run, freeing): while
  it is active, SIGINT and SIGTERM only record that they arrived; the master loop calls
  :func:`check` at communication points (every few thousand steps at most) and the block
  checks once more when it ends, raising :class:`~cam_cosim.errors.Interrupted` there.
  The handlers are installed for the block when the caller has not installed them (an API
  user in a notebook gets the same behaviour as the command line).
* :func:`handling` installs the handlers for a whole command: outside a deferred block a
  signal raises :class:`~cam_cosim.errors.Interrupted` at once. :func:`command` is the
  command line's: a signal at any moment of it, imports included, is one line and 130/143.
* A second signal while the first is still pending raises at once even inside an FMU call
  (a model stuck in a loop can still be stopped); the FMU then reports ``fmi2Fatal``, and
  :func:`pending` tells the slave's chokepoint that this fatal status is the interrupt, not
  a failure.
* :func:`ignore_in_worker` is a worker process's start-up: workers leave interrupts to
  their parent, which stops them (a terminal sends Ctrl-C to the whole process group).

Signals reach only the main thread; in other threads :func:`deferred` does nothing.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Callable, Iterator

from .errors import Interrupted

__all__ = ["command", "deferred", "handling", "check", "pending", "received",
           "ignore_in_worker", "workers_start_deaf", "exit_code", "Interrupted"]

_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None))
                 if s is not None)


class _State:
    depth = 0            # nesting of deferred() blocks in the main thread
    pending: int | None = None   # a signal received inside a deferred block, not yet raised
    received: int | None = None  # the last signal received while our handler was installed
    installed = 0        # nesting of installations of our handler
    worker = False       # a worker process: signals are its parent's business
    closing = False      # the command has been interrupted and is saying so: record only
    closing_code = 130   # and the exit code it gave


_state = _State()


def _handler(signum, frame) -> None:
    _state.received = signum
    if _state.closing:
        return
    if _state.depth > 0 and _state.pending is None:
        _state.pending = signum
        return
    # Outside FMU calls, or a second signal: stop now. A pending signal stays pending, so
    # that a fatal status this causes inside an FMU reads as the interrupt.
    if _state.depth == 0:
        _state.pending = None
    raise Interrupted(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def _installed() -> Iterator[None]:
    if _state.worker or not _in_main_thread():
        yield
        return
    previous = {}
    if _state.installed == 0:
        _state.closing = False     # a new command (or API call) listens again
        for s in _SIGNALS:
            try:
                previous[s] = signal.signal(s, _handler)
            except (ValueError, OSError):  # pragma: no cover - no signals here
                pass
    _state.installed += 1
    try:
        yield
    finally:
        _state.installed -= 1
        for s, h in previous.items():
            signal.signal(s, h)


@contextmanager
def handling() -> Iterator[None]:
    """Install the SIGINT/SIGTERM handlers for the duration of a command.

    A signal then raises :class:`~cam_cosim.errors.Interrupted` (a ``KeyboardInterrupt``)
    at once outside FMU calls and at the next safe point inside them.
    """
    _state.received = None
    _state.closing = False
    with _installed():
        yield


def command(body: Callable[[], int], say: Callable[[str], None] | None = None) -> int:
    """Run a command line's ``body`` with the handlers installed and return its exit code;
    an interrupt at any moment of it is ``128 + signal`` and the one line ``interrupted``.

    "Any moment" includes the imports a command does when it starts (a signal there
    aborts the import: nothing of a half-imported module is kept), the handlers being
    installed and taken down, and the line being printed: once one interrupt has been
    caught, later ones are only recorded, so that no second one escapes as a traceback.

    Parameters
    ----------
    body : callable
        ``body() -> int``: the command.
    say : callable, optional
        Where the line goes (default: standard error).

    Returns
    -------
    int
        ``body()``'s code, or 130 (SIGINT) or 143 (SIGTERM).
    """
    try:   # first: a signal before the handlers are in is Python's KeyboardInterrupt
        _state.closing = False
        with handling():
            try:
                return body()
            except KeyboardInterrupt as exc:
                return _interrupted(exc, say)
    except KeyboardInterrupt as exc:   # before the handlers were in, or as they came out
        return _interrupted(exc, say)


def _interrupted(exc: BaseException, say: Callable[[str], None] | None) -> int:
    """The command's end after an interrupt: said once, its code kept for a later one."""
    if not _state.closing:
        _state.closing = True      # first, so that a signal from now on is only recorded
        _state.closing_code = exit_code(exc)
        (say or _to_stderr)("interrupted")
    return _state.closing_code


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@contextmanager
def deferred() -> Iterator[None]:
    """A stretch of FMU calls: signals are recorded and raised at :func:`check` or at the
    end of the block, as :class:`~cam_cosim.errors.Interrupted`."""
    if not _in_main_thread():
        yield
        return
    with _installed():
        _state.depth += 1
        try:
            yield
        finally:
            _state.depth -= 1
            check()


def check() -> None:
    """Raise :class:`~cam_cosim.errors.Interrupted` if a signal is pending (a safe point)."""
    signum = _state.pending
    if signum is not None:
        _state.pending = None
        raise Interrupted(signum)


def pending() -> int | None:
    """The signal received and not yet raised, if any (for the slave's chokepoint)."""
    return _state.pending


def received() -> int | None:
    """The last signal our handler received during this command, if any."""
    return _state.received


def exit_code(exc: BaseException) -> int:
    """The command line's exit code for an interrupt: 128 + the signal (130 for Ctrl-C)."""
    return 128 + int(getattr(exc, "signum", None) or signal.SIGINT)


def ignore_in_worker() -> None:
    """A worker process ignores SIGINT: its parent decides and stops it. SIGTERM keeps its
    default (the parent terminates workers with it)."""
    _state.worker = True
    if hasattr(signal, "SIGINT"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if hasattr(signal, "pthread_sigmask"):   # started deaf: see workers_start_deaf
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextmanager
def workers_start_deaf() -> Iterator[None]:
    """Start worker processes inside this block, so that a Ctrl-C cannot reach them while
    they boot.

    A Ctrl-C goes to the whole process group. A worker that is still starting up (importing
    and unpickling, before its initializer calls :func:`ignore_in_worker`) would die of it
    with a traceback. Inside this block SIGINT is blocked in the calling thread, and a process
    started from it inherits the blocked mask across ``exec``. The signal then waits in the
    worker until its initializer ignores it and unblocks it. The parent loses nothing: its
    other threads take the signal, or it is delivered when the block ends.
    """
    if not (hasattr(signal, "pthread_sigmask") and hasattr(signal, "SIGINT")):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
