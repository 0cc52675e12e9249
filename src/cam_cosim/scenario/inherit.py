"""Scenario inheritance: a file written on top of another (``extends``).

``extends = "case_a.toml"`` (a path relative to the file) reads that scenario first -- and
whatever it extends, up to :data:`~cam_cosim.scenario.schema.MAX_EXTENDS` files -- then
puts this file's tables on top:

* tables are merged key by key, this file's values winning; keys new here come after the
  inherited ones, in this file's order;
* ``[[connections]]`` are merged by their input (``to``; an input takes one connection):
  this file's connection to an input the inherited scenario connects replaces that one
  in its place, the others are added after;
* other arrays (``[[events]]``, ``record.variables``, ``metrics.errors``, ``[paper]
  values`` ...) are values: this file's replaces the inherited one whole;
* an instance table (``[instances.NAME]``, a variant's ``instances.NAME``) that names an
  ``fmu`` other than the one the inherited slot runs replaces the inherited table whole,
  in its place: the other FMU's parameters mean nothing to the new one (as in
  ``[compare]``);
* ``drop = ["compare.table2", "record.interval"]`` leaves keys or tables of the inherited
  scenario out before this file's are merged (a dropped table this file declares again
  starts afresh, after the others);
* ``[simulation] name`` and ``description`` are each file's own, never inherited.

The result is one document, as if the file had been written out in full; a cycle or a
chain deeper than :data:`~cam_cosim.scenario.schema.MAX_EXTENDS` is refused. Every key of
it keeps the file that wrote it (:func:`flatten` returns them), so that a problem names
that file and a relative path is resolved against that file's folder.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..safe_io import input_file
from ..text import describe
from .fields import Problems, dotted, read_toml
from .schema import MAX_EXTENDS, expected

__all__ = ["Flattened", "flatten", "drop_path", "NOT_INHERITED"]

#: ``[simulation]`` keys that belong to each file (a scenario names its own results).
NOT_INHERITED = ("name", "description")


@dataclass
class Flattened:
    """A scenario with what it extends merged in.

    Attributes
    ----------
    doc : dict or None
        The merged document, without ``extends`` and ``drop`` (None when a file of the
        chain cannot be read).
    origins : dict
        Key (as :func:`~cam_cosim.scenario.fields.dotted` writes it; an array's key for all
        its entries) -> the file that wrote it.
    chain : tuple of Path
        The scenarios extended, nearest first (empty for a file that extends none).
    """

    doc: dict | None
    origins: dict[str, str]
    chain: tuple[Path, ...] = ()


# Who wrote what, as a tree beside the document: node[_FILE] is the file that wrote the key,
# node[name] the node of a key of its table. Replacing a value replaces its node (what the
# inherited value held goes with it); the keys are written out once, at the end. The two
# markers are tuples: no TOML key can be one (a key may be "").
_FILE = ("file",)
# The files of an array's entries, where they differ ([[connections]]).
_ITEMS = ("items",)


def _written(value: Any, file: str) -> dict:
    node = {_FILE: file}
    if isinstance(value, dict):
        for name, sub in value.items():
            node[name] = _written(sub, file)
    return node


def _keys(node: dict, key: str, out: dict[str, str]) -> dict[str, str]:
    for name, sub in node.items():
        if name == _ITEMS:
            out.update({f"{key}[{i}]": file for i, file in enumerate(sub)})
        elif name != _FILE:   # a TOML key
            sub_key = dotted(key, name)
            out[sub_key] = sub[_FILE]
            _keys(sub, sub_key, out)
    return out


def _target(connection: Any) -> Any:
    return connection.get("to") if isinstance(connection, dict) else None


def _connections(base: list, top: list, node: dict, file: str) -> tuple[list, dict]:
    """``[[connections]]`` merged by their input (``to``: an input has one connection):
    one of ``top`` to an input ``base`` connects replaces that one in place, the others
    come after."""
    files = list(node.get(_ITEMS) or [node.get(_FILE, file)] * len(base))
    out = list(base)
    at = {_target(c): i for i, c in enumerate(out) if isinstance(_target(c), str)}
    for connection in top:
        i = at.get(_target(connection)) if isinstance(_target(connection), str) else None
        if i is None:
            at[_target(connection)] = len(out)
            out.append(copy.deepcopy(connection))
            files.append(file)
        else:
            out[i] = copy.deepcopy(connection)
            files[i] = file
    return out, {_FILE: file, _ITEMS: files}


def _is_slot(path: tuple[str, ...]) -> bool:
    """``instances.NAME`` or ``compare.VARIANT.instances.NAME``."""
    return ((len(path) == 2 and path[0] == "instances")
            or (len(path) == 4 and path[0] == "compare" and path[2] == "instances"))


def _instance_fmu(base: dict, top: dict, name: str) -> Any:
    """The FMU the instance ``name`` runs once ``top`` is on ``base`` (None: unknown)."""
    for doc in (top, base):
        table = doc.get("instances")
        slot = table.get(name) if isinstance(table, dict) else None
        if isinstance(slot, dict) and "fmu" in slot:
            return slot["fmu"]
    return None


def _merge(base: dict, top: dict, path: tuple[str, ...], node: dict, file: str,
           fmu_of=None) -> dict:
    out = dict(base)
    if fmu_of is None:   # the top level: a variant's slot without fmu runs the instance's
        def fmu_of(instance):
            return _instance_fmu(base, top, instance)
    for name, value in top.items():
        sub_path = path + (name,)
        old = out.get(name)
        other_fmu = False
        if _is_slot(sub_path) and isinstance(old, dict) and isinstance(value, dict) \
                and "fmu" in value:
            runs = old.get("fmu", fmu_of(name) if sub_path[0] == "compare" else None)
            other_fmu = runs is not None and value["fmu"] != runs
        if isinstance(old, dict) and isinstance(value, dict) and not other_fmu:
            sub = node.setdefault(name, {_FILE: file})
            sub[_FILE] = file
            out[name] = _merge(old, value, sub_path, sub, file, fmu_of)
        elif sub_path == ("connections",) and isinstance(old, list) and isinstance(value, list):
            out[name], node[name] = _connections(old, value, node.get(name, {}), file)
        else:
            out[name] = copy.deepcopy(value)
            node[name] = _written(value, file)
    return out


def drop_path(text: Any) -> tuple[str, ...] | None:
    """A dotted key as TOML writes it (``compare.table2``, ``tune.parameters."ctrl1.kp"``)
    as its parts, or None if it is not one."""
    if not isinstance(text, str) or not text.strip():
        return None
    try:
        doc = tomllib.loads(f"{text} = 0")
    except tomllib.TOMLDecodeError:
        return None
    parts: list[str] = []
    while isinstance(doc, dict) and len(doc) == 1:
        (name, doc), = doc.items()
        parts.append(name)
    return tuple(parts) if doc == 0 else None


def _drop(p: Problems, doc: dict, node: dict, items: Any, parent: Path) -> None:
    if not isinstance(items, list):
        p.add("drop", f"expected {expected('')['drop']}, got {describe(items)}")
        return
    for i, item in enumerate(items):
        path = drop_path(item)
        if path is None:
            p.add(f"drop[{i}]", f"expected a dotted key (such as 'compare.table2' or "
                                f"'tune.parameters.\"ctrl1.kp\"'), got {item!r}")
            continue
        holder, where = doc, node
        for part in path[:-1]:
            holder = holder.get(part) if isinstance(holder, dict) else None
            where = where.get(part, {}) if isinstance(where, dict) else {}
        if not isinstance(holder, dict) or path[-1] not in holder:
            p.add(f"drop[{i}]", f"{item!r} is not in what this file inherits from "
                                f"{parent.name}; nothing to drop")
            continue
        del holder[path[-1]]
        where.pop(path[-1], None)


def flatten(p: Problems, path: Path, doc: dict, seen: tuple[Path, ...] = ()) -> Flattened:
    """The scenario ``doc`` (read from ``path``) with what it extends merged in.

    Parameters
    ----------
    p : Problems
        The problems of ``path`` (an extended file's are said against that file).
    path : Path
        The scenario file, resolved.
    doc : dict
        Its TOML document.
    seen : tuple of Path
        The files that extend this one (a cycle check).

    Returns
    -------
    Flattened
    """
    flat = _flatten(p, path, doc, seen)
    return Flattened(flat[0], _keys(flat[1], "", {}) if flat[0] is not None else {},
                     flat[2])


def _flatten(p: Problems, path: Path, doc: dict, seen: tuple[Path, ...]):
    """``(document, tree of who wrote what, chain)``; ``(None, {}, ())`` on a problem."""
    own = {k: v for k, v in doc.items() if k not in ("extends", "drop")}
    if "extends" not in doc:
        if "drop" in doc:
            p.add("drop", "drop leaves out keys of an extended scenario: this file extends "
                          "none (add extends = \"FILE.toml\")")
        return own, _written(own, str(path)), ()
    ref = doc["extends"]
    if not isinstance(ref, str) or not ref.strip():
        p.add("extends", f"expected {expected('')['extends']}, got {describe(ref)}")
        return None, {}, ()
    target = path.parent / ref
    if target.suffix.lower() != ".toml":
        p.add("extends", f"expected a TOML scenario (.toml), got {ref!r}")
        return None, {}, ()
    checked, problem = input_file(target, "scenario")
    if problem is not None:
        p.add("extends", problem + f"; paths in a scenario are relative to its folder, "
                                   f"{path.parent}")
        return None, {}, ()
    chain = (path,) + seen
    if checked in chain:
        cycle = " extends ".join(f.name for f in reversed(chain)) + f" extends {checked.name}"
        p.add("extends", f"a cycle: {cycle}; a scenario cannot extend itself")
        return None, {}, ()
    if len(chain) >= MAX_EXTENDS:
        p.add("extends", f"{' extends '.join(f.name for f in reversed(chain))} extends "
                         f"{checked.name}: more than {MAX_EXTENDS} files in a chain of "
                         "extends")
        return None, {}, ()
    parent_p = p.for_file(str(checked))
    parent_doc = read_toml(parent_p, checked, "<file>")
    if parent_doc is None:
        return None, {}, ()
    merged, node, parents = _flatten(parent_p, checked, parent_doc, chain)
    if merged is None:
        return None, {}, ()
    simulation = merged.get("simulation")
    if isinstance(simulation, dict):
        merged["simulation"] = {k: v for k, v in simulation.items() if k not in NOT_INHERITED}
        for name in NOT_INHERITED:
            node.get("simulation", {}).pop(name, None)
    if "drop" in doc:
        _drop(p, merged, node, doc["drop"], checked)
    node[_FILE] = str(path)
    merged = _merge(merged, own, (), node, str(path))
    return merged, node, (checked,) + parents
