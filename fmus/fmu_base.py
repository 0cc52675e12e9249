"""FMU-side base classes: what every cam-cosim FMU (a pythonfmu slave) is built on.

This is the exporter side, bundled into each FMU; the importer side, which loads and drives
FMUs, is :mod:`cam_cosim.fmi.slave`. Every FMU adapter in ``fmus/`` derives from
:class:`CamFmu`. The class adds, on top of :class:`pythonfmu.Fmi2Slave`, what a demanding
importer expects from a model description and what pythonfmu leaves out:

* every variable declares a unit (with a ``UnitDefinitions`` entry giving its SI base-unit
  exponents) and a description;
* parameters are ``causality="parameter"``, ``initial="exact"``, ``variability`` tunable or
  fixed; inputs carry a start value; outputs are ``initial="calculated"`` and are listed in
  ``ModelStructure/InitialUnknowns`` (pythonfmu omits that element);
* optional ``min``/``max`` on parameters, so that importers (and our scenario checker) can
  reject out-of-range values;
* FMU state get/set/serialize covers the model's *internal* state (integrator state,
  observer state, random generator state), not only the declared variables, so that a
  master can save and restore a simulation bit-identically.

This module is bundled into every FMU (under a per-FMU package name), so it may import only
the standard library and pythonfmu.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Dict, Optional
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

__all__ = ["CamFmu", "JointControllerFmu", "UNITS", "FmuModelError", "STEP_RTOL",
           "VENDOR_TOOL"]

#: Tool name of cam-cosim's vendor annotation in the model description.
VENDOR_TOOL = "cam-cosim"

#: Relative difference of two step sizes below which a joint controller keeps its
#: discretised coefficients (see :meth:`JointControllerFmu.coefficients`).
STEP_RTOL = 1e-9

#: Units used by cam-cosim FMUs, with their SI base-unit exponents
#: (kg, m, s, A, K, mol, cd, rad) as FMI 2.0 ``BaseUnit`` attributes.
UNITS: Dict[str, Dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s2/rad": {"kg": 1, "m": 2, "rad": -1},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.s2/rad2": {"kg": 1, "m": 1, "rad": -2},
    "N.m.s2/rad2": {"kg": 1, "m": 2, "rad": -2},
    "rad/(s.m)": {"rad": 1, "s": -1, "m": -1},
    "rad/(s.m.s)": {"rad": 1, "s": -2, "m": -1},
    "rad/(s.rad)": {"s": -1},
    "rad/(N.m.s2)": {"kg": -1, "m": -2, "rad": 1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "m/(s.m)": {"s": -1},
    "m/s/m": {"s": -1},
}


class FmuModelError(ValueError):
    """A parameter set makes the model meaningless (e.g. a non-positive mass)."""


class CamFmu(Fmi2Slave):
    """pythonfmu slave with units, InitialUnknowns and full internal-state save/restore.

    Subclasses declare their interface in ``__init__`` with :meth:`add_parameter`,
    :meth:`add_input` and :meth:`add_output`, list the attribute names that hold internal
    state in :attr:`state_attributes`, and implement ``do_step``.
    """

    #: Names of attributes holding internal (non-variable) state, saved by get/set FMU state.
    state_attributes: tuple = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._meta: Dict[str, Dict[str, Any]] = {}
        # Value reference -> name of the attribute of self holding a Real, for the Reals whose
        # getter / setter is pythonfmu's default one (filled by register_variable; see
        # get_real for why).
        self._real_getters: Dict[int, str] = {}
        self._real_setters: Dict[int, str] = {}
        self._optional_inputs: list = []
        self._substep_limits: Dict[str, int] = {}

    # ------------------------------------------------------------------ declaration
    def _declare(self, name: str, start: Any, unit: Optional[str], description: str,
                 causality: Fmi2Causality, variability: Optional[Fmi2Variability],
                 initial: Optional[Fmi2Initial], vmin=None, vmax=None, integer=False):
        if unit is not None and unit not in UNITS:
            raise KeyError(f"unit {unit!r} of {name!r} is not in cam_cosim UNITS")
        if not description:
            raise ValueError(f"variable {name!r} needs a description")
        setattr(self, name, int(start) if integer else float(start))
        cls = Integer if integer else Real
        self.register_variable(cls(name, causality=causality, variability=variability,
                                   initial=initial, description=description))
        self._meta[name] = {"unit": None if integer else unit, "min": vmin, "max": vmax,
                            "integer": integer}

    def add_parameter(self, name: str, start: float, unit: str, description: str,
                      vmin: Optional[float] = None, vmax: Optional[float] = None,
                      tunable: bool = True, integer: bool = False,
                      max_substeps: Optional[int] = None) -> None:
        """Declare a parameter (causality parameter, initial exact).

        Parameters
        ----------
        name : str
            Variable name; also the attribute holding its value.
        start : float
            Default value.
        unit : str
            One of :data:`UNITS` (ignored for integers).
        description : str
            What the parameter is, with sign conventions.
        vmin, vmax : float, optional
            Allowed range, written to the model description.
        tunable : bool
            ``tunable`` (may change between steps) or ``fixed`` (only before initialization).
        integer : bool
            Declare an Integer instead of a Real.
        max_substeps : int, optional
            The parameter is the largest internal step (s) of the model's integrator: a
            communication step ``h`` takes ``ceil(h / value)`` internal steps, at most this
            many (``doStep`` refuses more). Listed in the model description's
            ``VendorAnnotations`` (tool ``cam-cosim``, ``SubstepLimit``), so that a master
            can refuse such a setting before the run.
        """
        self._declare(name, start, unit, description, Fmi2Causality.parameter,
                      Fmi2Variability.tunable if tunable else Fmi2Variability.fixed,
                      Fmi2Initial.exact, vmin, vmax, integer)
        if max_substeps is not None:
            self._substep_limits[name] = int(max_substeps)

    def add_input(self, name: str, start: float, unit: str, description: str,
                  optional: bool = False) -> None:
        """Declare a continuous Real input with a start value.

        ``optional``: the input may stay unconnected, its start value being the right value
        then (e.g. the manipulator's base motion, zero for an arm on a fixed base). Listed in
        the model description's ``VendorAnnotations`` (tool ``cam-cosim``,
        ``OptionalInputs``), so that a master can leave it out of "unconnected input"
        warnings.
        """
        self._declare(name, start, unit, description, Fmi2Causality.input,
                      Fmi2Variability.continuous, None)
        if optional:
            self._optional_inputs.append(name)

    def add_output(self, name: str, start: float, unit: str, description: str) -> None:
        """Declare a continuous Real output (initial calculated)."""
        self._declare(name, start, unit, description, Fmi2Causality.output,
                      Fmi2Variability.continuous, Fmi2Initial.calculated)

    # ------------------------------------------------------------------ fast Real access
    def register_variable(self, var, nested: bool = True) -> None:
        """Register a variable (see :meth:`pythonfmu.Fmi2Slave.register_variable`).

        Also records, for a Real read and written through pythonfmu's default accessors,
        which attribute of ``self`` holds it, for :meth:`get_real` and :meth:`set_real`.
        """
        default_getter = var.getter is None
        default_setter = var.setter is None
        super().register_variable(var, nested)
        # pythonfmu's default accessors use attribute local_name of self, unless a nested
        # (dotted) name makes another object the owner; those keep pythonfmu's path.
        if isinstance(var, Real) and not (nested and "." in var.name):
            vr = var.value_reference
            if default_getter:
                self._real_getters[vr] = var.local_name
            if default_setter and var.setter is not None:
                self._real_setters[vr] = var.local_name

    def get_real(self, vrs):
        """``fmi2GetReal``: the values of Real variables ``vrs``, as a list of float.

        pythonfmu's loop checks each variable's type and calls a lambda per value on every
        call (a master calls this every step); this reads the attributes directly, in about
        0.2 to 0.6 of the time. A value reference that is not a Real with the default getter
        (another type, an unknown reference, a custom getter) goes through pythonfmu's own
        loop, so values and errors (``TypeError`` for a non-Real) are the same as its.
        """
        names = self._real_getters
        try:
            return [float(getattr(self, names[vr])) for vr in vrs]
        except KeyError:
            return super().get_real(vrs)

    def set_real(self, vrs, values) -> None:
        """``fmi2SetReal``: set Real variables ``vrs`` to ``values`` (see :meth:`get_real`).

        When a value reference has no fast path, pythonfmu's loop redoes the whole call:
        setting the attributes already set to the same values again changes nothing, and the
        rest gets pythonfmu's setters and errors.
        """
        names = self._real_setters
        try:
            for vr, value in zip(vrs, values):
                setattr(self, names[vr], value)
        except KeyError:
            super().set_real(vrs, values)

    # ------------------------------------------------------------------ helpers
    def check_range(self) -> None:
        """Raise :class:`FmuModelError` if a parameter lies outside its declared range.

        Called by subclasses in ``exit_initialization_mode`` so that a bad value set by an
        importer that ignores min/max fails loudly instead of producing garbage.
        """
        for name in self._meta:
            problem = self._range_problem(name, getattr(self, name))
            if problem is not None:
                raise FmuModelError(problem)

    def _range_problem(self, name: str, v) -> Optional[str]:
        """Why ``v`` is no value of the variable ``name`` (not finite, out of its declared
        range), or None."""
        meta = self._meta[name]
        lo, hi = meta["min"], meta["max"]
        if isinstance(v, float) and not math.isfinite(v):
            return f"{name} = {v!r} is not finite"
        if lo is not None and v < lo:
            return f"{name} = {v!r} is below its minimum {lo}"
        if hi is not None and v > hi:
            return f"{name} = {v!r} is above its maximum {hi}"
        return None

    def restored_vector(self, name: str, *sizes: int) -> tuple:
        """The internal attribute ``name`` just restored, checked and as a tuple of floats:
        a list of one of ``sizes`` finite numbers (0 allowed when listed).

        Called by :meth:`on_state_restored`; a bad value fails the restore (its twin in C
        checks the same with the same message, ``cam_check_finite``).
        """
        value = getattr(self, name)
        if not (isinstance(value, (list, tuple)) and len(value) in sizes
                and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                        for x in value)):
            kinds = ["()" if n == 0 else f"{n} numbers" for n in sizes]
            what = (f"not {kinds[0]}" if len(kinds) == 1
                    else "neither " + " nor ".join(kinds))
            self.fail(f"restored state: {name} is {what}")
        for i, x in enumerate(value):
            if not math.isfinite(x):
                self.fail(f"restored state: {name}[{i}] = {float(x)!r} is not finite")
        return tuple(float(x) for x in value)

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options: Dict[str, str] = dict()) -> Element:  # noqa: B006 (pythonfmu API)
        root = super().to_xml(model_options)
        used = sorted({m["unit"] for m in self._meta.values() if m["unit"] is not None})
        units = Element("UnitDefinitions")
        for u in used:
            ue = SubElement(units, "Unit", {"name": u})
            SubElement(ue, "BaseUnit", {k: str(v) for k, v in UNITS[u].items()})
        children = list(root)
        cosim_index = next(i for i, c in enumerate(children) if c.tag == "CoSimulation")
        root.insert(cosim_index + 1, units)
        if self._optional_inputs or self._substep_limits:
            # One element per Tool: FMI 2.0's schema allows one child in a Tool element.
            vendor = Element("VendorAnnotations")
            if self._optional_inputs:
                SubElement(SubElement(vendor, "Tool", {"name": VENDOR_TOOL}),
                           "OptionalInputs", {"names": " ".join(self._optional_inputs)})
            for name, limit in self._substep_limits.items():
                SubElement(SubElement(vendor, "Tool", {"name": VENDOR_TOOL}),
                           "SubstepLimit", {"parameter": name, "maxSubsteps": str(limit)})
            children = list(root)
            root.insert(next(i for i, c in enumerate(children) if c.tag == "ModelVariables"),
                        vendor)

        initial_unknowns = []
        for index, sv in enumerate(root.find("ModelVariables"), start=1):
            name = sv.get("name")
            meta = self._meta.get(name)
            if meta is None:
                continue
            typed = sv[0]
            if typed.tag == "Real" and typed.get("start") is not None:
                # pythonfmu writes 16 significant digits; repr round-trips exactly, so the
                # declared start is the value the model uses, to the last bit.
                typed.set("start", repr(float(getattr(self, name))))
            if meta["unit"] is not None:
                typed.set("unit", meta["unit"])
            number = (lambda v: str(int(v))) if typed.tag == "Integer" else (lambda v: repr(float(v)))
            if meta["min"] is not None:
                typed.set("min", number(meta["min"]))
            if meta["max"] is not None:
                typed.set("max", number(meta["max"]))
            if sv.get("causality") == "output":
                initial_unknowns.append(index)
        structure = root.find("ModelStructure")
        if initial_unknowns:
            iu = SubElement(structure, "InitialUnknowns")
            for index in initial_unknowns:
                SubElement(iu, "Unknown", {"index": str(index)})
        return root

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> Dict[str, Any]:
        state = {name: getattr(self, name) for name in self._meta}
        for name in self.state_attributes:
            state["__" + name] = copy.deepcopy(getattr(self, name))
        return state

    def _set_fmu_state(self, state: Dict[str, Any]) -> None:
        """Restore a state (from ``fmi2SetFMUstate``; a deserialized one is JSON), checked
        first as ``fmi2SetReal`` values are at initialization: exactly this FMU's keys,
        every variable of its type, finite and in its declared range
        (:meth:`check_range`'s messages), then the internal state (:meth:`on_state_restored`).
        A bad state fails (``fmi2Error`` with the message logged) and changes nothing."""
        problem = self._state_problem(state)
        if problem is not None:
            self.fail(f"restored state: {problem}")
        backup = self._get_fmu_state()
        self._apply_state(state)
        try:
            self.on_state_restored()
        except BaseException:
            self._apply_state(backup)
            try:
                self.on_state_restored()
            except FmuModelError:   # pragma: no cover - the state it had was fine
                pass
            raise

    def _state_problem(self, state) -> Optional[str]:
        """Why ``state`` is no state of this FMU's variables, or None."""
        expected = set(self._meta) | {"__" + name for name in self.state_attributes}
        if not isinstance(state, dict) or set(state) != expected:
            return "not a state of this FMU (other variables)"
        for name, meta in self._meta.items():
            value = state[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                    meta["integer"] and not isinstance(value, int)):
                return (f"{name} = {value!r} is not "
                        f"{'an integer' if meta['integer'] else 'a number'}")
            problem = self._range_problem(name, value if meta["integer"] else float(value))
            if problem is not None:
                return problem
        return None

    def _apply_state(self, state: Dict[str, Any]) -> None:
        for key, value in state.items():
            if key.startswith("__"):
                setattr(self, key[2:], copy.deepcopy(value))
            elif self._meta[key]["integer"]:
                setattr(self, key, int(value))
            else:
                setattr(self, key, float(value))

    def on_state_restored(self) -> None:
        """Hook for subclasses: check the internal state just restored
        (:meth:`restored_vector`; a bad one fails) and rebuild what is cached from it or
        from the parameters."""

    def fail(self, message: str) -> None:
        """Log an error message (visible to the importer's logger) and raise.

        Parameters
        ----------
        message : str
            What went wrong; the importer reports it with the instance name and time.
        """
        self.log(message, Fmi2Status.error)
        raise FmuModelError(message)


class JointControllerFmu(CamFmu):
    """Skeleton of the joint controllers: the controller-slot interface, cached coefficients.

    Every joint controller FMU has the inputs ``q_ref`` (rad), ``dq_ref`` (rad/s),
    ``ddq_ref`` (rad/s2), ``q`` (rad, measured) and ``dq`` (rad/s, measured) and the output
    ``tau`` (N.m), so that any controller fits any slot. ``do_step(t_k, h)`` computes ``tau``
    for ``[t_k, t_k + h)`` from the inputs set at ``t_k``, with ``h`` as the sample time.

    A subclass names its coefficient function (``make_coefficients``, a pure function of the
    parameters listed in ``coefficient_parameters``, in order, then ``h``) and calls
    :meth:`add_slot_interface` in ``__init__``. The coefficients are recomputed only when
    ``h`` or one of those parameters changes; the cache key holds every input, so values set
    by the master or restored with an FMU state are picked up without invalidation.
    """

    state_attributes = ("_state",)
    #: Parameter names passed, in this order and followed by ``h``, to ``make_coefficients``.
    coefficient_parameters: tuple = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._state = ()
        self._key = None
        self._coeffs = None

    def add_slot_interface(self, dq_description: str) -> None:
        """Declare the five slot inputs and the torque output.

        Parameters
        ----------
        dq_description : str
            How this controller uses the measured rate ``dq`` (some ignore it).
        """
        self.add_input("q_ref", 0.0, "rad", "reference joint angle")
        self.add_input("dq_ref", 0.0, "rad/s", "reference joint rate")
        self.add_input("ddq_ref", 0.0, "rad/s2", "reference joint acceleration")
        self.add_input("q", 0.0, "rad", "measured joint angle")
        self.add_input("dq", 0.0, "rad/s", dq_description)
        self.add_output("tau", 0.0, "N.m", "joint torque command, saturated at tau_max")

    @staticmethod
    def make_coefficients(*values):  # pragma: no cover - every subclass sets its own
        raise NotImplementedError

    def coefficients(self, h: float, t: float | None):
        """Coefficients for sample time ``h`` (s); ``t`` (s) only names the time in errors.

        The cache holds while the parameters are the same and ``h`` is within
        :data:`STEP_RTOL` (relative) of the step they were computed for: a master on an
        integer-nanosecond grid (libcosim) passes steps that differ by an ulp from one step
        to the next, which must not recompute the coefficients every step.
        """
        params = tuple(getattr(self, name) for name in self.coefficient_parameters)
        key = self._key
        if key is None or params != key[1] or abs(h - key[0]) > STEP_RTOL * key[0]:
            try:
                self._coeffs = self.make_coefficients(*params, h)
            except ValueError as exc:
                self.fail(("at initialization" if t is None else f"t = {t:.9g} s") + f": {exc}")
            self._key = (h, params)
        return self._coeffs

    def exit_initialization_mode(self):
        self.check_range()
        # Validate the gains now (with the default step) rather than at the first step.
        self.coefficients(type(self).default_experiment.step_size, None)

    def on_state_restored(self) -> None:
        """The observer state is () or three numbers; the coefficients are computed again
        from the restored parameters at the next step (a state never brings its own)."""
        self._state = self.restored_vector("_state", 0, 3)
        self._key = None

