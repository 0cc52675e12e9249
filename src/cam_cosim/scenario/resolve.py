"""Resolve a system description against its FMUs: every check, once, in one place.

:func:`resolve` turns a :class:`~cam_cosim.scenario.system.System` (read from a TOML scenario,
an SSP package or built in code) into a :class:`ResolvedSystem`: the FMU of every instance
located (built-ins built on demand), its variables read, every ``instance.variable`` name turned
into a value reference, the connections into :class:`~cam_cosim.scenario.links.Link` records,
the recorded variables, the event setters and the start-value plan. Every rule is one named
function below, run once; ``cam-cosim check``, ``run``, ``tune`` and the benchmarks all come
through here. :func:`resolve_scenario` does it for every variant of a scenario, and merges the
problems so that each is reported once, naming the variants it occurs in when not all.

Each problem names the file and the key the user wrote (a variant's own key, a parameters
file, ``--set``), see :class:`~cam_cosim.scenario.system.Origin`. Errors are collected, never raised
one by one: a :class:`~cam_cosim.errors.ScenarioError` lists them all.

Rules (FMI 2.0 causality/variability; see the table in section 2.2.7 of the standard)
------------------------------------------------------------------------------------
Simulation
    ``step > 0``, ``stop > start``, finite; ``stop - start`` a whole number of steps
    (:func:`~cam_cosim.scenario.system.whole_steps`); the algorithm known.
Names
    The scenario name and the variant name become folder and file names
    (:func:`~cam_cosim.scenario.system.file_name_problem`).
Instances
    ``1 <= rate <= n_steps`` (an instance that never steps is a mistake); the FMU file is
    located (:func:`cam_cosim.fmi.fmu_build.locate_fmu`), its archive is safe and it is FMI 2.0
    co-simulation (:func:`cam_cosim.fmi.fmu_files.model_description`).
Connections (``to = gain * from + offset``)
    * source: causality ``output``; ``parameter`` and ``calculatedParameter`` are accepted too
      (a constant feeding several inputs is legitimate). Inputs, locals and the independent
      variable are rejected.
    * target: causality ``input``. Output-to-output (or anything else) is an error.
    * types must agree, and only Real variables are exchanged by the master.
    * units, when both ends declare one, must agree; a connection with a non-identity gain or
      offset is taken to convert units and only warns.
    * an input may be the target of one connection only.
    * an input with no connection, no value in ``parameters`` and no event is a warning (an
      error with ``strict``): it keeps its start value for the whole run.
    * under Gauss-Seidel, a connection that closes a cycle carries the previous step's value:
      a warning names it (:func:`cam_cosim.scenario.links.delayed_links`).
Parameters
    The variable exists and the value may be given to it
    (:func:`cam_cosim.scenario.variables.value_problem`). A parameter an FMU declares is its
    integrator's largest internal step (``h_max``) must not ask for more internal steps per
    communication step than the FMU takes (:func:`cam_cosim.scenario.variables.substep_problem`),
    whether it is set, left at its default, swept, drawn, tuned or set by an event.
Events
    ``start <= time <= stop``; the target is an input or a tunable parameter and the value
    fits it. One aimed at a connected input is overwritten by the connection (warning).
Record
    Each pattern should match a recordable variable (warning otherwise); the interval is a
    whole multiple of the step; the recording fits in :data:`MAX_RECORDING_BYTES`.
Metrics
    Every signal is a recorded variable; the window lies in ``[start, stop]``.
Tune
    Every tuned name is a settable Real variable; bounds outside its declared range warn; the
    window lies in ``[start, stop]``.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Callable, Collection, Iterable, Mapping, Sequence

from ..errors import BuildError, FmuFileError, Problem, ScenarioError, UsageError
from ..fmi.fmu_build import ensure_built, locate_fmu
from ..fmi.fmu_files import model_description, optional_inputs, substep_limits
from ..safe_io import input_file
from ..text import clip, did_you_mean, printable
from .fields import COMMAND_LINE, finite_number, is_number, written_by
from .links import Link, delayed_links
from .schema import ALGORITHMS
from .system import MAX_STEPS, Instance, Origin, System, file_name_problem, whole_steps
from .toml_writer import toml_key
from .variables import (Variable, VariableIndex, select_variables, split_name, substep_problem,
                        value_problem, variables_from_model_description)

__all__ = [
    "StartValue", "ResolvedEvent", "ResolvedSystem", "Scenario", "resolve",
    "resolve_scenario", "check_values", "MAX_RECORDING_BYTES",
]

#: Largest memory a run may set aside for its recording (bytes): the result array and the
#: per-step schedule. A system asking for more is refused by ``check``, with the interval or
#: the step that would fit.
MAX_RECORDING_BYTES = 2 * 1024 ** 3


@dataclass(frozen=True)
class StartValue:
    """A value given to a variable before the run: a parameter, or an input's start."""

    variable: Variable
    value: object
    origin: Origin


@dataclass(frozen=True)
class ResolvedEvent:
    """An ``[[events]]`` entry with its variable resolved."""

    time: float
    variable: Variable
    value: object


@dataclass(frozen=True)
class ResolvedSystem:
    """A system checked against its FMUs, with every name resolved.

    Attributes
    ----------
    system : System
        The description (a variant already applied).
    fmu_paths : Mapping[str, Path or None]
        Per instance, its FMU file (None when its variables were supplied, e.g. a mock).
    index : VariableIndex
        Every instance's variables.
    links : tuple of Link
        The connections, in scenario order; instance indices are declaration order.
    recorded : tuple of Variable
        What the recorder records, in column order.
    events : tuple of ResolvedEvent
    start_values : Mapping[str, tuple of StartValue]
        Per instance, the values applied before initialization.
    n_steps : int
        Base steps from start to stop.
    record_every : int
        Record every this many base steps.
    tuned : tuple of Variable
        The ``[tune]`` parameters, in vector order (empty unless resolved for tuning).
    warnings : tuple of Problem
    """

    system: System
    fmu_paths: Mapping[str, Path | None]
    index: VariableIndex
    links: tuple[Link, ...]
    recorded: tuple[Variable, ...]
    events: tuple[ResolvedEvent, ...]
    start_values: Mapping[str, tuple[StartValue, ...]]
    n_steps: int
    record_every: int
    tuned: tuple[Variable, ...] = ()
    warnings: tuple[Problem, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """Instance names in declaration order (the algorithm's indices)."""
        return tuple(self.system.instances)

    @property
    def rates(self) -> tuple[int, ...]:
        """Instance rates, in declaration order."""
        return tuple(i.rate for i in self.system.instances.values())


@dataclass(frozen=True)
class Scenario:
    """A scenario resolved for what is to be done with it.

    Attributes
    ----------
    system : System
        The description: base system and ``[compare]`` variants.
    variants : Mapping[str, ResolvedSystem]
        What ``run`` runs, in order: the selected ``[compare]`` variants, or the base system
        as ``"base"``. Empty when resolved for tuning only.
    labels : Mapping[str, str]
        Per variant, its label.
    tuning : ResolvedSystem or None
        The system ``[tune]`` tunes (its ``variant``, or the base; the first listed variant
        when ``conditions`` lists variants), when resolved for tuning.
    warnings : tuple of Problem
    tuning_variants : Mapping[str, ResolvedSystem]
        When ``[tune] conditions`` lists variants: each of them, resolved for tuning, in the
        order listed (robust tuning over variants); else empty.
    """

    system: System
    variants: Mapping[str, ResolvedSystem]
    labels: Mapping[str, str]
    tuning: ResolvedSystem | None = None
    warnings: tuple[Problem, ...] = ()
    tuning_variants: Mapping[str, ResolvedSystem] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The scenario name."""
        return self.system.name

    def variant(self, name: str | None = None) -> ResolvedSystem:
        """One resolved variant; with no name, the only one (or the first).

        Raises
        ------
        UsageError
            If ``name`` is not a variant this scenario was resolved with.
        """
        if name is None:
            return next(iter(self.variants.values()))
        if name not in self.variants:
            raise UsageError.single("variant", f"unknown variant {name!r}; expected one of "
                                               f"{', '.join(self.variants) or '(none)'}")
        return self.variants[name]


# --------------------------------------------------------------------------- the checks


def _suggest(name: str, candidates: Iterable[str]) -> str:
    return did_you_mean(name, candidates, n=3)


@dataclass
class _Resolution:
    """Everything the checks share while one system is resolved."""

    system: System
    strict: bool
    incomplete: Collection[str]
    failed: set[str]
    supplied: Mapping[str, Sequence[Variable]] | None
    build: Callable[[str], Path] | None
    tuning_required: bool = True
    errors: list[Problem] = field(default_factory=list)
    warnings: list[Problem] = field(default_factory=list)
    n_steps: int | None = None
    every: int | None = None
    fmu_paths: dict[str, Path | None] = field(default_factory=dict)
    index: VariableIndex = field(default_factory=lambda: VariableIndex({}))
    connected: dict[str, int] = field(default_factory=dict)
    links: list[Link] = field(default_factory=list)
    event_targets: set[str] = field(default_factory=set)
    events: list[ResolvedEvent] = field(default_factory=list)
    recorded: list[Variable] = field(default_factory=list)
    start_values: dict[str, tuple[StartValue, ...]] = field(default_factory=dict)
    tuned: list[Variable] = field(default_factory=list)

    @property
    def file(self) -> str:
        return self.system.file

    def step_of(self, instance: str) -> float | None:
        """The communication step (s) of an instance: the base step times its rate (None
        while either is unknown or bad)."""
        step = self.system.simulation.step
        inst = self.system.instances.get(instance)
        rate = inst.rate if inst is not None else None
        if not (is_number(step) and math.isfinite(step) and step > 0
                and isinstance(rate, int) and not isinstance(rate, bool) and rate >= 1):
            return None
        return step * rate

    def _where(self, key: str, file: str | None) -> tuple[str, str]:
        """The file that wrote ``key`` (one the scenario extends, the command line) and the
        key as it is shown there."""
        if file is not None:
            return file, key
        found = written_by(self.system.key_files, key)
        if found == COMMAND_LINE:
            return found, f"--set {key}"
        return (found, key) if found is not None else (self.file, key)

    def err(self, key: str, message: str, file: str | None = None) -> None:
        self.errors.append(Problem(*self._where(key, file), message))

    def warn(self, key: str, message: str, file: str | None = None) -> None:
        self.warnings.append(Problem(*self._where(key, file), message))

    def variable(self, qualified: str, key: str, role: str) -> Variable | None:
        """Resolve a name; report (once per cause) why it cannot be."""
        parts = split_name(qualified)
        if parts is None:
            self.err(key, f"expected 'instance.variable' for the {role}, got {qualified!r}")
            return None
        inst, vname = parts
        if inst in self.failed:
            return None  # already reported at the instance
        if inst not in self.index.instances:
            self.err(key, f"no instance named '{inst}'" + _suggest(inst, self.system.instances))
            return None
        var = self.index.find(qualified)
        if var is None:
            self.err(key, f"instance '{inst}' has no variable '{vname}'"
                     + _suggest(vname, self.index.of(inst)))
        return var


def _check_names(r: _Resolution) -> None:
    """The scenario and variant names become folder and file names."""
    problem = file_name_problem(r.system.name)
    if problem:
        r.err("simulation.name", problem + " (the scenario name names its results folder; "
              "set [simulation] name)")
    if r.system.variant_name is not None:
        problem = file_name_problem(r.system.variant_name)
        if problem:
            r.err(f"compare.{json.dumps(r.system.variant_name)}",
                  problem + " (a variant name names its CSV file)")


def _check_simulation(r: _Resolution) -> None:
    """Start, stop, step and algorithm; the number of steps."""
    if "simulation" in r.incomplete:
        return
    sim = r.system.simulation
    ok = True
    if not (is_number(sim.step) and math.isfinite(sim.step) and sim.step > 0):
        r.err("simulation.step", f"expected a positive number of seconds, got {sim.step!r}")
        ok = False
    for name, value in (("start", sim.start), ("stop", sim.stop)):
        if not (is_number(value) and math.isfinite(value)):
            r.err(sim.stop_key if name == "stop" else "simulation.start",
                  f"expected a finite number of seconds, got {value!r}")
            ok = False
    if ok and not sim.stop > sim.start:
        r.err(sim.stop_key, f"stop ({sim.stop!r} s) must be greater than start "
                            f"({sim.start!r} s)")
        ok = False
    if ok:
        horizon = sim.stop - sim.start
        ratio = horizon / sim.step
        if not (math.isfinite(horizon) and ratio <= MAX_STEPS):
            r.err("simulation.step", f"(stop - start) / step = {horizon!r} s / {sim.step!r} s "
                  f"is {ratio:.3g} steps; at most {MAX_STEPS:.0e} (the step count is an "
                  "integer): choose a longer step or a shorter run")
            ok = False
    if ok:
        r.n_steps = whole_steps(horizon, sim.step)
        if r.n_steps is None:
            r.err("simulation.step", f"step {sim.step!r} s does not divide stop - start = "
                  f"{horizon!r} s into a whole number of steps ({horizon / sim.step!r}); "
                  f"choose a step with (stop - start) / step an integer")
    if sim.algorithm not in ALGORITHMS:
        r.err("simulation.algorithm", f"expected one of {', '.join(map(repr, ALGORITHMS))}, "
              f"got {sim.algorithm!r}")
    if ok and sim.time_grid == "nanoseconds":
        for name, value in (("step", sim.step), ("start", sim.start)):
            ns = value * 1e9
            if abs(ns - round(ns)) > 1e-6 * max(1.0, abs(ns)):
                r.err(f"simulation.{name}", f"time_grid = \"nanoseconds\" needs a {name} of "
                      f"whole nanoseconds, got {value!r} s")


def _fmu_path(r: _Resolution, inst: Instance) -> Path | None:
    """The FMU file of an instance (built on demand), or None with a problem reported."""
    key = f"{inst.table_key}.fmu"
    if inst.fmu_path is not None:
        path = Path(inst.fmu_path)
    else:
        try:
            path, builtin, looked_for = locate_fmu(inst.fmu, _base_dir(r.system), r.build)
        except BuildError as e:
            r.err(key, f"building the built-in FMU {inst.fmu!r} failed: {e}")
            return None
        if path is None:
            if builtin:
                r.err(key, f"built-in FMU {inst.fmu!r} is not built (no builder given)")
            else:
                r.err(key, f"missing FMU: {inst.fmu!r} is not an existing file (looked for "
                      f"{looked_for})")
            return None
    _, problem = input_file(path, "FMU")
    if problem is not None:
        r.err(key, problem)
        return None
    if not os.access(path, os.R_OK):
        r.err(key, f"FMU file is not readable: {path}")
        return None
    return path


def _base_dir(system: System) -> Path:
    return system.source.parent if system.source is not None else Path.cwd()


def _check_instances(r: _Resolution) -> None:
    """Rates, FMU files and their variables; builds the index."""
    loaded: dict[str, tuple[Variable, ...]] = {}
    # One FMU file is checked and described once, however many instances use it: the
    # set-up stays linear in the number of instances.
    paths: dict[tuple, Path | None] = {}
    described: dict[Path, tuple] = {}
    for name, inst in r.system.instances.items():
        base = inst.table_key
        if name in r.failed:
            continue
        rate = inst.rate
        if not isinstance(rate, int) or isinstance(rate, bool) or rate < 1:
            r.err(f"{base}.rate", f"expected an integer >= 1, got {rate!r}")
        elif r.n_steps is not None and rate > r.n_steps:
            r.err(f"{base}.rate", f"rate {rate} is more than the run's {r.n_steps} steps: "
                  f"the instance would never step (expected 1 <= rate <= {r.n_steps})")
        if r.supplied is not None and name in r.supplied:
            loaded[name] = tuple(r.supplied[name])
            r.fmu_paths[name] = None
            continue
        where = (inst.fmu, str(inst.fmu_path))
        path = paths.get(where) or _fmu_path(r, inst)   # a bad one: named per instance
        paths[where] = path
        if path is None:
            r.failed.add(name)
            continue
        try:
            if path not in described:
                described[path] = (model_description(path), optional_inputs(path),
                                   substep_limits(path))
            md, optional, limits = described[path]
            loaded[name] = variables_from_model_description(md, name, optional, limits)
        except FmuFileError as e:
            for p in e.problems:
                r.err(f"{base}.fmu", f"{path}: {p.key}: {p.message}")
            r.failed.add(name)
            continue
        r.fmu_paths[name] = path
    r.index = VariableIndex(loaded)


def _check_connections(r: _Resolution) -> None:
    """Causality, type, unit of both ends; one connection per input; the links."""
    position = {n: i for i, n in enumerate(r.system.instances)}
    for i, c in enumerate(r.system.connections):
        base = c.key or f"connections[{i}]"
        kf, kt = f"{base}.from", f"{base}.to"
        src = r.variable(c.source, kf, "source")
        dst = r.variable(c.target, kt, "target")
        good = src is not None and dst is not None
        for attr in ("gain", "offset"):
            val = getattr(c, attr)
            if not (is_number(val) and math.isfinite(val)):
                r.err(f"{base}.{attr}", f"expected a finite number, got {val!r}")
                good = False
        if src is not None and src.causality not in ("output", "parameter",
                                                     "calculatedParameter"):
            r.err(kf, f"'{c.source}' has causality {src.causality}; a connection source must "
                  "be an output (or a parameter)")
            good = False
        if dst is not None:
            if dst.causality != "input":
                what = "output-to-output connection: " if dst.causality == "output" else ""
                r.err(kt, f"{what}'{c.target}' has causality {dst.causality}; a connection "
                      "target must be an input")
                good = False
            elif c.target in r.connected:
                first = r.system.connections[r.connected[c.target]]
                r.err(kt, f"input '{c.target}' is already connected by "
                      f"{first.key or f'connections[{r.connected[c.target]}]'}; an input "
                      "takes one connection")
                good = False
            else:
                r.connected[c.target] = i
        if src is not None and dst is not None:
            if src.type != dst.type:
                r.err(kt, f"type mismatch: '{c.source}' is {src.type}, '{c.target}' is "
                      f"{dst.type}")
                good = False
            elif src.type != "Real":
                r.err(kt, f"'{c.target}' is {dst.type}; only Real variables can be connected")
                good = False
            if src.unit and dst.unit and src.unit != dst.unit:
                if c.gain == 1 and c.offset == 0:
                    r.err(kt, f"unit mismatch: '{c.source}' is in {src.unit!r}, '{c.target}' "
                          f"in {dst.unit!r} (set gain/offset to convert)")
                    good = False
                else:
                    r.warn(kt, f"units differ ({src.unit!r} -> {dst.unit!r}); gain "
                           f"{c.gain!r} and offset {c.offset!r} are assumed to convert them")
        if good:
            r.links.append(Link(position[src.instance], src.value_reference,
                                position[dst.instance], dst.value_reference,
                                float(c.gain), float(c.offset), src.name, dst.name))


def _check_parameters(r: _Resolution) -> None:
    """Every start value fits its variable; the start-value plan."""
    for name, inst in r.system.instances.items():
        if name not in r.index.instances:
            continue
        variables = r.index.of(name)
        plan = []
        for pname, value in inst.parameters.items():
            origin = inst.origin(pname, r.file)
            var = variables.get(pname)
            if var is None:
                every = origin.key.startswith("--set ") and ":" not in origin.key
                r.err(origin.key, f"instance '{name}' has no variable '{pname}'"
                      + _suggest(pname, variables)
                      + ("; --set VARIANT:INST.PARAM=VALUE sets a parameter in one variant "
                         "only" if every and r.system.variant_name is not None else ""),
                      origin.file)
                continue
            msg = value_problem(var, value, step=r.step_of(name))
            if msg:
                r.err(origin.key, msg, origin.file)
                continue
            if f"{name}.{pname}" in r.connected:
                r.warn(origin.key, f"input '{pname}' is connected; the connection overrides "
                       "this value from the first step on", origin.file)
            plan.append(StartValue(var, value, origin))
        r.start_values[name] = tuple(plan)
        _check_default_substeps(r, name, inst, variables)


def _check_default_substeps(r: _Resolution, name: str, inst: Instance,
                            variables: Mapping[str, Variable]) -> None:
    """A largest internal step left at its default must suit the instance's step too."""
    for var in variables.values():
        if var.max_substeps is not None and var.name not in inst.parameters:
            msg = substep_problem(var, var.start, r.step_of(name))
            if msg:
                r.err(inst.table_key, f"{msg} (its default; set {var.name})")


def _check_events(r: _Resolution) -> None:
    """Event times in the horizon; targets settable during the run."""
    sim = r.system.simulation
    horizon_known = "simulation" not in r.incomplete and r.n_steps is not None
    for i, ev in enumerate(r.system.events):
        base = ev.key or f"events[{i}]"
        good = True
        if horizon_known and not sim.start <= ev.time <= sim.stop:
            r.err(f"{base}.time", f"event time {ev.time!r} s is outside the simulation "
                  f"[{sim.start!r}, {sim.stop!r}] s")
            good = False
        var = r.variable(ev.target, f"{base}.set", "event target")
        if var is None:
            continue
        r.event_targets.add(ev.target)
        msg = value_problem(var, ev.value, during_run=True, step=r.step_of(var.instance))
        if msg:
            r.err(f"{base}.set" if not var.tunable else f"{base}.value", msg)
            continue
        if ev.target in r.connected:
            r.warn(f"{base}.set", f"input '{ev.target}' is connected; the connection "
                   "overwrites the event's value at the same step")
        if good:
            r.events.append(ResolvedEvent(float(ev.time), var, ev.value))


def _check_unconnected_inputs(r: _Resolution) -> None:
    """An input nobody sets keeps its start value: a warning, an error with ``strict``."""
    if {"connections", "events"} & set(r.incomplete):
        return  # a connection or event that failed to parse would be reported twice
    for name in r.index.instances:
        params = r.system.instances[name].parameters
        for var in r.index.of(name).values():
            q = var.qualified
            if (var.causality == "input" and not var.optional and q not in r.connected
                    and var.name not in params and q not in r.event_targets):
                msg = (f"input '{var.name}' is not connected and not set by parameters or "
                       f"events; it keeps its start value {var.start!r}")
                (r.err if r.strict else r.warn)(r.system.instances[name].table_key, msg)


def _check_record(r: _Resolution) -> None:
    """Patterns match something; the interval fits the grid; the recording fits memory."""
    system = r.system
    keys = system.record.keys
    declared = list(system.instances) + sorted(r.failed)
    for i, pattern in enumerate(system.record.variables):
        if pattern == "time":
            continue
        key = keys[i] if i < len(keys) else f"record.variables[{i}]"
        head = pattern.partition(".")[0]
        if not declared:
            break   # no instance at all: that is reported where they are declared
        if not any(fnmatchcase(n, head) for n in declared):
            r.err(key, f"{pattern!r} matches no instance; instances: "
                  f"{', '.join(declared) or '(none)'}")
            continue
        if not r.index.match(pattern):
            if r.failed and any(fnmatchcase(n, head) for n in r.failed):
                continue  # may match the unreadable FMU; its error is already reported
            extra = ""
            if r.index.match(pattern, types=None):
                extra = " (it matches only String variables, which are not recorded)"
            r.warn(key, f"pattern {pattern!r} matches no variable{extra}")
    r.recorded = select_variables(r.index, system.record.variables)
    if "simulation" in r.incomplete or r.n_steps is None:
        return
    sim, interval = system.simulation, system.record.interval
    if interval is None:
        r.every = 1
    else:
        if finite_number(interval) and interval > 0 and interval / sim.step > r.n_steps:
            r.err("record.interval", f"{interval!r} s is longer than the run "
                  f"({r.n_steps * sim.step!r} s); expected at most the run's length")
            return
        every = whole_steps(interval, sim.step) if finite_number(interval) else None
        if every is None:
            r.err("record.interval", f"expected a positive whole multiple of the step "
                  f"{sim.step!r} s, got {interval!r} s")
            return
        r.every = every
    _check_recording_size(r, len(r.recorded) + 1)


def _recording_bytes(n_steps: int, every: int, columns: int, instances: int) -> int:
    # The result array (float64 per column and row) and the recorder's schedule (one byte
    # per step and instance, plus the step indices it is computed from).
    rows = n_steps // every + 1
    return 8 * rows * columns + (n_steps + 1) * (instances + 1 + 16)


def _check_recording_size(r: _Resolution, columns: int) -> None:
    n, every = r.n_steps, r.every
    need = _recording_bytes(n, every, columns, len(r.system.instances))
    if need <= MAX_RECORDING_BYTES:
        return
    sim = r.system.simulation
    gib = need / 1024 ** 3
    limit = MAX_RECORDING_BYTES / 1024 ** 3
    rows = n // every + 1
    # The smallest interval whose rows fit, if the schedule alone fits at all.
    schedule = (n + 1) * (len(r.system.instances) + 1 + 16)
    hint = ""
    if schedule < MAX_RECORDING_BYTES:
        max_rows = max(1, (MAX_RECORDING_BYTES - schedule) // (8 * columns) - 1)
        factor = max(1, math.ceil(n / max_rows))
        hint = (f"; record fewer variables ([record] variables), or set [record] interval "
                f"to at least {factor * sim.step!r} s")
    else:
        hint = (f"; the run's {n} steps alone need more: use a larger step than "
                f"{sim.step!r} s")
    r.err("record" if schedule < MAX_RECORDING_BYTES else "simulation.step",
          f"recording {rows} rows of {columns} columns over {n} steps needs {gib:.3g} GiB, "
          f"more than the limit of {limit:g} GiB{hint}")


def _check_metrics(r: _Resolution) -> None:
    """Metrics and plot signals are recorded; the windows lie in the horizon."""
    m = r.system.metrics
    recorded = {v.qualified for v in r.recorded}
    signals = [(f"{e.key or f'metrics.errors[{i}]'}.{part}", getattr(e, part))
               for i, e in enumerate(m.errors) for part in ("reference", "measured")]
    signals += [(m.torque_keys[i] if i < len(m.torque_keys) else f"metrics.torques[{i}]", s)
                for i, s in enumerate(m.torques)]
    signals += [(k, s) for k, s in r.system.plots.signals()]
    for key, signal in signals:
        var = r.variable(signal, key, "plotted signal" if key.startswith("plots")
                         else "metric signal")
        if var is not None and signal not in recorded:
            r.err(key, f"{signal!r} is not recorded: add it (or a glob matching it) to "
                       "[record] variables")
    _check_window(r, m.window, "metrics.window")
    for i, e in enumerate(m.errors):
        _check_window(r, e.window, f"{e.key or f'metrics.errors[{i}]'}.window")


def _check_window(r: _Resolution, window, key: str) -> None:
    if window is None or "simulation" in r.incomplete or r.n_steps is None:
        return
    sim = r.system.simulation
    t0, t1 = window
    if not t0 < t1:
        r.err(key, f"expected t0 < t1, got [{t0!r}, {t1!r}]")
    elif t0 < sim.start or t1 > sim.stop:
        r.err(key, f"window [{t0!r}, {t1!r}] is outside the simulation [{sim.start!r}, "
                   f"{sim.stop!r}] s")


def _check_tune(r: _Resolution) -> None:
    """Tuned names are settable Real variables; bounds inside their declared range."""
    spec = r.system.tune
    if spec is None:
        r.err("tune", "a [tune] table is needed to tune")
        return
    if not spec.names and "tune" not in r.incomplete:
        (r.err if r.tuning_required else r.warn)(
            "tune.parameters", "a table of \"instance.parameter\" = [low, high] is needed "
                               "to tune")
    for name, (lo, hi) in zip(spec.names, spec.bounds):
        key = f"tune.parameters.{name}"
        var = r.variable(name, key, "tuned parameter")
        if var is None:
            continue
        if var.type != "Real" or not var.settable_before_start or var.causality != "parameter":
            r.err(key, f"'{var.name}' is a {var.type} {var.causality} ({var.variability}); "
                       "only Real parameters can be tuned (an input takes its value from "
                       "its connection, an output from the model)")
            continue
        if (var.min is not None and lo < var.min) or (var.max is not None and hi > var.max):
            r.warn(key, f"bounds [{lo!r}, {hi!r}] leave the declared range [{var.min}, "
                        f"{var.max}]; candidates outside it are penalised")
        msg = substep_problem(var, lo, r.step_of(var.instance))
        if msg:
            r.err(key, f"the lower bound: {msg}")
            continue
        r.tuned.append(var)
    _check_window(r, spec.window, "tune.window")
    if spec.ms_max is not None and r.system.margins is None:
        r.err("tune.ms_max", "the margin condition measures the loops at the operating "
                             "points of [margins], but the scenario has no [margins] table "
                             "(docs/scenario_format.md)")
    if spec.conditions == "sweep":
        if r.system.sweep is None:
            r.err("tune.conditions", "conditions = \"sweep\" scores candidates on the points "
                                     "of [sweep], but the scenario has no [sweep] table")
        else:
            both = sorted(set(spec.names) & set(r.system.sweep.names))
            if both:
                r.err("tune.conditions", f"{', '.join(both)} both tuned and swept: a "
                                         "condition would overwrite the candidate")


def _check_sweep(r: _Resolution, tuning: bool = False) -> None:
    """Swept names are settable parameters; every point's value (every Monte Carlo draw's
    support) is one they accept. Checked for the variants swept, and for the tuned system
    when ``[tune] conditions = "sweep"`` scores candidates on the points."""
    spec = r.system.sweep
    robust = tuning and r.system.tune is not None and r.system.tune.conditions == "sweep"
    if spec is None or (spec.variants and r.system.variant_name not in spec.variants
                        and not robust):
        return
    variables = {}
    for name in spec.names:
        var = r.variable(name, _sweep_key(spec, name), "swept parameter")
        if var is not None:
            msg = value_problem(var, var.start if var.start is not None else 0.0)
            if not var.settable_before_start:
                r.err(_sweep_key(spec, name), msg)
            else:
                variables[name] = var
    for name, values in spec.grid:
        var = variables.get(name)
        for i, value in enumerate(values if var is not None else ()):
            msg = value_problem(var, value, step=r.step_of(var.instance))
            if msg:
                r.err(f"{_sweep_key(spec, name)}[{i}]", msg)
    for i, (_, pairs) in enumerate(spec.points):
        for name, value in pairs:
            var = variables.get(name)
            msg = (value_problem(var, value, step=r.step_of(var.instance))
                   if var is not None else None)
            if msg:
                r.err(f"sweep.points[{i}].{toml_key(name)}", msg)
    for name, d in spec.distributions:
        var = variables.get(name)
        if var is None:
            continue
        key = _sweep_key(spec, name)
        if var.type != "Real":
            r.err(key, f"'{var.name}' is {var.type}: only Real parameters can be drawn")
            continue
        lo, hi = (d.a, d.b) if d.kind != "normal" else (d.lo, d.hi)
        low_ok = var.min is None or (lo is not None and lo >= var.min)
        high_ok = var.max is None or (hi is not None and hi <= var.max)
        if not (low_ok and high_ok):
            support = f"[{lo!r}, {hi!r}]" if lo is not None else "the whole real line"
            r.err(key, f"the draws' support {support} leaves the declared range "
                       f"[{var.min}, {var.max}] of '{var.name}'"
                       + ("; give bounds: [\"normal\", mean, sd, lo, hi]"
                          if d.kind == "normal" else ""))
        elif lo is not None:
            msg = substep_problem(var, lo, r.step_of(var.instance))
            if msg:
                r.err(key, f"the smallest draw: {msg}")


def _sweep_key(spec, name: str) -> str:
    table = "grid" if spec.grid else ("points" if spec.points else "distributions")
    return f"sweep.{table}.{toml_key(name)}"


def _check_loops(r: _Resolution) -> None:
    """Under Gauss-Seidel, name the connections that close a cycle (one-step delay)."""
    if r.system.simulation.algorithm != "gauss-seidel" or not r.links:
        return
    names = list(r.system.instances)
    by_link = {}
    for i, c in enumerate(r.system.connections):
        by_link[(c.source, c.target)] = c.key or f"connections[{i}]"
    for j in delayed_links(len(names), r.links):
        ln = r.links[j]
        source = f"{names[ln.source]}.{ln.source_name}"
        target = f"{names[ln.target]}.{ln.target_name}"
        key = by_link.get((source, target), "connections")
        r.warn(key, f"'{source}' -> '{target}' closes a loop of the connection graph: under "
                    "Gauss-Seidel it carries the value of the previous macro step (a one-step "
                    "delay), like every connection under Jacobi")


def resolve(system: System, *, strict: bool = False,
            variables: Mapping[str, Sequence[Variable]] | None = None,
            tuning: bool = False, incomplete: Collection[str] = (),
            failed: Collection[str] = (),
            build: Callable[[str], Path] | None = ensure_built,
            tuning_required: bool = True) -> ResolvedSystem:
    """Check a system against its FMUs and resolve every name.

    Parameters
    ----------
    system : System
        The description (with a variant applied, if any).
    strict : bool
        Report unconnected inputs as errors instead of warnings.
    variables : Mapping[str, Sequence[Variable]], optional
        Variables of some instances, used instead of reading their FMU files (the test
        kit's pure-Python slaves).
    tuning : bool
        Also check ``[tune]`` and resolve the tuned parameters.
    incomplete : collection of str
        Sections that could not be read in full (``"simulation"``, ``"connections"``,
        ``"events"``, ``"metrics"``, ``"tune"``), whose problems are already reported:
        the checks that need them are skipped, so nothing is reported twice.
    failed : collection of str
        Instances whose table could not be read (already reported).
    build : callable or None
        Builds a built-in FMU by name (default :func:`cam_cosim.fmi.fmu_build.ensure_built`).
    tuning_required : bool
        With ``tuning``: a ``[tune]`` table without parameters is an error (else a warning,
        as when ``check`` looks at a scenario that is not being tuned).

    Returns
    -------
    ResolvedSystem

    Raises
    ------
    ScenarioError
        With every problem found (and the warnings as its ``warnings`` attribute).
    """
    r = _Resolution(system, strict, frozenset(incomplete), set(failed), variables, build,
                    tuning_required)
    _check_names(r)
    _check_simulation(r)
    _check_instances(r)
    _check_connections(r)
    _check_parameters(r)
    _check_events(r)
    _check_unconnected_inputs(r)
    _check_record(r)
    _check_metrics(r)
    _check_sweep(r, tuning)
    if tuning:
        _check_tune(r)
    if not r.errors:
        _check_loops(r)
    if r.errors or r.n_steps is None or r.every is None:
        # Without errors here, the simulation section was incomplete: its problems are the
        # caller's (see `incomplete`).
        error = ScenarioError(r.errors)
        error.warnings = list(r.warnings)
        raise error
    return ResolvedSystem(
        system=system, fmu_paths=dict(r.fmu_paths), index=r.index, links=tuple(r.links),
        recorded=tuple(r.recorded), events=tuple(r.events), start_values=dict(r.start_values),
        n_steps=r.n_steps, record_every=r.every, tuned=tuple(r.tuned),
        warnings=tuple(r.warnings))


def check_values(index: VariableIndex, values: Mapping[str, object], file: str,
                 key_prefix: str = "",
                 steps: Mapping[str, float] | None = None) -> list[Problem]:
    """Check ``{"instance.variable": value}`` settings given to one run (e.g. a candidate).

    Parameters
    ----------
    index : VariableIndex
    values : Mapping[str, object]
        Qualified names to values.
    file : str
        File name for the problems (e.g. ``"<run parameters>"``).
    key_prefix : str
        Prefix for the problem keys.
    steps : mapping, optional
        Instance -> its communication step (s), for the substep limit
        (:func:`cam_cosim.scenario.variables.substep_problem`).

    Returns
    -------
    list of Problem
    """
    problems = []
    for qname, value in values.items():
        key = f"{key_prefix}{qname}"
        parts = split_name(qname)
        if parts is None:
            problems.append(Problem(file, key, "expected 'instance.variable'"))
            continue
        if parts[0] not in index.instances:
            problems.append(Problem(file, key, f"no instance named '{parts[0]}'"
                                    + _suggest(parts[0], index.instances)))
            continue
        var = index.find(qname)
        if var is None:
            problems.append(Problem(file, key, f"instance '{parts[0]}' has no variable "
                                    f"'{parts[1]}'" + _suggest(parts[1], index.of(parts[0]))))
            continue
        msg = value_problem(var, value, step=(steps or {}).get(parts[0]))
        if msg:
            problems.append(Problem(file, key, msg))
    return problems


# --------------------------------------------------------------------------- scenarios


def _tagged(ident: tuple[str, str, str], where: list, n_checked: int) -> Problem:
    """One problem, naming the variants it occurs in unless every checked system has it."""
    file, key, message = ident
    # A key of a variant's own table names the variant already.
    if None in where or len(set(where)) >= n_checked or key.startswith("compare."):
        return Problem(file, key, message)
    names = ", ".join(f"'{v}'" for v in dict.fromkeys(where))
    plural = "s" if len(set(where)) > 1 else ""
    return Problem(file, key, f"(variant{plural} {names}) {message}")


def resolve_scenario(system: System, *, select: Sequence[str] | None = None,
                     run: bool = True, tuning: bool | None = False, strict: bool = False,
                     problems: Sequence[Problem] = (), incomplete: Collection[str] = (),
                     failed: Mapping[str | None, Collection[str]] | None = None,
                     build: Callable[[str], Path] | None = ensure_built,
                     variables: Callable[[Instance], Sequence[Variable] | None] | None = None
                     ) -> Scenario:
    """Resolve what a scenario is used for, reporting every problem at once.

    Parameters
    ----------
    system : System
        The description, base and variants.
    select : sequence of str, optional
        Resolve only these variants (``--variant``); default all.
    run : bool
        Resolve the variants that ``run`` runs (the ``[compare]`` variants, or the base
        system when there are none).
    tuning : bool or None
        Resolve the system ``[tune]`` tunes, with the tuning checks; None: if the scenario
        has a ``[tune]`` table.
    strict : bool
        Unconnected inputs are errors.
    problems : sequence of Problem
        Problems already found while reading the description (reported with these).
    incomplete, failed
        What could not be read (see :func:`resolve`; ``"document"``: nothing could);
        ``failed`` maps a variant name (None for the base system) to its unreadable
        instances.
    build : callable or None
        Builds built-in FMUs.
    variables : callable, optional
        ``variables(instance)`` gives an instance's variables instead of its FMU file (None
        for "read the file"); the test kit's pure-Python models use it.

    Returns
    -------
    Scenario

    Raises
    ------
    UsageError
        If a selected variant does not exist.
    ScenarioError
        With every problem of the description and of every resolved system.
    """
    required = tuning is True
    if tuning is None:
        tuning = system.tune is not None
    if build is not None:
        build = functools.lru_cache(maxsize=None)(build)   # each built-in once per scenario
    failed = dict(failed or {})
    base_failed = set(failed.get(None, ()))
    unknown = [Problem("command line", "--variant",
                       f"unknown variant {n!r}; expected one of "
                       + (", ".join(system.variants) or "none (the scenario has no "
                                                         "[compare] variants)"))
               for n in (select or ()) if n not in system.variants]
    if unknown and not problems:
        raise UsageError(unknown)
    problems = list(problems) + unknown
    jobs: list[tuple[str | None, str, System, bool]] = []
    if "document" in incomplete:
        raise ScenarioError(problems)   # the file could not be read: nothing to resolve
    if run:
        for variant in system.runnable(select):
            sub = system.with_variant(variant) if system.variants else system
            jobs.append((variant.name, variant.label or variant.name, sub, False))
    robust_variants = (system.tune.conditions if system.tune is not None
                       and isinstance(system.tune.conditions, tuple) else ())
    if tuning and robust_variants:
        # Robust tuning over variants: each listed system is resolved and checked for tuning.
        for name in robust_variants:
            if name in system.variants:
                jobs.append((name, name, system.with_variant(name), True))
    elif tuning and system.tune is not None and system.tune.variant in system.variants:
        name = system.tune.variant
        jobs.append((name, name, system.with_variant(name), True))
    elif tuning:
        jobs.append((None, "base", system, True))

    found: tuple[dict, dict] = ({}, {})   # problem identity -> where it occurs
    resolved: dict[str, ResolvedSystem] = {}
    labels: dict[str, str] = {}
    tune_target = None
    tuning_variants: dict[str, ResolvedSystem] = {}
    n_checked = len({name for name, _, _, _ in jobs}) or 1
    for name, label, sub, for_tuning in jobs:
        where = None if not system.variants else name
        sub_failed = base_failed | set(failed.get(name, ()))
        supplied = None
        if variables is not None:
            supplied = {n: v for n, inst in sub.instances.items()
                        for v in [variables(inst)] if v is not None}
        try:
            rs = resolve(sub, strict=strict, tuning=for_tuning, incomplete=incomplete,
                         failed=sub_failed, build=build, variables=supplied,
                         tuning_required=required)
        except ScenarioError as e:
            for prob in e.problems:
                found[0].setdefault((prob.file, prob.key, prob.message), []).append(where)
            for prob in getattr(e, "warnings", ()):
                found[1].setdefault((prob.file, prob.key, prob.message), []).append(where)
            continue
        for prob in rs.warnings:
            found[1].setdefault((prob.file, prob.key, prob.message), []).append(where)
        if for_tuning:
            tune_target = tune_target or rs
            if robust_variants:
                tuning_variants[name] = rs
        else:
            resolved[name if system.variants else "base"] = rs
            # Labels are printed (tables, progress lines, legends): no control characters.
            labels[name if system.variants else "base"] = printable(clip(label))
    errors, warnings = ([_tagged(ident, names, n_checked) for ident, names in table.items()]
                        for table in found)
    all_errors = list(problems) + [e for e in errors if e not in problems]
    if all_errors:
        error = ScenarioError(all_errors)
        error.warnings = warnings
        raise error
    return Scenario(system=system, variants=resolved, labels=labels, tuning=tune_target,
                    warnings=tuple(warnings), tuning_variants=tuning_variants)
