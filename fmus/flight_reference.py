"""FMU adapter: take-off-to-hover reference for the quadrotor autopilot (paper Case C).

:func:`cam_cosim_fmus.models.flight_reference.flight_reference`: a quintic climb from ``z = 0`` to
``z_hover`` starting at ``t_takeoff`` and lasting ``T_climb``; ``x``, ``y`` and yaw held. The
outputs after ``do_step(t, h)`` are the reference at ``t + h``; after initialization, at the
start time. All parameters are ``fixed``.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models import flight_reference as fr

# name, unit, description, min, max
_PARAMETERS = (
    ("x_hold", "m", "held x position reference (inertial)", None, None),
    ("y_hold", "m", "held y position reference (inertial)", None, None),
    ("psi_hold", "rad", "held yaw reference", None, None),
    ("z_hover", "m", "hover altitude at the end of the climb", 0.0, None),
    ("t_takeoff", "s", "time the climb starts", None, None),
    ("T_climb", "s", "duration of the climb", 0.0, None),
)

_OUTPUTS = (
    ("x_ref", "m", "x position reference"),
    ("y_ref", "m", "y position reference"),
    ("z_ref", "m", "altitude reference (quintic climb, then hold)"),
    ("psi_ref", "rad", "yaw reference"),
    ("vz_ref", "m/s", "vertical rate reference (derivative of z_ref)"),
    ("az_ref", "m/s2", "vertical acceleration reference (second derivative of z_ref)"),
)


class CamFlightReference(CamFmu):
    """Take-off-to-hover reference: smooth climb, then hold."""

    description = "Quadrotor take-off to hover reference (quintic climb, then hold)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = fr.DEFAULT_FLIGHT_REFERENCE
        for name, unit, text, vmin, vmax in _PARAMETERS:
            self.add_parameter(name, getattr(defaults, name), unit, text, vmin=vmin,
                               vmax=vmax, tunable=False)
        for name, unit, text in _OUTPUTS:
            self.add_output(name, 0.0, unit, text)
        self._p = defaults
        self._start = 0.0
        self._publish(0.0)

    def _parameters(self) -> fr.FlightReferenceParameters:
        try:
            return fr.FlightReferenceParameters(**{n: getattr(self, n)
                                                   for n, *_ in _PARAMETERS})
        except ValueError as exc:
            self.fail(str(exc))

    def _publish(self, t: float) -> None:
        (self.x_ref, self.y_ref, self.z_ref, self.psi_ref,
         self.vz_ref, self.az_ref) = fr.flight_reference(t, self._p)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start = start_time

    def exit_initialization_mode(self):
        self.check_range()
        self._p = self._parameters()
        self._publish(self._start)

    def on_state_restored(self):
        self._p = self._parameters()

    def do_step(self, current_time, step_size):
        self._publish(current_time + step_size)
        return True
