"""Third-order linear extended state observer (LESO) for one joint, discretised exactly.

Model of a joint, paper eq. (15)-(17)::

    ddq = b0 * u + f,      y = q

with ``q`` the joint angle (rad), ``u`` the applied torque (N.m), ``b0`` the input gain
(rad/(N.m.s2); ``b0 = 1/M̄`` for the FNTSMC, a tuning parameter for the LADRC) and ``f``
(rad/s2) the *total disturbance*: everything in the joint acceleration that ``b0*u`` does not
explain. For the paper's plant (14), ``f = -N/M̄`` (the paper's ``x3``). The observer state is
``z = (z1, z2, z3)``, estimating ``(q, dq, f)`` in (rad, rad/s, rad/s2).

Continuous observer, eq. (18)-(19), with Gao's bandwidth parameterisation: gain
``L = (3*wo, 3*wo**2, wo**3)`` puts the three error poles at ``s = -wo``.

Discretisation (what the controllers use): the zero-order-hold *current observer* of
Miklosovic, Radke & Gao (2006). The discrete model of the chain (u held over the step,
f modelled as constant over the step) is exact::

    Phi   = [[1, h, h**2/2], [0, 1, h], [0, 0, 1]]
    Gamma = b0 * [h**2/2, h, 0]

and each sample is processed in two stages:

* correction with the measurement of the current step: ``z_k = zbar_k + Lc*(y_k - zbar1_k)``;
* prediction to the next sample with the (saturated) torque actually applied:
  ``zbar_{k+1} = Phi z_k + Gamma u_k``.

``Lc = (1 - beta**3, 1.5*(1 - beta)**2*(1 + beta)/h, (1 - beta)**3/h**2)`` with
``beta = exp(-wo*h)`` places all three eigenvalues of the error matrix ``(I - Lc C) Phi`` at
``z = exp(-wo*h)``, the exact image of the continuous poles, for every ``wo*h`` (stable and
accurate at ``wo = 1000 rad/s``, ``h = 1 ms`` and beyond). The correction uses the
measurement of the current sample, so the control computed from ``z_k`` has no extra
one-sample delay.

The forward-Euler discretisation of (18) is provided only for comparison: its error poles
are at ``1 - wo*h`` (not ``exp(-wo*h)``), so it is inaccurate as soon as ``wo*h`` is not
small and unstable for ``wo*h > 2``.

Coefficient tuples are plain tuples for speed (these functions run every 1 ms of every
co-simulation); their layout is documented in :func:`leso_zoh_coefficients`.
"""

from __future__ import annotations

import math

__all__ = [
    "leso_continuous_gains",
    "leso_zoh_coefficients",
    "leso_initial",
    "leso_correct",
    "leso_predict",
    "leso_zoh_error_matrix",
    "leso_euler_step",
    "leso_euler_error_matrix",
    "leso_disturbance_transfer",
]


def leso_continuous_gains(wo: float) -> tuple:
    """Observer gain of the continuous LESO, eq. (19) (Gao's bandwidth parameterisation).

    Parameters
    ----------
    wo : float
        Observer bandwidth (rad/s), > 0.

    Returns
    -------
    tuple of float
        ``(3*wo, 3*wo**2, wo**3)`` in (1/s, 1/s2, 1/s3): the error dynamics
        ``s**3 + 3 wo s**2 + 3 wo**2 s + wo**3 = (s + wo)**3``.
    """
    return (3.0 * wo, 3.0 * wo * wo, wo * wo * wo)


def leso_zoh_coefficients(wo: float, b0: float, h: float) -> tuple:
    """Coefficients of the zero-order-hold current observer.

    Parameters
    ----------
    wo : float
        Observer bandwidth (rad/s), > 0; the discrete error poles are at ``exp(-wo*h)``.
    b0 : float
        Input gain (rad/(N.m.s2)): ``ddq = b0*u + f``.
    h : float
        Sample time (s), > 0.

    Returns
    -------
    tuple of float
        ``(h, h**2/2, b0*h**2/2, b0*h, l1, l2, l3)``: the entries of ``Phi`` and ``Gamma``
        followed by the current-estimator gain ``Lc`` (1, 1/s, 1/s2).

    Raises
    ------
    ValueError
        If ``wo`` or ``h`` is not positive and finite, or ``b0`` is not finite.
    """
    if not (wo > 0.0 and math.isfinite(wo)):
        raise ValueError(f"LESO bandwidth wo must be positive and finite, got {wo!r}")
    if not (h > 0.0 and math.isfinite(h)):
        raise ValueError(f"LESO sample time h must be positive and finite, got {h!r}")
    if not math.isfinite(b0):
        raise ValueError(f"LESO input gain b0 must be finite, got {b0!r}")
    beta = math.exp(-wo * h)
    one_m = 1.0 - beta
    l1 = 1.0 - beta * beta * beta
    l2 = 1.5 * one_m * one_m * (1.0 + beta) / h
    l3 = one_m * one_m * one_m / (h * h)
    half_h2 = 0.5 * h * h
    return (h, half_h2, b0 * half_h2, b0 * h, l1, l2, l3)


def leso_initial(q0: float) -> tuple:
    """Initial prediction ``zbar_0`` from the first measured angle.

    Starting the angle estimate at the measurement (and rate and disturbance at zero)
    avoids the large transient ("peaking") a zero-initialised high-bandwidth observer
    produces when the joint does not start at zero.

    Parameters
    ----------
    q0 : float
        First measured joint angle (rad).

    Returns
    -------
    tuple of float
        ``(q0, 0.0, 0.0)`` in (rad, rad/s, rad/s2).
    """
    return (q0, 0.0, 0.0)


def leso_correct(c: tuple, zbar, y: float) -> tuple:
    """Correction stage: fold the current measurement into the prediction.

    Parameters
    ----------
    c : tuple
        From :func:`leso_zoh_coefficients`.
    zbar : sequence of 3 float
        Prediction for this sample (rad, rad/s, rad/s2).
    y : float
        Measured joint angle at this sample (rad).

    Returns
    -------
    tuple of float
        Current estimate ``z_k = zbar_k + Lc*(y - zbar1_k)``.
    """
    zb1, zb2, zb3 = zbar
    innovation = y - zb1
    return (zb1 + c[4] * innovation, zb2 + c[5] * innovation, zb3 + c[6] * innovation)


def leso_predict(c: tuple, z, u: float) -> tuple:
    """Prediction stage: propagate the estimate over one sample with the applied torque.

    Parameters
    ----------
    c : tuple
        From :func:`leso_zoh_coefficients`.
    z : sequence of 3 float
        Current estimate (rad, rad/s, rad/s2).
    u : float
        Torque applied over the sample (N.m); pass the *saturated* value.

    Returns
    -------
    tuple of float
        ``zbar_{k+1} = Phi z_k + Gamma u``.
    """
    z1, z2, z3 = z
    h, half_h2, g1, g2 = c[0], c[1], c[2], c[3]
    return (z1 + h * z2 + half_h2 * z3 + g1 * u, z2 + h * z3 + g2 * u, z3)


def leso_zoh_error_matrix(wo: float, h: float) -> tuple:
    """Estimation-error transition matrix ``(I - Lc C) Phi`` of the current observer.

    For a plant that matches the model exactly (constant ``f``), the error of the
    current estimate evolves as ``err_{k+1} = M err_k``; its eigenvalues are the discrete
    observer poles, all at ``exp(-wo*h)``.

    Parameters
    ----------
    wo : float
        Observer bandwidth (rad/s).
    h : float
        Sample time (s).

    Returns
    -------
    tuple of 3 tuples of float
        The matrix, row by row.
    """
    _, half_h2, _, _, l1, l2, l3 = leso_zoh_coefficients(wo, 0.0, h)
    row0 = (1.0, h, half_h2)  # first row of Phi; C Phi = row0 because C = (1, 0, 0)
    return (tuple((1.0 - l1) * a for a in row0),
            tuple(a - l2 * b for a, b in zip((0.0, 1.0, h), row0)),
            tuple(a - l3 * b for a, b in zip((0.0, 0.0, 1.0), row0)))


def leso_euler_step(wo: float, b0: float, h: float, z, y: float, u: float) -> tuple:
    """One forward-Euler step of the continuous LESO (18) -- for comparison only.

    Parameters
    ----------
    wo : float
        Observer bandwidth (rad/s).
    b0 : float
        Input gain (rad/(N.m.s2)).
    h : float
        Step (s).
    z : sequence of 3 float
        Estimate at the start of the step (rad, rad/s, rad/s2).
    y : float
        Measured angle at the start of the step (rad).
    u : float
        Torque over the step (N.m).

    Returns
    -------
    tuple of float
        Estimate at the end of the step. Error poles at ``1 - wo*h``: unstable for
        ``wo*h > 2``.
    """
    l1, l2, l3 = leso_continuous_gains(wo)
    z1, z2, z3 = z
    innovation = y - z1
    return (z1 + h * (z2 + l1 * innovation),
            z2 + h * (z3 + b0 * u + l2 * innovation),
            z3 + h * l3 * innovation)


def leso_euler_error_matrix(wo: float, h: float) -> tuple:
    """Error transition matrix ``I + h (A - L C)`` of the forward-Euler LESO.

    Parameters
    ----------
    wo : float
        Observer bandwidth (rad/s).
    h : float
        Step (s).

    Returns
    -------
    tuple of 3 tuples of float
        The matrix, row by row; its eigenvalues are all ``1 - wo*h``.
    """
    l1, l2, l3 = leso_continuous_gains(wo)
    return ((1.0 - h * l1, h, 0.0),
            (-h * l2, 1.0, h),
            (-h * l3, 0.0, 1.0))


def leso_disturbance_transfer(wo: float, omega: float) -> complex:
    """Frequency response from the total disturbance ``f`` to its estimate ``z3``.

    For the continuous LESO with Gao's gains, ``Z3(s)/F(s) = wo**3/(s + wo)**3``; the
    estimation error of a sinusoid ``f`` of frequency ``omega`` therefore has amplitude
    ``|1 - G(j omega)|`` times that of ``f`` (about ``3*omega/wo`` for ``omega << wo``).
    The discrete observer follows it closely while ``omega*h << 1``.

    Parameters
    ----------
    wo : float
        Observer bandwidth (rad/s).
    omega : float
        Disturbance frequency (rad/s).

    Returns
    -------
    complex
        ``G(j omega)``.
    """
    return wo ** 3 / (1j * omega + wo) ** 3
