"""Quadrotor plant: 6-DOF rigid body with an X rotor mixer, paper eq. (1)-(10).

Conventions
-----------
* Inertial frame {I}: z up (gravity along -z), x and y horizontal. Body frame {B}: x
  forward, y left, z up along the thrust, origin at the centre of mass.
* Attitude: Z-Y-X Euler angles, ``R_IB = Rz(psi) Ry(theta) Rx(phi)`` (paper eq. 7). With
  z up, positive ``theta`` tilts the thrust towards +x and positive ``phi`` towards -y.
* Body rates ``(wx, wy, wz)`` (rad/s) are the body-axis components of the angular velocity.
  The Euler angle rates follow from the ZYX kinematics
  ``dphi = wx + (wy sin phi + wz cos phi) tan theta``, ``dtheta = wy cos phi - wz sin phi``,
  ``dpsi = (wy sin phi + wz cos phi) / cos theta`` (singular at ``theta = +-pi/2``).
* Rotors (paper eq. 8, X configuration with arms at 45 degrees from body x): rotor 1 rear
  left, 2 rear right, 3 front right, 4 front left; 1 and 3 spin counter-clockwise and 2 and
  4 clockwise seen from above. Then ``U2 = (sqrt2/2) k_t l (w1^2 - w2^2 - w3^2 + w4^2)`` is the
  roll torque, ``U3 = (sqrt2/2) k_t l (w1^2 + w2^2 - w3^2 - w4^2)`` the pitch torque (rear
  rotors faster: nose down, positive about +y) and ``U4 = k_m (-w1^2 + w2^2 - w3^2 + w4^2)``
  the yaw torque (the clockwise rotors' drag turns the body counter-clockwise, +z).

Dynamics
--------
``m dv/dt = R_IB (0, 0, U1) - m g e_z + f_ext`` (inertial) and the full Euler equations
``I dw/dt = tau - w x (I w)`` with ``I = diag(Ixx, Iyy, Izz)`` and
``tau = (U2, U3, U4) + m_ext`` (body). The paper's eq. (10) writes the angular part with
Euler-angle rates in place of body rates (``ddphi = ((Iyy - Izz) dpsi dtheta + U2) / Ixx``);
that is its small-angle form and agrees with this model to first order near hover.

Rotor speeds follow their commands through an optional first-order lag
``tau_rotor dw_i/dt = sat(w_cmd_i) - w_i`` (``tau_rotor = 0``: ideal). Rotor gyroscopic
moments, aerodynamic drag and blade flapping are neglected, as in the paper.

Ground
------
The vehicle starts on flat ground at ``z = 0``. While it touches the ground (``z <= 0``,
``vz <= 0``) and the net vertical force is not upward, the ground carries it: all linear and
angular accelerations are zero, and after every internal step the velocities and body
rates are set to zero (inelastic, no sliding). ``z`` is clipped at 0 and a downward ``vz``
at the ground is removed (landing without bounce).

State ``x = (x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz, w1, w2, w3, w4)``
(m, m/s, rad, rad/s, rotor speeds in rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Tuple

from .integrators import rk4_integrate

__all__ = [
    "QuadrotorParameters", "DEFAULT_QUADROTOR", "ARM_PAYLOAD_MASS", "AIRFRAME_MASS",
    "mixer", "inverse_mixer", "mixer_invertible", "hover_speed", "thrust_to_weight",
    "derivatives", "step", "initial_state", "outputs",
]

State = Tuple[float, ...]

_SQRT1_2 = math.sqrt(0.5)

#: Airframe mass (kg) of the PX4 SITL / Gazebo iris model (3DR Iris).
AIRFRAME_MASS = 1.5
#: Mass (kg) the arm adds: two XM540-class servos (2 x 0.165 kg), the links (0.10 + 0.08 kg)
#: and 0.05 kg of pulleys, cables and mount.
ARM_PAYLOAD_MASS = 2 * 0.165 + 0.10 + 0.08 + 0.05


@dataclass(frozen=True)
class QuadrotorParameters:
    """Physical parameters of the quadrotor (SI units).

    Defaults: the PX4 SITL iris model (sitl_gazebo ``iris.sdf``: inertia
    ``diag(0.029125, 0.029125, 0.055225)`` kg.m^2, ``motorConstant`` 5.84e-6 N/(rad/s)^2,
    ``momentConstant`` 0.06 m so ``k_m = 0.06 k_t``, ``maxRotVelocity`` 1100 rad/s, time
    constants 0.0125 s up / 0.025 s down) with mass 1.5 kg plus the arm,
    :data:`ARM_PAYLOAD_MASS`. The iris rotors sit at (+-0.13, +-0.22) m and (+-0.13, +-0.20) m,
    0.24-0.26 m from the centre; the symmetric X of eq. (8) uses ``l`` = 0.25 m.

    Attributes
    ----------
    m : float
        Total mass (kg). When the arm's reaction force is fed into ``f_ext``, use the
        airframe mass alone (the arm's weight then arrives through ``f_ext``).
    Ixx, Iyy, Izz : float
        Principal inertias (kg.m^2).
    k_t : float
        Rotor thrust coefficient (N.s^2/rad^2): thrust ``k_t w^2``.
    k_m : float
        Rotor drag-torque coefficient (N.m.s^2/rad^2): torque ``k_m w^2``.
    l : float
        Distance from the centre of mass to each rotor (m).
    w_min, w_max : float
        Rotor speed limits (rad/s) applied to the commands.
    tau_rotor : float
        Rotor speed time constant (s); 0 makes the rotors follow their commands at once.
        Default 0.02 s, between the iris model's 0.0125 s (up) and 0.025 s (down).
    g : float
        Gravitational acceleration (m/s^2).
    h_max : float
        Largest internal RK4 step (s).
    """

    m: float = AIRFRAME_MASS + ARM_PAYLOAD_MASS
    Ixx: float = 0.029125
    Iyy: float = 0.029125
    Izz: float = 0.055225
    k_t: float = 5.84e-6
    k_m: float = 0.06 * 5.84e-6
    l: float = 0.25
    w_min: float = 0.0
    w_max: float = 1100.0
    tau_rotor: float = 0.02
    g: float = 9.81
    h_max: float = 2e-3

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"quadrotor parameter {f.name} = {v!r} is not a finite number")
        for name in ("m", "Ixx", "Iyy", "Izz", "k_t", "k_m", "l", "w_max", "h_max"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"quadrotor parameter {name} must be > 0, "
                                 f"got {getattr(self, name)!r}")
        for name in ("w_min", "tau_rotor", "g"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"quadrotor parameter {name} must be >= 0, "
                                 f"got {getattr(self, name)!r}")
        if self.w_min > self.w_max:
            raise ValueError("w_min must not exceed w_max")


#: The documented default parameter set.
DEFAULT_QUADROTOR = QuadrotorParameters()


# ---------------------------------------------------------------------------- mixer
def mixer(w1: float, w2: float, w3: float, w4: float, k_t: float, k_m: float, l: float):
    """Thrust and body torques from rotor speeds, paper eq. (8).

    Parameters
    ----------
    w1, w2, w3, w4 : float
        Rotor speeds (rad/s); only their squares matter.
    k_t : float
        Thrust coefficient (N.s^2/rad^2).
    k_m : float
        Drag-torque coefficient (N.m.s^2/rad^2).
    l : float
        Rotor distance from the centre of mass (m).

    Returns
    -------
    (U1, U2, U3, U4) : tuple of float
        Total thrust (N) along body +z; roll, pitch, yaw torques (N.m) about body x, y, z.
    """
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    b = _SQRT1_2 * k_t * l
    return (k_t * (s1 + s2 + s3 + s4), b * (s1 - s2 - s3 + s4),
            b * (s1 + s2 - s3 - s4), k_m * (-s1 + s2 - s3 + s4))


def mixer_invertible(k_t: float, l: float) -> bool:
    """Whether :func:`inverse_mixer` can divide by ``sqrt(1/2) k_t l`` (not 0: two tiny
    positive constants can multiply to 0, and Python then raises where C gives inf)."""
    return _SQRT1_2 * k_t * l != 0.0


def inverse_mixer(U1: float, U2: float, U3: float, U4: float, k_t: float, k_m: float,
                  l: float, w_min: float, w_max: float):
    """Rotor speeds that produce ``(U1, U2, U3, U4)``, within ``[w_min, w_max]``.

    When every squared speed of the exact inverse of eq. (8) lies within
    ``[w_min^2, w_max^2]``, that inverse is returned. Otherwise the demands are kept in
    this order of priority (as multirotor autopilots do): roll and pitch torques first, then
    the thrust, then the yaw torque. Formally, with ``b_i`` the squared speeds for thrust,
    roll and pitch, ``y_i = -+ U4 / (4 k_m)`` the yaw part and ``c`` a collective offset, the
    result is ``b_i + c + k y_i`` with ``k`` in ``[0, 1]``, choosing among the feasible
    ``(c, k)`` the smallest ``|c|`` and, for it, the largest ``k``. If no ``(c, k)`` fits
    (the roll and pitch demand spans more than the speed range), the ``k`` whose span
    overshoots the range least is taken, centred in the range and clipped, so roll and
    pitch are lost too. The result varies continuously with the demands.

    Parameters
    ----------
    U1 : float
        Thrust (N).
    U2, U3, U4 : float
        Roll, pitch, yaw torques (N.m).
    k_t, k_m, l : float
        Mixer constants (N.s^2/rad^2, N.m.s^2/rad^2, m).
    w_min, w_max : float
        Rotor speed limits (rad/s).

    Returns
    -------
    (w1, w2, w3, w4) : tuple of float
        Rotor speeds (rad/s).
    """
    t = U1 / k_t
    r = U2 / (_SQRT1_2 * k_t * l)
    p = U3 / (_SQRT1_2 * k_t * l)
    y = 0.25 * U4 / k_m
    lo, hi = w_min * w_min, w_max * w_max
    # Squared speeds for thrust, roll and pitch; the yaw part adds (-y, +y, -y, +y).
    b1, b2 = 0.25 * (t + r + p), 0.25 * (t - r + p)
    b3, b4 = 0.25 * (t - r - p), 0.25 * (t + r - p)
    s = (b1 - y, b2 + y, b3 - y, b4 + y)
    if lo <= min(s) and max(s) <= hi:
        return tuple(math.sqrt(v) for v in s)
    # Feasible collective offsets for a yaw fraction k: L(k) <= c <= U(k), where rotors 1, 3
    # (yaw part -k y) and rotors 2, 4 (+k y) each contribute one line:
    #   L(k) = max(la + k y, lb - k y),  U(k) = min(ua + k y, ub - k y).
    la, lb = lo - min(b1, b3), lo - min(b2, b4)
    ua, ub = hi - max(b1, b3), hi - max(b2, b4)
    candidates = [0.0, 1.0]
    if y != 0.0:
        for num in (lb - la, ub - ua, ub - la, lb - ua):
            candidates.append(num / (2.0 * y))
        for num in (-la, lb, -ua, ub):  # low or high crossing c = 0
            candidates.append(num / y)
        for num in (-(la + ua), lb + ub):  # the mid-range offset crossing c = 0
            candidates.append(num / (2.0 * y))
    # Rank the candidates by (range overshoot, |c|, -k), comparing with a tolerance; for
    # feasible points the overshoot is 0 and c is the feasible offset closest to 0. Using
    # one ranking on both sides of the feasibility boundary keeps the result continuous.
    tol = 1e-12 * hi
    best = None
    for k in candidates:
        if not 0.0 <= k <= 1.0:
            continue
        low = max(la + k * y, lb - k * y)
        high = min(ua + k * y, ub - k * y)
        if low > high + tol:
            over, c = low - high, 0.5 * (low + high)
        else:
            over, c = 0.0, (low if low > 0.0 else (high if high < 0.0 else 0.0))
        if best is None:
            best = (over, c, k)
            continue
        b_over, b_c, b_k = best
        if over < b_over - tol:
            best = (over, c, k)
        elif over <= b_over + tol:
            if abs(c) < abs(b_c) - tol or (abs(c) <= abs(b_c) + tol and k > b_k):
                best = (over, c, k)
    _, c, k = best
    yk = k * y
    s = (b1 + c - yk, b2 + c + yk, b3 + c - yk, b4 + c + yk)
    # Clipping also removes rounding an ulp outside the limits (sqrt needs v >= 0).
    return tuple(math.sqrt(hi if v > hi else (lo if v < lo else v)) for v in s)


def hover_speed(p: QuadrotorParameters = DEFAULT_QUADROTOR) -> float:
    """Rotor speed (rad/s) at which the four rotors carry the weight ``m g``.

    Parameters
    ----------
    p : QuadrotorParameters
        Parameters.

    Returns
    -------
    float
        ``sqrt(m g / (4 k_t))``.
    """
    return math.sqrt(p.m * p.g / (4.0 * p.k_t))


def thrust_to_weight(p: QuadrotorParameters = DEFAULT_QUADROTOR) -> float:
    """Maximum thrust over weight, ``4 k_t w_max^2 / (m g)`` (1).

    Parameters
    ----------
    p : QuadrotorParameters
        Parameters.

    Returns
    -------
    float
    """
    return 4.0 * p.k_t * p.w_max * p.w_max / (p.m * p.g)


# ---------------------------------------------------------------------------- dynamics
def _forces(x, f_ext, p):
    """Thrust direction terms and net vertical force; shared by the derivative and ground."""
    phi, theta, psi = x[6], x[7], x[8]
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    w1, w2, w3, w4 = x[12], x[13], x[14], x[15]
    U = mixer(w1, w2, w3, w4, p.k_t, p.k_m, p.l)
    # Third column of R_IB (eq. 7): the body z axis in inertial coordinates.
    bx = cphi * sth * cpsi + sphi * spsi
    by = cphi * sth * spsi - sphi * cpsi
    bz = cphi * cth
    fz_net = bz * U[0] + f_ext[2] - p.m * p.g
    return U, bx, by, bz, fz_net, sphi, cphi, sth, cth


def _grounded(x, fz_net) -> bool:
    return x[2] <= 0.0 and x[5] <= 0.0 and fz_net <= 0.0


def derivatives(x: State, w_cmd, f_ext, m_ext, p: QuadrotorParameters = DEFAULT_QUADROTOR):
    """State derivative of the quadrotor with inputs held.

    Parameters
    ----------
    x : tuple of 16 float
        State (see module docstring).
    w_cmd : sequence of 4 float
        Rotor speed commands (rad/s), already limited to ``[w_min, w_max]``.
    f_ext : sequence of 3 float
        External force (N), inertial frame.
    m_ext : sequence of 3 float
        External torque (N.m), body frame.
    p : QuadrotorParameters
        Parameters.

    Returns
    -------
    tuple of 16 float
    """
    U, bx, by, bz, fz_net, sphi, cphi, sth, cth = _forces(x, f_ext, p)
    wx, wy, wz = x[9], x[10], x[11]
    if p.tau_rotor > 0.0:
        k = 1.0 / p.tau_rotor
        dw = ((w_cmd[0] - x[12]) * k, (w_cmd[1] - x[13]) * k,
              (w_cmd[2] - x[14]) * k, (w_cmd[3] - x[15]) * k)
    else:
        dw = (0.0, 0.0, 0.0, 0.0)
    tq = wy * sphi + wz * cphi
    euler_rates = (wx + tq * sth / cth, wy * cphi - wz * sphi, tq / cth)
    if _grounded(x, fz_net):
        return (x[3], x[4], x[5], 0.0, 0.0, 0.0) + euler_rates + (0.0, 0.0, 0.0) + dw
    im = 1.0 / p.m
    ax = (bx * U[0] + f_ext[0]) * im
    ay = (by * U[0] + f_ext[1]) * im
    az = fz_net * im
    Ixx, Iyy, Izz = p.Ixx, p.Iyy, p.Izz
    dwx = ((Iyy - Izz) * wy * wz + U[1] + m_ext[0]) / Ixx
    dwy = ((Izz - Ixx) * wx * wz + U[2] + m_ext[1]) / Iyy
    dwz = ((Ixx - Iyy) * wx * wy + U[3] + m_ext[2]) / Izz
    return (x[3], x[4], x[5], ax, ay, az) + euler_rates + (dwx, dwy, dwz) + dw


def _ground_projection(x, f_ext, p):
    z, vz = x[2], x[5]
    if z > 0.0:
        return x
    x = list(x)
    x[2] = 0.0
    if vz < 0.0:
        x[5] = 0.0
    if _grounded(x, _forces(x, f_ext, p)[4]):
        x[3] = x[4] = x[5] = 0.0
        x[9] = x[10] = x[11] = 0.0
    return tuple(x)


def _limit(w, lo, hi):
    return hi if w > hi else (lo if w < lo else w)


def step(x: State, w_cmd, f_ext, m_ext, h_comm: float,
         p: QuadrotorParameters = DEFAULT_QUADROTOR) -> State:
    """Advance the quadrotor over one communication step with inputs held (RK4).

    The step is split into ``ceil(h_comm / p.h_max)`` equal RK4 steps, each followed by the
    ground constraint.

    Parameters
    ----------
    x : tuple of 16 float
        State at the start of the step.
    w_cmd : sequence of 4 float
        Rotor speed commands (rad/s), limited here to ``[w_min, w_max]``.
    f_ext : sequence of 3 float
        External force (N), inertial frame.
    m_ext : sequence of 3 float
        External torque (N.m), body frame.
    h_comm : float
        Communication step (s).
    p : QuadrotorParameters
        Parameters.

    Returns
    -------
    tuple of 16 float
        State at the end of the step.
    """
    lo, hi = p.w_min, p.w_max
    w_cmd = (_limit(w_cmd[0], lo, hi), _limit(w_cmd[1], lo, hi),
             _limit(w_cmd[2], lo, hi), _limit(w_cmd[3], lo, hi))
    f_ext = tuple(f_ext)
    m_ext = tuple(m_ext)
    x = tuple(x)
    if p.tau_rotor == 0.0:
        x = x[:12] + w_cmd
    return rk4_integrate(lambda s: derivatives(s, w_cmd, f_ext, m_ext, p), x, h_comm,
                         p.h_max, project=lambda s: _ground_projection(s, f_ext, p))


def initial_state(x0: float = 0.0, y0: float = 0.0, z0: float = 0.0, psi0: float = 0.0,
                  w0=(0.0, 0.0, 0.0, 0.0),
                  p: QuadrotorParameters = DEFAULT_QUADROTOR) -> State:
    """Level state at rest at ``(x0, y0, z0)`` with heading ``psi0`` and rotor speeds ``w0``.

    Parameters
    ----------
    x0, y0, z0 : float
        Position (m); ``z0 >= 0``.
    psi0 : float
        Yaw (rad).
    w0 : sequence of 4 float
        Initial rotor speeds (rad/s), limited to ``[w_min, w_max]``.
    p : QuadrotorParameters
        Parameters.

    Returns
    -------
    tuple of 16 float
    """
    if z0 < 0.0:
        raise ValueError(f"z0 = {z0!r}: the vehicle cannot start below the ground")
    w = tuple(_limit(float(v), p.w_min, p.w_max) for v in w0)
    return (float(x0), float(y0), float(z0), 0.0, 0.0, 0.0, 0.0, 0.0, float(psi0),
            0.0, 0.0, 0.0) + w


def outputs(x: State) -> State:
    """The 12 plant outputs ``(x, y, z, vx, vy, vz, phi, theta, psi, wx, wy, wz)``.

    Parameters
    ----------
    x : tuple of 16 float
        State.

    Returns
    -------
    tuple of 12 float
    """
    return tuple(x[:12])
