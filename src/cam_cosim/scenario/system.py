"""The description of a co-simulation system: plain, frozen data.

A scenario file (TOML, :mod:`cam_cosim.scenario.parse`) is read into a :class:`System`; so is any
other source of a system description. :func:`cam_cosim.scenario.resolve.resolve` checks a system
against its FMUs and turns it into a :class:`~cam_cosim.scenario.resolve.ResolvedSystem`, which the
runtime uses. Nothing here does FMI or I/O.

Conventions
-----------
* Variables are named ``"instance.variable"``; ``variable`` may itself contain dots.
* Times are in seconds. The master counts steps with an integer ``k`` and computes
  ``t = start + k * step``; :func:`whole_steps` is the one rule deciding whether a span is
  a whole number of steps.
* ``rate`` of an instance is an integer multiple of the base step (multi-rate).
* Where each value came from (:class:`Origin`) is kept beside it, so that a problem found
  later names the file and key the user wrote (a variant's own key, a parameters file, a
  ``--set`` override). Origins do not take part in equality.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .paper import Paper, paper_for_variant
from .schema import TUNE_DEFAULTS

__all__ = [
    "Origin", "Simulation", "Instance", "Connection", "Record", "Event", "ErrorSignal",
    "Metrics", "PlotGroup", "Plots", "Variant", "TuneSpec", "Distribution", "SweepSpec",
    "MarginJoint", "MarginsSpec",
    "System", "UNITS", "ANGLE_UNITS", "TRAJECTORY_FIGURE", "STEP_TOLERANCE", "MAX_STEPS",
    "whole_steps",
    "file_name_problem", "DEFAULT_PENALTY",
]

#: Objective value of a tuning candidate whose run fails.
DEFAULT_PENALTY = 1.0e6

#: Relative tolerance of "a whole number of steps": decimals such as 0.1 / 1e-3 are not
#: exact integers in binary floating point.
STEP_TOLERANCE = 1e-9

_FILE_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


#: The most steps a run may have: the step count, the recorded rows and the times derived
#: from them stay exact integers (far beyond any run that could finish).
MAX_STEPS = 10**12


def whole_steps(span: float, step: float) -> int | None:
    """The number of steps of ``step`` (s) in ``span`` (s), or None if it is not whole.

    This is the one rule of the project for "divides": the horizon by the step, a
    recording interval by the step. ``span / step`` must be within :data:`STEP_TOLERANCE`
    (relative) of an integer ``n >= 1``.

    Parameters
    ----------
    span, step : float
        Positive durations in seconds.

    Returns
    -------
    int or None
    """
    if not (step > 0 and span > 0 and math.isfinite(span) and math.isfinite(step)):
        return None
    ratio = span / step
    if not math.isfinite(ratio) or ratio > 2 * MAX_STEPS:   # round(inf) would raise
        return None
    n = round(ratio)
    if n < 1 or abs(ratio - n) > STEP_TOLERANCE * n:
        return None
    return int(n)


def file_name_problem(name: object) -> str | None:
    """Why ``name`` cannot become a file or folder name, or None if it can.

    Allowed: letters, digits, ``_``, ``-`` and ``.``, not ``.`` or ``..``, at most 100
    characters. Scenario names become results folders and variant names become CSV files,
    so they are checked with this before anything is written.
    """
    if not isinstance(name, str) or not name:
        return f"expected a non-empty name, got {name!r}"
    if len(name) > 100:
        return f"a name used as a file name has at most 100 characters, got {len(name)}"
    if name in (".", "..") or not _FILE_NAME.match(name):
        return (f"{name!r} becomes a file or folder name: use letters, digits, '_', '-' "
                "and '.', not '.' or '..' alone")
    return None


@dataclass(frozen=True)
class Origin:
    """Where a value was written: a file and the key in it (``--set`` for the command line)."""

    file: str
    key: str


@dataclass(frozen=True)
class Simulation:
    """``[simulation]``: start (s), stop (s), communication step (s), algorithm, time grid.

    ``stop_key`` names where the stop time came from (``simulation.stop`` or ``--stop``).

    ``fmus`` is the set of built-in FMUs that bare built-in names mean (``"pythonfmu"`` or
    ``"native"``, :mod:`cam_cosim.fmi.fmu_catalog`); the instances already hold what it gave.

    ``time_grid`` says how the communication point of step ``k`` is computed, always from
    the integer ``k`` (never accumulated): ``"float"`` (default), ``t_k = start + k*step``
    and step sizes ``r*step``; ``"nanoseconds"``, libcosim's integer-nanosecond clock,
    ``t_k = (start_ns + k*step_ns) / 1e9`` and ``(r*step_ns) / 1e9``, so that a run can be
    compared with libcosim's bit for bit (start and step must be whole nanoseconds).

    ``label`` is the label of the system's own run (a scenario without ``[compare]``, a
    resolved variant, an SSP export): in tables and legends, ``base`` when None.

    ``description`` is one line saying what the scenario is (empty when it says nothing);
    a container FMU of the scenario carries it (:mod:`cam_cosim.engine.container`).
    """

    start: float = 0.0
    stop: float = 1.0
    step: float = 1e-3
    algorithm: str = "jacobi"
    stop_key: str = field(default="simulation.stop", compare=False)
    time_grid: str = "float"
    fmus: str = "pythonfmu"
    description: str = ""
    label: str | None = field(default=None, compare=False)

    @property
    def n_steps(self) -> int:
        """Number of base communication steps from start to stop (rounded to nearest)."""
        return int(round((self.stop - self.start) / self.step))


@dataclass(frozen=True)
class Instance:
    """``[instances.NAME]``: one FMU instance.

    Attributes
    ----------
    name : str
        Instance name (unique in the system).
    fmu : str
        A built-in FMU name (``"pid"``), or the absolute path of an FMU file (paths in a
        scenario are resolved relative to the scenario file).
    fmu_path : Path or None
        Absolute path of the ``.fmu`` file; None for a built-in not yet built (resolving
        the system builds it).
    parameters : Mapping[str, float | int | bool | str]
        Start values applied before initialization (parameters and inputs' start values).
    rate : int
        Step this instance every ``rate`` base steps (>= 1).
    key : str
        The key of its table (``instances.ctrl1``, ``compare.pid.instances.ctrl1``).
    origins : Mapping[str, Origin]
        Per parameter, where its value was written (default: ``key.parameters.NAME`` of
        the system's file).
    role : str or None
        Its role in the report's profile (``plant``, ``control``...); None: that of its
        built-in FMU (:func:`cam_cosim.fmi.fmu_catalog.builtin_role`).
    """

    name: str
    fmu: str
    fmu_path: Path | None = None
    parameters: Mapping[str, object] = field(default_factory=dict)
    rate: int = 1
    key: str = field(default="", compare=False)
    origins: Mapping[str, Origin] = field(default_factory=dict, compare=False)
    role: str | None = field(default=None, compare=False)

    @property
    def table_key(self) -> str:
        """``key``, or ``instances.NAME`` for an instance built in code."""
        return self.key or f"instances.{self.name}"

    def origin(self, parameter: str, file: str) -> Origin:
        """Where ``parameter`` was written; ``file`` is the system's file."""
        found = self.origins.get(parameter)
        return found if found is not None else Origin(file, f"{self.table_key}.parameters."
                                                            f"{parameter}")


@dataclass(frozen=True)
class Connection:
    """``[[connections]]``: ``to = gain * from + offset`` (SSP linear transformation)."""

    source: str   # "instance.variable" (an output)
    target: str   # "instance.variable" (an input)
    gain: float = 1.0
    offset: float = 0.0
    key: str = field(default="", compare=False)   # "connections[3]"


@dataclass(frozen=True)
class Record:
    """``[record]``: variable names or glob patterns (``"arm.q*"``), and interval (s).

    ``interval`` None means every base step. An interval must be a whole multiple of the
    base step.
    """

    variables: tuple[str, ...] = ("*.*",)
    interval: float | None = None
    keys: tuple[str, ...] = field(default=(), compare=False)   # "record.variables[2]"


@dataclass(frozen=True)
class Event:
    """``[[events]]``: at ``time`` (s), set ``target`` (``instance.variable``) to ``value``.

    The event is applied before the step that starts at the first communication point
    ``t_k >= time``.
    """

    time: float
    target: str
    value: float | int | bool
    key: str = field(default="", compare=False)   # "events[0]"


#: Units errors can be reported in: name -> factor from the signal's SI unit (rad or m).
UNITS = {"rad": 1.0, "deg": 180.0 / math.pi, "m": 1.0}

#: The units that are angles (plots call those responses "angle").
ANGLE_UNITS = ("rad", "deg")


@dataclass(frozen=True)
class ErrorSignal:
    """One tracking error for metrics: ``e = reference - measured``, in the signals' unit.

    ``window`` and ``unit`` are the error's own; ``None`` takes ``[metrics]``'s.
    """

    name: str
    reference: str   # recorded variable name, e.g. "ref1.q_ref"
    measured: str    # e.g. "arm.q1"
    window: tuple[float, float] | None = None   # its own window (s); None: [metrics] window
    unit: str | None = None   # a key of UNITS; None: [metrics] unit
    key: str = field(default="", compare=False)   # "metrics.errors[0]"


@dataclass(frozen=True)
class Metrics:
    """``[metrics]``: which errors, the window (s), the torque signals for peak torque.

    ``settling_band`` is the fraction of the step size used for settling time (0.02 = 2 %).
    ``unit_scale`` multiplies errors before the metrics are computed (e.g. 57.29578 to
    report in degrees); ``unit_label`` names the resulting unit. ``saturation_level`` (the
    torques' unit, N m; None when not given) is the level at and above which a torque
    sample counts as at its limit.
    """

    errors: tuple[ErrorSignal, ...] = ()
    window: tuple[float, float] | None = None
    torques: tuple[str, ...] = ()
    settling_band: float = 0.02
    unit_scale: float = 1.0
    unit_label: str = "rad"
    saturation_level: float | None = None
    torque_keys: tuple[str, ...] = field(default=(), compare=False)   # "metrics.torques[1]"

    def window_of(self, sig: ErrorSignal) -> tuple[float, float] | None:
        """The window (s) an error is measured over: its own, else the common one."""
        return sig.window if sig.window is not None else self.window

    def unit_of(self, sig: ErrorSignal) -> tuple[float, str]:
        """``(scale, label)`` an error is reported in: its own unit, else the common one."""
        if sig.unit is not None:
            return UNITS[sig.unit], sig.unit
        return self.unit_scale, self.unit_label


#: File name of the 3D trajectory figure (``[plots] trajectory``).
TRAJECTORY_FIGURE = "trajectory_3d.png"


@dataclass(frozen=True)
class PlotGroup:
    """One figure of ``[plots] groups``: recorded signals against time, one panel each.

    ``references`` (as many as ``signals``, or none) are drawn dashed in their panels;
    ``unit`` (a key of :data:`UNITS`, or None for the signals' own) scales and labels them.
    """

    name: str
    signals: tuple[str, ...]
    references: tuple[str, ...] = ()
    unit: str | None = None
    key: str = field(default="", compare=False)   # "plots.groups[0]"


@dataclass(frozen=True)
class Plots:
    """``[plots]``: figures beyond the metrics' own.

    ``trajectory`` names the recorded ``(x, y, z)`` of a 3D path (m), and
    ``trajectory_reference`` its reference; both empty when there is none.
    """

    groups: tuple[PlotGroup, ...] = ()
    trajectory: tuple[str, ...] = ()
    trajectory_reference: tuple[str, ...] = ()

    def signals(self) -> list[tuple[str, str]]:
        """Every ``(key, signal)`` the figures draw, for checks that they are recorded."""
        out = []
        for g in self.groups:
            out += [(f"{g.key}.signals[{i}]", s) for i, s in enumerate(g.signals)]
            out += [(f"{g.key}.references[{i}]", s) for i, s in enumerate(g.references)]
        out += [(f"plots.trajectory[{i}]", s) for i, s in enumerate(self.trajectory)]
        out += [(f"plots.trajectory_reference[{i}]", s)
                for i, s in enumerate(self.trajectory_reference)]
        return out


@dataclass(frozen=True)
class Variant:
    """``[compare.NAME]``: replace the FMU and/or parameters of named slots (instances)."""

    name: str
    instances: Mapping[str, Instance] = field(default_factory=dict)
    label: str | None = None


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution in a Monte Carlo sweep.

    ``uniform``: on ``[a, b]``; ``loguniform``: ``log10`` uniform on ``[log10 a, log10 b]``
    (``0 < a``); ``normal``: mean ``a``, standard deviation ``b``, truncated to
    ``[lo, hi]`` when those are given (None: unbounded).
    """

    kind: str
    a: float
    b: float
    lo: float | None = None
    hi: float | None = None


@dataclass(frozen=True)
class SweepSpec:
    """``[sweep]``: the points a sweep runs every variant at.

    Exactly one of three forms: ``grid`` (every combination of each parameter's values, the
    first parameter varying slowest), ``points`` (explicit points, each a name and its
    ``(parameter, value)`` pairs) or Monte Carlo (``samples`` points drawn with ``seed``
    from ``distributions``). ``variants`` limits the variants swept (empty: all);
    ``rank_by`` is the error metric whose sum over the error signals ranks the variants;
    ``target`` (``("joint1.rmse", 0.492), ...``) the metric values every run is scored
    against (the paper's, say): ``summary.md`` ranks the runs by their distance to it.
    """

    grid: tuple[tuple[str, tuple], ...] = ()
    points: tuple[tuple[str, tuple[tuple[str, object], ...]], ...] = ()
    samples: int = 0
    seed: int = 0
    distributions: tuple[tuple[str, Distribution], ...] = ()
    variants: tuple[str, ...] = ()
    rank_by: str = "rmse"
    target: tuple[tuple[str, float], ...] = ()

    @property
    def mode(self) -> str:
        """``"grid"``, ``"points"`` or ``"montecarlo"``."""
        return "grid" if self.grid else ("points" if self.points else "montecarlo")

    @property
    def names(self) -> tuple[str, ...]:
        """Every ``instance.parameter`` a point may set, in order of first mention."""
        if self.grid:
            return tuple(n for n, _ in self.grid)
        if self.points:
            return tuple(dict.fromkeys(n for _, pairs in self.points for n, _ in pairs))
        return tuple(n for n, _ in self.distributions)


@dataclass(frozen=True)
class MarginJoint:
    """One loop of ``[margins] joints``: where it is broken.

    Attributes
    ----------
    name : str
        Names the loop in the outputs (``joint1``).
    plant_input : str
        ``instance.input`` the controller's output drives (``arm.u1``): the break point.
    injection : str
        ``instance.input`` of the same instance the injection is added through
        (``arm.tau_m1``).
    sign : float
        How the injection variable enters the plant input: the plant receives
        ``plant_input + sign * injection`` (``-1`` for a load torque subtracted from it).
    limit : str or None
        ``instance.parameter`` holding the plant's torque limit (``arm.u_max``): an
        injection that drives the plant input to it is refused.
    """

    name: str
    plant_input: str
    injection: str
    sign: float = -1.0
    limit: str | None = None
    key: str = field(default="", compare=False)   # "margins.joints[0]"


@dataclass(frozen=True)
class MarginsSpec:
    """``[margins]``: the loops, the operating points and the multisine of
    ``cam-cosim margins``.

    ``points`` are ``(name, settle, ((parameter, value), ...))``: each the parameters the
    point sets for its runs (the reference sources', say) and the time (s) the loop is
    given to reach it before the injection starts (None: ``settle``). Amplitude in the
    injection's unit (N.m for a torque); frequencies in Hz.
    """

    joints: tuple[MarginJoint, ...] = ()
    points: tuple[tuple[str, float | None, tuple[tuple[str, object], ...]], ...] = ()
    settle: float = 1.0
    amplitude: float = 0.05
    f_min: float = 0.5
    f_max: float = 250.0
    frequencies: int = 60
    transient_periods: float = 1
    periods: int = 1
    variants: tuple[str, ...] = ()


@dataclass(frozen=True)
class TuneSpec:
    """``[tune]``: what the tuner searches and how, with defaults filled in.

    Attributes
    ----------
    names : tuple of str
        ``instance.parameter`` names, in vector order.
    bounds : tuple of (float, float)
        Lower and upper bound of each parameter, in the parameter's unit.
    scales : tuple of str
        ``"linear"`` or ``"log"`` per parameter. The optimizer searches a log-scaled
        parameter uniformly in ``log10`` of its value, so that bounds spanning decades
        (an observer bandwidth of 10 to 1000 rad/s) are explored evenly; candidates are
        mapped back to values before they are evaluated, logged or reported.
    objective : str
        One of :data:`cam_cosim.scenario.schema.OBJECTIVES`.
    effort_weight : float
        Weight of the control-effort term (1/(N²·m²·s) times the objective's unit).
    saturation_weight : float
        Weight of the saturated-time term (1/s times the objective's unit): the time each
        ``[metrics]`` torque spends at ``|τ| >= saturation_level``, summed.
    saturation_level : float or None
        The level (N·m, the torques' unit) at and above which a torque counts as saturated;
        needed when ``saturation_weight > 0``.
    window : (float, float) or None
        Integration window (s); None means the whole run.
    penalty : float
        Value given to a failed candidate.
    time_limit : float or None
        Wall-time limit of one evaluation (s).
    algorithm : str
        Default optimizer when none is named on the command line.
    population, iterations : int
        Population size N and iterations T of each run.
    runs : int
        Independent runs; run ``k`` uses the seed ``seed + k``.
    seed : int
        Base seed.
    variant : str or None
        Tune the system of this ``[compare.NAME]`` variant instead of the base system.
    conditions : str or tuple of str
        ``"nominal"``: score a candidate on the system as it is; ``"sweep"``: on every
        point of ``[sweep]`` (robust tuning), the point's parameters applied with the
        candidate's; a tuple of ``[compare]`` variant names: on each of those systems
        (robust tuning over variants: other postures, plants or FMUs in the other slots).
    aggregate : str
        How the conditions' objectives make the score: ``"mean"``, ``"max"`` (the worst
        case) or ``"pNN"``, the NN-th percentile (linear interpolation, NN in 1..99).
    ms_max : float or None
        The margin condition: the largest sensitivity peak ``Ms`` (1) allowed over every
        ``[margins]`` point and joint; None: no margin condition.
    margin_weight : float or None
        None: ``ms_max`` is a hard constraint (a candidate above it gets ``penalty``); a
        positive number: a soft penalty, ``margin_weight * (Ms - ms_max)`` (objective units
        per unit of ``Ms``) added beyond ``ms_max``.
    """

    names: tuple[str, ...] = ()
    bounds: tuple[tuple[float, float], ...] = ()
    scales: tuple[str, ...] | None = None
    objective: str = "itae"
    effort_weight: float = 0.0
    saturation_weight: float = 0.0
    saturation_level: float | None = None
    window: tuple[float, float] | None = None
    penalty: float = DEFAULT_PENALTY
    time_limit: float | None = None
    algorithm: str = TUNE_DEFAULTS["algorithm"]
    population: int = TUNE_DEFAULTS["population"]
    iterations: int = TUNE_DEFAULTS["iterations"]
    runs: int = TUNE_DEFAULTS["runs"]
    seed: int = TUNE_DEFAULTS["seed"]
    variant: str | None = None
    conditions: str | tuple[str, ...] = "nominal"
    aggregate: str = "mean"
    ms_max: float | None = None
    margin_weight: float | None = None

    def _log_mask(self) -> np.ndarray:
        scales = self.scales or ("linear",) * len(self.names)
        return np.array([s == "log" for s in scales], dtype=bool)

    def search_bounds(self) -> list[tuple[float, float]]:
        """Bounds in the optimizer's coordinates (``log10`` of log-scaled parameters)."""
        mask = self._log_mask()
        return [(math.log10(lo), math.log10(hi)) if m else (lo, hi)
                for (lo, hi), m in zip(self.bounds, mask)]

    def to_values(self, U):
        """Map optimizer coordinates (one row per candidate, or one vector) to values."""
        U = np.asarray(U, dtype=float)
        mask = self._log_mask()
        if not mask.any():
            return U
        X = U.copy()
        X[..., mask] = 10.0 ** U[..., mask]
        # 10**log10(hi) may round past hi: keep values inside the declared bounds exactly.
        lo = np.array([b[0] for b in self.bounds])
        hi = np.array([b[1] for b in self.bounds])
        return np.clip(X, lo, hi)


@dataclass(frozen=True)
class System:
    """A whole system description, as read from a scenario.

    Attributes
    ----------
    simulation : Simulation
    instances : Mapping[str, Instance]
        In declaration order.
    connections, record, events, metrics, plots
        As in the scenario.
    variants : Mapping[str, Variant]
        ``[compare.NAME]`` tables, in order.
    tune : TuneSpec or None
        ``[tune]``.
    sweep : SweepSpec or None
        ``[sweep]``.
    margins : MarginsSpec or None
        ``[margins]``: the operating points ``cam-cosim margins`` measures the loops at.
    paper : Paper or None
        ``[paper]``: the paper's values and captions (:mod:`cam_cosim.scenario.paper`); data only.
    source : Path or None
        The scenario file, for messages and for resolving relative paths.
    name : str
        Scenario name (file stem unless ``[simulation] name`` says otherwise).
    variant_name : str or None
        Set by :meth:`with_variant`: the variant this system is.
    extends : tuple of Path
        The scenarios the file extends, nearest first (``extends``; the system holds what
        they give, merged): where it came from, not part of what it is.
    key_files : mapping
        The keys (dotted, as problems name them) written elsewhere than in ``source``: by a
        scenario it extends, or by the command line (``"command line"``; a ``--set`` of a
        ``[simulation]`` key). A key not there is ``source``'s.
    overrides : mapping
        The ``--set`` values the system was loaded with, as given:
        ``{"[VARIANT:]instance.parameter" or "simulation.KEY": value}`` (what a tuning
        records, and must be resumed with).
    """

    simulation: Simulation
    instances: Mapping[str, Instance]
    connections: tuple[Connection, ...] = ()
    record: Record = field(default_factory=Record)
    events: tuple[Event, ...] = ()
    metrics: Metrics = field(default_factory=Metrics)
    plots: Plots = field(default_factory=Plots)
    variants: Mapping[str, Variant] = field(default_factory=dict)
    tune: TuneSpec | None = None
    sweep: SweepSpec | None = None
    margins: MarginsSpec | None = None
    paper: Paper | None = None
    source: Path | None = None
    name: str = "scenario"
    variant_name: str | None = None
    extends: tuple[Path, ...] = field(default=(), compare=False, repr=False)
    key_files: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)
    overrides: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def file(self) -> str:
        """The source file as a string, for problems (``"<scenario>"`` if built in code)."""
        return str(self.source) if self.source is not None else "<scenario>"

    def with_variant(self, variant: Variant | str | None) -> "System":
        """The system with a variant's slots applied (``variant_name`` set, no variants).

        Parameters
        ----------
        variant : Variant, str or None
            A variant, or the name of one of :attr:`variants`; None returns ``self``.

        Raises
        ------
        KeyError
            For an unknown variant name.
        """
        if variant is None:
            return self
        if isinstance(variant, str):
            variant = self.variants[variant]
        instances = dict(self.instances)
        instances.update(variant.instances)
        # The paper's values of this variant are now those of the system's only one.
        paper = None if self.paper is None else paper_for_variant(self.paper, variant.name)
        # Its label goes with it: the system's own run (resolved/<variant>.toml, an SSP
        # export) is labelled as the variant was.
        simulation = replace(self.simulation, label=variant.label or variant.name)
        # Its operating points stay; the variants [margins] names are gone with [compare].
        margins = None if self.margins is None else replace(self.margins, variants=())
        return replace(self, instances=instances, variants={}, variant_name=variant.name,
                       paper=paper, simulation=simulation, margins=margins)

    def runnable(self, names: Sequence[str] | None = None) -> list[Variant]:
        """The variants a run runs: those named, else every ``[compare]`` variant, else the
        base system as the variant ``base``.

        Unknown names are not checked here (see
        :func:`cam_cosim.scenario.resolve.resolve_scenario`).
        """
        if not self.variants:
            return [Variant(name="base", instances={}, label=self.simulation.label or "base")]
        if not names:
            return list(self.variants.values())
        return [self.variants[n] for n in names if n in self.variants]
