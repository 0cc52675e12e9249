"""The joint loops in theory: the cable arm linearized at a hold under PID or LADRC, sampled.

What :mod:`.measure` measures through the FMUs, computed from the models' own code
(``cam_cosim_fmus.models``; no number copied):

* the plant: eq. (11)-(12) (:mod:`cam_cosim_fmus.models.cable_manipulator`) linearized at the
  rest state of the hold, ``x0 = equilibrium_state(q0)`` with ``u0 = G(q0)``, by central
  differences of its own ``derivatives``; input the torque ``v`` the motors receive (the
  saturated ``u`` less ``tau_m``), output the link angles ``q``; sampled with a zero-order
  hold at the arm's step ``h`` (the FMU holds its inputs over a step; its RK4 at one
  substep per 0.1 ms step is exact to far below the tolerances here);
* the controller as the FMU discretizes it at the same ``h`` (the coefficients of
  :func:`~cam_cosim_fmus.models.pid.pid_coefficients` and
  :func:`~cam_cosim_fmus.models.ladrc.ladrc_coefficients`), from ``q`` to ``u``, the
  references held (their deviations are 0 at a hold);
* the master's Jacobi step: the plant receives at step ``k`` the torque the controller
  computed at ``k - 1`` (``z^-1``).

Joint ``i``'s loop is broken at ``v_i`` with the other joint's loop closed:
``L_i = -K_i z^-1 P_ii^cl``, ``P^cl`` the plant with the other loop closed. Signs as in
:mod:`.response` (negative feedback, ``L = -1`` at the edge).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from scipy.linalg import expm

from cam_cosim_fmus.models import cable_manipulator as arm
from cam_cosim_fmus.models import ladrc as ladrc_model
from cam_cosim_fmus.models import pid as pid_model

from .response import loop_margins

__all__ = ["arm_linearization", "pid_controller", "ladrc_controller", "joint_loops",
           "analytic_margins"]


def arm_linearization(p: arm.ArmParameters, q1: float, q2: float, eps: float = 1e-6):
    """``(A, B, C)`` of eq. (11)-(12) linearized at rest at ``(q1, q2)`` (rad).

    State ``x - x0`` (8, as :func:`arm.derivatives`), input ``v - u0`` (2, N.m: the torques
    the motors receive, ``u0 = G(q0)``), output the link angles (2, rad).
    """
    x0 = np.array(arm.equilibrium_state(q1, q2, p))
    u0 = np.array(arm.gravity_vector((q1, q2), p))
    f = lambda x, v: np.array(arm.derivatives(tuple(x), (0.0, 0.0), (0.0, 0.0), p,
                                              tau_m=tuple(-v)))
    a = np.zeros((8, 8))
    b = np.zeros((8, 2))
    for i in range(8):
        dx = np.zeros(8)
        dx[i] = eps
        a[:, i] = (f(x0 + dx, u0) - f(x0 - dx, u0)) / (2.0 * eps)
    for i in range(2):
        dv = np.zeros(2)
        dv[i] = eps
        b[:, i] = (f(x0, u0 + dv) - f(x0, u0 - dv)) / (2.0 * eps)
    c = np.zeros((2, 8))
    c[0, 0] = c[1, 1] = 1.0
    return a, b, c


def _zoh(a, b, h):
    """Exact zero-order-hold sampling of ``dx/dt = A x + B v`` over ``h``."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a * h, b * h
    e = expm(big)
    return e[:n, :n], e[:n, n:]


def pid_controller(params: Mapping[str, float], h: float):
    """``K(z)`` of the PID FMU from ``q`` to ``u`` as a callable of ``z`` (the references
    held; derivative from the filtered ``q``, ``use_dq = 0``)."""
    kp, ki_h, kd, fa, fb, _tau_max, _kff, use_dq = pid_model.pid_coefficients(
        params.get("kp", 10.0), params.get("ki", 5.0), params.get("kd", 0.6),
        params.get("tf", 0.005), params.get("tau_max", 5.0), params.get("kff", 0.0),
        int(params.get("use_dq", 0)), h)
    if use_dq:
        raise ValueError("the analytic PID takes the rate from the filtered angle (use_dq = 0)")
    # e = -q: u = -(kp + ki h / (z - 1) + kd fb (z - 1) / (z - fa)) q
    return lambda z: -(kp + ki_h / (z - 1.0) + kd * fb * (z - 1.0) / (z - fa))


def ladrc_controller(params: Mapping[str, float], h: float):
    """``K(z)`` of the LADRC FMU from ``q`` to ``u``: the ZOH current observer corrected with
    ``q_k``, the law from the corrected estimate, the prediction with that ``u``."""
    c = ladrc_model.ladrc_coefficients(params["b0"], params["wc"], params["wo"],
                                       params.get("tau_max", 5.0), h)
    hh, half_h2, g1, g2, l1, l2, l3, kp, kd, inv_b0, _ = c
    phi = np.array([[1.0, hh, half_h2], [0.0, 1.0, hh], [0.0, 0.0, 1.0]])
    gamma = np.array([g1, g2, 0.0])
    lc = np.array([l1, l2, l3])
    m = np.eye(3) - np.outer(lc, [1.0, 0.0, 0.0])
    k = np.array([kp, kd, 1.0]) * inv_b0
    cc, dc = -k @ m, -k @ lc
    ac = phi @ m + np.outer(gamma, cc)
    bc = phi @ lc + gamma * dc
    eye = np.eye(3)
    return lambda z: dc + cc @ np.linalg.solve(z * eye - ac, bc)


_CONTROLLERS = {"pid": pid_controller, "ladrc": ladrc_controller}


def joint_loops(p: arm.ArmParameters, hold: tuple[float, float], controllers, h: float,
                frequencies_hz: np.ndarray) -> list[np.ndarray]:
    """``[L_1, L_2]`` at ``frequencies_hz``: each joint's loop with the other closed.

    Parameters
    ----------
    p : ArmParameters
    hold : (float, float)
        The link angles held (rad).
    controllers : (callable, callable)
        ``K_i(z)`` from ``q_i`` to ``u_i`` (:func:`pid_controller`, :func:`ladrc_controller`).
    h : float
        Sample time (s): the arm's and the controllers' step.
    frequencies_hz : numpy.ndarray
    """
    a, b, c = arm_linearization(p, *hold)
    ad, bd = _zoh(a, b, h)
    eye = np.eye(len(ad))
    out = [np.zeros(len(frequencies_hz), complex) for _ in range(2)]
    for n, f in enumerate(frequencies_hz):
        z = np.exp(2j * math.pi * f * h)
        plant = c @ np.linalg.solve(z * eye - ad, bd)          # 2x2, q from v
        g = [controllers[i](z) / z for i in range(2)]         # v_i = g_i q_i (delay)
        for i in range(2):
            o = 1 - i
            closed = plant[i, i] + plant[i, o] * g[o] * plant[o, i] / (1.0 - g[o] * plant[o, o])
            out[i][n] = -g[i] * closed
    return out


def analytic_margins(p: arm.ArmParameters, hold: tuple[float, float], kinds, params, h: float,
                     points: int = 4000):
    """Each joint's margins from :func:`joint_loops` on a dense log grid (0.05 Hz to 0.9
    Nyquist), by python-control's :func:`control.margin`, and the sensitivity peak.

    Parameters
    ----------
    kinds : (str, str)
        ``"pid"`` or ``"ladrc"`` per joint.
    params : (mapping, mapping)
        Each controller's parameters (the FMU's names).

    Returns
    -------
    list of Margins
    """
    controllers = [_CONTROLLERS[k](prm, h) for k, prm in zip(kinds, params)]
    freqs = np.geomspace(0.05, 0.45 / h, points)
    return [loop_margins(freqs, loop) for loop in joint_loops(p, hold, controllers, h, freqs)]


def _values(resolved, instance: str, overrides: Mapping[str, object]) -> dict:
    """An instance's parameters as its runs get them: the FMU's start values, the
    scenario's, the point's."""
    out = {v.name: v.start for v in resolved.index.of(instance).values()
           if v.causality == "parameter" and isinstance(v.start, (int, float))}
    out.update({sv.variable.name: sv.value for sv in resolved.start_values.get(instance, ())})
    out.update({k.partition(".")[2]: v for k, v in overrides.items()
                if k.partition(".")[0] == instance})
    return out


def scenario_margins(resolved, overrides: Mapping[str, object], arm_instance: str = "arm",
                     controllers=("ctrl1", "ctrl2"), points: int = 4000):
    """:func:`analytic_margins` of a resolved Case B-like system at one operating point:
    the arm's parameters and hold (``q1_0``, ``q2_0``) and the controllers' gains as the
    runs would set them, the arm's step as the sample time.

    Raises
    ------
    ValueError
        If a controller is neither PID nor LADRC, or the arm is rigid or on a moving base.
    """
    a = _values(resolved, arm_instance, overrides)
    if a.get("rigid", 0) or a.get("coupled", 0):
        raise ValueError("the analytic loop is the cable arm on a fixed base")
    names = [f.name for f in arm.ArmParameters.__dataclass_fields__.values()
             if f.init and f.name != "rigid"]
    p = arm.ArmParameters(**{n: float(a[n]) for n in names if n in a})
    kinds = []
    for c in controllers:
        fmu = resolved.system.instances[c].fmu.rpartition(":")[2]
        if fmu not in _CONTROLLERS:
            raise ValueError(f"{c} is {fmu!r}: the analytic loop knows PID and LADRC")
        kinds.append(fmu)
    rate = resolved.rates[list(resolved.names).index(arm_instance)]
    h = resolved.system.simulation.step * rate
    for c in controllers:
        if resolved.rates[list(resolved.names).index(c)] != rate:
            raise ValueError("the analytic loop samples the controllers at the arm's step")
    return analytic_margins(p, (float(a.get("q1_0", 0.0)), float(a.get("q2_0", 0.0))),
                            kinds, [_values(resolved, c, overrides) for c in controllers],
                            h, points)
