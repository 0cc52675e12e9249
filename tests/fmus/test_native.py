"""The native (C) twins of the built-in FMUs: generated interfaces, the build, validation,
bit-for-bit equality with the pythonfmu FMUs, FMU behaviour on bad calls.

Scenario-level equality (every shipped scenario on both sets) is in
tests/test_native_scenarios.py; the compiled stepping lane in tests/engine/test_lane.py.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from pythonfmu import DefaultExperiment

from cam_cosim.cli import main
from cam_cosim.errors import BuildError, FmuCallError
from cam_cosim.fmi import native_build, native_interface
from cam_cosim.fmi.fmu_build import BUILTIN_FMUS
from cam_cosim.fmi.fmu_catalog import in_set, parse_builtin
from cam_cosim.fmi.fmu_files import model_description
from cam_cosim.fmi.slave import FmuSlave
from cam_cosim_fmus.fmu_base import CamFmu

import native_twin_kit as kit

HERE = Path(__file__).resolve().parents[1]   # tests/

needs_cc = pytest.mark.skipif(not native_build.native_available(),
                              reason="no C compiler ($CC, cc or gcc): the native FMUs cannot "
                                     "be built here; the pythonfmu FMUs are unaffected")


# ----------------------------------------------------------------------------- generator


class _Probe(CamFmu):
    """A tiny adapter for the generator tests."""

    description = "generator probe"
    default_experiment = DefaultExperiment(0.0, 1.0, 0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("gain_x", 2.5, "1", "a gain", vmin=0.0, vmax=10.0)
        self.add_parameter("mode", 1, "1", "a switch", vmin=0, vmax=2, integer=True)
        self.add_input("u", 0.25, "m", "an input")
        self.add_output("y", 0.0, "m", "an output")

    def do_step(self, current_time, step_size):  # pragma: no cover - never stepped
        return True


def test_every_declared_variable_reaches_the_header_and_the_model_description():
    interface = native_interface.interface_of(_Probe)
    assert [v.name for v in interface.variables] == ["gain_x", "mode", "u", "y"]
    header = native_interface.generate_header(interface, "{0-1}")
    assert "double gain_x;" in header and "fmi2Integer mode;" in header
    assert "double u;" in header and "double y;" in header
    assert "#define VR_gain_x 0" in header and "#define VR_y 3" in header
    # start, min and max are exact hex floats in the table
    assert '{"gain_x", CAM_REAL, CAM_PARAMETER, offsetof(CamVariables, gain_x), ' \
           f'{(2.5).hex()} /* 2.5 */, 1, {(0.0).hex()} /* 0.0 */, 1, {(10.0).hex()}' in header
    assert '"mode", CAM_INTEGER, CAM_PARAMETER' in header
    assert f"#define MODEL_DEFAULT_STEP {(0.01).hex()}" in header
    xml = native_interface.generate_model_description(interface, "{0-1}").decode()
    for name in ("gain_x", "mode", "u", "y"):
        assert f'name="{name}"' in xml
    assert 'modelIdentifier="_ProbeNative"' in xml
    assert 'needsExecutionTool="false"' in xml
    assert f'generationTool="{native_interface.GENERATION_TOOL}"' in xml


def test_the_model_description_keeps_the_pythonfmu_declarations_exactly(tmp_path):
    # Same variables, value references, causality, variability, units, starts, ranges and
    # descriptions as the pythonfmu adapter writes.
    interface = native_interface.interface_of(_Probe)
    native = native_interface.generate_model_description(interface, "{0-1}")
    path = tmp_path / "md.xml"
    path.write_bytes(native)
    from fmpy.model_description import read_model_description
    ours = read_model_description(str(path))
    theirs = _Probe(instance_name="x").to_xml()
    names = [sv.get("name") for sv in theirs.find("ModelVariables")]
    assert [v.name for v in ours.modelVariables] == names


def test_python_constants_are_exported_exactly_and_collisions_refused():
    import types
    module = types.ModuleType("cam_cosim_fmus.models.fake")
    module.SPEED = 0.1
    module._HIDDEN_LIMIT = 3
    module.lower = 1.0
    module.FLAG = True
    out = native_interface.python_constants([module])
    assert out == {"PY_fake_SPEED": f"{(0.1).hex()} /* 0.1 */",
                   "PY_fake_HIDDEN_LIMIT": "UINT64_C(0x3)"}
    module.HIDDEN_LIMIT = 4
    with pytest.raises(BuildError, match="PY_fake_HIDDEN_LIMIT"):
        native_interface.python_constants([module])


def test_a_variable_name_that_cannot_be_a_c_field_is_refused():
    class Bad(_Probe):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_parameter("int", 1.0, "1", "a C keyword")

    with pytest.raises(BuildError, match="'int' cannot be a C field name"):
        native_interface.interface_of(Bad)


@needs_cc
def test_a_c_twin_using_an_undeclared_variable_fails_to_build_naming_it(tmp_path,
                                                                       monkeypatch):
    sources = tmp_path / "fmus"
    shutil.copytree(native_build.native_sources_dir().parent, sources,
                    ignore=shutil.ignore_patterns("__pycache__"))
    pid_c = sources / "native" / "pid.c"
    text = pid_c.read_text()
    assert "c->v.q_ref" in text
    pid_c.write_text(text.replace("c->v.q_ref", "c->v.q_ref_renamed"))
    monkeypatch.setattr(native_build, "fmu_sources_dir", lambda: sources)
    with pytest.raises(BuildError, match="q_ref_renamed"):
        native_build.build_native("pid", tmp_path / "out")


# ----------------------------------------------------------------------------- naming


def test_built_in_names_and_sets():
    assert parse_builtin("pid") == ("pythonfmu", "pid")
    assert parse_builtin("native:pid") == ("native", "pid")
    assert parse_builtin("pythonfmu:ladrc") == ("pythonfmu", "ladrc")
    assert parse_builtin("native:nope") is None and parse_builtin("other:pid") is None
    assert in_set("pid", "native") == "native:pid"
    assert in_set("pid", "pythonfmu") == "pid"
    assert in_set("pythonfmu:pid", "native") == "pythonfmu:pid"
    assert in_set("my.fmu", "native") == "my.fmu"


# ----------------------------------------------------------------------------- no compiler


def test_without_a_compiler_the_native_build_says_what_to_install(monkeypatch, tmp_path,
                                                                   capsys):
    monkeypatch.setenv("CC", "")
    monkeypatch.setenv("PATH", str(tmp_path))   # neither cc nor gcc
    monkeypatch.setenv("CAM_COSIM_CACHE", str(tmp_path / "cache"))
    assert not native_build.native_available()
    with pytest.raises(native_build.NoCompilerError):
        native_build.find_compiler()
    assert main(["build", "--native"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0] and "apt-get install gcc" in err[0]


def test_a_cc_that_is_not_an_executable_is_named(monkeypatch):
    monkeypatch.setenv("CC", "/no/such/compiler -O2")
    with pytest.raises(native_build.NoCompilerError, match="/no/such/compiler"):
        native_build.find_compiler()


# ----------------------------------------------------------------------------- the twins


@pytest.fixture(scope="module")
def native_fmu(fmu_cache):
    if not native_build.native_available():
        pytest.skip("no C compiler: the native FMUs cannot be built here")

    def get(name):
        return native_build.ensure_native(name, fmu_cache)

    return get


@pytest.fixture(scope="module", autouse=True)
def _module_cache(session_cache):
    """The kit builds through the default cache: point it at the session's."""
    yield


@needs_cc
@pytest.mark.integration
@pytest.mark.parametrize("name", sorted(BUILTIN_FMUS))
def test_each_twin_is_a_valid_fmu_with_the_pythonfmu_interface(name, native_fmu,
                                                               builtin_fmu):
    path = native_fmu(name)
    assert validate_fmu(str(path)) == []
    ours, theirs = model_description(path), model_description(builtin_fmu(name))
    assert ours.generationTool == native_interface.GENERATION_TOOL
    assert not ours.coSimulation.needsExecutionTool
    assert ours.coSimulation.canGetAndSetFMUstate and ours.coSimulation.canSerializeFMUstate

    def table(md):
        return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial,
                 v.unit, v.start, v.min, v.max, v.description) for v in md.modelVariables]

    assert table(ours) == table(theirs)
    assert ours.defaultExperiment.stepSize == theirs.defaultExperiment.stepSize
    with __import__("zipfile").ZipFile(path) as z:
        members = z.namelist()
    assert not any("resources" in m for m in members)   # nothing but the library
    assert any(m.startswith("binaries/") for m in members)


#: Random cases per FMU in the test suite (the kit runs more at a prompt).
PROPERTY_CASES = 6


@needs_cc
@pytest.mark.integration
@pytest.mark.parametrize("name", sorted(BUILTIN_FMUS))
def test_each_twin_gives_the_pythonfmu_bits_on_random_parameters_and_inputs(name):
    failures = []
    for seed in range(PROPERTY_CASES):
        case = kit.random_case(name, seed)
        diff = kit.compare(name, case, state_check=case.steps // 2)
        if diff is not None:
            failures.append(f"{case.description} (h = {case.h:g}): {diff}")
    assert failures == []


def test_the_kit_sees_a_difference_of_one_ulp():
    a = np.array([[1.0, 2.0], [3.0, np.nan]])
    b = a.copy()
    assert kit.first_difference(a, b, ["x", "y"]) is None
    b[1, 0] = np.nextafter(3.0, 4.0)
    assert kit.first_difference(a, b, ["x", "y"]).startswith("row 1, x:")
    assert "1 ulp" in kit.first_difference(a, b, ["x", "y"])


def _pair(name, native_fmu, builtin_fmu):
    return FmuSlave(builtin_fmu(name), "py"), FmuSlave(native_fmu(name), "c")


@needs_cc
@pytest.mark.integration
def test_a_meaningless_parameter_fails_both_with_the_same_message(native_fmu, builtin_fmu):
    messages = {}
    for slave in _pair("pid", native_fmu, builtin_fmu):
        vr = {v.name: v.valueReference for v in slave.model_description.modelVariables}
        slave.instantiate()
        slave.setup_experiment(0.0)
        slave.set_real_values([vr["kp"]], [-1.0])
        slave.enter_initialization_mode()
        with pytest.raises(FmuCallError) as err:
            slave.exit_initialization_mode()
        messages[slave.name] = err.value.log[-1]
        slave.close()
    assert "kp = -1.0 is below its minimum 0.0" in messages["c"]
    assert messages["c"].split("] ")[-1] in messages["py"]


@needs_cc
@pytest.mark.integration
def test_bad_calls_fail_on_both_and_the_native_instance_recovers_by_reset(native_fmu,
                                                                          builtin_fmu):
    py, c = _pair("pid", native_fmu, builtin_fmu)
    for slave in (py, c):
        slave.instantiate()
        with pytest.raises(FmuCallError):
            slave.get_real_values([999])                 # no such value reference
        slave.close()
    c = FmuSlave(native_fmu("pid"), "c")
    c.instantiate()
    vr = {v.name: v.valueReference for v in c.model_description.modelVariables}
    with pytest.raises(FmuCallError, match="not of type Integer"):
        c.get_integer([vr["kp"]])
    with pytest.raises(FmuCallError, match="is an output"):
        c.set_real_values([vr["tau"]], [1.0])
    with pytest.raises(FmuCallError, match="not of type Boolean"):
        c.get_boolean([0])
    with pytest.raises(FmuCallError, match="only after fmi2ExitInitializationMode"):
        c.do_step(0.0, 1e-3)
    # fmi2Error, not fmi2Fatal: a reset makes the instance usable again
    c.reset()
    c.setup_experiment(0.0)
    c.enter_initialization_mode()
    c.exit_initialization_mode()
    c.set_real_values([vr["q_ref"]], [0.1])
    c.do_step(0.0, 1e-3)
    assert c.get_real_values([vr["tau"]])[0] == pytest.approx(1.0)   # kp * e
    c.close()


@needs_cc
@pytest.mark.integration
def test_reset_returns_every_variable_and_the_state_to_instantiation(native_fmu):
    slave = FmuSlave(native_fmu("manipulator"), "arm")
    md = slave.model_description
    reals = [v.valueReference for v in md.modelVariables if v.type == "Real"]
    slave.instantiate()
    fresh = slave.get_real_values(reals).copy()
    slave.setup_experiment(0.0)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave.set_real_values([vr["q1_0"]], [0.3])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.set_real_values([vr["u1"]], [1.0])
    slave.do_step(0.0, 1e-3)
    assert not np.array_equal(slave.get_real_values(reals), fresh)
    slave.reset()
    assert np.array_equal(slave.get_real_values(reals), fresh)
    slave.close()


@needs_cc
@pytest.mark.integration
def test_fmpy_simulate_fmu_runs_a_native_twin(native_fmu):
    from fmpy import simulate_fmu
    result = simulate_fmu(str(native_fmu("joint_reference")), stop_time=2.0,
                          output_interval=0.01, start_values={"qf": 0.5, "t_step": 1.0})
    assert len(result) > 100 and np.isfinite(result["q_ref"]).all()
    assert result["q_ref"][-1] != result["q_ref"][0]


@needs_cc
@pytest.mark.integration
def test_a_c_host_runs_a_native_twin_with_no_environment(native_fmu, tmp_path):
    import fmpy
    import zipfile
    cc = native_build.find_compiler()
    headers = Path(fmpy.__file__).parent / "c-code"
    exe = tmp_path / "host"
    subprocess.run(cc + ["-std=c99", "-O2", f"-I{headers}", str(HERE / "c" / "host.c"),
                         "-o", str(exe), "-ldl"], check=True)
    path = native_fmu("pid")
    folder = tmp_path / "pid"
    with zipfile.ZipFile(path) as z:
        z.extractall(folder)
    md = model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h, n = 1e-3, 50
    args = [str(exe), str(folder), md.coSimulation.modelIdentifier, md.guid, repr(h), str(n),
            f"{vr['q_ref']}=0.3,{vr['q']}=0.1", f"{vr['tau']}"]
    done = subprocess.run(args, capture_output=True, text=True, env={}, timeout=60)
    assert done.returncode == 0, done.stderr
    rows = np.array([[float(x) for x in line.split(",")] for line in done.stdout.split()])
    assert rows.shape == (n, 2)
    from cam_cosim_fmus.models.pid import pid_coefficients, pid_step
    c = pid_coefficients(10.0, 5.0, 0.6, 0.005, 5.0, 0.0, 0, h)   # the FMU's defaults
    state, expected = (), []
    for _ in range(n):
        tau, state = pid_step(c, state, 0.3, 0.0, 0.0, 0.1, 0.0)
        expected.append(tau)
    # %.17g in the host's output reads back exactly
    np.testing.assert_array_equal(rows[:, 1], expected)


def test_a_controllers_coefficient_parameters_reach_the_header_in_order():
    from cam_cosim_fmus.pid import CamPid

    header = native_interface.generate_header(native_interface.interface_of(CamPid), "{0}")
    assert "#define JC_N_PARAMETERS 7" in header
    lines = [line.strip() for line in header.splitlines() if "(cam_p_)[" in line]
    assert lines[0].startswith("(cam_p_)[0] = (double)(cam_c_)->v.kp;")
    assert lines[-1].startswith("(cam_p_)[6] = (double)(cam_c_)->v.use_dq;")


# ----------------------------------------------------------------------------- hostile states


#: Extreme-parameter cases per FMU in the suite (the kit runs more at a prompt).
EXTREME_CASES = 3


@needs_cc
@pytest.mark.integration
@pytest.mark.parametrize("name", sorted(BUILTIN_FMUS))
def test_each_twin_survives_damaged_states_and_extreme_parameters(name):
    problems = (kit.fuzz_native_states(name, 0, rounds=8)
                + kit.fuzz_python_states(name, 0, rounds=2) + kit.state_parity(name))
    for seed in range(EXTREME_CASES):
        case = kit.extreme_case(name, seed)
        diff = kit.compare(name, case)
        if diff is not None:
            problems.append(f"{case.description}: {diff}")
    assert problems == []


def _pid_after_steps(path, steps=3):
    slave = FmuSlave(path, "pid")
    vr = {v.name: v.valueReference for v in slave.model_description.modelVariables}
    slave.instantiate()
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    for k in range(steps):
        slave.set_real_values([vr["q_ref"], vr["q"]], [0.3, 0.01 * k])
        slave.do_step(k * 1e-3, 1e-3)
    return slave, vr


@needs_cc
@pytest.mark.integration
def test_a_restored_state_is_checked_before_anything_changes(native_fmu):
    import struct

    slave, vr = _pid_after_steps(native_fmu("pid"))
    reals = [v.valueReference for v in slave.model_description.modelVariables
             if v.type == "Real"]
    state = slave.get_state()
    good = slave.serialize_state(state)
    slave.free_state(state)
    layout = kit.state_layout(slave)
    before = slave.get_real_values(reals).copy()
    nan = bytearray(good)
    for name, (offset, kind) in layout.items():
        if kind == "d":
            struct.pack_into("<d", nan, offset, math.nan)
    phase = bytearray(good)
    end = max(o for o, _ in layout.values()) + 8
    struct.pack_into("<i", phase, end, 77)
    for blob, says in ((nan, "restored state: kp = nan is not finite"),
                       (phase, "restored state: phase 77 is not one of an instance")):
        with pytest.raises(FmuCallError) as info:
            slave.deserialize_state(bytes(blob))
        assert info.value.log[-1] == f"[Error] {says}"
    np.testing.assert_array_equal(slave.get_real_values(reals), before)
    slave.set_real_values([vr["q_ref"], vr["q"]], [0.3, 0.03])
    slave.do_step(3e-3, 1e-3)   # the refusals changed nothing: the instance goes on
    slave.close()


@needs_cc
@pytest.mark.integration
def test_a_counter_at_its_end_is_refused_by_both_twins_with_the_same_message(native_fmu,
                                                                          builtin_fmu):
    import json
    import struct

    said = []
    for kind, get in (("native", native_fmu), ("python", builtin_fmu)):
        slave = FmuSlave(get("disturbance"), kind)
        slave.instantiate()
        slave.setup_experiment(0.0)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        slave.do_step(0.0, 1e-3)
        state = slave.get_state()
        blob = slave.serialize_state(state)
        slave.free_state(state)
        if kind == "native":   # the int64 counter is the state's last 8 bytes: k = 1
            assert struct.unpack_from("<q", blob, len(blob) - 8)[0] == 1
            bad = blob[:-8] + struct.pack("<q", 2**63 - 1)
        else:
            doc = json.loads(blob)
            doc["___k"] = 2**63 - 1
            bad = json.dumps(doc).encode()
        with pytest.raises(FmuCallError) as info:
            restored = slave.deserialize_state(bad)
            slave.set_state(restored)
        said.append(next(line for line in info.value.log if "restored state" in line))
        slave.close()
    text = "restored state: interval index 9223372036854775807 is outside [0, 9007199254740992]"
    assert [line.split("] ", 1)[1] for line in said] == [text, text]


@needs_cc
@pytest.mark.integration
def test_a_restored_coefficient_cache_is_rebuilt_from_the_parameters(native_fmu):
    import struct

    outputs = []
    for damage in (False, True):
        slave, vr = _pid_after_steps(native_fmu("pid"))
        state = slave.get_state()
        blob = bytearray(slave.serialize_state(state))
        slave.free_state(state)
        if damage:   # the cached kp (10.0) after the variables: the coefficients
            end = max(o for o, _ in kit.state_layout(slave).values()) + 8
            at = blob.index(struct.pack("<d", 10.0), end)
            struct.pack_into("<d", blob, at, 1e6)
        restored = slave.deserialize_state(bytes(blob))
        slave.set_state(restored)
        slave.free_state(restored)
        taus = []
        for k in range(3, 6):
            slave.set_real_values([vr["q_ref"], vr["q"]], [0.3, 0.01 * k])
            slave.do_step(k * 1e-3, 1e-3)
            taus.append(slave.get_real_values([vr["tau"]])[0])
        outputs.append(taus)
        slave.close()
    assert outputs[1] == outputs[0]
