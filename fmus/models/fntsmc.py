"""Fast nonsingular terminal sliding-mode control with a LESO (FNTSMC-LESO), eq. (18)-(26).

Plant of one joint, eq. (14)-(15)::

    u = M̄*ddq + N   <=>   ddq = u/M̄ + x3,   x3 = -N/M̄        (rad/s2)

with ``u`` the joint torque (N.m), ``M̄`` (kg.m2) the nominal inertia and ``N`` (N.m) the
lumped disturbance. The LESO (:mod:`.leso`, ``b0 = 1/M̄``) estimates ``z3 ≈ x3``.

Errors (paper's convention): ``e = q_ref - q`` (rad), ``de = dq_ref - dq`` (rad/s).
``sig(x)**a = |x|**a * sign(x)``.

Surface, eq. (20), and reaching law, eq. (23)::

    s  = e + beta*sig(de)**gamma                          beta > 0, 1 < gamma < 2
    ds = -k1*s - k2*sig(s)**p                              0 < p < 1

Control law as implemented (derivation in ``docs/controllers.md``)::

    u = M̄*(ddq_ref - z3 + c_eq*sig(de)**(2 - gamma)) + k1*s + k2*sig(s)**p
    c_eq = 1/(beta*gamma)      (correct; literal_eq22 = 0, default)
    c_eq = beta*gamma          (as printed in eq. (22); literal_eq22 = 1)

The equivalent part cancels ``de`` in ``ds/dt`` exactly when ``c_eq = 1/(beta*gamma)``;
then, with a perfect estimate ``z3 = x3``::

    ds/dt = -phi(de) * (k1*s + k2*sig(s)**p),   phi = beta*gamma*|de|**(gamma - 1)/M̄ >= 0

i.e. the reaching law (23) in the modulated time ``theta = ∫phi dt``, which is reached in
finite ``theta`` (:func:`fntsmc_reaching_budget`). No ``|de|**(gamma-1)`` appears in a
denominator (the exponent ``2 - gamma`` is positive), so the law is nonsingular at ``de = 0``.

The disturbance compensation is ``-M̄*z3 = +N̂``: the paper's eq. (22) writes ``+x̂3``, which
matches its own remark after eq. (26) that the estimate is of ``N``, but not its definition
``x3 = -N/M̄`` in eq. (17); the correct term is used in both modes (``literal_eq22`` only
changes ``c_eq``).

``sig_tanh = 1`` replaces every ``sig(x)**a`` by the paper's printed ``|x|**a*tanh(x)``; eq.
(21) (and so the cancellation above) then no longer holds exactly, and near zero
``|x|**a*tanh(x) ≈ sig(x)**(a+1)`` weakens the terminal terms. The functions here take the
form as an argument (default 0, the exact sign, for which the properties above hold); the
FMU's parameter ``sig_tanh`` defaults to 1, the printed form, which the study of the paper's
setting also measured to be the one that gives Table 2's gains smooth torques
(docs/cases.md, docs/deviations.md).

Rate: ``de`` uses the LESO rate estimate ``z2`` (``use_dq = 0``, default: the controller then
needs only the angle measurement, like the LADRC) or the ``dq`` input (``use_dq = 1``).
The LESO is fed the saturated torque (see :mod:`.ladrc` for why). Sample timing is that of
:mod:`.ladrc`: correct with ``q_k``, compute ``tau_k``, predict to ``k+1``.
"""

from __future__ import annotations

import math

from .leso import leso_initial, leso_zoh_coefficients

__all__ = [
    "sig",
    "sig_tanh",
    "fntsmc_surface",
    "fntsmc_law",
    "fntsmc_reaching_budget",
    "fntsmc_coefficients",
    "fntsmc_step",
]


def sig(x: float, a: float) -> float:
    """``sig(x)**a = |x|**a * sign(x)``.

    Parameters
    ----------
    x : float
        Argument (any unit).
    a : float
        Exponent, > 0.

    Returns
    -------
    float
        ``|x|**a`` with the sign of ``x`` (0 at 0).
    """
    return math.copysign(abs(x) ** a, x)


def sig_tanh(x: float, a: float) -> float:
    """The paper's printed form ``|x|**a * tanh(x)`` of ``sig(x)**a`` (eq. (20)).

    Parameters
    ----------
    x : float
        Argument, taken as a plain number (the paper's ``tanh`` has no scale).
    a : float
        Exponent, > 0.

    Returns
    -------
    float
        ``|x|**a * tanh(x)``.
    """
    return abs(x) ** a * math.tanh(x)


def fntsmc_surface(e: float, de: float, beta: float, gamma: float,
                   use_tanh: int = 0) -> float:
    """Sliding variable of eq. (20), ``s = e + beta*sig(de)**gamma``.

    Parameters
    ----------
    e : float
        Angle error ``q_ref - q`` (rad).
    de : float
        Rate error ``dq_ref - dq`` (rad/s).
    beta : float
        Surface gain (s**gamma, for rad taken as 1), > 0.
    gamma : float
        Surface exponent, 1 <= gamma < 2.
    use_tanh : int
        1: use :func:`sig_tanh` instead of :func:`sig`.

    Returns
    -------
    float
        ``s`` (rad).
    """
    return e + beta * (sig_tanh(de, gamma) if use_tanh else sig(de, gamma))


def fntsmc_law(e: float, de: float, ddq_ref: float, f_hat: float, mbar: float, beta: float,
               gamma: float, k1: float, k2: float, p: float, literal_eq22: int = 0,
               use_tanh: int = 0) -> tuple:
    """Unsaturated FNTSMC torque, eq. (25) with the corrected equivalent control.

    Parameters
    ----------
    e : float
        Angle error ``q_ref - q`` (rad).
    de : float
        Rate error ``dq_ref - dq`` (rad/s).
    ddq_ref : float
        Reference acceleration (rad/s2).
    f_hat : float
        Estimate of ``x3 = -N/M̄`` (rad/s2), the LESO's ``z3``.
    mbar : float
        Nominal inertia M̄ (kg.m2), > 0.
    beta, gamma : float
        Surface gain (s**gamma) and exponent (1 <= gamma < 2).
    k1 : float
        Linear reaching gain (N.m/rad), >= 0.
    k2 : float
        Terminal reaching gain (N.m per rad**p), >= 0.
    p : float
        Reaching exponent, 0 < p <= 1.
    literal_eq22 : int
        0: ``c_eq = 1/(beta*gamma)`` (correct); 1: ``c_eq = beta*gamma`` (eq. (22) as printed).
    use_tanh : int
        1: every ``sig`` is the paper's ``|x|**a*tanh(x)``.

    Returns
    -------
    u : float
        Torque (N.m) before saturation.
    s : float
        Sliding variable (rad).
    """
    sg = sig_tanh if use_tanh else sig
    s = e + beta * sg(de, gamma)
    bg = beta * gamma
    c_eq = bg if literal_eq22 else 1.0 / bg
    u = mbar * (ddq_ref - f_hat + c_eq * sg(de, 2.0 - gamma)) + k1 * s + k2 * sg(s, p)
    return u, s


def fntsmc_reaching_budget(s0: float, k1: float, k2: float, p: float) -> float:
    """Modulated time after which the surface is reached (exact disturbance estimate).

    With the correct law and ``z3 = x3``, ``w = |s|**(1-p)`` obeys
    ``dw/dt = -(1-p)*phi*(k1*w + k2)`` with ``phi = beta*gamma*|de|**(gamma-1)/M̄``, so ``s``
    reaches 0 exactly when ``theta(t) = ∫_0^t phi dt`` reaches

    ``theta* = ln(1 + k1*|s0|**(1-p)/k2) / ((1-p)*k1)``   (``|s0|**(1-p)/((1-p)*k2)`` if
    ``k1 = 0``).

    In seconds: if ``|de| >= v > 0`` on the reaching phase,
    ``T <= theta* / (beta*gamma*v**(gamma-1)/M̄)``.

    Parameters
    ----------
    s0 : float
        Initial sliding variable (rad).
    k1 : float
        Linear reaching gain (N.m/rad), >= 0.
    k2 : float
        Terminal reaching gain (N.m per rad**p), > 0.
    p : float
        Reaching exponent, 0 < p < 1.

    Returns
    -------
    float
        ``theta*`` (rad/(N.m)).
    """
    w0 = abs(s0) ** (1.0 - p)
    if k1 == 0.0:
        return w0 / ((1.0 - p) * k2)
    return math.log1p(k1 * w0 / k2) / ((1.0 - p) * k1)


def fntsmc_coefficients(mbar: float, wo: float, beta: float, gamma: float, k1: float,
                        k2: float, p: float, tau_max: float, literal_eq22: int,
                        use_tanh: int, use_dq: int, h: float) -> tuple:
    """Sample-time dependent coefficients of :func:`fntsmc_step`.

    Parameters
    ----------
    mbar : float
        Nominal inertia M̄ (kg.m2), > 0; the LESO uses ``b0 = 1/M̄``.
    wo : float
        LESO bandwidth (rad/s), > 0.
    beta, gamma, k1, k2, p : float
        See :func:`fntsmc_law`.
    tau_max : float
        Torque limit (N.m), >= 0.
    literal_eq22, use_tanh : int
        See :func:`fntsmc_law`; each 0 or 1.
    use_dq : int
        0: rate error from the LESO estimate ``z2``; 1: from the ``dq`` input.
    h : float
        Sample time (s), > 0.

    Returns
    -------
    tuple
        The seven LESO coefficients followed by
        ``(mbar, beta, gamma, 2-gamma, k1, k2, p, c_eq, tau_max, use_tanh, use_dq)``.

    Raises
    ------
    ValueError
        On a value outside the ranges above or a non-finite value.
    """
    for name, value in (("mbar", mbar), ("beta", beta)):
        if not (value > 0.0 and math.isfinite(value)):
            raise ValueError(f"FNTSMC {name} must be positive and finite, got {value!r}")
    for name, value in (("k1", k1), ("k2", k2), ("tau_max", tau_max)):
        if not (value >= 0.0 and math.isfinite(value)):
            raise ValueError(f"FNTSMC {name} must be >= 0 and finite, got {value!r}")
    if not 1.0 <= gamma < 2.0:
        # gamma >= 2 would make sig(de)**(2-gamma) a discontinuous sign (or singular).
        raise ValueError(f"FNTSMC gamma must satisfy 1 <= gamma < 2, got {gamma!r}")
    if not 0.0 < p <= 1.0:
        raise ValueError(f"FNTSMC p must satisfy 0 < p <= 1, got {p!r}")
    for name, value in (("literal_eq22", literal_eq22), ("sig_tanh", use_tanh),
                        ("use_dq", use_dq)):
        if value not in (0, 1):
            raise ValueError(f"FNTSMC {name} must be 0 or 1, got {value!r}")
    bg = beta * gamma
    c_eq = bg if literal_eq22 else 1.0 / bg
    return leso_zoh_coefficients(wo, 1.0 / mbar, h) + (
        mbar, beta, gamma, 2.0 - gamma, k1, k2, p, c_eq, tau_max, int(use_tanh), int(use_dq))


def fntsmc_step(c: tuple, state, q_ref: float, dq_ref: float, ddq_ref: float, q: float,
                dq: float) -> tuple:
    """One FNTSMC-LESO sample.

    Parameters
    ----------
    c : tuple
        From :func:`fntsmc_coefficients`.
    state : sequence
        ``()`` before the first sample, else the LESO prediction returned by the previous
        call (rad, rad/s, rad/s2).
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
        LESO prediction for the next sample.
    z : tuple
        Current estimate ``(q_hat, dq_hat, x3_hat)`` (rad, rad/s, rad/s2).
    s : float
        Sliding variable of this sample (rad).
    """
    (h, half_h2, g1, g2, l1, l2, l3,
     mbar, beta, gamma, gamma_eq, k1, k2, p, c_eq, tau_max, use_tanh, use_dq) = c
    zb1, zb2, zb3 = state if state else leso_initial(q)
    innovation = q - zb1
    z1 = zb1 + l1 * innovation
    z2 = zb2 + l2 * innovation
    z3 = zb3 + l3 * innovation
    e = q_ref - q
    de = dq_ref - (dq if use_dq else z2)
    if use_tanh:
        s = e + beta * abs(de) ** gamma * math.tanh(de)
        u = (mbar * (ddq_ref - z3 + c_eq * abs(de) ** gamma_eq * math.tanh(de))
             + k1 * s + k2 * abs(s) ** p * math.tanh(s))
    else:
        # Inlined sig(): this runs every step of every simulation.
        s = e + beta * math.copysign(abs(de) ** gamma, de)
        u = (mbar * (ddq_ref - z3 + c_eq * math.copysign(abs(de) ** gamma_eq, de))
             + k1 * s + k2 * math.copysign(abs(s) ** p, s))
    if u > tau_max:
        u = tau_max
    elif u < -tau_max:
        u = -tau_max
    zbar = (z1 + h * z2 + half_h2 * z3 + g1 * u, z2 + h * z3 + g2 * u, z3)
    return u, zbar, (z1, z2, z3), s
