"""FmuSlave: the FMI chokepoint, batched values, reset and state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cam_cosim.errors import FmuCallError, SimulationError
from cam_cosim.fmi.slave import FmuSlave, RealBuffer

from cosim_testkit import build_test_fmus


# --- real FMUs ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory)


def vr_of(slave, name):
    return next(v.valueReference for v in slave.model_description.modelVariables
                if v.name == name)


def started(path, name, **real_params):
    s = FmuSlave(path, name)
    s.instantiate()
    s.setup_experiment(0.0, 1.0)
    for k, v in real_params.items():
        s.set_real_values([vr_of(s, k)], [v])
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


@pytest.mark.integration
def test_batched_get_and_set_through_preallocated_buffers(fmus):
    with started(fmus["gain"], "g", k=3.0) as g:
        u = RealBuffer([vr_of(g, "u")])
        out = RealBuffer([vr_of(g, "y"), vr_of(g, "k"), vr_of(g, "u")])
        ptr = out.values.ctypes.data
        u.values[0] = 1.5
        g.set_real(u)
        values = g.get_real(out)
        assert values is out.values and out.values.ctypes.data == ptr
        assert values.tolist() == [4.5, 3.0, 1.5]  # y = k * u, direct feed-through
        g.do_step(0.0, 0.1)
        assert g.time == pytest.approx(0.1)
    assert g.state == "closed"


@pytest.mark.integration
def test_buffer_may_be_a_view_into_a_larger_array(fmus):
    flat = np.zeros(5)
    with started(fmus["gain"], "g", k=2.0) as g:
        g.set_real_values([vr_of(g, "u")], [4.0])
        buf = RealBuffer([vr_of(g, "y"), vr_of(g, "k")], flat[2:4])
        g.get_real(buf)
    assert flat.tolist() == [0.0, 0.0, 8.0, 2.0, 0.0]
    with pytest.raises(ValueError):
        RealBuffer([1, 2], flat[::2][:2])  # not contiguous


@pytest.mark.integration
def test_python_exception_inside_do_step_becomes_fmu_call_error_with_its_text(fmus):
    s = started(fmus["raiser"], "boom", fail_at=0.25, u=1.0)
    try:
        for k in range(2):
            s.do_step(k * 0.1, 0.1)
        with pytest.raises(FmuCallError) as info:
            for k in range(2, 10):
                s.do_step(k * 0.1, 0.1)
        err = info.value
        assert (err.instance, err.function, err.status) == ("boom", "fmi2DoStep", 4)
        assert err.time == pytest.approx(0.3)
        assert any("cct_raiser deliberate failure at t=0.300" in m for m in err.log)
        assert "cct_raiser deliberate failure" in str(err)
        assert s.state == "fatal"
        # fmi2Fatal: the standard allows no further call; reset gives a fresh instance.
        s.reset()
        assert s.state == "instantiated"
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        s.do_step(0.0, 0.1)
        assert s.get_real_values([vr_of(s, "fail_at")])[0] == pytest.approx(0.5)  # default
    finally:
        s.close()


@pytest.mark.integration
def test_reset_forgets_values_set_before(fmus):
    with started(fmus["integrator"], "i", k=5.0, u=1.0) as s:
        s.do_step(0.0, 0.1)
        assert s.get_real_values([vr_of(s, "y"), vr_of(s, "k")]).tolist() == \
            pytest.approx([0.5, 5.0])
        s.terminate()
        s.reset()
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
        assert s.get_real_values([vr_of(s, "k"), vr_of(s, "u")]).tolist() == [1.0, 0.0]


@pytest.mark.integration
def test_state_save_restore_and_serialize(fmus):
    with started(fmus["integrator"], "i", u=2.0) as s:
        y = [vr_of(s, "y")]
        s.do_step(0.0, 0.1)
        assert s.can_get_and_set_state and s.can_serialize_state
        state = s.get_state()
        blob = s.serialize_state(state)
        assert isinstance(blob, bytes) and blob
        s.do_step(0.1, 0.1)
        assert s.get_real_values(y)[0] == pytest.approx(0.4)
        s.set_state(state)
        assert s.get_real_values(y)[0] == pytest.approx(0.2)
        s.do_step(0.1, 0.1)
        s.do_step(0.2, 0.1)
        restored = s.deserialize_state(blob)
        s.set_state(restored)
        assert s.get_real_values(y)[0] == pytest.approx(0.2)
        s.free_state(state)
        with pytest.raises(ValueError):
            s.set_state(state)


@pytest.mark.integration
def test_state_functions_need_the_capability(tmp_path):
    from pythonfmu.builder import FmuBuilder
    import sys

    script = tmp_path / "cct_nostate.py"
    script.write_text(
        "from pythonfmu import Fmi2Causality, Fmi2Slave, Real\n\n\n"
        "class CctNostate(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.y = 1.0\n"
        "        self.register_variable(Real('y', causality=Fmi2Causality.output))\n\n"
        "    def do_step(self, current_time, step_size):\n"
        "        return True\n")
    saved = list(sys.path)
    try:
        path = FmuBuilder.build_FMU(script, dest=tmp_path / "out")
    finally:
        sys.path[:] = saved
    with started(path, "n") as s:
        assert not s.can_get_and_set_state
        with pytest.raises(SimulationError, match="does not support"):
            s.get_state()


@pytest.mark.integration
def test_integer_boolean_and_string_setters_reject_bad_value_references(fmus):
    with started(fmus["gain"], "g") as g:
        # PythonFMU raises TypeError for a type mismatch: reported as a failed call.
        with pytest.raises(FmuCallError) as info:
            g.set_integer([vr_of(g, "k")], [1])
        assert info.value.function == "fmi2SetInteger"
        assert any("not of type Integer" in m for m in info.value.log)


@pytest.mark.integration
def test_instances_of_one_fmu_are_independent(fmus):
    a = started(fmus["gain"], "a", k=2.0)
    b = started(fmus["gain"], "b", k=-1.0)
    try:
        for s in (a, b):
            s.set_real_values([vr_of(s, "u")], [3.0])
        assert a.get_real_values([vr_of(a, "y")])[0] == 6.0
        assert b.get_real_values([vr_of(b, "y")])[0] == -3.0
        assert math.isclose(a.get_real_values([vr_of(a, "k")])[0], 2.0)
    finally:
        a.close()
        b.close()


# --- the logger, shared with fmpy -----------------------------------------------------------

_AFTER_A_SLAVE = """
import gc, sys
from fmpy import extract, instantiate_fmu, read_model_description
from cam_cosim.fmi.slave import FmuSlave
path = sys.argv[1]
slave = FmuSlave(path, "p")
slave.instantiate()
slave.close()
del slave
gc.collect()
md = read_model_description(path)
fmu = instantiate_fmu(extract(path), md, fmi_type="CoSimulation")   # fmpy's own callbacks
try:
    fmu.getReal([123456])   # an unknown value reference: the FMU logs an error
except Exception:
    pass
print("still here")
"""


@pytest.mark.integration
def test_fmpy_default_logger_works_after_a_slave_is_gone(fmu_cache):
    # fmpy's logger proxy keeps one logger for the whole process, the last one registered:
    # ours must outlive every slave, and pass on what fmpy's own FMUs log. Before, a closed
    # slave's callback stayed registered and the next message crashed the process.
    import subprocess
    import sys

    from cam_cosim.fmi import native_build

    if not native_build.native_available():
        pytest.skip("no C compiler: the native FMUs cannot be built here")
    path = native_build.ensure_native("pid", fmu_cache)
    done = subprocess.run([sys.executable, "-c", _AFTER_A_SLAVE, str(path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "still here" in done.stdout
    assert "[ERROR]" in done.stdout   # the FMU's message, printed as fmpy prints it

_LATE_LOG = """
import gc, sys
from cam_cosim.errors import FmuCallError
from cam_cosim.fmi.slave import FmuSlave

first = FmuSlave(sys.argv[1], "first")
first.instantiate()
last = FmuSlave(sys.argv[1], "last")
last.instantiate()
last.close()
del last
gc.collect()
junk = [bytearray(96) for _ in range(20000)]   # reuse what the last slave freed
for _ in range(3):
    try:
        first.get_real_values([999])
    except FmuCallError as exc:
        assert any("999" in line for line in exc.log), exc.log
        if first.state == "fatal":
            break
print("logged")
"""


@pytest.mark.integration
def test_an_fmu_logs_safely_after_the_slave_made_last_is_freed(builtin_fmu):
    # fmpy's logger proxy keeps one process-wide pointer to the logger it saw last: with a
    # logger per slave it dangled once that slave was freed, and the next message of any
    # FMU jumped into freed memory (a segmentation fault, or a corrupted heap at exit).
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _LATE_LOG, str(builtin_fmu("pid"))],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "logged", done.stderr[-2000:]
