"""FMU variables as the runtime needs them, and name resolution over a system's instances.

Each FMU's model description (read once per file content by
:func:`cam_cosim.fmi.fmu_files.model_description`) becomes a tuple of :class:`Variable` records
holding the value reference, type, causality, variability, initial, unit, start and bounds.
:class:`VariableIndex` resolves ``"instance.variable"`` names and glob patterns over the
instances of a system. :func:`value_problem` is the one rule deciding whether a value may be
given to a variable (FMI 2.0 causality/variability, section 2.2.7 of the standard; type;
declared ``min``/``max``), used when a system is resolved and when a run is given
per-run parameters.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from fnmatch import fnmatchcase
from typing import Iterable, Mapping, Sequence

from cam_cosim_fmus.models.integrators import substeps_needed

from ..fmi.fmu_files import model_description, optional_inputs, substep_limits

__all__ = [
    "Variable",
    "select_variables",
    "typed_value",
    "VariableIndex",
    "split_name",
    "variables_from_model_description",
    "read_variables",
    "value_problem",
    "substep_problem",
    "RECORDABLE_TYPES",
]

#: Variable types the observer can record (Enumeration as its integer value).
RECORDABLE_TYPES = ("Real", "Integer", "Boolean", "Enumeration")


@dataclass(frozen=True)
class Variable:
    """One FMU variable of one instance.

    Attributes
    ----------
    instance : str
        Instance name.
    name : str
        Variable name within the FMU (may contain dots).
    value_reference : int
        FMI value reference.
    type : str
        ``"Real"``, ``"Integer"``, ``"Boolean"``, ``"String"`` or ``"Enumeration"``.
    causality, variability : str
        FMI 2.0 causality and variability.
    initial : str or None
        FMI 2.0 ``initial`` (with the standard's defaults filled in by fmpy).
    unit : str or None
        Declared unit, of the variable or of its declared type.
    start : float, int, bool, str or None
        Start value, converted to the variable's type.
    min, max : float or None
        Bounds, when declared.
    optional : bool
        An input the FMU declares may stay unconnected
        (:func:`cam_cosim.fmi.fmu_files.optional_inputs`).
    max_substeps : int or None
        For a parameter the FMU declares is its integrator's largest internal step (s):
        the most internal steps one communication step may take
        (:func:`cam_cosim.fmi.fmu_files.substep_limits`).
    """

    instance: str
    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    initial: str | None = None
    unit: str | None = None
    start: object = None
    min: float | None = None
    max: float | None = None
    optional: bool = False
    max_substeps: int | None = None

    @property
    def qualified(self) -> str:
        """``"instance.variable"``."""
        return f"{self.instance}.{self.name}"

    @property
    def settable_before_start(self) -> bool:
        """May be given a value before or during initialization (FMI 2.0 table 2.2.7)."""
        if self.variability == "constant":
            return False
        if self.causality in ("calculatedParameter", "independent"):
            return False
        return (self.causality in ("parameter", "input")
                or self.initial in ("exact", "approx"))

    @property
    def settable_in_instantiated(self) -> bool:
        """May be set between ``fmi2Instantiate`` and ``fmi2EnterInitializationMode``."""
        return self.causality == "input" or (
            self.variability != "constant" and self.initial in ("approx", "exact"))

    @property
    def tunable(self) -> bool:
        """May be set between steps: an input, or a tunable parameter."""
        return self.causality == "input" or (
            self.causality == "parameter" and self.variability == "tunable")


def split_name(qualified: str) -> tuple[str, str] | None:
    """Split ``"instance.variable"`` at the first dot; None if there is no dot on either side.

    Instance names cannot contain dots; variable names may.
    """
    if not isinstance(qualified, str):
        return None
    instance, dot, variable = qualified.partition(".")
    if not dot or not instance or not variable:
        return None
    return instance, variable


def _convert(text, vtype: str):
    if text is None:
        return None
    try:
        if vtype == "Real":
            return float(text)
        if vtype in ("Integer", "Enumeration"):
            return int(text)
        if vtype == "Boolean":
            if isinstance(text, str):
                return text.strip().lower() in ("true", "1")
            return bool(text)
    except (TypeError, ValueError):
        return None
    return text


def variables_from_model_description(md, instance: str,
                                     optional: frozenset = frozenset(),
                                     substeps: Mapping[str, int] | None = None
                                     ) -> tuple[Variable, ...]:
    """Convert an fmpy model description's scalar variables to :class:`Variable` records.

    ``optional`` names the inputs that may stay unconnected; ``substeps`` the parameters
    that are a largest internal step, with their limits (see :class:`Variable`)."""
    substeps = substeps or {}
    out = []
    for v in md.modelVariables:
        dt = v.declaredType
        vtype = v.type
        unit = v.unit or (getattr(dt, "unit", None) if dt is not None else None)
        vmin = v.min if v.min is not None else (getattr(dt, "min", None) if dt else None)
        vmax = v.max if v.max is not None else (getattr(dt, "max", None) if dt else None)
        numeric = vtype in ("Real", "Integer", "Enumeration")
        out.append(Variable(
            instance=instance, name=v.name, value_reference=int(v.valueReference), type=vtype,
            causality=v.causality or "local", variability=v.variability or "continuous",
            initial=v.initial, unit=unit or None, start=_convert(v.start, vtype),
            min=float(vmin) if numeric and vmin is not None else None,
            max=float(vmax) if numeric and vmax is not None else None,
            optional=v.causality == "input" and v.name in optional,
            max_substeps=substeps.get(v.name) if v.causality == "parameter" else None))
    return tuple(out)


def read_variables(fmu_path: str | os.PathLike, instance: str) -> tuple[Variable, ...]:
    """Read an FMU's model description (cached, archive checked) and return its variables.

    Raises
    ------
    FmuFileError
        If the FMU cannot be read, is unsafe to extract, or is not FMI 2.0 co-simulation.
    """
    return variables_from_model_description(model_description(fmu_path), instance,
                                            optional_inputs(fmu_path),
                                            substep_limits(fmu_path))


class _Names(tuple):
    """A tuple of names whose ``in`` is a dictionary look-up (validation stays linear)."""

    def __new__(cls, names: Mapping[str, object]):
        obj = super().__new__(cls, names)
        obj._set = names
        return obj

    def __contains__(self, name) -> bool:
        return name in self._set


class VariableIndex:
    """Name resolution over the variables of every instance.

    Parameters
    ----------
    variables : Mapping[str, Iterable[Variable]]
        Per instance name, its variables.
    """

    def __init__(self, variables: Mapping[str, Iterable[Variable]]):
        self._by_instance: dict[str, dict[str, Variable]] = {
            inst: {v.name: v for v in vs} for inst, vs in variables.items()}
        self._instances = _Names(self._by_instance)

    @property
    def instances(self) -> tuple[str, ...]:
        """Instance names, in the order given (a tuple; ``in`` is a set look-up)."""
        return self._instances

    def of(self, instance: str) -> Mapping[str, Variable]:
        """The variables of one instance, by name, in model-description order."""
        return self._by_instance[instance]

    def find(self, qualified: str) -> Variable | None:
        """Resolve ``"instance.variable"``; None when it does not exist."""
        parts = split_name(qualified)
        if parts is None:
            return None
        inst = self._by_instance.get(parts[0])
        return None if inst is None else inst.get(parts[1])

    def variable(self, qualified: str) -> Variable:
        """Resolve ``"instance.variable"``.

        Raises
        ------
        KeyError
            If the instance or variable does not exist.
        """
        v = self.find(qualified)
        if v is None:
            raise KeyError(qualified)
        return v

    def match(self, pattern: str, types: Sequence[str] | None = RECORDABLE_TYPES
              ) -> list[Variable]:
        """Variables whose qualified name matches a glob pattern, in instance order.

        Parameters
        ----------
        pattern : str
            :func:`fnmatch.fnmatchcase` pattern over ``instance.variable``.
        types : sequence of str or None
            Keep only these types; None keeps all.
        """
        if not any(c in pattern for c in "*?["):   # a plain name: one look-up, not a scan
            v = self.find(pattern)
            return [v] if v is not None and (types is None or v.type in types) else []
        found = []
        for vs in self._by_instance.values():
            for v in vs.values():
                if (types is None or v.type in types) and fnmatchcase(v.qualified, pattern):
                    found.append(v)
        return found


def _type_problem(var: Variable, value) -> str | None:
    t = var.type
    if t == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"expected a number for Real variable '{var.name}', got {value!r}"
        if not math.isfinite(value):
            return f"expected a finite number for '{var.name}', got {value!r}"
    elif t in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int):
            return f"expected an integer for {t} variable '{var.name}', got {value!r}"
    elif t == "Boolean":
        if not isinstance(value, bool):
            return f"expected true or false for Boolean variable '{var.name}', got {value!r}"
    elif t == "String":
        if not isinstance(value, str):
            return f"expected a string for String variable '{var.name}', got {value!r}"
    if t in ("Real", "Integer", "Enumeration"):
        if var.min is not None and value < var.min:
            return f"{value!r} is below the minimum {var.min:g} of '{var.name}'"
        if var.max is not None and value > var.max:
            return f"{value!r} is above the maximum {var.max:g} of '{var.name}'"
    return None


def typed_value(var: Variable, value: float):
    """A number (a sweep point's value, a float column) as the variable's FMI type:
    ``int`` (rounded) for Integer, ``bool`` for Boolean, ``float`` otherwise."""
    if var.type == "Integer":
        return int(round(value))
    if var.type == "Boolean":
        return bool(value)
    return float(value)


def value_problem(var: Variable, value, during_run: bool = False,
                  step: float | None = None) -> str | None:
    """Why ``value`` cannot be given to ``var``, or None if it can.

    Parameters
    ----------
    var : Variable
    value : float, int, bool or str
    during_run : bool
        False: a start value (before or during initialization: a parameter, an input, or a
        variable with ``initial`` exact/approx, not constant). True: a value set between
        steps (an event: an input or a tunable parameter).
    step : float, optional
        The instance's communication step (s): a largest internal step
        (``var.max_substeps``) must not ask for more internal steps than the FMU takes
        (:func:`substep_problem`).

    Returns
    -------
    str or None
        The reason, naming what is expected.
    """
    if during_run:
        if not var.tunable:
            return (f"'{var.name}' has causality {var.causality} and variability "
                    f"{var.variability}; an event can only set an input or a tunable parameter")
    elif not var.settable_before_start:
        return (f"'{var.name}' has causality {var.causality}, variability {var.variability} "
                f"and initial {var.initial}; it cannot be set (expected a parameter, an input, "
                "or a variable with initial exact/approx, not constant)")
    return _type_problem(var, value) or substep_problem(var, value, step)


def substep_problem(var: Variable, value, step: float | None) -> str | None:
    """Why the largest internal step ``value`` (s) of ``var`` asks for more internal steps
    per communication step ``step`` (s) than the FMU takes (``var.max_substeps``), or None.
    The count is the FMU's own (:func:`cam_cosim_fmus.models.integrators.substeps_needed`)."""
    limit = var.max_substeps
    if limit is None or step is None or not (isinstance(value, (int, float)) and value > 0
                                             and step > 0):
        return None
    n = substeps_needed(float(step), float(value))
    if n <= limit:
        return None
    count = f"{n:.0f}" if math.isfinite(n) else "more than 1e308"
    return (f"{var.name} = {value!r} s takes {count} internal steps per communication step "
            f"of {step!r} s, more than the {limit} an FMU step may take; expected "
            f"{var.name} >= {step / limit:.6g} s (or a shorter step)")


def select_variables(index: VariableIndex, patterns: Sequence[str]) -> list[Variable]:
    """Variables matched by any of the glob patterns, without duplicates.

    Parameters
    ----------
    index : VariableIndex
    patterns : sequence of str
        :func:`fnmatch.fnmatchcase` patterns over ``instance.variable``; ``"time"`` is
        ignored (time is always recorded).

    Returns
    -------
    list of Variable
        Recordable variables (Real, Integer, Enumeration, Boolean), in instance order and
        model-description order within an instance.
    """
    matched: set[str] = set()
    for pattern in patterns:
        if pattern != "time":
            matched.update(v.qualified for v in index.match(pattern, types=RECORDABLE_TYPES))
    return [v for inst in index.instances for v in index.of(inst).values()
            if v.qualified in matched]
