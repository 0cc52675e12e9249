"""Read a TOML scenario into a :class:`~cam_cosim.scenario.system.System`, and load it for use.

Reading (:func:`parse_scenario`) checks the file on its own -- syntax, types, unknown or missing
keys, dangling instance names -- and collects every problem instead of stopping at the first,
each :class:`~cam_cosim.errors.Problem` naming the file, the dotted key and the expected form.
Everything about values that needs the FMUs or the time grid (steps, intervals, rates, windows,
variables, causality, units) is checked once, by :func:`cam_cosim.scenario.resolve.resolve`.
:func:`load_scenario` does both and reports the problems of both at once, so a file with a bad
step and an unknown parameter hears of both.

Nothing in a scenario is ever executed: values are data, paths are resolved relative to the
scenario file, and command-line overrides are parsed as number, boolean or string. Where
each value came from (the file and key, a parameters file, ``--set``) is kept with it, so
that a problem found later points at what the user wrote.

The schema is documented in ``docs/scenario_format.md`` and, key by key, in
``scenarios/example_commented.toml``. Times are in seconds.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..errors import Problem, ScenarioError
from ..fmi.fmu_build import BUILTIN_FMUS, locate_fmu
from ..fmi.fmu_catalog import DEFAULT_FMU_SET, FMU_SETS, in_set, parse_builtin
from ..safe_io import input_file, read_capped
from ..text import describe, did_you_mean
from .paper import Paper, parse_paper
from .ssp import SSP_SUFFIXES, read_ssp_document
from .system import (ALGORITHMS, DISTRIBUTIONS, ERROR_METRICS, MAX_DESCRIPTION,
                     MAX_SWEEP_POINTS, OBJECTIVES, OPTIMIZERS, TIME_GRIDS, TORQUE_METRICS,
                     TRAJECTORY_FIGURE, TUNE_CONDITIONS, UNITS, Connection, Distribution,
                     ErrorSignal, Event, Instance, Metrics, Origin, PlotGroup, Plots, Record,
                     Simulation, SweepSpec, System, TuneSpec, Variant)
from .toml_writer import toml_key

__all__ = ["parse_scenario", "read_scenario", "override_values",
           "ParsedScenario", "swapped_label", "TUNE_SCALES"]

#: Search scales of a tuned parameter (``[lo, hi, "log"]``): uniform in the value or its log.
TUNE_SCALES = ("linear", "log")

# Instance names appear in "instance.variable", so they may not contain dots.
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# "instance.variable"; the variable part may itself contain dots and brackets ("x[1]").
_SIGNAL = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.(\S+)$")
_INT_TEXT = re.compile(r"^[+-]?\d+$")
_FLOAT_TEXT = re.compile(r"^[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?$")
_TOML_POSITION = re.compile(r"\s*\(at (line (\d+), column (\d+)|end of document)\)\s*$")

# Expected form of every key, per table: also the list of allowed keys.
_TOP_KEYS = {
    "simulation": "a table [simulation]",
    "instances": "tables [instances.NAME]",
    "connections": "an array of tables [[connections]]",
    "record": "a table [record]",
    "events": "an array of tables [[events]]",
    "metrics": "a table [metrics]",
    "plots": "a table [plots]",
    "compare": "tables [compare.NAME]",
    "tune": "a table [tune]",
    "sweep": "a table [sweep]",
    "paper": "a table [paper] (the paper's values and captions, cam_cosim.scenario.paper)",
}
_SIMULATION_KEYS = {
    "name": "a name of letters, digits, '_', '-' and '.' (it names the results folder)",
    "start": "a number of seconds",
    "stop": "a number of seconds greater than start",
    "step": "a positive number of seconds dividing stop - start",
    "algorithm": "one of " + ", ".join(repr(a) for a in ALGORITHMS),
    "time_grid": "one of " + ", ".join(repr(g) for g in TIME_GRIDS),
    "fmus": "the set of built-in FMUs, one of " + ", ".join(repr(s) for s in FMU_SETS),
    "description": f"a one-line text of at most {MAX_DESCRIPTION} characters",
    "label": "a string: the label of this system's own run in tables and plots (default "
             "'base'; [compare] variants have their own)",
}
_INSTANCE_KEYS = {
    "fmu": ("a built-in FMU name or a path to a .fmu file relative to the scenario (a "
            "built-in as SET:NAME picks a set: " + ", ".join(FMU_SETS) + ")"),
    "parameters": "an inline table of name = number, boolean or string",
    "parameters_file": "a path (relative to the scenario) to a TOML file of [INSTANCE] tables",
    "rate": "a positive integer (step every `rate` base steps)",
    "role": "a string: the instance's role in the report's profile (plant, references, "
            "disturbance, control, ...; default: its built-in FMU's, else 'other')",
}
_CONNECTION_KEYS = {
    "from": "an output 'instance.variable'",
    "to": "an input 'instance.variable'",
    "gain": "a number (to = gain * from + offset)",
    "offset": "a number (to = gain * from + offset)",
}
_RECORD_KEYS = {
    "variables": "an array of 'instance.variable' names or globs ('arm.q*')",
    "interval": "a positive whole multiple of the step, in seconds",
}
_EVENT_KEYS = {
    "time": "a number of seconds in [start, stop]",
    "set": "an 'instance.variable' to change",
    "value": "a number or boolean",
}
_METRICS_KEYS = {
    "errors": "an array of tables {name, reference, measured}",
    "window": "[t0, t1] in seconds, start <= t0 < t1 <= stop",
    "torques": "an array of 'instance.variable' names",
    "settling_band": "a number in (0, 1): fraction of the step size",
    "unit": "'rad', 'deg' or 'm' (the unit errors are reported in)",
    "saturation_level": "a positive number: |torque| at or above it counts as at the limit",
}
_ERROR_SIGNAL_KEYS = {
    "name": "a name (letters, digits, underscore)",
    "reference": "a recorded 'instance.variable'",
    "measured": "a recorded 'instance.variable'",
    "window": "[t0, t1] in seconds: this error's own window (default: [metrics] window)",
    "unit": "'rad', 'deg' or 'm': this error's own unit (default: [metrics] unit)",
}
_PLOTS_KEYS = {
    "groups": "an array of tables {name, signals, references, unit}",
    "trajectory": "three recorded 'instance.variable' names: x, y, z (m) of a 3D path",
    "trajectory_reference": "three recorded 'instance.variable' names: the path's reference",
}
_PLOT_GROUP_KEYS = {
    "name": "a name (letters, digits, underscore): the figure is NAME.png",
    "signals": "a non-empty array of recorded 'instance.variable' names, one panel each",
    "references": "an array of recorded 'instance.variable' names, one per signal",
    "unit": "'rad', 'deg' or 'm' (default: the signals' own unit, unscaled)",
}
_VARIANT_KEYS = {
    "label": "a string",
    "instances": "a table of SLOT = {fmu, parameters, parameters_file, rate}",
}
_TUNE_KEYS = {
    "parameters": "a table of \"instance.parameter\" = [lo, hi] or [lo, hi, \"log\"]",
    "objective": "one of " + ", ".join(repr(o) for o in OBJECTIVES),
    "effort_weight": "a number >= 0",
    "saturation_weight": "a number >= 0 (weight of the time the [metrics] torques spend "
                         "saturated)",
    "saturation_level": "a positive number: |torque| at or above it counts as saturated",
    "window": "[t0, t1] in seconds, start <= t0 < t1 <= stop",
    "algorithm": "one of " + ", ".join(repr(a) for a in OPTIMIZERS),
    "population": "an integer >= 2",
    "iterations": "an integer >= 1",
    "runs": "an integer >= 1",
    "seed": "an integer >= 0",
    "penalty": "a positive number",
    "time_limit": "a positive number of seconds",
    "variant": "the name of a [compare.NAME] variant to tune instead of the base system",
    "conditions": "\"nominal\", \"sweep\" (score each candidate on every [sweep] point) or "
                  "a list of [compare] variant names (score it on each of those systems)",
    "aggregate": "\"mean\", \"max\" or \"pNN\" (a percentile, NN in 1..99)",
}

_SWEEP_KEYS = {
    "grid": "a table of \"instance.parameter\" = [values...]: every combination",
    "points": "an array of tables { name, \"instance.parameter\" = value, ... }",
    "samples": "an integer >= 1: Monte Carlo points drawn from `distributions`",
    "seed": "an integer >= 0: the Monte Carlo draw's seed",
    "distributions": "a table of \"instance.parameter\" = [\"uniform\", lo, hi], "
                     "[\"loguniform\", lo, hi] or [\"normal\", mean, sd] (optionally "
                     "[\"normal\", mean, sd, lo, hi])",
    "variants": "an array of [compare] variant names to sweep (default: all)",
    "rank_by": "an error metric (rmse, max_abs_error, mean_abs_error, iae, ise, itae, itse) "
               "whose sum over the errors ranks the variants",
    "target": "a table of \"<error>.<metric>\" = a positive number (e.g. \"joint1.rmse\" = "
              "0.492): the values every run is scored against",
}
#: Error metrics a sweep's target may name.
ERROR_METRIC_KEYS = tuple(ERROR_METRICS)
#: Error metrics a sweep can rank by (the keys of cam_cosim.scenario.system.ERROR_METRICS that are
#: measured over a window).
_RANKABLE = ("rmse", "max_abs_error", "mean_abs_error", "iae", "ise", "itae", "itse")

_ABSENT = object()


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
    """

    system: System
    problems: list[Problem] = field(default_factory=list)
    incomplete: set[str] = field(default_factory=set)
    failed: dict[str | None, set[str]] = field(default_factory=dict)
    ssp_keys: dict[str, str] | None = None


# --------------------------------------------------------------------------- problems


class _Problems:
    """Collects problems for one file; ``for_file`` shares the list with another file."""

    def __init__(self, file: str, items: list[Problem] | None = None):
        self.file = file
        self.items: list[Problem] = [] if items is None else items

    def add(self, key: str, message: str) -> None:
        self.items.append(Problem(self.file, key, message))

    def for_file(self, file: str) -> "_Problems":
        return _Problems(file, self.items)

    def count(self) -> int:
        return len(self.items)


def _key(prefix: str, name: str) -> str:
    """Dotted key display, quoting names that are not bare TOML keys."""
    part = toml_key(name)
    return f"{prefix}.{part}" if prefix else part


_describe = describe


def _table(p: _Problems, value: Any, key: str, allowed: Mapping[str, str],
           required: Sequence[str] = ()) -> dict | None:
    """Check that ``value`` is a table with only ``allowed`` keys and every ``required`` one."""
    if not isinstance(value, dict):
        p.add(key, f"expected a table, got {_describe(value)}")
        return None
    for name in value:
        if name not in allowed:
            hint = did_you_mean(name, allowed)
            p.add(_key(key, name),
                  f"unknown key{hint}; allowed keys: {', '.join(allowed)}")
    for name in required:
        if name not in value:
            p.add(_key(key, name), f"missing required key: expected {allowed[name]}")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(p: _Problems, tbl: dict, name: str, key: str, form: str,
            default: Any = _ABSENT) -> Any:
    """A finite number as float; ``default`` if absent; None (and a problem) if bad."""
    if name not in tbl:
        return None if default is _ABSENT else default
    value = tbl[name]
    if not _is_number(value):
        p.add(_key(key, name), f"expected {form}, got {_describe(value)}")
        return None
    if not math.isfinite(value):
        p.add(_key(key, name), f"expected a finite number ({form}), got {value!r}")
        return None
    return float(value)


def _integer(p: _Problems, tbl: dict, name: str, key: str, form: str, minimum: int | None,
             default: Any = _ABSENT) -> Any:
    if name not in tbl:
        return None if default is _ABSENT else default
    value = tbl[name]
    if (not isinstance(value, int) or isinstance(value, bool)
            or (minimum is not None and value < minimum)):
        p.add(_key(key, name), f"expected {form}, got {_describe(value)}")
        return None
    return value


def _string(p: _Problems, tbl: dict, name: str, key: str, form: str,
            default: Any = _ABSENT, choices: Sequence[str] | None = None) -> Any:
    if name not in tbl:
        return None if default is _ABSENT else default
    value = tbl[name]
    if not isinstance(value, str) or not value or (choices is not None
                                                   and value not in choices):
        p.add(_key(key, name), f"expected {form}, got {_describe(value)}")
        return None
    return value


def _signal(p: _Problems, value: Any, key: str, instances: Iterable[str],
            what: str = "'instance.variable'") -> str | None:
    """A variable name ``instance.variable`` whose instance exists."""
    if not isinstance(value, str):
        p.add(key, f"expected {what}, got {_describe(value)}")
        return None
    match = _SIGNAL.match(value)
    if not match:
        p.add(key, f"expected {what} (e.g. 'arm.q1'), got {value!r}")
        return None
    known = sorted(instances)
    # With no instances at all, that is already reported; do not repeat it per signal.
    if known and match.group(1) not in known:
        p.add(key, f"unknown instance '{match.group(1)}' in {value!r}; "
                   f"instances: {', '.join(known) or '(none)'}")
        return None
    return value


def _window(p: _Problems, tbl: dict, name: str, key: str) -> tuple[float, float] | None:
    """``[t0, t1]``: two finite numbers (their place in the horizon is the resolver's)."""
    if name not in tbl:
        return None
    value = tbl[name]
    form = "[t0, t1] in seconds with start <= t0 < t1 <= stop"
    if (not isinstance(value, list) or len(value) != 2
            or not all(_is_number(v) and math.isfinite(v) for v in value)):
        p.add(_key(key, name), f"expected {form}, got {_describe(value)}")
        return None
    return (float(value[0]), float(value[1]))


def _array_of_tables(p: _Problems, doc: dict, name: str, key: str) -> list:
    if name not in doc:
        return []
    value = doc[name]
    if not isinstance(value, list):
        p.add(key, f"expected {_TOP_KEYS.get(name, 'an array of tables')}, "
                   f"got {_describe(value)}")
        return []
    return value


def _parameter_value(p: _Problems, value: Any, key: str) -> tuple[bool, Any]:
    if isinstance(value, (bool, str)) or (_is_number(value) and math.isfinite(value)):
        return True, value
    p.add(key, f"expected a finite number, boolean or string, got {_describe(value)}")
    return False, None


# --------------------------------------------------------------------------- reading files


def _position(message: str) -> tuple[str, str]:
    """Split tomllib's "msg (at line L, column C)" into ("msg", "line L, column C")."""
    match = _TOML_POSITION.search(message)
    if not match:
        return message, "unknown position"
    where = (f"line {match.group(2)}, column {match.group(3)}" if match.group(2)
             else "end of document")
    return message[:match.start()], where


#: The largest scenario checked: more is refused at once, before any FMU is looked at
#: (checking stays well under a minute at these sizes). Keys are dotted TOML paths.
SIZE_CAPS = {"instances": 10_000, "connections": 100_000, "record.variables": 100_000,
             "events": 100_000, "compare": 1_000}


def _too_large(p: _Problems, doc: dict) -> bool:
    """Report the tables over :data:`SIZE_CAPS`; True if any is."""
    over = False
    for dotted, cap in SIZE_CAPS.items():
        value = doc
        for part in dotted.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        if isinstance(value, (list, dict)) and len(value) > cap:
            p.add(dotted, f"{len(value)} entries, more than the {cap} a scenario may have")
            over = True
    return over


def _read_toml(p: _Problems, path: Path, key: str, kind: str = "scenario") -> dict | None:
    """Parse a TOML file (a regular file under the cap of ``kind``, see
    :mod:`cam_cosim.safe_io`); problems are reported against ``p.file`` at ``key``."""
    checked, problem = input_file(path, kind)
    if problem is not None:
        p.add(key, problem)
        return None
    try:
        text = read_capped(checked, kind).decode("utf-8")
    except OSError as exc:
        p.add(key, f"cannot read {path}: {exc.strerror or exc}")
        return None
    except UnicodeDecodeError as exc:
        p.add("<syntax>", f"not UTF-8 text (byte {exc.start}); TOML files are UTF-8")
        return None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message, where = _position(str(exc))
        p.add("<syntax>", f"TOML syntax error at {where}: {message}")
        return None
    except RecursionError:
        p.add("<syntax>", "arrays or inline tables are nested too deeply to read (more "
                          "than Python's recursion limit); a scenario needs a few levels")
        return None


# --------------------------------------------------------------------------- sections


def _simulation(p: _Problems, doc: dict, stop_override: Any, out: ParsedScenario,
                fmus_override: str | None = None):
    """Return ``(Simulation, name | None)``; an unreadable part marks it incomplete."""
    if "simulation" not in doc:
        p.add("simulation", "missing required table [simulation] (start, stop, step)")
        out.incomplete.add("simulation")
        return Simulation(), None
    tbl = _table(p, doc["simulation"], "simulation", _SIMULATION_KEYS, ("stop", "step"))
    if tbl is None:
        out.incomplete.add("simulation")
        return Simulation(), None
    key = "simulation"
    name = None
    if "name" in tbl:
        name = tbl["name"]
        if not isinstance(name, str):
            p.add("simulation.name", f"expected {_SIMULATION_KEYS['name']}, "
                                     f"got {_describe(name)}")
            name = None
    start = _number(p, tbl, "start", key, _SIMULATION_KEYS["start"], default=0.0)
    stop = _number(p, tbl, "stop", key, _SIMULATION_KEYS["stop"])
    step = _number(p, tbl, "step", key, _SIMULATION_KEYS["step"])
    algorithm = _string(p, tbl, "algorithm", key, _SIMULATION_KEYS["algorithm"],
                        default="jacobi", choices=ALGORITHMS)
    time_grid = _string(p, tbl, "time_grid", key, _SIMULATION_KEYS["time_grid"],
                        default="float", choices=TIME_GRIDS)
    fmus = _string(p, tbl, "fmus", key, _SIMULATION_KEYS["fmus"], default=DEFAULT_FMU_SET,
                   choices=FMU_SETS)
    description = _string(p, tbl, "description", key, _SIMULATION_KEYS["description"],
                          default="")
    if description and (len(description) > MAX_DESCRIPTION or not description.isprintable()):
        p.add("simulation.description", f"expected {_SIMULATION_KEYS['description']} "
                                        f"(no control characters), got {_describe(description)}")
        description = ""
    label = _string(p, tbl, "label", key, _SIMULATION_KEYS["label"], default=None)
    if fmus_override is not None:
        if fmus_override not in FMU_SETS:
            p.add("--fmus", f"expected {_SIMULATION_KEYS['fmus']}, got {fmus_override!r}")
        else:
            fmus = fmus_override
    stop_key = "simulation.stop"
    if stop_override is not None:
        stop_key = "--stop"
        if not _is_number(stop_override) or not math.isfinite(stop_override):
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


def _resolve_fmu(p: _Problems, value: str, key: str, base_dir: Path, fmu_set: str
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


def _parameters_from_file(p: _Problems, tbl: dict, key: str, slot_name: str,
                          base_dir: Path) -> tuple[dict, dict]:
    """Values and origins of the slot's table in its ``parameters_file``."""
    value = tbl["parameters_file"]
    file_key = _key(key, "parameters_file")
    if not isinstance(value, str) or not value:
        p.add(file_key, f"expected {_INSTANCE_KEYS['parameters_file']}, "
                        f"got {_describe(value)}")
        return {}, {}
    path, problem = input_file(base_dir / value, "parameters file")
    if problem is not None:
        missing = not os.path.lexists(base_dir / value)
        p.add(file_key, problem + (_relative_note(value, base_dir) if missing else ""))
        return {}, {}
    pf = p.for_file(str(path))
    doc = _read_toml(pf, path, "<file>", "parameters file")
    if doc is None:
        return {}, {}
    for name, section in doc.items():
        if not isinstance(section, dict):
            pf.add(_key("", name), f"expected a table [INSTANCE] of parameter values, "
                                   f"got {_describe(section)}")
    if slot_name not in doc:
        p.add(file_key, f"{path.name} has no table [{slot_name}] "
                        f"(tables: {', '.join(sorted(doc)) or 'none'})")
        return {}, {}
    section = doc[slot_name]
    if not isinstance(section, dict):
        return {}, {}
    values, origins = {}, {}
    for name, v in section.items():
        k = _key(slot_name, name)
        if not name:
            pf.add(k, "empty parameter name")
            continue
        ok, v = _parameter_value(pf, v, k)
        if ok:
            values[name] = v
            origins[name] = Origin(str(path), k)
    return values, origins


def _slot(p: _Problems, value: Any, key: str, name: str, base_dir: Path,
          require_fmu: bool, fmu_set: str) -> _Slot | None:
    """Parse ``{fmu, parameters, parameters_file, rate}`` of an instance or variant slot."""
    tbl = _table(p, value, key, _INSTANCE_KEYS, ("fmu",) if require_fmu else ())
    if tbl is None:
        return None
    ok = not (require_fmu and "fmu" not in tbl)
    fmu = fmu_path = None
    builtin = False
    if "fmu" in tbl:
        text = _string(p, tbl, "fmu", key, _INSTANCE_KEYS["fmu"])
        resolved = None
        if text is not None:
            resolved = _resolve_fmu(p, text, _key(key, "fmu"), base_dir, fmu_set)
        if resolved is None:
            ok = False
        else:
            fmu, fmu_path, builtin = resolved
    parameters: dict = {}
    origins: dict = {}
    if "parameters_file" in tbl:
        values, where = _parameters_from_file(p, tbl, key, name, base_dir)
        parameters.update(values)
        origins.update(where)
    if "parameters" in tbl:
        inline = tbl["parameters"]
        pkey = _key(key, "parameters")
        if not isinstance(inline, dict):
            p.add(pkey, f"expected {_INSTANCE_KEYS['parameters']}, got {_describe(inline)}")
            ok = False
        else:
            for pname, v in inline.items():
                k = _key(pkey, pname)
                if not pname:
                    p.add(k, "empty parameter name")
                    ok = False
                    continue
                good, v = _parameter_value(p, v, k)
                if good:
                    parameters[pname] = v  # inline values override the parameters file
                    origins[pname] = Origin(p.file, k)
                else:
                    ok = False
    rate = _integer(p, tbl, "rate", key, _INSTANCE_KEYS["rate"], None, default=None)
    if "rate" in tbl and rate is None:
        ok = False
    role = _string(p, tbl, "role", key, _INSTANCE_KEYS["role"], default=None)
    if not ok:
        return None
    return _Slot(fmu, fmu_path, builtin, parameters, origins, rate, key, role)


def _instances(p: _Problems, doc: dict, base_dir: Path, out: ParsedScenario, fmu_set: str):
    """Return ``(slots: name -> _Slot, names: every declared name)``."""
    if "instances" not in doc:
        p.add("instances", "missing required tables [instances.NAME] (at least one)")
        return {}, set()
    tbl = doc["instances"]
    if not isinstance(tbl, dict):
        p.add("instances", f"expected {_TOP_KEYS['instances']}, got {_describe(tbl)}")
        return {}, set()
    if not tbl:
        p.add("instances", "expected at least one [instances.NAME] table")
    slots: dict[str, _Slot] = {}
    names: set[str] = set()
    _case_collisions(p, tbl, "instances", "instance")
    for name, value in tbl.items():
        key = _key("instances", name)
        if not _NAME.match(name):
            p.add(key, f"instance name {name!r} must be letters, digits and underscores, "
                       f"not starting with a digit (it is used in 'instance.variable')")
            continue
        names.add(name)
        slot = _slot(p, value, key, name, base_dir, require_fmu=True, fmu_set=fmu_set)
        if slot is None:
            out.failed.setdefault(None, set()).add(name)
        else:
            slots[name] = slot
    return slots, names


def _connections(p: _Problems, doc: dict, names: set[str],
                 out: ParsedScenario) -> list[Connection]:
    result = []
    for i, item in enumerate(_array_of_tables(p, doc, "connections", "connections")):
        key = f"connections[{i}]"
        before = p.count()
        tbl = _table(p, item, key, _CONNECTION_KEYS, ("from", "to"))
        if tbl is None:
            out.incomplete.add("connections")
            continue
        source = target = None
        if "from" in tbl:
            source = _signal(p, tbl["from"], f"{key}.from", names,
                             "an output 'instance.variable'")
        if "to" in tbl:
            target = _signal(p, tbl["to"], f"{key}.to", names,
                             "an input 'instance.variable'")
        gain = _number(p, tbl, "gain", key, _CONNECTION_KEYS["gain"], default=1.0)
        offset = _number(p, tbl, "offset", key, _CONNECTION_KEYS["offset"], default=0.0)
        if None not in (source, target, gain, offset) and p.count() == before:
            result.append(Connection(source=source, target=target, gain=gain, offset=offset,
                                     key=key))
        else:
            out.incomplete.add("connections")
    return result


def _record(p: _Problems, doc: dict, out: ParsedScenario) -> Record:
    if "record" not in doc:
        return Record()
    before = p.count()
    tbl = _table(p, doc["record"], "record", _RECORD_KEYS)
    if tbl is None:
        out.incomplete.add("record")
        return Record()
    variables = Record().variables
    if "variables" in tbl:
        value = tbl["variables"]
        if not isinstance(value, list) or not value:
            p.add("record.variables", f"expected a non-empty array of 'instance.variable' "
                                      f"names or globs, got {_describe(value)}")
        else:
            good, keys = [], []
            for i, pattern in enumerate(value):
                if not isinstance(pattern, str) or "." not in pattern:
                    p.add(f"record.variables[{i}]", f"expected 'instance.variable' or a glob "
                          f"such as 'arm.q*' or '*.*', got {_describe(pattern)}")
                else:
                    good.append(pattern)
                    keys.append(f"record.variables[{i}]")
            variables = tuple(good)
            return Record(variables=variables, interval=_interval(p, tbl, out, before),
                          keys=tuple(keys))
    return Record(variables=variables, interval=_interval(p, tbl, out, before))


def _interval(p: _Problems, tbl: dict, out: ParsedScenario, before: int) -> float | None:
    interval = _number(p, tbl, "interval", "record", _RECORD_KEYS["interval"], default=None)
    if p.count() > before:
        out.incomplete.add("record")
    return interval


def _events(p: _Problems, doc: dict, names: set[str], out: ParsedScenario) -> list[Event]:
    result = []
    for i, item in enumerate(_array_of_tables(p, doc, "events", "events")):
        key = f"events[{i}]"
        tbl = _table(p, item, key, _EVENT_KEYS, ("time", "set", "value"))
        if tbl is None:
            out.incomplete.add("events")
            continue
        time = _number(p, tbl, "time", key, _EVENT_KEYS["time"])
        target = _signal(p, tbl["set"], f"{key}.set", names) if "set" in tbl else None
        value = None
        if "value" in tbl:
            value = tbl["value"]
            if not (isinstance(value, bool)
                    or (_is_number(value) and math.isfinite(value))):
                p.add(f"{key}.value", f"expected a finite number or boolean, "
                                      f"got {_describe(value)}")
                value = None
        if None not in (time, target, value):
            result.append(Event(time=time, target=target, value=value, key=key))
        else:
            out.incomplete.add("events")
    return result


def _metrics(p: _Problems, doc: dict, names: set[str], out: ParsedScenario) -> Metrics:
    if "metrics" not in doc:
        return Metrics()
    before = p.count()
    tbl = _table(p, doc["metrics"], "metrics", _METRICS_KEYS)
    if tbl is None:
        out.incomplete.add("metrics")
        return Metrics()
    errors = []
    seen: set[str] = set()
    items = tbl.get("errors", [])
    if not isinstance(items, list):
        p.add("metrics.errors", f"expected {_METRICS_KEYS['errors']}, got {_describe(items)}")
        items = []
    for i, item in enumerate(items):
        key = f"metrics.errors[{i}]"
        et = _table(p, item, key, _ERROR_SIGNAL_KEYS, ("name", "reference", "measured"))
        if et is None:
            continue
        name = et.get("name")
        if "name" in et:
            if not isinstance(name, str) or not _NAME.match(name):
                p.add(f"{key}.name", f"expected {_ERROR_SIGNAL_KEYS['name']}, "
                                     f"got {_describe(name)}")
                name = None
            elif name in seen:
                p.add(f"{key}.name", f"duplicate error name {name!r}")
                name = None
            else:
                seen.add(name)
        ref = _signal(p, et["reference"], f"{key}.reference", names) \
            if "reference" in et else None
        meas = _signal(p, et["measured"], f"{key}.measured", names) \
            if "measured" in et else None
        own = _window(p, et, "window", key)
        unit = _string(p, et, "unit", key, _ERROR_SIGNAL_KEYS["unit"], default=None,
                       choices=tuple(UNITS))
        if (None not in (name, ref, meas) and ("window" not in et or own is not None)
                and ("unit" not in et or unit is not None)):
            errors.append(ErrorSignal(name=name, reference=ref, measured=meas, window=own,
                                      unit=unit, key=key))
    torques, torque_keys = [], []
    items = tbl.get("torques", [])
    if not isinstance(items, list):
        p.add("metrics.torques", f"expected {_METRICS_KEYS['torques']}, "
                                 f"got {_describe(items)}")
        items = []
    for i, item in enumerate(items):
        signal = _signal(p, item, f"metrics.torques[{i}]", names)
        if signal is not None:
            torques.append(signal)
            torque_keys.append(f"metrics.torques[{i}]")
    window = _window(p, tbl, "window", "metrics")
    band = _number(p, tbl, "settling_band", "metrics", _METRICS_KEYS["settling_band"],
                   default=Metrics().settling_band)
    if band is not None and not 0.0 < band < 1.0:
        p.add("metrics.settling_band", f"expected {_METRICS_KEYS['settling_band']}, "
                                       f"got {band!r}")
        band = None
    unit = _string(p, tbl, "unit", "metrics", _METRICS_KEYS["unit"], default="rad",
                   choices=tuple(UNITS))
    level = _number(p, tbl, "saturation_level", "metrics", _METRICS_KEYS["saturation_level"],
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


def _plots(p: _Problems, doc: dict, names: set[str], out: ParsedScenario) -> Plots:
    if "plots" not in doc:
        return Plots()
    before = p.count()
    tbl = _table(p, doc["plots"], "plots", _PLOTS_KEYS)
    if tbl is None:
        out.incomplete.add("plots")
        return Plots()

    def signals(value, key: str, form: str, count: int | None = None) -> tuple[str, ...]:
        if (not isinstance(value, list) or not value
                or (count is not None and len(value) != count)):
            p.add(key, f"expected {form}, got {_describe(value)}")
            return ()
        got = tuple(_signal(p, v, f"{key}[{i}]", names) for i, v in enumerate(value))
        return () if None in got else got

    groups, seen = [], set()
    items = tbl.get("groups", [])
    if not isinstance(items, list):
        p.add("plots.groups", f"expected {_PLOTS_KEYS['groups']}, got {_describe(items)}")
        items = []
    for i, item in enumerate(items):
        key = f"plots.groups[{i}]"
        g = _table(p, item, key, _PLOT_GROUP_KEYS, ("name", "signals"))
        if g is None:
            continue
        name = g.get("name")
        if "name" in g and (not isinstance(name, str) or not _NAME.match(name)):
            p.add(f"{key}.name", f"expected {_PLOT_GROUP_KEYS['name']}, got "
                                 f"{_describe(name)}")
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
        unit = _string(p, g, "unit", key, _PLOT_GROUP_KEYS["unit"], default=None,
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


def _check_figure_names(p: _Problems, metrics: Metrics, plots: Plots) -> None:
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


def _case_collisions(p: _Problems, names, table: str, what: str) -> None:
    """Names that differ only by case are refused: they become file names (CSVs, resolved
    scenarios, plots), which collide on a case-insensitive filesystem."""
    first: dict[str, str] = {}
    for name in names:
        folded = str(name).casefold()
        if folded in first:
            p.add(_key(table, name), f"{what} names {first[folded]!r} and {name!r} differ "
                                     "only by case; their files would collide on a "
                                     "case-insensitive filesystem")
        else:
            first[folded] = name


def _variants(p: _Problems, doc: dict, slots: dict[str, _Slot], names: set[str],
              base_dir: Path, out: ParsedScenario, fmu_set: str):
    """Return ``{variant: (label, {slot: _Slot})}`` with slots merged over the base."""
    if "compare" not in doc:
        return {}
    tbl = doc["compare"]
    if not isinstance(tbl, dict):
        p.add("compare", f"expected {_TOP_KEYS['compare']}, got {_describe(tbl)}")
        return {}
    result = {}
    _case_collisions(p, tbl, "compare", "variant")
    for vname, value in tbl.items():
        key = _key("compare", vname)
        vt = _table(p, value, key, _VARIANT_KEYS)
        if vt is None:
            continue
        label = _string(p, vt, "label", key, _VARIANT_KEYS["label"], default=None)
        replaced: dict[str, _Slot] = {}
        swapped: list[str] = []   # the FMUs the variant puts in place of the base's
        inst_tbl = vt.get("instances", {})
        ikey = _key(key, "instances")
        if not isinstance(inst_tbl, dict):
            p.add(ikey, f"expected {_VARIANT_KEYS['instances']}, got {_describe(inst_tbl)}")
            inst_tbl = {}
        for sname, svalue in inst_tbl.items():
            skey = _key(ikey, sname)
            if sname not in names:
                p.add(skey, f"unknown slot '{sname}': a variant can only replace an "
                            f"instance of the base system ({', '.join(sorted(names))})")
                continue
            new = _slot(p, svalue, skey, sname, base_dir, require_fmu=False,
                        fmu_set=fmu_set)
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


def _paper(p: _Problems, doc: dict, metrics: Metrics, variants: Mapping,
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


def _tune(p: _Problems, doc: dict, names: set[str], variant_names: Iterable[str],
          out: ParsedScenario) -> TuneSpec | None:
    if "tune" not in doc:
        return None
    before = p.count()
    tbl = _table(p, doc["tune"], "tune", _TUNE_KEYS)
    if tbl is None:
        out.incomplete.add("tune")
        return TuneSpec()
    values: dict[str, Any] = {}
    names_, bounds, scales = [], [], []
    if "parameters" in tbl:
        params = tbl["parameters"]
        if not isinstance(params, dict) or not params:
            p.add("tune.parameters", f"expected {_TUNE_KEYS['parameters']} (at least one), "
                                     f"got {_describe(params)}")
        else:
            for name, value in params.items():
                k = _key("tune.parameters", name)
                if _signal(p, name, k, names, "a key \"instance.parameter\"") is None:
                    continue
                scale = value[2] if isinstance(value, list) and len(value) == 3 else "linear"
                if (not isinstance(value, list) or len(value) not in (2, 3)
                        or not all(_is_number(v) and math.isfinite(v) for v in value[:2])
                        or (len(value) == 3 and scale not in TUNE_SCALES)):
                    p.add(k, f"expected bounds [lo, hi] (two finite numbers), optionally with "
                             f"a search scale [lo, hi, \"log\"], got {_describe(value)}")
                elif not value[0] < value[1]:
                    p.add(k, f"expected lo < hi, got [{value[0]!r}, {value[1]!r}]")
                elif scale == "log" and not value[0] > 0:
                    p.add(k, f"a log search scale needs lo > 0, got [{value[0]!r}, "
                             f"{value[1]!r}, \"log\"]")
                else:
                    names_.append(name)
                    bounds.append((float(value[0]), float(value[1])))
                    scales.append(scale)
    checks = {
        "objective": lambda: _string(p, tbl, "objective", "tune", _TUNE_KEYS["objective"],
                                     choices=OBJECTIVES),
        "algorithm": lambda: _string(p, tbl, "algorithm", "tune", _TUNE_KEYS["algorithm"],
                                     choices=OPTIMIZERS),
        "variant": lambda: _string(p, tbl, "variant", "tune", _TUNE_KEYS["variant"],
                                   choices=tuple(variant_names)),
        "population": lambda: _integer(p, tbl, "population", "tune",
                                       _TUNE_KEYS["population"], 2),
        "iterations": lambda: _integer(p, tbl, "iterations", "tune",
                                       _TUNE_KEYS["iterations"], 1),
        "runs": lambda: _integer(p, tbl, "runs", "tune", _TUNE_KEYS["runs"], 1),
        "seed": lambda: _integer(p, tbl, "seed", "tune", _TUNE_KEYS["seed"], 0),
        "window": lambda: _window(p, tbl, "window", "tune"),
        "conditions": lambda: _conditions(p, tbl, tuple(variant_names)),
        "aggregate": lambda: _aggregate(p, tbl),
    }
    for name, check in checks.items():
        if name in tbl:
            value = check()
            if value is not None:
                values[name] = value
    for name, minimum, strict in (("effort_weight", 0.0, False), ("penalty", 0.0, True),
                                  ("time_limit", 0.0, True), ("saturation_weight", 0.0, False),
                                  ("saturation_level", 0.0, True)):
        if name in tbl:
            value = _number(p, tbl, name, "tune", _TUNE_KEYS[name])
            if value is not None and (value <= minimum if strict else value < minimum):
                p.add(f"tune.{name}", f"expected {_TUNE_KEYS[name]}, got {value!r}")
            elif value is not None:
                values[name] = value
    if values.get("saturation_weight", 0.0) > 0.0 and "saturation_level" not in values \
            and "saturation_level" not in tbl:
        p.add("tune.saturation_level", f"expected {_TUNE_KEYS['saturation_level']}: "
                                       "saturation_weight > 0 needs the level")
    if p.count() > before:
        out.incomplete.add("tune")
    return TuneSpec(names=tuple(names_), bounds=tuple(bounds), scales=tuple(scales),
                    **values)


def _conditions(p: _Problems, tbl: Mapping[str, Any], variant_names: tuple[str, ...]
                ) -> str | tuple[str, ...] | None:
    """``[tune] conditions``: "nominal", "sweep" or a list of distinct variant names."""
    value = tbl["conditions"]
    if isinstance(value, str) and value in TUNE_CONDITIONS:
        return value
    if not isinstance(value, list) or not value:
        p.add("tune.conditions", f"expected {_TUNE_KEYS['conditions']}, got "
                                 f"{_describe(value)}")
        return None
    ok = True
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in variant_names:
            p.add(f"tune.conditions[{i}]",
                  f"expected the name of a [compare] variant (one of "
                  f"{', '.join(variant_names) or 'none: the scenario has no [compare]'}), "
                  f"got {_describe(name)}")
            ok = False
        elif name in value[:i]:
            p.add(f"tune.conditions[{i}]", f"variant {name!r} is listed twice")
            ok = False
    if ok and "variant" in tbl:
        p.add("tune.variant", "a [tune] with a list of variant conditions tunes those "
                              "systems; drop `variant` (or the list)")
        ok = False
    return tuple(value) if ok else None


def _aggregate(p: _Problems, tbl: Mapping[str, Any]) -> str | None:
    value = tbl["aggregate"]
    if isinstance(value, str) and (value in ("mean", "max") or (
            len(value) in (2, 3) and value[0] == "p" and value[1:].isdigit()
            and 1 <= int(value[1:]) <= 99)):
        return value
    p.add("tune.aggregate", f"expected {_TUNE_KEYS['aggregate']}, got {_describe(value)}")
    return None


def _sweep_value(p: _Problems, value: Any, key: str) -> Any:
    """A point's value: a finite number or a boolean (None and a problem otherwise)."""
    if isinstance(value, bool) or (_is_number(value) and math.isfinite(value)):
        return value
    p.add(key, f"expected a finite number or boolean, got {_describe(value)}")
    return None


def _distribution(p: _Problems, value: Any, key: str) -> Distribution | None:
    form = _SWEEP_KEYS["distributions"].split("= ", 1)[1]
    if (not isinstance(value, list) or not value or value[0] not in DISTRIBUTIONS
            or not all(_is_number(v) and math.isfinite(v) for v in value[1:])):
        p.add(key, f"expected {form}, got {_describe(value)}")
        return None
    kind, args = value[0], [float(v) for v in value[1:]]
    if kind in ("uniform", "loguniform"):
        if len(args) != 2 or not args[0] < args[1]:
            p.add(key, f"expected [\"{kind}\", lo, hi] with lo < hi, got {_describe(value)}")
            return None
        if kind == "loguniform" and not args[0] > 0:
            p.add(key, f"a log-uniform distribution needs lo > 0, got {args[0]!r}")
            return None
        return Distribution(kind, args[0], args[1])
    if len(args) not in (2, 4) or not args[1] > 0 or (len(args) == 4 and not (
            args[2] < args[3] and args[2] < args[0] + 10 * args[1]
            and args[3] > args[0] - 10 * args[1])):
        p.add(key, "expected [\"normal\", mean, sd] with sd > 0, or [\"normal\", mean, sd, "
                   f"lo, hi] with lo < hi overlapping mean +- 10 sd, got {_describe(value)}")
        return None
    return Distribution("normal", *args)


def _sweep(p: _Problems, doc: dict, names: set[str], variant_names: Iterable[str],
           out: ParsedScenario, metrics=None) -> SweepSpec | None:
    if "sweep" not in doc:
        return None
    before = p.count()
    tbl = _table(p, doc["sweep"], "sweep", _SWEEP_KEYS)
    if tbl is None:
        out.incomplete.add("sweep")
        return SweepSpec()
    forms = [k for k in ("grid", "points", "distributions") if k in tbl]
    if len(forms) != 1:
        p.add("sweep", "expected exactly one of `grid`, `points` or `distributions` (with "
                       f"`samples`), got {', '.join(forms) or 'none'}")
    grid, points, dists = [], [], []
    if "grid" in tbl:
        value = tbl["grid"]
        if not isinstance(value, dict) or not value:
            p.add("sweep.grid", f"expected {_SWEEP_KEYS['grid']} (at least one), "
                                f"got {_describe(value)}")
        else:
            size = 1
            for name, values in value.items():
                k = _key("sweep.grid", name)
                if _signal(p, name, k, names, "a key \"instance.parameter\"") is None:
                    continue
                if not isinstance(values, list) or not values:
                    p.add(k, f"expected a non-empty array of values, got {_describe(values)}")
                    continue
                got = [_sweep_value(p, v, f"{k}[{i}]") for i, v in enumerate(values)]
                if None not in got:
                    if len(set(map(repr, got))) != len(got):
                        p.add(k, "the values repeat: a grid point would run twice")
                    grid.append((name, tuple(got)))
                    size *= len(got)
            if size > MAX_SWEEP_POINTS:
                p.add("sweep.grid", f"the grid has {size} points, more than the "
                                    f"{MAX_SWEEP_POINTS} allowed")
    if "points" in tbl:
        value = tbl["points"]
        if not isinstance(value, list) or not value:
            p.add("sweep.points", f"expected {_SWEEP_KEYS['points']} (at least one), "
                                  f"got {_describe(value)}")
            value = []
        seen = set()
        for i, item in enumerate(value):
            k = f"sweep.points[{i}]"
            if not isinstance(item, dict):
                p.add(k, f"expected a table, got {_describe(item)}")
                continue
            label = item.get("name", f"p{i}")
            if not isinstance(label, str) or not _NAME.match(label):
                p.add(f"{k}.name", f"expected a name (letters, digits, underscore), got "
                                   f"{_describe(label)}")
                continue
            if label in seen:
                p.add(f"{k}.name", f"duplicate point name {label!r}")
                continue
            seen.add(label)
            pairs = []
            for name, v in item.items():
                if name == "name":
                    continue
                kk = _key(k, name)
                if _signal(p, name, kk, names, "\"instance.parameter\" = value") is None:
                    continue
                got = _sweep_value(p, v, kk)
                if got is not None:
                    pairs.append((name, got))
            points.append((label, tuple(pairs)))
    samples = 0
    if "distributions" in tbl:
        value = tbl["distributions"]
        if not isinstance(value, dict) or not value:
            p.add("sweep.distributions", f"expected {_SWEEP_KEYS['distributions']}, "
                                         f"got {_describe(value)}")
        else:
            for name, d in value.items():
                k = _key("sweep.distributions", name)
                if _signal(p, name, k, names, "a key \"instance.parameter\"") is None:
                    continue
                got = _distribution(p, d, k)
                if got is not None:
                    dists.append((name, got))
        if "samples" not in tbl:
            p.add("sweep.samples", f"missing: a Monte Carlo sweep needs "
                                   f"{_SWEEP_KEYS['samples']}")
    if "samples" in tbl:
        samples = _integer(p, tbl, "samples", "sweep", _SWEEP_KEYS["samples"], 1) or 0
        if samples > MAX_SWEEP_POINTS:
            p.add("sweep.samples", f"expected at most {MAX_SWEEP_POINTS} samples, "
                                   f"got {samples}")
        if "distributions" not in tbl:
            p.add("sweep.samples", "samples are drawn from `distributions`, which is missing")
    seed = _integer(p, tbl, "seed", "sweep", _SWEEP_KEYS["seed"], 0) if "seed" in tbl else 0
    variants: list[str] = []
    if "variants" in tbl:
        value = tbl["variants"]
        known = tuple(variant_names)
        if not isinstance(value, list) or not value:
            p.add("sweep.variants", f"expected {_SWEEP_KEYS['variants']}, "
                                    f"got {_describe(value)}")
        else:
            for i, v in enumerate(value):
                if v not in known:
                    p.add(f"sweep.variants[{i}]", f"unknown variant {v!r}; variants: "
                                                  f"{', '.join(known) or 'none'}")
                elif v in variants:
                    p.add(f"sweep.variants[{i}]", f"variant {v!r} given twice")
                else:
                    variants.append(v)
    rank_by = _string(p, tbl, "rank_by", "sweep", _SWEEP_KEYS["rank_by"], default="rmse",
                      choices=_RANKABLE)
    target = []
    if "target" in tbl:
        value = tbl["target"]
        errors = {e.name for e in metrics.errors} if metrics is not None else set()
        if not isinstance(value, dict) or not value:
            p.add("sweep.target", f"expected {_SWEEP_KEYS['target']}, got {_describe(value)}")
            value = {}
        for name, v in value.items():
            k = _key("sweep.target", name)
            signal, _, metric = name.rpartition(".")
            if signal not in errors or metric not in ERROR_METRIC_KEYS:
                p.add(k, f"expected \"<error>.<metric>\" with an error of [metrics] ("
                         + (", ".join(sorted(errors)) or "none") + ") and a metric of "
                         + ", ".join(ERROR_METRIC_KEYS) + f", got {name!r}")
            elif not _is_number(v) or not (v > 0 and math.isfinite(v)):
                p.add(k, f"expected a positive number, got {_describe(v)}")
            else:
                target.append((name, float(v)))
    if p.count() > before:
        out.incomplete.add("sweep")
    return SweepSpec(grid=tuple(grid), points=tuple(points), samples=samples,
                     seed=seed if seed is not None else 0, distributions=tuple(dists),
                     variants=tuple(variants), rank_by=rank_by or "rmse",
                     target=tuple(target))


# --------------------------------------------------------------------------- overrides


def _parse_value(text: str) -> Any:
    """A command-line value: integer, float, boolean, else string (quotes stripped)."""
    text = text.strip()
    if text in ("true", "false"):
        return text == "true"
    if _INT_TEXT.match(text):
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
            out[lhs.strip()] = _parse_value(rhs)
    return out


def _overrides(overrides: Iterable[str] | Mapping[str, Any] | None, names: set[str],
               variants: Iterable[str] = ()):
    """``--set [VARIANT:]inst.param=value`` strings (or a mapping) as ``[(variant, inst,
    param, value)]`` (``variant`` None: every one), and their problems, in the order given
    (file ``command line``, key ``--set``)."""
    p = _Problems("command line")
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
            value = _parse_value(rhs)
        variant, _, target = lhs.partition(":") if ":" in lhs.split(".", 1)[0] \
            else ("", "", lhs)
        variant = variant.strip() or None
        match = _SIGNAL.match(target.strip())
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
        if isinstance(value, (bool, str)) or (_is_number(value) and math.isfinite(value)):
            result.append((None if variant == "base" else variant, inst, param, value))
        else:
            p.add("--set", f"expected a finite number, boolean or string for {target}, got "
                           f"{value!r}")
    return result, p.items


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
    p = _Problems(str(path))
    out = ParsedScenario(system=System(simulation=Simulation(), instances={}))
    kind = {".ssp": "SSP package", ".ssd": "SSD"}.get(path.suffix.lower(), "scenario")
    source, problem = input_file(path, kind)
    if problem is not None:
        p.add("<file>", problem)
        out.problems = p.items
        out.incomplete.add("document")
        return out
    base_dir = source.parent
    if path.suffix.lower() in SSP_SUFFIXES:
        # An SSP reads into the document its TOML equivalent would give: the same checks.
        out.ssp_keys = {}
        doc, problems = read_ssp_document(path, out.ssp_keys)
        p.items.extend(problems)
        if problems and doc is not None:
            out.incomplete.add("ssp")
    else:
        doc = _read_toml(p, path, "<file>")
    if doc is None or _too_large(p, doc):
        out.problems = p.items
        out.incomplete.add("document")
        return out

    for name in doc:
        if name not in _TOP_KEYS:
            hint = did_you_mean(name, _TOP_KEYS)
            p.add(_key("", name), f"unknown top-level key{hint}; allowed: "
                                  f"{', '.join(_TOP_KEYS)}")
    sim, name = _simulation(p, doc, stop, out, fmus)
    slots, names = _instances(p, doc, base_dir, out, sim.fmus)
    connections = _connections(p, doc, names, out)
    record = _record(p, doc, out)
    events = _events(p, doc, names, out)
    metrics = _metrics(p, doc, names, out)
    plots = _plots(p, doc, names, out)
    _check_figure_names(p, metrics, plots)
    variants = _variants(p, doc, slots, names, base_dir, out, sim.fmus)
    tune = _tune(p, doc, names, variants, out)
    sweep = _sweep(p, doc, names, variants, out, metrics)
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
        paper=paper,
        source=source,
        name=name if name is not None else path.stem,
    )
    out.problems = p.items
    return out


def _clip(p: _Problems, window, sim: Simulation, key: str):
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
