"""Resolving a System against model descriptions: name resolution and every check."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cam_cosim.errors import ScenarioError
from cam_cosim.scenario.resolve import check_values, resolve
from cam_cosim.scenario.system import (Connection, Event, Instance, Record, Simulation, System)
from cam_cosim.scenario.variables import VariableIndex, read_variables, split_name

from cosim_testkit import Constant, Gain, Integrator, MockSlave, MockVar, build_test_fmus


class Degrees(MockSlave):
    SPEC = (MockVar("angle", "output", unit="deg"),)


MOCKS = {"src": Constant, "a": Integrator, "b": Integrator, "g": Gain, "deg": Degrees}


def make_system(connections=(), parameters=None, events=(), record=("*.y",), source=None,
                names=("src", "a", "b"), simulation=None, rates=None, interval=None):
    parameters = parameters or {}
    rates = rates or {}
    instances = {n: Instance(n, "mock", parameters=parameters.get(n, {}), rate=rates.get(n, 1))
                 for n in names}
    return System(simulation=simulation or Simulation(0.0, 1.0, 0.1), instances=instances,
                  connections=tuple(connections), events=tuple(events),
                  record=Record(tuple(record), interval), source=source)


def validate_system(system, strict=False, variables=None):
    """``(errors, warnings)`` of resolving ``system``."""
    try:
        resolved = resolve(system, strict=strict, variables=variables)
    except ScenarioError as e:
        return e.problems, list(e.warnings)
    return [], list(resolved.warnings)


def check(system, strict=False):
    variables = {n: MOCKS[n](n).variables for n in system.instances}
    return validate_system(system, strict, variables=variables)


CHAIN = (Connection("src.y", "a.u"), Connection("a.y", "b.u"))


def keys(problems):
    return [p.key for p in problems]


def only(problems, key):
    found = [p for p in problems if p.key == key]
    assert len(found) == 1, problems
    return found[0]


# --- names ---------------------------------------------------------------------------------


def test_split_name_splits_at_the_first_dot_only():
    assert split_name("arm.link1.q") == ("arm", "link1.q")
    assert split_name("arm") is None
    assert split_name(".q") is None
    assert split_name("arm.") is None


def test_index_resolves_value_references_and_globs():
    a = Integrator("a")
    index = VariableIndex({"a": a.variables})
    assert index.variable("a.y").value_reference == a._vr["y"]
    assert index.find("a.nope") is None and index.find("z.y") is None
    with pytest.raises(KeyError):
        index.variable("a.nope")
    assert [v.name for v in index.match("a.*_at")] == ["fail_at", "nan_at"]
    assert [v.name for v in index.match("a.n*", types=("Integer",))] == ["n_steps"]


# --- a valid system -----------------------------------------------------------------------


def test_valid_chain_has_no_problem_and_names_the_source_file():
    errors, warnings = check(make_system(CHAIN, source=Path("/x/demo.toml")))
    assert errors == [] and warnings == []


def test_problems_name_the_file_or_scenario_placeholder():
    errors, _ = check(make_system([Connection("a.u", "b.u")], source=Path("/x/demo.toml")))
    assert errors and all(p.file == "/x/demo.toml" for p in errors)
    errors, _ = check(make_system([Connection("a.u", "b.u")]))
    assert errors and all(p.file == "<scenario>" for p in errors)


# --- connections --------------------------------------------------------------------------


def test_source_must_be_an_output_or_parameter():
    errors, _ = check(make_system([Connection("a.u", "b.u"), Connection("src.c", "a.u")]))
    p = only(errors, "connections[0].from")
    assert "causality input" in p.message and "must be an output" in p.message
    assert "connections[1].from" not in keys(errors)  # a parameter may feed an input


def test_output_to_output_is_an_error():
    errors, _ = check(make_system([Connection("src.y", "a.y")]))
    p = only(errors, "connections[0].to")
    assert "output-to-output" in p.message and "must be an input" in p.message


def test_types_must_agree():
    errors, _ = check(make_system([Connection("a.n_steps", "b.u"), Connection("src.y", "a.u")]))
    assert "type mismatch" in only(errors, "connections[0].to").message


def test_units_must_agree_unless_gain_or_offset_convert():
    names = ("deg", "g")
    errors, warnings = check(make_system([Connection("deg.angle", "g.u")], names=names))
    assert "unit mismatch" in only(errors, "connections[0].to").message
    errors, warnings = check(make_system(
        [Connection("deg.angle", "g.u", gain=math.pi / 180)], names=names))
    assert errors == []
    assert "units differ" in only(warnings, "connections[0].to").message


def test_an_input_connected_twice_is_an_error():
    errors, _ = check(make_system(CHAIN + (Connection("src.y", "b.u"),)))
    p = only(errors, "connections[2].to")
    assert "already connected by connections[1]" in p.message


def test_unknown_instance_variable_and_malformed_names():
    errors, _ = check(make_system([Connection("sorc.y", "a.u"), Connection("a.yy", "b.u"),
                                   Connection("srcy", "a.u")]))
    assert "no instance named 'sorc'" in only(errors, "connections[0].from").message
    assert "did you mean 'src'" in only(errors, "connections[0].from").message
    assert "did you mean 'y'" in only(errors, "connections[1].from").message
    assert "expected 'instance.variable'" in only(errors, "connections[2].from").message


def test_non_finite_gain_is_an_error():
    errors, _ = check(make_system([Connection("src.y", "a.u", gain=math.nan),
                                   Connection("a.y", "b.u")]))
    assert keys(errors) == ["connections[0].gain"]


def test_unconnected_input_warns_or_fails_when_strict():
    system = make_system([Connection("src.y", "a.u")])
    errors, warnings = check(system)
    assert errors == []
    assert "input 'u' is not connected" in only(warnings, "instances.b").message
    errors, warnings = check(system, strict=True)
    assert keys(errors) == ["instances.b"] and warnings == []


def test_input_given_by_parameter_or_event_is_not_reported_unconnected():
    system = make_system([Connection("src.y", "a.u")], parameters={"b": {"u": 2.0}})
    assert check(system, strict=True) == ([], [])
    system = make_system([Connection("src.y", "a.u")], events=[Event(0.5, "b.u", 1.0)])
    assert check(system, strict=True) == ([], [])


# --- parameters ---------------------------------------------------------------------------


def test_parameter_names_types_settability_and_bounds():
    system = make_system(CHAIN, parameters={
        "a": {"k": 2, "x0": 0.5, "kk": 1.0, "y": 3.0, "n_steps": 1},
        "b": {"k": True, "x0": "one", "fail_at": math.inf},
        "src": {"c": -1.0, "mode": 1.0},
    })
    errors, _ = check(system)
    got = {p.key: p.message for p in errors}
    assert set(got) == {"instances.a.parameters.kk", "instances.a.parameters.y",
                        "instances.a.parameters.n_steps", "instances.b.parameters.k",
                        "instances.b.parameters.x0", "instances.b.parameters.fail_at",
                        "instances.src.parameters.mode"}
    assert "did you mean 'k'" in got["instances.a.parameters.kk"]
    assert "cannot be set" in got["instances.a.parameters.y"]
    assert "cannot be set" in got["instances.a.parameters.n_steps"]
    assert "expected an integer" in got["instances.src.parameters.mode"]
    assert "expected a number" in got["instances.b.parameters.k"]
    assert "expected a number" in got["instances.b.parameters.x0"]
    assert "finite" in got["instances.b.parameters.fail_at"]


def test_parameter_bounds_from_the_model_description():
    system = make_system([Connection("src.y", "g.u")], names=("src", "g"),
                         parameters={"g": {"k": 12.0}})
    errors, _ = check(system)
    assert "above the maximum 10" in only(errors, "instances.g.parameters.k").message
    system = make_system([Connection("src.y", "g.u")], names=("src", "g"),
                         parameters={"g": {"k": -10.0}, "src": {"mode": 4}})
    errors, _ = check(system)
    assert keys(errors) == ["instances.src.parameters.mode"]
    assert "above the maximum 3" in errors[0].message


def test_parameter_on_a_connected_input_warns():
    _, warnings = check(make_system(CHAIN, parameters={"a": {"u": 1.0}}))
    assert "the connection overrides" in only(warnings, "instances.a.parameters.u").message


def test_check_values_for_run_overrides():
    a = Integrator("a")
    index = VariableIndex({"a": a.variables})
    problems = check_values(index, {"a.k": 2.0, "a.y": 1.0, "b.k": 1.0, "k": 1.0, "a.x0": "z"},
                            "<run parameters>")
    assert [p.key for p in problems] == ["a.y", "b.k", "k", "a.x0"]
    assert all(p.file == "<run parameters>" for p in problems)


# --- events -------------------------------------------------------------------------------


def test_event_targets_must_be_tunable_and_values_typed():
    system = make_system(CHAIN, events=[
        Event(0.2, "src.c", 2.0),      # tunable parameter: fine
        Event(0.3, "a.x0", 1.0),       # fixed parameter
        Event(0.4, "a.k", "fast"),     # wrong type
        Event(0.5, "a.y", 1.0),        # output
        Event(5.0, "src.c", 0.0),      # after stop
        Event(0.6, "b.u", 1.0),        # connected input
        Event(0.7, "zz.c", 1.0),       # unknown instance
    ])
    errors, warnings = check(system)
    assert keys(errors) == ["events[1].set", "events[2].value", "events[3].set",
                            "events[4].time", "events[6].set"]
    assert "input or a tunable parameter" in errors[0].message
    assert "outside the simulation" in errors[3].message
    assert keys(warnings) == ["events[5].set"]


# --- record and simulation ------------------------------------------------------------------


def test_record_pattern_matching_no_variable_warns_and_no_instance_is_an_error():
    errors, warnings = check(make_system(CHAIN, record=("*.y", "a.q*", "time", "arm.q*")))
    assert "matches no variable" in only(warnings, "record.variables[1]").message
    assert len(warnings) == 1
    assert "matches no instance" in only(errors, "record.variables[3]").message


def test_simulation_and_instance_settings_are_checked():
    system = make_system(CHAIN, simulation=Simulation(0.0, 1.0, 0.1, "newton"),
                         rates={"a": 0}, interval=0.25)
    errors, _ = check(system)
    assert set(keys(errors)) == {"simulation.algorithm", "instances.a.rate", "record.interval"}
    assert check(make_system(CHAIN, interval=0.3))[0] == []


# --- FMU files ------------------------------------------------------------------------------


def test_missing_and_broken_fmu_files_are_reported_once(tmp_path):
    bad = tmp_path / "broken.fmu"
    bad.write_text("not a zip")
    system = System(
        simulation=Simulation(0.0, 1.0, 0.1),
        instances={"m": Instance("m", "x.fmu", fmu_path=tmp_path / "missing.fmu"),
                   "b": Instance("b", "broken.fmu", fmu_path=bad)},
        connections=(Connection("m.y", "b.u"),), record=Record(("m.*",)))
    errors, warnings = validate_system(system)
    assert keys(errors) == ["instances.m.fmu", "instances.b.fmu"]
    assert "not found" in errors[0].message
    assert str(bad) in errors[1].message
    assert warnings == []  # nothing cascades from the unreadable FMUs


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory)


@pytest.mark.integration
def test_validate_against_real_model_descriptions(fmus):
    def inst(name, key, **params):
        return Instance(name, key, fmu_path=fmus[key], parameters=params)

    system = System(
        simulation=Simulation(0.0, 1.0, 0.01),
        instances={"i1": inst("i1", "integrator", u=1.0, k=2.0),
                   "g": inst("g", "gain", k=3.0),
                   "i2": inst("i2", "integrator", x0=1.0, gainn=1.0)},
        connections=(Connection("i1.y", "g.u"), Connection("g.y", "i2.u"),
                     Connection("i2.y", "g.y")),
        events=(Event(0.5, "g.k", 1.0), Event(0.5, "i2.x0", 0.0)))
    errors, warnings = validate_system(system)
    assert keys(errors) == ["connections[2].to", "instances.i2.parameters.gainn",
                            "events[1].set"]
    assert warnings == []
    v = read_variables(fmus["gain"], "g")
    assert {x.name: x.causality for x in v} == {"k": "parameter", "u": "input", "y": "output"}
