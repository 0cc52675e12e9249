"""Tests of cam_cosim.tuning.optimize (SSA, ISSA, ABC) on the functions of benchmark_functions."""

from __future__ import annotations

import json
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from cam_cosim.errors import CamCosimError
from cam_cosim.tuning.optimize import (
    ALGORITHMS, OptimizerError, adaptive_weight, cloud_entropy, minimize, normal_cloud,
    serial_evaluator, ssa_c1,
)
from cam_cosim.tuning.tuning import cloud_model_figure
from benchmark_functions import (BENCHMARKS, ackley, random_rotation, rastrigin, rosenbrock,
                                 rotated, shifted, sphere)

# Every variant the public API can select, for tests that must hold for all of them.
VARIANTS = {
    "ssa": dict(algorithm="ssa"),
    "issa": dict(algorithm="issa"),
    "issa-cloud": dict(algorithm="issa", weight=False),
    "issa-weight": dict(algorithm="issa", cloud=False),
    "issa-printed": dict(algorithm="issa", follower="printed"),
    "abc": dict(algorithm="abc"),
}
BOX8 = [(-5.0, 5.0)] * 8


class CountingEvaluator:
    """Serial evaluator that records the shape of every batch it is given."""

    def __init__(self):
        self.shapes = []

    def __call__(self, objective, X):
        self.shapes.append(X.shape)
        return serial_evaluator(objective, X)


def thread_evaluator(objective, X):
    """A parallel evaluator (threads, completion order arbitrary, results in row order)."""
    with ThreadPoolExecutor(max_workers=4) as pool:
        return np.array(list(pool.map(objective, X)))


def same_result(a, b):
    """Bitwise equality of two results, history included."""
    return (np.array_equal(a.x, b.x) and a.fun == b.fun and a.history == b.history
            and a.n_evaluations == b.n_evaluations and a.n_iterations == b.n_iterations
            and a.n_nonfinite == b.n_nonfinite)


# --------------------------------------------------------------------------- convergence

def test_ssa_sphere_8d_reaches_optimum():
    res = minimize(sphere, BENCHMARKS["sphere"].bounds(8), iterations=300, seed=3,
                   algorithm="ssa")
    assert res.fun < 1e-6
    assert np.max(np.abs(res.x)) < 1e-3


def test_issa_sphere_8d_reaches_optimum():
    # The cloud keeps scattering the leaders until the last iterations (entropy ~ 1 - (T/L)^2),
    # so ISSA is less precise than SSA: require 0.5 % of the box width (200).
    res = minimize(sphere, BENCHMARKS["sphere"].bounds(8), iterations=500, seed=3)
    assert np.max(np.abs(res.x)) < 1.0
    assert res.fun < 0.5


def test_abc_sphere_8d_reaches_optimum():
    res = minimize(sphere, BENCHMARKS["sphere"].bounds(8), iterations=150, seed=3,
                   algorithm="abc", limit=100)
    assert res.fun < 1e-2


@pytest.mark.parametrize("variant", ["ssa", "issa", "abc"])
def test_rosenbrock_2d_reaches_optimum(variant):
    opts = dict(VARIANTS[variant])
    tolerance = 0.05
    if variant == "abc":
        # One coordinate per move: ABC crawls along the curved valley (about 1e-2 after
        # 2e4 evaluations, as in the literature), so it gets more time and more tolerance.
        opts.update(limit=20, iterations=500)
        tolerance = 0.2
    res = minimize(rosenbrock, BENCHMARKS["rosenbrock"].bounds(2), seed=5,
                   **{"iterations": 300, **opts})
    assert res.fun < tolerance
    assert np.allclose(res.x, [1.0, 1.0], atol=0.5)


@pytest.mark.parametrize("variant", ["issa", "abc"])
def test_ackley_8d_reaches_optimum(variant):
    opts = dict(VARIANTS[variant])
    if variant == "abc":
        opts["limit"] = 100
    res = minimize(ackley, BENCHMARKS["ackley"].bounds(8), iterations=300, seed=7, **opts)
    assert res.fun < 0.5  # the nearest local minima of Ackley are above 2.5


def test_shifted_sphere_is_found_away_from_origin():
    shift = np.linspace(-40.0, 60.0, 8)
    fn = shifted(BENCHMARKS["sphere"], shift)
    res = minimize(fn.function, fn.bounds(8), iterations=300, seed=2, algorithm="ssa")
    assert np.allclose(res.x, shift, atol=1e-2)


# --------------------------------------------------------------------------- bounds

@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_evaluated_point_is_inside_the_bounds(variant):
    # Asymmetric bounds, all positive, optimum outside the box: pushes against the walls.
    bounds = [(1.0, 3.0), (0.5, 10.0), (2.0, 2.5)]
    lower, upper = np.array(bounds).T
    seen = []

    def objective(x):
        seen.append(np.array(x))
        return float(np.sum((x + 1.0) ** 2))

    res = minimize(objective, bounds, population=10, iterations=30, seed=1, **VARIANTS[variant])
    X = np.array(seen)
    assert X.shape == (res.n_evaluations, 3)
    assert np.all(X >= lower) and np.all(X <= upper)
    assert np.allclose(res.x, lower, atol=0.05)  # the best corner is the lower one


# --------------------------------------------------------------------------- determinism

@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_same_seed_same_result_different_seed_different(variant):
    a = minimize(sphere, BOX8, population=10, iterations=20, seed=11, **VARIANTS[variant])
    b = minimize(sphere, BOX8, population=10, iterations=20, seed=11, **VARIANTS[variant])
    c = minimize(sphere, BOX8, population=10, iterations=20, seed=12, **VARIANTS[variant])
    assert same_result(a, b)
    assert not np.array_equal(a.x, c.x)
    assert a.fun != c.fun


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_parallel_evaluator_gives_identical_result(variant):
    a = minimize(sphere, BOX8, population=10, iterations=15, seed=4, **VARIANTS[variant])
    b = minimize(sphere, BOX8, population=10, iterations=15, seed=4,
                 evaluator=thread_evaluator, **VARIANTS[variant])
    assert same_result(a, b)


def test_issa_without_improvements_is_ssa_exactly():
    a = minimize(rosenbrock, BOX8, iterations=25, seed=9, algorithm="ssa")
    b = minimize(rosenbrock, BOX8, iterations=25, seed=9, algorithm="issa",
                 cloud=False, weight=False)
    assert same_result(a, b)


def test_each_improvement_changes_the_search():
    results = [minimize(sphere, BOX8, iterations=10, seed=9, **VARIANTS[v])
               for v in ("ssa", "issa-cloud", "issa-weight", "issa", "issa-printed")]
    funs = [r.fun for r in results]
    assert len(set(funs)) == len(funs)


# --------------------------------------------------------------------------- batches, budget

def test_salp_batches_and_evaluation_count():
    ev = CountingEvaluator()
    res = minimize(sphere, BOX8, population=12, iterations=7, seed=0, evaluator=ev,
                   algorithm="issa")
    assert ev.shapes == [(12, 8)] * 8  # the initial population plus one batch per iteration
    assert res.n_evaluations == 12 * 8
    assert res.n_iterations == 7
    assert [r.iteration for r in res.history] == list(range(8))
    assert [r.n_evaluations for r in res.history] == [12 * (k + 1) for k in range(8)]


def test_abc_batches_and_evaluation_count():
    ev = CountingEvaluator()
    res = minimize(sphere, BOX8, population=6, iterations=10, seed=0, evaluator=ev,
                   algorithm="abc", limit=3)
    scouts = ev.shapes.count((1, 8))
    assert ev.shapes[0] == (6, 8)
    assert ev.shapes.count((6, 8)) == 1 + 2 * 10  # initial, employed and onlooker phases
    assert scouts >= 1
    assert len(ev.shapes) == 1 + 2 * 10 + scouts
    assert res.n_evaluations == 6 + 12 * 10 + scouts


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_max_evaluations_is_a_hard_cap(variant):
    calls = []

    def objective(x):
        calls.append(1)
        return sphere(x)

    res = minimize(objective, BOX8, population=10, iterations=1000, max_evaluations=137,
                   seed=2, **VARIANTS[variant])
    assert len(calls) == res.n_evaluations == 137
    assert res.stop_reason == "max_evaluations"
    assert res.history[-1].n_evaluations == 137
    assert res.fun == min(r.best for r in res.history)


def test_iterations_none_derives_schedule_from_budget():
    res = minimize(sphere, BOX8, population=10, iterations=None, max_evaluations=205,
                   seed=2, algorithm="ssa")
    assert res.options["iterations"] == 20  # ceil((205 - 10) / 10)
    assert res.n_evaluations == 205  # 10 initial + 19 full batches + half of the 20th
    res = minimize(sphere, BOX8, population=10, iterations=None, max_evaluations=205,
                   seed=2, algorithm="abc")
    assert res.n_evaluations == 205 and res.options["iterations"] is None


# --------------------------------------------------------------------------- non-finite

@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_non_finite_values_are_worst(variant):
    def objective(x):
        if x[0] > 0.0:
            return math.nan
        if x[1] > 3.0:
            return math.inf
        if x[1] < -3.0:
            return -math.inf  # non-finite, so the worst value too, not the best
        return sphere(x - np.array([-1.0, 0.0]))

    res = minimize(objective, [(-5.0, 5.0)] * 2, population=10, iterations=40, seed=3,
                   **VARIANTS[variant])
    assert math.isfinite(res.fun) and res.x[0] <= 0.0 and -3.0 <= res.x[1] <= 3.0
    assert res.n_nonfinite > 0
    # The mean is over finite members (inf when there is none), never NaN.
    assert not any(math.isnan(r.mean) for r in res.history)
    assert math.isfinite(res.history[0].mean)


def test_all_non_finite_does_not_crash():
    states = []
    res = minimize(lambda x: math.nan, BOX8, population=5, iterations=5, seed=0,
                   algorithm="abc", callback=states.append)
    assert res.fun == math.inf and res.n_nonfinite == res.n_evaluations
    assert res.x.shape == (8,)
    json.dumps(states[-1], allow_nan=False)  # +inf is stored as None: strict JSON


def test_evaluator_with_wrong_shape_is_rejected():
    with pytest.raises(OptimizerError, match="shape"):
        minimize(sphere, BOX8, evaluator=lambda f, X: np.zeros((X.shape[0], 1)))


# --------------------------------------------------------------------------- resume

@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("budget", [None, 333])
def test_interrupted_and_resumed_run_equals_uninterrupted(variant, budget):
    kwargs = dict(population=10, iterations=30, max_evaluations=budget, seed=21,
                  **VARIANTS[variant])
    full = minimize(rosenbrock, BOX8, **kwargs)

    saved = []

    class Interrupt(Exception):
        pass

    def save_then_die(state):
        saved.append(json.dumps(state, allow_nan=False))  # what a tuner writes to disk
        if state["iteration"] == 7:
            raise Interrupt

    with pytest.raises(Interrupt):
        minimize(rosenbrock, BOX8, callback=save_then_die, **kwargs)
    state = json.loads(saved[-1])
    assert state["iteration"] == 7
    # The seed passed on resume is irrelevant: randomness comes from the saved state.
    kwargs["seed"] = 999
    resumed = minimize(rosenbrock, BOX8, state=state, **kwargs)
    assert same_result(full, resumed)


@pytest.mark.parametrize("variant", ["issa", "abc"])
def test_kill_during_a_batch_then_resume(variant):
    # Ctrl-C usually lands inside an objective evaluation, in the middle of a batch: the
    # last saved state is the end of the previous iteration, and resuming redoes the batch.
    kwargs = dict(population=8, iterations=12, seed=5, **VARIANTS[variant])
    full = minimize(ackley, BOX8, **kwargs)
    saved = []
    calls = []

    def fragile(x):
        calls.append(1)
        if len(calls) == 61:
            raise KeyboardInterrupt
        return ackley(x)

    with pytest.raises(KeyboardInterrupt):
        minimize(fragile, BOX8, callback=lambda s: saved.append(json.dumps(s)), **kwargs)
    state = json.loads(saved[-1])
    assert 0 < state["n_evaluations"] < 61
    resumed = minimize(ackley, BOX8, state=state, **kwargs)
    assert same_result(full, resumed)


def test_resume_from_initial_population_and_final_state():
    states = []
    full = minimize(sphere, BOX8, iterations=5, seed=1, algorithm="abc", callback=states.append)
    assert [s["iteration"] for s in states] == list(range(6))
    assert states[-1]["history"][-1] == {"iteration": 5, "n_evaluations": full.n_evaluations,
                                         "best": full.fun, "mean": full.history[-1].mean,
                                         "n_stopped": 0, "best_x": list(full.x)}
    again = minimize(sphere, BOX8, iterations=5, algorithm="abc", state=states[0])
    assert same_result(full, again)
    done = minimize(sphere, BOX8, iterations=5, algorithm="abc", state=states[-1])
    assert same_result(full, done)


def test_state_round_trips_through_npz(tmp_path):
    states = []
    full = minimize(sphere, BOX8, iterations=8, seed=1, callback=states.append)
    path = tmp_path / "state.npz"
    np.savez(path, state=json.dumps(states[3]))
    state = json.loads(str(np.load(path)["state"]))
    assert same_result(full, minimize(sphere, BOX8, iterations=8, state=state))


def test_resume_with_other_settings_is_refused():
    states = []
    minimize(sphere, BOX8, iterations=5, seed=1, callback=states.append)
    with pytest.raises(OptimizerError, match="options"):
        minimize(sphere, BOX8, iterations=5, state=states[2], w_max=0.9)
    with pytest.raises(OptimizerError, match="algorithm"):
        minimize(sphere, BOX8, iterations=5, state=states[2], algorithm="ssa")
    with pytest.raises(OptimizerError, match="bounds"):
        minimize(sphere, [(-5.0, 6.0)] * 8, iterations=5, state=states[2])


def test_callback_gets_independent_copies():
    states = []

    def vandal(state):
        states.append(json.loads(json.dumps(state)))
        state["positions"][0][0] = 1e9
        state["rng"]["state"]["state"] = 0

    a = minimize(sphere, BOX8, iterations=6, seed=3, callback=vandal)
    b = minimize(sphere, BOX8, iterations=6, seed=3)
    assert same_result(a, b)


# --------------------------------------------------------------------------- ABC specifics

def test_abc_scout_abandons_exhausted_source():
    # On a constant objective no candidate is ever better, so every visit counts a trial.
    limit, n = 4, 5
    states = []
    res = minimize(lambda x: 1.0, BOX8, population=n, iterations=12, seed=8, algorithm="abc",
                   limit=limit, callback=states.append)
    n_scouts = 0
    for before, after in zip(states, states[1:]):
        moved = [i for i in range(n)
                 if before["positions"][i] != after["positions"][i]]
        assert len(moved) <= 1  # at most one scout per cycle; no candidate accepted
        trials_before = np.array(before["extra"]["trials"])
        trials_after = np.array(after["extra"]["trials"])
        added = after["n_evaluations"] - before["n_evaluations"]
        assert added == 2 * n + len(moved)
        if moved:
            (i,) = moved
            n_scouts += 1
            assert trials_after[i] == 0
            # it was the most exhausted source: everyone else kept counting up
            others = np.delete(np.arange(n), i)
            assert np.all(trials_after[others] >= trials_before[others] + 1)
            assert np.all(trials_after[others] >= 1)
        else:
            assert trials_after.max() < limit
    assert n_scouts >= 9  # after warm-up the limit is exceeded every cycle
    assert res.n_evaluations == n + 2 * n * 12 + n_scouts


def test_abc_without_scouts_when_limit_is_never_reached():
    states = []
    minimize(lambda x: 1.0, BOX8, population=5, iterations=6, seed=8, algorithm="abc",
             limit=1000, callback=states.append)
    assert states[-1]["positions"] == states[0]["positions"]
    assert sum(states[-1]["extra"]["trials"]) == 6 * 2 * 5


def test_abc_candidates_mix_with_another_source():
    # Constant objective and no scouts: the sources never move, so a candidate equal to a
    # source would mean a bee had been paired with its own source (no move at all).
    seen = []

    def objective(x):
        seen.append(tuple(x))
        return 1.0

    minimize(objective, BOX8, population=3, iterations=30, seed=5, algorithm="abc",
             limit=1000)
    sources = set(seen[:3])
    assert not sources & set(seen[3:])


def test_abc_onlookers_prefer_good_sources():
    # Initial source 0 scores 0, the other initial sources 99 and every candidate 1e6, so
    # nothing moves and the roulette gives source 0 the probability 1 / (1 + 9 * 0.01).
    probe = []
    minimize(sphere, BOX8, population=10, iterations=1, seed=0, algorithm="abc",
             callback=probe.append)
    initial = [tuple(p) for p in probe[0]["positions"]]

    def objective(x):
        key = tuple(x)
        if key == initial[0]:
            return 0.0
        return 99.0 if key in initial else 1e6

    states = []
    minimize(objective, BOX8, population=10, iterations=1, seed=0, algorithm="abc",
             limit=1000, callback=states.append)
    trials = np.array(states[-1]["extra"]["trials"])
    assert trials.sum() == 20  # 10 employed + 10 onlooker visits, all failures
    assert trials[0] >= 1 + 7  # its employed visit plus most of the onlookers
    assert np.all(trials[1:] <= 3)


# --------------------------------------------------------------------------- schedules

def test_c1_schedule():
    L = 40
    c1 = np.array([ssa_c1(l, L) for l in range(1, L + 1)])
    assert np.all(np.diff(c1) < 0)
    assert ssa_c1(0, L) == 2.0
    assert ssa_c1(L, L) == pytest.approx(2.0 * math.exp(-16.0), rel=1e-12)
    assert ssa_c1(L // 4, L) == pytest.approx(2.0 * math.exp(-1.0), rel=1e-12)


def test_leader_steps_follow_c1():
    # One leader and a flat objective: the food source stays the first initial point, and
    # with bounds [-1, 1] the leader lands at F + c1 (2 c2 - 1), clamped, so its distance
    # from F is at most c1 and (over 200 dimensions) close to c1 when nothing is clamped.
    bounds = [(-1.0, 1.0)] * 200
    states = []
    minimize(lambda x: 0.0, bounds, population=2, iterations=10, seed=0, algorithm="ssa",
             leaders=1, callback=states.append)
    food = np.array(states[0]["best_x"])
    for s in states[1:]:
        assert s["best_x"] == states[0]["best_x"]
        c1 = ssa_c1(s["iteration"], 10)
        distance = np.abs(np.array(s["positions"][0]) - food)
        assert np.all(distance <= c1 * (1 + 1e-12))
        if c1 < 0.5:
            assert np.max(distance) > 0.9 * c1


def test_cloud_entropy_and_weight_schedules():
    width = np.array([2.0, 10.0])
    assert np.allclose(cloud_entropy(0, 50, width, 1 / 6), width / 6)
    assert np.allclose(cloud_entropy(25, 50, width, 1 / 6), width / 6 * 0.75)
    assert np.allclose(cloud_entropy(50, 50, width, 1 / 6), 0.0)
    rand = np.random.default_rng(0).random(1000)
    for T in (0, 10, 30, 50):
        w = adaptive_weight(T, 50, 0.2, 0.8, rand)
        assert np.all(w >= 0.2) and np.all(w <= 0.8)
        assert w.max() == pytest.approx(0.2 + 0.6 * (1 - T / 50) * rand.max())
    assert np.allclose(adaptive_weight(50, 50, 0.2, 0.8, rand), 0.2)


def test_normal_cloud_statistics():
    rng = np.random.default_rng(1)
    drops = normal_cloud(rng, np.full(200_000, 0.5), 0.1, 0.03)
    assert np.mean(drops) == pytest.approx(0.5, abs=1e-3)
    # Var(x) = E[En'^2] = En^2 + He^2
    assert np.var(drops) == pytest.approx(0.1 ** 2 + 0.03 ** 2, rel=0.02)
    # A normal cloud has heavier tails than N(Ex, En^2): kurtosis above 3
    z = (drops - drops.mean()) / drops.std()
    assert np.mean(z ** 4) > 3.1
    assert np.array_equal(normal_cloud(rng, 0.5, 0.1, 0.0).shape, ())


# --------------------------------------------------------------------------- input checks

@pytest.mark.parametrize("kwargs, match", [
    (dict(bounds=[(1.0, 0.0)]), "low < high"),
    (dict(bounds=[(0.0, math.inf)]), "finite"),
    (dict(bounds=[1.0, 2.0]), "pairs"),
    (dict(algorithm="pso"), "unknown algorithm"),
    (dict(population=1), "population"),
    (dict(max_evaluations=5), "max_evaluations"),
    (dict(iterations=None), "max_evaluations"),
    (dict(algorithm="ssa", cloud=False), "unknown option"),
    (dict(algorithm="abc", limit=0), "limit"),
    (dict(w_min=0.9, w_max=0.1), "w_min"),
    (dict(follower="other"), "follower"),
    (dict(leaders=0), "leaders"),
])
def test_invalid_input_is_rejected(kwargs, match):
    args = dict(objective=sphere, bounds=BOX8)
    args.update(kwargs)
    with pytest.raises(OptimizerError, match=match) as info:
        minimize(**args)
    assert isinstance(info.value, CamCosimError) and isinstance(info.value, ValueError)


def test_result_is_frozen_and_complete():
    res = minimize(sphere, BOX8, iterations=3, seed=0, algorithm="issa", cloud=False)
    assert res.algorithm == "issa" and res.options["cloud"] is False
    assert res.options["leaders"] == 10 and res.options["population"] == 20
    with pytest.raises(Exception):
        res.fun = 0.0
    with pytest.raises(ValueError):
        res.x[0] = 0.0
    assert set(ALGORITHMS) == {"ssa", "issa", "abc", "issa_literal"}
    assert res.history[-1].best == res.fun
    assert all(a.best >= b.best for a, b in zip(res.history, res.history[1:]))


# --------------------------------------------------------------------------- test functions

def test_benchmark_functions_minimum_and_known_values():

    for fn in BENCHMARKS.values():
        assert fn.function(fn.minimizer(8)) == 0.0
        assert fn.function(fn.minimizer(8) + 0.1) > 0.0
    x = np.full(4, 0.5)
    assert sphere(x) == pytest.approx(1.0)
    assert rosenbrock(x) == pytest.approx(3 * (100 * 0.25 ** 2 + 0.25))
    assert rastrigin(x) == pytest.approx(40 + 4 * (0.25 + 10))  # cos(pi) = -1
    assert ackley(np.full(3, 1.0)) == pytest.approx(-20 * math.exp(-0.2) - math.e + 20 + math.e)
    Q = random_rotation(8, 3)
    assert np.allclose(Q @ Q.T, np.eye(8))
    for fn in BENCHMARKS.values():
        for g in (rotated(fn, Q), shifted(fn, np.full(8, 0.25))):
            assert g.function(g.minimizer(8)) == pytest.approx(0.0, abs=1e-12)
            assert g.function(g.minimizer(8) + 0.1) > 1e-6
    with pytest.raises(ValueError, match="leaves the box"):
        shifted(BENCHMARKS["rastrigin"], np.full(2, 6.0))


# --------------------------------------------------------------------------- cutoffs


class StoppingEvaluator:
    """Stands in for an evaluator that stops losing candidates: a candidate above its cutoff
    comes back as some lower bound between the cutoff and its value, flagged stopped. Every
    batch's cutoffs are kept, to check what the optimizer passes."""

    def __init__(self, fraction=0.3):
        self.fraction = fraction
        self.batches = []

    def __call__(self, objective, X, cutoffs):
        self.batches.append((X.copy(), cutoffs.copy()))
        values = np.array([objective(x) for x in X])
        stopped = values > cutoffs
        bounds = values.copy()
        bounds[stopped] = cutoffs[stopped] + self.fraction * (values - cutoffs)[stopped]
        return bounds, stopped


def _key(result):
    return (tuple(result.x), result.fun, [(h.iteration, h.n_evaluations, h.best, h.best_x)
                                          for h in result.history], result.n_evaluations)


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("function", [sphere, rosenbrock, ackley])
def test_stopping_losing_candidates_changes_nothing_the_optimizer_decides(variant, function):
    kwargs = dict(population=12, iterations=15, seed=4, **VARIANTS[variant])
    plain = minimize(function, BOX8, **kwargs)
    for fraction in (0.0, 0.5, 1.0):
        ev = StoppingEvaluator(fraction)
        cut = minimize(function, BOX8, evaluator=ev, cutoffs=True, **kwargs)
        assert _key(cut) == _key(plain), (variant, fraction)
        assert cut.n_stopped > 0   # the comparison is not vacuous
    assert plain.n_stopped == 0


def test_the_cutoffs_are_the_values_that_must_be_beaten():
    ev = StoppingEvaluator()
    res = minimize(sphere, BOX8, population=6, iterations=4, seed=2, algorithm="ssa",
                   evaluator=ev, cutoffs=True)
    (_, first), *rest = ev.batches
    assert np.all(np.isinf(first))                 # the initial population is kept whole
    for (_, cutoffs), record in zip(rest, res.history[:-1]):
        assert np.all(cutoffs == record.best)      # SSA/ISSA: the best before the batch
    ev = StoppingEvaluator()
    minimize(sphere, BOX8, population=6, iterations=3, seed=2, algorithm="abc",
             evaluator=ev, cutoffs=True)
    assert np.all(np.isinf(ev.batches[0][1]))
    employed = ev.batches[1][1]
    assert np.all(np.isfinite(employed)) and len(set(employed)) > 1   # each its source's


def test_the_mean_is_over_exact_values_only():
    ev = StoppingEvaluator(fraction=0.0)
    res = minimize(sphere, BOX8, population=10, iterations=5, seed=1, algorithm="ssa",
                   evaluator=ev, cutoffs=True)
    plain = minimize(sphere, BOX8, population=10, iterations=5, seed=1, algorithm="ssa")
    assert res.history[0].mean == plain.history[0].mean   # nothing stopped yet
    assert [h.n_stopped for h in res.history][-1] == res.n_stopped > 0
    # later means leave the stopped (bounded) salps out: they differ from the plain means
    assert any(a.mean != b.mean for a, b in zip(res.history[1:], plain.history[1:]))


def test_an_evaluator_that_stops_below_the_cutoff_is_refused():
    def liar(objective, X, cutoffs):
        values = np.array([objective(x) for x in X])
        return values * 0.0 - 1.0, np.ones(len(X), dtype=bool)

    with pytest.raises(OptimizerError, match="lower bound"):
        minimize(sphere, BOX8, population=4, iterations=2, seed=0, evaluator=liar,
                 cutoffs=True)
    with pytest.raises(OptimizerError, match="needs an evaluator"):
        minimize(sphere, BOX8, population=4, iterations=2, cutoffs=True)


def test_the_literal_issa_uses_every_printed_form():
    res = minimize(sphere, BOX8, population=10, iterations=5, seed=3, algorithm="issa_literal")
    assert res.algorithm == "issa_literal"
    opts = dict(res.options)
    assert (opts["leaders"], opts["cloud_entropy"], opts["follower"], opts["weight_rule"]) == \
           (1, 1.0, "printed", "printed")
    same = minimize(sphere, BOX8, population=10, iterations=5, seed=3, algorithm="issa",
                    leaders=1, cloud_entropy=1.0, follower="printed", weight_rule="printed")
    assert np.array_equal(res.x, same.x) and res.fun == same.fun
    ours = minimize(sphere, BOX8, population=10, iterations=5, seed=3, algorithm="issa")
    assert not np.array_equal(res.x, ours.x)
    with pytest.raises(OptimizerError, match="weight_rule"):
        minimize(sphere, BOX8, population=4, iterations=1, algorithm="issa",
                 weight_rule="whatever")


def test_the_cloud_generator_gives_its_drops_and_their_degrees():
    rng = np.random.default_rng(4)
    x, mu = normal_cloud(rng, np.full(20000, 0.5), 0.1, 0.03, membership=True)
    again = normal_cloud(np.random.default_rng(4), np.full(20000, 0.5), 0.1, 0.03)
    np.testing.assert_array_equal(x, again)                 # the same drops either way
    assert np.all((mu > 0) & (mu <= 1))
    assert abs(x.mean() - 0.5) < 0.005
    assert abs(x.std() - np.sqrt(0.1 ** 2 + 0.03 ** 2)) < 0.005
    # the degree is highest at Ex, low in the tails
    assert np.median(mu[np.abs(x - 0.5) < 0.01]) > 0.95
    assert np.median(mu[np.abs(x - 0.5) > 0.25]) < 0.1


def test_fig2_has_one_panel_per_entropy_pair():
    fig = cloud_model_figure(drops=50)
    assert len(fig.axes) == 4
    assert [a.get_title() for a in fig.axes][0] == "Ex = 0.5, En = 0.1, He = 0.03"
