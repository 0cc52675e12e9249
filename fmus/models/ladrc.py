"""Discrete linear active disturbance rejection control (LADRC) of one joint.

Gao's bandwidth parameterisation: the joint is modelled as ``ddq = b0*u + f``
(:mod:`.leso`), the LESO of bandwidth ``wo`` estimates ``z = (q, dq, f)`` and the control
law cancels the estimated total disturbance and closes a PD loop of bandwidth ``wc``::

    kp = wc**2,  kd = 2*wc                                  (1/s2, 1/s)
    u_k   = (kp*(q_ref - z1) + kd*(dq_ref - z2) + ddq_ref - z3) / b0
    tau_k = clamp(u_k, -tau_max, tau_max)

With ``z`` exact the error ``e = q_ref - q`` obeys ``dde + kd*de + kp*e = 0``: a critically
damped double pole at ``s = -wc``. Signs: ``e = q_ref - q``; ``z3`` estimates ``f`` in
rad/s2 (for the paper's plant ``f = -N/M̄``); positive ``tau`` accelerates ``q`` positively
when ``b0 > 0``.

The LESO is fed the *saturated* torque ``tau_k``: the observer's model must see the torque
the joint actually receives. Fed with the unsaturated command, the observer would read the
unrealised part ``b0*(u - tau)`` as a disturbance, ``z3`` would drift to cancel it and the
loop would wind up (overshoot on leaving saturation), exactly like an unprotected integrator.
Feeding ``tau_k`` keeps ``z3`` an estimate of the true ``f`` -- the natural anti-windup of
ADRC.

Sample timing: at sample ``k`` the observer is corrected with the measurement ``q_k``
(current-observer form), the control is computed from that estimate, and the observer is
then predicted to sample ``k+1`` with ``tau_k``. The state between samples is the
prediction ``zbar`` (``()`` before the first sample; the first prediction is
``(q_0, 0, 0)``).
"""

from __future__ import annotations

import math

from .leso import leso_initial, leso_zoh_coefficients

__all__ = ["ladrc_coefficients", "ladrc_step"]


def ladrc_coefficients(b0: float, wc: float, wo: float, tau_max: float, h: float) -> tuple:
    """Sample-time dependent coefficients of :func:`ladrc_step`.

    Parameters
    ----------
    b0 : float
        Input gain of the model ``ddq = b0*u + f`` (rad/(N.m.s2)), > 0.
    wc : float
        Controller bandwidth (rad/s), > 0.
    wo : float
        Observer bandwidth (rad/s), > 0 (typically 3-10 times ``wc``).
    tau_max : float
        Torque limit (N.m), >= 0.
    h : float
        Sample time (s), > 0.

    Returns
    -------
    tuple
        The seven LESO coefficients (:func:`.leso.leso_zoh_coefficients`) followed by
        ``(kp, kd, 1/b0, tau_max)``.

    Raises
    ------
    ValueError
        On a non-positive ``b0``, ``wc``, ``wo`` or ``h``, a negative ``tau_max``, or a
        non-finite value.
    """
    for name, value in (("b0", b0), ("wc", wc)):
        if not (value > 0.0 and math.isfinite(value)):
            raise ValueError(f"LADRC {name} must be positive and finite, got {value!r}")
    if not (tau_max >= 0.0 and math.isfinite(tau_max)):
        raise ValueError(f"LADRC tau_max must be >= 0 and finite, got {tau_max!r}")
    return leso_zoh_coefficients(wo, b0, h) + (wc * wc, 2.0 * wc, 1.0 / b0, tau_max)


def ladrc_step(c: tuple, state, q_ref: float, dq_ref: float, ddq_ref: float,
               q: float) -> tuple:
    """One LADRC sample.

    Parameters
    ----------
    c : tuple
        From :func:`ladrc_coefficients`.
    state : sequence
        ``()`` before the first sample, else the LESO prediction ``zbar`` returned by the
        previous call (rad, rad/s, rad/s2).
    q_ref, dq_ref, ddq_ref : float
        Reference angle (rad), rate (rad/s) and acceleration (rad/s2).
    q : float
        Measured joint angle (rad).

    Returns
    -------
    tau : float
        Saturated torque command for this sample (N.m).
    state : tuple
        LESO prediction for the next sample.
    z : tuple
        Current estimate ``(q_hat, dq_hat, f_hat)`` (rad, rad/s, rad/s2) the command used.
    """
    h, half_h2, g1, g2, l1, l2, l3, kp, kd, inv_b0, tau_max = c
    zb1, zb2, zb3 = state if state else leso_initial(q)
    # Correction with the current measurement (inlined leso_correct: this runs every step).
    innovation = q - zb1
    z1 = zb1 + l1 * innovation
    z2 = zb2 + l2 * innovation
    z3 = zb3 + l3 * innovation
    u = (kp * (q_ref - z1) + kd * (dq_ref - z2) + ddq_ref - z3) * inv_b0
    if u > tau_max:
        u = tau_max
    elif u < -tau_max:
        u = -tau_max
    # Prediction with the saturated torque (inlined leso_predict).
    zbar = (z1 + h * z2 + half_h2 * z3 + g1 * u, z2 + h * z3 + g2 * u, z3)
    return u, zbar, (z1, z2, z3)
