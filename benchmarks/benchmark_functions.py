"""Classical test functions for the optimizers of :mod:`cam_cosim.tuning.optimize`.

Every function maps one point ``x`` (1-D array of length ``D``, dimensionless) to a float and
has its global minimum value ``0``. The search boxes are the ones used by Mirjalili et al.
(2017) for the salp swarm algorithm (sphere F1, Rosenbrock F5, Rastrigin F9, Ackley F10).

:func:`shifted` moves the minimizer away from the origin. Operators that pull points towards
the origin (such as the follower update of ISSA as printed in the paper, see
``docs/optimizers.md``) look better than they are on functions centred at ``0``; the shifted
variants expose that bias. :func:`rotated` turns the separable functions (sphere, Rastrigin,
Ackley) into non-separable ones; operators that move one coordinate at a time (the ISSA
cloud, ABC) profit from separability, the rotated variants expose that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = [
    "sphere", "rosenbrock", "rastrigin", "ackley",
    "BenchmarkFunction", "BENCHMARKS", "shifted", "rotated", "random_rotation",
]


def sphere(x: np.ndarray) -> float:
    """Sphere function ``sum(x**2)``; minimum 0 at ``x = 0``.

    Parameters
    ----------
    x : ndarray, shape (D,)
        The point.

    Returns
    -------
    float
        The function value.
    """
    x = np.asarray(x, dtype=float)
    return float(np.dot(x, x))


def rosenbrock(x: np.ndarray) -> float:
    """Rosenbrock function ``sum(100 (x[i+1] - x[i]**2)**2 + (1 - x[i])**2)``.

    Minimum 0 at ``x = (1, ..., 1)``. Needs ``D >= 2``.

    Parameters
    ----------
    x : ndarray, shape (D,)
        The point.

    Returns
    -------
    float
        The function value.
    """
    x = np.asarray(x, dtype=float)
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rastrigin(x: np.ndarray) -> float:
    """Rastrigin function ``10 D + sum(x**2 - 10 cos(2 pi x))``; minimum 0 at ``x = 0``.

    Parameters
    ----------
    x : ndarray, shape (D,)
        The point.

    Returns
    -------
    float
        The function value.
    """
    x = np.asarray(x, dtype=float)
    # 10 (1 - cos(2 pi x)) = 20 sin(pi x)**2: same function without the cancellation of
    # 10 D against the cosines, so values below 1e-14 are still resolved.
    return float(np.sum(x * x + 20.0 * np.sin(math.pi * x) ** 2))


def ackley(x: np.ndarray) -> float:
    """Ackley function; minimum 0 at ``x = 0``.

    ``-20 exp(-0.2 sqrt(mean(x**2))) - exp(mean(cos(2 pi x))) + 20 + e``.

    Parameters
    ----------
    x : ndarray, shape (D,)
        The point.

    Returns
    -------
    float
        The function value, exactly 0 at the minimizer.
    """
    x = np.asarray(x, dtype=float)
    root_mean_square = math.sqrt(float(np.mean(x * x)))
    mean_cos = float(np.mean(np.cos(2.0 * math.pi * x)))
    # Written with expm1 so that the two constant terms cancel exactly: the textbook form
    # leaves 4.4e-16 at the minimizer, which would hide convergence below that level.
    return float(-20.0 * math.expm1(-0.2 * root_mean_square)
                 - math.e * math.expm1(mean_cos - 1.0))


@dataclass(frozen=True)
class BenchmarkFunction:
    """A test function with its search box and minimizer.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"sphere"``.
    function : callable
        ``function(x) -> float`` for ``x`` of shape (D,).
    low, high : float
        The search box is ``[low, high]`` in every dimension.
    minimizer : callable
        ``minimizer(D) -> ndarray`` of shape (D,): the global minimizer (value 0).
    """

    name: str
    function: Callable[[np.ndarray], float]
    low: float
    high: float
    minimizer: Callable[[int], np.ndarray]

    def bounds(self, dimension: int) -> list[tuple[float, float]]:
        """The search box as a list of ``(low, high)`` pairs, one per dimension.

        Parameters
        ----------
        dimension : int
            Number of dimensions ``D``.

        Returns
        -------
        list of tuple of float
            ``D`` copies of ``(low, high)``.
        """
        return [(self.low, self.high)] * dimension


BENCHMARKS: dict[str, BenchmarkFunction] = {
    "sphere": BenchmarkFunction("sphere", sphere, -100.0, 100.0, lambda d: np.zeros(d)),
    "rosenbrock": BenchmarkFunction("rosenbrock", rosenbrock, -30.0, 30.0, lambda d: np.ones(d)),
    "rastrigin": BenchmarkFunction("rastrigin", rastrigin, -5.12, 5.12, lambda d: np.zeros(d)),
    "ackley": BenchmarkFunction("ackley", ackley, -32.0, 32.0, lambda d: np.zeros(d)),
}
"""The four functions of the benchmark, by name."""


class _Shifted:
    """``x -> function(x - shift)``; a class rather than a closure so that it pickles."""

    def __init__(self, function: Callable[[np.ndarray], float], shift: np.ndarray):
        self.function = function
        self.shift = np.array(shift, dtype=float)

    def __call__(self, x: np.ndarray) -> float:
        return self.function(np.asarray(x, dtype=float) - self.shift)


def shifted(benchmark: BenchmarkFunction, shift: np.ndarray) -> BenchmarkFunction:
    """The same function with its minimizer moved by ``shift``; the box is unchanged.

    Parameters
    ----------
    benchmark : BenchmarkFunction
        The function to shift.
    shift : ndarray, shape (D,)
        The displacement of the minimizer. The new minimizer must stay inside the box.

    Returns
    -------
    BenchmarkFunction
        Named ``"<name>-shifted"``; ``minimizer(D)`` requires ``D == len(shift)``.

    Raises
    ------
    ValueError
        If the shifted minimizer leaves the box.
    """
    shift = np.array(shift, dtype=float)
    target = benchmark.minimizer(shift.size) + shift
    if np.any(target < benchmark.low) or np.any(target > benchmark.high):
        raise ValueError(f"shifted minimizer of {benchmark.name} leaves the box "
                         f"[{benchmark.low}, {benchmark.high}]")

    def minimizer(d: int) -> np.ndarray:
        if d != shift.size:
            raise ValueError(f"this shifted function is {shift.size}-D, not {d}-D")
        return target.copy()

    return BenchmarkFunction(f"{benchmark.name}-shifted", _Shifted(benchmark.function, shift),
                             benchmark.low, benchmark.high, minimizer)


class _Rotated:
    """``x -> function(c + Q (x - c))``; a class rather than a closure so that it pickles."""

    def __init__(self, function: Callable[[np.ndarray], float], matrix: np.ndarray,
                 centre: np.ndarray):
        self.function = function
        self.matrix = np.array(matrix, dtype=float)
        self.centre = np.array(centre, dtype=float)

    def __call__(self, x: np.ndarray) -> float:
        return self.function(self.centre + self.matrix @ (np.asarray(x, float) - self.centre))


def random_rotation(dimension: int, seed: int) -> np.ndarray:
    """A random orthogonal matrix (uniform on O(D), QR of a Gaussian matrix with sign fix).

    Parameters
    ----------
    dimension : int
        ``D``.
    seed : int
        Seed of the generator, so that the rotation is reproducible.

    Returns
    -------
    ndarray, shape (D, D)
        Orthogonal matrix.
    """
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.standard_normal((dimension, dimension)))
    return q * np.sign(np.diag(r))


def rotated(benchmark: BenchmarkFunction, matrix: np.ndarray) -> BenchmarkFunction:
    """The same function rotated about its minimizer by an orthogonal ``matrix``.

    ``g(x) = f(c + Q (x - c))`` with ``c`` the minimizer, so ``g`` has the same minimizer and
    minimum as ``f`` and the same box, but its coordinates are no longer separable.

    Parameters
    ----------
    benchmark : BenchmarkFunction
        The function to rotate.
    matrix : ndarray, shape (D, D)
        Orthogonal matrix ``Q`` (see :func:`random_rotation`).

    Returns
    -------
    BenchmarkFunction
        Named ``"<name>-rotated"``; ``minimizer(D)`` requires ``D == len(matrix)``.
    """
    matrix = np.array(matrix, dtype=float)
    d = matrix.shape[0]
    centre = benchmark.minimizer(d)

    def minimizer(n: int) -> np.ndarray:
        if n != d:
            raise ValueError(f"this rotated function is {d}-D, not {n}-D")
        return centre.copy()

    return BenchmarkFunction(f"{benchmark.name}-rotated",
                             _Rotated(benchmark.function, matrix, centre),
                             benchmark.low, benchmark.high, minimizer)
