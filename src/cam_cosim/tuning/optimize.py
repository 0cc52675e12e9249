"""Population-based minimizers: SSA, ISSA (salp swarm + cloud model) and ABC.

This module knows nothing about FMI or controllers: it minimizes a function
``objective(x) -> float`` of a real vector ``x`` over a box. Units are whatever the caller's
parameters carry; every quantity here is expressed in the units of ``x`` or is
dimensionless. Everything is reached through one function, :func:`minimize`.

Algorithms (``algorithm=``):

``"ssa"``
    Salp swarm algorithm of Mirjalili et al. (2017).
``"issa"``
    The improved SSA of section 4.2 of the paper: a normal cloud model perturbs the food
    source in the leader update and an adaptive weight drives the follower update. Both
    improvements can be switched off independently (``cloud=``, ``weight=``) for ablations;
    with both off it is exactly ``"ssa"``.
``"abc"``
    Artificial bee colony of Karaboga and Basturk (2007), with batched phases.
``"issa_literal"``
    ISSA with the paper's printed forms where they differ from our reading: one leader
    (eq. 48), the entropy of eq. (54) without the 1/6 scale (``cloud_entropy = 1``), the
    follower rule of eq. (55) and the weight of eq. (56) as printed (which can be
    negative). The paper's claims are about its algorithm, so both are run.

How the printed equations (47)-(56) were interpreted is documented in ``docs/optimizers.md``.

Conventions
-----------
* Evaluations are done in batches: ``evaluator(objective, X) -> f`` with ``X`` of shape
  ``(n, D)``. All random numbers are drawn from one :class:`numpy.random.Generator` owned
  by the optimizer, never inside the evaluator, so a serial and a parallel evaluator give
  bit-identical results.
* A non-finite objective value (NaN, +-inf) counts as ``+inf``: the worst possible value.
* The best point ever evaluated is kept (the SSA "food source"); it is what is returned.
* Cutoffs (``minimize(..., cutoffs=True)``): with each batch the optimizer tells the
  evaluator, per candidate, the value it must beat to change anything the optimizer
  decides -- ``evaluator(objective, X, cutoffs)``. SSA and ISSA use a candidate's value only
  to update the food source, so the cutoff is the best value before the batch; ABC's greedy
  selection compares a candidate only with its own source, so the cutoff is that source's
  value; the initial population and scouts, whose values are kept whatever they are, get
  ``+inf``. An evaluator may then stop a losing candidate early and return a lower bound
  (at least the cutoff) instead of its value, flagging it (it returns ``(values,
  stopped)``): the run is the same, bit for bit, as without cutoffs. Only the mean of an
  iteration could differ; it is computed over the evaluated values that are exact.
* ``n_evaluations`` counts every point passed to the evaluator, the initial population
  included. ``max_evaluations`` is a hard cap: the last iteration is cut short if needed.
* After the initial population and after every iteration the complete optimizer state is
  handed to ``callback(state)`` as plain JSON data; ``minimize(..., state=state)`` continues
  from it and ends with exactly the result of an uninterrupted run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import CamCosimError

__all__ = [
    "ALGORITHMS",
    "OptimizerError",
    "IterationRecord",
    "OptimizeResult",
    "minimize",
    "serial_evaluator",
    "ssa_c1",
    "cloud_entropy",
    "adaptive_weight",
    "normal_cloud",
    "STATE_FORMAT",
]

ALGORITHMS = ("ssa", "issa", "abc", "issa_literal")
"""Names accepted by :func:`minimize` (case-insensitive)."""

STATE_FORMAT = "cam_cosim.tuning.optimize/2"
"""Value of ``state["format"]``; bumped whenever the state layout changes."""

Objective = Callable[[np.ndarray], float]
Evaluator = Callable[..., Any]


class OptimizerError(CamCosimError, ValueError):
    """Invalid optimizer input: bounds, options, budget, evaluator output or resume state."""


@dataclass(frozen=True)
class IterationRecord:
    """Progress after one iteration (``iteration == 0`` is the initial population).

    Attributes
    ----------
    iteration : int
        Iteration number; 0 for the evaluated initial population.
    n_evaluations : int
        Objective evaluations done so far, initial population included.
    best : float
        Best objective value ever found (``inf`` if every value so far was non-finite).
    mean : float
        Mean objective value of the current population over its finite members whose value
        is exact -- not a lower bound from a stopped evaluation (``inf`` if none). For ABC
        the population is the set of food sources (always exact).
    n_stopped : int
        Evaluations so far that the evaluator stopped at their cutoff.
    best_x : tuple of float
        The best point so far (the SSA food source), in the optimizer's coordinates.
    """

    iteration: int
    n_evaluations: int
    best: float
    mean: float
    n_stopped: int = 0
    best_x: tuple[float, ...] = ()


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """Outcome of :func:`minimize`.

    Attributes
    ----------
    x : ndarray, shape (D,)
        Best point ever evaluated (read-only). If every evaluation was non-finite, the first
        point of the initial population.
    fun : float
        ``objective(x)``; ``inf`` if no evaluation was finite.
    history : tuple of IterationRecord
        One record for the initial population and one per iteration done.
    n_evaluations : int
        Objective evaluations, initial population included.
    n_iterations : int
        Iterations done after the initial population (the last one may be partial when
        ``max_evaluations`` ran out).
    n_nonfinite : int
        How many evaluations returned a non-finite value (counted as ``+inf``).
    n_stopped : int
        How many evaluations were stopped at their cutoff (values are lower bounds).
    stop_reason : str
        ``"iterations"`` or ``"max_evaluations"``.
    algorithm : str
        ``"ssa"``, ``"issa"`` or ``"abc"``.
    options : Mapping
        Every setting that determined the run: ``population``, ``iterations``,
        ``max_evaluations`` and the algorithm options with their defaults filled in.
    """

    x: np.ndarray
    fun: float
    history: tuple[IterationRecord, ...]
    n_evaluations: int
    n_iterations: int
    n_nonfinite: int
    stop_reason: str
    algorithm: str
    options: Mapping[str, Any]
    n_stopped: int = 0


def serial_evaluator(objective: Objective, X: np.ndarray) -> np.ndarray:
    """Evaluate ``objective`` on every row of ``X``, one after the other.

    This is the default evaluator. A parallel evaluator must have the same contract: take
    the objective and the whole batch, return one value per row in row order, and draw no
    random numbers that influence the optimizer.

    Parameters
    ----------
    objective : callable
        ``objective(x) -> float`` for ``x`` of shape (D,).
    X : ndarray, shape (n, D)
        The points to evaluate.

    Returns
    -------
    ndarray, shape (n,)
        ``objective(X[i])`` for every row, as floats (non-finite values are passed through;
        the optimizer maps them to ``+inf``).
    """
    return np.array([float(objective(row)) for row in X], dtype=float)


def ssa_c1(iteration: int, iterations: int) -> float:
    """Coefficient ``c1 = 2 exp(-(4 l / L)^2)`` of the SSA leader update.

    This is eq. (49) of the paper, which calls it ``c3``; Mirjalili (2017) calls it ``c1``.

    Parameters
    ----------
    iteration : int
        Current iteration ``l``, ``1 <= l <= L``.
    iterations : int
        Number of iterations ``L``.

    Returns
    -------
    float
        ``c1`` in ``(0, 2)``: about 2 at the start, ``2 exp(-16) = 2.3e-7`` at ``l = L``.
    """
    return 2.0 * math.exp(-(4.0 * iteration / iterations) ** 2)


def cloud_entropy(iteration: int, iterations: int, width: np.ndarray,
                  scale: float) -> np.ndarray:
    """Entropy ``En`` of the ISSA cloud model: eq. (54) read as a search width.

    ``En_j = scale * (ub_j - lb_j) * (1 - (l / L)^2)``. Eq. (54) as printed,
    ``ub_j - (ub_j - lb_j)(l/L)^2``, is a coordinate that sweeps from ``ub_j`` to ``lb_j``;
    subtracting ``lb_j`` gives the same nonlinear decrease as a width, which ``scale``
    turns into a standard deviation (``scale = 1/6``: the ``Ex +- 3 En`` band of the
    cloud spans the box width at the start).

    Parameters
    ----------
    iteration : int
        Current iteration ``l``, ``0 <= l <= L``.
    iterations : int
        Number of iterations ``L``.
    width : ndarray, shape (D,)
        ``ub - lb`` per dimension.
    scale : float
        Entropy at ``l = 0`` as a fraction of the width.

    Returns
    -------
    ndarray, shape (D,)
        ``En`` per dimension, in the units of ``x``; 0 at ``l = L``.
    """
    tau = iteration / iterations
    return scale * np.asarray(width, dtype=float) * (1.0 - tau * tau)


def adaptive_weight(iteration: int, iterations: int, w_min: float, w_max: float,
                    rand: np.ndarray) -> np.ndarray:
    """Adaptive follower weight ``w(T)`` of ISSA, eq. (56) made to stay in ``[w_min, w_max]``.

    ``w = w_min + (w_max - w_min) * rand * (1 - T / T_max)``. Like eq. (56) it has a
    random part proportional to ``rand`` and a part that decreases linearly with ``T/T_max``
    at the rate ``w_max - w_min``; unlike the printed form (which can go down to
    ``w_min - w_max < 0``) it never leaves ``[w_min, w_max]``: it is uniform in
    ``[w_min, w_max]`` at the start and reaches ``w_min`` at the end.

    Parameters
    ----------
    iteration : int
        Current iteration ``T``, ``0 <= T <= T_max``.
    iterations : int
        Number of iterations ``T_max``.
    w_min, w_max : float
        Limits of the weight, ``w_min <= w_max``.
    rand : ndarray
        Uniform random numbers in ``[0, 1)``, one per weight wanted.

    Returns
    -------
    ndarray
        Weights, same shape as ``rand``.
    """
    return w_min + (w_max - w_min) * np.asarray(rand, dtype=float) * (1.0 - iteration / iterations)


def normal_cloud(rng: np.random.Generator, ex: np.ndarray, en: np.ndarray,
                 he: np.ndarray, membership: bool = False):
    """Forward one-dimensional normal cloud generator ``C(Ex, En, He)``, one drop per element.

    For each element: ``En' ~ N(En, He^2)``, then the drop ``x ~ N(Ex, En'^2)``. (The
    membership degree ``exp(-(x - Ex)^2 / (2 En'^2))`` of eq. (53), printed with ``En``
    and ``He`` in the wrong places, is not needed to place the drop and is not computed.)

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness (two normal draws per drop: ``En'`` first, then ``x``).
    ex, en, he : ndarray
        Expectation, entropy and hyper-entropy, broadcast together; ``en, he >= 0``.
    membership : bool
        Also return each drop's certainty degree ``exp(-(x - Ex)^2 / (2 En'^2))`` (what
        the paper's Fig. 2 plots against the drop); the drops are the same either way.

    Returns
    -------
    ndarray, or (ndarray, ndarray)
        The cloud drops, in the units of ``ex`` (and their degrees, in (0, 1]).
    """
    ex, en, he = np.broadcast_arrays(np.asarray(ex, float), np.asarray(en, float),
                                     np.asarray(he, float))
    en_prime = en + he * rng.standard_normal(ex.shape)
    drops = ex + np.abs(en_prime) * rng.standard_normal(ex.shape)
    if not membership:
        return drops
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.exp(-(drops - ex) ** 2 / (2.0 * en_prime ** 2))
    return drops, np.where(en_prime == 0.0, 1.0, mu)


# --------------------------------------------------------------------------- options

_SALP_DEFAULTS: dict[str, Any] = {
    "leaders": None,          # None -> population // 2, as in Mirjalili's published code
    "cloud": True,
    "weight": True,
    "cloud_entropy": 1.0 / 6.0,
    "hyper_entropy": 0.1,
    "w_min": 0.2,
    "w_max": 0.8,
    "follower": "convex",
    "weight_rule": "bounded",
}
#: ISSA with every printed form of the paper (see the module docstring).
_LITERAL_ISSA = {"leaders": 1, "cloud_entropy": 1.0, "follower": "printed",
                 "weight_rule": "printed"}
_ISSA_ONLY = ("cloud", "weight", "cloud_entropy", "hyper_entropy", "w_min", "w_max", "follower",
              "weight_rule")
_ABC_DEFAULTS: dict[str, Any] = {"limit": 5}


def _resolve_options(algorithm: str, population: int, options: Mapping[str, Any]) -> dict:
    """Fill in defaults and validate; the result is plain JSON data."""
    if algorithm == "abc":
        defaults = dict(_ABC_DEFAULTS)
    elif algorithm == "issa":
        defaults = dict(_SALP_DEFAULTS)
    elif algorithm == "issa_literal":
        defaults = {**_SALP_DEFAULTS, **_LITERAL_ISSA}
    else:
        defaults = {"leaders": None}
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise OptimizerError(f"unknown option(s) for {algorithm!r}: {', '.join(unknown)}; "
                             f"valid: {', '.join(sorted(defaults))}")
    resolved = {**defaults, **options}

    if algorithm == "abc":
        limit = resolved["limit"]
        if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or limit < 1:
            raise OptimizerError(f"limit must be an integer >= 1, got {limit!r}")
        resolved["limit"] = int(limit)
        return resolved

    leaders = resolved["leaders"]
    if leaders is None:
        leaders = max(1, population // 2)
    if (isinstance(leaders, bool) or not isinstance(leaders, (int, np.integer))
            or not 1 <= leaders <= population):
        raise OptimizerError(f"leaders must be an integer in [1, population={population}], "
                             f"got {leaders!r}")
    resolved["leaders"] = int(leaders)
    if algorithm == "ssa":
        return resolved

    for name in ("cloud", "weight"):
        if not isinstance(resolved[name], (bool, np.bool_)):
            raise OptimizerError(f"{name} must be True or False, got {resolved[name]!r}")
        resolved[name] = bool(resolved[name])
    for name in ("cloud_entropy", "hyper_entropy", "w_min", "w_max"):
        value = resolved[name]
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                             np.integer)):
            raise OptimizerError(f"{name} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value) or value < 0.0:
            raise OptimizerError(f"{name} must be finite and >= 0, got {value!r}")
        resolved[name] = value
    if resolved["w_min"] > resolved["w_max"]:
        raise OptimizerError(f"w_min={resolved['w_min']} exceeds w_max={resolved['w_max']}")
    if resolved["weight_rule"] not in ("bounded", "printed"):
        raise OptimizerError(f"weight_rule must be 'bounded' or 'printed', "
                             f"got {resolved['weight_rule']!r}")
    if resolved["follower"] not in ("convex", "printed"):
        raise OptimizerError(f"follower must be 'convex' or 'printed', "
                             f"got {resolved['follower']!r}")
    return resolved


# --------------------------------------------------------------------------- JSON helpers

def _floats_out(values: np.ndarray) -> list:
    """Array -> nested lists with ``+inf`` as ``None`` (so the state is strict JSON)."""
    arr = np.asarray(values, dtype=float)
    out = np.where(np.isfinite(arr), arr, np.nan).tolist()

    def fix(v):
        if isinstance(v, list):
            return [fix(e) for e in v]
        return None if v != v else v  # NaN placeholder -> None
    return fix(out)


def _floats_in(values: Any) -> np.ndarray:
    """Inverse of :func:`_floats_out`: ``None`` (and anything non-finite) -> ``+inf``."""
    def fix(v):
        if isinstance(v, (list, tuple, np.ndarray)):
            return [fix(e) for e in v]
        return math.inf if v is None else float(v)
    arr = np.array(fix(values), dtype=float)
    arr[~np.isfinite(arr)] = math.inf
    return arr


def _float_out(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _float_in(value: Any) -> float:
    return math.inf if value is None else float(value)


def _jsonable_rng_state(state: Any) -> Any:
    """numpy bit-generator state -> plain Python (ints, strs, lists, dicts)."""
    if isinstance(state, dict):
        return {k: _jsonable_rng_state(v) for k, v in state.items()}
    if isinstance(state, np.ndarray):
        return {"__ndarray__": state.tolist(), "dtype": str(state.dtype)}
    if isinstance(state, np.integer):
        return int(state)
    return state


def _numpy_rng_state(state: Any) -> Any:
    if isinstance(state, dict):
        if "__ndarray__" in state:
            return np.array(state["__ndarray__"], dtype=state["dtype"])
        return {k: _numpy_rng_state(v) for k, v in state.items()}
    return state


# --------------------------------------------------------------------------- base class

class _Optimizer:
    """Shared machinery: budget, batch evaluation, best point, history, state."""

    name = ""

    def __init__(self, objective: Objective, lower: np.ndarray, upper: np.ndarray,
                 population: int, iterations: int | None, max_evaluations: int | None,
                 evaluator: Evaluator, options: dict, cutoffs: bool = False):
        self.objective = objective
        self.lower = lower
        self.upper = upper
        self.dimension = lower.size
        self.population = population
        self.iterations = iterations
        self.max_evaluations = max_evaluations
        self.evaluator = evaluator
        self.options = options
        self.rng: np.random.Generator | None = None
        self.positions = np.empty((0, self.dimension))
        self.fitness = np.empty(0)
        self.best_x = np.empty(self.dimension)
        self.best_f = math.inf
        self.iteration = 0
        self.n_evaluations = 0
        self.n_nonfinite = 0
        self.n_stopped = 0
        self.use_cutoffs = bool(cutoffs)
        # Per population member: its fitness is a lower bound (a stopped evaluation).
        self.bounded = np.zeros(0, dtype=bool)
        self.last_stopped = np.zeros(0, dtype=bool)
        self.history: list[IterationRecord] = []

    # ---- budget and evaluation

    def remaining(self) -> float:
        if self.max_evaluations is None:
            return math.inf
        return self.max_evaluations - self.n_evaluations

    def finished(self) -> str | None:
        if self.remaining() <= 0:
            return "max_evaluations"
        if self.iterations is not None and self.iteration >= self.iterations:
            return "iterations"
        return None

    def evaluate(self, X: np.ndarray, cutoffs: np.ndarray | float = math.inf) -> np.ndarray:
        """Evaluate as many leading rows of ``X`` as the budget allows; update the best.

        ``cutoffs`` (one per row, or one for all) are passed to the evaluator when the run
        uses cutoffs; which values came back as lower bounds is left in
        :attr:`last_stopped`.
        """
        n = int(min(X.shape[0], self.remaining()))
        self.last_stopped = np.zeros(max(n, 0), dtype=bool)
        if n <= 0:
            return np.empty(0)
        batch = np.array(X[:n], dtype=float)  # a copy: the evaluator cannot touch our state
        if self.use_cutoffs:
            cut = np.broadcast_to(np.asarray(cutoffs, dtype=float), (X.shape[0],))[:n].copy()
            raw = self.evaluator(self.objective, batch, cut)
            if isinstance(raw, tuple):
                raw, stopped = raw
                stopped = np.asarray(stopped, dtype=bool).reshape(-1)
                if stopped.size != n:
                    raise OptimizerError(f"evaluator returned {stopped.size} stopped flags "
                                         f"for {n} candidates")
                low = np.asarray(raw, dtype=float).reshape(-1)
                if low.size == n and np.any(stopped & ~(low >= cut)):
                    raise OptimizerError("evaluator stopped a candidate below its cutoff: "
                                         "a stopped value must be a lower bound >= cutoff")
                self.last_stopped = stopped.copy()
                self.n_stopped += int(stopped.sum())
        else:
            raw = self.evaluator(self.objective, batch)
        try:
            values = np.array(raw, dtype=float).reshape(-1) if raw is not None else None
        except (TypeError, ValueError) as exc:
            raise OptimizerError(f"evaluator returned values that are not numbers: {exc}") \
                from exc
        if values is None or np.ndim(raw) != 1 or values.size != n:
            shape = None if raw is None else np.shape(raw)
            raise OptimizerError(f"evaluator must return an array of shape ({n},), "
                                 f"got shape {shape}")
        bad = ~np.isfinite(values)
        self.n_nonfinite += int(bad.sum())
        values[bad] = math.inf
        self.n_evaluations += n
        k = int(np.argmin(values))
        # Strict '<' keeps the earliest of equal values, as a sequential loop would.
        if values[k] < self.best_f:
            self.best_f = float(values[k])
            self.best_x = X[k].copy()
        return values

    def clamp(self, X: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(X, self.lower), self.upper)

    def record(self) -> None:
        exact = np.isfinite(self.fitness) & ~self.bounded
        mean = float(np.mean(self.fitness[exact])) if exact.any() else math.inf
        self.history.append(IterationRecord(self.iteration, self.n_evaluations,
                                            self.best_f, mean, self.n_stopped,
                                            tuple(float(v) for v in self.best_x)))

    # ---- lifecycle

    def initialize(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.positions = rng.uniform(self.lower, self.upper,
                                     size=(self.population, self.dimension))
        self.best_x = self.positions[0].copy()
        self.fitness = self.evaluate(self.positions)   # no cutoff: every value is kept
        self.bounded = np.zeros(self.population, dtype=bool)
        self.init_extra()
        self.record()

    def init_extra(self) -> None:
        """Algorithm-specific state after the initial population is evaluated."""

    def step(self) -> None:
        raise NotImplementedError

    def run(self, callback: Callable[[dict], Any] | None) -> None:
        while self.finished() is None:
            self.iteration += 1
            self.step()
            self.record()
            if callback is not None:
                callback(self.state())

    # ---- state

    def settings(self) -> dict:
        """Everything that must agree between a saved state and the call resuming it."""
        return {
            "algorithm": self.name,
            "bounds": np.column_stack([self.lower, self.upper]).tolist(),
            "population": self.population,
            "iterations": self.iterations,
            "max_evaluations": self.max_evaluations,
            "options": dict(self.options),
        }

    def state(self) -> dict:
        return {
            "format": STATE_FORMAT,
            **self.settings(),
            "iteration": self.iteration,
            "n_evaluations": self.n_evaluations,
            "n_nonfinite": self.n_nonfinite,
            "n_stopped": self.n_stopped,
            "bounded": self.bounded.tolist(),
            "positions": self.positions.tolist(),
            "fitness": _floats_out(self.fitness),
            "best_x": self.best_x.tolist(),
            "best_f": _float_out(self.best_f),
            "history": [{"iteration": r.iteration, "n_evaluations": r.n_evaluations,
                         "best": _float_out(r.best), "mean": _float_out(r.mean),
                         "n_stopped": r.n_stopped, "best_x": list(r.best_x)}
                        for r in self.history],
            "extra": self.extra_state(),
            "rng": _jsonable_rng_state(self.rng.bit_generator.state),
        }

    def extra_state(self) -> dict:
        return {}

    def restore(self, state: Mapping[str, Any]) -> None:
        if not isinstance(state, Mapping) or state.get("format") != STATE_FORMAT:
            got = state.get("format") if isinstance(state, Mapping) else type(state).__name__
            raise OptimizerError(f"state format must be {STATE_FORMAT!r}, got {got!r}")
        expected = self.settings()
        for key, value in expected.items():
            saved = state.get(key)
            if key == "bounds":
                same = np.array_equal(np.asarray(saved, dtype=float), np.asarray(value))
            else:
                same = saved == value
            if not same:
                raise OptimizerError(f"cannot resume: {key} of the saved state ({saved!r}) "
                                     f"differs from this call ({value!r})")
        try:
            rng_state = _numpy_rng_state(state["rng"])
            bit_generator = getattr(np.random, rng_state["bit_generator"])()
            bit_generator.state = rng_state
            self.rng = np.random.Generator(bit_generator)
            self.iteration = int(state["iteration"])
            self.n_evaluations = int(state["n_evaluations"])
            self.n_nonfinite = int(state["n_nonfinite"])
            self.n_stopped = int(state["n_stopped"])
            self.bounded = np.array(state["bounded"], dtype=bool)
            self.positions = np.array(state["positions"], dtype=float)
            self.fitness = _floats_in(state["fitness"])
            self.best_x = np.array(state["best_x"], dtype=float)
            self.best_f = _float_in(state["best_f"])
            self.history = [IterationRecord(int(r["iteration"]), int(r["n_evaluations"]),
                                            _float_in(r["best"]), _float_in(r["mean"]),
                                            int(r["n_stopped"]),
                                            tuple(float(v) for v in r["best_x"]))
                            for r in state["history"]]
            self.restore_extra(state["extra"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise OptimizerError(f"state is incomplete or malformed: {exc!r}") from exc
        shape = (self.population, self.dimension)
        if (self.positions.shape != shape or self.fitness.shape != (self.population,)
                or self.bounded.shape != (self.population,)
                or self.best_x.shape != (self.dimension,)):
            raise OptimizerError(f"state arrays do not match population x dimension {shape}")

    def restore_extra(self, extra: Mapping[str, Any]) -> None:
        """Algorithm-specific part of :meth:`restore`."""

    def result(self) -> OptimizeResult:
        x = self.best_x.copy()
        x.setflags(write=False)
        return OptimizeResult(
            x=x, fun=self.best_f, history=tuple(self.history),
            n_evaluations=self.n_evaluations, n_iterations=self.iteration,
            n_nonfinite=self.n_nonfinite, n_stopped=self.n_stopped,
            stop_reason=self.finished() or "iterations",
            algorithm=self.name,
            options=MappingProxyType({"population": self.population,
                                      "iterations": self.iterations,
                                      "max_evaluations": self.max_evaluations,
                                      **self.options}))


# --------------------------------------------------------------------------- SSA / ISSA

class _SalpSwarm(_Optimizer):
    """SSA (``name == "ssa"``) and ISSA. ISSA with ``cloud=weight=False`` is SSA exactly."""

    def __init__(self, *args, name: str, **kwargs):
        super().__init__(*args, **kwargs)
        self.name = name
        opts = self.options
        improved = name in ("issa", "issa_literal")
        self.cloud = improved and opts["cloud"]
        self.weight = improved and opts["weight"]

    def step(self) -> None:
        T, L = self.iteration, self.iterations
        N, D = self.population, self.dimension
        n_leaders = self.options["leaders"]
        width = self.upper - self.lower
        rng = self.rng
        new = self.positions.copy()

        # Leaders, eq. (48): around the food source F (the best point ever found).
        c1 = ssa_c1(T, L)
        c2 = rng.random((n_leaders, D))
        c3 = rng.random((n_leaders, D))
        food = np.tile(self.best_x, (n_leaders, 1))
        if self.cloud:
            # Eq. (52): each leader sees a food source moved in one random dimension d by a
            # cloud drop centred on F_d whose entropy shrinks with T (eq. 54).
            d = rng.integers(0, D, size=n_leaders)
            en = cloud_entropy(T, L, width, self.options["cloud_entropy"])[d]
            he = self.options["hyper_entropy"] * en
            rows = np.arange(n_leaders)
            food[rows, d] = normal_cloud(rng, food[rows, d], en, he)
        step = c1 * (width * c2 + self.lower)
        new[:n_leaders] = self.clamp(np.where(c3 >= 0.5, food + step, food - step))

        # Followers, eq. (51) or (55): each one moves relative to its (already moved)
        # predecessor in the chain, so the update is sequential.
        n_followers = N - n_leaders
        if self.weight and self.options["weight_rule"] == "printed":
            # eq. (56) as printed: w_max rand - (T / T_max)(w_max - w_min), maybe negative
            w_min, w_max = self.options["w_min"], self.options["w_max"]
            w = w_max * rng.random(n_followers) - (T / L) * (w_max - w_min)
        elif self.weight:
            w = adaptive_weight(T, L, self.options["w_min"], self.options["w_max"],
                                rng.random(n_followers))
        else:
            w = np.full(n_followers, 0.5)
        printed = self.weight and self.options["follower"] == "printed"
        for k, i in enumerate(range(n_leaders, N)):
            if printed:
                moved = w[k] * (new[i] + new[i - 1])
            else:
                moved = w[k] * new[i] + (1.0 - w[k]) * new[i - 1]
            new[i] = self.clamp(moved)

        # A salp's value only matters if it beats the food source: that is its cutoff.
        values = self.evaluate(new, cutoffs=self.best_f)
        n = values.size
        # Points beyond the budget were never evaluated: they keep their old place.
        self.positions[:n] = new[:n]
        self.fitness[:n] = values
        self.bounded[:n] = self.last_stopped


# --------------------------------------------------------------------------- ABC

class _BeeColony(_Optimizer):
    """Artificial bee colony; ``population`` is the number of food sources SN."""

    name = "abc"

    def init_extra(self) -> None:
        self.trials = np.zeros(self.population, dtype=np.int64)

    def extra_state(self) -> dict:
        return {"trials": self.trials.tolist()}

    def restore_extra(self, extra: Mapping[str, Any]) -> None:
        self.trials = np.array(extra["trials"], dtype=np.int64)
        if self.trials.shape != (self.population,):
            raise OptimizerError("state trials do not match the population")

    def neighbours(self, sources: np.ndarray) -> np.ndarray:
        """``v_ij = x_ij + phi (x_ij - x_kj)`` for one random j and partner k != i each."""
        rng, n = self.rng, sources.size
        partner = rng.integers(0, self.population - 1, size=n)
        partner += partner >= sources  # uniform over the other SN - 1 sources
        j = rng.integers(0, self.dimension, size=n)
        phi = rng.uniform(-1.0, 1.0, size=n)
        V = self.positions[sources].copy()
        rows = np.arange(n)
        V[rows, j] += phi * (self.positions[sources, j] - self.positions[partner, j])
        return self.clamp(V)

    def greedy(self, sources: np.ndarray, V: np.ndarray, values: np.ndarray) -> None:
        """Keep each candidate that beats its source, in order; count failures."""
        for q in range(values.size):
            i = sources[q]
            if values[q] < self.fitness[i]:
                self.positions[i] = V[q]
                self.fitness[i] = values[q]
                self.trials[i] = 0
            else:
                self.trials[i] += 1

    def phase(self, sources: np.ndarray) -> bool:
        """One batched bee phase; False when the budget ran out during it."""
        V = self.neighbours(sources)
        # Greedy selection compares each candidate with its source only: the source's value
        # (as it is before the phase; it can only go down during it) is the cutoff.
        values = self.evaluate(V, cutoffs=self.fitness[sources])
        self.greedy(sources, V, values)
        return values.size == sources.size and self.remaining() > 0

    def step(self) -> None:
        N = self.population
        # Employed bees: one candidate per food source.
        if not self.phase(np.arange(N)):
            return
        # Onlooker bees: N sources chosen by roulette on Karaboga's fitness, all drawn from
        # the colony as it is at the start of the phase so that they form one batch.
        f = self.fitness
        quality = np.where(f >= 0.0, 1.0 / (1.0 + f), 1.0 + np.abs(f))  # 0 for f = +inf
        total = quality.sum()
        p = quality / total if total > 0.0 else np.full(N, 1.0 / N)
        if not self.phase(self.rng.choice(N, size=N, p=p)):
            return
        # Scout bee: at most one per cycle, the most exhausted source (first on ties).
        i = int(np.argmax(self.trials))
        if self.trials[i] >= self.options["limit"]:
            scout = self.rng.uniform(self.lower, self.upper)[None, :]
            values = self.evaluate(scout)
            self.positions[i] = scout[0]
            self.fitness[i] = values[0]
            self.trials[i] = 0


# --------------------------------------------------------------------------- entry point

def _parse_bounds(bounds: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    try:
        arr = np.array(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise OptimizerError(f"bounds must be a sequence of (low, high) pairs: {exc}") from exc
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise OptimizerError(f"bounds must be a sequence of (low, high) pairs, "
                             f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise OptimizerError("bounds must be finite")
    bad = np.flatnonzero(arr[:, 0] >= arr[:, 1])
    if bad.size:
        raise OptimizerError(f"bounds need low < high; dimension(s) {bad.tolist()} violate it")
    return arr[:, 0].copy(), arr[:, 1].copy()


def _positive_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise OptimizerError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def minimize(objective: Objective, bounds: Sequence[Sequence[float]], population: int = 20,
             iterations: int | None = 50, seed: int | np.random.SeedSequence | None = None,
             evaluator: Evaluator | None = None, algorithm: str = "issa",
             max_evaluations: int | None = None,
             callback: Callable[[dict], Any] | None = None,
             state: Mapping[str, Any] | None = None, cutoffs: bool = False,
             **options: Any) -> OptimizeResult:
    """Minimize ``objective`` over a box with SSA, ISSA or ABC.

    Parameters
    ----------
    objective : callable
        ``objective(x) -> float`` with ``x`` an ndarray of shape (D,) inside the box. NaN
        and infinite values count as ``+inf``. Exceptions propagate (state saved by the
        callback up to the previous iteration stays valid).
    bounds : sequence of (float, float)
        ``(low, high)`` per dimension, ``low < high``, finite. Every evaluated point lies in
        the box (positions are clamped).
    population : int, optional
        Salps N (SSA/ISSA, ``>= 2``) or food sources SN (ABC, ``>= 2``). Default 20.
    iterations : int or None, optional
        Iterations after the initial population (``T_max``, ``L`` or ``MCN``). The SSA/ISSA
        schedules (c1, cloud entropy, weight) run over this many iterations. ``None`` needs
        ``max_evaluations``: SSA/ISSA then use ``ceil((max_evaluations - N) / N)``
        iterations (so the schedules end with the budget) and ABC runs until the budget is
        spent. Default 50.
    seed : int, numpy.random.SeedSequence or None, optional
        Seed of the optimizer's random generator (PCG64). Ignored when ``state`` is given.
    evaluator : callable, optional
        ``evaluator(objective, X) -> ndarray (n,)`` evaluating a whole batch ``X`` (n, D);
        see :func:`serial_evaluator` (the default). It must not use the optimizer's
        randomness; results do not depend on which evaluator is used.
    algorithm : {"issa", "ssa", "abc", "issa_literal"}, optional
        Default ``"issa"``.
    max_evaluations : int or None, optional
        Hard cap on evaluations, initial population included (``>= population``). The
        iteration that reaches it is cut short: only the first candidates of a batch are
        evaluated, the others are dropped.
    cutoffs : bool, optional
        Call ``evaluator(objective, X, cutoffs)`` with each candidate's cutoff (see the
        module docstring); the evaluator may then return ``(values, stopped)``, where
        ``stopped[i]`` flags a lower bound ``values[i] >= cutoffs[i]``. The result is the
        same as without. Default False: ``evaluator(objective, X)``.
    callback : callable, optional
        ``callback(state)`` after the initial population and after every iteration, with
        the complete state as JSON-serializable data (``json.dumps(state,
        allow_nan=False)`` works; ``+inf`` is stored as ``None``). It is a fresh object
        every time. Its return value is ignored; raising stops the run.
    state : mapping, optional
        A state received by ``callback`` (possibly after a JSON round trip). The run goes
        on from there and ends with exactly the result of the uninterrupted run. The
        algorithm, bounds, population, iterations, max_evaluations and options must equal
        those of the run that produced it.
    **options
        Algorithm options:

        * SSA: ``leaders`` (int, default ``population // 2``).
        * ISSA: ``leaders``; ``cloud`` (bool, default True): cloud model in the leader
          update; ``weight`` (bool, default True): adaptive weight in the follower update;
          ``cloud_entropy`` (default 1/6): entropy at the start as a fraction of
          ``high - low``; ``hyper_entropy`` (default 0.1): He/En; ``w_min``, ``w_max``
          (defaults 0.2, 0.8); ``follower`` (``"convex"``, default:
          ``w x_i + (1 - w) x_{i-1}``, or ``"printed"``: ``w (x_i + x_{i-1})``, eq. 55).
        * ABC: ``limit`` (int, default 5): trials without improvement after which a source
          may be abandoned by the scout.

    Returns
    -------
    OptimizeResult
        Best point, value, history and counters.

    Raises
    ------
    OptimizerError
        On invalid bounds, sizes, options or budget, an evaluator returning the wrong shape,
        or a state that does not belong to this call.

    Notes
    -----
    Evaluations per iteration: SSA/ISSA ``N``; ABC ``2 SN`` plus 1 when a scout is sent.
    The initial population costs ``N`` (``SN``) evaluations.

    Examples
    --------
    >>> import numpy as np
    >>> sphere = lambda x: float(np.sum(np.square(x)))
    >>> res = minimize(sphere, [(-5.0, 5.0)] * 3, iterations=100, seed=1, algorithm="ssa")
    >>> res.fun < 1e-3
    True
    """
    name = str(algorithm).lower()
    if name not in ALGORITHMS:
        raise OptimizerError(f"unknown algorithm {algorithm!r}; choose one of {ALGORITHMS}")
    lower, upper = _parse_bounds(bounds)
    population = _positive_int("population", population, 2)
    if max_evaluations is not None:
        max_evaluations = _positive_int("max_evaluations", max_evaluations, population)
    if iterations is None:
        if max_evaluations is None:
            raise OptimizerError("iterations=None needs max_evaluations")
        if name != "abc":
            iterations = max(1, math.ceil((max_evaluations - population) / population))
    else:
        iterations = _positive_int("iterations", iterations, 1)
    resolved = _resolve_options(name, population, options)
    if cutoffs and evaluator is None:
        raise OptimizerError("cutoffs=True needs an evaluator that takes them")
    args = (objective, lower, upper, population, iterations, max_evaluations,
            evaluator or serial_evaluator, resolved, cutoffs)
    optimizer: _Optimizer = _BeeColony(*args) if name == "abc" else \
        _SalpSwarm(*args, name=name)

    if state is None:
        optimizer.initialize(np.random.default_rng(seed))
        if callback is not None:
            callback(optimizer.state())
    else:
        optimizer.restore(state)
    optimizer.run(callback)
    return optimizer.result()
