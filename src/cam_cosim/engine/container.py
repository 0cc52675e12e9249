"""The whole system as one FMU: a scenario's variant as an FMI 2.0 co-simulation container.

:func:`export_container` (``cam-cosim export SCENARIO --variant NAME --container -o
system.fmu``) builds, with the FMU Manipulation Toolbox (PyPI ``fmu-manipulation-toolbox``,
its Python API, the tested versions in :data:`TOOLBOX_REQUIREMENT`), one co-simulation FMU
that holds every FMU of the variant and runs them as our Jacobi master does, bit for bit, in
any FMI 2.0 importer (FMPy's ``simulate_fmu``, Simulink's FMU block, Dymola, OpenModelica).
Native FMUs only: a container of pythonfmu FMUs would need the host's Python.

What the container holds
------------------------
* every instance, embedded under its scenario name (``arm.fmu``), with a start value for
  every parameter and start value the resolved scenario sets;
* every connection (a link of the toolbox; links carry values unchanged, so a connection with
  a gain or an offset is refused);
* as the container's **outputs**, named ``instance.variable``, the ``[record]`` variables: an
  output as itself, a connected input as the output that feeds it;
* as its **inputs**, named ``instance.variable``, every input no connection feeds, at its
  start value (an importer may drive them; left alone they hold their start values, as in
  our master); they are listed as optional inputs in our vendor annotation;
* as its **parameters**, named ``instance.parameter``, every parameter of every instance, at
  the scenario's value (or the FMU's default): an importer may change them before the run;
* the default experiment (start, stop and step of the scenario), the scenario's name and
  ``[simulation] description`` in the model description, units, and under
  ``documentation/`` the toolbox's description (JSON), the variant's resolved scenario and
  the toolbox's licence (its runtime is in the FMU).

Scheduling, multi-rate and initialization
-----------------------------------------
The toolbox's *parallel* mode (one thread) is our Jacobi scheme: every FMU's inputs set,
all stepped, every output read, on the clock ``start + step * k``. An instance of ``rate =
r > 1`` goes into a sub-container of step multiplier ``r``; what that cannot reproduce
(a connection into rate ``r`` from a rate that is not a multiple of ``r``, a stop that is
not a whole number of every rate's steps) is refused. Each container's FMUs are ordered
(:func:`initialization_order`) so that the toolbox's initialization, which starts every
loop of links from zeros, matches ours (``Execution.initialization_values``). docs/other-tools.md (section 8) measures the modes and the orders,
and explains every message of the toolbox (:data:`KNOWN_MESSAGES`).

Units: times in seconds; values in the FMUs' own units.
"""

from __future__ import annotations

import json
import logging
import math
import re
import shutil
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Collection, Mapping, Sequence

from fmpy import platform as fmpy_platform, sharedLibraryExtension
from fmpy.validation import validate_fmu

from ..errors import BuildError, Problem, ScenarioError, UsageError
from ..fmi.fmu_catalog import parse_builtin
from ..fmi.fmu_files import (VENDOR_TOOL, base_unit_attributes, distinct_files, model_description,
                             unit_definitions)
from ..fmi.native_interface import fmu_set_of
from ..output.progress import stages
from ..safe_io import (check_export_output, command_inputs, export_target,
                       export_target_problem)
from ..scenario.links import components
from ..scenario.toml_writer import dump_scenario
from ..version import __version__
from .execution import Execution

if TYPE_CHECKING:
    from ..scenario.resolve import ResolvedSystem
    from ..scenario.variables import Variable

__all__ = ["export_container", "container_problems", "plan_container", "ContainerPlan",
           "ContainerExport", "initialization_order", "container_info",
           "TOOLBOX_REQUIREMENT", "KNOWN_MESSAGES", "CONTAINER_TOOL", "SCHEDULINGS",
           "EXPORT_STAGES"]

#: The toolbox versions the export is built and tested with (its runtime's initialization
#: rule, local variable names and ``ts_multiplier`` are what the export relies on).
TOOLBOX_REQUIREMENT = "fmu-manipulation-toolbox>=2.0,<2.1"
_TOOLBOX = "fmu-manipulation-toolbox"
_TESTED = ((2, 0), (2, 1))   # from (inclusive), to (exclusive)

#: What the toolbox logs while it builds our containers, and why each is harmless.
KNOWN_MESSAGES = {
    "loop": (re.compile(r"Loop of links through the embedded FMU '([^']*)': it is initialized "
                        r"without the values its inputs get from the loop\."),
             "the FMU that starts a loop is initialized with 0.0 on its inputs from the "
             "loop; the export orders the FMUs so that our master gives them 0.0 too, and "
             "says so where it cannot"),
    "ts_multiplier": (re.compile(r"Input 'Port ([^/']*)/container\.ts_multiplier' is not "
                                 r"connected"),
                      "a sub-container's step multiplier is set by its start value, which "
                      "the toolbox does not count as a connection"),
}

#: The toolbox's schedulings: ``(mt, sequential)`` flags of its description. Only
#: ``parallel`` is our Jacobi scheme bit for bit, and the fastest (docs/other-tools.md).
SCHEDULINGS = {"parallel": (False, False), "multithread": (True, False),
               "sequential": (False, True)}

_LOGGER = "fmu_manipulation_toolbox"
#: The vendor-annotation tool of our notes on a container (scenario, variant, levels).
CONTAINER_TOOL = f"{VENDOR_TOOL}.container"
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_LICENSE_FILES = ("licenses/LICENSE.txt", "LICENSE.txt", "LICENSE")
_TOOLBOX_HOME = "https://github.com/grouperenault/fmu_manipulation_toolbox"


# --------------------------------------------------------------------------- checks


def container_problems(resolved: ResolvedSystem) -> list[Problem]:
    """Why a resolved system cannot be one container FMU that runs as our master does.

    Every problem names the scenario key: a pythonfmu FMU (built-in ones together, at
    ``simulation.fmus``), an FMU without a binary for this platform or needing an execution
    tool, an algorithm other than Jacobi, the nanosecond time grid, any ``[[events]]``, a
    connection with a gain or an offset, a connection into a slower instance from one whose
    rate is not a multiple of its rate, a stop time that is not a whole number of an
    instance's steps, an instance name that is not an identifier.
    """
    system = resolved.system
    file, sim = system.file, system.simulation
    problems: list[Problem] = []
    python_builtins = []
    for name, inst in system.instances.items():
        key = f"{inst.table_key}.fmu"
        if not _IDENTIFIER.match(name) or name.lower() == "container":
            problems.append(Problem(file, inst.table_key, f"instance name {name!r}: a container "
                                    "names its FMUs after their instances, which must be "
                                    "identifiers (letters, digits, '_') other than "
                                    "'container' (the toolbox's own variables are "
                                    "container.*)"))
        path = resolved.fmu_paths.get(name)
        if path is None:
            problems.append(Problem(file, key, "no FMU file: a container holds FMU files"))
            continue
        md = model_description(path)
        if fmu_set_of(md) == "pythonfmu":
            builtin = parse_builtin(inst.fmu)
            if builtin is not None and builtin[0] == "pythonfmu":
                python_builtins.append(name)
            else:
                problems.append(Problem(file, key, f"{Path(path).name} is a pythonfmu FMU: a "
                                        "container of Python FMUs needs the host's Python "
                                        "(cam-cosim host-env), which a container cannot "
                                        "carry; use a compiled FMU"))
            continue
        if md.coSimulation.needsExecutionTool:
            problems.append(Problem(file, key, f"{Path(path).name} needs an execution tool: "
                                    "a container can only hold self-contained FMUs"))
        binary = f"binaries/{fmpy_platform}/{md.coSimulation.modelIdentifier}" \
                 f"{sharedLibraryExtension}"
        with zipfile.ZipFile(path) as zf:
            if binary not in zf.namelist():
                problems.append(Problem(file, key, f"{Path(path).name} has no {binary}: the "
                                        "container would not run on this platform"))
    if python_builtins:
        problems.append(Problem(file, "simulation.fmus", "the built-in FMUs of "
                                + ", ".join(python_builtins) + " are the pythonfmu set: a "
                                "container of Python FMUs needs the host's Python, which a "
                                "container cannot carry; export their native twins with "
                                "--fmus native (the same results, bit for bit)"))
    if sim.algorithm != "jacobi":
        problems.append(Problem(file, "simulation.algorithm", f"{sim.algorithm!r}: the "
                                "container runs the Jacobi scheme (the toolbox's parallel "
                                "mode); export with algorithm = \"jacobi\""))
    if sim.time_grid != "float":
        problems.append(Problem(file, "simulation.time_grid", f"{sim.time_grid!r}: the "
                                "container's clock is start + step * k (time_grid = "
                                "\"float\")"))
    for i, event in enumerate(system.events):
        problems.append(Problem(file, event.key or f"events[{i}]", f"{event.target} at "
                                f"{event.time!r} s: a container FMU has no scenario events "
                                "(its unconnected inputs and parameters are its own: an "
                                "importer may drive them); remove the event to export"))
    rate = {n: i.rate for n, i in system.instances.items()}
    for i, c in enumerate(system.connections):
        key = c.key or f"connections[{i}]"
        if c.gain != 1.0 or c.offset != 0.0:
            problems.append(Problem(file, key, f"{c.source} -> {c.target} with gain "
                                    f"{c.gain!r} and offset {c.offset!r}: the toolbox's "
                                    "links carry values unchanged"))
        a, b = c.source.split(".", 1)[0], c.target.split(".", 1)[0]
        if rate.get(b, 1) > 1 and rate.get(a, 1) % rate[b] != 0:
            problems.append(Problem(file, key, f"{c.source} (rate {rate.get(a, 1)}) feeds "
                                    f"{c.target} (rate {rate[b]}): in the container an "
                                    f"instance of rate {rate[b]} takes each step with the "
                                    "inputs of the last base step of it (our master: of the "
                                    "first), and this source can change in between; give "
                                    f"{a} a rate that is a multiple of {rate[b]}, or {b} "
                                    "rate 1"))
    for name, inst in system.instances.items():
        if inst.rate > 1 and resolved.n_steps % inst.rate:
            problems.append(Problem(file, f"{inst.table_key}.rate", f"{resolved.n_steps} base "
                                    f"steps are not a whole number of steps of rate "
                                    f"{inst.rate}: our master shortens the last one, a "
                                    "container cannot"))
    return problems


# --------------------------------------------------------------------------- initialization


def _sweep(order: Sequence[str], edges: Sequence[tuple[str, str, str]]) -> list[str]:
    """The target inputs that the toolbox's initialization gives 0.0, for a ranking.

    The rule (FMU Manipulation Toolbox 2.0, ``FMUContainer.initialization_order``, as its
    documentation states it): the FMUs are taken in a topological order of the links, the
    lowest rank first among those whose sources are all done; when none is, a loop is cut
    before the lowest rank left. Each FMU taken gets its inputs from the links: the values of
    the sources already taken, 0.0 from the others.
    """
    rank = {n: i for i, n in enumerate(order)}
    sources: dict[str, set[str]] = {n: set() for n in order}
    for a, b, _ in edges:
        if a != b:
            sources[b].add(a)
    done: set[str] = set()
    zeroed: list[str] = []
    while len(done) < len(order):
        left = [n for n in order if n not in done]
        ready = [n for n in left if sources[n] <= done]
        node = min(ready or left, key=rank.__getitem__)
        # (a link of an FMU to itself too: its own output is not read yet)
        zeroed.extend(t for a, b, t in edges if b == node and a not in done)
        done.add(node)
    return zeroed


def _components(nodes: Sequence[str], edges: Sequence[tuple[str, str, str]]) -> list[list[str]]:
    """Strongly connected components of the link graph, sources first (ties: node order)."""
    index = {n: i for i, n in enumerate(nodes)}
    return [[nodes[i] for i in comp]
            for comp in components(len(nodes), [(index[a], index[b]) for a, b, _ in edges])]


def initialization_order(nodes: Sequence[str], first: Collection[str],
                         edges: Sequence[tuple[str, str, str]],
                         values: Mapping[str, float]) -> tuple[list[str], list[str]]:
    """The configuration order of one container's FMUs that initializes them as ours does.

    Parameters
    ----------
    nodes : sequence of str
        The container's FMUs (instances and sub-containers), in scenario order.
    first : collection of str
        Those the toolbox ranks before the others whatever the order (its sub-containers).
    edges : sequence of tuple(str, str, str)
        ``(source node, target node, target input)`` per link.
    values : Mapping[str, float]
        What our master gives each target input before ``fmi2ExitInitializationMode``.

    Returns
    -------
    order : list of str
        ``first`` then the others, sources before their targets, each loop starting with
        the first of its FMUs (in scenario order) whose inputs from the loop our master
        gives +0.0 -- what the toolbox's runtime gives them (:func:`_sweep`).
    differing : list of str
        The target inputs that still get 0.0 in the container and not in our master (empty
        when the initialization is the same).
    """
    position = {n: i for i, n in enumerate(nodes)}
    comps = _components(nodes, edges)
    comp_of = {n: i for i, comp in enumerate(comps) for n in comp}
    cut: dict[int, str] = {}

    def ranking() -> list[str]:
        def key(n):
            i = comp_of[n]
            return (n not in first, i, n != cut.get(i), position[n])
        return sorted(nodes, key=key)

    def differing(order, upto) -> list[str]:
        zeroed = _sweep(order, edges)
        node_of = {t: b for _, b, t in edges}
        return [t for t in zeroed if comp_of[node_of[t]] <= upto
                and not (values.get(t, 0.0) == 0.0 and math.copysign(1.0, values.get(t, 0.0))
                         > 0)]

    for i, comp in enumerate(comps):
        if len(comp) < 2:
            continue
        best = None
        for candidate in comp:
            cut[i] = candidate
            found = differing(ranking(), i)
            if best is None or len(found) < len(best[1]):
                best = (candidate, found)
            if not found:
                break
        cut[i] = best[0]
    order = ranking()
    return order, differing(order, len(comps))


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class ContainerPlan:
    """What the container will hold: the toolbox's description and our names.

    Attributes
    ----------
    description : dict
        The toolbox's JSON description (``Assembly.read_json``'s format): the container, its
        sub-containers under ``container``, their FMUs in configuration order.
    fmu_files : Mapping[str, Path]
        File name (as the description's ``path`` gives it) -> the FMU to copy there.
    variables : Mapping[str, Variable]
        Each container variable ``instance.variable`` (output, input or parameter) -> the
        embedded variable it is (for an output fed by a connection to a recorded input: the
        recorded input).
    outputs, inputs, parameters : tuple of str
        The container's variables by causality, in description order.
    links : Mapping[str, str]
        The toolbox's name of each local variable of the container (``arm.q1``,
        ``rate_10.out.ref1.q_ref``) -> ours, ``link.SOURCE`` (the toolbox names links
        after their source, which is what our outputs are named).
    levels : tuple of tuple(int, tuple of str)
        ``(rate, instances)`` of the container (rate 1) and of each sub-container.
    differing : tuple of str
        Inputs the container's initialization gives 0.0 where our master does not.
    scheduling : str
        One of :data:`SCHEDULINGS`.
    link_prefix : str
        What the local variables' names start with (``link``, unless an instance has that
        name).
    unexposed : tuple of str
        ``[record]`` variables the container cannot show (not an output, an input or a
        parameter).
    """

    description: dict
    fmu_files: Mapping[str, Path]
    variables: Mapping[str, "Variable"]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    links: Mapping[str, str]
    levels: tuple[tuple[int, tuple[str, ...]], ...]
    differing: tuple[str, ...] = ()
    unexposed: tuple[str, ...] = ()
    scheduling: str = "parallel"
    link_prefix: str = "link"


def _text(var: "Variable", value) -> str:
    """A start value as the toolbox reads it (a float to the last bit)."""
    if var.type == "Real":
        return repr(float(value))
    if var.type == "Boolean":
        return "true" if value else "false"
    if var.type in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def _free_name(base: str, taken: Collection[str]) -> str:
    """``base``, or ``base_`` ... when an instance already has that name (any case)."""
    lowered = {t.lower() for t in taken}
    name = base
    while name.lower() in lowered:
        name += "_"
    return name


def plan_container(resolved: ResolvedSystem, init_values: Mapping[str, float],
                   identifier: str, *, scheduling: str = "parallel",
                   order: Callable = initialization_order) -> ContainerPlan:
    """The container of a checked system (see :func:`container_problems`).

    Parameters
    ----------
    resolved : ResolvedSystem
    init_values : Mapping[str, float]
        :meth:`~cam_cosim.engine.execution.Execution.initialization_values` of the system.
    identifier : str
        The container's model identifier (a C identifier).
    scheduling : str
        One of :data:`SCHEDULINGS` (default ``"parallel"``, our Jacobi scheme).
    order : callable
        :func:`initialization_order` or a stand-in with its signature (to measure what the
        order changes).

    Returns
    -------
    ContainerPlan
    """
    if scheduling not in SCHEDULINGS:
        raise UsageError.single("scheduling", f"expected one of {', '.join(SCHEDULINGS)}, "
                                f"got {scheduling!r}")
    mt, sequential = SCHEDULINGS[scheduling]
    system = resolved.system
    names = list(system.instances)
    rate = {n: system.instances[n].rate for n in names}
    sub = {r: f"{_free_name(f'rate_{r}', names)}.fmu"
           for r in dict.fromkeys(rate[n] for n in names if rate[n] > 1)}
    out_prefix, link_prefix = _free_name("out", names), _free_name("link", names)
    level_of = {n: None if rate[n] == 1 else sub[rate[n]] for n in names}
    file_of, files = distinct_files({n: resolved.fmu_paths[n] for n in names})
    levels: dict[str | None, dict[str, list]] = {
        lv: {k: [] for k in ("input", "output", "link", "start", "drop")}
        for lv in (None, *sub.values())}
    edges: dict[str | None, list[tuple[str, str, str]]] = {lv: [] for lv in levels}

    def node(n: str) -> str:
        """What holds instance ``n`` in the container itself."""
        return f"{n}.fmu" if level_of[n] is None else level_of[n]

    def port_out(n: str, v: str) -> str:
        """The container's port of output ``n.v`` (a sub-container's, exposed once)."""
        lv = level_of[n]
        if lv is None:
            return v
        entry = [f"{n}.fmu", v, f"{out_prefix}.{n}.{v}"]
        if entry not in levels[lv]["output"]:
            levels[lv]["output"].append(entry)
        return entry[2]

    def port_in(n: str, v: str) -> str:
        """The container's port of input (or parameter) ``n.v``."""
        lv = level_of[n]
        if lv is None:
            return v
        levels[lv]["input"].append([f"{n}.{v}", f"{n}.fmu", v])
        return f"{n}.{v}"

    source_of = {c.target: c.source for c in system.connections}
    for c in system.connections:
        (a, x), (b, y) = c.source.split(".", 1), c.target.split(".", 1)
        if level_of[a] == level_of[b]:
            lv = level_of[a]
            levels[lv]["link"].append([f"{a}.fmu", x, f"{b}.fmu", y])
            edges[lv].append((f"{a}.fmu", f"{b}.fmu", c.target))
        else:
            levels[None]["link"].append([node(a), port_out(a, x), node(b), port_in(b, y)])
            edges[None].append((node(a), node(b), c.target))

    variables: dict[str, Variable] = {}
    outputs, inputs, parameters, unexposed = [], [], [], []
    used = set(source_of.values())
    for v in resolved.recorded:
        if v.causality in ("output", "local"):
            source = v
        elif v.causality == "input" and v.qualified in source_of:
            source = resolved.index.variable(source_of[v.qualified])
        else:
            if v.causality not in ("input", "parameter"):
                unexposed.append(v.qualified)
            continue   # an unconnected input or a parameter: exposed as such below
        used.add(source.qualified)
        levels[None]["output"].append([node(source.instance),
                                       port_out(source.instance, source.name), v.qualified])
        variables[v.qualified] = v
        outputs.append(v.qualified)
    for n in names:
        for var in resolved.index.of(n).values():
            q = var.qualified
            if var.causality == "parameter" or (var.causality == "input"
                                                and q not in source_of):
                levels[None]["input"].append([q, node(n), port_in(n, var.name)])
                variables[q] = var
                (parameters if var.causality == "parameter" else inputs).append(q)
            elif var.causality == "output" and q not in used:
                # Silences the toolbox's "Output ... is not connected": nothing reads it.
                levels[level_of[n]]["drop"].append([f"{n}.fmu", var.name])
        for sv in resolved.start_values.get(n, ()):
            levels[level_of[n]]["start"].append([f"{n}.fmu", sv.variable.name,
                                                 _text(sv.variable, sv.value)])
    for r, s in sub.items():
        levels[None]["start"].append([s, "container.ts_multiplier", str(r)])

    ordered: dict[str | None, list[str]] = {}
    differing: list[str] = []
    for lv in levels:
        nodes = ([*sub.values()] if lv is None else []) + [f"{n}.fmu" for n in names
                                                           if level_of[n] == lv]
        ordered[lv], found = order(
            nodes, set(sub.values()) if lv is None else (), edges[lv], init_values)
        differing.extend(found)

    def json_node(lv: str | None, name: str) -> dict:
        nd: dict = {"name": name, "mt": mt, "profiling": False, "sequential": sequential,
                    "auto_link": False, "auto_input": False, "auto_output": False,
                    "auto_parameter": False, "auto_local": False,
                    "step_size": system.simulation.step}
        if lv is not None:
            nd["ts_multiplier"] = True
        children = [m for m in ordered[lv] if m in levels]
        if children:
            nd["container"] = [json_node(m, m) for m in children]
        members = [m for m in ordered[lv] if m not in levels]
        nd["fmu"] = members
        nd["path"] = {m: file_of[m[:-4]] for m in members}
        nd.update({k: v for k, v in levels[lv].items() if v})
        return nd

    # The toolbox names the local variable of a link after its source: FMU id (the
    # lower-case stem) and port, which for our instances is what our outputs are named.
    links = {}
    for emb, port, _, _ in levels[None]["link"]:
        source = f"{emb[:-4]}.{port}" if emb in {f"{n}.fmu" for n in names} \
            else port[len(out_prefix) + 1:]
        links[f"{emb[:-4].lower()}.{port}"] = f"{link_prefix}.{source}"
    return ContainerPlan(
        description=json_node(None, f"{identifier}.fmu"), fmu_files=files,
        variables=variables, outputs=tuple(outputs), inputs=tuple(inputs),
        parameters=tuple(parameters), links=links,
        levels=((1, tuple(n for n in names if rate[n] == 1)),
                *((r, tuple(n for n in names if rate[n] == r)) for r in sub)),
        differing=tuple(differing), unexposed=tuple(unexposed), scheduling=scheduling,
        link_prefix=link_prefix)


# --------------------------------------------------------------------------- building


@dataclass
class ContainerExport:
    """The outcome of :func:`export_container`.

    Attributes
    ----------
    path : Path
        The container FMU.
    plan : ContainerPlan
    toolbox_version : str
    messages : list of tuple(str, str, str)
        What the toolbox logged at warning level or above: ``(level, message, why it is
        harmless)`` for those of :data:`KNOWN_MESSAGES`.
    warnings : list of str
        What the user should know: inputs initialized differently, ``[record]`` variables
        not shown, messages of the toolbox we do not know.
    """

    path: Path
    plan: ContainerPlan
    toolbox_version: str
    messages: list[tuple[str, str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def _toolbox():
    """``(version, Assembly, errors)`` of the installed toolbox, or a clear refusal."""
    try:
        version = metadata.version(_TOOLBOX)
    except metadata.PackageNotFoundError:
        raise UsageError.single("--container", "the container export needs the FMU "
                                "Manipulation Toolbox: pip install 'cam-cosim[container]' "
                                f"({TOOLBOX_REQUIREMENT})") from None
    found = re.match(r"(\d+)\.(\d+)", version)
    if found is None or not _TESTED[0] <= (int(found[1]), int(found[2])) < _TESTED[1]:
        raise UsageError.single("--container", f"{_TOOLBOX} {version} is installed; the "
                                f"container export is built and tested with "
                                f"{TOOLBOX_REQUIREMENT}: pip install '{TOOLBOX_REQUIREMENT}'")
    # An optional dependency (the container extra), imported only when a container is made.
    from fmu_manipulation_toolbox.assembly import Assembly, AssemblyError
    from fmu_manipulation_toolbox.container import FMUContainerError
    from fmu_manipulation_toolbox.operations import FMUError
    return version, Assembly, (AssemblyError, FMUContainerError, FMUError)


def _licence() -> str:
    """The toolbox's licence: its runtime is in the container, which must carry it."""
    dist = metadata.distribution(_TOOLBOX)
    for name in _LICENSE_FILES:
        text = dist.read_text(name)
        if text:
            return text
    licence = dist.metadata.get("License-Expression") or "BSD-2-Clause"
    return f"{_TOOLBOX} {dist.version}: {licence}, {_TOOLBOX_HOME}\n"


class _Collector(logging.Handler):
    """Keeps what the toolbox logs at warning level or above, instead of printing it."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def _classify(records) -> tuple[list[tuple[str, str, str]], list[str]]:
    messages, unknown = [], []
    for record in records:
        text = record.getMessage()
        why = next((why for pattern, why in KNOWN_MESSAGES.values() if pattern.fullmatch(text)),
                   None)
        if record.levelno >= logging.CRITICAL:
            raise BuildError(f"the FMU Manipulation Toolbox could not build the container: "
                             f"{text}")
        if why is None:
            unknown.append(f"fmu-manipulation-toolbox: {record.levelname.lower()}: {text}")
        else:
            messages.append((record.levelname, text, why))
    return messages, unknown


def _description(resolved: ResolvedSystem, label: str | None, plan: ContainerPlan,
                 version: str) -> str:
    system = resolved.system
    head = system.simulation.description or f"cam-cosim scenario {system.name}"
    variant = system.variant_name
    part = "" if variant in (None, "base") else \
        f" Variant {variant}" + (f": {label}." if label and label != variant else ".")
    n = sum(len(m) for _, m in plan.levels)
    return (f"{head.rstrip('.')}.{part} One FMU holding the scenario's {n} instances, "
            f"built by cam-cosim with the FMU Manipulation Toolbox {version}.")


def _unit_elements(resolved: ResolvedSystem, plan: ContainerPlan) -> ET.Element | None:
    used = {v.unit for v in plan.variables.values() if v.type == "Real" and v.unit}
    units = unit_definitions([p for p in resolved.fmu_paths.values() if p is not None], used)
    if not units:
        return None
    holder = ET.Element("UnitDefinitions")
    for name, unit in units.items():
        ET.SubElement(ET.SubElement(holder, "Unit", {"name": name}), "BaseUnit",
                      base_unit_attributes(unit))
    return holder


def _model_description(data: bytes, resolved: ResolvedSystem, plan: ContainerPlan,
                       label: str | None, version: str) -> bytes:
    """The toolbox's model description with our names, units, experiment and notes."""
    root = ET.fromstring(data)
    system, sim = resolved.system, resolved.system.simulation
    variant = system.variant_name
    root.set("modelName", system.name if variant in (None, "base")
             else f"{system.name} ({variant})")
    root.set("description", _description(resolved, label, plan, version))
    root.set("generationTool", f"cam-cosim {__version__} with FMUContainer-{version}")
    root.attrib.pop("author", None)   # the toolbox puts the login name there
    root.set("copyright", "cam-cosim FMUs: MIT licence; container runtime: FMU Manipulation "
                          "Toolbox, BSD-2-Clause (documentation/licenses)")
    root.set("license", "MIT (cam-cosim FMUs), BSD-2-Clause (FMU Manipulation Toolbox runtime)")
    experiment = root.find("DefaultExperiment")
    experiment.attrib.clear()
    experiment.attrib.update({"startTime": repr(sim.start), "stopTime": repr(sim.stop),
                              "stepSize": repr(sim.step)})
    variables = root.find("ModelVariables")
    seen: set[str] = set()
    for sv in variables.iter("ScalarVariable"):
        name = sv.get("name")
        var = plan.variables.get(name)
        if sv.get("causality") == "local":   # the container's locals are its links
            name, var = plan.links.get(name, f"{plan.link_prefix}.{name}"), None
            sv.set("name", name)
        real = sv.find("Real")
        if var is not None and real is not None and var.unit:
            real.set("unit", var.unit)
        if name in seen:
            raise BuildError(f"the container would have two variables named {name!r}")
        seen.add(name)
    children = list(root)
    units = _unit_elements(resolved, plan)
    if units is not None:
        root.insert(children.index(root.find("CoSimulation")) + 1, units)
    notes = ET.Element("VendorAnnotations")
    if plan.inputs:   # FMI 2.0 allows one element per tool: two tools
        ET.SubElement(ET.SubElement(notes, "Tool", {"name": VENDOR_TOOL}), "OptionalInputs",
                      {"names": " ".join(plan.inputs)})
    tool = ET.SubElement(notes, "Tool", {"name": CONTAINER_TOOL})
    ET.SubElement(tool, "Container", {
        "scenario": system.name, "variant": variant or "base",
        "source": system.source.name if system.source is not None else "",
        "toolbox": version, "scheduling": plan.scheduling,
        "levels": " ".join(f"{r}:{','.join(m)}" for r, m in plan.levels)})
    root.insert(list(root).index(experiment) + 1, notes)
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def _identifier(out: Path) -> str:
    """A model identifier (a C identifier) from the output file's name."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", out.stem) or "system"
    return name if _IDENTIFIER.match(name) else f"_{name}"


#: The stages of an export, as its progress bar names them.
EXPORT_STAGES = ("initialization", "assembly", "validation")


def export_container(resolved: ResolvedSystem, out, *, label: str | None = None,
                     scheduling: str = "parallel", order: Callable = initialization_order,
                     progress: bool = False) -> ContainerExport:
    """Write a resolved system (one variant) as one co-simulation FMU, a container.

    Parameters
    ----------
    resolved : ResolvedSystem
        Native (compiled) FMUs only; see :func:`container_problems`.
    out : path
        The ``.fmu`` file; written beside and renamed, so a failure leaves nothing.
    label : str, optional
        The variant's label, for the model description.
    scheduling : str
        One of :data:`SCHEDULINGS`; ``"parallel"`` (the default) is our Jacobi scheme, bit
        for bit; the others are there to be measured against it.
    order : callable
        How each container's FMUs are ordered (:func:`initialization_order`; a stand-in
        measures what it changes).
    progress : bool
        A bar over the :data:`EXPORT_STAGES` on a terminal
        (:func:`cam_cosim.output.progress.stages`).

    Returns
    -------
    ContainerExport

    Raises
    ------
    ScenarioError
        If the system cannot be a container (every reason, :func:`container_problems`).
    UsageError
        If ``out`` is not a ``.fmu`` in an existing folder, or the toolbox is missing or of
        an untested version.
    SimulationError
        If our initialization fails (it is run to order the container's FMUs), or the file
        cannot be written.
    BuildError
        If the toolbox fails, or the FMU it builds does not pass ``fmpy.validation``.
    """
    with stages(EXPORT_STAGES, "export --container", enabled=progress) as bar:
        return _export_container(resolved, out, label, scheduling, order, bar.start)


def _export_container(resolved: ResolvedSystem, out, label: str | None, scheduling: str,
                      order: Callable, stage: Callable[[str], None]) -> ContainerExport:
    """:func:`export_container`, saying each of its stages to ``stage``."""
    out = Path(out)
    problem = export_target_problem(out, ".fmu")
    if problem is not None:   # before the build: it takes a few seconds
        raise UsageError.single("--out", problem)
    inputs = command_inputs(resolved.system) + [p for p in resolved.fmu_paths.values() if p]
    check_export_output(out, inputs)   # never replaces its own input
    problems = container_problems(resolved)
    if problems:
        raise ScenarioError(problems)
    version, assembly, errors = _toolbox()
    stage("initialization")
    with Execution(resolved) as execution:
        init_values = execution.initialization_values()
    identifier = _identifier(out)
    plan = plan_container(resolved, init_values, identifier, scheduling=scheduling,
                          order=order)
    warnings = [f"{q}: the container's initialization gives it 0.0 (the first FMU of a loop "
                "of connections gets nothing from the loop), our master the value its "
                "source holds in initialization mode: the trajectories may differ"
                for q in plan.differing]
    warnings += [f"[record] {q}: neither an output, an input nor a parameter: the container "
                 "does not show it" for q in plan.unexposed]
    with tempfile.TemporaryDirectory(prefix="cam-cosim-container-") as tmp:
        work = Path(tmp)
        for name, path in plan.fmu_files.items():
            shutil.copyfile(path, work / name)
        description = work / f"{identifier}.json"
        description.write_text(json.dumps(plan.description, indent=2) + "\n")
        logger = logging.getLogger(_LOGGER)
        collector, propagate = _Collector(), logger.propagate
        logger.addHandler(collector)
        logger.propagate = False
        stage("assembly")
        try:
            assembly(description.name, fmu_directory=work).make_fmu()
        except errors as exc:
            raise BuildError(f"the FMU Manipulation Toolbox could not build the container: "
                             f"{getattr(exc, 'reason', exc)}") from None
        finally:
            logger.removeHandler(collector)
            logger.propagate = propagate
        messages, unknown = _classify(collector.records)
        warnings += unknown
        built = work / f"{identifier}.fmu"
        scenario = dump_scenario(resolved.system)
        with export_target(out, ".fmu", inputs=inputs) as target:
            with zipfile.ZipFile(built) as zin, \
                    zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
                for info in zin.infolist():
                    data = zin.read(info)
                    if info.filename == "modelDescription.xml":
                        data = _model_description(data, resolved, plan, label, version)
                    zout.writestr(info, data)
                zout.writestr("documentation/scenario.toml", scenario)
                zout.writestr("documentation/licenses/fmu-manipulation-toolbox.txt",
                              _licence())
            stage("validation")
            found = [str(p) for p in validate_fmu(str(target))]
            if found:
                raise BuildError("the container FMU does not pass fmpy.validation: "
                                 + "; ".join(found))
    return ContainerExport(out, plan, version, messages, warnings)


# --------------------------------------------------------------------------- reading


def container_info(path) -> dict[str, str] | None:
    """Our notes in a container FMU's model description (scenario, variant, toolbox,
    scheduling, levels ``rate:instance,instance ...``), or None for any other FMU."""
    model_description(path)   # checks the archive
    try:
        with zipfile.ZipFile(path) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (KeyError, ET.ParseError, zipfile.BadZipFile, OSError):
        return None
    for tool in root.iterfind("VendorAnnotations/Tool"):
        if tool.get("name") == CONTAINER_TOOL:
            element = tool.find("Container")
            if element is not None:
                return dict(element.attrib)
    return None
