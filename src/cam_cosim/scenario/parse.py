"""Read a TOML scenario into a :class:`~cam_cosim.scenario.system.System`, every problem
collected.

:func:`parse_scenario` checks the file on its own -- syntax, types, unknown or missing
keys (:data:`~cam_cosim.scenario.schema.SCHEMA`), dangling instance names -- with what it
extends merged in first (:mod:`cam_cosim.scenario.inherit`), and collects every problem,
each naming the file that wrote the key, the dotted key and the expected form. What needs
the FMUs or the time grid is checked once, by :func:`cam_cosim.scenario.resolve.resolve`;
:func:`cam_cosim.scenario.load.load_scenario` does both.

Nothing in a scenario is ever executed: values are data, paths are relative to the file
that wrote them, and command-line overrides (``--set``, which also reach ``[simulation]``
keys) are read as number, boolean or string. Where each value came from is kept with it.
Times are in seconds.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..errors import Problem, ScenarioError
from ..fmi.fmu_build import BUILTIN_FMUS, locate_fmu
from ..fmi.fmu_catalog import DEFAULT_FMU_SET, FMU_SETS, in_set, parse_builtin
from ..safe_io import input_file
from ..text import describe, did_you_mean
from .fields import (COMMAND_LINE, NAME, SIGNAL, Problems, array_of_tables, dotted,
                     finite_number, integer_of, integer_text_problem, is_number, number_of,
                     parameter_value, read_toml, signal_of,
                     string_of, table_of, too_large, window_of)
from .inherit import flatten
from .paper import Paper, parse_paper
from .schema import (ALGORITHMS, ERROR_METRICS, MAX_DESCRIPTION, OPTIMIZERS, TIME_GRIDS,
                     TORQUE_METRICS, expected, required)
from .ssp import SSP_SUFFIXES, read_ssp_document
from .studies import margins_table, sweep_table, tune_table
from .system import (TRAJECTORY_FIGURE, UNITS, Connection, ErrorSignal, Event, Instance,
                     Metrics, Origin, PlotGroup, Plots, Record, Simulation, System, Variant)

__all__ = ["parse_scenario", "read_scenario", "override_values", "ParsedScenario",
           "swapped_label"]

_INT_TEXT = re.compile(r"^[+-]?\d+$")
_FLOAT_TEXT = re.compile(r"^[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?$")

# Expected form of every key, per table (also the list of allowed keys): the schema's.
_TOP_KEYS = expected("")
_SIMULATION_KEYS = expected("simulation")
_INSTANCE_KEYS = expected("instances")
_CONNECTION_KEYS = expected("connections")
_RECORD_KEYS = expected("record")
_EVENT_KEYS = expected("events")
_METRICS_KEYS = expected("metrics")
_ERROR_SIGNAL_KEYS = expected("metrics.errors")
_PLOTS_KEYS = expected("plots")
_PLOT_GROUP_KEYS = expected("plots.groups")
_VARIANT_KEYS = expected("compare")


@dataclass
class ParsedScenario:
    """What reading a scenario file gave, problems included.

    Attributes
    ----------
    system : System
        Everything that could be read (parts with problems left out or at defaults).
    problems : list of Problem
    incomplete : set of str
        Sections that could not be read in full (see :func:`cam_cosim.scenario.resolve.resolve`).
    ssp_keys : dict or None
        For an SSP, the element each scenario key came from (see
        :func:`cam_cosim.scenario.ssp.ssp_problems`).
    failed : dict
        Per variant name (None for the base system), the instance tables that could not be
        read.
    chain : tuple of Path
        The scenarios this one extends, nearest first (``extends``).
    """

    system: System
    problems: list[Problem] = field(default_factory=list)
    incomplete: set[str] = field(default_factory=set)
    failed: dict[str | None, set[str]] = field(default_factory=dict)
    ssp_keys: dict[str, str] | None = None
    chain: tuple[Path, ...] = ()


# --------------------------------------------------------------------------- sections


def _simulation(p: Problems, doc: dict, stop_override: Any, out: ParsedScenario,
                fmus_override: str | None = None):
    """Return ``(Simulation, name | None)``; an unreadable part marks it incomplete."""
    if "simulation" not in doc:
        p.add("simulation", "missing required table [simulation] (start, stop, step)")
        out.incomplete.add("simulation")
        return Simulation(), None
    tbl = table_of(p, doc["simulation"], "simulation", _SIMULATION_KEYS, required("simulation"))
    if tbl is None:
        out.incomplete.add("simulation")
        return Simulation(), None
    key = "simulation"
    name = None
    if "name" in tbl:
        name = tbl["name"]
        if not isinstance(name, str):
            p.add("simulation.name", f"expected {_SIMULATION_KEYS['name']}, "
                                     f"got {describe(name)}")
            name = None
    start = number_of(p, tbl, "start", key, _SIMULATION_KEYS["start"], default=0.0)
    stop = number_of(p, tbl, "stop", key, _SIMULATION_KEYS["stop"])
    step = number_of(p, tbl, "step", key, _SIMULATION_KEYS["step"])
    algorithm = string_of(p, tbl, "algorithm", key, _SIMULATION_KEYS["algorithm"],
                        default="jacobi", choices=ALGORITHMS)
    time_grid = string_of(p, tbl, "time_grid", key, _SIMULATION_KEYS["time_grid"],
                        default="float", choices=TIME_GRIDS)
    fmus = string_of(p, tbl, "fmus", key, _SIMULATION_KEYS["fmus"], default=DEFAULT_FMU_SET,
                   choices=FMU_SETS)
    description = string_of(p, tbl, "description", key, _SIMULATION_KEYS["description"],
                          default="")
    if description and (len(description) > MAX_DESCRIPTION or not description.isprintable()):
        p.add("simulation.description", f"expected {_SIMULATION_KEYS['description']} "
                                        f"(no control characters), got {describe(description)}")
        description = ""
    label = string_of(p, tbl, "label", key, _SIMULATION_KEYS["label"], default=None)
    if fmus_override is not None:
        if fmus_override not in FMU_SETS:
            p.add("--fmus", f"expected {_SIMULATION_KEYS['fmus']}, got {fmus_override!r}")
        else:
            fmus = fmus_override
    stop_key = "simulation.stop"
    if stop_override is not None:
        stop_key = "--stop"
        if not is_number(stop_override) or not math.isfinite(stop_override):
            p.add("--stop", f"expected a number of seconds, got {stop_override!r}")
            stop = None
        else:
            stop = float(stop_override)
    # An unknown key is reported, but does not make the values that were read unusable.
    if None in (start, stop, step, algorithm):
        out.incomplete.add("simulation")
    return Simulation(start=start if start is not None else 0.0,
                      stop=stop if stop is not None else 1.0,
                      step=step if step is not None else 1e-3,
                      algorithm=algorithm or "jacobi", stop_key=stop_key,
                      time_grid=time_grid or "float", fmus=fmus or DEFAULT_FMU_SET,
                      description=description or "", label=label), name


class _Slot:
    """Intermediate form of one instance (or a variant's replacement of one)."""

    def __init__(self, fmu: str | None, fmu_path: Path | None, builtin: bool,
                 parameters: dict, origins: dict, rate: int | None, key: str,
                 role: str | None = None):
        self.fmu = fmu
        self.fmu_path = fmu_path
        self.builtin = builtin
        self.parameters = parameters
        self.origins = origins
        self.rate = rate
        self.key = key
        self.role = role

    def instance(self, name: str) -> Instance:
        return Instance(name=name, fmu=self.fmu, fmu_path=self.fmu_path,
                        parameters=dict(self.parameters),
                        rate=1 if self.rate is None else self.rate, key=self.key,
                        origins=dict(self.origins), role=self.role)


def _resolve_fmu(p: Problems, value: str, key: str, base_dir: Path, fmu_set: str
                 ) -> tuple[str, Path | None, bool] | None:
    """``(fmu, fmu_path, is_builtin)``; built-in names win over files of the same name.

    A bare built-in name means the scenario's set of built-in FMUs (``fmu_set``): it is
    stored as ``SET:NAME`` for a set other than the default.
    """
    value = in_set(value, fmu_set)
    path, builtin, looked_for = locate_fmu(value, base_dir, build=None)
    if builtin:
        return value, None, True
    if path is not None:
        # Stored absolute: a relative string would mean nothing once the System leaves
        # the scenario's folder (e.g. in a dumped, resolved scenario).
        return str(path), path, False
    try:
        there = os.path.lexists(base_dir / value)
    except (OSError, ValueError):
        there = False
    if there:   # something is there, but no regular file: say what
        problem = input_file(base_dir / value, "FMU")[1]
        if problem is not None:
            p.add(key, problem)
            return None
    p.add(key, f"missing FMU: {value!r} is neither a built-in FMU"
               f"{did_you_mean(value.rpartition(':')[2], BUILTIN_FMUS)} "
               f"({', '.join(sorted(BUILTIN_FMUS))}) nor an existing file (looked for "
               f"{looked_for}{_relative_note(value, base_dir)})")
    return None


def _relative_note(value: str, base_dir: Path) -> str:
    """``"; paths in a scenario are relative to its folder, DIR"``, for a relative path
    that was not found (a scenario copied elsewhere keeps its ``gains/...`` paths)."""
    try:
        relative = not Path(value).is_absolute()
    except (TypeError, ValueError):
        return ""
    return (f"; paths in a scenario are relative to the scenario file's folder, {base_dir}"
            if relative else "")


def _parameters_from_file(p: Problems, tbl: dict, key: str, slot_name: str,
                          base_dir: Path) -> tuple[dict, dict]:
    """Values and origins of the slot's table in its ``parameters_file``."""
    value = tbl["parameters_file"]
    file_key = dotted(key, "parameters_file")
    if not isinstance(value, str) or not value:
        p.add(file_key, f"expected {_INSTANCE_KEYS['parameters_file']}, "
                        f"got {describe(value)}")
        return {}, {}
    path, problem = input_file(base_dir / value, "parameters file")
    if problem is not None:
        missing = not os.path.lexists(base_dir / value)
        p.add(file_key, problem + (_relative_note(value, base_dir) if missing else ""))
        return {}, {}
    pf = p.for_file(str(path))
    doc = read_toml(pf, path, "<file>", "parameters file")
    if doc is None:
        return {}, {}
    for name, section in doc.items():
        if not isinstance(section, dict):
            pf.add(dotted("", name), f"expected a table [INSTANCE] of parameter values, "
                                   f"got {describe(section)}")
    if slot_name not in doc:
        p.add(file_key, f"{path.name} has no table [{slot_name}] "
                        f"(tables: {', '.join(sorted(doc)) or 'none'})")
        return {}, {}
    section = doc[slot_name]
    if not isinstance(section, dict):
        return {}, {}
    values, origins = {}, {}
    for name, v in section.items():
        k = dotted(slot_name, name)
        if not name:
            pf.add(k, "empty parameter name")
            continue
        ok, v = parameter_value(pf, v, k)
        if ok:
            values[name] = v
            origins[name] = Origin(str(path), k)
    return values, origins


def _slot(p: Problems, value: Any, key: str, name: str, require_fmu: bool,
          fmu_set: str) -> _Slot | None:
    """Parse ``{fmu, parameters, parameters_file, rate}`` of an instance or variant slot;
    its paths are relative to the folder of the file that wrote them."""
    tbl = table_of(p, value, key, _INSTANCE_KEYS, required("instances") if require_fmu else ())
    if tbl is None:
        return None
    ok = not (require_fmu and "fmu" not in tbl)
    fmu = fmu_path = None
    builtin = False
    if "fmu" in tbl:
        text = string_of(p, tbl, "fmu", key, _INSTANCE_KEYS["fmu"])
        resolved = None
        if text is not None:
            fmu_key = dotted(key, "fmu")
            resolved = _resolve_fmu(p, text, fmu_key, p.folder_of(fmu_key), fmu_set)
        if resolved is None:
            ok = False
        else:
            fmu, fmu_path, builtin = resolved
    parameters: dict = {}
    origins: dict = {}
    if "parameters_file" in tbl:
        values, where = _parameters_from_file(p, tbl, key, name,
                                              p.folder_of(dotted(key, "parameters_file")))
        parameters.update(values)
        origins.update(where)
    if "parameters" in tbl:
        inline = tbl["parameters"]
        pkey = dotted(key, "parameters")
        if not isinstance(inline, dict):
            p.add(pkey, f"expected {_INSTANCE_KEYS['parameters']}, got {describe(inline)}")
            ok = False
        else:
            for pname, v in inline.items():
                k = dotted(pkey, pname)
                if not pname:
                    p.add(k, "empty parameter name")
                    ok = False
                    continue
                good, v = parameter_value(p, v, k)
                if good:
                    parameters[pname] = v  # inline values override the parameters file
                    origins[pname] = Origin(p.file_of(k), k)
                else:
                    ok = False
    rate = integer_of(p, tbl, "rate", key, _INSTANCE_KEYS["rate"], None, default=None)
    if "rate" in tbl and rate is None:
        ok = False
    role = string_of(p, tbl, "role", key, _INSTANCE_KEYS["role"], default=None)
    if not ok:
        return None
    return _Slot(fmu, fmu_path, builtin, parameters, origins, rate, key, role)


def _instances(p: Problems, doc: dict, out: ParsedScenario, fmu_set: str):
    """Return ``(slots: name -> _Slot, names: every declared name)``."""
    if "instances" not in doc:
        p.add("instances", "missing required tables [instances.NAME] (at least one)")
        return {}, set()
    tbl = doc["instances"]
    if not isinstance(tbl, dict):
        p.add("instances", f"expected {_TOP_KEYS['instances']}, got {describe(tbl)}")
        return {}, set()
    if not tbl:
        p.add("instances", "expected at least one [instances.NAME] table")
    slots: dict[str, _Slot] = {}
    names: set[str] = set()
    _case_collisions(p, tbl, "instances", "instance")
    for name, value in tbl.items():
        key = dotted("instances", name)
        if not NAME.match(name):
            p.add(key, f"instance name {name!r} must be letters, digits and underscores, "
                       f"not starting with a digit (it is used in 'instance.variable')")
            continue
        names.add(name)
        slot = _slot(p, value, key, name, require_fmu=True, fmu_set=fmu_set)
        if slot is None:
            out.failed.setdefault(None, set()).add(name)
        else:
            slots[name] = slot
    return slots, names


def _connections(p: Problems, doc: dict, names: set[str],
                 out: ParsedScenario) -> list[Connection]:
    result = []
    for i, item in enumerate(array_of_tables(p, doc, "connections", "connections")):
        key = f"connections[{i}]"
        before = p.count()
        tbl = table_of(p, item, key, _CONNECTION_KEYS, required("connections"))
        if tbl is None:
            out.incomplete.add("connections")
            continue
        source = target = None
        if "from" in tbl:
            source = signal_of(p, tbl["from"], f"{key}.from", names,
                             "an output 'instance.variable'")
        if "to" in tbl:
            target = signal_of(p, tbl["to"], f"{key}.to", names,
                             "an input 'instance.variable'")
        gain = number_of(p, tbl, "gain", key, _CONNECTION_KEYS["gain"], default=1.0)
        offset = number_of(p, tbl, "offset", key, _CONNECTION_KEYS["offset"], default=0.0)
        if None not in (source, target, gain, offset) and p.count() == before:
            result.append(Connection(source=source, target=target, gain=gain, offset=offset,
                                     key=key))
        else:
            out.incomplete.add("connections")
    return result


def _record(p: Problems, doc: dict, out: ParsedScenario) -> Record:
    if "record" not in doc:
        return Record()
    before = p.count()
    tbl = table_of(p, doc["record"], "record", _RECORD_KEYS)
    if tbl is None:
        out.incomplete.add("record")
        return Record()
    variables = Record().variables
    if "variables" in tbl:
        value = tbl["variables"]
        if not isinstance(value, list) or not value:
            p.add("record.variables", f"expected a non-empty array of 'instance.variable' "
                                      f"names or globs, got {describe(value)}")
        else:
            good, keys = [], []
            for i, pattern in enumerate(value):
                if not isinstance(pattern, str) or "." not in pattern:
                    p.add(f"record.variables[{i}]", f"expected 'instance.variable' or a glob "
                          f"such as 'arm.q*' or '*.*', got {describe(pattern)}")
                else:
                    good.append(pattern)
                    keys.append(f"record.variables[{i}]")
            variables = tuple(good)
            return Record(variables=variables, interval=_interval(p, tbl, out, before),
                          keys=tuple(keys))
    return Record(variables=variables, interval=_interval(p, tbl, out, before))


def _interval(p: Problems, tbl: dict, out: ParsedScenario, before: int) -> float | None:
    interval = number_of(p, tbl, "interval", "record", _RECORD_KEYS["interval"], default=None)
    if p.count() > before:
        out.incomplete.add("record")
    return interval


def _events(p: Problems, doc: dict, names: set[str], out: ParsedScenario) -> list[Event]:
    result = []
    for i, item in enumerate(array_of_tables(p, doc, "events", "events")):
        key = f"events[{i}]"
        tbl = table_of(p, item, key, _EVENT_KEYS, required("events"))
        if tbl is None:
            out.incomplete.add("events")
            continue
        time = number_of(p, tbl, "time", key, _EVENT_KEYS["time"])
        target = signal_of(p, tbl["set"], f"{key}.set", names) if "set" in tbl else None
        value = None
        if "value" in tbl:
            value = tbl["value"]
            if not (isinstance(value, bool)
                    or (is_number(value) and math.isfinite(value))):
                p.add(f"{key}.value", f"expected a finite number or boolean, "
                                      f"got {describe(value)}")
                value = None
        if None not in (time, target, value):
            result.append(Event(time=time, target=target, value=value, key=key))
        else:
            out.incomplete.add("events")
    return result


def _metrics(p: Problems, doc: dict, names: set[str], out: ParsedScenario) -> Metrics:
    if "metrics" not in doc:
        return Metrics()
    before = p.count()
    tbl = table_of(p, doc["metrics"], "metrics", _METRICS_KEYS)
    if tbl is None:
        out.incomplete.add("metrics")
        return Metrics()
    errors = []
    seen: set[str] = set()
    items = tbl.get("errors", [])
    if not isinstance(items, list):
        p.add("metrics.errors", f"expected {_METRICS_KEYS['errors']}, got {describe(items)}")
        items = []
    for i, item in enumerate(items):
        key = f"metrics.errors[{i}]"
        et = table_of(p, item, key, _ERROR_SIGNAL_KEYS, required("metrics.errors"))
        if et is None:
            continue
        name = et.get("name")
        if "name" in et:
            if not isinstance(name, str) or not NAME.match(name):
                p.add(f"{key}.name", f"expected {_ERROR_SIGNAL_KEYS['name']}, "
                                     f"got {describe(name)}")
                name = None
            elif name in seen:
                p.add(f"{key}.name", f"duplicate error name {name!r}")
                name = None
            else:
                seen.add(name)
        ref = signal_of(p, et["reference"], f"{key}.reference", names) \
            if "reference" in et else None
        meas = signal_of(p, et["measured"], f"{key}.measured", names) \
            if "measured" in et else None
        own = window_of(p, et, "window", key)
        unit = string_of(p, et, "unit", key, _ERROR_SIGNAL_KEYS["unit"], default=None,
                       choices=tuple(UNITS))
        if (None not in (name, ref, meas) and ("window" not in et or own is not None)
                and ("unit" not in et or unit is not None)):
            errors.append(ErrorSignal(name=name, reference=ref, measured=meas, window=own,
                                      unit=unit, key=key))
    torques, torque_keys = [], []
    items = tbl.get("torques", [])
    if not isinstance(items, list):
        p.add("metrics.torques", f"expected {_METRICS_KEYS['torques']}, "
                                 f"got {describe(items)}")
        items = []
    for i, item in enumerate(items):
        signal = signal_of(p, item, f"metrics.torques[{i}]", names)
        if signal is not None:
            torques.append(signal)
            torque_keys.append(f"metrics.torques[{i}]")
    window = window_of(p, tbl, "window", "metrics")
    band = number_of(p, tbl, "settling_band", "metrics", _METRICS_KEYS["settling_band"],
                   default=Metrics().settling_band)
    if band is not None and not 0.0 < band < 1.0:
        p.add("metrics.settling_band", f"expected {_METRICS_KEYS['settling_band']}, "
                                       f"got {band!r}")
        band = None
    unit = string_of(p, tbl, "unit", "metrics", _METRICS_KEYS["unit"], default="rad",
                   choices=tuple(UNITS))
    level = number_of(p, tbl, "saturation_level", "metrics", _METRICS_KEYS["saturation_level"],
                    default=None)
    if level is not None and not level > 0.0:
        p.add("metrics.saturation_level", f"expected {_METRICS_KEYS['saturation_level']}, "
                                          f"got {level!r}")
        level = None
    if p.count() > before:
        out.incomplete.add("metrics")
    return Metrics(errors=tuple(errors), window=window, torques=tuple(torques),
                   settling_band=band if band is not None else Metrics().settling_band,
                   unit_scale=UNITS.get(unit or "rad"), unit_label=unit or "rad",
                   saturation_level=level, torque_keys=tuple(torque_keys))


def _plots(p: Problems, doc: dict, names: set[str], out: ParsedScenario) -> Plots:
    if "plots" not in doc:
        return Plots()
    before = p.count()
    tbl = table_of(p, doc["plots"], "plots", _PLOTS_KEYS)
    if tbl is None:
        out.incomplete.add("plots")
        return Plots()

    def signals(value, key: str, form: str, count: int | None = None) -> tuple[str, ...]:
        if (not isinstance(value, list) or not value
                or (count is not None and len(value) != count)):
            p.add(key, f"expected {form}, got {describe(value)}")
            return ()
        got = tuple(signal_of(p, v, f"{key}[{i}]", names) for i, v in enumerate(value))
        return () if None in got else got

    groups, seen = [], set()
    items = tbl.get("groups", [])
    if not isinstance(items, list):
        p.add("plots.groups", f"expected {_PLOTS_KEYS['groups']}, got {describe(items)}")
        items = []
    for i, item in enumerate(items):
        key = f"plots.groups[{i}]"
        g = table_of(p, item, key, _PLOT_GROUP_KEYS, required("plots.groups"))
        if g is None:
            continue
        name = g.get("name")
        if "name" in g and (not isinstance(name, str) or not NAME.match(name)):
            p.add(f"{key}.name", f"expected {_PLOT_GROUP_KEYS['name']}, got "
                                 f"{describe(name)}")
            name = None
        elif name in seen:
            p.add(f"{key}.name", f"duplicate figure name {name!r}")
            name = None
        seen.add(name)
        sigs = signals(g["signals"], f"{key}.signals", _PLOT_GROUP_KEYS["signals"]) \
            if "signals" in g else ()
        refs = ()
        if "references" in g:
            refs = signals(g["references"], f"{key}.references",
                           f"{_PLOT_GROUP_KEYS['references']} ({len(sigs)})",
                           len(sigs) if sigs else None)
        unit = string_of(p, g, "unit", key, _PLOT_GROUP_KEYS["unit"], default=None,
                       choices=tuple(UNITS))
        if name is not None and sigs and ("references" not in g or refs) \
                and ("unit" not in g or unit is not None):
            groups.append(PlotGroup(name=name, signals=sigs, references=refs, unit=unit,
                                    key=key))
    path = ref = ()
    if "trajectory" in tbl:
        path = signals(tbl["trajectory"], "plots.trajectory", _PLOTS_KEYS["trajectory"], 3)
    if "trajectory_reference" in tbl:
        ref = signals(tbl["trajectory_reference"], "plots.trajectory_reference",
                      _PLOTS_KEYS["trajectory_reference"], 3)
        if "trajectory" not in tbl:
            p.add("plots.trajectory_reference", "a reference needs a plots.trajectory")
    if p.count() > before:
        out.incomplete.add("plots")
    return Plots(groups=tuple(groups), trajectory=path, trajectory_reference=ref)


def _check_figure_names(p: Problems, metrics: Metrics, plots: Plots) -> None:
    """A group's figure may not overwrite one of the metrics' figures (plots.py names)."""
    taken = {TRAJECTORY_FIGURE[:-4]}
    for e in metrics.errors:
        taken |= {f"{e.name}_angle", f"{e.name}_value", f"{e.name}_error",
                  f"{e.name}_error_window"}
    for g in plots.groups:
        if g.name in taken or g.name.startswith("torque_"):
            p.add(f"{g.key}.name", f"figure name {g.name!r} is taken by a metrics figure "
                                   "(<error>_angle, _value, _error, _error_window, torque_*, "
                                   f"{TRAJECTORY_FIGURE[:-4]}); choose another")


def _case_collisions(p: Problems, names, table: str, what: str) -> None:
    """Names that differ only by case are refused: they become file names (CSVs, resolved
    scenarios, plots), which collide on a case-insensitive filesystem."""
    first: dict[str, str] = {}
    for name in names:
        folded = str(name).casefold()
        if folded in first:
            p.add(dotted(table, name), f"{what} names {first[folded]!r} and {name!r} differ "
                                     "only by case; their files would collide on a "
                                     "case-insensitive filesystem")
        else:
            first[folded] = name


def _variants(p: Problems, doc: dict, slots: dict[str, _Slot], names: set[str],
              out: ParsedScenario, fmu_set: str):
    """Return ``{variant: (label, {slot: _Slot})}`` with slots merged over the base."""
    if "compare" not in doc:
        return {}
    tbl = doc["compare"]
    if not isinstance(tbl, dict):
        p.add("compare", f"expected {_TOP_KEYS['compare']}, got {describe(tbl)}")
        return {}
    result = {}
    _case_collisions(p, tbl, "compare", "variant")
    for vname, value in tbl.items():
        key = dotted("compare", vname)
        vt = table_of(p, value, key, _VARIANT_KEYS)
        if vt is None:
            continue
        label = string_of(p, vt, "label", key, _VARIANT_KEYS["label"], default=None)
        replaced: dict[str, _Slot] = {}
        swapped: list[str] = []   # the FMUs the variant puts in place of the base's
        inst_tbl = vt.get("instances", {})
        ikey = dotted(key, "instances")
        if not isinstance(inst_tbl, dict):
            p.add(ikey, f"expected {_VARIANT_KEYS['instances']}, got {describe(inst_tbl)}")
            inst_tbl = {}
        for sname, svalue in inst_tbl.items():
            skey = dotted(ikey, sname)
            if sname not in names:
                p.add(skey, f"unknown slot '{sname}': a variant can only replace an "
                            f"instance of the base system ({', '.join(sorted(names))})")
                continue
            new = _slot(p, svalue, skey, sname, require_fmu=False, fmu_set=fmu_set)
            base = slots.get(sname)
            if new is None:
                out.failed.setdefault(vname, set()).add(sname)
                continue
            if base is None:
                continue  # the base table is unreadable: already reported
            if new.fmu is None or new.fmu == base.fmu:
                # Only parameters (and/or rate) change: the slot keeps its FMU and the
                # base parameters, the variant's own values on top.
                merged = _Slot(base.fmu, base.fmu_path, base.builtin,
                               {**base.parameters, **new.parameters},
                               {**base.origins, **new.origins},
                               base.rate if new.rate is None else new.rate, skey,
                               new.role or base.role)
            else:
                # Another FMU: the old FMU's parameters mean nothing to it. The rate is a
                # property of the slot (the sampling period), so it is kept.
                merged = _Slot(new.fmu, new.fmu_path, new.builtin, dict(new.parameters),
                               dict(new.origins),
                               base.rate if new.rate is None else new.rate, skey, new.role)
                swapped.append(new.fmu)
            replaced[sname] = merged
        result[vname] = (label if label is not None else swapped_label(vname, swapped),
                         replaced)
    return result


def swapped_label(variant: str, fmus: Sequence[str]) -> str | None:
    """The label of a variant that names none: from the FMUs it swaps in (``"PID"`` for
    the variant ``pid``, ``"PID (fast)"`` for ``fast``, ``"PID + LADRC (mixed)"``), so that
    a PID variant is not labelled as the base's controller; None (its name) when it swaps
    no FMU.

    Parameters
    ----------
    variant : str
        The variant's name.
    fmus : sequence of str
        The FMUs it puts in slots in place of the base's: built-in names (``pid``,
        ``native:pid``) or paths of FMU files.
    """
    names: list[str] = []
    said = {variant.lower()}   # names that make the variant's own name needless
    for fmu in fmus:
        builtin = parse_builtin(fmu)
        name = BUILTIN_FMUS[builtin[1]].label if builtin is not None else Path(fmu).stem
        if builtin is not None and builtin[1] == variant.lower():
            said.add(name.lower())
        if name not in names:
            names.append(name)
    if not names:
        return None
    text = " + ".join(names)
    return text if text.lower() in said else f"{text} ({variant})"


def _paper(p: Problems, doc: dict, metrics: Metrics, variants: Mapping,
           out: ParsedScenario) -> Paper | None:
    """``[paper]``: checked by :func:`cam_cosim.scenario.paper.parse_paper`."""
    if "paper" not in doc:
        return None
    before = p.count()
    paper = parse_paper(doc["paper"], p.add, errors=[e.name for e in metrics.errors],
                        torques=metrics.torques, variants=list(variants) or ["base"],
                        algorithms=OPTIMIZERS, error_keys=ERROR_METRICS,
                        torque_keys=TORQUE_METRICS)
    if p.count() > before:
        out.incomplete.add("paper")
    return paper


# --------------------------------------------------------------------------- overrides


class _BadValue(ValueError):
    """A ``--set`` value that cannot be converted (its message says why)."""


def _parse_value(text: str) -> Any:
    """A command-line value: integer, float, boolean, else string (quotes stripped).

    Raises
    ------
    _BadValue
        For an integer longer than 64 bits hold (checked on its digits, before ``int()``).
    """
    text = text.strip()
    if text in ("true", "false"):
        return text == "true"
    if _INT_TEXT.match(text):
        problem = integer_text_problem(text)
        if problem is not None:
            raise _BadValue(problem)
        return int(text)
    if _FLOAT_TEXT.match(text):
        return float(text)
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    return text


def override_values(items: Iterable[str]) -> dict[str, Any]:
    """``--set inst.param=value`` strings as ``{"inst.param": value}``, values parsed as
    :func:`load_scenario` parses them (malformed items are left to it to report)."""
    out: dict[str, Any] = {}
    for text in items:
        if isinstance(text, str) and "=" in text:
            lhs, rhs = text.split("=", 1)
            try:
                out[lhs.strip()] = _parse_value(rhs)
            except _BadValue:
                out[lhs.strip()] = rhs.strip()   # load_scenario reports it
    return out


def _variant_and_target(lhs: str) -> tuple[str, str]:
    """The left-hand side of a ``--set``: ``"VARIANT:inst.param"`` as ``("VARIANT",
    "inst.param")``, no prefix as ``(None, lhs)`` (a colon after the first dot is the
    target's); an empty prefix (``":inst.param"``) as ``("", "inst.param")``, which the
    callers refuse."""
    lhs = lhs.strip()
    if ":" in lhs.split(".", 1)[0]:
        variant, _, target = lhs.partition(":")
        return variant.strip(), target.strip()
    return None, lhs


_EMPTY_PREFIX = "an empty VARIANT prefix (':' with no variant name before it); drop the ':' " \
                "to set every variant, or name one"
#: The longest left-hand side of a ``--set`` (instance, variable and variant names).
_MAX_SET_KEY = 400


def _overrides(overrides: Iterable[str] | Mapping[str, Any] | None, names: set[str],
               variants: Iterable[str] = ()):
    """``--set [VARIANT:]inst.param=value`` strings (or a mapping) as ``[(variant, inst,
    param, value)]`` (``variant`` None: every one), and their problems, in the order given
    (file ``command line``, key ``--set``)."""
    p = Problems("command line")
    variants = list(variants)
    result = []
    if overrides is None:
        return result, p.items
    if isinstance(overrides, Mapping):
        items = [(str(k), v, f"{k}={v!r}") for k, v in overrides.items()]
    elif isinstance(overrides, str):  # a single string would otherwise be split into chars
        items = [overrides]
    else:
        items = list(overrides)
    form = "'[VARIANT:]instance.parameter=value'"
    for item in items:
        if isinstance(item, tuple):
            lhs, value, text = item
        else:
            text = item
            if not isinstance(text, str) or "=" not in text:
                p.add("--set", f"expected {form}, got {text!r}")
                continue
            lhs, rhs = text.split("=", 1)
            lhs = lhs.strip()
            if not rhs.strip():
                p.add("--set", f"missing value in {text!r}")
                continue
            try:
                value = _parse_value(rhs)
            except _BadValue as exc:
                p.add(f"--set {lhs}", str(exc))
                continue
        if len(lhs) > _MAX_SET_KEY:
            p.add("--set", f"a key of {len(lhs)} characters; at most {_MAX_SET_KEY}")
            continue
        variant, target = _variant_and_target(lhs)
        if variant == "":
            p.add("--set", f"{text!r}: {_EMPTY_PREFIX}")
            continue
        match = SIGNAL.match(target)
        if not match:
            p.add("--set", f"expected {form}, got {text!r}")
            continue
        if variant is not None and variant not in variants and not (
                variant == "base" and not variants):
            p.add("--set", f"unknown variant '{variant}' in {text!r}"
                           f"{did_you_mean(variant, variants)}; variants: "
                           f"{', '.join(variants) or 'none (the scenario has no [compare])'}")
            continue
        inst, param = match.groups()
        if inst not in names:
            p.add("--set", f"unknown instance '{inst}' in {text!r}{did_you_mean(inst, names)}; "
                           f"instances: {', '.join(sorted(names)) or '(none)'}")
            continue
        if isinstance(value, (bool, str)) or finite_number(value):
            result.append((None if variant == "base" else variant, inst, param, value))
        else:
            p.add("--set", f"expected a finite number, boolean or string for {target}, got "
                           f"{value!r}")
    return result, p.items


def _simulation_overrides(p: Problems, doc: dict,
                          overrides: Iterable[str] | Mapping[str, Any] | None):
    """Set the ``--set simulation.KEY=value`` overrides in ``doc``'s ``[simulation]`` (their
    problems said as the command line's, ``--set simulation.KEY``) and return the others.

    ``simulation.KEY`` means the ``[simulation]`` table unless an instance is named
    ``simulation`` (then it is that instance's parameter, as it always was). The table is
    shared by every variant, so a ``VARIANT:`` prefix is refused.
    """
    if overrides is None or isinstance(overrides, str):
        return overrides
    instances = doc.get("instances")
    if isinstance(instances, dict) and "simulation" in instances:
        return overrides
    pairs = (list(overrides.items()) if isinstance(overrides, Mapping)
             else [(t.split("=", 1)[0], t) for t in overrides if isinstance(t, str) and "=" in t])
    rest = dict(overrides) if isinstance(overrides, Mapping) else list(overrides)
    for lhs, item in pairs:
        variant, bare = _variant_and_target(str(lhs))
        key = bare.removeprefix("simulation.")
        if key == bare or not key:
            continue
        if isinstance(overrides, Mapping):
            value = rest.pop(lhs)
        else:
            rest.remove(item)
            try:
                value = _parse_value(item.split("=", 1)[1])
            except _BadValue as exc:
                p.for_file(COMMAND_LINE).add(f"--set {bare}", str(exc))
                continue
        if variant == "":
            p.for_file(COMMAND_LINE).add("--set", f"{item!r}: {_EMPTY_PREFIX}")
            continue
        if variant:
            text = item if isinstance(item, str) else f"{lhs}={item!r}"
            p.for_file(COMMAND_LINE).add(
                "--set", f"{text!r}: the [simulation] table is shared by every variant; "
                         f"drop '{variant}:'")
            continue
        table = doc.setdefault("simulation", {})
        if isinstance(table, dict):
            table[key] = value
            p.origins[dotted("simulation", key)] = COMMAND_LINE
    return rest


def _apply_overrides(overridden, slots: dict[str, _Slot], variants: dict) -> None:
    """Set each override in the slots it addresses: the base instance and that slot in
    every variant, or, for ``VARIANT:``, that variant's slot only (a slot the variant does
    not replace becomes its own copy of the base's)."""
    for variant, inst, param, value in overridden:
        origin = Origin("command line", f"--set {variant + ':' if variant else ''}"
                                        f"{inst}.{param}")
        if variant is None:
            # An override addresses the slot, whatever FMU a variant puts in it: the user
            # who runs `--variant pid --set ctrl1.kp=10` means the PID in slot ctrl1.
            targets = [slots.get(inst)] + [r.get(inst) for _, r in variants.values()]
        else:
            replaced = variants[variant][1]
            if inst not in replaced and inst in slots:
                base = slots[inst]
                replaced[inst] = _Slot(base.fmu, base.fmu_path, base.builtin,
                                       dict(base.parameters), dict(base.origins), base.rate,
                                       base.key, base.role)
            targets = [replaced.get(inst)]
        for slot in targets:
            if slot is not None:
                slot.parameters[param] = value
                slot.origins[param] = origin


# --------------------------------------------------------------------------- public API


def parse_scenario(path, overrides: Iterable[str] | Mapping[str, Any] = (),
                   stop: float | None = None,
                   build: Callable[[str], Path] | None = None,
                   fmus: str | None = None) -> ParsedScenario:
    """Read a scenario file into a System, collecting every problem found on the way.

    Parameters
    ----------
    path : str or path-like
        The TOML scenario. Relative paths inside it (``fmu``, ``parameters_file``) are
        resolved against its folder.
    overrides : iterable of str, or mapping
        ``--set instance.parameter=value`` strings (``value`` read as an integer, float,
        ``true``/``false`` or else a string, never evaluated), or a mapping
        ``{"instance.parameter": value}``. An override sets the parameter of the base
        instance and of that slot in every variant, whatever FMU the variant puts there
        (it is then checked against each variant's FMU).
    stop : float, optional
        Command-line ``--stop`` (s), replacing ``[simulation] stop``. Events after it are
        dropped and the metrics and tuning windows are clipped to it.
    build : callable, optional
        ``build(name) -> Path`` sets ``fmu_path`` of every built-in FMU used (base and
        variants); None leaves them None (the resolver builds them when it needs them).
    fmus : str, optional
        Command-line ``--fmus``: the set of built-in FMUs (``"pythonfmu"`` or
        ``"native"``), replacing ``[simulation] fmus``.

    Returns
    -------
    ParsedScenario
    """
    path = Path(path)
    p = Problems(str(path))
    out = ParsedScenario(system=System(simulation=Simulation(), instances={}))
    kind = {".ssp": "SSP package", ".ssd": "SSD"}.get(path.suffix.lower(), "scenario")
    source, problem = input_file(path, kind)
    if problem is not None:
        p.add("<file>", problem)
        out.problems = p.items
        out.incomplete.add("document")
        return out
    p.source = source
    if path.suffix.lower() in SSP_SUFFIXES:
        # An SSP reads into the document its TOML equivalent would give: the same checks.
        out.ssp_keys = {}
        doc, problems = read_ssp_document(path, out.ssp_keys)
        p.items.extend(problems)
        if problems and doc is not None:
            out.incomplete.add("ssp")
    else:
        doc = read_toml(p, path, "<file>")
        if doc is not None:
            flat = flatten(p, source, doc)
            doc, p.origins, out.chain = flat.doc, flat.origins, flat.chain
    if doc is None or too_large(p, doc):
        out.problems = p.items
        out.incomplete.add("document")
        return out

    for name in doc:
        if name not in _TOP_KEYS:
            hint = did_you_mean(name, _TOP_KEYS)
            p.add(dotted("", name), f"unknown top-level key{hint}; allowed: "
                                  f"{', '.join(_TOP_KEYS)}")
    given = ({str(k): v for k, v in overrides.items()} if isinstance(overrides, Mapping)
             else override_values([overrides] if isinstance(overrides, str)
                                  else overrides or ()))
    overrides = _simulation_overrides(p, doc, overrides)
    sim, name = _simulation(p, doc, stop, out, fmus)
    slots, names = _instances(p, doc, out, sim.fmus)
    connections = _connections(p, doc, names, out)
    record = _record(p, doc, out)
    events = _events(p, doc, names, out)
    metrics = _metrics(p, doc, names, out)
    plots = _plots(p, doc, names, out)
    _check_figure_names(p, metrics, plots)
    variants = _variants(p, doc, slots, names, out, sim.fmus)
    tune = tune_table(p, doc, names, variants, out.incomplete)
    sweep = sweep_table(p, doc, names, variants, out.incomplete, metrics)
    margins = margins_table(p, doc, names, variants, out.incomplete)
    paper = _paper(p, doc, metrics, variants, out)

    overridden, problems = _overrides(overrides, names, variants)
    p.items.extend(problems)
    _apply_overrides(overridden, slots, variants)

    # Clip to a --stop that makes a horizon (one that does not is the resolver's problem).
    if stop is not None and "simulation" not in out.incomplete and sim.stop > sim.start:
        events = [e for e in events if e.time <= sim.stop]
        metrics = replace(metrics, window=_clip(p, metrics.window, sim, "metrics.window"),
                          errors=tuple(replace(e, window=_clip(p, e.window, sim,
                                                               f"{e.key}.window"))
                                       for e in metrics.errors))
        if tune is not None and tune.window is not None:
            tune = replace(tune, window=_clip(p, tune.window, sim, "tune.window"))

    if build is not None and not p.items:
        built: dict[str, Path] = {}
        for slot in list(slots.values()) + [s for _, r in variants.values()
                                            for s in r.values()]:
            if slot.builtin:
                if slot.fmu not in built:
                    built[slot.fmu] = Path(build(slot.fmu))
                slot.fmu_path = built[slot.fmu]

    out.system = System(
        simulation=sim,
        instances={n: s.instance(n) for n, s in slots.items()},
        connections=tuple(connections),
        record=record,
        events=tuple(events),
        metrics=metrics,
        plots=plots,
        variants={v: Variant(name=v, label=label,
                             instances={n: s.instance(n) for n, s in replaced.items()})
                  for v, (label, replaced) in variants.items()},
        tune=tune,
        sweep=sweep,
        margins=margins,
        paper=paper,
        source=source,
        name=name if name is not None else path.stem,
        extends=out.chain,
        key_files={k: f for k, f in p.origins.items() if f != str(source)},
        overrides=given,
    )
    out.problems = p.items
    return out


def _clip(p: Problems, window, sim: Simulation, key: str):
    if window is None or window[1] <= sim.stop:
        return window
    if window[0] >= sim.stop:
        p.add("--stop", f"--stop {sim.stop!r} s ends before {key} [{window[0]!r}, "
                        f"{window[1]!r}] begins")
        return None
    return (window[0], sim.stop)


def read_scenario(path, overrides: Iterable[str] | Mapping[str, Any] = (),
                  stop: float | None = None,
                  build: Callable[[str], Path] | None = None,
                  fmus: str | None = None) -> System:
    """Read a scenario file into a :class:`~cam_cosim.scenario.system.System`, without the FMUs.

    Only what the file itself says is checked (see :func:`parse_scenario`);
    :func:`load_scenario` also checks it against the FMUs.

    Raises
    ------
    ScenarioError
        With every problem of the file, its parameters files and the overrides.
    """
    parsed = parse_scenario(path, overrides, stop, build, fmus)
    if parsed.problems:
        raise ScenarioError(parsed.problems)
    return parsed.system
