"""Cable-driven two-link manipulator: Spong's flexible-joint model, paper eq. (11)-(12).

Two rigid links move in a vertical plane below the quadrotor. Each joint is driven by a
motor mounted at the arm's base through an antagonistic cable pair, modelled (paper,
Remark 3) as a linear torsional spring ``Ks`` and damper ``Kd`` between the motor angle
``qm`` (reflected to the joint side) and the link angle ``q``::

    M(q) ddq + C(q, dq) dq + G(q) + tau_ext = Ks (qm - q) + Kd (dqm - dq)        (11)
    J ddqm + D dqm + Ks (qm - q) + Kd (dqm - dq) = u                             (12)

``Ks``, ``Kd``, ``J`` and ``D`` are diagonal (one value per joint). The paper's nomenclature
calls ``Ks`` the damping and ``Kd`` the stiffness matrix; from the equations ``Ks``
multiplies an angle and ``Kd`` a rate, so ``Ks`` is the stiffness and ``Kd`` the damping.

Conventions
-----------
* Frame: the arm plane is the body x-z plane (body x forward, z up, y to the left), origin
  at joint 1.
* ``q1`` is the angle of link 1 from the downward vertical (body -z); ``q2`` is the angle of
  link 2 relative to link 1. Both are positive about the body +y axis, so ``q = (0, 0)`` is
  the arm hanging straight down and a positive angle swings the link towards body -x.
  Link 1's tip is at ``(-l1 sin q1, -l1 cos q1)``.
* Gravity (``g`` along body -z, i.e. the quadrotor level) gives
  ``G1 = (m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2)`` and
  ``G2 = m2 lc2 g sin(q1 + q2)``: positive for positive angles, so gravity pulls the arm back
  towards hanging (``G`` sits on the left-hand side of eq. 11).
* ``tau_ext`` sits on the left-hand side of eq. (11) as in the paper: a positive
  ``tau_ext`` opposes positive link motion (it is a load torque, not an applied torque).
* ``u`` is the motor torque reflected to the joint side (N.m), saturated at ``+-u_max``.
* ``tau_m`` (optional, default 0) is a load torque on the motor side of each cable,
  reflected to the joint side (N.m), on the left-hand side of eq. (12) like ``tau_ext`` on
  eq. (11): positive opposes positive ``qm``. It is subtracted after the saturation (a load
  on the shaft is not limited by the actuator): eq. (12) reads
  ``J ddqm + D dqm + Ks (qm - q) + Kd (dqm - dq) = sat(u) - tau_m``. With rigid joints
  (eq. 13) motor and link are one body and ``sat(u) - tau_m`` replaces ``sat(u)``.
* The joint-2 cable is modelled like the joint-1 cable (diagonal ``Ks``): the coupling of
  ``q1`` into the joint-2 cable's length, which depends on the routing over joint 1's idler,
  is neglected as in the paper.
* The rotor's kinetic energy due to the link motion is neglected (Spong's assumption), so
  the motor and link inertias are uncoupled.

State ``x = (q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2)`` in rad and rad/s.

Rigid joints (``rigid = True``): the paper's eq. (13). With the cables infinitely stiff the
motor and the link turn together (``qm = q``), and eq. (11) + (12) become one equation of
motion of the links carrying the reflected motor inertia and damping::

    (M(q) + J) ddq + C(q, dq) dq + G(q) + D dq + tau_ext = u                     (13)

(with a motor-side load ``tau_m`` the right-hand side is ``sat(u) - tau_m``)

This is the plant the paper's controllers are designed on (eq. 14 lumps everything but
``M_bar ddq`` into ``N``), and most likely the one its Simscape model simulates; the state
keeps its eight entries, with ``qm = q`` and ``dqm = dq`` at all times.

The step function is the hot path of every co-simulation: it is written with scalars, a
closed-form 2x2 inverse of ``M`` and no allocation beyond the returned tuple.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Tuple

from .arm_base import base_forces
from .integrators import substep_count

__all__ = [
    "ArmParameters", "DEFAULT_ARM", "State",
    "cable_stiffness", "cable_damping",
    "inertia_matrix", "coriolis_matrix", "gravity_vector",
    "accelerations", "derivatives", "step", "equilibrium_state", "energy", "power",
    "end_effector", "linearized_matrices", "rigid_accelerations",
    "CABLE_EA", "CABLE_PULLEY_RADIUS", "CABLE_LENGTH_1", "CABLE_LENGTH_2",
    "CABLE_DAMPING_RATIO", "MOTOR_INERTIA",
]

State = Tuple[float, float, float, float, float, float, float, float]

# ---------------------------------------------------------------------------- sources
#: Axial stiffness EA (N) of a 3/64 in (1.19 mm) 7x19 302/304 stainless wire rope. From Loos &
#: Co.'s elastic-stretch rule E[%] = W[lbf] * G / D[in]^2 with G = 1.62e-5 for 7x19 302 SS:
#: EA = 100 D^2 / G lbf = 100 * (3/64)^2 / 1.62e-5 lbf = 13 563 lbf = 6.03e4 N.
CABLE_EA = 100.0 * (3.0 / 64.0) ** 2 / 1.62e-5 * 4.4482216152605
#: Joint pulley (and motor drum) radius (m): 25 mm diameter, 21 rope diameters (small
#: pulleys shorten a stranded rope's life). At u_max = 5 N.m the two sides of a pair differ
#: by 400 N; a 200 N pre-tension keeps both taut and the peak at 400 N, about a third of
#: the rope class's breaking strength (of the order of 1.2 kN).
CABLE_PULLEY_RADIUS = 0.0125
#: Free cable length (m) from the motor drum to joint 1's pulley (through the tensioner).
CABLE_LENGTH_1 = 0.15
#: Free cable length (m) from the motor drum to joint 2's pulley (over joint 1's idler and
#: along link 1).
CABLE_LENGTH_2 = 0.35
#: Damping ratio of each cable's two-mass (motor against link) mode. Assumed, not measured:
#: it lumps the rope's internal friction with pulley, idler and tensioner friction. It
#: matters: controllers that feed back the *link* rate can only use derivative gains of a
#: few times Kd before they destabilize the cable mode (docs/models.md, "Control through
#: the cables"); with 0.05 the project's default joint PID limit-cycles.
CABLE_DAMPING_RATIO = 0.2
#: Motor inertia reflected to the joint side (kg.m^2): N^2 * J_rotor with N = 272.5 (ROBOTIS
#: DYNAMIXEL XM540-W270: 165 g, gear ratio 272.5:1, stall torque 10.6 N.m at 12 V) and
#: J_rotor = 2.7e-7 kg.m^2 (2.7 g.cm^2, typical of a 22 mm coreless DC motor; the servo's
#: datasheet does not list it, so this is an estimate of the class, not a datasheet value).
MOTOR_INERTIA = 272.5 ** 2 * 2.7e-7


def cable_stiffness(ea: float, radius: float, length: float) -> float:
    """Joint stiffness (N.m/rad) of a pre-tensioned antagonistic cable pair.

    Both cables stay taut, so a joint rotation ``dq`` lengthens one by ``r dq`` and shortens
    the other by as much: ``tau = r (EA/L) r dq * 2``, i.e. ``Ks = 2 EA r^2 / L``.

    Parameters
    ----------
    ea : float
        Axial stiffness of one cable (N).
    radius : float
        Pulley radius (m).
    length : float
        Free length of each cable (m).

    Returns
    -------
    float
        ``2 ea radius**2 / length`` (N.m/rad).
    """
    return 2.0 * ea * radius * radius / length


def cable_damping(ks: float, j_motor: float, m_link: float, zeta: float) -> float:
    """Cable damping (N.m.s/rad) giving damping ratio ``zeta`` to a motor-link mode.

    The mode of a motor ``J`` and a link ``M`` joined by ``Ks`` has the reduced inertia
    ``J M / (J + M)``; ``Kd = 2 zeta sqrt(Ks J M / (J + M))``.

    Parameters
    ----------
    ks : float
        Cable stiffness (N.m/rad).
    j_motor : float
        Motor inertia on the joint side (kg.m^2).
    m_link : float
        Link inertia seen by the joint (kg.m^2).
    zeta : float
        Damping ratio (1).

    Returns
    -------
    float
        The damper constant ``Kd`` (N.m.s/rad).
    """
    return 2.0 * zeta * math.sqrt(ks * j_motor * m_link / (j_motor + m_link))


# Links: uniform slender carbon-tube links with their joint hardware (link 1 carries joint
# 2's pulley and bearings, link 2 a light end effector): COM at mid-length, I = m l^2 / 12.
_M1, _M2, _L1, _L2 = 0.10, 0.08, 0.20, 0.20
_LC1, _LC2 = 0.5 * _L1, 0.5 * _L2
_I1, _I2 = _M1 * _L1 ** 2 / 12.0, _M2 * _L2 ** 2 / 12.0
_KS1 = cable_stiffness(CABLE_EA, CABLE_PULLEY_RADIUS, CABLE_LENGTH_1)
_KS2 = cable_stiffness(CABLE_EA, CABLE_PULLEY_RADIUS, CABLE_LENGTH_2)
# Link inertias seen by each joint with the arm hanging (q = 0), for the damping ratio.
_M11_0 = _M1 * _LC1 ** 2 + _I1 + _M2 * (_L1 + _LC2) ** 2 + _I2
_M22_0 = _M2 * _LC2 ** 2 + _I2


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the cable-driven arm (SI units).

    Attributes
    ----------
    m1, m2 : float
        Link masses (kg).
    l1, l2 : float
        Link lengths (m); ``l2`` only locates the end effector.
    lc1, lc2 : float
        Distance from each link's joint to its centre of mass (m).
    I1, I2 : float
        Link inertias about their centre of mass, about the joint axis (kg.m^2).
    J1, J2 : float
        Motor (rotor and gearbox) inertias reflected to the joint side (kg.m^2).
    D1, D2 : float
        Motor viscous damping on the joint side (N.m.s/rad).
    Ks1, Ks2 : float
        Cable stiffness (N.m/rad).
    Kd1, Kd2 : float
        Cable damping (N.m.s/rad).
    g : float
        Gravitational acceleration (m/s^2), along body -z.
    u_max : float
        Motor torque saturation (N.m, joint side).
    h_max : float
        Largest internal integration step (s).
    rigid : bool
        Rigid joints, eq. (13): motor and link as one body (``Ks``, ``Kd`` unused).

    Notes
    -----
    The defaults: links as uniform rods (0.10 kg and 0.08 kg, 0.20 m); cables from
    :data:`CABLE_EA`, :data:`CABLE_PULLEY_RADIUS` and the cable lengths; ``J`` from
    :data:`MOTOR_INERTIA`; ``Kd`` for :data:`CABLE_DAMPING_RATIO`; ``D`` = 0.05 N.m.s/rad,
    an assumed viscous equivalent of the gearhead's losses; ``u_max`` = 5 N.m, which covers
    the paper's 2 N.m disturbance plus gravity (below 0.4 N.m) and stays under the servo
    class's 10.6 N.m stall torque. ``h_max`` = 0.5 ms resolves the fastest linearized mode
    (81 Hz, 509 rad/s, ``h omega = 0.25``: there RK4's relative frequency error is 4e-5 and
    its numerical damping ratio 7e-6, against a physical 0.50); see ``docs/models.md``.
    """

    m1: float = _M1
    m2: float = _M2
    l1: float = _L1
    l2: float = _L2
    lc1: float = _LC1
    lc2: float = _LC2
    I1: float = _I1
    I2: float = _I2
    J1: float = MOTOR_INERTIA
    J2: float = MOTOR_INERTIA
    D1: float = 0.05
    D2: float = 0.05
    Ks1: float = _KS1
    Ks2: float = _KS2
    Kd1: float = cable_damping(_KS1, MOTOR_INERTIA, _M11_0, CABLE_DAMPING_RATIO)
    Kd2: float = cable_damping(_KS2, MOTOR_INERTIA, _M22_0, CABLE_DAMPING_RATIO)
    g: float = 9.81
    u_max: float = 5.0
    h_max: float = 5e-4
    rigid: bool = False
    # Derived constants of the hot path, computed once (see __post_init__).
    _c: tuple = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self):
        for f in fields(self):
            if f.name.startswith("_") or f.name == "rigid":
                continue
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"arm parameter {f.name} = {v!r} is not a finite number")
        for name in ("m1", "m2", "l1", "l2", "J1", "J2", "Ks1", "Ks2", "u_max", "h_max"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"arm parameter {name} must be > 0, got {getattr(self, name)!r}")
        for name in ("lc1", "lc2", "I1", "I2", "D1", "D2", "Kd1", "Kd2", "g"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"arm parameter {name} must be >= 0, got {getattr(self, name)!r}")
        if self.lc1 > self.l1 or self.lc2 > self.l2:
            raise ValueError("a link's centre of mass must lie on the link (lc <= l)")
        m1, m2, l1, lc1, lc2 = self.m1, self.m2, self.l1, self.lc1, self.lc2
        a1 = m1 * lc1 * lc1 + self.I1 + m2 * (l1 * l1 + lc2 * lc2) + self.I2
        a2 = m2 * l1 * lc2
        a3 = m2 * lc2 * lc2 + self.I2
        g1 = (m1 * lc1 + m2 * l1) * self.g
        g2 = m2 * lc2 * self.g
        # M is positive definite for every q2 iff det(M) = a1 a3 - a3^2 - a2^2 cos^2 q2 > 0
        # at cos^2 q2 = 1; that holds for physical links, so a failure is a bad parameter set.
        if not (a1 * a3 - a3 * a3 - a2 * a2 > 0.0 and a3 > 0.0):
            raise ValueError("these link parameters give a singular inertia matrix")
        object.__setattr__(self, "_c", (
            a1, a2, a3, g1, g2,
            1.0 / self.J1, 1.0 / self.J2, self.D1, self.D2,
            self.Ks1, self.Ks2, self.Kd1, self.Kd2))


#: The documented default parameter set.
DEFAULT_ARM = ArmParameters()


# ---------------------------------------------------------------------------- model terms
def inertia_matrix(q: Tuple[float, float], p: ArmParameters = DEFAULT_ARM):
    """Link inertia matrix ``M(q)`` (kg.m^2) as ``((M11, M12), (M21, M22))``.

    Parameters
    ----------
    q : (float, float)
        Joint angles (rad); only ``q2`` matters.
    p : ArmParameters
        Parameters.

    Returns
    -------
    tuple of tuples
        Symmetric 2x2 matrix.
    """
    a1, a2, a3 = p._c[0], p._c[1], p._c[2]
    c2 = math.cos(q[1])
    m12 = a3 + a2 * c2
    return ((a1 + 2.0 * a2 * c2, m12), (m12, a3))


def coriolis_matrix(q: Tuple[float, float], dq: Tuple[float, float],
                    p: ArmParameters = DEFAULT_ARM):
    """Coriolis/centrifugal matrix ``C(q, dq)`` (N.m.s/rad) from Christoffel symbols.

    With this choice ``dM/dt - 2C`` is skew-symmetric.

    Parameters
    ----------
    q : (float, float)
        Joint angles (rad).
    dq : (float, float)
        Joint rates (rad/s).
    p : ArmParameters
        Parameters.

    Returns
    -------
    tuple of tuples
        ``((C11, C12), (C21, C22))``.
    """
    h = -p._c[1] * math.sin(q[1])
    return ((h * dq[1], h * (dq[0] + dq[1])), (-h * dq[0], 0.0))


def gravity_vector(q: Tuple[float, float], p: ArmParameters = DEFAULT_ARM):
    """Gravity torques ``G(q)`` (N.m), positive for positive angles.

    Parameters
    ----------
    q : (float, float)
        Joint angles (rad).
    p : ArmParameters
        Parameters.

    Returns
    -------
    (float, float)
        ``(G1, G2)``.
    """
    g1, g2 = p._c[3], p._c[4]
    s12 = math.sin(q[0] + q[1])
    return (g1 * math.sin(q[0]) + g2 * s12, g2 * s12)


def _accel(q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2, c, u1, u2, te1, te2):
    """Link and motor accelerations (rad/s^2) for motor torques ``u`` (saturated, less
    ``tau_m``); hot path."""
    a1, a2, a3, g1, g2, ij1, ij2, d1, d2, ks1, ks2, kd1, kd2 = c
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    s12 = math.sin(q1 + q2)
    m11 = a1 + 2.0 * a2 * c2
    m12 = a3 + a2 * c2
    h = a2 * s2
    # Cable torques on the links (and, with the opposite sign, on the motors).
    f1 = ks1 * (qm1 - q1) + kd1 * (dqm1 - dq1)
    f2 = ks2 * (qm2 - q2) + kd2 * (dqm2 - dq2)
    gs = g2 * s12
    # r = cable torque - C dq - G - tau_ext, with C dq = (-h (2 dq1 dq2 + dq2^2), h dq1^2).
    r1 = f1 + h * (2.0 * dq1 + dq2) * dq2 - g1 * math.sin(q1) - gs - te1
    r2 = f2 - h * dq1 * dq1 - gs - te2
    det = m11 * a3 - m12 * m12
    return ((a3 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det,
            (u1 - d1 * dqm1 - f1) * ij1, (u2 - d2 * dqm2 - f2) * ij2)


def _accel_rigid(q1, q2, dq1, dq2, c, u1, u2, te1, te2):
    """Link accelerations (rad/s^2) of eq. (13) for joint torques ``u`` (saturated, less
    ``tau_m``); hot path."""
    a1, a2, a3, g1, g2, ij1, ij2, d1, d2 = c[:9]
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    s12 = math.sin(q1 + q2)
    m11 = a1 + 2.0 * a2 * c2 + 1.0 / ij1
    m12 = a3 + a2 * c2
    m22 = a3 + 1.0 / ij2
    h = a2 * s2
    gs = g2 * s12
    r1 = u1 - d1 * dq1 + h * (2.0 * dq1 + dq2) * dq2 - g1 * math.sin(q1) - gs - te1
    r2 = u2 - d2 * dq2 - h * dq1 * dq1 - gs - te2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def rigid_accelerations(q: Tuple[float, float], dq: Tuple[float, float],
                        u: Tuple[float, float], tau_ext: Tuple[float, float],
                        p: ArmParameters = DEFAULT_ARM,
                        tau_m: Tuple[float, float] = (0.0, 0.0)):
    """Link accelerations ``(ddq1, ddq2)`` (rad/s^2) of the rigid arm, eq. (13).

    Parameters
    ----------
    q, dq : (float, float)
        Joint angles (rad) and rates (rad/s); the motors turn with the links.
    u : (float, float)
        Motor torques (N.m), saturated at ``p.u_max`` here.
    tau_ext : (float, float)
        External load torques on the links (N.m), left-hand side of eq. (13).
    p : ArmParameters
        Parameters (``J`` and ``D`` are added to the links'; ``Ks``, ``Kd`` unused).
    tau_m : (float, float)
        Load torques on the motors (N.m, joint side), subtracted from the saturated ``u``
        (motor and link are one body: the same as a link-side ``tau_ext``).

    Returns
    -------
    (float, float)
    """
    return _accel_rigid(q[0], q[1], dq[0], dq[1], p._c, _saturate(u[0], p.u_max) - tau_m[0],
                        _saturate(u[1], p.u_max) - tau_m[1], tau_ext[0], tau_ext[1])


def _saturate(u: float, u_max: float) -> float:
    return u_max if u > u_max else (-u_max if u < -u_max else u)


def accelerations(x: State, u: Tuple[float, float], tau_ext: Tuple[float, float],
                  p: ArmParameters = DEFAULT_ARM, base=None,
                  tau_m: Tuple[float, float] = (0.0, 0.0)):
    """Accelerations ``(ddq1, ddq2, ddqm1, ddqm2)`` (rad/s^2) of eq. (11)-(12).

    Parameters
    ----------
    x : tuple of 8 float
        State ``(q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2)`` (rad, rad/s).
    u : (float, float)
        Motor torques (N.m), saturated at ``p.u_max`` here.
    tau_ext : (float, float)
        External load torques on the links (N.m), left-hand side of eq. (11).
    p : ArmParameters
        Parameters.
    base : tuple, optional
        The base's motion (see :func:`step`); default at rest and level.
    tau_m : (float, float)
        Load torques on the motor side of the cables (N.m, joint side), left-hand side of
        eq. (12), subtracted from the saturated ``u``.

    Returns
    -------
    tuple of 4 float
        With rigid joints the motor accelerations equal the links'.
    """
    u1, u2 = _saturate(u[0], p.u_max) - tau_m[0], _saturate(u[1], p.u_max) - tau_m[1]
    if base is not None:
        bf = base_forces((x[0], x[1]), (x[2], x[3]), p, base)
        tau_ext = (tau_ext[0] - bf[0], tau_ext[1] - bf[1])
    if p.rigid:
        a, b = _accel_rigid(x[0], x[1], x[2], x[3], p._c, u1, u2, tau_ext[0], tau_ext[1])
        return a, b, a, b
    return _accel(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], p._c, u1, u2,
                  tau_ext[0], tau_ext[1])


def derivatives(x: State, u: Tuple[float, float], tau_ext: Tuple[float, float],
                p: ArmParameters = DEFAULT_ARM,
                tau_m: Tuple[float, float] = (0.0, 0.0)) -> State:
    """State derivative ``dx/dt`` (first-order form of eq. 11-12).

    Parameters
    ----------
    x : tuple of 8 float
        State (rad, rad/s).
    u : (float, float)
        Motor torques (N.m), saturated at ``p.u_max``.
    tau_ext : (float, float)
        External load torques on the links (N.m).
    p : ArmParameters
        Parameters.
    tau_m : (float, float)
        Load torques on the motors (N.m, joint side), left-hand side of eq. (12).

    Returns
    -------
    tuple of 8 float
        ``(dq1, dq2, ddq1, ddq2, dqm1, dqm2, ddqm1, ddqm2)``.
    """
    a = accelerations(x, u, tau_ext, p, tau_m=tau_m)
    return (x[2], x[3], a[0], a[1], x[6], x[7], a[2], a[3])


def step(x: State, u1: float, u2: float, tau_ext1: float, tau_ext2: float, h_comm: float,
         p: ArmParameters = DEFAULT_ARM, base=None, tau_m: Tuple[float, float] = (0.0, 0.0)):
    """Advance the arm over one communication step with inputs held (fixed-step RK4).

    The step is split into ``n = ceil(h_comm / p.h_max)`` equal RK4 steps. With rigid
    joints (``p.rigid``) the four link states are integrated and the motors follow them.
    With ``base`` (the quadrotor's motion, held over the step; see
    :mod:`cam_cosim_fmus.models.arm_base`) the joints also carry the moving base's generalized
    forces; without it the base is at rest and level (the planar model).

    Parameters
    ----------
    x : tuple of 8 float
        State at the start of the step (rad, rad/s).
    u1, u2 : float
        Motor torques (N.m), saturated at ``+-p.u_max``.
    tau_ext1, tau_ext2 : float
        External load torques on the links (N.m), sign as in eq. (11).
    h_comm : float
        Communication step (s).
    p : ArmParameters
        Parameters.

    base : tuple, optional
        ``(g_b, a_O, w, dw)``: gravity, the mount's inertial acceleration, the body's angular
        velocity and acceleration, in body coordinates (:data:`arm_base.Base`).
    tau_m : (float, float)
        Load torques on the motor side of the cables (N.m, joint side), left-hand side of
        eq. (12): subtracted from the saturated ``u`` (with rigid joints, eq. 13, from the
        joint torque; on a moving base the base forces still act on the links only).

    Returns
    -------
    x_new : tuple of 8 float
        State at the end of the step.
    ddq : (float, float)
        Link accelerations (rad/s^2) at the end of the step, with the same inputs.
    """
    c = p._c
    u_max = p.u_max
    u1 = (u_max if u1 > u_max else (-u_max if u1 < -u_max else u1)) - tau_m[0]
    u2 = (u_max if u2 > u_max else (-u_max if u2 < -u_max else u2)) - tau_m[1]
    n = substep_count(h_comm, p.h_max)
    if base is not None:
        return _moving_base_step(x, u1, u2, tau_ext1, tau_ext2, h_comm / n, n, p, base)
    if p.rigid:
        return _rigid_step(x, u1, u2, tau_ext1, tau_ext2, h_comm / n, n, c)
    h = h_comm / n
    hh = 0.5 * h
    h6 = h / 6.0
    q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2 = x
    acc = _accel
    for _ in range(n):
        a1, b1, c1, d1 = acc(q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2, c, u1, u2,
                             tau_ext1, tau_ext2)
        # Stage 2 velocities are the stage-1 velocities advanced by half a step.
        v1 = dq1 + hh * a1
        v2 = dq2 + hh * b1
        w1 = dqm1 + hh * c1
        w2 = dqm2 + hh * d1
        a2, b2, c2, d2 = acc(q1 + hh * dq1, q2 + hh * dq2, v1, v2,
                             qm1 + hh * dqm1, qm2 + hh * dqm2, w1, w2, c, u1, u2,
                             tau_ext1, tau_ext2)
        v1b = dq1 + hh * a2
        v2b = dq2 + hh * b2
        w1b = dqm1 + hh * c2
        w2b = dqm2 + hh * d2
        a3, b3, c3, d3 = acc(q1 + hh * v1, q2 + hh * v2, v1b, v2b,
                             qm1 + hh * w1, qm2 + hh * w2, w1b, w2b, c, u1, u2,
                             tau_ext1, tau_ext2)
        v1c = dq1 + h * a3
        v2c = dq2 + h * b3
        w1c = dqm1 + h * c3
        w2c = dqm2 + h * d3
        a4, b4, c4, d4 = acc(q1 + h * v1b, q2 + h * v2b, v1c, v2c,
                             qm1 + h * w1b, qm2 + h * w2b, w1c, w2c, c, u1, u2,
                             tau_ext1, tau_ext2)
        q1 += h6 * (dq1 + 2.0 * (v1 + v1b) + v1c)
        q2 += h6 * (dq2 + 2.0 * (v2 + v2b) + v2c)
        qm1 += h6 * (dqm1 + 2.0 * (w1 + w1b) + w1c)
        qm2 += h6 * (dqm2 + 2.0 * (w2 + w2b) + w2c)
        dq1 += h6 * (a1 + 2.0 * (a2 + a3) + a4)
        dq2 += h6 * (b1 + 2.0 * (b2 + b3) + b4)
        dqm1 += h6 * (c1 + 2.0 * (c2 + c3) + c4)
        dqm2 += h6 * (d1 + 2.0 * (d2 + d3) + d4)
    a, b, _, _ = acc(q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2, c, u1, u2, tau_ext1, tau_ext2)
    return (q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2), (a, b)


def _rigid_step(x, u1, u2, te1, te2, h, n, c):
    """``n`` RK4 steps of ``h`` (s) of eq. (13); ``u`` already saturated (less ``tau_m``)."""
    hh = 0.5 * h
    h6 = h / 6.0
    q1, q2, dq1, dq2 = x[0], x[1], x[2], x[3]
    acc = _accel_rigid
    for _ in range(n):
        a1, b1 = acc(q1, q2, dq1, dq2, c, u1, u2, te1, te2)
        v1, v2 = dq1 + hh * a1, dq2 + hh * b1
        a2, b2 = acc(q1 + hh * dq1, q2 + hh * dq2, v1, v2, c, u1, u2, te1, te2)
        v1b, v2b = dq1 + hh * a2, dq2 + hh * b2
        a3, b3 = acc(q1 + hh * v1, q2 + hh * v2, v1b, v2b, c, u1, u2, te1, te2)
        v1c, v2c = dq1 + h * a3, dq2 + h * b3
        a4, b4 = acc(q1 + h * v1b, q2 + h * v2b, v1c, v2c, c, u1, u2, te1, te2)
        q1 += h6 * (dq1 + 2.0 * (v1 + v1b) + v1c)
        q2 += h6 * (dq2 + 2.0 * (v2 + v2b) + v2c)
        dq1 += h6 * (a1 + 2.0 * (a2 + a3) + a4)
        dq2 += h6 * (b1 + 2.0 * (b2 + b3) + b4)
    a, b = acc(q1, q2, dq1, dq2, c, u1, u2, te1, te2)
    return (q1, q2, dq1, dq2, q1, q2, dq1, dq2), (a, b)


def _moving_base_step(x, u1, u2, te1, te2, h, n, p, base):
    """``n`` RK4 steps of ``h`` (s) on a moving base; the base's generalized forces act as
    load torques (``- base_forces`` on the left-hand side), re-evaluated at every stage."""
    c = p._c

    def f(y):
        bf = base_forces((y[0], y[1]), (y[2], y[3]), p, base)
        if p.rigid:
            a, b = _accel_rigid(y[0], y[1], y[2], y[3], c, u1, u2, te1 - bf[0], te2 - bf[1])
            return (y[2], y[3], a, b, y[2], y[3], a, b)
        a, b, cm, dm = _accel(*y, c, u1, u2, te1 - bf[0], te2 - bf[1])
        return (y[2], y[3], a, b, y[6], y[7], cm, dm)

    y = tuple(x)
    for _ in range(n):
        k1 = f(y)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(y, k1)))
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(y, k2)))
        k4 = f(tuple(a + h * b for a, b in zip(y, k3)))
        y = tuple(a + h / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
                  for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4))
    end = f(y)
    return y, (end[2], end[3])


def equilibrium_state(q1_0: float, q2_0: float, p: ArmParameters = DEFAULT_ARM) -> State:
    """Rest state at link angles ``q0`` with the cables pre-deflected against gravity.

    The motors sit at ``qm0 = q0 + G(q0) / Ks``, where the cable torque carries the links'
    weight. The state is an equilibrium of eq. (11)-(12) for ``u = G(q0)`` and
    ``tau_ext = 0`` (a controller holding the arm still); with ``u = 0`` it is at rest only
    where ``G(q0) = 0``, e.g. hanging.

    Parameters
    ----------
    q1_0, q2_0 : float
        Link angles (rad).
    p : ArmParameters
        Parameters.

    Returns
    -------
    tuple of 8 float
        ``(q1_0, q2_0, 0, 0, qm1_0, qm2_0, 0, 0)``.
    """
    if p.rigid:
        return (q1_0, q2_0, 0.0, 0.0, q1_0, q2_0, 0.0, 0.0)
    g1, g2 = gravity_vector((q1_0, q2_0), p)
    return (q1_0, q2_0, 0.0, 0.0, q1_0 + g1 / p.Ks1, q2_0 + g2 / p.Ks2, 0.0, 0.0)


def energy(x: State, p: ArmParameters = DEFAULT_ARM) -> float:
    """Total mechanical energy (J): kinetic (links, motors) + gravity + cable springs.

    The gravity potential is zero with the arm hanging (``q = 0``). With rigid joints the
    motors turn with the links and there is no cable spring.

    Parameters
    ----------
    x : tuple of 8 float
        State (rad, rad/s).
    p : ArmParameters
        Parameters.

    Returns
    -------
    float
    """
    q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2 = x
    (m11, m12), (_, m22) = inertia_matrix((q1, q2), p)
    kinetic = 0.5 * (m11 * dq1 * dq1 + 2.0 * m12 * dq1 * dq2 + m22 * dq2 * dq2
                     + p.J1 * dqm1 * dqm1 + p.J2 * dqm2 * dqm2)
    g1, g2 = p._c[3], p._c[4]
    gravity = g1 * (1.0 - math.cos(q1)) + g2 * (1.0 - math.cos(q1 + q2))
    if p.rigid:
        return kinetic + gravity   # qm = q: the motors' kinetic energy is in `kinetic`
    spring = 0.5 * (p.Ks1 * (qm1 - q1) ** 2 + p.Ks2 * (qm2 - q2) ** 2)
    return kinetic + gravity + spring


def power(x: State, u: Tuple[float, float], tau_ext: Tuple[float, float],
          p: ArmParameters = DEFAULT_ARM, tau_m: Tuple[float, float] = (0.0, 0.0)) -> float:
    """Rate of change of :func:`energy` (W) implied by eq. (11)-(12).

    ``dE/dt = (u - tau_m) . dqm - tau_ext . dq - D dqm^2 - Kd (dqm - dq)^2`` (sums over
    both joints), with ``u`` saturated at ``p.u_max``; with rigid joints ``dqm = dq`` and the
    cable term is absent.

    Parameters
    ----------
    x : tuple of 8 float
        State (rad, rad/s).
    u : (float, float)
        Motor torques (N.m).
    tau_ext : (float, float)
        External load torques (N.m).
    p : ArmParameters
        Parameters.
    tau_m : (float, float)
        Load torques on the motors (N.m, joint side), subtracted from the saturated ``u``.

    Returns
    -------
    float
    """
    _, _, dq1, dq2, _, _, dqm1, dqm2 = x
    u1, u2 = _saturate(u[0], p.u_max) - tau_m[0], _saturate(u[1], p.u_max) - tau_m[1]
    if p.rigid:
        dqm1, dqm2 = dq1, dq2
    return (u1 * dqm1 + u2 * dqm2 - tau_ext[0] * dq1 - tau_ext[1] * dq2
            - p.D1 * dqm1 * dqm1 - p.D2 * dqm2 * dqm2
            - (0.0 if p.rigid else
               p.Kd1 * (dqm1 - dq1) ** 2 + p.Kd2 * (dqm2 - dq2) ** 2))


def end_effector(q: Tuple[float, float], p: ArmParameters = DEFAULT_ARM):
    """End-effector position ``(x, z)`` (m) in the arm frame (body axes, origin at joint 1).

    Parameters
    ----------
    q : (float, float)
        Joint angles (rad).
    p : ArmParameters
        Parameters.

    Returns
    -------
    (float, float)
        ``(-l1 sin q1 - l2 sin(q1+q2), -l1 cos q1 - l2 cos(q1+q2))``.
    """
    q12 = q[0] + q[1]
    return (-p.l1 * math.sin(q[0]) - p.l2 * math.sin(q12),
            -p.l1 * math.cos(q[0]) - p.l2 * math.cos(q12))


def linearized_matrices(q1: float = 0.0, q2: float = 0.0, p: ArmParameters = DEFAULT_ARM):
    """Mass and stiffness matrices of eq. (11)-(12) linearized at rest at ``q``.

    Coordinates ``(q1, q2, qm1, qm2)``; damping is left out. The undamped mode frequencies
    are ``sqrt(eig(M^-1 K))``. The linearization is about the equilibrium held by
    ``u = G(q)``.

    Parameters
    ----------
    q1, q2 : float
        Link angles of the equilibrium (rad).
    p : ArmParameters
        Parameters.

    Returns
    -------
    mass : tuple of 4 tuples
        4x4 mass matrix (kg.m^2).
    stiffness : tuple of 4 tuples
        4x4 stiffness matrix (N.m/rad): cables plus the gravity gradient ``dG/dq``.
    """
    (m11, m12), (_, m22) = inertia_matrix((q1, q2), p)
    g1, g2 = p._c[3], p._c[4]
    c12 = math.cos(q1 + q2)
    dg11 = g1 * math.cos(q1) + g2 * c12
    dg12 = g2 * c12
    ks1, ks2 = p.Ks1, p.Ks2
    mass = ((m11, m12, 0.0, 0.0), (m12, m22, 0.0, 0.0),
            (0.0, 0.0, p.J1, 0.0), (0.0, 0.0, 0.0, p.J2))
    stiffness = ((ks1 + dg11, dg12, -ks1, 0.0), (dg12, ks2 + dg12, 0.0, -ks2),
                 (-ks1, 0.0, ks1, 0.0), (0.0, -ks2, 0.0, ks2))
    return mass, stiffness
