"""The ``cam-cosim`` command line: a thin layer over :mod:`cam_cosim.api`.

``cam-cosim SCENARIO.toml [run options]`` runs a scenario (``run``'s short form);
subcommands: ``run``, ``check``, ``build``, ``info``, ``tune``, ``sweep``, ``animate``,
``export``, ``report`` and ``host-env``; ``--help`` on each.

Exit codes: 0 success; 1 a simulation (or build) failed, with the results recorded so far
written; 2 bad input (scenario, FMU file, arguments), reported as one message listing every
problem, without a traceback, and with nothing written; 130 (143) interrupted by Ctrl-C
(SIGTERM), at any moment, in one line.

A command imports what it uses when it runs (:mod:`cam_cosim.api` loads its heavy half on
first use): ``--version``, ``--help`` and a usage error load neither numpy nor fmpy.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from typing import Sequence

from . import api, interrupts
from .errors import CamCosimError, InputError, UsageError

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _warn(problems) -> None:
    for w in problems:
        print(f"warning: {w}", file=sys.stderr)


def _cmd_run(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise UsageError.single("--workers", f"expected an integer >= 1, got {args.workers}")
    scenario = api.load_scenario(args.scenario, overrides=args.set or (), stop=args.stop,
                                 variants=args.variant, strict=args.strict, fmus=args.fmus,
                                 build=args.build)
    _warn(scenario.warnings)
    if args.margins:
        api.check_margins(scenario, args.variant)   # bad [margins]: exit 2 before running
    started = time.monotonic()
    report = api.run_scenario(scenario, args.out, plots=not args.no_plots,
                              workers=args.workers, progress=not args.no_progress)
    for error in report.write_errors:
        print(f"error: {error}", file=sys.stderr)
    n = len(report.outcomes)
    stopped = sum(not o.complete for o in report.outcomes)
    print(f"{n} variant{'s' if n != 1 else ''} run in {time.monotonic() - started:.1f} s: "
          + (f"{stopped} stopped early (FAILED)" if stopped else "all complete"))
    if args.margins:
        api.measure_margins(scenario, report.out_dir / "margins", variants=args.variant,
                            plots=not args.no_plots, progress=not args.no_progress, page=False)
        api.write_report(report.out_dir, scenario.system)
    return EXIT_FAILED if report.failed else EXIT_OK


def _cmd_check(args) -> int:
    scenario = api.load_scenario(args.scenario, strict=args.strict, tuning=None,
                                 fmus=args.fmus, build=args.build)
    _warn(scenario.warnings)
    system = scenario.system
    tune = ", [tune] table" if scenario.tuning is not None else ""
    extends = "".join(f"; extends {path}" for path in system.extends[:1]) + "".join(
        f", which extends {path}" for path in system.extends[1:])
    print(f"{args.scenario}: OK ({len(system.instances)} instances, "
          f"{len(system.connections)} connections, {len(scenario.variants)} variant(s)"
          f"{tune}){extends}")
    if args.show:
        print(api.scenario_toml(scenario), end="")
    return EXIT_OK


def _cmd_build(args) -> int:
    fmu_set = "native" if args.native else "pythonfmu"
    started = time.monotonic()
    built, problems = api.build_fmus(args.out, validate=args.validate, fmus=fmu_set,
                                     build=args.build, progress=not args.no_progress)
    for name, path in built.items():
        print(f"{name:18s} {path}")
    where = f"copied to {args.out}" if args.out else "in the build cache"
    summary = f"{len(built)} {fmu_set} FMUs {where}, in {time.monotonic() - started:.1f} s"
    if args.validate:
        for name, found in problems.items():
            for p in found:
                print(f"{name}: {p}", file=sys.stderr)
        if any(problems.values()):
            failed = sum(bool(found) for found in problems.values())
            print(f"{summary}; {failed} fail fmpy.validation.validate_fmu")
            return EXIT_FAILED
        summary += f"; all {len(built)} FMUs pass fmpy.validation.validate_fmu"
    print(summary)
    return EXIT_OK


def _cmd_info(args) -> int:
    info = api.fmu_info(args.fmu, args.fmus, build=args.build)
    path, md, held = info.path, info.model_description, info.container
    print(f"{md.modelName}  (FMI {md.fmiVersion}, {path})")
    if held is None:
        print(f"  set: {info.fmu_set}")
    else:
        print(f"  container of scenario {held.get('scenario')} ({held.get('source')}), variant "
              f"{held.get('variant')}; FMU Manipulation Toolbox {held.get('toolbox')}, "
              f"{held.get('scheduling')} scheduling")
        for level in held.get("levels", "").split():
            rate, _, members = level.partition(":")
            every = "at the base step" if rate == "1" else f"every {rate} base steps"
            print(f"  holds {members.replace(',', ', ')} ({every})")
        count = {c: sum(v.causality == c for v in md.modelVariables)
                 for c in ("output", "input", "parameter")}
        print(f"  {count['output']} outputs, {count['input']} inputs, "
              f"{count['parameter']} parameters (instance.variable); link.* are its links")
    if md.description:
        print(f"  {md.description}")
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        print(f"  default experiment: start={de.startTime} stop={de.stopTime} step={de.stepSize}")
    print(f"  {'name':20s} {'causality':12s} {'variability':12s} {'type':8s} {'unit':12s} "
          f"{'start':>12s}  description")
    for v in md.modelVariables:
        start = "" if v.start is None else str(v.start)
        print(f"  {v.name:20s} {v.causality:12s} {v.variability:12s} {v.type:8s} "
              f"{(v.unit or ''):12s} {start:>12s}  {v.description or ''}")
    return EXIT_OK


def _cmd_tune(args) -> int:
    algorithms = None
    if args.compare is not None:
        algorithms = [a.strip().lower() for a in args.compare.split(",") if a.strip()]
        if not algorithms:
            raise UsageError.single("--compare", "expected a comma-separated list of "
                                                 + ", ".join(api.OPTIMIZERS))
    elif args.algorithm:
        algorithms = [args.algorithm]
    asked = api.tuning_arguments(
        args.scenario, out=args.out, resume=args.resume, overrides=args.set,
        settings={"population": args.population, "iterations": args.iterations,
                  "runs": args.runs, "seed": args.seed},
        algorithms=algorithms)
    scenario = api.load_scenario(asked.scenario, overrides=asked.overrides, run=False,
                                 tuning=True, fmus=args.fmus, build=args.build)
    out = asked.out or api.default_out_dir(scenario.name, prefix="tune_")
    api.tune(scenario, out, asked.algorithms, workers=args.workers, scheduler=args.scheduler,
             cutoffs=not args.no_cutoff, progress=not args.no_progress, **asked.settings)
    return EXIT_OK


def _cmd_sweep(args) -> int:
    scenario_path = api.sweep_arguments(args.scenario, out=args.out, resume=args.resume)
    scenario = api.load_scenario(scenario_path, stop=args.stop, variants=args.variant,
                                 fmus=args.fmus, build=args.build)
    _warn(scenario.warnings)
    if scenario.system.sweep is None:
        raise UsageError.single("SCENARIO", f"{scenario_path} has no [sweep] table")
    out = args.resume or args.out or api.default_out_dir(scenario.name, prefix="sweep_")
    report = api.sweep(scenario, out, workers=args.workers, scheduler=args.scheduler,
                       resume=args.resume is not None, progress=not args.no_progress,
                       plots=not args.no_plots, variants=args.variant,
                       samples=args.samples, points=args.points)
    return EXIT_FAILED if report.failed == report.jobs else EXIT_OK


def _cmd_margins(args) -> int:
    scenario = api.load_scenario(args.scenario, overrides=args.set or (),
                                 variants=args.variant, fmus=args.fmus, build=args.build)
    _warn(scenario.warnings)
    api.measure_margins(scenario, args.out, variants=args.variant, plots=not args.no_plots,
                        progress=not args.no_progress)
    return EXIT_OK


def _cmd_animate(args) -> int:
    api.animate(args.results, args.out, variant=args.variant, fps=args.fps, speed=args.speed,
                quad=args.quad, arm=args.arm, progress=not args.no_progress)
    return EXIT_OK


def _cmd_export(args) -> int:
    api.check_export_target(args.out, args.container)   # before the scenario is loaded
    scenario = api.load_scenario(args.scenario, overrides=args.set or (),
                                 variants=[args.variant] if args.variant else None,
                                 strict=args.strict, tuning=False, fmus=args.fmus,
                                 build=args.build)
    _warn(scenario.warnings)
    if args.variant is None and len(scenario.variants) > 1:
        raise UsageError.single("--variant", "the scenario has several variants ("
                                + ", ".join(scenario.variants) + "); name the one to export")
    resolved = scenario.variant(args.variant)
    if not args.container:
        out = api.export_ssp(resolved, args.out)
        print(f"{out}: {len(resolved.system.instances)} components, "
              f"{len(resolved.system.connections)} connections")
        return EXIT_OK
    name = args.variant or next(iter(scenario.variants))
    started = time.monotonic()
    done = api.export_container(resolved, args.out, label=scenario.labels.get(name),
                                progress=not args.no_progress)
    _warn(done.warnings)
    plan, sim = done.plan, resolved.system.simulation
    held = "; ".join(f"{', '.join(m)} " + ("at the base step" if r == 1 else
                                            f"every {r} steps") for r, m in plan.levels if m)
    n = sum(len(m) for _, m in plan.levels)
    print(f"{done.path}: one FMU holding {n} instance{'s' if n != 1 else ''} "
          f"({held}), {len(resolved.system.connections)} connections; "
          f"{len(plan.outputs)} outputs, {len(plan.inputs)} inputs, "
          f"{len(plan.parameters)} parameters; step {sim.step!r} s, stop {sim.stop!r} s "
          f"(FMU Manipulation Toolbox {done.toolbox_version}, parallel scheduling), "
          f"in {time.monotonic() - started:.1f} s")
    return EXIT_OK


def _cmd_report(args) -> int:
    path = api.write_report(args.results)
    print(path)
    return EXIT_OK


def _cmd_host_env(args) -> int:
    for key, value in api.host_environment().items():
        print(f"export {key}={shlex.quote(value)}" if args.shell else f"{key}={value}")
    return EXIT_OK


def _fmus_option(p: argparse.ArgumentParser, scenario: bool = True) -> None:
    what = ("the set the scenario's built-in FMU names mean: pythonfmu or native (their C "
            "twins: same results, no Python, much faster); replaces the scenario's "
            "[simulation] fmus (default: that, else pythonfmu)" if scenario else
            "the set a bare built-in name means: pythonfmu or native (default: pythonfmu; "
            "native:NAME names a twin whatever this says)")
    p.add_argument("--fmus", choices=api.FMU_SETS, default=None, help=what)


#: The short form: a first argument that is no command but a scenario runs it.
SHORT_FORM = "cam-cosim SCENARIO.toml [run options]"

#: Where ``--no-progress`` applies (the top-level ``--help`` says it).
PROGRESS_COMMANDS = ("run", "sweep", "tune", "margins", "build", "export", "animate")


class _Parser(argparse.ArgumentParser):
    """argparse's parser, whose "invalid choice" of a command mentions the short form."""

    def error(self, message: str):
        if message.startswith("argument COMMAND: invalid choice"):
            message += (f"; or a scenario file to run: {SHORT_FORM} (a first argument "
                        "naming an existing file, or ending in .toml)")
        super().error(message)


class _Version(argparse._VersionAction):
    """``--version``, whose version is read only when asked for."""

    def __call__(self, parser, namespace, values, option_string=None):
        from .version import __version__   # importlib.metadata: only for --version

        self.version = f"cam-cosim {__version__}"
        super().__call__(parser, namespace, values, option_string)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="cam-cosim", formatter_class=argparse.RawDescriptionHelpFormatter,
        usage=f"{SHORT_FORM}\n       cam-cosim COMMAND [options]   (cam-cosim COMMAND --help)",
        description="""\
FMI 2.0 co-simulation of a cable-driven aerial manipulator.

`cam-cosim SCENARIO.toml [run options]` runs a scenario as `cam-cosim run`
does, with every run option after the file, e.g.
  cam-cosim scenarios/case_b.toml --fmus native --variant pid""",
        epilog="""\
progress:
  On a terminal, run, sweep, tune, margins, build, export --container and
  animate show progress bars on standard error, and each ends with a one-line
  summary.
  --no-progress (an option of each of them) turns the bars off; without a
  terminal (a pipe, a file, CI) there are none.""")
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                prog="cam-cosim")

    p = sub.add_parser("run", help="run a scenario and write CSV, metrics and plots",
                       description="Run every variant of a scenario (or those named) and write "
                                   "results/<scenario>/<timestamp>/ or --out.")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--out", help="results folder (default results/<scenario>/<timestamp>/)")
    p.add_argument("--variant", action="append", metavar="NAME",
                   help="run only this [compare] variant (repeatable; default: every one)")
    p.add_argument("--set", action="append", metavar="[VARIANT:]INST.PARAM=VALUE",
                   help="override a parameter, in every variant or, with VARIANT:, in that "
                        "one (repeatable; default: none)")
    p.add_argument("--stop", type=float, metavar="T",
                   help="override the stop time (s) (default: the scenario's)")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--strict", action="store_true", help="unconnected inputs are errors")
    p.add_argument("--margins", action="store_true",
                   help="also measure the stability margins at the [margins] operating "
                        "points (as cam-cosim margins) into the folder's margins/, shown in "
                        "report.html (default: not)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run N variants at once on worker processes (default: one per "
                        "core, at most one per variant; with native FMUs only, 1, since "
                        "they run faster than a worker starts; 1: one after the other); "
                        "same files and numbers whatever N")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars over the variants and the simulated time (there "
                        "are none without a terminal: a line per finished variant)")
    _fmus_option(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("check", help="validate a scenario without running it",
                       description="Validate syntax and schema, that every FMU exists and that "
                                   "every variable matches its model description, for every "
                                   "variant and the [tune] table.")
    p.add_argument("scenario", help="scenario TOML file (or an .ssp package) to check")
    p.add_argument("--strict", action="store_true", help="unconnected inputs are errors")
    p.add_argument("--show", action="store_true",
                   help="print the scenario as one flat TOML file: what it extends merged "
                        "in, every value explicit (as a run writes scenario.resolved.toml)")
    _fmus_option(p)
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("build", help="build every built-in FMU",
                       description="Build (or take from the cache) every built-in FMU: the "
                                   "pythonfmu set, or with --native their C twins (needs a "
                                   "C compiler: $CC, cc or gcc).")
    p.add_argument("--out", help="also copy the FMUs into this folder (default: only the "
                                 "cache, $CAM_COSIM_CACHE or ~/.cache/cam-cosim)")
    p.add_argument("--native", action="store_true",
                   help="build the native (C) twins instead of the pythonfmu FMUs")
    p.add_argument("--validate", action="store_true",
                   help="run fmpy.validation.validate_fmu on each")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar over the FMUs (there is none without a terminal)")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser("info", help="list an FMU's variables, units and causality",
                       description="Print the variables of an FMU file or built-in FMU name.")
    p.add_argument("fmu", help="a .fmu path or a built-in name (e.g. pid, native:pid)")
    _fmus_option(p, scenario=False)
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("tune", help="tune FMU parameters with ISSA, SSA or ABC",
                       description="Tune the parameters named in the scenario's [tune] table.")
    p.add_argument("scenario", nargs="?",
                   help="scenario TOML with a [tune] table (not needed with --resume)")
    tune = api.TUNE_DEFAULTS
    p.add_argument("--algorithm", choices=api.OPTIMIZERS, default=None,
                   help="the optimizer (default: the scenario's [tune] algorithm, else "
                        f"{tune['algorithm']})")
    p.add_argument("--compare", metavar="ALGS",
                   help="comma-separated algorithms run on the same seeds, e.g. "
                        "issa,ssa,abc (one of " + ", ".join(api.OPTIMIZERS) + "; all on the "
                        "budget N (T + 1) but abc_cycles, which runs T ABC cycles; "
                        "default: --algorithm alone)")
    p.add_argument("--population", type=int, default=None, metavar="N",
                   help="population size N (default: the scenario's [tune] population, "
                        f"else {tune['population']})")
    p.add_argument("--iterations", type=int, default=None, metavar="T",
                   help="iterations T of each run (default: the scenario's [tune] "
                        f"iterations, else {tune['iterations']})")
    p.add_argument("--runs", type=int, default=None,
                   help="independent runs, run k on seed + k (default: the scenario's "
                        f"[tune] runs, else {tune['runs']})")
    p.add_argument("--seed", type=int, default=None,
                   help="base seed (default: the scenario's [tune] seed, else "
                        f"{tune['seed']})")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run evaluations on this Dask distributed scheduler "
                        "(tcp://HOST:PORT; default: local workers)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue an interrupted tuning run (default: start a new one)")
    p.add_argument("--set", action="append", metavar="[VARIANT:]INST.PARAM=VALUE",
                   help="override a parameter of the tuned system and of every condition, "
                        "or with VARIANT: of that [compare] variant (repeatable; recorded in "
                        "the tuned file's provenance, reused by --resume; default: none)")
    p.add_argument("--out", help="output folder (default results/<scenario>/tune_<time>/)")
    p.add_argument("--no-cutoff", action="store_true",
                   help="run every candidate to the end (same result, slower)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar over the iterations (without a terminal: a line "
                        "per iteration)")
    _fmus_option(p)
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser("sweep", help="run every variant at every point of [sweep]",
                       description="Run the scenario's variants at every point of its "
                                   "[sweep] table (a grid, explicit points or Monte Carlo) "
                                   "and write points.csv, summary.md and plots.")
    p.add_argument("scenario", nargs="?",
                   help="scenario TOML with a [sweep] table (not needed with --resume)")
    p.add_argument("--out", help="output folder (default results/<scenario>/sweep_<time>/)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue an interrupted sweep (default: start a new one)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on this Dask distributed scheduler (tcp://HOST:PORT; "
                        "default: local workers)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar over the runs (without a terminal: a line per "
                        "finished run)")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--stop", type=float, metavar="T",
                   help="override the stop time (s) of every run, windows clipped "
                        "(default: the scenario's)")
    p.add_argument("--variant", action="append", metavar="NAME",
                   help="sweep only this [compare] variant (repeatable; default: [sweep] "
                        "variants, else every one)")
    p.add_argument("--samples", type=int, metavar="N",
                   help="a Monte Carlo study: draw N points (default: [sweep] samples)")
    p.add_argument("--points", type=int, metavar="N",
                   help="a grid or explicit points: run only the first N points (default: "
                        "every one)")
    _fmus_option(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("margins", help="measure each joint loop's stability margins",
                       description="Break each joint's loop at its motor torque (a multisine "
                                   "on the plant's injection input, [margins] joints), at "
                                   "every operating point of [margins] points, and write "
                                   "margins.json, Bode and Nyquist plots and a table of the "
                                   "gain, phase and delay margins and Ms.")
    p.add_argument("scenario", help="scenario TOML with a [margins] table")
    p.add_argument("--out", help="output folder (default results/<scenario>/margins_<time>/)")
    p.add_argument("--variant", action="append", metavar="NAME",
                   help="measure only this [compare] variant (repeatable; default: [margins] "
                        "variants, else every one)")
    p.add_argument("--set", action="append", metavar="[VARIANT:]INST.PARAM=VALUE",
                   help="override a parameter (repeatable; default: none)")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar over the measurement runs")
    _fmus_option(p)
    p.set_defaults(func=_cmd_margins)

    p = sub.add_parser("animate", help="animate a run: the vehicle flying, its arm moving",
                       description="Draw the quadrotor and its arm frame by frame from a "
                                   "folder written by `run`, as GIF or MP4 (needs ffmpeg).")
    p.add_argument("results", metavar="RESULTS_DIR", help="a folder written by `run`")
    p.add_argument("--variant", metavar="NAME",
                   help="the variant to draw (needed when the run has several; default: "
                        "its only one)")
    p.add_argument("--out", help="output .gif or .mp4 (default "
                                 "RESULTS_DIR/animation_<variant>.gif)")
    p.add_argument("--fps", type=float, default=20.0, help="frames per second (default 20)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="simulated seconds per video second (default 1: real time)")
    p.add_argument("--quad", metavar="INSTANCE",
                   help="the quadrotor instance, if several (default: the only one)")
    p.add_argument("--arm", metavar="INSTANCE",
                   help="the manipulator instance, if several (default: the only one)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar over the frames (there is none without a terminal)")
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser("export", help="write one variant as an SSP 1.0 package or one FMU",
                       description="Write the system of one variant (FMUs, connections, "
                                   "parameters, step and stop time) as an SSP 1.0 package "
                                   "for other co-simulation tools (libcosim, OMSimulator, "
                                   "fmpy). [record], [metrics], [plots] and [paper] go in our "
                                   "own annotation (other tools ignore it), so that `run` of "
                                   "the package measures as the scenario does; events are "
                                   "left out. With --container: one co-simulation FMU "
                                   "holding every FMU (native FMUs only), built with the FMU "
                                   "Manipulation Toolbox, that any FMI 2.0 importer runs to "
                                   "our trajectory; its outputs are the [record] variables.")
    p.add_argument("scenario", help="scenario TOML file (or an .ssp)")
    p.add_argument("--variant", metavar="NAME",
                   help="the [compare] variant to export (needed when there are several; "
                        "default: the only one)")
    p.add_argument("--set", action="append", metavar="[VARIANT:]INST.PARAM=VALUE",
                   help="override a parameter (repeatable; default: none)")
    p.add_argument("-o", "--out", required=True, metavar="OUT.ssp|OUT.fmu",
                   help="the package (.ssp), or the FMU with --container")
    p.add_argument("--container", action="store_true",
                   help="write one co-simulation FMU holding the whole system (native FMUs "
                        "only: --fmus native; needs pip install 'cam-cosim[container]')")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar over the stages of --container (there is none "
                        "without a terminal)")
    p.add_argument("--strict", action="store_true", help="unconnected inputs are errors")
    _fmus_option(p)
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("report", help="rebuild report.html of a results folder",
                       description="Write report.html of a folder written by run, sweep or "
                                   "tune again, from its files (nothing is run): one "
                                   "self-contained page with the metrics beside the paper's, "
                                   "the figures and the files.")
    p.add_argument("results", metavar="DIR", help="a results folder of run, sweep or tune")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("host-env", help="the environment a C host needs to load our FMUs",
                       description="Print the LD_PRELOAD and PYTHONHOME lines a host that is "
                                   "not Python (libcosim, OMSimulator, a C program) needs to "
                                   "load the built-in pythonfmu FMUs with this interpreter.")
    p.add_argument("--shell", action="store_true",
                   help="print them as shell export lines (eval \"$(cam-cosim host-env "
                        "--shell)\")")
    p.set_defaults(func=_cmd_host_env)
    return parser


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands of ``parser``, by name."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _names_scenario(arg: str) -> bool:
    """Whether a first argument that is no command is a scenario file: an existing file,
    or a name ending in ``.toml`` (a missing one is then ``run``'s "not found")."""
    return arg.lower().endswith(".toml") or os.path.isfile(arg)


def _with_command(argv: Sequence[str], commands) -> list[str]:
    """``argv`` with ``run`` put before a scenario given as the first argument.

    A first argument naming a command is that command; one starting with ``-`` is an
    option of ``cam-cosim`` itself; one naming a scenario (:func:`_names_scenario`) is
    ``run``'s; anything else is left for argparse to refuse.
    """
    argv = list(argv)
    if argv and argv[0] not in commands and not argv[0].startswith("-") \
            and _names_scenario(argv[0]):
        return ["run", *argv]
    return argv


def _main(argv: Sequence[str] | None) -> int:
    parser = _parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        return EXIT_OK
    args = parser.parse_args(_with_command(argv, _commands(parser)))
    # Says once per command and FMU set that FMUs are being built (they take seconds).
    args.build = api.AnnouncedBuilds(lambda line: print(line, file=sys.stderr, flush=True))
    try:
        return args.func(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CamCosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse ``argv`` (default ``sys.argv[1:]``) and return the exit code.

    Ctrl-C (or SIGTERM) at any moment, while the command's modules are imported too, is
    exit 130 (143) and the one line ``interrupted``: what had finished is on disk, marked;
    never a failure (:func:`cam_cosim.interrupts.command`).
    """
    return interrupts.command(lambda: _main(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
