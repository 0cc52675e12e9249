"""Cascaded PID autopilot for the quadrotor: position (outer) and attitude (inner) loops.

Frames and signs are those of :mod:`.quadrotor` (inertial z up; body x forward, y left,
z up; ZYX Euler angles). Each call of :func:`autopilot_step` is one controller sample:

1. Position loop, per inertial axis, a PID with the derivative taken on the measured
   velocity (no derivative kick) and the reference's vertical rate and acceleration as
   feedforward::

       a_x = kp_x e_x + ki_x int(e_x) - kd_x vx
       a_y = kp_y e_y + ki_y int(e_y) - kd_y vy
       a_z = az_ref + kp_z e_z + ki_z int(e_z) + kd_z (vz_ref - vz)

   (m/s^2), ``e = ref - measured``.
2. Desired thrust direction ``(a_x, a_y, g + a_z)``: its horizontal part is limited so that
   the tilt stays within ``tilt_max``; rotated into the yaw frame it gives
   ``theta_d = atan2(a_xb, g + a_z)`` and ``phi_d = atan2(-a_yb, sqrt(a_xb^2 + (g + a_z)^2))``
   (exact inverse of the thrust direction of eq. 7). The thrust is
   ``U1 = m_est (g + a_z) / (cos phi cos theta)`` with the measured angles, so the vertical
   component does what the z loop asks.
3. Attitude loop, per axis, a PID on the Euler angle error with the derivative on the body
   rate, giving an angular acceleration (rad/s^2) that is scaled by the inertia estimate
   and corrected for the gyroscopic term ``w x I w``::

       U2 = Ixx_est (kp_phi e_phi + ki_phi int(e_phi) - kd_phi wx) - (Iyy - Izz) wy wz

   and likewise for pitch and yaw (yaw error wrapped to ``[-pi, pi)``). Treating Euler
   angle errors as body-axis errors is a near-hover approximation.
4. Rotor speeds from :func:`.quadrotor.inverse_mixer` (eq. 8 inverted, with saturation).

Integrators use the sample's error times the step (forward Euler) and are clamped so that
their contribution stays within ``a_int_max`` (position) and ``alpha_int_max`` (attitude).

Below ``z_landed`` the vehicle counts as landed (a land detector's job on a real autopilot):
the integrators are frozen, a level attitude is commanded and the yaw error is ignored, since
the ground holds the attitude and any integrated error would only wind up; only the
altitude loop acts, so that the vehicle lifts off when the reference climbs.

Gains are per unit mass or inertia: position ``kp`` (1/s^2), ``ki`` (1/s^3), ``kd`` (1/s); attitude
the same units on angles. The paper's Table 3 gains (``P_z = 320, D_z = 0.001``, ...) are not
used: read as force or torque gains they leave every loop with almost no damping and the
cascade unstable on this airframe (``docs/models.md`` has the measurements).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Tuple

from .quadrotor import AIRFRAME_MASS, ARM_PAYLOAD_MASS, inverse_mixer, mixer_invertible

__all__ = ["AutopilotParameters", "DEFAULT_AUTOPILOT", "AutopilotState", "INITIAL_STATE",
           "autopilot_step", "wrap_angle"]

#: Controller state: integrals of the errors in x, y, z (m.s) and phi, theta, psi (rad.s).
AutopilotState = Tuple[float, float, float, float, float, float]
INITIAL_STATE: AutopilotState = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AutopilotParameters:
    """Gains and model estimates of the autopilot.

    Defaults place the roll/pitch loop poles near 17 rad/s (damping 0.86) with a 2 rad/s
    integrator pole, allowing for the rotors' 0.02 s lag and one sample of delay; the
    position loops are about five times slower. Model estimates default to the plant's
    documented values (:mod:`.quadrotor`).

    Attributes
    ----------
    kp_x, ki_x, kd_x, kp_y, ki_y, kd_y, kp_z, ki_z, kd_z : float
        Position loop gains (1/s^2, 1/s^3, 1/s).
    kp_phi, ki_phi, kd_phi, kp_theta, ki_theta, kd_theta, kp_psi, ki_psi, kd_psi : float
        Attitude loop gains (1/s^2, 1/s^3, 1/s).
    m_est : float
        Mass estimate (kg), for the hover thrust feedforward.
    Ixx_est, Iyy_est, Izz_est : float
        Inertia estimates (kg.m^2).
    k_t, k_m, l : float
        Mixer constants assumed (N.s^2/rad^2, N.m.s^2/rad^2, m).
    w_min, w_max : float
        Rotor speed command limits (rad/s).
    g : float
        Gravitational acceleration (m/s^2).
    tilt_max : float
        Largest commanded tilt of the thrust from vertical (rad), in ``(0, pi/2)``.
    a_int_max : float
        Bound on each position integrator's contribution (m/s^2).
    alpha_int_max : float
        Bound on each attitude integrator's contribution (rad/s^2).
    z_landed : float
        Altitude (m) below which the vehicle counts as landed (see the module docstring).
    """

    kp_x: float = 5.0
    ki_x: float = 2.0
    kd_x: float = 4.0
    kp_y: float = 5.0
    ki_y: float = 2.0
    kd_y: float = 4.0
    kp_z: float = 12.0
    ki_z: float = 8.0
    kd_z: float = 6.0
    kp_phi: float = 132.0
    ki_phi: float = 200.0
    kd_phi: float = 18.0
    kp_theta: float = 132.0
    ki_theta: float = 200.0
    kd_theta: float = 18.0
    kp_psi: float = 19.6
    ki_psi: float = 8.0
    kd_psi: float = 7.7
    m_est: float = AIRFRAME_MASS + ARM_PAYLOAD_MASS
    Ixx_est: float = 0.029125
    Iyy_est: float = 0.029125
    Izz_est: float = 0.055225
    k_t: float = 5.84e-6
    k_m: float = 0.06 * 5.84e-6
    l: float = 0.25
    w_min: float = 0.0
    w_max: float = 1100.0
    g: float = 9.81
    tilt_max: float = 0.35
    a_int_max: float = 3.0
    alpha_int_max: float = 20.0
    z_landed: float = 0.02

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"autopilot parameter {f.name} = {v!r} is not a finite number")
            if f.name.startswith("k") and f.name[1] in "pid" and v < 0.0:
                raise ValueError(f"autopilot gain {f.name} must be >= 0, got {v!r}")
        for name in ("m_est", "Ixx_est", "Iyy_est", "Izz_est", "k_t", "k_m", "l", "w_max"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"autopilot parameter {name} must be > 0")
        if not mixer_invertible(self.k_t, self.l):
            raise ValueError(f"autopilot parameters k_t = {self.k_t!r} and l = {self.l!r} "
                             "are too small: the inverse mixer divides by sqrt(1/2) k_t l, "
                             "which is 0")
        if not 0.0 < self.tilt_max < 0.5 * math.pi:
            raise ValueError("tilt_max must lie in (0, pi/2)")
        if self.w_min < 0.0 or self.w_min > self.w_max:
            raise ValueError("need 0 <= w_min <= w_max")
        if min(self.a_int_max, self.alpha_int_max, self.g, self.z_landed) < 0.0:
            raise ValueError("a_int_max, alpha_int_max, g and z_landed must be >= 0")


#: The documented default parameter set.
DEFAULT_AUTOPILOT = AutopilotParameters()


def wrap_angle(a: float) -> float:
    """Angle wrapped to ``[-pi, pi)`` (rad).

    Parameters
    ----------
    a : float
        Angle (rad).

    Returns
    -------
    float
    """
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _integrate(i: float, e: float, h: float, ki: float, limit: float) -> float:
    i += e * h
    if ki > 0.0:
        bound = limit / ki
        i = bound if i > bound else (-bound if i < -bound else i)
    return i


def autopilot_step(state: AutopilotState, ref, meas, h: float,
                   p: AutopilotParameters = DEFAULT_AUTOPILOT):
    """One autopilot sample: integrate the errors over ``h`` and compute rotor commands.

    Parameters
    ----------
    state : tuple of 6 float
        Error integrals ``(x, y, z, phi, theta, psi)`` (m.s, rad.s).
    ref : sequence of 6 float
        ``(x_ref, y_ref, z_ref, psi_ref, vz_ref, az_ref)`` (m, rad, m/s, m/s^2).
    meas : sequence of 12 float
        ``(x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz)`` (m, m/s, rad, rad/s).
    h : float
        Sample time (s) over which the current errors are integrated; 0 computes the
        command without integrating (initialization).
    p : AutopilotParameters
        Parameters.

    Returns
    -------
    state : tuple of 6 float
        Updated integrals.
    w : tuple of 4 float
        Rotor speed commands (rad/s).
    info : tuple of 6 float
        ``(U1, U2, U3, U4, phi_d, theta_d)``: commanded thrust (N), torques (N.m) and the
        attitude set-points (rad).
    """
    x_ref, y_ref, z_ref, psi_ref, vz_ref, az_ref = ref
    x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz = meas
    ix, iy, iz, iphi, itheta, ipsi = state
    g = p.g

    landed = z < p.z_landed
    hi = 0.0 if landed else h
    ex, ey, ez = x_ref - x, y_ref - y, z_ref - z
    ix = _integrate(ix, ex, hi, p.ki_x, p.a_int_max)
    iy = _integrate(iy, ey, hi, p.ki_y, p.a_int_max)
    iz = _integrate(iz, ez, hi, p.ki_z, p.a_int_max)
    if landed:
        ax = ay = 0.0
    else:
        ax = p.kp_x * ex + p.ki_x * ix - p.kd_x * vx
        ay = p.kp_y * ey + p.ki_y * iy - p.kd_y * vy
    az = az_ref + p.kp_z * ez + p.ki_z * iz + p.kd_z * (vz_ref - vz)

    # Never ask for less than 10 % of g upwards: the thrust cannot pull down, and the tilt
    # limit below needs a positive vertical component.
    gz = max(g + az, 0.1 * g)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    axb = cpsi * ax + spsi * ay
    ayb = -spsi * ax + cpsi * ay
    # sqrt(a*a + b*b), not math.hypot: CPython's hypot is its own algorithm (not libm's), which
    # the native twin could not reproduce bit for bit.
    ah = math.sqrt(axb * axb + ayb * ayb)
    ah_max = gz * math.tan(p.tilt_max)
    if ah > ah_max:
        axb *= ah_max / ah
        ayb *= ah_max / ah
    theta_d = math.atan2(axb, gz)
    phi_d = math.atan2(-ayb, math.sqrt(axb * axb + gz * gz))

    tilt = math.cos(phi) * math.cos(theta)
    tilt_floor = math.cos(p.tilt_max) ** 2
    U1 = p.m_est * gz / (tilt if tilt > tilt_floor else tilt_floor)

    ephi = phi_d - phi
    etheta = theta_d - theta
    epsi = 0.0 if landed else wrap_angle(psi_ref - psi)
    iphi = _integrate(iphi, ephi, hi, p.ki_phi, p.alpha_int_max)
    itheta = _integrate(itheta, etheta, hi, p.ki_theta, p.alpha_int_max)
    ipsi = _integrate(ipsi, epsi, hi, p.ki_psi, p.alpha_int_max)
    Ixx, Iyy, Izz = p.Ixx_est, p.Iyy_est, p.Izz_est
    U2 = Ixx * (p.kp_phi * ephi + p.ki_phi * iphi - p.kd_phi * wx) - (Iyy - Izz) * wy * wz
    U3 = Iyy * (p.kp_theta * etheta + p.ki_theta * itheta - p.kd_theta * wy) \
        - (Izz - Ixx) * wx * wz
    U4 = Izz * (p.kp_psi * epsi + p.ki_psi * ipsi - p.kd_psi * wz) - (Ixx - Iyy) * wx * wy

    w = inverse_mixer(U1, U2, U3, U4, p.k_t, p.k_m, p.l, p.w_min, p.w_max)
    return (ix, iy, iz, iphi, itheta, ipsi), w, (U1, U2, U3, U4, phi_d, theta_d)
