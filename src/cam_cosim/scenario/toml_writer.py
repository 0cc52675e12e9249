"""The one TOML writer of cam-cosim: resolved scenarios and parameters files.

Python's standard library reads TOML but does not write it; :mod:`tomli_w` does, so that
what is written reads back (with :mod:`tomllib`) to the same values, floats bit for bit
(``repr``, the shortest round-trip form). This module adds what tomli-w has no notion of:
the scenario's layout (:func:`scenario_document`: tables in the order a scenario reads),
the comment a file opens with, and the check that every number is finite (TOML can hold
``inf`` and ``nan``; a scenario cannot).

* :func:`dump_scenario` writes a resolved :class:`~cam_cosim.scenario.system.System` as a scenario;
* :func:`write_parameter_file` writes ``[instance] parameter = value`` tables, which
  scenarios include with ``parameters_file`` (the tuner writes its results this way).
"""

from __future__ import annotations

import math
import numbers
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import tomli_w

from ..errors import Problem, ScenarioError
from ..fmi.fmu_catalog import DEFAULT_FMU_SET, parse_builtin
from ..safe_io import write_file
from .paper import paper_document
from .system import UNITS, Instance, Metrics, System

__all__ = ["PROVENANCE_TABLE", "toml_key", "dump_document", "dump_scenario",
           "scenario_document",
           "write_parameter_file", "leading_comment", "RESOLVED_HEADER"]


def toml_key(name: str) -> str:
    """A key as written: bare when it can be, else quoted (as :mod:`tomli_w` writes it)."""
    if _BARE_KEY.match(name):
        return name
    return tomli_w.dumps({name: 0})[: -len(" = 0\n")]


# What TOML (and tomli-w) writes without quotes.
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _plain(value: Any, where: str) -> Any:
    """``value`` as the types :mod:`tomli_w` writes (numpy scalars to Python numbers,
    tuples to lists), checked to be what a scenario can hold.

    Raises
    ------
    ScenarioError
        For a non-finite number (TOML has ``inf``/``nan``, our scenarios do not) or a type
        TOML cannot hold; ``where`` names the key.
    """
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError([Problem("<dump>", where, f"cannot write {value!r}: "
                                                          "TOML files hold finite numbers")])
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(v, where) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{where}.{k}" if where else str(k))
                for k, v in value.items()}
    raise ScenarioError([Problem("<dump>", where,
                                 f"cannot write a {type(value).__name__} to TOML")])


def dump_document(doc: Mapping[str, Any], comment: str = "") -> str:
    """TOML text of a document of nested dicts, written by :mod:`tomli_w` (floats with
    their shortest round-trip ``repr``); ``comment`` lines go first, as ``#`` lines.

    Raises
    ------
    ScenarioError
        For a non-finite number or a type TOML cannot hold.
    """
    lines = [f"# {line}" if line else "#" for line in comment.splitlines()]
    head = "\n".join(lines) + "\n\n" if lines else ""
    return head + tomli_w.dumps(_plain(doc, ""))


def _instance_doc(inst: Instance) -> dict:
    fmu = inst.fmu
    if parse_builtin(fmu) is None and inst.fmu_path is not None:
        fmu = str(inst.fmu_path)
    return {"fmu": fmu, "rate": inst.rate, "parameters": dict(inst.parameters),
            **({} if inst.role is None else {"role": inst.role})}


def _unit_name(metrics: Metrics) -> str:
    for name, scale in UNITS.items():
        if metrics.unit_label == name and math.isclose(metrics.unit_scale, scale,
                                                       rel_tol=1e-12):
            return name
    raise ScenarioError([Problem("<dump>", "metrics.unit",
                                 f"unit {metrics.unit_label!r} with scale "
                                 f"{metrics.unit_scale!r} cannot be written: the format "
                                 f"knows {', '.join(map(repr, UNITS))}")])


def _sweep_doc(s) -> dict:
    doc: dict[str, Any] = {}
    if s.grid:
        doc["grid"] = {n: list(v) for n, v in s.grid}
    if s.points:
        doc["points"] = [{"name": label, **dict(pairs)} for label, pairs in s.points]
    doc["seed"] = s.seed
    if s.distributions:
        doc["samples"] = s.samples
        doc["distributions"] = {
            n: [d.kind, d.a, d.b] + ([d.lo, d.hi] if d.lo is not None else [])
            for n, d in s.distributions}
    if s.variants:
        doc["variants"] = list(s.variants)
    doc["rank_by"] = s.rank_by
    if s.target:
        doc["target"] = dict(s.target)
    return doc


def _margins_doc(m) -> dict:
    joints = []
    for j in m.joints:
        joint = {"name": j.name, "plant_input": j.plant_input, "injection": j.injection,
                 "sign": int(j.sign)}
        if j.limit is not None:
            joint["limit"] = j.limit
        joints.append(joint)
    doc: dict[str, Any] = {
        "joints": joints,
        "points": [{"name": label, **({} if settle is None else {"settle": settle}),
                    **dict(pairs)} for label, settle, pairs in m.points],
        "settle": m.settle, "amplitude": m.amplitude, "f_min": m.f_min, "f_max": m.f_max,
        "frequencies": m.frequencies, "transient_periods": m.transient_periods,
        "periods": m.periods,
    }
    if m.variants:
        doc["variants"] = list(m.variants)
    return doc


def scenario_document(system: System) -> dict[str, Any]:
    """The TOML data of :func:`dump_scenario`: a dict per table, in the scenario's order.

    Raises
    ------
    ScenarioError
        As :func:`dump_scenario`.
    """
    sim = system.simulation
    doc: dict[str, Any] = {
        "simulation": {"name": system.name, "start": sim.start, "stop": sim.stop,
                       "step": sim.step, "algorithm": sim.algorithm,
                       **({} if sim.time_grid == "float" else {"time_grid": sim.time_grid}),
                       **({} if sim.fmus == DEFAULT_FMU_SET else {"fmus": sim.fmus}),
                       **({} if sim.label is None else {"label": sim.label}),
                       **({"description": sim.description} if sim.description else {})},
        "instances": {n: _instance_doc(i) for n, i in system.instances.items()},
        "connections": [{"from": c.source, "to": c.target, "gain": c.gain,
                         "offset": c.offset} for c in system.connections],
    }
    record: dict[str, Any] = {"variables": list(system.record.variables)}
    if system.record.interval is not None:
        record["interval"] = system.record.interval
    doc["record"] = record
    doc["events"] = [{"time": e.time, "set": e.target, "value": e.value}
                     for e in system.events]
    m = system.metrics
    metrics: dict[str, Any] = {
        "errors": [{"name": e.name, "reference": e.reference, "measured": e.measured,
                    **({} if e.window is None else {"window": list(e.window)}),
                    **({} if e.unit is None else {"unit": e.unit})}
                   for e in m.errors],
        "torques": list(m.torques), "settling_band": m.settling_band, "unit": _unit_name(m),
    }
    if m.window is not None:
        metrics["window"] = list(m.window)
    if m.saturation_level is not None:
        metrics["saturation_level"] = m.saturation_level
    doc["metrics"] = metrics
    plots: dict[str, Any] = {
        "groups": [{"name": g.name, "signals": list(g.signals),
                    **({"references": list(g.references)} if g.references else {}),
                    **({} if g.unit is None else {"unit": g.unit})}
                   for g in system.plots.groups]}
    if system.plots.trajectory:
        plots["trajectory"] = list(system.plots.trajectory)
    if system.plots.trajectory_reference:
        plots["trajectory_reference"] = list(system.plots.trajectory_reference)
    doc["plots"] = plots
    if system.variants:
        compare = {}
        for vname, variant in system.variants.items():
            entry: dict[str, Any] = {}
            if variant.label is not None:
                entry["label"] = variant.label
            entry["instances"] = {n: _instance_doc(i) for n, i in variant.instances.items()}
            compare[vname] = entry
        doc["compare"] = compare
    if system.tune is not None:
        t = system.tune
        scales = t.scales or ("linear",) * len(t.names)
        tune: dict[str, Any] = {}
        if t.names:   # a [tune] table without parameters is written without them
            tune["parameters"] = {n: ([lo, hi, "log"] if sc == "log" else [lo, hi])
                                  for n, (lo, hi), sc in zip(t.names, t.bounds, scales)}
        tune.update({
            "objective": t.objective, "effort_weight": t.effort_weight,
            "penalty": t.penalty, "algorithm": t.algorithm, "population": t.population,
            "iterations": t.iterations, "runs": t.runs, "seed": t.seed})
        if t.window is not None:
            tune["window"] = list(t.window)
        if t.time_limit is not None:
            tune["time_limit"] = t.time_limit
        if t.variant is not None:
            tune["variant"] = t.variant
        if t.conditions != "nominal":
            tune["conditions"] = (list(t.conditions) if isinstance(t.conditions, tuple)
                                  else t.conditions)
        if t.aggregate != "mean":
            tune["aggregate"] = t.aggregate
        if t.saturation_weight > 0.0:
            tune["saturation_weight"] = t.saturation_weight
        if t.saturation_level is not None:
            tune["saturation_level"] = t.saturation_level
        if t.ms_max is not None:
            tune["ms_max"] = t.ms_max
        if t.margin_weight is not None:
            tune["margin_weight"] = t.margin_weight
        doc["tune"] = tune
    if system.sweep is not None:
        doc["sweep"] = _sweep_doc(system.sweep)
    if system.margins is not None:
        doc["margins"] = _margins_doc(system.margins)
    if system.paper is not None:
        doc["paper"] = paper_document(system.paper)
    return doc


def dump_scenario(system: System) -> str:
    """Write a system as a scenario that loads back to an equal system.

    Every value is written explicitly (what the scenario extends merged in; parameters
    merged from files, inline tables and overrides; defaults; variant slots in full), and
    file FMUs as absolute paths, so that the text reproduces the run from any folder. Loading it gives a :class:`System` equal
    to ``system`` except for ``source`` (the file it was read from).

    Parameters
    ----------
    system : System

    Returns
    -------
    str
        TOML text.

    Raises
    ------
    ScenarioError
        If the system holds something the format cannot express (a non-finite number, a
        unit other than rad/deg).
    """
    doc = scenario_document(system)
    source = system.source if system.source is not None else "(no file)"
    # One line (leading_comment leaves it out): what the file extends is merged in here.
    chain = "".join(f", which extends {path}" for path in system.extends)
    comment = f"{RESOLVED_HEADER} {source}{chain}."
    description = leading_comment(system.source) if system.source is not None else ""
    if description:
        # The scenario's own description, so that the results folder says what it ran.
        comment += "\n\n" + description
    return dump_document(doc, comment=comment)


#: The first comment line of a resolved scenario (:func:`dump_scenario`).
RESOLVED_HEADER = "Resolved scenario written by cam-cosim from"


def leading_comment(path: str | Path, limit: int = 1 << 20) -> str:
    """The comment block a TOML file opens with (its description), without the ``#``.

    The first line of a resolved scenario (:data:`RESOLVED_HEADER`) is left out. An
    unreadable file, or one that is not TOML text (an SSP), has none: ``""``.

    Parameters
    ----------
    path : path-like
    limit : int
        Bytes read at most.
    """
    path = Path(path)
    if path.suffix.lower() != ".toml" or not path.is_file():
        return ""
    try:
        with open(path, "rb") as f:
            text = f.read(limit).decode("utf-8", errors="replace")
    except OSError:
        return ""
    lines = []
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped.startswith("#"):
            break
        body = stripped[1:]
        lines.append(body[1:] if body.startswith(" ") else body)
    if lines and lines[0].startswith(RESOLVED_HEADER):
        lines = lines[1:]
    return "\n".join(lines).strip("\n")


#: The table of a parameters file that says where its values come from (a name that no
#: instance can have: instance names hold no hyphen).
PROVENANCE_TABLE = "tuning-provenance"


def write_parameter_file(path: str | Path, names: Sequence[str], x: Sequence[float],
                         comment: str = "", fixed: Mapping[str, Mapping] | None = None,
                         provenance: Mapping[str, Any] | None = None) -> None:
    """Write tuned parameters as a TOML parameters file (``[instance] param = value``).

    Scenarios include it with ``parameters_file = "..."`` in an ``[instances.NAME]`` table.
    Values are written with ``repr``, so they read back bit-identically.

    Parameters
    ----------
    path : path-like
        The file to write.
    names, x
        ``instance.parameter`` names and their tuned values.
    comment : str
        Written as ``#`` lines at the top.
    fixed : mapping, optional
        Instance -> the parameters the tuned instances ran with that were not tuned (for
        example an FNTSMC-LESO's ``mbar``). They are written too, before the tuned ones, so
        that a scenario including the file reproduces the tuning's conditions exactly.
    provenance : mapping, optional
        What produced the values (scenario, step, seed, budget, objective...), written as
        the table :data:`PROVENANCE_TABLE`, which a scenario's slots never read.
    """
    by_instance: dict[str, dict[str, object]] = {}
    for name, value in zip(names, x):
        inst, param = name.split(".", 1)
        by_instance.setdefault(inst, dict((fixed or {}).get(inst, {})))[param] = float(value)
    if provenance:
        by_instance[PROVENANCE_TABLE] = dict(provenance)
    write_file(path, dump_document(by_instance, comment=comment))
