"""FMU adapter: cable-driven two-link arm, paper eq. (11)-(12), or rigid joints, eq. (13).

The dynamics, conventions and default parameters are those of
:mod:`cam_cosim_fmus.models.cable_manipulator` (angles from the downward vertical, positive about
body +y; ``tau_ext`` on the left-hand side of eq. 11, so it opposes positive motion). The FMU
integrates with fixed-step RK4, ``ceil(h / h_max)`` internal steps per communication step
``h``; the motor torques are held over the step and saturated at ``u_max``.

The optional inputs ``tau_m1``, ``tau_m2`` are load torques on the motor side of the cables
(left-hand side of eq. 12, positive opposes positive ``qm``), subtracted from the saturated
motor torque: eq. (12) reads ``J ddqm + D dqm + Ks (qm - q) + Kd (dqm - dq) = sat(u) - tau_m``;
with rigid joints ``sat(u) - tau_m`` drives the joint. They are declared after every other
variable so that the value references of the older variables are unchanged.

The arm starts at rest at ``(q1_0, q2_0)`` with the motors at ``qm0 = q0 + G(q0) / Ks``
(cables carrying the links' weight). With ``rigid = 1`` the joints are rigid (eq. 13: the
motor inertia and damping reflected onto the links, ``Ks`` and ``Kd`` unused) and the motor
angles equal the link angles; the interface is the same. All parameters are ``fixed``: they
are read at the end of initialization.

Coupled to a quadrotor (``coupled = 1``, :mod:`cam_cosim_fmus.models.arm_base`): the inputs
``base_*`` carry the quadrotor's motion -- the inertial acceleration of its centre of mass,
its attitude (ZYX Euler angles), body rates and body angular acceleration -- and the arm,
mounted at ``(mount_x, mount_y, mount_z)`` in body coordinates from that centre of mass,
feels the apparent gravity and the base's rotation; the outputs ``reaction_*`` are the force
(inertial frame) and the moment (body frame, about the quadrotor's centre of mass) the arm
exerts on the quadrotor, for its ``fx .. mz`` inputs. With ``coupled = 0`` (the default) the
base is at rest and level, the ``base_*`` inputs are not used and ``reaction_*`` stay 0.
"""

import math

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models import arm_base
from cam_cosim_fmus.models import cable_manipulator as arm
from cam_cosim_fmus.models.integrators import MAX_SUBSTEPS

# name, unit, description, min, max
_PARAMETERS = (
    ("m1", "kg", "mass of link 1", 0.0, None),
    ("m2", "kg", "mass of link 2", 0.0, None),
    ("l1", "m", "length of link 1 (joint 1 to joint 2)", 0.0, None),
    ("l2", "m", "length of link 2 (joint 2 to end effector)", 0.0, None),
    ("lc1", "m", "distance from joint 1 to the centre of mass of link 1", 0.0, None),
    ("lc2", "m", "distance from joint 2 to the centre of mass of link 2", 0.0, None),
    ("I1", "kg.m2", "inertia of link 1 about its centre of mass (joint axis direction)",
     0.0, None),
    ("I2", "kg.m2", "inertia of link 2 about its centre of mass (joint axis direction)",
     0.0, None),
    ("J1", "kg.m2", "motor 1 rotor and gearbox inertia reflected to the joint side", 0.0, None),
    ("J2", "kg.m2", "motor 2 rotor and gearbox inertia reflected to the joint side", 0.0, None),
    ("D1", "N.m.s/rad", "motor 1 viscous damping (joint side)", 0.0, None),
    ("D2", "N.m.s/rad", "motor 2 viscous damping (joint side)", 0.0, None),
    ("Ks1", "N.m/rad", "cable stiffness of joint 1 (Ks in eq. 11-12)", 0.0, None),
    ("Ks2", "N.m/rad", "cable stiffness of joint 2 (Ks in eq. 11-12)", 0.0, None),
    ("Kd1", "N.m.s/rad", "cable damping of joint 1 (Kd in eq. 11-12)", 0.0, None),
    ("Kd2", "N.m.s/rad", "cable damping of joint 2 (Kd in eq. 11-12)", 0.0, None),
    ("g", "m/s2", "gravitational acceleration, along body -z", 0.0, None),
    ("u_max", "N.m", "motor torque saturation (joint side), applied to u1 and u2", 0.0, None),
    ("h_max", "s", "largest internal RK4 step; the FMU takes ceil(h/h_max) steps per "
     "communication step h", 0.0, None),
)

# name, unit, description
_OUTPUTS = (
    ("q1", "rad", "angle of link 1 from the downward vertical, positive about body +y"),
    ("q2", "rad", "angle of link 2 relative to link 1, positive about body +y"),
    ("dq1", "rad/s", "rate of q1"),
    ("dq2", "rad/s", "rate of q2"),
    ("qm1", "rad", "motor 1 angle reflected to joint 1 (qm1 - q1 is the cable twist)"),
    ("qm2", "rad", "motor 2 angle reflected to joint 2 (qm2 - q2 is the cable twist)"),
    ("dqm1", "rad/s", "rate of qm1"),
    ("dqm2", "rad/s", "rate of qm2"),
    ("ddq1", "rad/s2", "link 1 acceleration at the end of the step (inputs held)"),
    ("ddq2", "rad/s2", "link 2 acceleration at the end of the step (inputs held)"),
    ("x_ee", "m", "end-effector position along body x, from joint 1"),
    ("z_ee", "m", "end-effector position along body z, from joint 1 (negative below)"),
    ("reaction_fx", "N", "force of the arm on the quadrotor, inertial x (coupled = 1)"),
    ("reaction_fy", "N", "force of the arm on the quadrotor, inertial y (coupled = 1)"),
    ("reaction_fz", "N", "force of the arm on the quadrotor, inertial z (coupled = 1)"),
    ("reaction_mx", "N.m", "moment of the arm on the quadrotor about its centre of mass, "
     "body x (coupled = 1)"),
    ("reaction_my", "N.m", "the same, body y"),
    ("reaction_mz", "N.m", "the same, body z"),
)

# name, unit, description: the quadrotor's motion (coupled = 1)
_BASE_INPUTS = (
    ("base_ax", "m/s2", "inertial acceleration of the quadrotor's centre of mass, x"),
    ("base_ay", "m/s2", "the same, y"),
    ("base_az", "m/s2", "the same, z (up)"),
    ("base_phi", "rad", "quadrotor roll (ZYX Euler)"),
    ("base_theta", "rad", "quadrotor pitch (ZYX Euler)"),
    ("base_psi", "rad", "quadrotor yaw (ZYX Euler)"),
    ("base_wx", "rad/s", "quadrotor body rate about body x"),
    ("base_wy", "rad/s", "quadrotor body rate about body y"),
    ("base_wz", "rad/s", "quadrotor body rate about body z"),
    ("base_dwx", "rad/s2", "quadrotor body angular acceleration about body x"),
    ("base_dwy", "rad/s2", "the same, body y"),
    ("base_dwz", "rad/s2", "the same, body z"),
)


#: Entries of the arm's state (q1, q2, dq1, dq2, qm1, qm2, dqm1, dqm2).
ARM_STATE_SIZE = len(arm.equilibrium_state(0.0, 0.0, arm.DEFAULT_ARM))


class CamManipulator(CamFmu):
    """Cable-driven two-link arm (Spong flexible-joint model, or rigid) integrated with RK4."""

    description = ("Cable-driven 2-link arm: flexible joints, paper eq. (11)-(12), or rigid "
                   "joints, eq. (13) (parameter rigid)")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=1e-3)
    state_attributes = ("_x", "_ddq")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = arm.DEFAULT_ARM
        for name, unit, text, vmin, vmax in _PARAMETERS:
            self.add_parameter(name, getattr(defaults, name), unit, text, vmin=vmin,
                               vmax=vmax, tunable=False,
                               max_substeps=MAX_SUBSTEPS if name == "h_max" else None)
        self.add_parameter("rigid", 0, "1", "joints: 0 flexible cables, eq. (11)-(12); 1 rigid, "
                           "eq. (13) (motor and link as one body)", vmin=0, vmax=1,
                           tunable=False, integer=True)
        self.add_parameter("coupled", 0, "1", "0: the base is at rest and level; 1: it moves "
                           "with the base_* inputs and reaction_* are computed", vmin=0,
                           vmax=1, tunable=False, integer=True)
        for axis, where in (("x", 0.0), ("y", 0.0), ("z", -0.05)):
            self.add_parameter(f"mount_{axis}", where, "m", f"joint 1 from the quadrotor's "
                               f"centre of mass, body {axis} (coupled = 1)", tunable=False)
        self.add_parameter("q1_0", 0.0, "rad", "initial angle of link 1 (at rest)",
                           tunable=False)
        self.add_parameter("q2_0", 0.0, "rad", "initial angle of link 2 (at rest)",
                           tunable=False)
        self.add_input("u1", 0.0, "N.m", "motor 1 torque (joint side), saturated at u_max")
        self.add_input("u2", 0.0, "N.m", "motor 2 torque (joint side), saturated at u_max")
        self.add_input("tau_ext1", 0.0, "N.m",
                       "external load torque on link 1, left-hand side of eq. (11): "
                       "positive opposes positive q1")
        self.add_input("tau_ext2", 0.0, "N.m",
                       "external load torque on link 2, left-hand side of eq. (11): "
                       "positive opposes positive q2")
        for name, unit, text in _BASE_INPUTS:
            self.add_input(name, 0.0, unit, text, optional=True)
        for name, unit, text in _OUTPUTS:
            self.add_output(name, 0.0, unit, text)
        # Declared last: the value references of everything above stay what they were.
        for i in (1, 2):
            self.add_input(f"tau_m{i}", 0.0, "N.m",
                           f"external load torque on motor {i}, on the motor side of its "
                           f"cable, left-hand side of eq. (12): positive opposes positive "
                           f"qm{i}; added after the u_max saturation (a load on the shaft "
                           f"is not limited by the actuator)", optional=True)
        self._p = defaults
        self._x = arm.equilibrium_state(0.0, 0.0, defaults)
        self._ddq = (0.0, 0.0)
        self._publish()

    def _parameters(self) -> arm.ArmParameters:
        try:
            return arm.ArmParameters(rigid=bool(self.rigid),
                                     **{name: getattr(self, name) for name, *_ in _PARAMETERS})
        except ValueError as exc:
            self.fail(str(exc))

    def _publish(self) -> None:
        x = self._x
        (self.q1, self.q2, self.dq1, self.dq2,
         self.qm1, self.qm2, self.dqm1, self.dqm2) = x
        self.ddq1, self.ddq2 = self._ddq
        self.x_ee, self.z_ee = arm.end_effector((x[0], x[1]), self._p)

    def exit_initialization_mode(self):
        self.check_range()
        self._p = self._parameters()
        self._x = arm.equilibrium_state(self.q1_0, self.q2_0, self._p)
        if self.coupled:
            base, r, r_o = self._base()
            self._ddq = arm.accelerations(self._x, (self.u1, self.u2),
                                          (self.tau_ext1, self.tau_ext2), self._p, base,
                                          tau_m=(self.tau_m1, self.tau_m2))[:2]
            self._publish_reaction(base, r, r_o)
        else:
            self._ddq = arm.accelerations(self._x, (self.u1, self.u2),
                                          (self.tau_ext1, self.tau_ext2), self._p,
                                          tau_m=(self.tau_m1, self.tau_m2))[:2]
        self._publish()

    def on_state_restored(self):
        self._x = self.restored_vector("_x", ARM_STATE_SIZE)
        self._ddq = self.restored_vector("_ddq", 2)
        self._p = self._parameters()

    def _base(self):
        """The base motion in body coordinates, and what turns it back (R, r_O)."""
        r = _rotation(self.base_phi, self.base_theta, self.base_psi)
        g = self._p.g
        g_b = (-r[2][0] * g, -r[2][1] * g, -r[2][2] * g)      # R^T (0, 0, -g)
        a = (self.base_ax, self.base_ay, self.base_az)
        a_c = tuple(r[0][i] * a[0] + r[1][i] * a[1] + r[2][i] * a[2] for i in range(3))
        w = (self.base_wx, self.base_wy, self.base_wz)
        dw = (self.base_dwx, self.base_dwy, self.base_dwz)
        r_o = (self.mount_x, self.mount_y, self.mount_z)
        a_o = tuple(a_c[i] + c1 + c2 for i, (c1, c2) in enumerate(
            zip(arm_base.cross(dw, r_o), arm_base.cross(w, arm_base.cross(w, r_o)))))
        return (g_b, a_o, w, dw), r, r_o

    def do_step(self, current_time, step_size):
        if self.coupled:
            return self._coupled_step(current_time, step_size)
        x, ddq = arm.step(self._x, self.u1, self.u2, self.tau_ext1, self.tau_ext2,
                          step_size, self._p, tau_m=(self.tau_m1, self.tau_m2))
        # A NaN compares false with everything; x - x is 0 only for finite values.
        if any((v - v) != 0.0 for v in x):
            self.fail(f"arm state became non-finite in the step from t={current_time:.9g} s")
        self._x = x
        self._ddq = ddq
        self._publish()
        return True

    def _coupled_step(self, current_time, step_size):
        base, r, r_o = self._base()
        x, ddq = arm.step(self._x, self.u1, self.u2, self.tau_ext1, self.tau_ext2,
                          step_size, self._p, base=base, tau_m=(self.tau_m1, self.tau_m2))
        if any((v - v) != 0.0 for v in x):
            self.fail(f"arm state became non-finite in the step from t={current_time:.9g} s")
        self._x = x
        self._ddq = ddq
        self._publish_reaction(base, r, r_o)
        self._publish()
        return True

    def _publish_reaction(self, base, r, r_o):
        x = self._x
        force, moment = arm_base.reaction_wrench((x[0], x[1]), (x[2], x[3]), self._ddq,
                                                 self._p, base,
                                                 (self.tau_ext1, self.tau_ext2))
        moment = tuple(m + c for m, c in zip(moment, arm_base.cross(r_o, force)))
        (self.reaction_fx, self.reaction_fy, self.reaction_fz) = (
            r[i][0] * force[0] + r[i][1] * force[1] + r[i][2] * force[2] for i in range(3))
        self.reaction_mx, self.reaction_my, self.reaction_mz = moment


def _rotation(phi, theta, psi):
    """R_IB (body to inertial) of ZYX Euler angles, as rows."""
    cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    return ((ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
            (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
            (-st, sf * ct, cf * ct))
