"""The margin condition of a tuning: its penalty, and how the objective adds it."""

import math

import pytest

from cam_cosim.scenario.system import MarginJoint, MarginsSpec, TuneSpec
from cam_cosim.tuning.margin_condition import (INFEASIBLE, UNMEASURED, MarginCondition,
                                               margin_penalty, usable_below)
from cam_cosim.tuning.objective import STATUS_OK, Evaluation, TuningObjective
from margins_kit import pd_loop_system


def test_the_penalty_is_zero_below_the_limit_linear_above_and_capped():
    assert margin_penalty(1.8, 2.0, 5.0, 1e6) == 0.0
    assert margin_penalty(2.5, 2.0, 5.0, 1e6) == pytest.approx(2.5)
    assert margin_penalty(1e9, 2.0, 5.0, 1e6) == 1e6
    assert margin_penalty(math.inf, 2.0, 5.0, 1e6) == 1e6       # not measured


def test_a_hard_constraint_grades_a_violation_between_the_feasible_and_the_failed():
    """Above ms_max a hard constraint scores from INFEASIBLE * penalty up, rising with the
    excess and below the penalty of a failed or unmeasured candidate: every feasible
    candidate (an objective far below) ranks first, and among the violations the swarm
    can tell nearer from farther."""
    assert margin_penalty(2.0, 2.0, math.inf, 1e6) == 0.0
    values = [margin_penalty(ms, 2.0, math.inf, 1e6) for ms in (2.001, 2.5, 4.0, 40.0, 1e12)]
    assert values[0] > INFEASIBLE * 1e6
    assert values[0] == pytest.approx(INFEASIBLE * 1e6, rel=1e-3)
    assert values[-1] < UNMEASURED * 1e6
    # a loop that cannot be measured (unstable at the point, say): after every measured
    # one, graded by its conditions' objective, before the penalty of a failure
    unmeasured = [margin_penalty(math.inf, 2.0, math.inf, 1e6, j) for j in (0.0, 1.0, 9.0)]
    assert margin_penalty(math.inf, 2.0, math.inf, 1e6) == 1e6     # unknown: the penalty
    assert unmeasured[0] == UNMEASURED * 1e6
    values += unmeasured[1:]
    assert all(a < b for a, b in zip(values, values[1:]))
    assert values[-1] < 1e6
    # the hard constraint's usable results are below its least violation
    spec = TuneSpec(names=("c.k",), bounds=((0.0, 1.0),), ms_max=2.0)
    assert usable_below(spec) == INFEASIBLE * spec.penalty
    assert usable_below(TuneSpec(names=("c.k",), bounds=((0.0, 1.0),))) == spec.penalty
    soft = TuneSpec(names=("c.k",), bounds=((0.0, 1.0),), ms_max=2.0, margin_weight=1.0)
    assert usable_below(soft) == spec.penalty


class _Stub(TuningObjective):
    """The conditions replaced by a fixed evaluation: only the hook is under test."""

    def __init__(self, ev, margin):
        super().__init__(None, TuneSpec(names=("c.k",), bounds=((0.0, 1.0),)), margin=margin)
        self._ev = ev

    def _conditions(self, tuned, cutoff):
        return self._ev


class _Margin:
    def __init__(self, value, met=True):
        self.value, self.met, self.calls = value, met, 0

    def penalty(self, parameters, penalty, objective=math.inf):
        self.calls += 1
        return self.value, "Ms 3 (joint1 at hold0)", self.met


def test_the_objective_adds_the_margin_penalty_to_a_finished_candidate():
    margin = _Margin(0.25)
    ev = _Stub(Evaluation(1.0, STATUS_OK, 0.1), margin).evaluate([0.5])
    assert ev.value == pytest.approx(1.25) and ev.status == STATUS_OK and margin.calls == 1


def test_a_stopped_candidate_is_not_measured_and_a_violation_is_penalised():
    margin = _Margin(0.25)
    stopped = Evaluation(3.0, "stopped at t=1 s: objective > 3 > cutoff 2", 0.1)
    assert _Stub(stopped, margin).evaluate([0.5]) is stopped and margin.calls == 0
    hard = _Stub(Evaluation(1.0, STATUS_OK, 0.1), _Margin(6e5, met=False)).evaluate([0.5])
    assert hard.value == 6e5 + 1.0 and hard.penalised and "margin" in hard.status
    failed = _Stub(Evaluation(1.0, STATUS_OK, 0.1), _Margin(1e6, met=False)).evaluate([0.5])
    assert failed.value == 1e6 and failed.penalised


def test_the_condition_measures_the_candidate_gains():
    resolved, make = pd_loop_system()
    spec = MarginsSpec(joints=(MarginJoint("j", "plant.u", "plant.tau_m", -1.0, None,
                                           "margins.joints[0]"),),
                       points=(("rest", None, ()),), settle=0.5, amplitude=0.01,
                       f_min=1.0, f_max=100.0, frequencies=40)
    condition = MarginCondition(resolved, spec, ms_max=1.01, weight=2.0, make_slave=make)
    ms, where = condition.worst_ms({})
    assert 1.01 < ms < 10.0 and where == "j at rest"
    value, said, met = condition.penalty({}, 1e6)
    assert value == pytest.approx(2.0 * (ms - 1.01)) and said.startswith("Ms ") and met
    # measured as cam-cosim margins measures it: the same loop, the same peak to 1 %
    alone, _ = condition.worst_ms({}, separately=True)
    assert alone == pytest.approx(ms, rel=0.01)
    # a candidate that drives the plant's start away from rest: its point is not reached
    spec_far = MarginsSpec(joints=spec.joints, points=(("rest", 0.01, ()),), amplitude=0.01,
                           f_min=1.0, f_max=100.0, frequencies=40)
    far = MarginCondition(resolved, spec_far, make_slave=make)
    assert far.worst_ms({"plant.q0": 1.0})[0] == math.inf
    # a hard constraint (the default) ranks it by its conditions' objective
    value, said, met = far.penalty({"plant.q0": 1.0}, 1e6, 3.0)
    assert value == 1e6 * (UNMEASURED + (1 - UNMEASURED) * 0.75)
    assert not met and "does not reach" in said
