"""Fixed-step master algorithms, tested with pure-Python slaves against closed-form results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cam_cosim.engine.algorithm import (GaussSeidelAlgorithm, JacobiAlgorithm, TimeGrid,
                                        make_algorithm)
from cam_cosim.engine.observer import Recorder
from cam_cosim.errors import InitializationError, NonFiniteOutputError
from cam_cosim.scenario.links import Link, gauss_seidel_order
from cam_cosim.scenario.variables import VariableIndex

from cosim_testkit import Constant, Gain, Integrator, MockVar


def link(slaves, src, src_var, dst, dst_var, gain=1.0, offset=0.0):
    names = [s.name for s in slaves]
    i, j = names.index(src), names.index(dst)
    return Link(i, slaves[i]._vr[src_var], j, slaves[j]._vr[dst_var], gain, offset,
                src_var, dst_var)


def run(algo, slaves, start, h, n, observer=None, events=None):
    """The execution's call order, by hand: setup, initialize, step."""
    for s in slaves:
        s.instantiate()
        s.setup_experiment(start, start + n * h)
        s.enter_initialization_mode()
    algo.initialize(start)
    for s in slaves:
        s.exit_initialization_mode()
    algo.read_outputs(start)
    algo.simulate(start, h, n, observer, events)


def chain(order=("src", "a", "b")):
    """Constant 1 -> integrator a -> integrator b, declared in the given order."""
    made = {"src": Constant("src"), "a": Integrator("a"), "b": Integrator("b")}
    slaves = [made[n] for n in order]
    links = [link(slaves, "src", "y", "a", "u"), link(slaves, "a", "y", "b", "u")]
    return made, slaves, links


# --- ordering -----------------------------------------------------------------------------


def L(a, b):
    return Link(a, 0, b, 0)


def test_order_is_topological_whatever_the_declaration_order():
    # 2 -> 0 -> 1 must step as 2, 0, 1.
    assert gauss_seidel_order(3, [L(2, 0), L(0, 1)]) == [2, 0, 1]


def test_order_keeps_declaration_order_inside_a_cycle_and_for_independent_instances():
    # 1 <-> 2 is a cycle fed by 3; 0 is independent.
    order = gauss_seidel_order(4, [L(1, 2), L(2, 1), L(3, 1)])
    assert order == [0, 3, 1, 2]
    # The cycle's entry point does not change the order inside it.
    assert gauss_seidel_order(3, [L(0, 1), L(1, 0), L(2, 1)]) == [2, 0, 1]


def test_order_of_a_larger_graph_respects_every_edge_between_components():
    edges = [(5, 4), (4, 3), (3, 4), (3, 2), (2, 1), (1, 0), (6, 0)]
    order = gauss_seidel_order(7, [L(a, b) for a, b in edges])
    pos = {v: p for p, v in enumerate(order)}
    for a, b in edges:
        if {a, b} != {3, 4}:
            assert pos[a] < pos[b]
    assert sorted(order) == list(range(7))
    assert pos[3] < pos[4]  # inside the cycle {3, 4}: declaration order


# --- Jacobi versus Gauss-Seidel -----------------------------------------------------------


@pytest.mark.parametrize("n", [1, 7, 40])
def test_jacobi_chain_matches_closed_form(n):
    h = 0.05
    made, slaves, links = chain()
    run(JacobiAlgorithm(slaves, links), slaves, 0.0, h, n)
    # Jacobi: b sees a's output of t_k = k h, so b(n) = h^2 * sum_{k<n} k.
    assert made["a"]["y"] == pytest.approx(n * h, rel=1e-12)
    assert made["b"]["y"] == pytest.approx(h * h * n * (n - 1) / 2, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("n", [1, 7, 40])
def test_gauss_seidel_chain_matches_closed_form_even_when_declared_backwards(n):
    h = 0.05
    made, slaves, links = chain(order=("b", "a", "src"))
    algo = GaussSeidelAlgorithm(slaves, links)
    assert [slaves[i].name for i in algo.order] == ["src", "a", "b"]
    run(algo, slaves, 0.0, h, n)
    # Gauss-Seidel: b sees a's output at the end of a's step, (k + 1) h.
    assert made["a"]["y"] == pytest.approx(n * h, rel=1e-12)
    assert made["b"]["y"] == pytest.approx(h * h * n * (n + 1) / 2, rel=1e-12)


def test_gauss_seidel_cycle_uses_previous_value_on_the_edge_back_to_the_earlier_instance():
    # a: y += h * u_a with u_a <- -b.y ; b: y += h * u_b with u_b <- a.y ; a(0) = 1.
    a, b = Integrator("a", x0=1.0), Integrator("b")
    slaves = [a, b]
    links = [link(slaves, "b", "y", "a", "u", gain=-1.0), link(slaves, "a", "y", "b", "u")]
    h, n = 0.1, 25
    run(GaussSeidelAlgorithm(slaves, links), slaves, 0.0, h, n)
    # Symplectic Euler: a uses b of the previous step, b uses a of this step.
    xa, xb = 1.0, 0.0
    for _ in range(n):
        xa = xa - h * xb
        xb = xb + h * xa
    assert (a["y"], b["y"]) == pytest.approx((xa, xb), rel=1e-12)


def test_communication_points_are_start_plus_k_h_not_accumulated():
    start, h, n = 0.1, 0.1, 300
    made, slaves, links = chain()
    run(JacobiAlgorithm(slaves, links), slaves, start, h, n)
    times = [t for t, _ in made["a"].steps]
    assert times == [start + k * h for k in range(n)]
    # Accumulating t += h would have drifted from the exact grid by now.
    acc = start
    for _ in range(n - 1):
        acc += h
    assert acc != start + (n - 1) * h


def test_gain_and_offset_are_applied_on_the_way():
    src, a = Constant("src", c=2.0), Integrator("a")
    slaves = [src, a]
    links = [link(slaves, "src", "y", "a", "u", gain=3.0, offset=1.0)]
    h, n = 0.01, 50
    run(JacobiAlgorithm(slaves, links), slaves, 0.0, h, n)
    assert a["u"] == pytest.approx(7.0)
    assert a["y"] == pytest.approx(n * h * 7.0, rel=1e-12)


def test_make_algorithm_names():
    made, slaves, links = chain()
    assert isinstance(make_algorithm("jacobi", slaves, links), JacobiAlgorithm)
    assert isinstance(make_algorithm("gauss-seidel", slaves, links), GaussSeidelAlgorithm)
    with pytest.raises(ValueError, match="unknown algorithm"):
        make_algorithm("newton", slaves, links)


# --- multi-rate ---------------------------------------------------------------------------


def test_multirate_slow_instance_steps_every_rate_steps_with_inputs_sampled_at_its_times():
    h, n = 0.1, 10
    made, slaves, links = chain()
    run(JacobiAlgorithm(slaves, links, rates=[1, 1, 2]), slaves, 0.0, h, n)
    b = made["b"]
    assert [t for t, _ in b.steps] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8])
    assert [s for _, s in b.steps] == pytest.approx([0.2] * 5)
    # u_b sampled at t = 0, 0.2, ..: a(t_k) = k h; b = sum 2h * (k h) over even k < n.
    expected = sum(2 * h * (k * h) for k in range(0, n, 2))
    assert b["y"] == pytest.approx(expected, rel=1e-12)


def test_multirate_last_step_is_shortened_to_end_at_stop():
    h, n = 0.1, 5
    made, slaves, links = chain()
    run(GaussSeidelAlgorithm(slaves, links, rates=[1, 1, 2]), slaves, 0.0, h, n)
    steps = made["b"].steps
    assert [t for t, _ in steps] == pytest.approx([0.0, 0.2, 0.4])
    assert [s for _, s in steps] == pytest.approx([0.2, 0.2, 0.1])
    assert sum(s for _, s in steps) == pytest.approx(n * h)


def test_multirate_fast_instance_sees_the_slow_output_held_between_its_steps():
    # slow integrator (rate 3) of constant 1 feeds a fast integrator.
    src, slow, fast = Constant("src"), Integrator("slow"), Integrator("fast")
    slaves = [src, slow, fast]
    links = [link(slaves, "src", "y", "slow", "u"), link(slaves, "slow", "y", "fast", "u")]
    h, n = 0.1, 9
    index = VariableIndex({s.name: s.variables for s in slaves})
    rec = Recorder([index.variable("slow.y"), index.variable("fast.u")],
                   [s.name for s in slaves], slaves, n, 1, rates=[1, 3, 1])
    run(JacobiAlgorithm(slaves, links, rates=[1, 3, 1]), slaves, 0.0, h, n, rec)
    data = rec.result()
    assert len(data) == n + 1
    held = np.repeat([0.0, 0.3, 0.6], 3).tolist() + [0.9]
    assert data["slow.y"] == pytest.approx(held)
    assert data["fast.u"] == pytest.approx(held)
    assert fast["y"] == pytest.approx(sum(h * v for v in held[:n]))


# --- initialization -----------------------------------------------------------------------


def test_initialize_settles_an_algebraic_loop_to_its_fixed_point():
    g1, g2 = Gain("g1", k=0.5, b=1.0), Gain("g2", k=0.5)
    slaves = [g1, g2]
    links = [link(slaves, "g2", "y", "g1", "u"), link(slaves, "g1", "y", "g2", "u")]
    algo = JacobiAlgorithm(slaves, links)
    for s in slaves:
        s.instantiate()
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
    passes = algo.initialize(0.0, max_passes=200, rtol=1e-13, atol=1e-13)
    # y1 = 0.5 y2 + 1, y2 = 0.5 y1  =>  y1 = 4/3, y2 = 2/3.
    assert g1["y"] == pytest.approx(4 / 3, rel=1e-10)
    assert g2["y"] == pytest.approx(2 / 3, rel=1e-10)
    assert 2 < passes < 200


def test_initialize_propagates_along_a_feedthrough_chain():
    src = Constant("src", c=2.0)
    gains = [Gain(f"g{i}", k=2.0) for i in range(3)]
    slaves = [src] + gains
    links = [link(slaves, "src", "y", "g0", "u"), link(slaves, "g0", "y", "g1", "u"),
             link(slaves, "g1", "y", "g2", "u")]
    algo = JacobiAlgorithm(slaves, links)
    for s in slaves:
        s.instantiate()
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
    passes = algo.initialize(0.0)
    assert gains[2].get_real_values([gains[2]._vr["y"]])[0] == pytest.approx(16.0)
    # The connected outputs (src, g0, g1) change in passes 1..3; pass 4 confirms.
    assert passes == 4


def test_initialize_raises_when_the_loop_diverges():
    g1, g2 = Gain("g1", k=2.0, b=1.0), Gain("g2", k=2.0)
    slaves = [g1, g2]
    links = [link(slaves, "g2", "y", "g1", "u"), link(slaves, "g1", "y", "g2", "u")]
    algo = JacobiAlgorithm(slaves, links)
    for s in slaves:
        s.instantiate()
        s.setup_experiment(0.0)
        s.enter_initialization_mode()
    with pytest.raises(InitializationError, match="did not settle") as info:
        algo.initialize(0.0, max_passes=20)
    assert info.value.instance in ("g1", "g2")


# --- faults and events ---------------------------------------------------------------------


@pytest.mark.parametrize("cls", [JacobiAlgorithm, GaussSeidelAlgorithm])
def test_non_finite_output_is_reported_with_instance_variable_and_time(cls):
    src, a, b = Constant("src"), Integrator("a", nan_at=0.3), Integrator("b")
    slaves = [src, a, b]
    links = [link(slaves, "src", "y", "a", "u"), link(slaves, "a", "y", "b", "u")]
    with pytest.raises(NonFiniteOutputError) as info:
        run(cls(slaves, links), slaves, 0.0, 0.1, 10)
    err = info.value
    assert (err.instance, err.variable) == ("a", "y")
    assert math.isnan(err.value)
    # The step starting at 0.3 produces NaN; it is seen when read, at 0.4.
    assert err.time == pytest.approx(0.4)
    assert math.isfinite(b["u"]) and math.isfinite(b["y"])  # the NaN never travelled on


class _Events:
    """Minimal events object: set a mock's parameter at step k."""

    def __init__(self, k, slave, name, value):
        self.next_k, self._slave, self._name, self._value = k, slave, name, value
        self.applied_at = None

    def apply(self, k):
        assert self.applied_at is None
        self.applied_at = k
        self._slave.set_real_values([self._slave._vr[self._name]], [self._value])
        self.next_k = 10 ** 9
        return self.next_k


@pytest.mark.parametrize("cls", [JacobiAlgorithm, GaussSeidelAlgorithm])
def test_event_is_applied_before_the_step_at_its_index(cls):
    made, slaves, links = chain()
    h, n = 0.1, 10
    ev = _Events(4, made["src"], "c", 3.0)
    run(cls(slaves, links), slaves, 0.0, h, n, events=ev)
    assert ev.applied_at == 4
    # a integrates 1 for 4 steps, then 3 for 6 steps.
    assert made["a"]["y"] == pytest.approx(h * (4 * 1 + 6 * 3))


# --- one batched get per instance and step ---------------------------------------------------


class TwoOutputs(Integrator):
    """Integrator with a second Real output ``y2 = 2 y`` (for recorded-but-unconnected)."""

    SPEC = Integrator.SPEC + (MockVar("y2", "output"),)

    def compute(self) -> None:
        self["y2"] = 2.0 * self["y"]


def start_and_read(algo, slaves, start, stop):
    """The execution's call order up to the first step; then forget the calls so far."""
    for s in slaves:
        s.instantiate()
        s.setup_experiment(start, stop)
        s.enter_initialization_mode()
    algo.initialize(start)
    for s in slaves:
        s.exit_initialization_mode()
    algo.read_outputs(start)
    for s in slaves:
        s.reads.clear()
        s.writes.clear()


def recorded(slaves, *names):
    index = VariableIndex({s.name: s.variables for s in slaves})
    variables = [index.variable(nm) for nm in names]
    position = {s.name: i for i, s in enumerate(slaves)}
    observed = [(position[v.instance], v.value_reference, v.name) for v in variables
                if v.causality == "output" and v.type == "Real"]
    return variables, observed


@pytest.mark.parametrize("cls", [JacobiAlgorithm, GaussSeidelAlgorithm])
def test_each_instance_is_read_once_per_step_with_all_its_outputs_and_set_only_with_inputs(cls):
    src, a, b = Constant("src"), TwoOutputs("a"), Integrator("b")
    slaves = [src, a, b]
    links = [link(slaves, "src", "y", "a", "u"), link(slaves, "a", "y", "b", "u")]
    # a.y is connected and recorded, a.y2 only recorded; b.y feeds nothing but is recorded.
    variables, observed = recorded(slaves, "src.y", "a.y", "a.y2", "b.y")
    h, n = 0.1, 6
    algo = cls(slaves, links, observed=observed)
    rec = Recorder(variables, [s.name for s in slaves], slaves, n)
    start_and_read(algo, slaves, 0.0, n * h)
    algo.simulate(0.0, h, n, rec)

    y, y2 = a._vr["y"], a._vr["y2"]
    # One get per communication point: Jacobi reads at t_0 .. t_n, Gauss-Seidel after each
    # step (t_1 .. t_n; t_0 was read before). b feeds nothing: read only to be recorded,
    # at every row (here every communication point).
    eager = n + 1 if cls is JacobiAlgorithm else n
    for s, count in ((src, eager), (a, eager), (b, n + 1)):
        times = [t for t, _ in s.reads]
        assert len(times) == count, s.name
        assert len(set(times)) == len(times), s.name  # never twice at one point
    assert {vrs for _, vrs in a.reads} == {(y, y2)}  # connected and recorded, one batch
    assert {vrs for _, vrs in src.reads} == {(src._vr["y"],)}
    # A set per step and at the final point, only for instances with connected inputs.
    assert src.writes == []
    assert len(a.writes) == len(b.writes) == n + 1
    data = rec.result()
    assert data["a.y2"] == pytest.approx(2.0 * data["a.y"], abs=1e-15)
    assert data["a.y"] == pytest.approx(data["time"], abs=1e-12)
    if cls is JacobiAlgorithm:
        expected_b = [h * h * k * (k - 1) / 2 for k in range(n + 1)]
    else:
        expected_b = [h * h * k * (k + 1) / 2 for k in range(n + 1)]
    assert data["b.y"] == pytest.approx(expected_b, abs=1e-12)


@pytest.mark.parametrize("cls", [JacobiAlgorithm, GaussSeidelAlgorithm])
def test_recorder_reads_only_the_non_outputs_itself_and_only_when_a_row_is_due(cls):
    made, slaves, links = chain()
    a = made["a"]
    variables, observed = recorded(slaves, "a.y", "a.u", "a.k", "b.y")
    h, n, every = 0.1, 9, 3
    algo = cls(slaves, links, observed=observed)
    rec = Recorder(variables, [s.name for s in slaves], slaves, n, every)
    start_and_read(algo, slaves, 0.0, n * h)
    algo.simulate(0.0, h, n, rec)

    own = [t for t, vrs in a.reads if vrs == (a._vr["u"], a._vr["k"])]
    assert own == pytest.approx([0.0, 0.3, 0.6, 0.9])  # the rows, nothing in between
    assert all(vrs in ((a._vr["y"],), (a._vr["u"], a._vr["k"])) for _, vrs in a.reads)
    # b's output feeds nothing: read at the rows only.
    assert [t for t, _ in made["b"].reads] == pytest.approx([0.0, 0.3, 0.6, 0.9])
    data = rec.result()
    assert data["time"] == pytest.approx([0.0, 0.3, 0.6, 0.9])
    assert data["a.u"] == pytest.approx([1.0] * 4)
    assert data["a.k"] == pytest.approx([1.0] * 4)
    assert data["a.y"] == pytest.approx(data["time"], abs=1e-12)


def test_an_observer_asking_for_outputs_not_read_yet_extends_the_reads():
    # Built without `observed`: the recorder's a.y2 is added when simulate gets the recorder,
    # and read again at the start so that Gauss-Seidel's first row is right.
    src, a = Constant("src"), TwoOutputs("a", x0=1.0)
    slaves = [src, a]
    links = [link(slaves, "src", "y", "a", "u")]
    algo = GaussSeidelAlgorithm(slaves, links)
    assert [nm for _, nm in algo.output_names] == ["y"]
    variables, observed = recorded(slaves, "a.y2")
    rec = Recorder(variables, [s.name for s in slaves], slaves, 4)
    start_and_read(algo, slaves, 0.0, 0.4)
    algo.simulate(0.0, 0.1, 4, rec)
    assert [nm for _, nm in algo.output_names] == ["y", "y2"]
    assert algo.output_position(1, a._vr["y2"]) == 1
    assert rec.result()["a.y2"] == pytest.approx([2.0, 2.2, 2.4, 2.6, 2.8])
    assert algo.observe(observed) is False  # already read: nothing laid out again


def test_the_default_time_grid_is_start_plus_k_h():
    g = TimeGrid(0.5, 1e-4)
    assert [g.t(k) for k in (0, 3, 10**6)] == [0.5, 0.5 + 3 * 1e-4, 0.5 + 10**6 * 1e-4]
    assert g.h(7, 10) == 10 * 1e-4 and g.uniform


def test_the_nanosecond_grid_is_libcosims_clock():
    g = TimeGrid(0.0, 1e-4, "nanoseconds")
    assert not g.uniform
    ts = [g.t(k) for k in range(20001)]
    assert ts[3] == 300000 / 1e9 and ts[20000] == 2.0
    hs = {g.h(k, 1) for k in range(20000)}
    assert all(g.h(k, 10) == ts[k + 10] - ts[k] for k in range(0, 19990, 7))
    assert len(hs) > 1            # the step varies by an ulp: t_{k+1} - t_k in double
    assert max(abs(h - 1e-4) for h in hs) < 1e-4 * 1e-9
    # It differs from start + k h, which is why libcosim's and our default runs differ.
    assert any(ts[k] != k * 1e-4 for k in range(20001))
    with pytest.raises(ValueError):
        TimeGrid(0.0, 1e-4, "ticks")
