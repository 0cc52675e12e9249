"""Reading TOML scenarios: schema, every problem at once with its file and key, variants,
overrides, parameters files, and the resolved-scenario dump.

The FMUs are stood in for by model descriptions written here (``MOCK_FMUS``, keyed by the
built-in name an instance names), so that every problem -- of the file and of resolving it
against the FMUs -- is collected in one pass without building anything.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import replace
from pathlib import Path

import pytest

from cam_cosim.errors import Problem, ScenarioError, UsageError
from cam_cosim.scenario.load import load_scenario
from cam_cosim.scenario.parse import parse_scenario, read_scenario
from cam_cosim.scenario.resolve import resolve_scenario
from cam_cosim.scenario.system import TuneSpec, whole_steps
from cam_cosim.scenario.toml_writer import dump_scenario

from cosim_testkit import MockSlave, MockVar

REPO = Path(__file__).resolve().parents[2]

# The stand-in FMUs: enough variables for the scenarios below, of the right causality.
MOCK_FMUS = {
    "manipulator": (MockVar("q1", "output"), MockVar("q2", "output"),
                    MockVar("tau1", "input"), MockVar("tau_d1", "input"),
                    MockVar("m1", "parameter", "fixed", 1.0, min=0.0)),
    "pid": (MockVar("q_ref", "input"), MockVar("q", "input"), MockVar("tau", "output"),
            MockVar("kp", "parameter", "tunable", 1.0, min=0.0),
            MockVar("ki", "parameter", "tunable", 0.0, min=0.0),
            MockVar("kd", "parameter", "tunable", 0.0, min=0.0)),
    "ladrc": (MockVar("q_ref", "input"), MockVar("tau", "output"),
              MockVar("b0", "parameter", "tunable", 1.0)),
    "joint_reference": (MockVar("q1_ref", "output"), MockVar("q2_ref", "output")),
}


def mock_variables(instance):
    """The stand-in FMU's variables for an instance (by the built-in name it uses)."""
    spec = MOCK_FMUS.get(instance.fmu)
    if spec is None:
        return None
    model = type(f"Mock_{instance.fmu}", (MockSlave,), {"SPEC": spec})
    return model(instance.name).variables


def no_build(name):
    raise AssertionError(f"nothing may be built here, asked for {name!r}")


@pytest.fixture
def built(tmp_path):
    """A stand-in builder: records the names it is asked for, returns a cache path."""
    calls: list[str] = []

    def build(name):
        calls.append(name)
        return tmp_path / "cache" / f"{name}.fmu"

    build.calls = calls
    return build


BASE = """
[simulation]
start = 0.0
stop = 2.0
step = 0.01

[instances.arm]
fmu = "manipulator"

[instances.ctrl1]
fmu = "pid"
parameters = { kp = 10.0, ki = 1.0 }

[instances.ref]
fmu = "joint_reference"

[[connections]]
from = "ref.q1_ref"
to = "ctrl1.q_ref"

[[connections]]
from = "arm.q1"
to = "ctrl1.q"

[[connections]]
from = "ctrl1.tau"
to = "arm.tau1"
"""


def write(tmp_path: Path, text: str, name: str = "scn.toml") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


def resolve_mocked(path, strict=False, **kw):
    """Parse and resolve against the stand-in FMUs, as ``cam-cosim check`` does."""
    parsed = parse_scenario(path, **kw)
    return resolve_scenario(parsed.system, problems=parsed.problems,
                            incomplete=parsed.incomplete, failed=parsed.failed, strict=strict,
                            tuning=None, build=no_build, variables=mock_variables)


def problems_of(path, **kw) -> list[Problem]:
    """Every problem of the file and of resolving it (the stand-in FMUs)."""
    with pytest.raises(ScenarioError) as info:
        resolve_mocked(path, **kw)
    return info.value.problems


def find(problems: list[Problem], key: str, *fragments: str) -> Problem:
    """The problem at ``key`` whose message holds every fragment (fails otherwise)."""
    for p in problems:
        if p.key == key and all(f in p.message for f in fragments):
            return p
    pytest.fail(f"no problem at {key!r} containing {fragments}; got:\n"
                + "\n".join(map(str, problems)))


# --------------------------------------------------------------------------- valid input


def test_minimal_scenario_defaults(built, tmp_path):
    path = write(tmp_path, BASE)
    system = read_scenario(path)
    assert system.name == "scn"
    assert system.source == path.resolve()
    assert system.simulation.algorithm == "jacobi"
    assert system.simulation.n_steps == 200
    assert system.record.variables == ("*.*",)
    assert system.record.interval is None
    assert system.instances["ctrl1"].parameters == {"kp": 10.0, "ki": 1.0}
    assert system.instances["arm"].rate == 1
    assert system.instances["arm"].fmu_path is None
    assert [c.target for c in system.connections] == ["ctrl1.q_ref", "ctrl1.q", "arm.tau1"]
    assert system.connections[0].gain == 1.0 and system.connections[0].offset == 0.0
    assert system.variants == {} and system.tune is None
    assert built.calls == []


def test_builtins_resolved_once_each(built, tmp_path):
    text = BASE + """
[compare.other]
instances.ctrl1 = { fmu = "ladrc" }
instances.arm = { parameters = { m1 = 2.0 } }
"""
    system = read_scenario(write(tmp_path, text), build=built)
    assert sorted(built.calls) == ["joint_reference", "ladrc", "manipulator", "pid"]
    assert system.instances["arm"].fmu_path == tmp_path / "cache" / "manipulator.fmu"
    variant = system.variants["other"]
    assert variant.instances["ctrl1"].fmu_path == tmp_path / "cache" / "ladrc.fmu"
    assert variant.instances["arm"].fmu_path == tmp_path / "cache" / "manipulator.fmu"


def test_step_division_tolerates_decimal_rounding(built, tmp_path):
    # 0.3 / 0.1 = 2.9999999999999996 in binary floating point: still 3 steps.
    text = BASE.replace("stop = 2.0", "stop = 0.3").replace("step = 0.01", "step = 0.1")
    system = read_scenario(write(tmp_path, text))
    assert system.simulation.n_steps == 3 and whole_steps(0.3, 0.1) == 3
    resolve_mocked(tmp_path / "scn.toml")   # no problem


def test_fmu_file_relative_to_scenario(built, tmp_path, monkeypatch):
    fmu = tmp_path / "scen" / "fmus" / "my_arm.fmu"
    fmu.parent.mkdir(parents=True)
    fmu.write_bytes(b"PK")
    write(tmp_path, BASE.replace('fmu = "manipulator"', 'fmu = "fmus/my_arm.fmu"'),
          "scen/a.toml")
    monkeypatch.chdir(tmp_path)  # not the scenario's folder
    system = read_scenario("scen/a.toml", build=built)
    arm = system.instances["arm"]
    assert arm.fmu_path == fmu.resolve()
    assert arm.fmu == str(fmu.resolve())
    assert "manipulator" not in built.calls


def test_builtin_name_wins_over_file_of_same_name(built, tmp_path):
    (tmp_path / "pid").write_bytes(b"not an fmu")
    system = read_scenario(write(tmp_path, BASE))
    assert system.instances["ctrl1"].fmu == "pid"
    assert system.instances["ctrl1"].fmu_path is None


# --------------------------------------------------------------------------- bad input


def test_syntax_error_reports_line_and_column(built, tmp_path):
    path = write(tmp_path, "[simulation]\nstop = 1.0\nstep = = 0.1\n")
    (p,) = problems_of(path)
    assert p.key == "<syntax>"
    assert p.file == str(path)
    assert "line 3, column" in p.message and "TOML syntax error" in p.message


def test_missing_file_and_non_utf8(built, tmp_path):
    (p,) = problems_of(tmp_path / "nope.toml")
    assert p.key == "<file>" and "cannot read" in p.message
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"# caf\xe9\n")
    (p,) = problems_of(bad)
    assert p.key == "<syntax>" and "UTF-8" in p.message


def test_unknown_keys_rejected_at_every_level(built, tmp_path):
    text = 'colour = "red"\n' + BASE.replace("step = 0.01", "step = 0.01\nstpo = 3") + """
[record]
variables = ["*.*"]
intervall = 0.1

[[events]]
time = 1.0
set = "arm.tau_d1"
value = 1.0
when = 2

[metrics]
errors = [{ name = "q1", reference = "ref.q1_ref", measured = "arm.q1", scale = 2.0 }]
windows = [0.0, 1.0]

[compare.v]
lable = "x"
instances.ctrl1 = { fmu = "pid", gains = 1 }

[tune]
objectve = "itae"
"""
    text = text.replace('fmu = "manipulator"', 'fmu = "manipulator"\nfmu_file = "x"')
    text = text.replace('to = "arm.tau1"', 'to = "arm.tau1"\nscale = 2')
    problems = problems_of(write(tmp_path, text))
    find(problems, "colour", "unknown top-level key")
    find(problems, "simulation.stpo", "unknown key", "did you mean 'stop'")
    find(problems, "instances.arm.fmu_file", "unknown key")
    find(problems, "connections[2].scale", "unknown key", "from, to, gain, offset")
    find(problems, "record.intervall", "did you mean 'interval'")
    find(problems, "events[0].when", "unknown key")
    find(problems, "metrics.errors[0].scale", "unknown key")
    find(problems, "metrics.windows", "did you mean 'window'")
    find(problems, "compare.v.lable", "did you mean 'label'")
    find(problems, "compare.v.instances.ctrl1.gains", "unknown key")
    find(problems, "tune.objectve", "did you mean 'objective'")
    assert len(problems) == 11


def test_wrong_types(built, tmp_path):
    text = BASE.replace("step = 0.01", 'step = "10 ms"\nalgorithm = "runge-kutta"')
    text = text.replace('fmu = "joint_reference"', 'fmu = 3\nrate = 1.5')
    text = text.replace("ki = 1.0", "ki = [1.0], kd = nan")
    text = text.replace('fmu = "manipulator"', 'fmu = "manipulator"\nparameters = 5')
    text = text.replace('to = "ctrl1.q"', 'to = "ctrl1.q"\ngain = "2"')
    problems = problems_of(write(tmp_path, text))
    find(problems, "simulation.step", "positive number of seconds", "string '10 ms'")
    find(problems, "simulation.algorithm", "'jacobi', 'gauss-seidel'", "runge-kutta")
    find(problems, "instances.ref.fmu", "built-in FMU name or a path", "integer 3")
    find(problems, "instances.ref.rate", "positive integer", "float 1.5")
    find(problems, "instances.ctrl1.parameters.ki", "number, boolean or string", "array")
    find(problems, "instances.ctrl1.parameters.kd", "finite number")
    find(problems, "instances.arm.parameters", "inline table", "integer 5")
    find(problems, "connections[1].gain", "a number", "string '2'")
    assert len(problems) == 8


def test_missing_required_keys(built, tmp_path):
    text = """
    [simulation]
    start = 0.0

    [instances.arm]
    parameters = { m1 = 1.0 }

    [[connections]]
    from = "arm.q1"

    [[events]]
    set = "arm.tau_d1"

    [metrics]
    errors = [{ name = "q1" }]
    """
    problems = problems_of(write(tmp_path, text))
    find(problems, "simulation.stop", "missing required key")
    find(problems, "simulation.step", "missing required key")
    find(problems, "instances.arm.fmu", "missing required key", "built-in FMU name")
    find(problems, "connections[0].to", "missing required key", "input 'instance.variable'")
    find(problems, "events[0].time", "missing required key")
    find(problems, "events[0].value", "missing required key")
    find(problems, "metrics.errors[0].reference", "missing required key")
    find(problems, "metrics.errors[0].measured", "missing required key")
    assert len(problems) == 8


def test_missing_sections(built, tmp_path):
    problems = problems_of(write(tmp_path, "[record]\nvariables = ['*.*']\n"))
    find(problems, "simulation", "missing required table")
    find(problems, "instances", "missing required tables")
    assert len(problems) == 2


@pytest.mark.parametrize("step, fragment", [
    ("0.0", "positive number"),
    ("-0.01", "positive number"),
    ("0.3", "whole number of steps"),
    ("3.0", "whole number of steps"),  # larger than the horizon: zero steps
])
def test_bad_step(built, tmp_path, step, fragment):
    text = BASE.replace("step = 0.01", f"step = {step}")
    (p,) = problems_of(write(tmp_path, text))
    assert p.key == "simulation.step" and fragment in p.message


@pytest.mark.parametrize("stop", ["0.0", "-1.0"])
def test_stop_not_after_start(built, tmp_path, stop):
    text = BASE.replace("stop = 2.0", f"stop = {stop}")
    (p,) = problems_of(write(tmp_path, text))
    assert p.key == "simulation.stop" and "greater than start" in p.message


def test_unknown_algorithm(built, tmp_path):
    (p,) = problems_of(write(tmp_path, BASE.replace("step = 0.01",
                                                    'step = 0.01\nalgorithm = "euler"')))
    assert p.key == "simulation.algorithm" and "'euler'" in p.message


def test_time_grid_is_checked(built, tmp_path):
    (p,) = problems_of(write(tmp_path, BASE.replace("step = 0.01",
                                                    'step = 0.01\ntime_grid = "ticks"')))
    assert p.key == "simulation.time_grid" and "'nanoseconds'" in p.message
    text = BASE.replace("stop = 2.0", "stop = 2.5e-9").replace(
        "step = 0.01", 'step = 2.5e-10\ntime_grid = "nanoseconds"')
    (p,) = problems_of(write(tmp_path, text))
    assert p.key == "simulation.step" and "whole nanoseconds" in p.message
    ok = BASE.replace("step = 0.01", 'step = 0.01\ntime_grid = "nanoseconds"')
    assert resolve_mocked(write(tmp_path, ok)).system.simulation.time_grid == "nanoseconds"


@pytest.mark.parametrize("interval, ok", [("0.05", True), ("0.01", True), ("0.015", False),
                                          ("0.001", False), ("-0.02", False)])
def test_record_interval_multiple_of_step(built, tmp_path, interval, ok):
    path = write(tmp_path, BASE + f"\n[record]\ninterval = {interval}\n")
    if ok:
        assert read_scenario(path).record.interval == float(interval)
    else:
        (p,) = problems_of(path)
        assert p.key == "record.interval" and "whole multiple of the step" in p.message


def test_record_patterns(built, tmp_path):
    path = write(tmp_path, BASE + '\n[record]\nvariables = ["arm.q*", "foo.*", "q1", 3]\n')
    problems = problems_of(path)
    find(problems, "record.variables[1]", "matches no instance")
    find(problems, "record.variables[2]", "'instance.variable'")
    find(problems, "record.variables[3]", "integer 3")
    assert len(problems) == 3


def test_connection_endpoints(built, tmp_path):
    text = BASE + """
[[connections]]
from = "arm_q1"
to = "nosuch.u"

[[connections]]
from = "arm.q2"
to = "ctrl1.q"

[[connections]]
from = 1
to = "ctrl1. x"
"""
    problems = problems_of(write(tmp_path, text))
    find(problems, "connections[3].from", "output 'instance.variable'", "'arm_q1'")
    find(problems, "connections[3].to", "unknown instance 'nosuch'", "arm, ctrl1, ref")
    find(problems, "connections[4].to", "already connected by connections[1]",
         "one connection")
    find(problems, "connections[5].from", "integer 1")
    find(problems, "connections[5].to", "'ctrl1. x'")
    assert len(problems) == 5


def test_instance_names_must_be_identifiers(built, tmp_path):
    text = BASE + '\n[instances."bad.name"]\nfmu = "pid"\n[instances.2x]\nfmu = "pid"\n'
    problems = problems_of(write(tmp_path, text))
    find(problems, 'instances."bad.name"', "letters, digits and underscores")
    find(problems, "instances.2x", "not starting with a digit")


def test_missing_fmu(built, tmp_path):
    text = BASE.replace('fmu = "pid"', 'fmu = "pidd"').replace(
        'fmu = "joint_reference"', 'fmu = "fmus/ref.fmu"')
    problems = problems_of(write(tmp_path, text))
    p = find(problems, "instances.ctrl1.fmu", "missing FMU", "'pidd'", "manipulator")
    assert str(tmp_path / "pidd") in p.message
    find(problems, "instances.ref.fmu", "missing FMU", str(tmp_path / "fmus" / "ref.fmu"))
    assert len(problems) == 2


def test_events(built, tmp_path):
    text = BASE + """
[[events]]
time = 1.0
set = "arm.tau_d1"
value = 2

[[events]]
time = 2.5
set = "arm.tau_d1"
value = 1.0

[[events]]
time = -0.1
set = "nosuch.x"
value = "high"
"""
    problems = problems_of(write(tmp_path, text))
    find(problems, "events[1].time", "outside the simulation [0.0, 2.0]")
    find(problems, "events[2].set", "unknown instance 'nosuch'")
    find(problems, "events[2].value", "number or boolean", "string 'high'")
    # The time of an event whose target is unreadable is not checked: it is dropped.
    assert len(problems) == 3
    ok = write(tmp_path, BASE + '\n[[events]]\ntime = 2.0\nset = "arm.tau_d1"\nvalue = true\n',
               "ok.toml")
    (event,) = read_scenario(ok).events
    assert event.time == 2.0 and event.target == "arm.tau_d1" and event.value is True


def test_metrics_problems(built, tmp_path):
    text = BASE + """
[record]
variables = ["arm.q*", "ref.*"]

[metrics]
errors = [
    { name = "q1", reference = "ref.q1_ref", measured = "arm.q1" },
    { name = "q1", reference = "ref.q2_ref", measured = "arm.q2" },
    { name = "bad name", reference = "ref", measured = "arm.tau1" },
]
window = [1.5, 2.5]
torques = ["arm.tau1", "tau2"]
settling_band = 1.5
unit = "grad"
"""
    problems = problems_of(write(tmp_path, text))
    find(problems, "metrics.errors[1].name", "duplicate error name 'q1'")
    find(problems, "metrics.errors[2].name", "letters, digits, underscore")
    find(problems, "metrics.errors[2].reference", "'instance.variable'", "'ref'")
    find(problems, "metrics.torques[0]", "not recorded")
    find(problems, "metrics.torques[1]", "'instance.variable'", "'tau2'")
    find(problems, "metrics.window", "outside the simulation")
    find(problems, "metrics.settling_band", "(0, 1)")
    find(problems, "metrics.unit", "'rad', 'deg' or 'm'", "'grad'")
    assert len(problems) == 8


def test_metrics_valid(built, tmp_path):
    text = BASE + """
[metrics]
errors = [{ name = "q1", reference = "ref.q1_ref", measured = "arm.q1" }]
window = [1, 2]
torques = ["arm.tau1"]
unit = "deg"
"""
    m = read_scenario(write(tmp_path, text)).metrics
    assert m.errors[0].name == "q1" and m.errors[0].measured == "arm.q1"
    assert m.window == (1.0, 2.0) and m.torques == ("arm.tau1",)
    assert m.unit_label == "deg" and math.isclose(m.unit_scale, 57.29577951308232)
    assert m.settling_band == 0.02


def test_an_error_signal_may_have_its_own_window(built, tmp_path):
    text = BASE + """
[metrics]
errors = [{ name = "q1", reference = "ref.q1_ref", measured = "arm.q1", window = [0.5, 1.5] },
          { name = "q2", reference = "ref.q1_ref", measured = "arm.q1" }]
window = [1, 2]
"""
    m = read_scenario(write(tmp_path, text)).metrics
    assert m.errors[0].window == (0.5, 1.5) and m.errors[1].window is None


def test_an_error_signal_may_have_its_own_unit_and_a_bad_one_is_named(built, tmp_path):
    text = BASE + """
[metrics]
errors = [{ name = "q1", reference = "ref.q1_ref", measured = "arm.q1", unit = "m" },
          { name = "q2", reference = "ref.q1_ref", measured = "arm.q1", unit = "ft" }]
unit = "deg"
"""
    (p,) = problems_of(write(tmp_path, text))
    assert p.key == "metrics.errors[1].unit" and "'ft'" in p.message
    m = read_scenario(write(tmp_path, text.replace('"ft"', '"rad"'))).metrics
    assert [e.unit for e in m.errors] == ["m", "rad"]


@pytest.mark.parametrize("window", ["[2.0, 1.0]", "[1.0]", '"a"'])
def test_a_bad_error_window_names_that_error(built, tmp_path, window):
    text = BASE + f"""
[metrics]
errors = [{{ name = "q1", reference = "ref.q1_ref", measured = "arm.q1", window = {window} }}]
"""
    (p,) = problems_of(write(tmp_path, text))
    assert p.key == "metrics.errors[0].window"


PLOTS = """
[record]
variables = ["arm.q*", "ref.*", "ctrl1.tau"]

[metrics]
errors = [{ name = "joint1", reference = "ref.q1_ref", measured = "arm.q1" }]

[plots]
groups = [
    { name = "joints", signals = ["arm.q1", "arm.q2"], references = ["ref.q1_ref", "ref.q2_ref"], unit = "deg" },
    { name = "effort", signals = ["ctrl1.tau"] },
]
trajectory = ["arm.q1", "arm.q2", "ctrl1.tau"]
trajectory_reference = ["ref.q1_ref", "ref.q2_ref", "ctrl1.tau"]
"""


def test_plots_valid_and_round_trip(built, tmp_path):
    system = read_scenario(write(tmp_path, BASE + PLOTS))
    joints, effort = system.plots.groups
    assert joints.name == "joints" and joints.signals == ("arm.q1", "arm.q2")
    assert joints.references == ("ref.q1_ref", "ref.q2_ref") and joints.unit == "deg"
    assert effort.references == () and effort.unit is None
    assert system.plots.trajectory == ("arm.q1", "arm.q2", "ctrl1.tau")
    assert system.plots.trajectory_reference[0] == "ref.q1_ref"
    resolve_mocked(write(tmp_path, BASE + PLOTS))
    round_trip(system, tmp_path)


def test_plots_problems_all_at_once(built, tmp_path):
    text = BASE + """
[record]
variables = ["arm.q1", "ref.*"]

[metrics]
errors = [{ name = "joint1", reference = "ref.q1_ref", measured = "arm.q1" }]

[plots]
colour = "red"
groups = [
    { name = "a", signals = ["arm.q1", "arm.q2"], references = ["ref.q1_ref"] },
    { name = "a", signals = ["arm.q1"] },
    { name = "b", signals = [] },
    { name = "c", signals = ["ghost.x"], unit = "ft" },
    { name = "joint1_error", signals = ["arm.q1"] },
    { name = "d", signals = ["arm.q1"], style = "dots" },
    { name = "e", signals = ["arm.q2"] },
]
trajectory = ["arm.q1", "arm.q1"]
"""
    problems = problems_of(write(tmp_path, text))
    find(problems, "plots.colour", "unknown key")
    find(problems, "plots.groups[0].references", "one per signal (2)")
    find(problems, "plots.groups[1].name", "duplicate figure name 'a'")
    find(problems, "plots.groups[2].signals", "non-empty array")
    find(problems, "plots.groups[3].signals[0]", "unknown instance 'ghost'")
    find(problems, "plots.groups[3].unit", "'ft'")
    find(problems, "plots.groups[4].name", "taken by a metrics figure")
    find(problems, "plots.groups[5].style", "unknown key")
    find(problems, "plots.trajectory", "three recorded")
    # Resolving still checks what parsed: arm.q2 is not recorded.
    text = BASE + PLOTS.replace('"arm.q*"', '"arm.q1"')
    problems = problems_of(write(tmp_path, text))
    assert {p.key for p in problems} == {"plots.groups[0].signals[1]", "plots.trajectory[1]"}
    assert all("not recorded" in p.message for p in problems)
    text = BASE + '\n[plots]\ntrajectory_reference = ["arm.q1", "arm.q1", "arm.q1"]\n'
    find(problems_of(write(tmp_path, text)), "plots.trajectory_reference",
         "needs a plots.trajectory")


@pytest.mark.parametrize("window", ["[2.0, 1.0]", "[1.0]", '["a", 2]', "[1.0, 1.0]"])
def test_metrics_window_forms(built, tmp_path, window):
    (p,) = problems_of(write(tmp_path, BASE + f"\n[metrics]\nwindow = {window}\n"))
    assert p.key == "metrics.window"


def test_tune_validation(built, tmp_path):
    text = BASE + """
[tune]
parameters = { "ctrl1.kp" = [10.0, 1.0], "ctrlX.kp" = [0, 1], "ctrl1.ki" = [0, "1"], kd = [0, 1] }
objective = "ise"
algorithm = "pso"
population = 1
iterations = 0
runs = 1.0
seed = -1
effort_weight = -0.5
penalty = 0
time_limit = -1
window = [0.0, 3.0]
variant = "nope"
"""
    problems = problems_of(write(tmp_path, text))
    find(problems, 'tune.parameters."ctrl1.kp"', "lo < hi")
    find(problems, 'tune.parameters."ctrlX.kp"', "unknown instance 'ctrlX'")
    find(problems, 'tune.parameters."ctrl1.ki"', "two finite numbers")
    find(problems, "tune.parameters.kd", '"instance.parameter"')
    find(problems, "tune.objective", "'itae', 'itse', 'iae'")
    find(problems, "tune.algorithm", "'issa', 'ssa', 'abc'")
    find(problems, "tune.population", ">= 2")
    find(problems, "tune.iterations", ">= 1")
    find(problems, "tune.runs", "float 1.0")
    find(problems, "tune.seed", ">= 0")
    find(problems, "tune.effort_weight", ">= 0")
    find(problems, "tune.penalty", "positive")
    find(problems, "tune.time_limit", "positive")
    find(problems, "tune.window", "outside the simulation")
    find(problems, "tune.variant", "[compare.NAME]")
    assert len(problems) == 15


def test_tune_valid(built, tmp_path):
    text = BASE + """
[compare.fast]
instances.ctrl1 = { parameters = { kp = 20.0 } }

[tune]
parameters = { "ctrl1.kp" = [1, 50], "ctrl1.ki" = [0.0, 5.0] }
objective = "itse"
window = [0.0, 1.5]
seed = 7
penalty = 1e6
variant = "fast"
"""
    tune = read_scenario(write(tmp_path, text)).tune
    assert tune == TuneSpec(names=("ctrl1.kp", "ctrl1.ki"), bounds=((1.0, 50.0), (0.0, 5.0)),
                            scales=("linear", "linear"), objective="itse", window=(0.0, 1.5),
                            seed=7, penalty=1e6, variant="fast")
    resolve_mocked(tmp_path / "scn.toml")   # the tuned names exist in the variant's FMU


def test_many_problems_reported_at_once(built, tmp_path):
    text = BASE.replace("step = 0.01", "step = 0.3").replace('fmu = "pid"', 'fmu = "pdi"')
    text += """
[[connections]]
from = "arm.q2"
to = "ghost.u"

[[events]]
time = 1.0
set = "arm"
value = 1

[compare.x]
instances.ctrl9 = { fmu = "ladrc" }
"""
    with pytest.raises(ScenarioError) as info:
        resolve_mocked(write(tmp_path, text))
    keys = {p.key for p in info.value.problems}
    assert keys == {"simulation.step", "instances.ctrl1.fmu", "connections[3].to",
                    "events[0].set", "compare.x.instances.ctrl9"}
    assert all(p.file == str(tmp_path / "scn.toml") for p in info.value.problems)
    message = str(info.value)
    assert message.startswith("5 problems in scenario")
    assert isinstance(info.value, ValueError)


def test_a_file_problem_does_not_hide_the_fmu_problems(built, tmp_path):
    # A bad step (the file) and an unknown parameter (the FMU): both reported, at once.
    text = BASE.replace("step = 0.01", "step = 0.3").replace("kp = 10.0", "kq = 10.0")
    problems = problems_of(write(tmp_path, text))
    find(problems, "simulation.step", "whole number of steps")
    find(problems, "instances.ctrl1.parameters.kq", "no variable 'kq'")
    assert len(problems) == 2


def test_reading_builds_nothing_when_the_file_is_invalid(built, tmp_path):
    path = write(tmp_path, BASE.replace('fmu = "pid"', 'fmu = 3'))
    with pytest.raises(ScenarioError):
        read_scenario(path, build=built)
    assert built.calls == []


# --------------------------------------------------------------------------- variants


def variants_text() -> str:
    return BASE.replace('fmu = "pid"', 'fmu = "pid"\nrate = 2') + """
[compare.pid_fast]
label = "PID, faster"
instances.ctrl1 = { parameters = { kp = 30.0 } }

[compare.ladrc]
label = "LADRC"
instances.ctrl1 = { fmu = "ladrc", parameters = { b0 = 2.0 } }

[compare.ladrc_1khz]
instances.ctrl1 = { fmu = "ladrc", rate = 1 }

[compare.same_fmu]
instances.ctrl1 = { fmu = "pid", parameters = { kd = 0.5 } }

[compare.base]
"""


def test_variants(built, tmp_path):
    system = read_scenario(write(tmp_path, variants_text()))
    v = system.variants
    assert list(v) == ["pid_fast", "ladrc", "ladrc_1khz", "same_fmu", "base"]
    # Parameters only: FMU and base parameters kept, variant values on top.
    fast = v["pid_fast"].instances["ctrl1"]
    assert v["pid_fast"].label == "PID, faster"
    assert (fast.fmu, fast.rate) == ("pid", 2)
    assert fast.parameters == {"kp": 30.0, "ki": 1.0}
    # Another FMU: no parameters inherited, the slot's rate kept unless given.
    lad = v["ladrc"].instances["ctrl1"]
    assert (lad.fmu, lad.rate, lad.parameters) == ("ladrc", 2, {"b0": 2.0})
    assert v["ladrc_1khz"].instances["ctrl1"].rate == 1
    assert v["ladrc_1khz"].instances["ctrl1"].parameters == {}
    # Naming the same FMU again is not a change: parameters are inherited.
    assert v["same_fmu"].instances["ctrl1"].parameters == {"kp": 10.0, "ki": 1.0, "kd": 0.5}
    assert v["base"].instances == {} and v["base"].label is None
    # with_variant replaces only the named slot.
    sub = system.with_variant(v["ladrc"])
    assert sub.instances["ctrl1"].fmu == "ladrc" and sub.instances["arm"].fmu == "manipulator"


def test_variant_problems(built, tmp_path):
    text = BASE + """
[compare.a]
instances.ctrl2 = { fmu = "ladrc" }
instances.arm = { fmu = "nosuch_fmu" }

[compare.b]
label = 3
instances = 4

[compare.c]
instances.ctrl1 = { rate = 0 }
"""
    problems = problems_of(write(tmp_path, text))
    find(problems, "compare.a.instances.ctrl2", "unknown slot 'ctrl2'", "arm, ctrl1, ref")
    find(problems, "compare.a.instances.arm.fmu", "missing FMU")
    find(problems, "compare.b.label", "a string")
    find(problems, "compare.b.instances", "SLOT = {")
    find(problems, "compare.c.instances.ctrl1.rate", "integer >= 1", "got 0")
    assert len(problems) == 5


# --------------------------------------------------------------------------- overrides


def test_overrides_parse_values_safely(built, tmp_path):
    sets = ["ctrl1.kp=25", "ctrl1.ki = 2.5e-1", "ctrl1.on=true", "ctrl1.mode=step",
            "ctrl1.name='a b'", "ctrl1.expr=__import__('os').system('false')",
            "ctrl1.x[1]=-3", "arm.m.1=.5"]
    system = read_scenario(write(tmp_path, BASE), overrides=sets)
    params = system.instances["ctrl1"].parameters
    assert params["kp"] == 25 and isinstance(params["kp"], int)
    assert params["ki"] == 0.25
    assert params["on"] is True
    assert params["mode"] == "step" and params["name"] == "a b"
    assert params["expr"] == "__import__('os').system('false')"  # a string, never run
    assert params["x[1]"] == -3
    assert system.instances["arm"].parameters == {"m.1": 0.5}


def test_overrides_apply_to_the_slot_in_every_variant(built, tmp_path):
    system = read_scenario(write(tmp_path, variants_text()),
                           overrides=["ctrl1.kp=99", "arm.m1=3.0"])
    assert system.instances["ctrl1"].parameters["kp"] == 99
    v = system.variants
    # The command line wins over the variant's own value...
    assert v["pid_fast"].instances["ctrl1"].parameters["kp"] == 99
    assert v["same_fmu"].instances["ctrl1"].parameters["kp"] == 99
    # ...and it addresses the slot whatever FMU a variant puts there (whether that FMU has
    # such a parameter is the resolver's business).
    assert v["ladrc"].instances["ctrl1"].parameters["kp"] == 99
    assert "arm" not in v["ladrc"].instances
    assert system.with_variant(v["ladrc"]).instances["arm"].parameters == {"m1": 3.0}


def test_override_problems(built, tmp_path):
    problems = problems_of(write(tmp_path, BASE),
                           overrides=["ghost.kp=1", "ctrl1.kp", "kp=1", "ctrl1.kp="])
    assert [p.key for p in problems] == ["--set"] * 4
    assert all(p.file == "command line" for p in problems)
    assert "unknown instance 'ghost'" in problems[0].message
    assert "'[VARIANT:]instance.parameter=value'" in problems[1].message
    assert "'[VARIANT:]instance.parameter=value'" in problems[2].message
    assert "missing value" in problems[3].message


def test_a_variant_prefixed_override_sets_that_variant_only(built, tmp_path):
    system = read_scenario(write(tmp_path, variants_text()),
                           overrides=["pid_fast:ctrl1.kp=7", "ladrc:ctrl1.wo=50",
                                      "ladrc:arm.m1=4.0"])
    v = system.variants
    assert v["pid_fast"].instances["ctrl1"].parameters["kp"] == 7
    assert v["same_fmu"].instances["ctrl1"].parameters["kp"] == 10.0   # untouched
    assert system.instances["ctrl1"].parameters["kp"] == 10.0
    assert v["ladrc"].instances["ctrl1"].parameters == {"b0": 2.0, "wo": 50}
    assert "wo" not in v["ladrc_1khz"].instances["ctrl1"].parameters
    # A slot the variant keeps from the base becomes its own copy, the base untouched.
    assert v["ladrc"].instances["arm"].parameters == {"m1": 4.0}
    assert v["ladrc"].instances["arm"].fmu == "manipulator"
    assert "arm" not in v["pid_fast"].instances and "m1" not in system.instances["arm"].parameters
    origin = v["ladrc"].instances["arm"].origins["m1"]
    assert (origin.file, origin.key) == ("command line", "--set ladrc:arm.m1")
    # An unknown variant is named, with the closest one whatever its case.
    problems = problems_of(write(tmp_path, variants_text()),
                           overrides=["PID_FAST:ctrl1.kp=1", "nope:ctrl1.kp=1"])
    problems = [p for p in problems if p.key == "--set"]
    assert len(problems) == 2
    assert "unknown variant 'PID_FAST'" in problems[0].message
    assert "(did you mean 'pid_fast'?)" in problems[0].message
    assert "variants: pid_fast, ladrc" in problems[1].message


def test_a_variant_that_swaps_a_controller_is_labelled_by_its_fmu_unless_it_names_one(
        built, tmp_path):
    system = read_scenario(write(tmp_path, variants_text() + """
[compare.pid]
instances.ctrl1 = { fmu = "native:pid" }
"""))
    labels = {n: v.label for n, v in system.variants.items()}
    assert labels["ladrc"] == "LADRC"                 # named: kept
    assert labels["ladrc_1khz"] == "LADRC (ladrc_1khz)"   # swapped, unnamed: the new FMU's
    assert labels["pid"] == "PID"                     # the variant is the FMU's name
    assert labels["same_fmu"] is None and labels["base"] is None   # nothing swapped
    from cam_cosim.scenario.parse import swapped_label

    assert swapped_label("mix", ["pid", "ladrc", "pid"]) == "PID + LADRC (mix)"
    assert swapped_label("mine", [str(tmp_path / "my_ctrl.fmu")]) == "my_ctrl (mine)"
    # A resolved variant's own file carries its label (and an SSP export).
    assert system.with_variant("ladrc_1khz").simulation.label == "LADRC (ladrc_1khz)"
    assert system.with_variant("ladrc_1khz").runnable()[0].label == "LADRC (ladrc_1khz)"


def test_stop_override(built, tmp_path):
    text = BASE.replace("stop = 2.0", "stop = 10.0") + """
[[events]]
time = 1.0
set = "arm.tau_d1"
value = 1.0

[[events]]
time = 8.0
set = "arm.tau_d1"
value = 0.0

[record]
variables = ["arm.q1", "ref.q1_ref"]

[metrics]
window = [1.0, 8.0]
errors = [{ name = "q1", reference = "ref.q1_ref", measured = "arm.q1", window = [0.2, 9] }]

[tune]
window = [0.0, 9.0]
"""
    path = write(tmp_path, text)
    system = read_scenario(path, stop=5.0)
    assert system.metrics.errors[0].window == (0.2, 5.0)
    assert system.simulation.stop == 5.0 and system.simulation.n_steps == 500
    assert [e.time for e in system.events] == [1.0]
    assert system.metrics.window == (1.0, 5.0)
    assert system.tune.window == (0.0, 5.0)
    # Longer than the file: nothing to trim.
    assert read_scenario(path, stop=20.0).events[1].time == 8.0
    (p,) = problems_of(path, stop=0.5)
    assert p.key == "--stop" and "metrics.window" in p.message
    (p,) = problems_of(path, stop=5.005)
    assert p.key == "simulation.step" and "whole number" in p.message
    (p,) = problems_of(path, stop=-1.0)
    assert p.key == "--stop" and "greater than start" in p.message


# --------------------------------------------------------------------------- parameters_file


def test_parameters_file_merging(built, tmp_path):
    write(tmp_path, """
    # written by the tuner
    [ctrl1]
    kp = 12.5
    kd = 0.75

    [ctrl2]
    kp = 1.0
    """, "gains/tuned.toml")
    text = BASE.replace("parameters = { kp = 10.0, ki = 1.0 }",
                        'parameters_file = "gains/tuned.toml"\n'
                        'parameters = { ki = 1.0, kd = 0.5 }')
    text += """
[compare.retuned]
instances.ctrl1 = { parameters_file = "gains/tuned.toml", parameters = { kd = 0.1 } }
"""
    system = read_scenario(write(tmp_path, text, "s/../scn.toml"))
    # File first, inline values override it.
    assert system.instances["ctrl1"].parameters == {"kp": 12.5, "kd": 0.5, "ki": 1.0}
    assert system.variants["retuned"].instances["ctrl1"].parameters == {
        "kp": 12.5, "kd": 0.1, "ki": 1.0}


def test_parameters_file_problems(built, tmp_path):
    write(tmp_path, "loose = 3\n[ctrl1]\nkp = [1]\n", "p1.toml")
    write(tmp_path, "[ctrl1\nkp = 1\n", "p2.toml")
    write(tmp_path, "[other]\nkp = 1\n", "p3.toml")
    text = BASE.replace('fmu = "pid"', 'fmu = "pid"\nparameters_file = "p1.toml"')
    text = text.replace('fmu = "manipulator"', 'fmu = "manipulator"\nparameters_file = "p2.toml"')
    text = text.replace('fmu = "joint_reference"',
                        'fmu = "joint_reference"\nparameters_file = "missing.toml"')
    text += '\n[compare.v]\ninstances.ctrl1 = { parameters_file = "p3.toml" }\n'
    problems = problems_of(write(tmp_path, text))
    p1, p2 = str(tmp_path / "p1.toml"), str(tmp_path / "p2.toml")
    assert find(problems, "ctrl1.kp", "number, boolean or string").file == p1
    assert find(problems, "loose", "expected a table [INSTANCE]").file == p1
    assert find(problems, "<syntax>", "line 1").file == p2
    find(problems, "instances.ref.parameters_file", "not found", "missing.toml")
    find(problems, "compare.v.instances.ctrl1.parameters_file", "no table [ctrl1]", "other")
    assert len(problems) == 5


# --------------------------------------------------------------------------- resolving


def test_problems_of_variants_are_merged_and_name_the_variants(built, tmp_path):
    # One problem every variant has (arm.nope), one only the LADRC variants have (their FMU
    # has no input 'q'), one a variant's own parameter (at the variant's key).
    text = variants_text().replace('[compare.pid_fast]', """
[[connections]]
from = "arm.q2"
to = "arm.nope"

[compare.pid_fast]""").replace("parameters = { kp = 30.0 }", "parameters = { kp = -1.0 }")
    path = write(tmp_path, text)
    problems = problems_of(path)
    shared = find(problems, "connections[3].to", "no variable 'nope'")
    assert "variant" not in shared.message
    own = find(problems, "connections[1].to", "(variants 'ladrc', 'ladrc_1khz')",
               "no variable 'q'")
    assert own.file == str(path)
    find(problems, "compare.pid_fast.instances.ctrl1.parameters.kp", "below the minimum 0")
    assert len(problems) == 3


def test_a_bad_override_is_reported_at_set_in_the_variants_it_reaches(built, tmp_path):
    path = write(tmp_path, variants_text())
    problems = problems_of(path, overrides=["ctrl1.kp=-2"])
    p = find(problems, "--set ctrl1.kp", "(variants 'pid_fast', 'same_fmu', 'base')",
             "below the minimum")
    assert p.file == "command line"
    # LADRC has no kp: the override reaches its slot too, and says so there.
    find(problems, "--set ctrl1.kp", "(variants 'ladrc', 'ladrc_1khz')", "no variable 'kp'")
    find(problems, "connections[1].to", "(variants 'ladrc', 'ladrc_1khz')", "no variable 'q'")
    assert len(problems) == 3


def test_load_scenario_selects_variants_and_refuses_unknown_ones(built, tmp_path):
    path = write(tmp_path, variants_text())
    with pytest.raises(UsageError, match="unknown variant 'nope'"):
        load_scenario(path, variants=["nope"], build=no_build)
    parsed = parse_scenario(path)
    scenario = resolve_scenario(parsed.system, select=["pid_fast", "base"], build=no_build,
                                variables=mock_variables)
    assert list(scenario.variants) == ["pid_fast", "base"]
    assert scenario.variant("pid_fast").system.instances["ctrl1"].parameters["kp"] == 30.0
    assert scenario.labels == {"pid_fast": "PID, faster", "base": "base"}
    with pytest.raises(UsageError, match="unknown variant 'ladrc'"):
        scenario.variant("ladrc")


# --------------------------------------------------------------------------- dump/load


def round_trip(system, tmp_path, build=None, name="dumped.toml"):
    """Dump to another folder, read back, and compare (``source`` is the new file)."""
    out = tmp_path / "elsewhere" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dump_scenario(system))
    again = read_scenario(out, build=build)
    assert again == replace(system, source=out.resolve())
    return again


def test_round_trip_example(built, tmp_path):
    example = REPO / "scenarios" / "example_commented.toml"
    system = read_scenario(example, overrides=["ctrl1.k1=3", 'arm.label=a"b\\c'], stop=4.0,
                           build=built)
    assert system.instances["arm"].parameters["label"] == 'a"b\\c'
    round_trip(system, tmp_path, build=built)
    round_trip(read_scenario(example), tmp_path, name="unresolved.toml")


def test_round_trip_with_file_fmu_odd_names_and_defaults(built, tmp_path):
    fmu = tmp_path / "src" / "my arm.fmu"
    fmu.parent.mkdir()
    fmu.write_bytes(b"PK")
    text = BASE.replace('fmu = "manipulator"', 'fmu = "my arm.fmu"') + """
[instances.arm.parameters]
"x[1]" = -0.0
"tab\\tand \\"quote\\"" = "é\\u0001"
n = 7
flag = false

[compare.v]
instances.arm = { fmu = "manipulator", rate = 3 }

[tune]
"""
    system = read_scenario(write(tmp_path, text, "src/scn.toml"), build=built)
    assert system.instances["arm"].parameters["tab\tand \"quote\""] == "é\x01"
    again = round_trip(system, tmp_path, build=built)
    assert again.instances["arm"].fmu_path == fmu.resolve()
    assert again.tune == TuneSpec(scales=())
    assert isinstance(again.instances["arm"].parameters["n"], int)


def test_dump_refuses_what_the_format_cannot_hold(built, tmp_path):
    system = read_scenario(write(tmp_path, BASE))
    bad = replace(system, instances={**system.instances,
                                     "arm": replace(system.instances["arm"],
                                                    parameters={"m": math.inf})})
    with pytest.raises(ScenarioError, match="finite"):
        dump_scenario(bad)
    bad = replace(system, metrics=replace(system.metrics, unit_scale=2.0, unit_label="x"))
    with pytest.raises(ScenarioError, match="rad"):
        dump_scenario(bad)
