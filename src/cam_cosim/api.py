"""The public Python API: load a scenario, run it, tune it, build the FMUs.

Everything the command line does is a call here (the CLI is a thin layer over these
functions), so a notebook or a script gets the same checks, the same results and the same
errors::

    import cam_cosim

    scenario = cam_cosim.load_scenario("scenarios/case_b.toml", overrides={"ctrl1.tau_max": 4.0})
    pid = cam_cosim.run(scenario, "pid")                 # one variant, nothing written
    print(pid.metrics["errors"]["joint1"]["rmse"])       # degrees, over [metrics] window
    pid.data["arm.q1"]                                   # the recorded structured array

    report = cam_cosim.run_scenario(scenario, "results/b")   # every variant, files written

    tuning = cam_cosim.load_scenario("scenarios/case_a.toml", run=False, tuning=True)
    cam_cosim.tune(tuning, "results/tune_a", ["issa"], runs=1, iterations=5)

    cam_cosim.build_fmus("fmus_out")
    cam_cosim.export_container(cam_cosim.load_scenario("scenarios/case_b.toml",
                               variants=["pid"], fmus="native").variant(), "case_b.fmu")

Errors are those of :mod:`cam_cosim.errors`: bad input raises an
:class:`~cam_cosim.errors.InputError` listing every problem; a simulation that fails does not
raise (its outcome is marked, with the rows recorded up to the fault).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

from fmpy.validation import validate_fmu

from .animation import animate
from .container import ContainerExport, export_container
from .errors import Interrupted
from .execution import Execution
from .fmu_build import build_all
from .resolve import Scenario
from .results import (RunReport, VariantOutcome, clear_previous_run, default_out_dir,
                      prepare_out_dir, run_outcome, write_results)
from .runner import run_variants
from .safe_io import folder_lock
from .scenario import load_scenario
from .ssp import export_ssp
from .sweeps import SweepReport, run_sweep as sweep
from .tuning import TuneReport, tune

__all__ = ["load_scenario", "run", "run_scenario", "tune", "sweep", "build_fmus", "animate",
           "export_ssp", "export_container",
           "Scenario", "ContainerExport", "SweepReport",
           "VariantOutcome", "RunReport", "TuneReport"]


def run(scenario: Scenario, variant: str | None = None, *,
        parameters: Mapping[str, object] | None = None,
        stop: float | None = None) -> VariantOutcome:
    """Run one variant of a loaded scenario and return its outcome (nothing is written).

    Parameters
    ----------
    scenario : Scenario
        From :func:`load_scenario`.
    variant : str, optional
        A ``[compare]`` variant name (``"base"`` for a scenario without variants); default
        the first.
    parameters : mapping, optional
        ``{"instance.variable": value}`` for this run only (checked like the scenario's).
    stop : float, optional
        Stop time (s) for this run.

    Returns
    -------
    VariantOutcome
        ``data`` (structured array, ``time`` first), ``metrics``, ``complete``, ``error``.

    Raises
    ------
    UsageError
        For an unknown variant.
    ScenarioError
        For bad ``parameters`` or ``stop``.
    """
    name = variant or next(iter(scenario.variants))
    resolved = scenario.variant(name)
    with Execution(resolved) as execution:
        result = execution.run(parameters=parameters, stop=stop)
    return run_outcome(name, scenario.labels.get(name, name), result,
                       resolved.system.metrics)


def run_scenario(scenario: Scenario, out_dir: str | Path | None = None, *,
                 plots: bool = True, echo: Callable[[str], None] = print,
                 workers: int | None = 1, progress: bool = False) -> RunReport:
    """Run every variant the scenario was loaded with and write the results folder.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path-like, optional
        Default ``results/<scenario>/<timestamp>/``. Checked (created, writable) before
        anything runs.
    plots : bool
        Write PNG plots.
    echo : callable
        Progress lines, the metrics table and the folder name.
    workers : int or None
        Variants run at once on worker processes (None: one per core, at most one per
        variant; 1, the default here: one after the other in this process). The files and
        numbers are the same whatever the number (only wall times differ).
    progress : bool
        Progress bars on a terminal (:mod:`cam_cosim.runner`).

    Returns
    -------
    RunReport
        Outcomes per variant; ``report.failed`` tells whether any stopped early.
    """
    out = prepare_out_dir(out_dir if out_dir is not None else default_out_dir(scenario.name))
    with folder_lock(out):
        clear_previous_run(out)
        outcomes: list[VariantOutcome] = []
        try:
            run_variants(scenario.variants, scenario.labels, workers=workers,
                         progress=progress, echo=echo, into=outcomes)
        except Interrupted:
            # What had finished is written, complete; the variant running is marked.
            write_results(scenario.system, outcomes, out, plots=plots, echo=echo,
                          interrupted=True)
            raise
        return write_results(scenario.system, outcomes, out, plots=plots, echo=echo)


def build_fmus(out_dir: str | Path | None = None, validate: bool = False,
               fmus: str = "pythonfmu") -> tuple[dict[str, Path], dict[str, list[str]]]:
    """Build (or take from the cache) every built-in FMU of a set.

    Parameters
    ----------
    out_dir : path-like, optional
        Also copy them there, named by model identifier (``CamPid.fmu``,
        ``CamPidNative.fmu``, ...).
    validate : bool
        Run :func:`fmpy.validation.validate_fmu` on each.
    fmus : str
        ``"pythonfmu"`` (default) or ``"native"`` (the C twins; needs a C compiler).

    Returns
    -------
    built : dict
        Built-in name -> FMU path.
    problems : dict
        Built-in name -> validation problems (empty lists when valid; empty dict when not
        validated).
    """
    if out_dir is not None:
        prepare_out_dir(out_dir)
    built = build_all(out_dir, fmus)
    problems = {name: list(validate_fmu(str(path))) for name, path in built.items()} \
        if validate else {}
    return built, problems
