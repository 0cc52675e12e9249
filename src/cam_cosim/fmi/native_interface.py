"""The interfaces of the native (C) FMUs, generated from the pythonfmu adapters' declarations.

A native twin of a built-in FMU must have exactly the variables of its pythonfmu FMU: the
same names, value references, causality, variability, units, start values, min/max and
descriptions. Nothing of that is written twice: this module instantiates the pythonfmu
adapter class in ``fmus/`` (its ``__init__`` declares every variable with
:meth:`cam_cosim_fmus.fmu_base.CamFmu.add_parameter` and friends) and writes, from that one
declaration,

* ``cam_variables.h``, the C header the twin is compiled with: a struct with one field per
  variable, named as in Python (the C model reads ``c->v.kp`` where the adapter reads
  ``self.kp``), the table of value references with start values and ranges, the GUID;
* ``cam_constants.h``: every numeric module constant of :mod:`cam_cosim_fmus.models` and
  :mod:`cam_cosim_fmus.fmu_base` as an exact hex-float literal (``PY_<module>_<NAME>``), for the
  model functions;
* ``modelDescription.xml``, the pythonfmu adapter's own model description with the
  co-simulation capabilities of the C library.

A variable added in Python therefore appears in C, and a C model that uses a variable or a
constant the Python side does not declare fails to compile, naming it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import keyword
import pkgutil
import re
import uuid
from dataclasses import dataclass
from types import ModuleType
from typing import Iterable
from xml.etree.ElementTree import tostring

from pythonfmu import Integer, Real

from cam_cosim_fmus import fmu_base
from cam_cosim_fmus.fmu_base import CamFmu
import cam_cosim_fmus.models as models_pkg

from ..errors import BuildError

__all__ = ["NativeVariable", "NativeInterface", "adapter_class", "interface_of",
           "python_constants", "generate_header", "generate_constants_header", "generate_model_description",
           "GENERATION_TOOL", "fmu_set_of", "guid_for"]

#: ``generationTool`` of every native FMU's model description (``cam-cosim info`` reads it).
GENERATION_TOOL = "cam-cosim native (C99)"

_C_RESERVED = frozenset("""auto break case char const continue default do double else enum
extern float for goto if inline int long register restrict return short signed sizeof static
struct switch typedef union unsigned void volatile while _Bool _Complex _Imaginary""".split())
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class NativeVariable:
    """One FMU variable as the pythonfmu adapter declares it.

    Attributes
    ----------
    name : str
        Variable name, also the C field name.
    value_reference : int
    type : str
        ``"Real"`` or ``"Integer"``.
    causality : str
        ``"parameter"``, ``"input"`` or ``"output"``.
    start : float or int
        The value the adapter's ``__init__`` gives it (the declared start).
    min, max : float or int or None
        The declared range.
    """

    name: str
    value_reference: int
    type: str
    causality: str
    start: float | int
    min: float | int | None
    max: float | int | None


@dataclass(frozen=True)
class NativeInterface:
    """Everything the generator needs of one adapter.

    Attributes
    ----------
    class_name : str
        The adapter class (``CamPid``); the pythonfmu FMU's model identifier.
    variables : tuple of NativeVariable
        In value-reference order (0, 1, ...).
    default_step : float
        The adapter's ``default_experiment.step_size`` (s).
    instance : CamFmu
        The adapter instance the declarations were read from.
    """

    class_name: str
    variables: tuple[NativeVariable, ...]
    default_step: float
    instance: CamFmu

    @property
    def model_identifier(self) -> str:
        """Model identifier of the native twin (names its shared library)."""
        return f"{self.class_name}Native"


def adapter_class(module_name: str) -> type[CamFmu]:
    """The one :class:`CamFmu` subclass defined in an adapter module of ``fmus/``.

    Parameters
    ----------
    module_name : str
        Module name of the adapter (``cam_cosim_fmus.pid``).
    """
    module = importlib.import_module(module_name)
    classes = [obj for obj in vars(module).values()
               if inspect.isclass(obj) and issubclass(obj, CamFmu)
               and obj.__module__ == module.__name__]
    if len(classes) != 1:
        raise BuildError(f"{module_name}: expected one CamFmu subclass, found "
                         f"{[c.__name__ for c in classes] or 'none'}")
    return classes[0]


def interface_of(cls: type[CamFmu]) -> NativeInterface:
    """Read the declared variables of an adapter class by instantiating it.

    Raises
    ------
    BuildError
        If a variable name cannot be a C identifier, a type is neither Real nor Integer,
        or value references are not 0, 1, 2, ... (the C table is indexed by them).
    """
    instance = cls(instance_name="cam_cosim_native_generator")
    variables = []
    for vr, var in instance.vars.items():
        name = var.name
        if not _IDENTIFIER.match(name) or name in _C_RESERVED or keyword.iskeyword(name):
            raise BuildError(f"{cls.__name__}: variable {name!r} cannot be a C field name")
        if vr != len(variables):
            raise BuildError(f"{cls.__name__}: value references are not consecutive at "
                             f"{name!r} ({vr})")
        if isinstance(var, Real):
            kind = "Real"
        elif isinstance(var, Integer):
            kind = "Integer"
        else:
            raise BuildError(f"{cls.__name__}: {name!r} is {type(var).__name__}; native FMUs "
                             "have Real and Integer variables only")
        meta = instance._meta.get(name, {})
        variables.append(NativeVariable(
            name=name, value_reference=vr, type=kind, causality=var.causality.name,
            start=getattr(instance, name), min=meta.get("min"), max=meta.get("max")))
    step = cls.default_experiment.step_size
    return NativeInterface(cls.__name__, tuple(variables), float(step), instance)


def _c_double(value: float) -> str:
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise BuildError(f"constant {value!r} has no C literal here")
    return f"{value.hex()} /* {value!r} */"


def _c_integer(value: int) -> str | None:
    if -(1 << 63) <= value < 0:
        return f"INT64_C({value})"
    if 0 <= value < (1 << 64):
        return f"UINT64_C({value:#x})"
    return None  # does not fit any C integer: not exported


def python_constants(modules: Iterable[ModuleType]) -> dict[str, str]:
    """C macro definitions for the numeric module constants of ``modules``.

    A module constant is a module-level name in capitals (a leading underscore dropped)
    bound to an int or a float (not a bool), or to a dataclass instance, whose int and float
    fields are exported as ``<NAME>_<field>``.

    Returns
    -------
    dict
        Macro name (``PY_<module>_<NAME>``) -> C literal (exact: floats as hex floats).
    """
    out: dict[str, str] = {}

    def put(macro: str, value) -> None:
        if isinstance(value, bool):
            return
        if isinstance(value, float):
            literal = _c_double(value)
        elif isinstance(value, int):
            literal = _c_integer(value)
            if literal is None:
                return
        else:
            return
        if macro in out:
            raise BuildError(f"two Python constants map to the C name {macro}")
        out[macro] = literal

    for module in modules:
        short = module.__name__.rsplit(".", 1)[-1]
        for name, value in vars(module).items():
            bare = name.lstrip("_")
            if not bare or not re.match(r"^[A-Z][A-Z0-9_]*$", bare):
                continue
            if dataclasses.is_dataclass(value) and not isinstance(value, type):
                for f in dataclasses.fields(value):
                    put(f"PY_{short}_{bare}_{f.name}", getattr(value, f.name))
            else:
                put(f"PY_{short}_{bare}", value)
    return out


def _model_modules() -> list[ModuleType]:
    names = sorted(m.name for m in pkgutil.iter_modules(models_pkg.__path__))
    return [fmu_base] + [importlib.import_module(f"cam_cosim_fmus.models.{n}") for n in names]


def generate_header(interface: NativeInterface, guid: str) -> str:
    """The C header ``cam_variables.h`` of one native FMU.

    Parameters
    ----------
    interface : NativeInterface
        The adapter's declarations.
    guid : str
        The GUID written to the model description (``{...}``).
    """
    lines = [
        "/* Generated by cam_cosim.fmi.native_interface from the pythonfmu adapter "
        f"{interface.class_name}: do not edit. */",
        "#ifndef CAM_VARIABLES_H",
        "#define CAM_VARIABLES_H",
        "",
        f'#define MODEL_IDENTIFIER "{interface.model_identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define MODEL_DEFAULT_STEP {_c_double(interface.default_step)}",
        "",
        "typedef struct {",
    ]
    for v in interface.variables:
        ctype = "double" if v.type == "Real" else "fmi2Integer"
        lines.append(f"    {ctype} {v.name};  /* vr {v.value_reference}, {v.causality} */")
    lines += ["} CamVariables;", ""]
    for v in interface.variables:
        lines.append(f"#define VR_{v.name} {v.value_reference}")
    lines += ["", "static const CamVariable CAM_VARIABLES[] = {"]
    causality = {"parameter": "CAM_PARAMETER", "input": "CAM_INPUT", "output": "CAM_OUTPUT"}
    for v in interface.variables:
        kind = "CAM_REAL" if v.type == "Real" else "CAM_INTEGER"
        start = _c_double(float(v.start)) if v.type == "Real" else f"{int(v.start)}.0"
        lo = ("1", _c_double(v.min)) if v.min is not None else ("0", "0.0")
        hi = ("1", _c_double(v.max)) if v.max is not None else ("0", "0.0")
        lines.append(f'    {{"{v.name}", {kind}, {causality[v.causality]}, '
                     f"offsetof(CamVariables, {v.name}), {start}, {lo[0]}, {lo[1]}, "
                     f"{hi[0]}, {hi[1]}}},")
    lines += ["};", ""]
    # A joint controller's coefficient_parameters (fmu_base.JointControllerFmu): the
    # parameters its coefficients are a function of, in order.
    coefficient = tuple(getattr(type(interface.instance), "coefficient_parameters", ()))
    if coefficient:
        known = {v.name for v in interface.variables}
        unknown = [n for n in coefficient if n not in known]
        if unknown:
            raise BuildError(f"{interface.class_name}.coefficient_parameters names "
                             f"{unknown}, which it does not declare")
        lines += ["/* CamFmu subclass coefficient_parameters, in order */",
                  f"#define JC_N_PARAMETERS {len(coefficient)}",
                  # argument names no FMU variable can have (a field may be called p)
                  "#define JC_PARAMETERS(cam_c_, cam_p_) do { \\"]
        lines += [f"        (cam_p_)[{i}] = (double)(cam_c_)->v.{n}; \\"
                  for i, n in enumerate(coefficient)]
        lines += ["    } while (0)", ""]
    lines += ['#include "cam_constants.h"', "", "#endif", ""]
    return "\n".join(lines)


def generate_constants_header() -> str:
    """The C header ``cam_constants.h``: every numeric module constant of
    :mod:`cam_cosim_fmus.models` and :mod:`cam_cosim_fmus.fmu_base`, exact, as
    ``PY_<module>_<NAME>`` (the model functions in ``fmus/models`` include it, and
    nothing else generated).
    """
    lines = ["/* Generated by cam_cosim.fmi.native_interface from the numeric module constants of",
             " * cam_cosim_fmus.models and cam_cosim_fmus.fmu_base: do not edit. */",
             "#ifndef CAM_CONSTANTS_H", "#define CAM_CONSTANTS_H", "", "#include <stdint.h>",
             ""]
    for macro, literal in sorted(python_constants(_model_modules()).items()):
        lines.append(f"#define {macro} {literal}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def generate_model_description(interface: NativeInterface, guid: str) -> bytes:
    """The native twin's ``modelDescription.xml``: the adapter's own, for a C library.

    The variables, units, default experiment, log categories and model structure are those
    pythonfmu writes for the adapter (through :meth:`CamFmu.to_xml`); what changes is what
    belongs to the implementation: the model identifier, the GUID, the generation tool, and
    ``needsExecutionTool = false`` (nothing but the shared library is needed).
    """
    root = interface.instance.to_xml({
        "needsExecutionTool": False,
        "canHandleVariableCommunicationStepSize": True,
        "canGetAndSetFMUstate": True,
        "canSerializeFMUstate": True,
    })
    root.set("guid", guid)
    root.set("generationTool", GENERATION_TOOL)
    root.attrib.pop("generationDateAndTime", None)  # a reproducible build
    cosim = root.find("CoSimulation")
    cosim.set("modelIdentifier", interface.model_identifier)
    cosim.set("canNotUseMemoryManagementFunctions", "true")
    text = tostring(root, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + text + "\n").encode("utf-8")


def fmu_set_of(model_description) -> str:
    """Which set an FMU belongs to, from its model description (fmpy's).

    ``"native"`` for cam-cosim's C twins, ``"pythonfmu"`` for an FMU pythonfmu generated
    (ours or another's), else ``"foreign (<generationTool>)"``.
    """
    tool = model_description.generationTool or ""
    if tool == GENERATION_TOOL:
        return "native"
    if tool.startswith("PythonFMU"):
        return "pythonfmu"
    return f"foreign ({tool or 'no generationTool'})"


def guid_for(content_key: str) -> str:
    """A GUID determined by the build's content key (same sources, same GUID)."""
    return "{" + str(uuid.UUID(hashlib.sha256(content_key.encode()).hexdigest()[:32])) + "}"
