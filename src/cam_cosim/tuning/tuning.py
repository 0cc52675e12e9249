"""Tune FMU parameters with the optimizers of :mod:`cam_cosim.tuning.optimize`.

:func:`tune` runs ``runs`` independent runs of each named optimizer (ISSA, SSA, ABC) on the
same budget and seeds, over the parameters of a scenario's ``[tune]`` table. Each candidate
is evaluated by :class:`cam_cosim.tuning.objective.TuningObjective` -- the same master as
``cam-cosim run`` -- on the evaluators of :mod:`cam_cosim.engine.evaluators` (local processes or a
Dask cluster), and every evaluation is kept by :mod:`cam_cosim.tuning.tuning_store`.

Determinism. All random numbers are drawn by the optimizer in the calling process;
evaluators only evaluate. The result is the same whatever the number of workers, with or
without Dask, and with or without cutoffs: a candidate is stopped early only when it can no
longer change anything the optimizer decides (see :mod:`cam_cosim.tuning.optimize` and
:mod:`cam_cosim.tuning.objective`), and ``cutoffs=False`` (``--no-cutoff``) runs every candidate to
the end.

Resume. :func:`tune` continues from whatever its output folder holds: finished runs are read
back, each other run restarts from its last checkpoint, and the evaluations of the
interrupted iteration are taken from the log rather than recomputed, so the final result
equals that of an uninterrupted run with the same seed.

Files in the output folder (besides those of :mod:`cam_cosim.tuning.tuning_store`):
``summary.json``, ``report.md`` (like the paper's Table 2), ``convergence.png`` (like its Fig.
4), ``tuned_<alg>.toml`` (the best parameters, usable as a scenario's ``parameters_file``) and
``report.html`` (all of it on one self-contained page, :mod:`cam_cosim.output.report`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import textwrap
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ..engine.evaluators import Evaluator, make_evaluator
from ..errors import Interrupted, Problem, StateFileError, UsageError
from ..output.plots import new_figure, save_figure
from ..output.progress import progress_bar
from ..output.report import RESOLVED_FILE, tune_report
from ..output.results import run_stamp
from ..output.results_folder import ResultsFolder
from ..safe_io import command_inputs, make_folder, write_file
from ..margins.measure import check_margins_spec
from ..scenario.paper import convergence_caption
from ..scenario.resolve import ResolvedSystem, Scenario
from ..scenario.schema import OPTIMIZERS
from ..scenario.system import System, TuneSpec
from ..scenario.toml_writer import dump_scenario, write_parameter_file
from ..scenario.variables import typed_value
from ..state_files import Checkpoint, RunResult, read_state
from ..version import __version__
from .objective import Condition, Evaluation, TuningObjective
from .optimize import OptimizerError, minimize, normal_cloud
from .statistics import compare_runs
from .sweeps import sweep_points
from .margin_condition import margin_condition_of, usable_below
from .tuning_store import (EvaluationLog, SETTINGS_FILE, check_resume_settings,
                           check_tuning_folder, claim_out_dir, fingerprint, read_settings,
                           write_settings)

__all__ = ["RunOutcome", "TuneReport", "tune", "tuning_spec", "cloud_model_figure"]


@dataclass
class RunOutcome:
    """One optimizer run: best vector and value, history, evaluation counts.

    ``n_penalised`` counts evaluations that failed and got the penalty; ``n_stopped`` those
    stopped at their cutoff; ``wall_time`` (s) is summed over the sessions of an
    interrupted and resumed run; ``simulated_fraction`` is the mean fraction of the horizon
    the run's evaluations simulated.
    """

    algorithm: str
    run: int
    seed: int
    x: list[float]
    fun: float
    history: list[dict]
    n_evaluations: int
    n_penalised: int = 0
    wall_time: float = 0.0
    n_stopped: int = 0
    simulated_fraction: float = 1.0


@dataclass
class TuneReport:
    """All runs of a tuning (possibly several algorithms) and where their files are."""

    out_dir: Path
    spec: TuneSpec
    runs: dict[str, list[RunOutcome]] = field(default_factory=dict)

    def best(self, algorithm: str) -> RunOutcome:
        """The run with the lowest objective for an algorithm."""
        return min(self.runs[algorithm], key=lambda r: r.fun)


def tuning_spec(scenario: Scenario, population: int | None = None,
                iterations: int | None = None, runs: int | None = None,
                seed: int | None = None) -> TuneSpec:
    """The scenario's ``[tune]`` settings with the given ones replacing them."""
    spec = scenario.tuning.system.tune
    changes = {k: int(v) for k, v in (("population", population), ("iterations", iterations),
                                      ("runs", runs), ("seed", seed)) if v is not None}
    return replace(spec, **changes)


def tuning_conditions(resolved: ResolvedSystem, spec: TuneSpec,
                      variants: Mapping[str, ResolvedSystem] | None = None
                      ) -> list[Condition]:
    """What a candidate is scored on: the nominal system, every ``[sweep]`` point, or each
    listed variant.

    Parameters
    ----------
    resolved : ResolvedSystem
        The tuned system.
    spec : TuneSpec
    variants : Mapping[str, ResolvedSystem], optional
        The listed variants resolved for tuning (``Scenario.tuning_variants``), needed when
        ``spec.conditions`` lists variants.

    Returns
    -------
    list of Condition
        One ``("nominal", {})`` unless ``spec.conditions`` is ``"sweep"`` (per point its
        label and the values it sets, typed as the FMU's variables; a parameter an explicit
        point leaves out keeps the scenario's value) or a list of variants (per variant its
        name, no values, its system).
    """
    if isinstance(spec.conditions, tuple):
        missing = [n for n in spec.conditions if n not in (variants or {})]
        if missing:
            raise UsageError.single("tune.conditions", f"variant(s) {', '.join(missing)} "
                                    "were not resolved for tuning")
        return [Condition(name, {}, variants[name]) for name in spec.conditions]
    sweep = resolved.system.sweep
    if spec.conditions != "sweep" or sweep is None:
        return [Condition("nominal", {})]
    names, labels, values = sweep_points(sweep)
    return [Condition(label, {n: typed_value(resolved.index.variable(n), v)
                              for n, v in zip(names, row) if not math.isnan(v)})
            for label, row in zip(labels, values)]


def _conditions_text(spec: TuneSpec, conditions: Sequence[Condition] = ()) -> str:
    if isinstance(spec.conditions, tuple):
        return "the variants " + ", ".join(spec.conditions)
    return (f"{len(conditions)} [sweep] points" if conditions else "every [sweep] point")


#: The largest budget accepted: a population, iterations and runs beyond these cannot be
#: held (the optimizer keeps population x parameters floats per iteration) or finished.
MAX_POPULATION = 100_000
MAX_ITERATIONS = 1_000_000
MAX_RUNS = 10_000
MAX_SEED = 2 ** 63 - 1


def _check_arguments(algorithms, population, iterations, runs, seed, workers) -> list[str]:
    problems = []
    for name, value, minimum, maximum in (
            ("--population", population, 2, MAX_POPULATION),
            ("--iterations", iterations, 1, MAX_ITERATIONS), ("--runs", runs, 1, MAX_RUNS),
            ("--seed", seed, 0, MAX_SEED), ("--workers", workers, 1, None)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < minimum):
            problems.append(Problem("command line", name, f"expected an integer >= {minimum}, "
                                                          f"got {value!r}"))
        elif value is not None and maximum is not None and value > maximum:
            problems.append(Problem("command line", name, f"{value} is more than can be run "
                                                          f"or held; at most {maximum} fits"))
    bad = [a for a in algorithms if a not in OPTIMIZERS]
    if bad or not algorithms:
        problems.append(Problem("command line", "--compare",
                                f"unknown algorithm(s) {bad or algorithms}; expected a "
                                f"comma-separated list of {', '.join(OPTIMIZERS)}"))
    if problems:
        raise UsageError(problems)
    return list(algorithms)


def tune(scenario: Scenario, out_dir: str | Path, algorithms: Sequence[str] | None = None, *,
         population: int | None = None, iterations: int | None = None,
         runs: int | None = None, seed: int | None = None, workers: int | None = None,
         scheduler=None, cutoffs: bool = True, progress: bool = True,
         echo: Callable[[str], None] = print) -> TuneReport:
    """Tune the ``[tune]`` parameters of a scenario; resume what ``out_dir`` holds.

    Parameters
    ----------
    scenario : Scenario
        Loaded with ``tuning=True`` (:func:`cam_cosim.scenario.load.load_scenario`).
    out_dir : path-like
        Output (and resume) folder. Created only once every input is accepted.
    algorithms : sequence of str, optional
        Any of ``"issa"``, ``"ssa"``, ``"abc"``; default the ``[tune] algorithm``.
    population, iterations, runs, seed : int, optional
        Replace the ``[tune]`` values. Resuming a folder with other values is refused.
    workers : int, optional
        Local worker processes (default one per core); ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Evaluate on a Dask cluster instead.
    cutoffs : bool
        Stop candidates that can no longer win (same result, less time). False runs every
        candidate to the end.
    progress : bool
        A progress bar on a terminal, a line per iteration elsewhere
        (:mod:`cam_cosim.output.progress`).
    echo : callable
        Receives the report text and warnings (default :func:`print`).

    Returns
    -------
    TuneReport

    Raises
    ------
    UsageError
        For bad arguments, settings that contradict the folder's tuning, a scheduler that
        cannot be reached, or an output folder that cannot be written (nothing is written).
    TuningSetupError
        If the FMUs cannot be loaded or instantiated.
    """
    resolved = scenario.tuning
    if resolved is None:
        raise UsageError.single("scenario", "the scenario was not loaded for tuning "
                                            "(load_scenario(..., tuning=True))")
    spec = resolved.system.tune
    algorithms = [str(a).lower() for a in (algorithms or [spec.algorithm])]
    _check_arguments(algorithms, population, iterations, runs, seed, workers)
    spec = tuning_spec(scenario, population, iterations, runs, seed)
    out_dir = Path(out_dir)
    folder = ResultsFolder(out_dir, "tune", inputs=command_inputs(scenario.system))
    folder.check()   # before anything is read from it or built
    if out_dir.is_dir():
        check_tuning_folder(out_dir)   # every state file, before anything is written
    settings = {"scenario": str(scenario.system.source), "algorithms": algorithms,
                "population": spec.population, "iterations": spec.iterations,
                "runs": spec.runs, "seed": spec.seed,
                "overrides": command_line_overrides(resolved.system)}
    if (out_dir / SETTINGS_FILE).exists():
        # What each run computes must not change; more runs or algorithms may be added.
        saved = read_settings(out_dir)
        check_resume_settings(saved, {k: settings[k] for k in ("population", "iterations",
                                                              "seed")}, key=str(out_dir))
        settings["algorithms"] = list(dict.fromkeys(saved.get("algorithms", []) + algorithms))
        settings["runs"] = max(spec.runs, int(saved.get("runs", 0)))
    for w in resolved.warnings:
        echo(f"warning: {w}")

    conditions = tuning_conditions(resolved, spec, scenario.tuning_variants)
    if len(conditions) > 1:
        echo(f"robust tuning: each candidate scored on {_conditions_text(spec, conditions)}, "
             f"aggregated as {spec.aggregate}")
    margin = margin_condition_of(resolved, spec)
    if margin is not None:
        problems = check_margins_spec(resolved, margin.spec, str(scenario.system.source))
        if problems:
            raise UsageError(problems)
        echo(f"margin condition: each candidate's loops measured at "
             f"{_margin_points_text(margin.spec)}, Ms <= {spec.ms_max:g} "
             + ("(a hard constraint)" if spec.margin_weight is None
                else f"(a soft penalty, weight {spec.margin_weight:g})"))
    objective = TuningObjective(resolved, spec, conditions, margin=margin)
    evaluator = make_evaluator(objective, workers, scheduler)   # connects: may refuse
    held = contextlib.ExitStack()
    try:
        held.enter_context(folder.held())   # one tuning at a time in a folder
        claim_out_dir(out_dir, fingerprint(resolved, spec, conditions))
        write_settings(out_dir, settings)
        # What was tuned, in the folder (the report reads nothing outside it).
        write_file(out_dir / RESOLVED_FILE, dump_scenario(scenario.system))
        try:
            report = _run_all(resolved, spec, out_dir, algorithms, evaluator, cutoffs,
                              progress)
        except Interrupted:
            # Every evaluation finished is in evaluations.csv, every iteration in its run's
            # checkpoint; the candidates running are not scored (never penalised).
            echo(f"tuning interrupted; cam-cosim tune --resume {out_dir} continues it")
            raise
    finally:
        evaluator.close()
        held.close()
    per_condition = _per_condition(resolved, spec, conditions, report) \
        if len(conditions) > 1 else {}
    measured = _best_margins(margin, report) if margin is not None else {}
    _write_outputs(report, resolved, echo, per_condition, described=scenario.system,
                   margins=measured)
    return report


def _margin_points_text(spec) -> str:
    points = ", ".join(p[0] for p in spec.points)
    joints = ", ".join(j.name for j in spec.joints)
    return f"{points} ({joints})"


def _best_margins(margin, report: TuneReport) -> dict[str, tuple[float, str]]:
    """Each algorithm's best candidate's worst ``Ms`` and where, measured here:
    ``{algorithm: (ms, where)}``."""
    out = {}
    try:
        for alg in report.runs:
            values = dict(zip(report.spec.names, report.best(alg).x))
            out[alg] = margin.worst_ms(values, separately=True)
    finally:
        margin.close()
    return out


def _per_condition(resolved: ResolvedSystem, spec: TuneSpec,
                   conditions: Sequence[Condition], report: TuneReport
                   ) -> dict[str, dict[str, tuple[float, str]]]:
    """Each algorithm's best candidate run on each condition alone, to the end (no cutoff),
    in this process: ``{algorithm: {label: (objective, status)}}``."""
    out: dict[str, dict[str, tuple[float, str]]] = {}
    objectives = [TuningObjective(resolved, spec, [c]) for c in conditions]
    try:
        for alg in report.runs:
            x = report.best(alg).x
            out[alg] = {}
            for c, objective in zip(conditions, objectives):
                ev = objective.evaluate(x)
                out[alg][c.label] = (ev.value, ev.status)
    finally:
        for objective in objectives:
            objective.close()
    return out


def _run_all(resolved: ResolvedSystem, spec: TuneSpec, out_dir: Path,
             algorithms: Sequence[str], evaluator: Evaluator, cutoffs: bool,
             progress: bool) -> TuneReport:
    budget = spec.population * (spec.iterations + 1)
    log = EvaluationLog(out_dir / "evaluations.csv", spec.names)
    report = TuneReport(out_dir=out_dir, spec=spec)
    bar = None
    try:
        if progress:
            bar = progress_bar(len(algorithms) * spec.runs * spec.iterations, "tune", "it")
        horizon = resolved.n_steps * resolved.system.simulation.step
        for algorithm in algorithms:
            report.runs[algorithm] = [
                _one_run(algorithm, run, spec, evaluator, log, out_dir, budget, bar, cutoffs,
                         horizon)
                for run in range(spec.runs)]
    finally:
        if bar is not None:
            bar.close()
        log.close()
    return report


def _one_run(algorithm, run, spec, evaluator_impl, log, out_dir, budget, bar, cutoffs,
             horizon) -> RunOutcome:
    run_dir = make_folder(make_folder(out_dir / algorithm) / f"run_{run:02d}")
    done_file, ckpt_file = run_dir / "result.json", run_dir / "checkpoint.json"
    if os.path.lexists(done_file):
        outcome = RunOutcome(**read_state(done_file, RunResult).model_dump())
        if bar is not None:
            bar.update(spec.iterations)
        return outcome
    seed = spec.seed + run
    saved = read_state(ckpt_file, Checkpoint).model_dump() \
        if os.path.lexists(ckpt_file) else None
    state = None if saved is None else saved["optimizer"]
    # The run's counters continue from the checkpoint, so that a resumed run reports what an
    # uninterrupted one would.
    counters = {"iteration": 0 if state is None else len(state["history"]),
                "penalised": 0 if saved is None else int(saved["n_penalised"]),
                "simulated": 0.0 if saved is None else float(saved["simulated_s"]),
                "evaluated": 0 if saved is None else int(saved["n_evaluated"]),
                "evals": 0}
    wall_before = 0.0 if saved is None else float(saved["wall_time_s"])
    started = time.perf_counter()
    if bar is not None and counters["iteration"] > 1:
        bar.update(counters["iteration"] - 1)

    def evaluator(_objective, U, cut=None):
        X = spec.to_values(U)   # the optimizer's coordinates -> parameter values
        if cut is None or not cutoffs:   # --no-cutoff: every candidate runs to the end
            cut = np.full(len(X), math.inf)
        cut = np.asarray(cut, dtype=float)
        results: list[Evaluation | None] = [log.get(algorithm, run, x, c)
                                            for x, c in zip(X, cut)]
        todo = [i for i, r in enumerate(results) if r is None]
        if todo:
            for i, ev in zip(todo, evaluator_impl.imap(X[todo], cut[todo])):
                results[i] = ev
                log.append(algorithm, run, counters["iteration"], X[i], ev)
            log.sync()
        counters["penalised"] += sum(r.penalised for r in results)
        counters["simulated"] += sum(r.simulated for r in results)
        counters["evaluated"] += len(results)
        counters["evals"] += len(X)
        values = np.array([r.value for r in results], dtype=float)
        return values, np.array([r.stopped for r in results], dtype=bool)

    def callback(opt_state):
        write_file(ckpt_file, json.dumps({
            "optimizer": opt_state, "n_penalised": counters["penalised"],
            "simulated_s": counters["simulated"], "n_evaluated": counters["evaluated"],
            "wall_time_s": wall_before + time.perf_counter() - started}))
        counters["iteration"] += 1
        hist = opt_state.get("history") or []
        if bar is not None and len(hist) > 1:
            elapsed = max(time.perf_counter() - started, 1e-9)
            best = hist[-1].get("best")
            best_text = "none finite" if best is None else f"{best:.4g}"
            bar.set_postfix_str(f"{algorithm} run {run}: best {best_text}, "
                                f"{counters['evals'] / elapsed:.1f} eval/s")
            bar.update(1)

    # The evaluator above does the evaluating; minimize's objective is not called.
    # abc_cycles: ABC for T full cycles, uncapped (the paper's Table 1), not on the budget.
    optimizer = "abc" if algorithm == "abc_cycles" else algorithm
    try:
        result = minimize(None, spec.search_bounds(), population=spec.population,
                          iterations=spec.iterations, seed=seed, evaluator=evaluator,
                          algorithm=optimizer,
                          max_evaluations=None if algorithm == "abc_cycles" else budget,
                          callback=callback, state=state, cutoffs=True)
    except OptimizerError as exc:
        if state is None:
            raise
        # The optimizer checks its own state's layout when it resumes from it.
        raise StateFileError([Problem(str(ckpt_file), "optimizer", str(exc))]) from None
    outcome = RunOutcome(
        algorithm=algorithm, run=run, seed=seed,
        x=[float(v) for v in spec.to_values(result.x)],
        fun=float(result.fun),
        history=[{"iteration": h.iteration, "n_evaluations": h.n_evaluations,
                  "best": h.best, "mean": h.mean, "n_stopped": h.n_stopped,
                  "food_source": [float(v) for v in spec.to_values(h.best_x)]}
                 for h in result.history],
        n_evaluations=result.n_evaluations, n_penalised=counters["penalised"],
        wall_time=wall_before + time.perf_counter() - started, n_stopped=result.n_stopped,
        simulated_fraction=(counters["simulated"] / max(counters["evaluated"], 1)
                            / horizon if horizon > 0 else 1.0))
    write_file(done_file, json.dumps(outcome.__dict__, default=float))
    return outcome


def command_line_overrides(system) -> dict:
    """The ``--set`` values a system was loaded with, as given:
    ``{"[VARIANT:]instance.parameter" or "simulation.KEY": value}``.

    Parameters
    ----------
    system : System
        A system read with overrides (:func:`cam_cosim.scenario.load.load_scenario`).

    Returns
    -------
    dict
        In the order given; empty when nothing was overridden.
    """
    return dict(system.overrides)


def tuning_provenance(system, spec: TuneSpec, algorithm: str, runs: Sequence[RunOutcome],
                      best: RunOutcome, margin: tuple[float, str] | None = None) -> dict:
    """What produced a tuned parameters file: the ``[tuning-provenance]`` table it carries.

    Parameters
    ----------
    system : System
        The tuned system (the base of the conditions of a robust tuning).
    spec : TuneSpec
        The ``[tune]`` settings as run (budget, objective, weights, conditions).
    algorithm : str
        The optimizer.
    runs : sequence of RunOutcome
        Every run of that optimizer; ``best`` is the one whose values the file holds.
    best : RunOutcome
    margin : (float, str), optional
        With a margin condition (``[tune] ms_max``): the best candidate's worst ``Ms`` and
        where it is, as measured after the tuning.

    Returns
    -------
    dict
        ``method`` (``"tuned"``), ``scenario``, ``step_s`` (the control step of the tuned
        instances, s: the base step times their ``rate``), ``algorithm``, ``seed`` and ``run``
        of the best run, ``runs`` and ``seeds`` of all, ``population``, ``iterations``,
        ``evaluations`` (of the best run), ``objective`` and its weights, ``window_s``,
        ``conditions``, ``aggregate``, ``value`` (the best objective), the ``cam_cosim`` version
        and the ``overrides`` (``--set``) the system was loaded with, if any; with a margin
        condition ``ms_max``, ``margin_weight`` (``"constraint"`` for a hard one), the
        ``[margins]`` points, and the best candidate's ``ms`` and ``ms_where``.
    """
    tuned = sorted({n.split(".", 1)[0] for n in spec.names})
    steps = {inst: system.simulation.step * system.instances[inst].rate for inst in tuned}
    step = steps[tuned[0]] if len(set(steps.values())) == 1 else steps
    doc = {"method": "tuned", "scenario": system.name, "step_s": step, "algorithm": algorithm,
           "seed": best.seed, "run": best.run, "runs": len(runs),
           "seeds": [r.seed for r in runs], "population": spec.population,
           "iterations": spec.iterations, "evaluations": best.n_evaluations,
           "objective": spec.objective, "effort_weight": spec.effort_weight,
           "saturation_weight": spec.saturation_weight,
           "conditions": (list(spec.conditions) if not isinstance(spec.conditions, str)
                          else spec.conditions),
           "aggregate": spec.aggregate, "value": best.fun, "cam_cosim": __version__}
    overrides = command_line_overrides(system)
    if overrides:
        doc["overrides"] = overrides
    if spec.saturation_level is not None:
        doc["saturation_level"] = spec.saturation_level
    if spec.window is not None:
        doc["window_s"] = list(spec.window)
    if spec.ms_max is not None:
        doc["ms_max"] = spec.ms_max
        doc["margin_weight"] = ("constraint" if spec.margin_weight is None
                                else spec.margin_weight)
        if system.margins is not None:
            doc["margin_points"] = [p[0] for p in system.margins.points]
        if margin is not None:
            ms, where = margin
            if math.isfinite(ms):
                doc["ms"] = ms
            doc["ms_where"] = where
    return doc


def _write_outputs(report: TuneReport, resolved: ResolvedSystem, echo,
                   per_condition: Mapping[str, Mapping[str, tuple[float, str]]] | None = None,
                   described: System | None = None,
                   margins: Mapping[str, tuple[float, str]] | None = None) -> None:
    """``summary.json``, ``report.md``, the convergence figure and ``report.html``;
    ``described`` is the system the folder's resolved scenario holds (its report's)."""
    spec, out, system = report.spec, report.out_dir, resolved.system
    summary = {"scenario": system.name, "objective": spec.objective, "window": spec.window,
               "population": spec.population, "iterations": spec.iterations,
               "runs": spec.runs, "seed": spec.seed, "parameters": list(spec.names),
               "conditions": spec.conditions, "aggregate": spec.aggregate,
               "algorithms": {}}
    robust = (f" Robust: each candidate scored on {_conditions_text(spec)}, aggregated as "
              f"{spec.aggregate}." if spec.conditions != "nominal" else "")
    stamp = run_stamp()
    summary.update(stamp)
    window = (f"over {spec.window[0]:g}-{spec.window[1]:g} s" if spec.window is not None
              else "over the whole run")
    lines = [f"# Tuning report: {system.name}", "",
             f"Finished {stamp['finished_utc'][:16].replace('T', ' ')} UTC with cam-cosim "
             f"{stamp['cam_cosim_version']}.", "",
             f"Objective: {spec.objective.upper()} {window};{robust} "
             f"N = {spec.population}, T = {spec.iterations}, {spec.runs} runs, "
             f"seeds {spec.seed}..{spec.seed + spec.runs - 1}.", "",
             "## Algorithms", "",
             f"Per run: the mean over the {spec.runs} runs.", "",
             "| algorithm | best | median of runs | worst of runs | evaluations per run | "
             "penalised per run | stopped at cutoff per run | simulated fraction |",
             "|---|---|---|---|---|---|---|---|"]
    warnings: list[str] = []
    for alg, runs in report.runs.items():
        funs = np.array([r.fun for r in runs])
        best = report.best(alg)
        summary["algorithms"][alg] = {
            "best": best.fun, "best_run": best.run, "median": float(np.median(funs)),
            "worst": float(funs.max()), "x": dict(zip(spec.names, best.x)),
            "runs": [{"run": r.run, "seed": r.seed, "fun": r.fun,
                      "n_evaluations": r.n_evaluations, "n_penalised": r.n_penalised,
                      "n_stopped": r.n_stopped, "simulated_fraction": r.simulated_fraction,
                      "wall_time_s": r.wall_time} for r in runs]}
        if margins and alg in margins:
            ms, where = margins[alg]
            summary["algorithms"][alg]["margin"] = {
                "ms": ms if math.isfinite(ms) else None, "where": where}
        fraction = float(np.mean([r.simulated_fraction for r in runs]))
        per_run = [f"{np.mean([getattr(r, k) for r in runs]):.4g}"
                   for k in ("n_evaluations", "n_penalised", "n_stopped")]
        lines.append(f"| {alg} | {best.fun:.6g} | {np.median(funs):.6g} | {funs.max():.6g} | "
                     + " | ".join(per_run) + f" | {fraction:.3f} |")
        if not best.fun < usable_below(spec):
            warnings.append(f"**Warning:** every {alg} candidate was penalised; "
                            f"tuned_{alg}.toml holds no usable result (see evaluations.csv).")
        tuned_instances = {n.split(".", 1)[0] for n in spec.names}
        fixed = {inst: {k: v for k, v in system.instances[inst].parameters.items()
                        if f"{inst}.{k}" not in spec.names}
                 for inst in tuned_instances}
        write_parameter_file(out / f"tuned_{alg}.toml", spec.names, best.x, fixed=fixed,
                             comment=f"{alg} best of {len(runs)} runs on {system.name}: "
                                     f"{spec.objective} = {best.fun:.6g}",
                             provenance=tuning_provenance(system, spec, alg, runs, best,
                                                          (margins or {}).get(alg)))
    if spec.ms_max is not None:
        summary["ms_max"] = spec.ms_max
        summary["margin_weight"] = spec.margin_weight
        how = ("a hard constraint" if spec.margin_weight is None
               else f"a soft penalty of weight {spec.margin_weight:g}")
        lines += ["", f"Margin condition: Ms <= {spec.ms_max:g} at every [margins] point, "
                      f"{how}; the best candidates measured after the tuning:", ""]
        for alg, (ms, where) in (margins or {}).items():
            lines.append(f"- {alg}: Ms = {ms:.4g} ({where})" if math.isfinite(ms)
                         else f"- {alg}: {where}")
    if warnings:
        lines += [""] + warnings
    lines += ["", "Penalised: failed runs (error, NaN); stopped at cutoff: runs ended once "
                  "they could no longer win (their values are lower bounds; not failures). "
                  "The iteration means in summary.json are over exact values only.",
              "", "## Best parameters", "", "The best run's (like the paper's Table 2):",
              "",
              "| parameter | " + " | ".join(report.runs) + " |",
              "|---|" + "---|" * len(report.runs)]
    for i, name in enumerate(spec.names):
        cells = [f"{report.best(a).x[i]:.5g}" for a in report.runs]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    comparisons = compare_runs({alg: [r.fun for r in runs] for alg, runs in report.runs.items()})
    if comparisons:
        lines += ["", "## Algorithms compared", "",
                  f"All runs compared (final {spec.objective} of each run; two-sided "
                      f"rank-sum test, p adjusted by Holm over the {len(comparisons)} "
                      f"comparisons; A12 = the probability that a run of the first ends "
                      f"lower than one of the second, 0.5 for no difference):", "",
                  "| comparison | median | median | p | p (Holm) | A12 |",
                  "|---|---|---|---|---|---|"]
        for c in comparisons:
            lines.append(f"| {c.a} vs {c.b} | {c.median_a:.6g} | {c.median_b:.6g} | "
                         f"{c.p:.3g} | {c.p_holm:.3g} | {c.a12:.2f} |")
        summary["comparisons"] = [c.as_dict() for c in comparisons]
    if per_condition:
        # The robust score's parts: the best candidate on each condition alone.
        labels = list(next(iter(per_condition.values())))
        lines += ["", "## Conditions", "",
                  f"Best candidate on each condition alone ({spec.objective}; the score "
                      f"is their {spec.aggregate}):", "",
                  "| condition | " + " | ".join(per_condition) + " |",
                  "|---|" + "---|" * len(per_condition)]
        for label in labels:
            cells = [f"{v:.6g}" + ("" if status == "ok" else f" ({status[:60]})")
                     for v, status in (per_condition[a][label] for a in per_condition)]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        for alg, values in per_condition.items():
            summary["algorithms"][alg]["per_condition"] = {
                label: {"value": v, "status": status} for label, (v, status) in values.items()}
    write_file(out / "summary.json", json.dumps(summary, indent=2))
    write_file(out / "report.md", "\n".join(lines) + "\n")
    paper = system.paper
    _plot_convergence(report, out / "convergence.png",
                      title=convergence_caption(paper, list(report.runs)))
    tune_report(out, described)
    echo("\n".join(lines))
    echo(f"tuning results in {out} (open report.html)")


def _plot_convergence(report: TuneReport, path: Path, title: str | None = None) -> None:
    """Best objective against evaluations (like the paper's Fig. 4), one colour per algorithm.

    The x axis counts evaluations, not iterations: with the same budget an ABC cycle spends
    about twice the evaluations of a salp-swarm iteration, so only evaluations compare fairly.
    Each algorithm shows its best run as a line and the range over its runs as a band.
    """
    def curve(run):
        e = np.array([h["n_evaluations"] for h in run.history], dtype=float)
        b = np.array([np.inf if h["best"] is None else h["best"] for h in run.history])
        return e, b

    fig, ax = new_figure(7.0, 3.9)
    for alg, runs in report.runs.items():
        # Runs of ABC record at different evaluation counts (scouts vary): put every run on
        # one grid, each value being the best found up to that evaluation.
        grid = np.unique(np.concatenate([curve(r)[0] for r in runs]))
        stack = []
        for r in runs:
            e, b = curve(r)
            idx = np.searchsorted(e, grid, side="right") - 1
            stack.append(np.where(idx >= 0, b[np.clip(idx, 0, None)], np.inf))
        stack = np.vstack(stack)
        e, b = curve(report.best(alg))
        line, = ax.step(e, b, where="post", lw=1.8, label=f"{alg} (best run)")
        ax.fill_between(grid, stack.min(axis=0), stack.max(axis=0), step="post",
                        color=line.get_color(), alpha=0.18,
                        label=f"{alg} (range of {len(runs)} runs)")
    ax.set_yscale("log")
    ax.set_xlabel("objective evaluations")
    ax.set_ylabel(f"best objective ({report.spec.objective})")
    ax.grid(True, which="both", alpha=0.3)
    if title:
        ax.set_title(textwrap.fill(title, 80), fontsize=10)   # a long caption on two lines
    fig.legend(loc="outside lower center", ncols=2 if len(report.runs) > 1 else 1,
               fontsize=8.5, frameon=False)
    save_figure(fig, path)


def cloud_model_figure(ex: float = 0.5, entropies=(0.1, 0.3), hyper=(0.03, 0.1),
                       drops: int = 500, seed: int = 0) -> Figure:
    """The paper's Fig. 2: clouds of the one-dimensional normal cloud generator.

    One panel per (entropy ``En``, hyper-entropy ``He``) pair, ``drops`` drops each, the
    certainty degree of each drop against its value (:func:`cam_cosim.tuning.optimize.normal_cloud`,
    the generator ISSA's leaders use). The defaults are the paper's: ``Ex = 0.5``, ``En``
    0.1 and 0.3, ``He`` 0.03 and 0.1, 500 drops.

    Returns
    -------
    matplotlib.figure.Figure
    """
    rng = np.random.default_rng(seed)
    fig = Figure(figsize=(8.0, 6.0))
    axes = fig.subplots(len(entropies), len(hyper), sharex=True, sharey=True)
    for i, en in enumerate(entropies):
        for j, he in enumerate(hyper):
            ax = np.atleast_2d(axes)[i, j]
            x, mu = normal_cloud(rng, np.full(drops, ex), en, he, membership=True)
            ax.scatter(x, mu, s=4, alpha=0.6)
            ax.set_title(f"Ex = {ex:g}, En = {en:g}, He = {he:g}", fontsize=9)
            ax.grid(True, alpha=0.3)
    for ax in np.atleast_2d(axes)[-1]:
        ax.set_xlabel("drop x")
    for ax in np.atleast_2d(axes)[:, 0]:
        ax.set_ylabel("certainty degree")
    fig.suptitle(f"Fig. 2: clouds of the normal cloud generator ({drops} drops each)")
    fig.tight_layout()
    return fig
