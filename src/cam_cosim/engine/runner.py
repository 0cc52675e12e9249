"""Running the variants of a scenario: one after the other, or on worker processes.

:func:`run_variants` runs each variant once on its own FMU instances and returns the
outcomes in the scenario's order. With more than one worker the variants run at once on
local worker processes (:class:`~cam_cosim.engine.evaluators.ProcessPoolEvaluator`: started clean
with ``spawn``, dying with their parent); a variant's run is a pure function of its system,
so the results -- every recorded row, every metric -- are those of a serial run, whatever
the number of workers. Only the wall times differ (and the order of the progress lines).

What finishes is kept: a worker that dies (killed, out of memory) costs the variants it
and the pool were running, which are marked failed (:data:`WORKER_DIED`), and an interrupt
marks the variants running ``interrupted``; either way the results folder is written with
every finished variant.

Progress: on a terminal, a bar over the variants and, when they run here one at a time, a
bar over the simulated time of the one running; elsewhere a line per finished variant
(:mod:`cam_cosim.output.progress`).
"""

from __future__ import annotations

import os
import pickle
from concurrent.futures import FIRST_COMPLETED, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Mapping

import numpy as np

from .. import interrupts
from ..errors import Interrupted, SimulationError
from ..output.progress import is_terminal, progress_bar
from ..output.results import VariantOutcome, run_outcome
from ..scenario.resolve import ResolvedSystem
from .evaluators import ProcessPoolEvaluator
from .execution import Execution, RunResult
from .observer import empty_result

__all__ = ["run_variants", "VariantTask", "TimeProgress", "default_workers", "WORKER_DIED"]


def default_workers(n_variants: int, workers: int | None = None,
                    native_only: bool = False) -> int:
    """``workers``, or one per core; never more than there are variants (>= 1).

    By default a scenario of native FMUs only runs here, one variant after the other: a
    C-twin variant runs in well under the seconds a worker process takes to start (the rigid
    Case B, measured on two cores under load 4-5: 12 s serial against 20 s on two workers,
    plots included), while a pythonfmu variant takes longer than that (151 s serial, 81 s
    on two workers; with the second core busy, load 2, the two were even: 43 s).
    """
    if workers is None:
        workers = 1 if native_only else (os.cpu_count() or 1)
    return max(1, min(int(workers), int(n_variants)))


def _native_only(variants: Mapping[str, ResolvedSystem]) -> bool:
    return all(inst.fmu.startswith("native:") for resolved in variants.values()
               for inst in resolved.system.instances.values())


class TimeProgress:
    """A row monitor (:class:`~cam_cosim.engine.observer.RowMonitor`) that moves a bar along the
    simulated time; it never stops the run.

    Parameters
    ----------
    bar
        A progress bar (``update(n)``) counting simulated seconds.
    n_rows : int
        Rows the run records (the bar moves about every 1 % of them).
    """

    def __init__(self, bar, n_rows: int):
        self.bar = bar
        self.first = 1
        self.every = max(1, n_rows // 100)
        self._shown = 0.0

    def check(self, rows: np.ndarray, n: int) -> bool:
        t = float(rows[n - 1, 0])
        if t > self._shown:
            self.bar.update(t - self._shown)
            self._shown = t
        return False


def _picklable(result: RunResult) -> RunResult:
    """The result, its error made plain when it cannot cross to another process."""
    if result.error is None:
        return result
    try:
        pickle.loads(pickle.dumps(result.error))   # some errors pickle but do not unpickle
        return result
    except Exception:
        error = SimulationError(str(result.error), time=getattr(result.error, "time", None))
        return RunResult(result.data, result.complete, error, result.wall_time,
                         result.stopped_at)


class VariantTask:
    """Run variant number ``x[0]`` of ``variants`` (a task of the evaluators: picklable,
    ``evaluate(x, cutoff)`` and ``close()``). Each call instantiates the variant's FMUs,
    runs it once and frees them, as a serial run does."""

    def __init__(self, variants: Mapping[str, ResolvedSystem]):
        self.names = list(variants)
        self.variants = dict(variants)

    def evaluate(self, x, cutoff: float = float("inf")) -> tuple[str, RunResult]:
        name = self.names[int(x[0])]
        return name, _picklable(run_once(self.variants[name]))

    def close(self) -> None:
        pass


def run_variants(variants: Mapping[str, ResolvedSystem], labels: Mapping[str, str], *,
                 workers: int | None = None, progress: bool = True,
                 echo: Callable[[str], None] = print,
                 into: list[VariantOutcome] | None = None) -> list[VariantOutcome]:
    """Run every variant once and return the outcomes, in the order of ``variants``.

    An interrupt (:class:`~cam_cosim.errors.Interrupted`) is raised on; what had finished
    is then in ``into``, with the variants running marked interrupted (here, one at a time,
    with the rows recorded; on workers without rows). A variant lost with its worker is a
    failed outcome (:data:`WORKER_DIED`), not an error.

    Parameters
    ----------
    variants : mapping
        Variant name -> resolved system.
    labels : mapping
        Variant name -> label.
    workers : int, optional
        Worker processes (default: one per core, at most one per variant, and this process
        alone for native FMUs only, :func:`default_workers`; 1: this process).
    progress : bool
        Progress bars on a terminal (lines elsewhere are written through ``echo``).
    echo : callable
        One line per finished variant.
    into : list, optional
        Receives each outcome as it comes (in the order of ``variants``).

    Returns
    -------
    list of VariantOutcome
    """
    names = list(variants)
    n = default_workers(len(names), workers, _native_only(variants))
    bar = progress_bar(len(names), "variants", "variant", enabled=progress, lines=False)
    terminal = progress and is_terminal()
    say = bar.write if terminal else echo
    outcomes: dict[str, VariantOutcome] = {}
    into = [] if into is None else into

    def finished(name: str, result: RunResult) -> None:
        resolved = variants[name]
        outcome = run_outcome(name, labels.get(name, name), result, resolved.system.metrics)
        outcomes[name] = outcome
        into.append(outcome)
        status = "ok" if outcome.complete else f"FAILED: {outcome.error}"
        say(f"[{name}] {len(result.data)} rows in {result.wall_time:.3f} s wall: {status}")
        bar.update(1)

    try:
        if n == 1:
            for name in names:
                resolved = variants[name]
                sim = resolved.system.simulation
                bar.set_postfix_str(name)
                inner = progress_bar(resolved.n_steps * sim.step, name, "s sim",
                                     enabled=terminal, lines=False, leave=False, position=1,
                                     bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                                                "{n:.3g}/{total:.3g} s simulated "
                                                "[{elapsed}<{remaining}]")
                try:
                    rows = resolved.n_steps // max(resolved.record_every, 1) + 1
                    result = run_once(resolved, TimeProgress(inner, rows) if terminal
                                      else None)
                except Interrupted as exc:
                    if exc.result is not None:   # the variant running: kept, marked
                        into.append(run_outcome(name, labels.get(name, name), exc.result,
                                                resolved.system.metrics, interrupted=True))
                    raise
                finally:
                    inner.close()
                finished(name, result)
        else:
            _on_workers(variants, labels, n, finished, into)
    finally:
        bar.close()
    return [outcomes[name] for name in names]


#: The error of a variant lost with its worker (killed, out of memory).
WORKER_DIED = ("lost: the worker process running it died (killed, or out of memory), and "
               "the pool with it; the variants that had finished are kept. --variant NAME "
               "runs this one again, --workers 1 runs the variants in this process")


def _on_workers(variants: Mapping[str, ResolvedSystem], labels: Mapping[str, str], n: int,
                finished: Callable[[str, RunResult], None],
                into: list[VariantOutcome]) -> None:
    """Run the variants on ``n`` worker processes, as many at a time as there are workers
    (so that a variant submitted is a variant running), keeping each as it finishes and
    handing the results on in the scenario's order.

    A worker that dies loses the variants running (and those not yet started): each is
    kept as failed (:data:`WORKER_DIED`), and the run goes on to write what finished. An
    interrupt marks the variants running ``interrupted`` (no rows: they ran elsewhere) and
    is raised on; those not started are left out, as in a serial run.
    """
    names = list(variants)
    evaluator = ProcessPoolEvaluator(VariantTask(variants), n)
    queue = list(range(len(names)))
    running: dict = {}
    # Results are handed on in the scenario's order, as in a serial run: one that finishes
    # before an earlier variant waits for it here.
    results: dict[int, RunResult] = {}
    handed = 0

    def hand_on() -> None:
        nonlocal handed
        while handed in results:
            finished(names[handed], results.pop(handed))
            handed += 1

    try:
        while queue or running:
            while queue and len(running) < n:
                i = queue.pop(0)
                running[evaluator.submit((float(i),))] = i
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                i = running.pop(future)
                try:
                    _, results[i] = future.result()
                except BrokenProcessPool:
                    signum = interrupts.received()
                    if signum is not None:   # a SIGTERM to the group took the workers
                        running[future] = i
                        raise Interrupted(signum) from None
                    # The pool is gone: a variant that finished before it is kept (its
                    # future holds its result), the others are lost with it.
                    lost = _lost(variants[names[i]], SimulationError(WORKER_DIED))
                    results[i] = lost
                    for other, j in running.items():
                        results[j] = (other.result()[1] if other.done()
                                      and other.exception() is None else
                                      _lost(variants[names[j]], SimulationError(WORKER_DIED)))
                    for j in queue:
                        results[j] = _lost(variants[names[j]], SimulationError(WORKER_DIED))
                    running.clear()
                    queue.clear()
                    break
            hand_on()
    except Interrupted:
        evaluator.abandon()
        # In the scenario's order: what finished is kept, what ran is marked interrupted
        # (no rows: it ran elsewhere), what had not started is left out.
        was_running = set(running.values())
        for i in range(handed, len(names)):
            if i in results:
                finished(names[i], results.pop(i))
            elif i in was_running:
                resolved = variants[names[i]]
                into.append(run_outcome(names[i], labels.get(names[i], names[i]),
                                        _lost(resolved, None), resolved.system.metrics,
                                        interrupted=True))
        raise
    except BaseException:
        evaluator.abandon()
        raise
    finally:
        evaluator.close()


def run_once(resolved: ResolvedSystem, monitor=None) -> RunResult:
    """One run of a variant on its own FMU instances, freed after it. An FMU that cannot
    be loaded (extracted, instantiated) gives a failed result, as a failure during the run
    does: the variants that ran are kept either way."""
    try:
        execution = Execution(resolved)
    except SimulationError as exc:
        return _lost(resolved, exc)
    with execution:
        return execution.run(monitor=monitor)


def _lost(resolved: ResolvedSystem, error: SimulationError | None) -> RunResult:
    """The result of a variant that ran on a worker and came back with nothing."""
    return RunResult(empty_result(resolved.recorded, resolved.names), False, error)
