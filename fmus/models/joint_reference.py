"""Joint reference trajectories: step (Cases A and B) and cycloidal motion (Case C).

Every function returns ``(q_ref, dq_ref, ddq_ref)`` in (rad, rad/s, rad/s2) at time ``t``
(s). The step's derivatives are reported as zero (its Dirac impulse is not representable;
controllers that differentiate the error therefore see derivative-on-measurement behaviour
for a step). The cycloidal profile [52] moves ``q0 -> qf`` in ``duration`` seconds starting
at ``t0``::

    tau = (t - t0)/duration, clamped to [0, 1]
    q   = q0 + (qf - q0)*(tau - sin(2*pi*tau)/(2*pi))
    dq  = (qf - q0)/duration*(1 - cos(2*pi*tau))
    ddq = (qf - q0)*2*pi/duration**2*sin(2*pi*tau)

so position, rate and acceleration are continuous and rate and acceleration are zero at
both ends (the jerk is not).

Switching instants are compared with a tolerance of :data:`TIME_TOLERANCE` so that a
communication point computed as ``t_k + h`` that lands an ulp before ``t_step`` still
switches on that point.
"""

from __future__ import annotations

import math

__all__ = ["TIME_TOLERANCE", "MODES", "step_reference", "cycloidal_reference",
           "joint_reference"]

#: Tolerance (s) on switching instants, far below any communication step.
TIME_TOLERANCE = 1e-9

#: Values of the ``mode`` selector.
MODES = {0: "step", 1: "cycloidal"}

_TWO_PI = 2.0 * math.pi


def step_reference(t: float, q0: float, qf: float, t_step: float) -> tuple:
    """Step from ``q0`` to ``qf`` at ``t_step``.

    Parameters
    ----------
    t : float
        Time (s).
    q0, qf : float
        Angle before and from ``t_step`` on (rad).
    t_step : float
        Switching time (s); the value at ``t_step`` itself is ``qf``.

    Returns
    -------
    tuple of float
        ``(q_ref, 0.0, 0.0)``.
    """
    return (qf if t >= t_step - TIME_TOLERANCE else q0, 0.0, 0.0)


def cycloidal_reference(t: float, q0: float, qf: float, t0: float, duration: float) -> tuple:
    """Cycloidal motion from ``q0`` at ``t0`` to ``qf`` at ``t0 + duration``.

    Parameters
    ----------
    t : float
        Time (s).
    q0, qf : float
        Start and end angles (rad).
    t0 : float
        Start of the motion (s).
    duration : float
        Duration of the motion (s), > 0.

    Returns
    -------
    tuple of float
        ``(q_ref, dq_ref, ddq_ref)`` (rad, rad/s, rad/s2).

    Raises
    ------
    ValueError
        If ``duration`` is not positive.
    """
    if not duration > 0.0:
        raise ValueError(f"cycloidal duration must be positive, got {duration!r}")
    tau = (t - t0) / duration
    if tau <= 0.0:
        return (q0, 0.0, 0.0)
    if tau >= 1.0:
        return (qf, 0.0, 0.0)
    dist = qf - q0
    angle = _TWO_PI * tau
    return (q0 + dist * (tau - math.sin(angle) / _TWO_PI),
            dist / duration * (1.0 - math.cos(angle)),
            dist * _TWO_PI / (duration * duration) * math.sin(angle))


def joint_reference(t: float, mode: int, q0: float, qf: float, t_step: float, t0: float,
                    duration: float) -> tuple:
    """Reference selected by ``mode`` (0 step, 1 cycloidal).

    Parameters
    ----------
    t : float
        Time (s).
    mode : int
        0: :func:`step_reference` (uses ``t_step``); 1: :func:`cycloidal_reference`
        (uses ``t0`` and ``duration``).
    q0, qf : float
        Initial and final angles (rad).
    t_step, t0, duration : float
        Step time, motion start and motion duration (s).

    Returns
    -------
    tuple of float
        ``(q_ref, dq_ref, ddq_ref)`` (rad, rad/s, rad/s2).

    Raises
    ------
    ValueError
        On an unknown ``mode`` or a non-positive ``duration`` in cycloidal mode.
    """
    if mode == 0:
        return step_reference(t, q0, qf, t_step)
    if mode == 1:
        return cycloidal_reference(t, q0, qf, t0, duration)
    raise ValueError(f"joint reference mode must be one of {sorted(MODES)}, got {mode!r}")
