"""FMU adapter: cascaded PID autopilot (position outer loop, attitude inner loop).

The control law is :func:`cam_cosim_fmus.models.autopilot.autopilot_step`. Each ``do_step(t, h)``
is one controller sample: it reads the references and measurements set at ``t``, integrates
the errors over ``h`` and publishes the rotor commands at once (the same timing as the joint
controllers): with a Gauss-Seidel order autopilot-before-plant the plant gets them for
``[t, t + h)``, with Jacobi one step later. At the end of initialization the commands are
computed from the initial inputs without integrating.

Gains are per unit mass or inertia (position: 1/s^2, 1/s^3, 1/s on m; attitude: the same on
rad); see ``docs/models.md`` for their design and for why the paper's Table 3 values are
not the defaults. All parameters are ``fixed``.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models import autopilot as ap

_AXES = {"x": "x position", "y": "y position", "z": "altitude", "phi": "roll",
         "theta": "pitch", "psi": "yaw"}
_GAIN_UNITS = {"kp": ("1/s2", "proportional gain"), "ki": ("1/s3", "integral gain"),
               "kd": ("1/s", "derivative gain (on the measured rate)")}

# name, unit, description, min, max
_MODEL_PARAMETERS = (
    ("m_est", "kg", "mass estimate, for the hover thrust feedforward", 0.0, None),
    ("Ixx_est", "kg.m2", "inertia estimate about body x", 0.0, None),
    ("Iyy_est", "kg.m2", "inertia estimate about body y", 0.0, None),
    ("Izz_est", "kg.m2", "inertia estimate about body z", 0.0, None),
    ("k_t", "N.s2/rad2", "rotor thrust coefficient assumed by the inverse mixer", 0.0, None),
    ("k_m", "N.m.s2/rad2", "rotor drag-torque coefficient assumed by the inverse mixer",
     0.0, None),
    ("l", "m", "rotor arm length assumed by the inverse mixer", 0.0, None),
    ("w_min", "rad/s", "lowest rotor speed command", 0.0, None),
    ("w_max", "rad/s", "highest rotor speed command", 0.0, None),
    ("g", "m/s2", "gravitational acceleration", 0.0, None),
    ("tilt_max", "rad", "largest commanded tilt of the thrust from vertical", 0.0, 1.5),
    ("a_int_max", "m/s2", "bound on each position integrator's contribution", 0.0, None),
    ("alpha_int_max", "rad/s2", "bound on each attitude integrator's contribution",
     0.0, None),
    ("z_landed", "m", "below this altitude the vehicle counts as landed: integrators "
     "frozen, level attitude, yaw error ignored", 0.0, None),
)

_REFERENCES = (
    ("x_ref", "m", "x position reference (inertial)"),
    ("y_ref", "m", "y position reference (inertial)"),
    ("z_ref", "m", "altitude reference (inertial z, up)"),
    ("psi_ref", "rad", "yaw reference"),
    ("vz_ref", "m/s", "vertical rate reference (feedforward)"),
    ("az_ref", "m/s2", "vertical acceleration reference (feedforward)"),
)

_MEASUREMENTS = (
    ("x", "m", "measured x position"), ("y", "m", "measured y position"),
    ("z", "m", "measured altitude"), ("vx", "m/s", "measured x velocity"),
    ("vy", "m/s", "measured y velocity"), ("vz", "m/s", "measured vertical velocity"),
    ("phi", "rad", "measured roll"), ("theta", "rad", "measured pitch"),
    ("psi", "rad", "measured yaw"), ("wx", "rad/s", "measured body rate about x"),
    ("wy", "rad/s", "measured body rate about y"), ("wz", "rad/s", "measured body rate about z"),
)

_OUTPUTS = (
    ("w1", "rad/s", "rotor 1 speed command (rear left)"),
    ("w2", "rad/s", "rotor 2 speed command (rear right)"),
    ("w3", "rad/s", "rotor 3 speed command (front right)"),
    ("w4", "rad/s", "rotor 4 speed command (front left)"),
    ("U1", "N", "commanded thrust, before rotor saturation"),
    ("U2", "N.m", "commanded roll torque, before rotor saturation"),
    ("U3", "N.m", "commanded pitch torque, before rotor saturation"),
    ("U4", "N.m", "commanded yaw torque, before rotor saturation"),
    ("phi_d", "rad", "roll set-point from the position loop"),
    ("theta_d", "rad", "pitch set-point from the position loop"),
)

_GAIN_NAMES = tuple(f"{k}_{axis}" for axis in _AXES for k in ("kp", "ki", "kd"))


class CamAutopilot(CamFmu):
    """Cascaded PID position/attitude autopilot producing rotor speed commands."""

    description = "Cascaded PID quadrotor autopilot (position outer, attitude inner)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)
    state_attributes = ("_s",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = ap.DEFAULT_AUTOPILOT
        for name in _GAIN_NAMES:
            kind, axis = name.split("_", 1)
            unit, what = _GAIN_UNITS[kind]
            self.add_parameter(name, getattr(defaults, name), unit,
                               f"{_AXES[axis]} loop {what}", vmin=0.0, tunable=False)
        for name, unit, text, vmin, vmax in _MODEL_PARAMETERS:
            self.add_parameter(name, getattr(defaults, name), unit, text, vmin=vmin,
                               vmax=vmax, tunable=False)
        for name, unit, text in _REFERENCES + _MEASUREMENTS:
            # The feedforwards may stay unconnected: zero is a set-point reference.
            self.add_input(name, 0.0, unit, text, optional=name in ("vz_ref", "az_ref"))
        for name, unit, text in _OUTPUTS:
            self.add_output(name, 0.0, unit, text)
        self._p = defaults
        self._s = ap.INITIAL_STATE
        self._compute(0.0)

    def _parameters(self) -> ap.AutopilotParameters:
        names = _GAIN_NAMES + tuple(n for n, *_ in _MODEL_PARAMETERS)
        try:
            return ap.AutopilotParameters(**{n: getattr(self, n) for n in names})
        except ValueError as exc:
            self.fail(str(exc))

    def _compute(self, h: float) -> None:
        ref = (self.x_ref, self.y_ref, self.z_ref, self.psi_ref, self.vz_ref, self.az_ref)
        meas = (self.x, self.y, self.z, self.vx, self.vy, self.vz,
                self.phi, self.theta, self.psi, self.wx, self.wy, self.wz)
        self._s, w, info = ap.autopilot_step(self._s, ref, meas, h, self._p)
        self.w1, self.w2, self.w3, self.w4 = w
        self.U1, self.U2, self.U3, self.U4, self.phi_d, self.theta_d = info

    def exit_initialization_mode(self):
        self.check_range()
        self._p = self._parameters()
        self._s = ap.INITIAL_STATE
        self._compute(0.0)

    def on_state_restored(self):
        self._s = self.restored_vector("_s", len(ap.INITIAL_STATE))
        self._p = self._parameters()

    def do_step(self, current_time, step_size):
        self._compute(step_size)
        return True
