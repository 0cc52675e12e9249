"""SSP 1.0 packages: export a resolved system, and read an SSP made by another tool.

**Export** (:func:`export_ssp`, ``cam-cosim export``) writes a ZIP with
``SystemStructure.ssd`` and the FMUs under ``resources/``. The SSD uses the standard
namespaces (``ssd:``, ``ssc:``, ``ssv:``) and holds, for one variant: each instance as an
``ssd:Component`` with its connectors (every input and output, type and unit) and its
parameters as an inline ``ssv:ParameterSet``; each connection, with an
``ssc:LinearTransformation`` when its gain or offset is not the identity; the units the
connectors use (``ssd:Units``, from the FMUs' unit definitions); and
``ssd:DefaultExperiment`` with the start and stop time. Two annotations carry the rest:
the Open Simulation Platform's ``osp:FixedStepAlgorithm`` (``baseStepSize``,
``numWorkerThreads="0"``: libcosim's serial configuration) with ``osp:StepSizeHint`` on each
component that steps slower than the base step; and ``org.cam-cosim``'s ``cam:Algorithm``
(``jacobi`` or ``gauss-seidel``, and the time grid when it is not the default), which
other tools ignore; ``org.cam-cosim.run``'s ``cam:Run`` holds the exported variant's label
and each component's ``cam:Component`` its role (plant, control...), so that the report
of a run of the package keeps them. An ``org.cam-cosim.scenario`` annotation holds, as
TOML text in a ``cam:Scenario`` element, the tables SSP has no place for -- ``[record]``,
``[metrics]``, ``[plots]`` and ``[paper]`` -- so that ``run`` of our own export records,
measures and reports as the TOML did. Events, variants, ``[tune]`` and ``[sweep]`` are left out.

**Import** (``cam-cosim run FILE.ssp``, :func:`read_ssp_document`) reads an SSP 1.0 subset --
FMU components, connectors, connections with linear transformations, parameter bindings inline
or in ``.ssv`` files, the default experiment and those two annotations -- into the same document
a TOML scenario parses to, so an SSP gets the same checks, overrides and errors as a scenario.
The tables of our ``cam:Scenario`` annotation are read into it as a TOML file's would be;
without them it records, every step, each component's output connectors (every variable if the
SSD lists none). Anything outside the subset is an error naming the element. The archive is
checked like an FMU (no absolute, ``..``, backslash or symlinked member) and extracted once per
process; XML with a document type declaration (entities) is refused.

The step size is the OSP ``baseStepSize``; without it, the file must say it in our
annotation (``cam:Algorithm step``), since SSP 1.0 has no standard step size.
"""

from __future__ import annotations

import math
import os
import posixpath
from dataclasses import replace
import tomllib
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path, PurePosixPath
from typing import Any

from typing import TYPE_CHECKING

from ..errors import FmuFileError, Problem
from ..fmi.fmu_catalog import builtin_role
from ..fmi.fmu_files import (base_unit_attributes, check_archive, distinct_files, extract_fmu,
                             unit_definitions)
from ..safe_io import CAPS, command_inputs, export_target
from .paper import paper_for_variant
from .toml_writer import dump_document, scenario_document

if TYPE_CHECKING:   # the resolver imports the scenario reader, which imports this module
    from .resolve import ResolvedSystem

__all__ = ["export_ssp", "read_ssp_document", "ssp_problems", "SSD_NAME", "NAMESPACES",
           "SSP_SUFFIXES"]

SSD_NAME = "SystemStructure.ssd"
SSP_SUFFIXES = (".ssp", ".ssd")

NAMESPACES = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cam": "http://cam-cosim.org/SSP/Annotations",
}
OSP_TYPE = "com.opensimulationplatform"
CAM_TYPE = "org.cam-cosim"
#: Our annotation of the scenario tables SSP has no place for (one element per annotation).
CAM_SCENARIO_TYPE = "org.cam-cosim.scenario"
#: Our annotation of the exported variant's run (its label).
CAM_RUN_TYPE = "org.cam-cosim.run"

#: The scenario tables our ``cam:Scenario`` annotation carries (SSP has no place for them).
CARRIED_TABLES = ("record", "metrics", "plots", "paper")
#: Characters of that annotation read at most.
MAX_CARRIED_CHARS = 1 << 20
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_PSET_TYPE = "application/x-ssp-parameter-set"
_TYPES = ("Real", "Integer", "Boolean", "String")

for _prefix, _uri in NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{tag}"


def _num(value: float) -> str:
    return repr(float(value))


# --------------------------------------------------------------------------- export


def _units(resolved: ResolvedSystem, used: set[str]) -> list[ET.Element]:
    """``ssc:Unit`` elements for the units the connectors use, from the FMUs' definitions."""
    paths = [p for p in resolved.fmu_paths.values() if p is not None]
    out = []
    for name, unit in unit_definitions(paths, used).items():
        element = ET.Element(_q("ssc", "Unit"), {"name": name})
        ET.SubElement(element, _q("ssc", "BaseUnit"), base_unit_attributes(unit))
        out.append(element)
    return out


def _value_element(parent: ET.Element, var_type: str, value) -> None:
    if var_type == "Real":
        ET.SubElement(parent, _q("ssv", "Real"), {"value": _num(value)})
    elif var_type == "Integer":
        ET.SubElement(parent, _q("ssv", "Integer"), {"value": str(int(value))})
    elif var_type == "Boolean":
        ET.SubElement(parent, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
    else:
        ET.SubElement(parent, _q("ssv", "String"), {"value": str(value)})


def system_structure(resolved: ResolvedSystem, fmu_names: dict[str, str]) -> ET.Element:
    """The ``ssd:SystemStructureDescription`` of a resolved system.

    ``fmu_names`` maps an instance to its FMU's file name under ``resources/``.
    """
    system = resolved.system
    sim = system.simulation
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": system.name})
    ssd_system = ET.SubElement(root, _q("ssd", "System"), {"name": system.name})
    elements = ET.SubElement(ssd_system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    for name, inst in system.instances.items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": name, "type": _FMU_TYPE, "source": f"resources/{fmu_names[name]}"})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for var in resolved.index.of(name).values():
            if var.causality not in ("input", "output"):
                continue
            c = ET.SubElement(connectors, _q("ssd", "Connector"),
                              {"name": var.name, "kind": var.causality})
            attrs = {"unit": var.unit} if var.type == "Real" and var.unit else {}
            ET.SubElement(c, _q("ssc", var.type if var.type in _TYPES else "Real"), attrs)
            used_units.update(attrs.values())
        if not len(connectors):
            comp.remove(connectors)
        if inst.parameters:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": name})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in inst.parameters.items():
                var = resolved.index.variable(f"{name}.{pname}")
                param = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
                _value_element(param, var.type, value)
        role = inst.role or builtin_role(inst.fmu)
        if inst.rate != 1 or role is not None:
            notes = ET.SubElement(comp, _q("ssd", "Annotations"))
        if inst.rate != 1:
            note = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": OSP_TYPE})
            ET.SubElement(note, _q("osp", "StepSizeHint"), {"value": _num(inst.rate * sim.step)})
        if role is not None:
            # The report's profile keeps the role once the FMU is a file of the package.
            note = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": CAM_TYPE})
            ET.SubElement(note, _q("cam", "Component"), {"role": role})
    if system.connections:
        conns = ET.SubElement(ssd_system, _q("ssd", "Connections"))
        for c in system.connections:
            (a, x), (b, y) = c.source.split(".", 1), c.target.split(".", 1)
            el = ET.SubElement(conns, _q("ssd", "Connection"), {
                "startElement": a, "startConnector": x, "endElement": b, "endConnector": y})
            if c.gain != 1.0 or c.offset != 0.0:
                ET.SubElement(el, _q("ssc", "LinearTransformation"),
                              {"factor": _num(c.gain), "offset": _num(c.offset)})
    units = _units(resolved, used_units)
    if units:
        holder = ET.SubElement(root, _q("ssd", "Units"))
        holder.extend(units)
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                               {"startTime": _num(sim.start), "stopTime": _num(sim.stop)})
    notes = ET.SubElement(experiment, _q("ssd", "Annotations"))
    osp = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": OSP_TYPE})
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"),
                  {"baseStepSize": _num(sim.step), "numWorkerThreads": "0"})
    cam = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": CAM_TYPE})
    ET.SubElement(cam, _q("cam", "Algorithm"), {
        "name": sim.algorithm, "step": _num(sim.step),
        **({} if sim.time_grid == "float" else {"timeGrid": sim.time_grid})})
    if sim.label is not None:
        # The variant exported: its run is labelled as the scenario's was (an annotation
        # of its own: SSP's holds one element).
        run = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": CAM_RUN_TYPE})
        ET.SubElement(run, _q("cam", "Run"), {"label": sim.label,
                                              **({"variant": system.variant_name}
                                                 if system.variant_name else {})})
    ET.indent(root)
    # After indenting: the TOML text is kept as written, its newlines included.
    if system.paper is not None:
        # One variant is exported: it is the SSP's only one, "base".
        system = replace(system, paper=paper_for_variant(system.paper, system.variant_name))
    carried = {k: v for k, v in scenario_document(system).items() if k in CARRIED_TABLES}
    holder = ET.SubElement(notes, _q("ssc", "Annotation"), {"type": CAM_SCENARIO_TYPE})
    ET.SubElement(holder, _q("cam", "Scenario"), {"format": "toml"}).text = \
        "\n" + dump_document(carried)
    return root


def export_ssp(resolved: ResolvedSystem, out: str | os.PathLike) -> Path:
    """Write a resolved system (one variant) as an SSP 1.0 package.

    Parameters
    ----------
    resolved : ResolvedSystem
    out : path
        The ``.ssp`` file; written beside and renamed, so a failure leaves nothing.

    Returns
    -------
    Path

    Raises
    ------
    UsageError
        If ``out`` does not end in ``.ssp`` or its folder does not exist.
    """
    fmu_names, files = distinct_files(resolved.fmu_paths)
    root = system_structure(resolved, fmu_names)
    text = ET.tostring(root, encoding="unicode", xml_declaration=False)
    inputs = command_inputs(resolved.system) + [p for p in resolved.fmu_paths.values() if p]
    with export_target(out, ".ssp", inputs=inputs) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_NAME, '<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n")
            for file_name, path in files.items():
                zf.write(path, f"resources/{file_name}")
    return Path(out)


# --------------------------------------------------------------------------- import


class _Reader:
    """Collects problems while an SSD is read; keys are element paths."""

    def __init__(self, file: str):
        self.file = file
        self.problems: list[Problem] = []

    def add(self, key: str, message: str) -> None:
        self.problems.append(Problem(self.file, key, message))

    def unsupported(self, el: ET.Element, key: str, allowed: tuple[str, ...]) -> None:
        """Report every child of ``el`` whose tag is not in ``allowed`` (``prefix:name``)."""
        for child in el:
            tag = _short(child.tag)
            if tag not in allowed:
                self.add(f"{key}/{tag}", f"the SSP element {tag} is not supported here; "
                         "cam-cosim reads FMU components, connectors, connections with linear "
                         "transformations, parameter bindings (inline or .ssv) and the default "
                         f"experiment (expected {', '.join(allowed) or 'no children'})")


def _short(tag: str) -> str:
    if tag.startswith("{"):
        uri, _, name = tag[1:].partition("}")
        for prefix, known in NAMESPACES.items():
            if known == uri:
                return f"{prefix}:{name}"
        return f"{{{uri}}}{name}"
    return tag


def _parse_xml(r: _Reader, data: bytes, key: str) -> ET.Element | None:
    head = data[:4096].upper()
    if b"<!DOCTYPE" in head or b"<!ENTITY" in data.upper():
        r.add(key, "XML with a document type declaration (DTD, entities) is refused")
        return None
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        r.add(key, f"not well-formed XML: {exc}")
        return None


def _float_attr(r: _Reader, el: ET.Element, name: str, key: str, default=None):
    text = el.get(name)
    if text is None:
        if default is None:
            r.add(f"{key}@{name}", f"missing attribute {name}")
        return default
    try:
        value = float(text)
    except ValueError:
        r.add(f"{key}@{name}", f"expected a number, got {text!r}")
        return None
    if not math.isfinite(value):
        r.add(f"{key}@{name}", f"expected a finite number, got {text!r}")
        return None
    return value


def _parameter_set(r: _Reader, el: ET.Element, key: str, out: dict) -> None:
    if _short(el.tag) != "ssv:ParameterSet":
        r.add(key, f"expected an ssv:ParameterSet, got {_short(el.tag)}")
        return
    r.unsupported(el, key, ("ssv:Parameters", "ssd:Annotations", "ssv:Annotations"))
    params = el.find(_q("ssv", "Parameters"))
    for i, param in enumerate(params if params is not None else ()):
        pkey = f"{key}/ssv:Parameters/ssv:Parameter[{i}]"
        if _short(param.tag) != "ssv:Parameter":
            r.unsupported(params, f"{key}/ssv:Parameters", ("ssv:Parameter",))
            continue
        name = param.get("name")
        if not name:
            r.add(pkey, "missing attribute name")
            continue
        typed = [c for c in param if _short(c.tag).split(":")[-1] in _TYPES]
        others = [c for c in param if c not in typed and _short(c.tag) != "ssv:Annotations"]
        if len(typed) != 1 or others:
            r.add(pkey, f"parameter {name!r}: expected one ssv:Real, ssv:Integer, ssv:Boolean "
                        f"or ssv:String value (Enumeration and Binary are not supported)")
            continue
        kind, text = _short(typed[0].tag).split(":")[-1], typed[0].get("value")
        if text is None:
            r.add(pkey, f"parameter {name!r}: missing attribute value")
            continue
        try:
            if kind == "Real":
                value: Any = float(text)
            elif kind == "Integer":
                value = int(text)
            elif kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                value = text in ("true", "1")
            else:
                value = text
        except ValueError:
            r.add(pkey, f"parameter {name!r}: {text!r} is not a {kind} value")
            continue
        if kind == "Real" and typed[0].get("unit"):
            pass  # a unit on a value is taken as the FMU's own (no conversion)
        out[name] = value


def _inside(root: Path, base: Path, source: str) -> Path | None:
    """``source`` (a relative URI) under ``base``, if it stays inside ``root``."""
    if "://" in source or source.startswith("/") or "\\" in source:
        return None
    path = (base / PurePosixPath(source)).resolve()
    return path if path == root or root in path.parents else None


def _package_members(path: Path) -> frozenset[str]:
    """The members of an SSP package to extract: its SSD and the files the SSD names as a
    component's or a parameter binding's ``source`` (inside the package), nothing else.
    An SSD that cannot be read names nothing (the reader then reports why)."""
    wanted = {SSD_NAME}
    infos = {info.filename: info for info in check_archive(path)}
    info = infos.get(SSD_NAME)
    if info is None or info.file_size > CAPS["SSD"]:
        return frozenset(wanted)
    try:
        with zipfile.ZipFile(path) as zf, zf.open(info) as f:
            data = f.read(CAPS["SSD"] + 1)
    except (OSError, zipfile.BadZipFile):
        return frozenset(wanted)
    ssd = _parse_xml(_Reader(str(path)), data, SSD_NAME)
    for el in ssd.iter() if ssd is not None else ():
        source = el.get("source")
        if _short(el.tag) in ("ssd:Component", "ssd:ParameterBinding") and source \
                and "://" not in source and not source.startswith("/"):
            name = posixpath.normpath(source)
            if not name.startswith("..") and name in infos:
                wanted.add(name)
    return frozenset(wanted)


def _carried_tables(r: _Reader, el: ET.Element, doc: dict, keys: dict | None) -> None:
    """Our ``cam:Scenario`` annotation: the tables SSP has no place for, as TOML text."""
    key = "DefaultExperiment/cam:Scenario"
    if el.get("format", "toml") != "toml":
        r.add(f"{key}@format", f"expected 'toml', got {el.get('format')!r}")
        return
    text = el.text or ""
    if len(text) > MAX_CARRIED_CHARS:
        r.add(key, f"holds {len(text)} characters; at most {MAX_CARRIED_CHARS} are read")
        return
    try:
        tables = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        r.add(key, f"not TOML: {exc}")
        return
    for name, value in tables.items():
        if name not in CARRIED_TABLES:
            r.add(f"{key}: {name}", f"not a table this annotation carries; expected "
                                    f"{', '.join(CARRIED_TABLES)}")
            continue
        doc[name] = value
        if keys is not None:
            keys[name] = key


def read_ssp_document(path: str | os.PathLike, keys: dict[str, str] | None = None
                      ) -> tuple[dict | None, list[Problem]]:
    """Read an SSP package (or a bare ``.ssd``) into a scenario document.

    ``keys``, when given, is filled with the SSP element each scenario key came from
    (``connections[2]`` -> ``System/Connections/ssd:Connection[4]``, ``instances.arm`` ->
    its component), for :func:`ssp_problems`.

    Returns
    -------
    doc : dict or None
        What :func:`tomllib.load` would give for the equivalent TOML scenario:
        ``simulation``, ``instances`` (absolute FMU paths, parameters, rates) and
        ``connections``. None when the file cannot be read at all.
    problems : list of Problem
        Everything outside the subset, or wrong, each naming its element.
    """
    path = Path(path)
    r = _Reader(str(path))
    try:
        if path.suffix.lower() == ".ssp":
            # The same safe, once-per-content extraction, of the SSD and what it names.
            root_dir = extract_fmu(path, members=_package_members(path))
            ssd_path = root_dir / SSD_NAME
            if not ssd_path.is_file():
                r.add("<archive>", f"no {SSD_NAME} at the top of the package")
                return None, r.problems
        else:
            root_dir, ssd_path = path.resolve().parent, path.resolve()
        data = ssd_path.read_bytes()
    except FmuFileError as exc:
        return None, [Problem(str(path), p.key, p.message) for p in exc.problems]
    except OSError as exc:
        r.add("<file>", f"cannot read {path}: {exc.strerror or exc}")
        return None, r.problems
    ssd = _parse_xml(r, data, SSD_NAME)
    if ssd is None:
        return None, r.problems
    if _short(ssd.tag) != "ssd:SystemStructureDescription":
        r.add(SSD_NAME, f"expected an ssd:SystemStructureDescription (SSP 1.0), got "
                        f"{_short(ssd.tag)}")
        return None, r.problems
    if ssd.get("version") not in ("1.0", "1.0.1"):
        r.add("SystemStructureDescription@version", f"expected SSP version 1.0, got "
                                                    f"{ssd.get('version')!r}")
    r.unsupported(ssd, "SystemStructureDescription",
                  ("ssd:System", "ssd:Units", "ssd:DefaultExperiment", "ssd:Annotations"))
    doc: dict[str, Any] = {"simulation": {}, "instances": {}, "connections": []}
    name = ssd.get("name")
    sim = doc["simulation"]
    step, algorithm = None, None
    experiment = ssd.find(_q("ssd", "DefaultExperiment"))
    hints: dict[str, float] = {}
    if experiment is not None:
        key = "DefaultExperiment"
        start = _float_attr(r, experiment, "startTime", key, default=0.0)
        stop = _float_attr(r, experiment, "stopTime", key)
        if start is not None:
            sim["start"] = start
        if stop is not None:
            sim["stop"] = stop
        r.unsupported(experiment, key, ("ssd:Annotations",))
        for note in experiment.iter(_q("ssc", "Annotation")):
            kind = note.get("type")
            if kind == OSP_TYPE:
                for fixed in note.iter(_q("osp", "FixedStepAlgorithm")):
                    step = _float_attr(r, fixed, "baseStepSize",
                                       f"{key}/osp:FixedStepAlgorithm")
            elif kind == CAM_SCENARIO_TYPE:
                for carried in note.iter(_q("cam", "Scenario")):
                    _carried_tables(r, carried, doc, keys)
            elif kind == CAM_RUN_TYPE:
                for run in note.iter(_q("cam", "Run")):
                    if run.get("label"):
                        sim["label"] = run.get("label")
            elif kind == CAM_TYPE:
                for alg in note.iter(_q("cam", "Algorithm")):
                    algorithm = alg.get("name")
                    if alg.get("timeGrid") is not None:
                        sim["time_grid"] = alg.get("timeGrid")
                    if step is None and alg.get("step") is not None:
                        step = _float_attr(r, alg, "step", f"{key}/cam:Algorithm")
    else:
        r.add("DefaultExperiment", "missing ssd:DefaultExperiment: the stop time (and the "
                                   "step, in the OSP FixedStepAlgorithm annotation) are needed")
    if step is not None:
        sim["step"] = step
    elif experiment is not None:
        r.add("DefaultExperiment/ssd:Annotations", "no step size: add the OSP annotation "
              "<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize=\"...\"/></osp:Algorithm>")
    if algorithm is not None:
        sim["algorithm"] = algorithm
    system = ssd.find(_q("ssd", "System"))
    if system is None:
        r.add("System", "missing ssd:System")
        return doc, r.problems
    if name:
        sim["name"] = name
    r.unsupported(system, "System", ("ssd:Elements", "ssd:Connections", "ssd:Annotations",
                                     "ssd:SystemGeometry", "ssd:GraphicalElements"))
    elements = system.find(_q("ssd", "Elements"))
    recorded: list[str] = []   # SSP has no recording settings: the output connectors
    for i, comp in enumerate(elements if elements is not None else ()):
        ckey = f"System/Elements/{_short(comp.tag)}[{comp.get('name') or i}]"
        if _short(comp.tag) != "ssd:Component":
            r.add(ckey, f"the SSP element {_short(comp.tag)} is not supported: only FMU "
                        "components (no nested systems or signal dictionaries)")
            continue
        cname = comp.get("name")
        if not cname:
            r.add(ckey, "missing attribute name")
            continue
        if comp.get("type", _FMU_TYPE) != _FMU_TYPE:
            r.add(f"{ckey}@type", f"expected {_FMU_TYPE}, got {comp.get('type')!r}")
        if comp.get("implementation", "any") not in ("any", "CoSimulation"):
            r.add(f"{ckey}@implementation", "only co-simulation FMUs are supported, got "
                                            f"{comp.get('implementation')!r}")
        r.unsupported(comp, ckey, ("ssd:Connectors", "ssd:ParameterBindings",
                                   "ssd:Annotations", "ssd:ElementGeometry"))
        source = comp.get("source") or ""
        fmu = _inside(root_dir, ssd_path.parent, source)
        if fmu is None or not fmu.is_file():
            r.add(f"{ckey}@source", f"the FMU {source!r} is not a file inside the package")
            continue
        table: dict[str, Any] = {"fmu": str(fmu)}
        connectors = comp.find(_q("ssd", "Connectors"))
        for conn in connectors if connectors is not None else ():
            if _short(conn.tag) == "ssd:Connector" and conn.get("kind") == "output" \
                    and conn.get("name"):
                recorded.append(f"{cname}.{conn.get('name')}")
        parameters: dict[str, Any] = {}
        bindings = comp.find(_q("ssd", "ParameterBindings"))
        for j, binding in enumerate(bindings if bindings is not None else ()):
            bkey = f"{ckey}/ssd:ParameterBindings/ssd:ParameterBinding[{j}]"
            if binding.get("type", _PSET_TYPE) != _PSET_TYPE:
                r.add(f"{bkey}@type", f"only {_PSET_TYPE} bindings are supported")
                continue
            if binding.get("prefix"):
                r.add(f"{bkey}@prefix", "a parameter binding prefix is not supported")
                continue
            r.unsupported(binding, bkey, ("ssd:ParameterValues", "ssd:Annotations"))
            if binding.get("source"):
                ssv = _inside(root_dir, ssd_path.parent, binding.get("source"))
                if ssv is None or not ssv.is_file():
                    r.add(f"{bkey}@source", f"the parameter file {binding.get('source')!r} "
                                            "is not a file inside the package")
                    continue
                element = _parse_xml(r, ssv.read_bytes(), f"{bkey}@source")
                if element is not None:
                    _parameter_set(r, element, f"{bkey}@source", parameters)
            else:
                values = binding.find(_q("ssd", "ParameterValues"))
                for pset in values if values is not None else ():
                    _parameter_set(r, pset, f"{bkey}/ssd:ParameterValues", parameters)
        if parameters:
            table["parameters"] = parameters
        for note in comp.iter(_q("osp", "StepSizeHint")):
            value = _float_attr(r, note, "value", f"{ckey}/osp:StepSizeHint")
            if value is not None:
                hints[cname] = value
        for note in comp.iter(_q("cam", "Component")):
            if note.get("role"):
                table["role"] = note.get("role")
        doc["instances"][cname] = table
        if keys is not None:
            keys[f"instances.{cname}"] = f"System/Elements/ssd:Component[{cname}]"
    if step is not None:
        for cname, hint in hints.items():
            rate = hint / step
            if not (rate >= 1 and abs(rate - round(rate)) <= 1e-9 * rate):
                r.add(f"System/Elements/ssd:Component[{cname}]/osp:StepSizeHint",
                      f"step size hint {hint!r} s is not a whole multiple of the base step "
                      f"{step!r} s")
            elif cname in doc["instances"]:
                doc["instances"][cname]["rate"] = int(round(rate))
    connections = system.find(_q("ssd", "Connections"))
    for i, conn in enumerate(connections if connections is not None else ()):
        key = f"System/Connections/ssd:Connection[{i}]"
        a, x = conn.get("startElement"), conn.get("startConnector")
        b, y = conn.get("endElement"), conn.get("endConnector")
        if not a or not b:
            r.add(key, "connections to the system's own connectors are not supported: give "
                       "startElement and endElement")
            continue
        if not x or not y:
            r.add(key, "missing startConnector or endConnector")
            continue
        entry: dict[str, Any] = {"from": f"{a}.{x}", "to": f"{b}.{y}"}
        r.unsupported(conn, key, ("ssc:LinearTransformation", "ssd:Annotations",
                                  "ssd:ConnectionGeometry"))
        lt = conn.find(_q("ssc", "LinearTransformation"))
        if lt is not None:
            factor = _float_attr(r, lt, "factor", f"{key}/ssc:LinearTransformation", 1.0)
            offset = _float_attr(r, lt, "offset", f"{key}/ssc:LinearTransformation", 0.0)
            if factor is not None:
                entry["gain"] = factor
            if offset is not None:
                entry["offset"] = offset
        if keys is not None:
            keys[f"connections[{len(doc['connections'])}]"] = key
        doc["connections"].append(entry)
    if not doc["connections"]:
        del doc["connections"]
    if recorded and "record" not in doc:
        doc["record"] = {"variables": recorded}
    return doc, r.problems


_SIMULATION_KEYS = {
    "simulation.step": "DefaultExperiment/osp:FixedStepAlgorithm@baseStepSize",
    "simulation.stop": "DefaultExperiment@stopTime",
    "simulation.start": "DefaultExperiment@startTime",
    "simulation.algorithm": "DefaultExperiment/cam:Algorithm@name",
    "simulation.time_grid": "DefaultExperiment/cam:Algorithm@timeGrid",
}
_CONNECTION_ENDS = {"from": "@startElement/@startConnector", "to": "@endElement/@endConnector",
                    "gain": "/ssc:LinearTransformation@factor",
                    "offset": "/ssc:LinearTransformation@offset"}


def ssp_problems(problems, file: str, keys: dict[str, str]) -> list[Problem]:
    """Problems found in the document read from an SSP, named by the SSP's elements.

    Parameters
    ----------
    problems : iterable of Problem
        As the resolver reports them (scenario keys such as ``connections[1].from``).
    file : str
        The SSP as the user named it.
    keys : dict
        Filled by :func:`read_ssp_document`.

    Returns
    -------
    list of Problem
        Same messages; the key is the SSP element path where one is known (the scenario
        key is kept in brackets), the file is ``file`` (command-line problems stay so).
    """
    out = []
    for p in problems:
        key = p.key
        head, dot, rest = key.partition(".")
        if key in _SIMULATION_KEYS:
            key = _SIMULATION_KEYS[key]
        elif head in CARRIED_TABLES and head in keys:
            key = keys[head]
        elif head.startswith("connections[") and head in keys:
            key = keys[head] + _CONNECTION_ENDS.get(rest, "")
        elif head == "instances" and dot:
            inst, _, what = rest.partition(".")
            if f"instances.{inst}" in keys:
                where = keys[f"instances.{inst}"]
                if what.startswith("parameters."):
                    key = f"{where}/ssd:ParameterBindings: parameter {what[11:]!r}"
                elif what == "fmu":
                    key = f"{where}@source"
                elif what == "rate":
                    key = f"{where}/osp:StepSizeHint"
                else:
                    key = where + (f" ({what})" if what else "")
        if key != p.key:
            key = f"{key} [{p.key}]"
        out.append(Problem(p.file if p.file == "command line" else file, key, p.message))
    return out
