"""Test doubles for the co-simulation runtime: pure-Python slaves and tiny test FMUs.

:class:`MockSlave` has the interface of :class:`cam_cosim.fmi.slave.FmuSlave` (lifecycle, batched
``get_real``/``set_real`` on :class:`~cam_cosim.fmi.slave.RealBuffer`, typed setters) and enforces
the FMI 2.0 rules the master must respect (what may be set in which state, stepping only after
initialization), so the algorithms and the execution are tested without FMUs. Like a
PythonFMU FMU, its ``reset`` forgets every value set before.

:func:`build_test_fmus` builds four PythonFMU FMUs once per test session: a gain with direct
feed-through, a discrete integrator, one that raises inside ``do_step`` at a given time, and one
whose output turns NaN at a given time. Their module and class names are unique (``cct_*``),
since PythonFMU FMUs loaded in one process share Python's module cache.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

from cam_cosim.errors import FmuCallError
from cam_cosim.scenario.variables import Variable

__all__ = ["MockVar", "MockSlave", "Integrator", "Constant", "Gain", "NullSlave",
           "mock_factory", "build_test_fmus", "TEST_FMU_SCRIPTS", "short_case_b", "short_case_a",
           "fmu_with_identifier"]


@dataclass(frozen=True)
class MockVar:
    """Declaration of a mock variable (FMI 2.0 attributes)."""

    name: str
    causality: str
    variability: str = "continuous"
    start: object = 0.0
    type: str = "Real"
    initial: str | None = None
    unit: str | None = None
    min: float | None = None
    max: float | None = None


def _initial(v: MockVar) -> str | None:
    if v.initial is not None:
        return v.initial
    if v.causality in ("parameter", "input"):
        return "exact"
    if v.causality == "output":
        return "calculated"
    return None


class MockSlave:
    """Pure-Python slave. Subclasses define ``SPEC`` and override the model hooks.

    Hooks: :meth:`on_init` (at exit of initialization mode), :meth:`compute` (outputs from the
    current values; called before every read, so it models direct feed-through), and
    :meth:`step` (advance over ``[t, t + h]``).

    Attributes
    ----------
    calls : list of tuple
        ``(method, detail)`` for every lifecycle/value call, to check the master's call order.
    steps : list of tuple(float, float)
        ``(t, h)`` of every ``do_step``.
    reads, writes : list of tuple(float, tuple of int)
        ``(time, value references)`` of every batched ``get_real`` / ``set_real``, to count
        the master's calls per communication point (``time`` is the slave's current time).
    """

    SPEC: tuple[MockVar, ...] = ()

    def __init__(self, name: str, **params):
        self.name = name
        self.variables = tuple(
            Variable(instance=name, name=v.name, value_reference=i, type=v.type,
                     causality=v.causality, variability=v.variability, initial=_initial(v),
                     unit=v.unit, start=v.start, min=v.min, max=v.max)
            for i, v in enumerate(self.SPEC))
        self._vr = {v.name: v.value_reference for v in self.variables}
        self._var = {v.value_reference: v for v in self.variables}
        self.state = "loaded"
        self.calls: list[tuple] = []
        self.steps: list[tuple[float, float]] = []
        self.reads: list[tuple[float, tuple[int, ...]]] = []
        self.writes: list[tuple[float, tuple[int, ...]]] = []
        self.values: dict[int, object] = {}
        self.time = None
        self._defaults = dict(params)  # constructor overrides of start values (test set-up)
        self._restore()

    # -- model hooks ------------------------------------------------------------------------

    def on_init(self) -> None:
        """Called at exit of initialization mode."""

    def compute(self) -> None:
        """Update outputs from the current inputs and parameters (direct feed-through)."""

    def step(self, t: float, h: float) -> None:
        """Advance the model over ``[t, t + h]`` (s)."""

    # -- helpers ----------------------------------------------------------------------------

    def __getitem__(self, name: str):
        return self.values[self._vr[name]]

    def __setitem__(self, name: str, value) -> None:
        self.values[self._vr[name]] = value

    def _restore(self) -> None:
        self.values = {v.value_reference: v.start for v in self.variables}
        for k, val in self._defaults.items():
            self[k] = val

    def _check_set(self, vr: int) -> None:
        v = self._var[vr]
        if self.state == "instantiated":
            ok = v.settable_in_instantiated
        elif self.state == "initialization":
            ok = v.settable_before_start
        elif self.state == "step":
            ok = v.tunable
        else:
            ok = False
        if not ok:
            raise AssertionError(f"{self.name}: may not set {v.name} ({v.causality}, "
                                 f"{v.variability}) in state {self.state}")

    # -- lifecycle --------------------------------------------------------------------------

    def instantiate(self, visible: bool = False) -> None:
        assert self.state in ("loaded", "freed"), self.state
        self.calls.append(("instantiate", None))
        self.state = "instantiated"
        self._restore()

    def setup_experiment(self, start, stop=None, tolerance=None) -> None:
        assert self.state == "instantiated", self.state
        self.calls.append(("setup_experiment", (start, stop)))
        self.time = start

    def enter_initialization_mode(self) -> None:
        assert self.state == "instantiated", self.state
        self.calls.append(("enter_initialization_mode", None))
        self.state = "initialization"

    def exit_initialization_mode(self) -> None:
        assert self.state == "initialization", self.state
        self.calls.append(("exit_initialization_mode", None))
        self.on_init()
        self.state = "step"

    def do_step(self, t: float, h: float) -> None:
        assert self.state == "step", self.state
        self.steps.append((t, h))
        self.time = t
        self.step(t, h)
        self.time = t + h

    def terminate(self) -> None:
        assert self.state == "step", self.state
        self.calls.append(("terminate", None))
        self.state = "terminated"

    def reset(self) -> None:
        assert self.state not in ("loaded", "freed", "closed"), self.state
        self.calls.append(("reset", None))
        self.state = "instantiated"
        self.steps.clear()
        self.reads.clear()
        self.writes.clear()
        self._restore()

    def free(self) -> None:
        self.calls.append(("free", None))
        self.state = "freed"

    def close(self) -> None:
        if self.state != "closed":
            self.calls.append(("close", None))
            self.state = "closed"

    # -- values -----------------------------------------------------------------------------

    def get_real(self, buffer):
        assert self.state in ("initialization", "step", "terminated"), self.state
        self.reads.append((self.time, tuple(int(vr) for vr in buffer.vrs)))
        self.compute()
        vals = self.values
        out = buffer.values
        for j, vr in enumerate(buffer.vrs):
            out[j] = vals[int(vr)]
        return out

    def set_real(self, buffer) -> None:
        self.writes.append((self.time, tuple(int(vr) for vr in buffer.vrs)))
        for j, vr in enumerate(buffer.vrs):
            vr = int(vr)
            self._check_set(vr)
            self.values[vr] = float(buffer.values[j])

    def get_real_values(self, vrs):
        import numpy as np

        self.compute()
        return np.array([self.values[vr] for vr in vrs], dtype=float)

    def _set_many(self, what, vrs, values, conv):
        self.calls.append((what, tuple(self._var[vr].name for vr in vrs)))
        for vr, val in zip(vrs, values):
            self._check_set(vr)
            self.values[vr] = conv(val)

    def set_real_values(self, vrs, values) -> None:
        self._set_many("set_real_values", vrs, values, float)

    def set_integer(self, vrs, values) -> None:
        self._set_many("set_integer", vrs, values, int)

    def set_boolean(self, vrs, values) -> None:
        self._set_many("set_boolean", vrs, values, bool)

    def set_string(self, vrs, values) -> None:
        self._set_many("set_string", vrs, values, str)

    def get_integer(self, vrs):
        self.compute()
        return [int(self.values[vr]) for vr in vrs]

    def get_boolean(self, vrs):
        self.compute()
        return [bool(self.values[vr]) for vr in vrs]


class Integrator(MockSlave):
    """Discrete integrator: ``y(t + h) = y(t) + h * k * u(t)``, ``y(start) = x0``.

    Optional faults: ``fail_at`` (s) raises :class:`FmuCallError` from the step starting at
    or after it; ``nan_at`` (s) makes ``y`` NaN from the step starting at or after it.
    """

    SPEC = (
        MockVar("u", "input"),
        MockVar("k", "parameter", "tunable", 1.0),
        MockVar("x0", "parameter", "fixed", 0.0),
        MockVar("fail_at", "parameter", "fixed", math.inf),
        MockVar("nan_at", "parameter", "fixed", math.inf),
        MockVar("n_steps", "output", "discrete", 0, type="Integer"),
        MockVar("y", "output"),
    )

    def on_init(self) -> None:
        self["y"] = self["x0"]

    def step(self, t: float, h: float) -> None:
        if t >= self["fail_at"] - 1e-12:
            raise FmuCallError(self.name, "fmi2DoStep", 4, t,
                               [f"[Fatal] deliberate failure at t={t}"])
        self["y"] = self["y"] + h * self["k"] * self["u"]
        self["n_steps"] = self["n_steps"] + 1
        if t >= self["nan_at"] - 1e-12:
            self["y"] = math.nan


class Constant(MockSlave):
    """``y = c`` (a tunable parameter), plus a Boolean output ``on = c > 0``.

    ``mode`` is an Integer parameter in 0..3 that does nothing (for type and bound checks).
    """

    SPEC = (
        MockVar("c", "parameter", "tunable", 1.0),
        MockVar("mode", "parameter", "fixed", 0, type="Integer", min=0, max=3),
        MockVar("y", "output"),
        MockVar("on", "output", "discrete", False, type="Boolean"),
    )

    def compute(self) -> None:
        self["y"] = self["c"]
        self["on"] = self["c"] > 0


class Gain(MockSlave):
    """Direct feed-through ``y = k * u + b``."""

    SPEC = (
        MockVar("u", "input", unit="rad"),
        MockVar("k", "parameter", "tunable", 1.0, min=-10.0, max=10.0),
        MockVar("b", "parameter", "fixed", 0.0),
        MockVar("y", "output", unit="rad"),
    )

    def compute(self) -> None:
        self["y"] = self["k"] * self["u"] + self["b"]


class NullSlave(MockSlave):
    """Does nothing as cheaply as possible: measures the master's own per-step cost."""

    SPEC = (MockVar("u", "input"), MockVar("y", "output"))

    def get_real(self, buffer):
        return buffer.values

    def set_real(self, buffer) -> None:
        pass

    def do_step(self, t: float, h: float) -> None:
        pass


def mock_factory(classes: dict[str, type]):
    """``slave_factory`` for :class:`cam_cosim.engine.execution.Execution`: instance name ->
    class."""

    def make(instance):
        return classes[instance.name](instance.name)

    return make


# --------------------------------------------------------------------------------------------
# Test FMUs (PythonFMU)
# --------------------------------------------------------------------------------------------

TEST_FMU_SCRIPTS = {
    "gain": ("cct_gain", '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CctGain(Fmi2Slave):
    """y = k * u, direct feed-through."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.u = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.k * self.u))

    def do_step(self, current_time, step_size):
        return True
'''),
    "integrator": ("cct_integrator", '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CctIntegrator(Fmi2Slave):
    """y(t + h) = y(t) + h * k * u(t), y(start) = x0."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.x0 = 0.0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.y = self.x0

    def do_step(self, current_time, step_size):
        self.y = self.y + step_size * self.k * self.u
        return True
'''),
    "raiser": ("cct_raiser", '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CctRaiser(Fmi2Slave):
    """Integrates u; raises inside do_step from t >= fail_at on."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at = 0.5
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at - 1e-12:
            raise RuntimeError(f"cct_raiser deliberate failure at t={current_time:.3f}")
        self.y = self.y + step_size * self.u
        return True
'''),
    "nan": ("cct_nan", '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class CctNan(Fmi2Slave):
    """y = u until t >= nan_at, then NaN (or +inf when infinite = 1)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.nan_at = 0.3
        self.infinite = 0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("nan_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Integer("infinite", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        bad = float("inf") if self.infinite else float("nan")
        self.y = bad if current_time >= self.nan_at - 1e-12 else self.u
        return True
'''),
}

_built: dict[str, Path] = {}


def build_test_fmus(tmp_path_factory) -> dict[str, Path]:
    """Build the test FMUs once per session; return ``{"gain": path, ...}``."""
    if _built:
        return dict(_built)
    from pythonfmu.builder import FmuBuilder

    src = tmp_path_factory.mktemp("cct_src")
    out = tmp_path_factory.mktemp("cct_fmus")
    saved_path = list(sys.path)
    try:
        for key, (module, code) in TEST_FMU_SCRIPTS.items():
            script = src / f"{module}.py"
            script.write_text(code.lstrip())
            _built[key] = Path(FmuBuilder.build_FMU(
                script, dest=out, canGetAndSetFMUstate=True, canSerializeFMUstate=True))
    finally:
        sys.path[:] = saved_path  # the builder leaves the script folder on sys.path
    return dict(_built)


def short_case_b(tmp_path: Path, extra: str = "", stop: float = 0.2) -> Path:
    """``tests/data/case_b_1ms/case_b_cable.toml`` (the test fixture of a 1 ms Case B) cut
    to ``stop`` seconds (its window too), its gains
    files addressed where they are, plus ``extra`` (a [sweep] table, say): ``tmp_path/s.toml``."""
    repo = Path(__file__).resolve().parents[1]
    folder = repo / "tests" / "data" / "case_b_1ms"
    text = (folder / "case_b_cable.toml").read_text()
    text = text.replace("stop = 5.0", f"stop = {stop}").replace(
        "window = [1.0, 5.0]", f"window = [0.0, {stop}]").replace(
        'parameters_file = "gains/', f'parameters_file = "{folder}/gains/')
    path = tmp_path / "s.toml"
    path.write_text(text + "\n" + extra)
    return path


def short_case_a(tmp_path: Path, stop: float = 0.2) -> Path:
    """``scenarios/case_a.toml`` cut to ``stop`` seconds (its window too), its gains files
    addressed where they are: ``tmp_path/a.toml``, a fast scenario to tune."""
    repo = Path(__file__).resolve().parents[1]
    text = (repo / "scenarios" / "case_a.toml").read_text()
    text = text.replace("stop = 5.0", f"stop = {stop}").replace(
        "window = [1.0, 5.0]", f"window = [0.0, {stop}]").replace(
        'parameters_file = "gains/', f'parameters_file = "{repo}/scenarios/gains/')
    path = tmp_path / "a.toml"
    path.write_text(text)
    return path


_ONE_OUTPUT_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{{0}}" variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier=IDENTIFIER/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def fmu_with_identifier(path: Path, identifier: str) -> Path:
    """An FMU archive holding only a valid FMI 2.0 co-simulation model description (one
    output) whose ``modelIdentifier`` is ``identifier`` (any text, XML-quoted), no binary."""
    import zipfile
    from xml.sax.saxutils import quoteattr

    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml",
                    _ONE_OUTPUT_MD.replace("IDENTIFIER", quoteattr(identifier)))
    return path


def lane_spy(monkeypatch) -> list[bool]:
    """Record, for each algorithm set up from now on, whether it stepped on the compiled
    lane (:meth:`cam_cosim.engine.lane.JacobiLane.for_algorithm` gave one): the list the
    caller reads after its runs."""
    from cam_cosim.engine import lane

    used: list[bool] = []
    real = lane.JacobiLane.for_algorithm.__func__

    def spy(cls, *args):
        got = real(cls, *args)
        used.append(got is not None)
        return got

    monkeypatch.setattr(lane.JacobiLane, "for_algorithm", classmethod(spy))
    return used
