"""Discrete joint PID with filtered derivative, conditional-integration anti-windup and an
optional acceleration feed-forward.

Signs and units: error ``e = q_ref - q`` (rad); a positive torque ``tau`` (N.m) drives ``q``
up. The law, evaluated at each sample ``k`` from the inputs present at the sample::

    u_k   = kp*e_k + I_k + kd*(dq_ref_k - w_k) + kff*ddq_ref_k
    tau_k = clamp(u_k, -tau_max, tau_max)

* Derivative: on the *rate error* ``dq_ref - w``, where ``w`` is the measured rate: either
  the filtered derivative of the measured angle (``use_dq = 0``, default) or the rate input
  ``dq`` (``use_dq = 1``). With a smooth reference (``dq_ref`` its analytic derivative) this is
  the derivative of the error; for a step reference (``dq_ref = 0``) it is derivative on
  measurement, so the step causes no derivative kick. The filter ``W(s) = s/(tf*s + 1)``
  is discretised by backward Euler::

      w_k = tf/(tf + h) * w_{k-1} + (q_k - q_{k-1})/(tf + h)

  which is stable for every ``tf >= 0`` and ``h > 0`` (``tf = 0``: plain backward
  difference). On the first sample ``w_0 = 0``.
* Integral: ``I`` (N.m) holds ``sum ki*e*h`` over past samples (forward rectangle), so the
  output of sample ``k`` depends on errors up to ``k - 1`` through ``I`` and changing ``ki``
  on line is bumpless. Anti-windup by conditional integration (clamping): the integral is
  frozen on a sample where the output saturates *and* the error would drive it further
  into saturation (``e*u > 0``); it integrates normally otherwise.
* Feed-forward ``kff*ddq_ref`` (N.m.s2/rad, off by default): set ``kff`` to the joint
  inertia to feed the reference acceleration forward.

The coefficient tuple (:func:`pid_coefficients`) is recomputed by the caller only when
``h`` or a gain changes; the state tuple is ``()`` before the first sample, then
``(I, q_prev, w)``.
"""

from __future__ import annotations

import math

__all__ = ["pid_coefficients", "pid_step"]


def pid_coefficients(kp: float, ki: float, kd: float, tf: float, tau_max: float,
                     kff: float, use_dq: int, h: float) -> tuple:
    """Sample-time dependent coefficients of :func:`pid_step`.

    Parameters
    ----------
    kp : float
        Proportional gain (N.m/rad), >= 0.
    ki : float
        Integral gain (N.m/(rad.s)), >= 0.
    kd : float
        Derivative gain (N.m.s/rad), >= 0.
    tf : float
        Derivative filter time constant (s), >= 0.
    tau_max : float
        Torque limit (N.m), >= 0; the output is clamped to ``[-tau_max, tau_max]``.
    kff : float
        Reference-acceleration feed-forward gain (N.m.s2/rad).
    use_dq : int
        0: rate from the filtered derivative of ``q``; 1: rate from the ``dq`` input.
    h : float
        Sample time (s), > 0.

    Returns
    -------
    tuple
        ``(kp, ki*h, kd, tf/(tf+h), 1/(tf+h), tau_max, kff, use_dq)``.

    Raises
    ------
    ValueError
        On a negative gain, time constant or limit, a non-positive ``h``, a non-finite value
        or ``use_dq`` not in {0, 1}.
    """
    for name, value in (("kp", kp), ("ki", ki), ("kd", kd), ("tf", tf),
                        ("tau_max", tau_max)):
        if not (value >= 0.0 and math.isfinite(value)):
            raise ValueError(f"PID {name} must be >= 0 and finite, got {value!r}")
    if not math.isfinite(kff):
        raise ValueError(f"PID kff must be finite, got {kff!r}")
    if not (h > 0.0 and math.isfinite(h)):
        raise ValueError(f"PID sample time h must be positive and finite, got {h!r}")
    if use_dq not in (0, 1):
        raise ValueError(f"PID use_dq must be 0 or 1, got {use_dq!r}")
    return (kp, ki * h, kd, tf / (tf + h), 1.0 / (tf + h), tau_max, kff, int(use_dq))


def pid_step(c: tuple, state, q_ref: float, dq_ref: float, ddq_ref: float, q: float,
             dq: float) -> tuple:
    """One PID sample.

    Parameters
    ----------
    c : tuple
        From :func:`pid_coefficients`.
    state : sequence
        ``()`` before the first sample, else ``(I, q_prev, w)`` returned by the previous call
        (N.m, rad, rad/s).
    q_ref, dq_ref, ddq_ref : float
        Reference angle (rad), rate (rad/s) and acceleration (rad/s2).
    q : float
        Measured joint angle (rad).
    dq : float
        Measured joint rate (rad/s); used only if ``use_dq = 1``.

    Returns
    -------
    tau : float
        Saturated torque command for this sample (N.m).
    state : tuple
        State for the next sample.
    """
    kp, ki_h, kd, a, b, tau_max, kff, use_dq = c
    if state:
        integral, q_prev, w = state
        w = a * w + b * (q - q_prev)
    else:
        integral = 0.0
        w = 0.0
    e = q_ref - q
    u = kp * e + integral + kd * (dq_ref - (dq if use_dq else w)) + kff * ddq_ref
    if u > tau_max:
        tau = tau_max
    elif u < -tau_max:
        tau = -tau_max
    else:
        tau = u
    if tau == u or e * u <= 0.0:
        integral += ki_h * e
    return tau, (integral, q, w)
