"""FMU adapter: 6-DOF quadrotor plant with the X rotor mixer of paper eq. (8).

Dynamics, frames and defaults are those of :mod:`cam_cosim_fmus.models.quadrotor` (inertial z
up; body x forward, y left, z up; ZYX Euler angles; full rigid-body Euler equations; rotor
1 rear left, 2 rear right, 3 front right, 4 front left). Fixed-step RK4 with
``ceil(h / h_max)`` internal steps per communication step, inputs held, and a ground
constraint at ``z = 0``.

The vehicle starts level and at rest at ``(x0, y0, z0)`` with heading ``psi0``; the rotors
start at the (limited) rotor commands present at the end of initialization. All
parameters are ``fixed``.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models import quadrotor as quad
from cam_cosim_fmus.models.integrators import MAX_SUBSTEPS

# name, unit, description, min, max
_PARAMETERS = (
    ("m", "kg", "total mass (airframe plus arm; airframe only if the arm's reaction "
     "force is fed into fx, fy, fz)", 0.0, None),
    ("Ixx", "kg.m2", "principal inertia about body x", 0.0, None),
    ("Iyy", "kg.m2", "principal inertia about body y", 0.0, None),
    ("Izz", "kg.m2", "principal inertia about body z", 0.0, None),
    ("k_t", "N.s2/rad2", "rotor thrust coefficient: thrust = k_t w^2", 0.0, None),
    ("k_m", "N.m.s2/rad2", "rotor drag-torque coefficient: torque = k_m w^2", 0.0, None),
    ("l", "m", "distance from the centre of mass to each rotor (X configuration)", 0.0, None),
    ("w_min", "rad/s", "lowest rotor speed; commands are limited to [w_min, w_max]", 0.0, None),
    ("w_max", "rad/s", "highest rotor speed", 0.0, None),
    ("tau_rotor", "s", "rotor speed time constant (first-order lag); 0 = ideal rotors",
     0.0, None),
    ("g", "m/s2", "gravitational acceleration, along inertial -z", 0.0, None),
    ("h_max", "s", "largest internal RK4 step; the FMU takes ceil(h/h_max) steps per "
     "communication step h", 0.0, None),
)

_OUTPUTS = (
    ("x", "m", "position along inertial x"),
    ("y", "m", "position along inertial y"),
    ("z", "m", "altitude (inertial z, up); the ground is z = 0"),
    ("vx", "m/s", "velocity along inertial x"),
    ("vy", "m/s", "velocity along inertial y"),
    ("vz", "m/s", "velocity along inertial z (up)"),
    ("phi", "rad", "roll angle (ZYX Euler)"),
    ("theta", "rad", "pitch angle (ZYX Euler; positive tilts the thrust towards +x)"),
    ("psi", "rad", "yaw angle (ZYX Euler; positive counter-clockwise seen from above)"),
    ("wx", "rad/s", "body rate about body x"),
    ("wy", "rad/s", "body rate about body y"),
    ("wz", "rad/s", "body rate about body z"),
    ("ax", "m/s2", "acceleration along inertial x at the end of the step (inputs held)"),
    ("ay", "m/s2", "acceleration along inertial y at the end of the step (inputs held)"),
    ("az", "m/s2", "acceleration along inertial z at the end of the step (inputs held)"),
    ("dwx", "rad/s2", "body angular acceleration about body x at the end of the step"),
    ("dwy", "rad/s2", "body angular acceleration about body y at the end of the step"),
    ("dwz", "rad/s2", "body angular acceleration about body z at the end of the step"),
)

_EXTERNAL = (
    ("fx", "N", "external force along inertial x"),
    ("fy", "N", "external force along inertial y"),
    ("fz", "N", "external force along inertial z (up)"),
    ("mx", "N.m", "external torque about body x"),
    ("my", "N.m", "external torque about body y"),
    ("mz", "N.m", "external torque about body z"),
)

_ROTORS = ("rear left, counter-clockwise", "rear right, clockwise",
           "front right, counter-clockwise", "front left, clockwise")


class CamQuadrotor(CamFmu):
    """6-DOF quadrotor with rotor mixer, rotor lag and ground contact, integrated with RK4."""

    description = "Quadrotor 6-DOF plant with X mixer, paper eq. (1)-(10)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)
    state_attributes = ("_x",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = quad.DEFAULT_QUADROTOR
        for name, unit, text, vmin, vmax in _PARAMETERS:
            self.add_parameter(name, getattr(defaults, name), unit, text, vmin=vmin,
                               vmax=vmax, tunable=False,
                               max_substeps=MAX_SUBSTEPS if name == "h_max" else None)
        self.add_parameter("x0", 0.0, "m", "initial position along inertial x", tunable=False)
        self.add_parameter("y0", 0.0, "m", "initial position along inertial y", tunable=False)
        self.add_parameter("z0", 0.0, "m", "initial altitude (0 = on the ground)", vmin=0.0,
                           tunable=False)
        self.add_parameter("psi0", 0.0, "rad", "initial yaw", tunable=False)
        for i, where in enumerate(_ROTORS, start=1):
            self.add_input(f"w{i}", 0.0, "rad/s", f"rotor {i} speed command ({where})")
        # The external wrench is zero unless something (the arm's reaction) is connected.
        for name, unit, text in _EXTERNAL:
            self.add_input(name, 0.0, unit, text, optional=True)
        for name, unit, text in _OUTPUTS:
            self.add_output(name, 0.0, unit, text)
        self._p = defaults
        self._x = quad.initial_state(p=defaults)
        self._publish()

    def _parameters(self) -> quad.QuadrotorParameters:
        try:
            return quad.QuadrotorParameters(**{name: getattr(self, name)
                                               for name, *_ in _PARAMETERS})
        except ValueError as exc:
            self.fail(str(exc))

    def _publish(self) -> None:
        (self.x, self.y, self.z, self.vx, self.vy, self.vz, self.phi, self.theta, self.psi,
         self.wx, self.wy, self.wz) = quad.outputs(self._x)
        # The accelerations a coupled arm needs: the derivative at the end of the step, with
        # the inputs held (the rotor commands as the step limited them).
        lo, hi = self._p.w_min, self._p.w_max
        w = tuple(min(max(v, lo), hi) for v in (self.w1, self.w2, self.w3, self.w4))
        d = quad.derivatives(self._x, w, (self.fx, self.fy, self.fz),
                             (self.mx, self.my, self.mz), self._p)
        self.ax, self.ay, self.az = d[3], d[4], d[5]
        self.dwx, self.dwy, self.dwz = d[9], d[10], d[11]

    def exit_initialization_mode(self):
        self.check_range()
        self._p = self._parameters()
        try:
            self._x = quad.initial_state(self.x0, self.y0, self.z0, self.psi0,
                                         (self.w1, self.w2, self.w3, self.w4), self._p)
        except ValueError as exc:
            self.fail(str(exc))
        self._publish()

    def on_state_restored(self):
        self._x = self.restored_vector("_x", len(quad.initial_state(p=quad.DEFAULT_QUADROTOR)))
        self._p = self._parameters()

    def do_step(self, current_time, step_size):
        x = quad.step(self._x, (self.w1, self.w2, self.w3, self.w4),
                      (self.fx, self.fy, self.fz), (self.mx, self.my, self.mz),
                      step_size, self._p)
        if any((v - v) != 0.0 for v in x):
            self.fail(f"quadrotor state became non-finite in the step from "
                      f"t={current_time:.9g} s")
        self._x = x
        self._publish()
        return True
