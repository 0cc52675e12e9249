"""Recorder (one preallocated structured array) and CSV files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cam_cosim.engine.algorithm import GaussSeidelAlgorithm, JacobiAlgorithm
from cam_cosim.engine.observer import Recorder
from cam_cosim.errors import FmuCallError, NonFiniteOutputError
from cam_cosim.scenario.links import Link
from cam_cosim.scenario.variables import VariableIndex, select_variables

from cosim_testkit import Constant, Integrator


def system_of(*slaves):
    index = VariableIndex({s.name: s.variables for s in slaves})
    return index, [s.name for s in slaves], list(slaves)


def start_all(slaves, t0=0.0):
    for s in slaves:
        s.instantiate()
        s.setup_experiment(t0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()


def test_select_variables_dedupes_and_skips_time():
    src, a = Constant("src"), Integrator("a")
    index, _, _ = system_of(src, a)
    chosen = select_variables(index, ["time", "a.y", "a.*", "src.y"])
    names = [v.qualified for v in chosen]
    assert names[0] == "src.y"  # instance order, not pattern order
    assert names.count("a.y") == 1
    assert set(names) == {"src.y", "a.u", "a.k", "a.x0", "a.fail_at", "a.nan_at",
                          "a.n_steps", "a.y"}


def test_columns_are_time_then_outputs_then_other_reals_then_integers_and_booleans():
    src, a = Constant("src"), Integrator("a")
    index, names, slaves = system_of(src, a)
    rec = Recorder(select_variables(index, ["*"]), names, slaves, 4)
    assert rec.names == ("time", "src.y", "src.c", "src.mode", "src.on",
                         "a.y", "a.u", "a.k", "a.x0", "a.fail_at", "a.nan_at", "a.n_steps")
    assert rec.data.dtype.names == rec.names
    assert all(rec.data.dtype[nm] == np.float64 for nm in rec.names)


def run_chain(n, h, every, fail_at=math.inf, cls=JacobiAlgorithm):
    src, a = Constant("src", c=2.0), Integrator("a", fail_at=fail_at)
    index, names, slaves = system_of(src, a)
    links = [Link(0, src._vr["y"], 1, a._vr["u"], source_name="y", target_name="u")]
    algo = cls(slaves, links)
    rec = Recorder(select_variables(index, ["a.y", "a.u", "a.n_steps", "src.on"]), names,
                   slaves, n, every)
    start_all(slaves)
    algo.read_outputs(0.0)
    error = None
    try:
        algo.simulate(0.0, h, n, rec)
    except FmuCallError as e:
        error = e
    return rec, error


@pytest.mark.parametrize("cls", [JacobiAlgorithm, GaussSeidelAlgorithm])
def test_rows_at_every_interval_with_exact_times_and_values(cls):
    # Jacobi lets the recorder copy outputs at each row, Gauss-Seidel at each sample.
    n, h, every = 10, 0.1, 2
    rec, error = run_chain(n, h, every, cls=cls)
    assert error is None
    data = rec.result()
    assert len(data) == n // every + 1 == rec.n_rows
    assert data["time"].tolist() == [k * h for k in range(0, n + 1, every)]
    # a integrates u = 2 from 0: y(t_k) = 2 t_k; u is recorded after it is set.
    assert data["a.y"] == pytest.approx(2 * data["time"], abs=1e-12)
    assert data["a.u"] == pytest.approx(np.full(len(data), 2.0))
    assert data["a.n_steps"].tolist() == list(range(0, n + 1, every))
    assert data["src.on"].tolist() == [1.0] * len(data)


def test_stop_off_the_recording_grid_is_not_recorded():
    rec, _ = run_chain(n=7, h=0.1, every=3)
    assert rec.result()["time"] == pytest.approx([0.0, 0.3, 0.6])


def test_fault_keeps_every_row_recorded_before_it():
    rec, error = run_chain(n=10, h=0.1, every=1, fail_at=0.55)
    assert isinstance(error, FmuCallError)
    data = rec.result()
    # Steps start at 0.0 .. 0.5 fine; the one starting at 0.6 fails after row t=0.6 is written.
    assert data["time"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert data["a.y"] == pytest.approx(2 * data["time"], abs=1e-12)
    assert rec.data.shape == (11,)  # allocated once for the whole run


@pytest.mark.parametrize("cls", [JacobiAlgorithm, GaussSeidelAlgorithm])
def test_recorded_but_unconnected_output_is_checked_for_nan(cls):
    a = Integrator("a", nan_at=0.2, u=1.0)
    index, names, slaves = system_of(a)
    algo = cls(slaves, [])
    rec = Recorder(select_variables(index, ["a.y"]), names, slaves, 10)
    start_all(slaves)
    algo.read_outputs(0.0)
    with pytest.raises(NonFiniteOutputError) as info:
        algo.simulate(0.0, 0.1, 10, rec)
    assert (info.value.instance, info.value.variable) == ("a", "y")
    assert info.value.time == pytest.approx(0.3)
    assert rec.result()["time"] == pytest.approx([0.0, 0.1, 0.2])


def test_recorded_outputs_need_the_algorithm_buffer():
    a = Integrator("a")
    index, names, slaves = system_of(a)
    rec = Recorder(select_variables(index, ["a.y", "a.u"]), names, slaves, 3)
    assert rec.real_outputs == ((0, a._vr["y"], "y"),)
    assert rec.needs_sample == (True,)  # a.u is read by the recorder itself
    start_all(slaves)
    rec.sample(0, 0.0)
    with pytest.raises(RuntimeError, match="bind"):
        rec.commit(0.0)
    with pytest.raises(ValueError, match="positions"):
        rec.bind(np.zeros(2), [0, 1])
    with pytest.raises(ValueError, match="outside"):
        rec.bind(np.zeros(2), [2])
    values = np.array([0.0, 7.5])
    rec.bind(values, [1])
    rec.sample(0, 0.0)
    rec.commit(0.0)
    values[1] = 8.5  # copied when sampled, not when committed
    rec.commit(0.1)
    rec.bind(values, [1], at_commit=True)
    values[1] = 9.5
    rec.sample(0, 0.2)
    values[1] = 10.5  # copied when committed
    rec.commit(0.2)
    assert rec.result()["a.y"].tolist() == [7.5, 7.5, 10.5]


def test_commit_beyond_capacity_is_refused():
    rec = Recorder([], [], [], 0)
    rec.commit(0.0)
    with pytest.raises(IndexError):
        rec.commit(0.1)
