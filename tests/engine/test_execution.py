"""Execution lifecycle: phases, events, faults, reuse with reset, and the real FMI path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cam_cosim.engine.execution import Execution, RunResult
from cam_cosim.errors import (FmuCallError, InitializationError, NonFiniteOutputError,
                              ScenarioError, SimulationError)
from cam_cosim.scenario.system import (Connection, Event, Instance, Record, Simulation, System)

from cosim_testkit import Constant, Gain, Integrator, build_test_fmus, mock_factory


def mock_system(classes, connections, parameters=None, events=(), record=("*.y", "*.u"),
                simulation=None, rates=None, interval=None):
    parameters = parameters or {}
    rates = rates or {}
    instances = {n: Instance(n, "mock", parameters=parameters.get(n, {}), rate=rates.get(n, 1))
                 for n in classes}
    system = System(simulation=simulation or Simulation(0.0, 1.0, 0.1),
                    instances=instances, connections=tuple(connections),
                    events=tuple(events), record=Record(tuple(record), interval))
    return system


def mock_execution(classes, connections, **kw):
    strict = kw.pop("strict", False)
    return Execution(mock_system(classes, connections, **kw), strict,
                     slave_factory=mock_factory(classes))


CHAIN = {"src": Constant, "a": Integrator, "b": Integrator}
CHAIN_LINKS = (Connection("src.y", "a.u"), Connection("a.y", "b.u"))


def test_run_follows_the_fmi_phases_and_terminates():
    with mock_execution(CHAIN, CHAIN_LINKS,
                        parameters={"a": {"x0": 1.0, "k": 2.0}, "src": {"c": 0.5}}) as ex:
        result = ex.run()
        a = ex.slaves["a"]
        names = [c[0] for c in a.calls]
        assert names[:2] == ["instantiate", "setup_experiment"]
        # Parameters (initial exact) before initialization mode, in one batched call.
        i_set = names.index("set_real_values")
        assert a.calls[i_set][1] == ("x0", "k")
        assert i_set < names.index("enter_initialization_mode") < \
            names.index("exit_initialization_mode") < names.index("terminate")
        assert a.calls[1][1] == (0.0, 1.0)
    assert isinstance(result, RunResult)
    assert result.complete and result.error is None and result.wall_time > 0
    data = result.data
    assert data.dtype.names[0] == "time"
    assert data["time"].tolist() == [0.1 * k for k in range(11)]
    assert data["a.y"] == pytest.approx(1.0 + 2.0 * 0.5 * data["time"])
    assert all(c[0] == "close" for c in (s.calls[-1] for s in ex.slaves.values()))


def test_record_interval_and_stop_override():
    with mock_execution(CHAIN, CHAIN_LINKS, interval=0.3) as ex:
        result = ex.run(stop=2.0)
    assert result.data["time"] == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8])
    assert result.data["a.y"][-1] == pytest.approx(1.8)


def test_events_apply_at_the_first_communication_point_at_or_after_their_time():
    events = [Event(0.30000000000000004, "src.c", 3.0), Event(0.7, "src.c", 0.0)]
    with mock_execution(CHAIN, CHAIN_LINKS, events=events) as ex:
        result = ex.run()
    # u = 1 for steps starting at 0.0 .. 0.2, 3 for 0.3 .. 0.6, 0 from 0.7 on.
    assert result.data["a.u"].tolist() == [1, 1, 1, 3, 3, 3, 3, 0, 0, 0, 0]
    assert result.data["a.y"][-1] == pytest.approx(0.1 * (3 * 1 + 4 * 3))


def test_gauss_seidel_and_multirate_are_selected_from_the_system():
    sim = Simulation(0.0, 1.0, 0.1, "gauss-seidel")
    with mock_execution(CHAIN, CHAIN_LINKS, simulation=sim, rates={"b": 2}) as ex:
        result = ex.run()
        steps = ex.slaves["b"].steps
    assert ex.algorithm.name == "gauss-seidel"
    assert [t for t, _ in steps] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8])
    # GS: b samples a's output after a's step: a = (k + 1) h at even k.
    assert result.data["b.y"][-1] == pytest.approx(sum(0.2 * (k + 1) * 0.1
                                                       for k in range(0, 10, 2)))


def test_reuse_resets_and_reapplies_parameters_and_overrides_do_not_leak():
    params = {"a": {"k": 2.0}}
    with mock_execution(CHAIN, CHAIN_LINKS, parameters=params) as ex:
        first = ex.run()
        override = ex.run(parameters={"a.k": 5.0, "src.c": 2.0})
        again = ex.run()
        assert [c[0] for c in ex.slaves["a"].calls].count("reset") == 2
    with mock_execution(CHAIN, CHAIN_LINKS, parameters=params) as fresh_ex:
        fresh = fresh_ex.run()
    for name in first.data.dtype.names:
        np.testing.assert_array_equal(first.data[name], fresh.data[name])
        np.testing.assert_array_equal(again.data[name], fresh.data[name])
    assert first.data["a.y"][-1] == pytest.approx(2.0)
    assert override.data["a.y"][-1] == pytest.approx(10.0)


def test_bad_overrides_are_scenario_errors():
    with mock_execution(CHAIN, CHAIN_LINKS) as ex:
        with pytest.raises(ScenarioError) as info:
            ex.run(parameters={"a.kk": 1.0, "a.y": 2.0, "zz.k": 1.0})
        assert [p.key for p in info.value.problems] == ["a.kk", "a.y", "zz.k"]
        with pytest.raises(ScenarioError, match="leaves no step"):
            ex.run(stop=0.0)
        assert ex.run().complete  # nothing was left half-done


def test_fault_mid_run_keeps_the_recorded_rows_and_the_next_run_recovers():
    with mock_execution(CHAIN, CHAIN_LINKS, parameters={"b": {"fail_at": 0.55}}) as ex:
        result = ex.run()
        assert not result.complete
        assert isinstance(result.error, FmuCallError)
        assert result.error.instance == "b" and result.error.time == pytest.approx(0.6)
        assert result.data["time"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
        assert result.data["a.y"] == pytest.approx(result.data["time"])
        with pytest.raises(FmuCallError):
            result.raise_for_error()
        with pytest.raises(FmuCallError) as info:
            ex.run(raise_errors=True)
        assert len(info.value.result.data) == 7
        ok = ex.run(parameters={"b.fail_at": 10.0})
        assert ok.complete and len(ok.data) == 11
    assert ok.raise_for_error() is ok


def test_non_finite_output_stops_the_run_with_its_location():
    with mock_execution(CHAIN, CHAIN_LINKS, parameters={"a": {"nan_at": 0.4}}) as ex:
        result = ex.run()
    err = result.error
    assert isinstance(err, NonFiniteOutputError)
    assert (err.instance, err.variable, err.time) == ("a", "y", pytest.approx(0.5))
    assert result.data["time"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    assert np.isfinite(result.data["a.y"]).all()


def test_initial_values_settle_through_feedthrough_or_fail():
    classes = {"src": Constant, "g": Gain, "a": Integrator}
    links = (Connection("src.y", "g.u"), Connection("g.y", "a.u"))
    with mock_execution(classes, links, parameters={"g": {"k": 4.0}, "src": {"c": 0.5}}) as ex:
        result = ex.run()
    # The input a.u = 2 is already right at t = 0 (settled before the first step).
    assert result.data["a.u"].tolist() == [2.0] * 11
    loop = {"g1": Gain, "g2": Gain}
    links = (Connection("g1.y", "g2.u"), Connection("g2.y", "g1.u"))
    with mock_execution(loop, links, parameters={"g1": {"k": 2.0, "b": 1.0},
                                                 "g2": {"k": 2.0}}) as ex:
        result = ex.run()
    assert isinstance(result.error, InitializationError)
    assert len(result.data) == 0 and result.data.dtype.names[0] == "time"


def test_initialization_values_are_what_the_master_gives_the_inputs():
    """Where every link is an identity the master passes each source as it is (a -0.0
    stays -0.0); otherwise it gives gain * source + offset."""
    classes = {"src": Constant, "a": Integrator, "b": Integrator}
    identity = (Connection("src.y", "a.u"), Connection("src.y", "b.u"))
    with mock_execution(classes, identity, parameters={"src": {"c": -0.0}}) as ex:
        values = ex.initialization_values()
        assert [math.copysign(1.0, v) for v in values.values()] == [-1.0, -1.0]
    scaled = (Connection("src.y", "a.u"), Connection("src.y", "b.u", gain=2.0, offset=1.0))
    with mock_execution(classes, scaled, parameters={"src": {"c": 0.75}}) as ex:
        values = ex.initialization_values()
        assert values == {"a.u": 0.75, "b.u": 2.5}
        assert list(values) == ["a.u", "b.u"]   # in the order of the connections


def test_wall_time_limit_stops_a_long_run():
    sim = Simulation(0.0, 1e4, 0.01)
    with mock_execution(CHAIN, CHAIN_LINKS, simulation=sim, record=("a.y",),
                        interval=1.0) as ex:
        result = ex.run(time_limit=0.05)
    assert not result.complete
    assert isinstance(result.error, SimulationError) and "wall-time" in str(result.error)
    assert 0 < len(result.data) < 10001
    assert result.wall_time < 5


def test_invalid_system_is_refused_and_its_slaves_closed():
    created = []

    def factory(inst):
        s = CHAIN[inst.name](inst.name)
        created.append(s)
        return s

    system = mock_system(CHAIN, (Connection("src.y", "a.y"),))
    with pytest.raises(ScenarioError, match="output-to-output"):
        Execution(system, slave_factory=factory)
    assert created and all(s.state == "closed" for s in created)


def test_strict_makes_unconnected_inputs_errors():
    links = (Connection("src.y", "a.u"),)
    with mock_execution(CHAIN, links) as ex:
        assert [w.key for w in ex.warnings] == ["instances.b"]
    with pytest.raises(ScenarioError, match="not connected"):
        mock_execution(CHAIN, links, strict=True)


def test_closed_execution_refuses_to_run():
    ex = mock_execution(CHAIN, CHAIN_LINKS)
    ex.close()
    ex.close()
    with pytest.raises(SimulationError, match="closed"):
        ex.run()


# --- the real FMI path ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_test_fmus(tmp_path_factory)


def fmu_system(fmus, parameters=None, events=(), algorithm="jacobi"):
    parameters = parameters or {}

    def inst(name, key):
        return Instance(name, key, fmu_path=fmus[key], parameters=parameters.get(name, {}))

    return System(
        simulation=Simulation(0.0, 1.0, 0.05, algorithm),
        instances={"i1": inst("i1", "integrator"), "g": inst("g", "gain"),
                   "i2": inst("i2", "integrator")},
        connections=(Connection("i1.y", "g.u"), Connection("g.y", "i2.u", gain=0.5)),
        events=tuple(events), record=Record(("*.y", "*.u")))


BASE = {"i1": {"u": 1.0, "k": 2.0}, "g": {"k": 3.0}, "i2": {"x0": 1.0}}


@pytest.mark.integration
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_fmus_give_the_same_result_as_the_mock_slaves(fmus, algorithm):
    events = (Event(0.5, "g.k", -1.0),)
    with Execution(fmu_system(fmus, BASE, events, algorithm)) as ex:
        real = ex.run()
    classes = {"i1": Integrator, "g": Gain, "i2": Integrator}
    mock = fmu_system(fmus, BASE, events, algorithm)
    with Execution(mock, slave_factory=mock_factory(classes)) as ex:
        expected = ex.run()
    assert real.complete and expected.complete
    assert real.data.dtype.names == ("time", "i1.y", "i1.u", "g.y", "g.u", "i2.y", "i2.u")
    for name in real.data.dtype.names:
        np.testing.assert_allclose(real.data[name], expected.data[name], rtol=1e-12,
                                   atol=1e-12, err_msg=name)
    assert real.data["i1.y"][-1] == pytest.approx(2.0)


@pytest.mark.integration
def test_fmu_reuse_after_reset_matches_a_fresh_instance_and_overrides_do_not_leak(fmus):
    with Execution(fmu_system(fmus, BASE)) as ex:
        first = ex.run()
        changed = ex.run(parameters={"g.k": 10.0, "i2.x0": -1.0})
        again = ex.run()
    with Execution(fmu_system(fmus, BASE)) as ex:
        fresh = ex.run()
    for name in fresh.data.dtype.names:
        np.testing.assert_array_equal(first.data[name], fresh.data[name])
        np.testing.assert_array_equal(again.data[name], fresh.data[name])
    assert not np.allclose(changed.data["i2.y"], fresh.data["i2.y"])
    # Without re-applying parameters after fmi2Reset, i1 would integrate u = 0.
    assert again.data["i1.y"][-1] == pytest.approx(2.0)
    assert changed.data["i2.y"][0] == pytest.approx(-1.0)


@pytest.mark.integration
def test_python_exception_in_an_fmu_keeps_data_and_the_next_run_works(fmus):
    system = System(
        simulation=Simulation(0.0, 1.0, 0.1),
        instances={"i1": Instance("i1", "integrator", fmu_path=fmus["integrator"],
                                  parameters={"u": 1.0}),
                   "r": Instance("r", "raiser", fmu_path=fmus["raiser"],
                                 parameters={"fail_at": 0.45})},
        connections=(Connection("i1.y", "r.u"),), record=Record(("*.y",)))
    with Execution(system) as ex:
        results = [ex.run(), ex.run(), ex.run(parameters={"r.fail_at": 2.0})]
    for bad in results[:2]:
        assert not bad.complete
        assert isinstance(bad.error, FmuCallError) and bad.error.instance == "r"
        assert "cct_raiser deliberate failure at t=0.500" in str(bad.error)
        assert bad.data["time"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
        assert bad.data["i1.y"] == pytest.approx(bad.data["time"])
    assert results[2].complete and len(results[2].data) == 11


@pytest.mark.integration
def test_nan_from_an_fmu_is_caught(fmus):
    system = System(
        simulation=Simulation(0.0, 1.0, 0.1),
        instances={"n": Instance("n", "nan", fmu_path=fmus["nan"], parameters={"u": 1.0}),
                   "i": Instance("i", "integrator", fmu_path=fmus["integrator"])},
        connections=(Connection("n.y", "i.u"),), record=Record(("i.y",)))
    with Execution(system) as ex:
        result = ex.run()
    err = result.error
    assert isinstance(err, NonFiniteOutputError)
    assert (err.instance, err.variable) == ("n", "y") and math.isnan(err.value)
    assert err.time == pytest.approx(0.4)
    assert result.data["time"] == pytest.approx([0.0, 0.1, 0.2, 0.3])


def spy_on_reads(slave, log):
    """Log ``(slave time, value references, values returned)`` of every batched get."""
    original = slave.get_real

    def get_real(buffer):
        values = original(buffer)
        log.append((slave.time, tuple(buffer.vrs.tolist()), values.copy()))
        return values

    slave.get_real = get_real


@pytest.mark.integration
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_fmus_are_read_once_per_point_and_recorded_outputs_are_the_values_returned(
        fmus, algorithm):
    with Execution(fmu_system(fmus, BASE, algorithm=algorithm)) as ex:
        logs = {name: [] for name in ex.slaves}
        for name, slave in ex.slaves.items():
            spy_on_reads(slave, logs[name])
        result = ex.run(raise_errors=True)
        variables = {name: ex.index.of(name) for name in ex.slaves}
    data = result.data
    for name, log in logs.items():
        outputs = {v.value_reference for v in variables[name].values()
                   if v.causality == "output"}
        reads = [(t, vrs, vals) for t, vrs, vals in log if set(vrs) & outputs]
        # After the start (where initialization reads too), one get per communication point.
        later = [round(t, 9) for t, _, _ in reads if t > 1e-9]
        assert len(later) == len(set(later)) == 20, name
        for v in variables[name].values():
            if v.causality != "output" or v.type != "Real":
                continue
            for t, recorded in zip(data["time"], data[v.qualified]):
                # The value the FMU returned at the last read at that point.
                returned = [vals[vrs.index(v.value_reference)] for tr, vrs, vals in reads
                            if abs(tr - t) < 1e-9 and v.value_reference in vrs][-1]
                assert recorded == returned, (v.qualified, t)


# --- CamFmu's Real access (runs inside every built-in FMU) ---------------------------------


def make_probe():
    from pythonfmu import Fmi2Causality, Real

    from cam_cosim_fmus.fmu_base import CamFmu

    class Probe(CamFmu):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_parameter("k", 2.0, "1", "a gain")
            self.add_parameter("n", 3, "1", "an integer", integer=True)
            self.add_input("u", 0.5, "rad", "an input")
            self.add_output("y", -1.25, "rad", "an output")
            self.register_variable(Real("twice", causality=Fmi2Causality.output,
                                        getter=lambda: 2.0 * self.k))

        def do_step(self, current_time, step_size):
            return True

    probe = Probe(instance_name="probe")
    vr = {v.name: v.value_reference for v in probe.vars.values()}
    return probe, vr


def test_cam_slave_real_access_gives_pythonfmus_values_and_errors():
    from pythonfmu import Fmi2Slave

    probe, vr = make_probe()
    reals = [vr["y"], vr["k"], vr["twice"], vr["u"], vr["k"]]
    assert probe.get_real(reals) == Fmi2Slave.get_real(probe, reals) == [-1.25, 2.0, 4.0,
                                                                          0.5, 2.0]
    assert all(type(x) is float for x in probe.get_real(reals))
    for bad, error in (([vr["k"], vr["n"]], TypeError), ([vr["y"], 99], KeyError)):
        with pytest.raises(error) as fast:
            probe.get_real(bad)
        with pytest.raises(error) as slow:
            Fmi2Slave.get_real(probe, bad)
        assert str(fast.value) == str(slow.value)
        assert error is KeyError or "not of type Real" in str(fast.value)

    twin, _ = make_probe()
    probe.set_real([vr["u"], vr["k"]], [0.75, 3.0])
    Fmi2Slave.set_real(twin, [vr["u"], vr["k"]], [0.75, 3.0])
    assert (probe.u, probe.k, probe.get_real([vr["twice"]])) == (twin.u, twin.k, [6.0])
    # A non-Real in the middle: the same error, and the values before it set, like pythonfmu.
    with pytest.raises(TypeError, match="not of type Real"):
        probe.set_real([vr["y"], vr["n"], vr["u"]], [9.0, 1.0, 9.0])
    with pytest.raises(TypeError, match="not of type Real"):
        Fmi2Slave.set_real(twin, [vr["y"], vr["n"], vr["u"]], [9.0, 1.0, 9.0])
    assert (probe.y, probe.n, probe.u) == (twin.y, twin.n, twin.u) == (9.0, 3, 0.75)
    # The fast path reads the attributes without pythonfmu's per-variable getter.
    probe.vars[vr["k"]].getter = None
    assert probe.get_real([vr["k"]]) == [3.0]


@pytest.mark.integration
def test_fmu_log_goes_to_the_instance_that_logged(cli_cache):
    """Two instances of one FMU: the failing one's error carries its own FMU log text.

    pythonfmu calls the logger of the instance created last, whichever instance logs; the
    slave routes messages by the instance name the FMU reports.
    """
    from pathlib import Path

    from cam_cosim.scenario.load import load_scenario

    root = Path(__file__).resolve().parents[2]
    scenario = load_scenario(root / "tests" / "data" / "case_b_1ms" / "case_b_cable.toml", stop=1.5,
                             variants=["fntsmc_leso"])
    with Execution(scenario.variant("fntsmc_leso")) as ex:
        for bad, good in (("ctrl1", "ctrl2"), ("ctrl2", "ctrl1")):
            result = ex.run(parameters={f"{bad}.beta": 0.0})
            assert not result.complete
            assert result.error.instance == bad
            assert any("beta must be positive" in m for m in result.error.log)
            assert f"instance '{bad}'" in str(result.error)
            assert "beta must be positive" in str(result.error)
        assert ex.run().complete
