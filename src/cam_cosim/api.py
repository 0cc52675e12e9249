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

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

from .errors import Interrupted, Problem, UsageError
from .fmi.fmu_catalog import BUILTIN_FMUS, DEFAULT_FMU_SET, FMU_SETS, in_set, parse_builtin
from .safe_io import command_inputs, export_target_problem
from .scenario.schema import OPTIMIZERS, TUNE_DEFAULTS
from .text import did_you_mean

if TYPE_CHECKING:   # the names of _ELSEWHERE, for type checkers and readers
    from .engine.container import ContainerExport, export_container
    from .margins.command import check_scenario as check_margins, run_margins as measure_margins
    from .fmi.fmu_build import AnnouncedBuilds
    from .fmi.hosting import host_environment
    from .output.animation import animate
    from .output.report import write_report
    from .output.results import RunReport, VariantOutcome
    from .output.results_folder import default_out_dir
    from .scenario.load import load_scenario
    from .scenario.resolve import Scenario
    from .scenario.ssp import export_ssp
    from .scenario.system import TuneSpec
    from .tuning.sweeps import SweepReport, run_sweep as sweep
    from .tuning.tuning import TuneReport, tune

__all__ = ["load_scenario", "run", "run_scenario", "tune", "sweep", "measure_margins",
           "check_margins", "build_fmus", "animate",
           "export_ssp", "export_container", "write_report", "fmu_info", "host_environment",
           "tuning_arguments", "sweep_arguments", "check_export_target", "default_out_dir",
           "scenario_toml",
           "AnnouncedBuilds", "Scenario", "ContainerExport", "SweepReport", "FmuInfo",
           "TuningArguments", "VariantOutcome", "RunReport", "TuneReport",
           "FMU_SETS", "OPTIMIZERS", "TUNE_DEFAULTS", "TuneSpec"]

#: The public names defined in other modules: name -> (module, its name there). They are
#: imported on first use (:func:`__getattr__`), so that importing the API -- and the
#: command line's ``--version``, ``--help`` and usage errors -- loads none of numpy, fmpy,
#: matplotlib, scipy, dask or the tuner; a command loads what it calls.
_ELSEWHERE = {
    "load_scenario": ("scenario.load", "load_scenario"),
    "Scenario": ("scenario.resolve", "Scenario"),
    "export_ssp": ("scenario.ssp", "export_ssp"),
    "TuneSpec": ("scenario.system", "TuneSpec"),
    "AnnouncedBuilds": ("fmi.fmu_build", "AnnouncedBuilds"),
    "host_environment": ("fmi.hosting", "host_environment"),
    "export_container": ("engine.container", "export_container"),
    "ContainerExport": ("engine.container", "ContainerExport"),
    "animate": ("output.animation", "animate"),
    "write_report": ("output.report", "write_report"),
    "RunReport": ("output.results", "RunReport"),
    "measure_margins": ("margins.command", "run_margins"),
    "check_margins": ("margins.command", "check_scenario"),
    "VariantOutcome": ("output.results", "VariantOutcome"),
    "default_out_dir": ("output.results_folder", "default_out_dir"),
    "tune": ("tuning.tuning", "tune"),
    "TuneReport": ("tuning.tuning", "TuneReport"),
    "sweep": ("tuning.sweeps", "run_sweep"),
    "SweepReport": ("tuning.sweeps", "SweepReport"),
}


def __getattr__(name: str):
    """A public name of :data:`_ELSEWHERE`, imported on first use (PEP 562)."""
    where = _ELSEWHERE.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module, attr = where
    value = getattr(importlib.import_module(f"{__package__}.{module}"), attr)
    globals()[name] = value      # once: later lookups are plain module attributes
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_ELSEWHERE))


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
    # The engine and the results (numpy, fmpy, matplotlib) load when a run is asked for.
    from .engine.execution import Execution
    from .output.results import run_outcome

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
        Progress bars on a terminal (:mod:`cam_cosim.engine.runner`).

    Returns
    -------
    RunReport
        Outcomes per variant; ``report.failed`` tells whether any stopped early.
    """
    # Heavy (numpy, fmpy, matplotlib, worker pools): loaded when a run is asked for.
    from .engine.runner import run_variants
    from .output.results import write_results
    from .output.results_folder import ResultsFolder, default_out_dir

    folder = ResultsFolder(out_dir if out_dir is not None else default_out_dir(scenario.name),
                           "run", inputs=command_inputs(scenario.system))
    with folder.held(clear=True) as out:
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
               fmus: str = "pythonfmu", build: Callable[[str], Path] | None = None,
               progress: bool = False) -> tuple[dict[str, Path], dict[str, list[str]]]:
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
    build : callable, optional
        ``build(name) -> Path`` (default: build quietly; :class:`AnnouncedBuilds` says so).
    progress : bool
        A bar over the FMUs (built or taken from the cache), and one over their validation,
        on a terminal (:mod:`cam_cosim.output.progress`).

    Returns
    -------
    built : dict
        Built-in name -> FMU path.
    problems : dict
        Built-in name -> validation problems (empty lists when valid; empty dict when not
        validated).
    """
    # The builders (pythonfmu, fmpy), tqdm and the results folder load when a build is
    # asked for.
    from .fmi.fmu_build import build_all, ensure_built
    from .output.progress import progress_bar
    from .output.results_folder import prepare_out_dir

    if out_dir is not None:
        prepare_out_dir(out_dir)
    build = build or ensure_built
    with progress_bar(len(BUILTIN_FMUS), f"build {fmus}", "FMU", enabled=progress,
                      lines=False) as bar:
        def counted(name: str) -> Path:
            bar.set_postfix_str(name)
            path = build(name)
            bar.update(1)
            return path

        built = build_all(out_dir, fmus, counted)
    problems: dict[str, list[str]] = {}
    if validate:
        from fmpy.validation import validate_fmu   # only when asked for

        with progress_bar(len(built), "validate", "FMU", enabled=progress, lines=False) as bar:
            for name, path in built.items():
                bar.set_postfix_str(name)
                problems[name] = list(validate_fmu(str(path)))
                bar.update(1)
    return built, problems


@dataclass(frozen=True)
class FmuInfo:
    """What ``cam-cosim info`` shows of an FMU.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file (a built-in's in the build cache).
    model_description
        fmpy's model description.
    fmu_set : str
        ``"native"``, ``"pythonfmu"`` or ``"foreign (<tool>)"``.
    container : dict or None
        For a container FMU of ``export --container``, what it holds.
    """

    path: Path
    model_description: Any
    fmu_set: str
    container: dict | None


def fmu_info(fmu: str, fmus: str | None = None,
             build: Callable[[str], Path] | None = None) -> FmuInfo:
    """Describe an FMU file or a built-in FMU (built if needed).

    Parameters
    ----------
    fmu : str
        A ``.fmu`` path or a built-in name (``pid``, ``native:pid``).
    fmus : str, optional
        The set a bare built-in name means (default: ``pythonfmu``).
    build : callable, optional
        ``build(name) -> Path`` for built-ins (default: build quietly).

    Raises
    ------
    UsageError
        If ``fmu`` is neither a file nor a built-in name.
    """
    # FMU files and builds (fmpy, pythonfmu) load when an FMU is asked about.
    from .engine.container import container_info
    from .fmi.fmu_build import ensure_built
    from .fmi.fmu_files import model_description
    from .fmi.native_interface import fmu_set_of   # (pythonfmu) as the three above

    builtin = parse_builtin(fmu)
    if builtin is not None:
        build = build or ensure_built
        path = Path(build(in_set(fmu, fmus or DEFAULT_FMU_SET)))   # SET:NAME stays
    else:
        path = Path(fmu)
        if not path.is_file():
            hint = did_you_mean(fmu.rpartition(":")[2], BUILTIN_FMUS)
            raise UsageError.single("FMU", f"{fmu!r} is no file and not a built-in FMU"
                                           f"{hint} (built-ins: {', '.join(BUILTIN_FMUS)}, "
                                           f"also as native:NAME)")
    md = model_description(path)
    return FmuInfo(path, md, fmu_set_of(md), container_info(path))


@dataclass(frozen=True)
class TuningArguments:
    """A tuning as asked for, with what a resumed one was started with filled in.

    Attributes
    ----------
    scenario : str
        The scenario file.
    out : Path or None
        The output folder (None: the default, once the scenario is loaded).
    overrides : mapping or sequence
        The ``--set`` values.
    settings : dict
        ``population``, ``iterations``, ``runs`` and ``seed`` (None: the scenario's).
    algorithms : list of str or None
    """

    scenario: str
    out: Path | None
    overrides: Any
    settings: dict
    algorithms: list[str] | None


def tuning_arguments(scenario: str | None, *, out=None, resume=None,
                     overrides: Sequence[str] | None = None,
                     settings: Mapping[str, int | None] | None = None,
                     algorithms: Sequence[str] | None = None) -> TuningArguments:
    """Check the arguments of a tuning and, for ``resume``, complete them with those the
    tuning was started with (which the new ones must not contradict).

    Parameters
    ----------
    scenario : str or None
        The scenario (None with ``resume``: the one the folder tunes).
    out, resume : path-like, optional
        The output folder, or the folder of the tuning to continue (not both).
    overrides : sequence of str, optional
        ``--set`` strings; on resume they must be exactly those of the start.
    settings : mapping, optional
        ``population``, ``iterations``, ``runs``, ``seed`` asked for (None: not asked).
    algorithms : sequence of str, optional

    Raises
    ------
    UsageError
        For a contradiction, or no scenario.
    """
    # The tuning's files (numpy, fmpy through the resolved system) load when one is asked for.
    from .tuning.tuning_store import SETTINGS_FILE, check_resume_settings, read_settings

    requested = dict(settings or {})
    given = list(overrides) if overrides is not None else None
    chosen = given or ()
    algorithms = list(algorithms) if algorithms else None
    if resume:
        saved = read_settings(Path(resume))
        scenario = _resumed_scenario(scenario, out, resume, saved, "tunes")
        check_resume_settings(saved, {k: requested.get(k) for k in ("population",
                                                                     "iterations", "seed")},
                              key="--resume")
        chosen = _resume_overrides(given, saved.get("overrides") or {}, resume)
        # What was not asked for again is what the tuning was started with.
        requested = {k: (saved.get(k) if v is None else v) for k, v in requested.items()}
        algorithms = algorithms or saved.get("algorithms")
        out = Path(resume)
    _named(scenario, "[tune]")
    if resume is None and out is not None and (Path(out) / SETTINGS_FILE).exists():
        saved = read_settings(Path(out))
        if Path(saved.get("scenario", "")) != Path(scenario).resolve():
            raise UsageError.single("--out", f"{out} holds a tuning of {saved.get('scenario')}; "
                                             "use --resume DIR to continue it or another --out")
    return TuningArguments(str(scenario), Path(out) if out is not None else None, chosen,
                           requested, algorithms)


def _resume_overrides(given, saved: dict, folder) -> dict:
    """The ``--set`` values a resumed tuning runs with: those it was started with; ``--set``
    on resume must repeat them exactly."""
    from .scenario.parse import override_values   # numpy, fmpy: on resume only

    if given is None:
        return saved
    if override_values(given) != saved:
        shown = ", ".join(f"{k}={v!r}" for k, v in saved.items()) or "none"
        raise UsageError.single("--set", f"{folder} was tuned with --set {shown}; resume it "
                                         "without --set (or with exactly those)")
    return saved


def sweep_arguments(scenario: str | None, *, out=None, resume=None) -> str:
    """The scenario a sweep runs: ``scenario``, or for ``resume`` the one the folder
    sweeps (which ``scenario``, when given, must be).

    Raises
    ------
    UsageError
        For a contradiction, or no scenario.
    """
    if resume:
        from .tuning.sweeps import read_sweep_settings   # heavy (scipy): on resume only

        scenario = _resumed_scenario(scenario, out, resume, read_sweep_settings(Path(resume)),
                                     "sweeps")
    _named(scenario, "[sweep]")
    return str(scenario)


def _resumed_scenario(scenario, out, resume, saved: Mapping, does: str) -> str:
    """The scenario of the folder ``resume`` (its ``saved`` settings), which ``scenario``
    and ``out``, when given, must not contradict."""
    if out is not None and Path(out).resolve() != Path(resume).resolve():
        raise UsageError.single("--out", "give either --resume DIR or --out DIR")
    if scenario is not None and Path(scenario).resolve() != Path(saved["scenario"]):
        raise UsageError.single("--resume", f"{resume} {does} {saved['scenario']}, "
                                            f"not {Path(scenario).resolve()}")
    return saved["scenario"]


def _named(scenario, table: str) -> None:
    if scenario is None:
        raise UsageError([Problem("command line", "SCENARIO",
                                  f"name a scenario with a {table} table, or --resume DIR")])


def scenario_toml(scenario: Scenario) -> str:
    """The scenario as one flat TOML text: what it extends merged in, every value explicit
    (what a run writes as ``scenario.resolved.toml``; ``cam-cosim check --show``)."""
    from .scenario.toml_writer import dump_scenario   # numpy: only for --show

    return dump_scenario(scenario.system)


def check_export_target(out, container: bool) -> None:
    """Refuse, before anything is loaded, an export target that cannot be written: a file
    ending in ``.ssp`` (``.fmu`` with ``container``) in an existing folder.

    Raises
    ------
    UsageError
    """
    suffix, other = (".fmu", ".ssp") if container else (".ssp", ".fmu")
    problem = export_target_problem(out, suffix)
    if problem is not None:
        hint = "" if Path(out).suffix.lower() != other else \
            " (--container writes one FMU)" if container else \
            " (or give --container to write one FMU)"
        raise UsageError.single("--out", problem + hint)
