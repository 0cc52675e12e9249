"""Running the variants of a scenario: one after the other, or on worker processes.

:func:`run_variants` runs each variant once on its own FMU instances and returns the
outcomes in the scenario's order. With more than one worker the variants run at once on
local worker processes (:class:`~cam_cosim.evaluators.ProcessPoolEvaluator`: started clean
with ``spawn``, dying with their parent); a variant's run is a pure function of its system,
so the results -- every recorded row, every metric -- are those of a serial run, whatever
the number of workers. Only the wall times differ.

Progress: on a terminal, a bar over the variants and, when they run here one at a time, a
bar over the simulated time of the one running; elsewhere a line per finished variant
(:mod:`cam_cosim.progress`).
"""

from __future__ import annotations

import os
import pickle
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Mapping

import numpy as np

from .errors import CamCosimError, Interrupted, SimulationError
from .execution import Execution, RunResult
from .evaluators import ProcessPoolEvaluator
from .progress import is_terminal, progress_bar
from .resolve import ResolvedSystem
from .results import VariantOutcome, run_outcome

__all__ = ["run_variants", "VariantTask", "TimeProgress", "default_workers"]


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
    """A row monitor (:class:`~cam_cosim.observer.RowMonitor`) that moves a bar along the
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
        with Execution(self.variants[name]) as execution:
            result = execution.run()
        return name, _picklable(result)

    def close(self) -> None:
        pass


def run_variants(variants: Mapping[str, ResolvedSystem], labels: Mapping[str, str], *,
                 workers: int | None = None, progress: bool = True,
                 echo: Callable[[str], None] = print,
                 into: list[VariantOutcome] | None = None) -> list[VariantOutcome]:
    """Run every variant once and return the outcomes, in the order of ``variants``.

    An interrupt (:class:`~cam_cosim.errors.Interrupted`) is raised on; what had finished
    is then in ``into``, with the variant running here (one at a time) marked interrupted
    and its rows kept.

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
                    with Execution(resolved) as execution:
                        rows = resolved.n_steps // max(resolved.record_every, 1) + 1
                        monitor = TimeProgress(inner, rows) if terminal else None
                        result = execution.run(monitor=monitor)
                except Interrupted as exc:
                    if exc.result is not None:   # the variant running: kept, marked
                        into.append(run_outcome(name, labels.get(name, name), exc.result,
                                                resolved.system.metrics, interrupted=True))
                    raise
                finally:
                    inner.close()
                finished(name, result)
        else:
            evaluator = ProcessPoolEvaluator(VariantTask(variants), n)
            try:
                X = np.arange(len(names), dtype=float).reshape(-1, 1)
                for name, result in evaluator.imap(X, [float("inf")] * len(names)):
                    finished(name, result)
            except BrokenProcessPool as exc:
                raise CamCosimError(f"a worker process died while running the variants "
                                    f"({exc}); --workers 1 runs them in this process") \
                    from None
            finally:
                evaluator.close()
    finally:
        bar.close()
    return [outcomes[name] for name in names]
