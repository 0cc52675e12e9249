"""Fixed-step integration helpers shared by the plant models.

The plants are integrated inside their FMUs with the classical fourth-order Runge-Kutta
method over a whole number of equal internal steps per communication step, so that the
result depends only on the state, the (held) inputs and the communication step, never on
how a master splits time. Everything here works on tuples of floats and uses only the
standard library.
"""

from __future__ import annotations

import math
from typing import Callable, Tuple

__all__ = ["MAX_SUBSTEPS", "substeps_needed", "substep_count", "rk4_step", "rk4_integrate"]

State = Tuple[float, ...]

# Relative slack when dividing the communication step by the largest internal step, so
# that h_comm = 3 * h_max (which is 2.9999999999999996 * h_max in floating point, or
# 3.0000000000000004) gives 3 substeps, not 4.
_SLACK = 1e-9

#: Internal steps one communication step may take at most. It bounds the work of one
#: ``doStep`` (a C twin's substep of the arm or the quadrotor costs about 0.2 us, so the
#: longest native ``doStep`` is about 0.2 s): a tiny ``h_max`` or a huge step from any host
#: is refused, never run for hours. The shipped scenarios take at most 20.
MAX_SUBSTEPS = 1_000_000


def substeps_needed(h_comm: float, h_max: float) -> float:
    """``ceil(h_comm / h_max)`` with the relative slack of :func:`substep_count`, at least
    1, as a float (``inf`` where it overflows); for ``h_comm >= 0``, ``h_max > 0``."""
    x = h_comm / h_max * (1.0 - _SLACK)
    return max(1.0, float(math.ceil(x))) if math.isfinite(x) else math.inf


def substep_count(h_comm: float, h_max: float) -> int:
    """Number of equal internal steps so that none is longer than ``h_max``.

    Parameters
    ----------
    h_comm : float
        Communication step (s), ``>= 0``.
    h_max : float
        Largest allowed internal step (s), ``> 0``.

    Returns
    -------
    int
        ``ceil(h_comm / h_max)`` computed with a relative slack of 1e-9, and at least 1.

    Raises
    ------
    ValueError
        If ``h_max`` is not positive, ``h_comm`` is negative or not finite, or the count
        exceeds :data:`MAX_SUBSTEPS`.
    """
    if not h_max > 0.0:
        raise ValueError(f"h_max must be > 0, got {h_max!r}")
    if not (h_comm >= 0.0 and math.isfinite(h_comm)):
        raise ValueError(f"communication step must be finite and >= 0, got {h_comm!r}")
    x = h_comm / h_max * (1.0 - _SLACK)
    if not x <= MAX_SUBSTEPS:
        raise ValueError(f"communication step {h_comm!r} s needs more than {MAX_SUBSTEPS} "
                         f"internal steps of h_max = {h_max!r} s, the most one step may take")
    return max(1, math.ceil(x))


def rk4_step(f: Callable[[State], State], x: State, h: float) -> State:
    """One classical Runge-Kutta step of ``dx/dt = f(x)`` (autonomous, inputs held).

    Parameters
    ----------
    f : callable
        ``f(x) -> dx/dt``, both tuples of the same length (units: state units per s).
    x : tuple of float
        State at the start of the step.
    h : float
        Step (s).

    Returns
    -------
    tuple of float
        State after the step.
    """
    k1 = f(x)
    h2 = 0.5 * h
    k2 = f(tuple([a + h2 * b for a, b in zip(x, k1)]))
    k3 = f(tuple([a + h2 * b for a, b in zip(x, k2)]))
    k4 = f(tuple([a + h * b for a, b in zip(x, k3)]))
    h6 = h / 6.0
    return tuple([a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                  for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)])


def rk4_integrate(f: Callable[[State], State], x: State, h_comm: float, h_max: float,
                  project: Callable[[State], State] | None = None) -> State:
    """Advance ``x`` over ``h_comm`` with ``substep_count(h_comm, h_max)`` RK4 steps.

    Parameters
    ----------
    f : callable
        ``f(x) -> dx/dt`` with the inputs held constant over the communication step.
    x : tuple of float
        State at the start of the communication step.
    h_comm : float
        Communication step (s).
    h_max : float
        Largest internal step (s).
    project : callable, optional
        Applied to the state after every internal step (e.g. a ground constraint).

    Returns
    -------
    tuple of float
        State at the end of the communication step.
    """
    n = substep_count(h_comm, h_max)
    h = h_comm / n
    for _ in range(n):
        x = rk4_step(f, x, h)
        if project is not None:
            x = project(x)
    return x
