"""FMU adapter "pid": joint PID controller (math in :mod:`cam_cosim_fmus.models.pid`).

Shared controller interface: inputs ``q_ref``, ``dq_ref``, ``ddq_ref``, ``q``, ``dq``; output
``tau``. ``do_step(t_k, h)`` computes ``tau`` for the interval ``[t_k, t_k + h)`` from the
inputs set at ``t_k`` (so the master can read it right after the step) and uses ``h`` as the
sample time; coefficients are recomputed only when ``h`` or a parameter changes. ``tau`` is
0 before the first step.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import JointControllerFmu
from cam_cosim_fmus.models.pid import pid_coefficients, pid_step


class CamPid(JointControllerFmu):
    """Joint PID: tau = kp*e + I + kd*(dq_ref - rate) + kff*ddq_ref, saturated at tau_max."""

    description = ("Joint PID, e = q_ref - q: filtered derivative (backward Euler) on the rate "
                   "error, conditional-integration anti-windup, optional acceleration "
                   "feed-forward, torque limit")
    default_experiment = DefaultExperiment(0.0, 1.0, 1e-3)
    make_coefficients = staticmethod(pid_coefficients)
    coefficient_parameters = ('kp', 'ki', 'kd', 'tf', 'tau_max', 'kff', 'use_dq')

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("kp", 10.0, "N.m/rad", "proportional gain on e = q_ref - q",
                           vmin=0.0)
        self.add_parameter("ki", 5.0, "N.m/(rad.s)", "integral gain", vmin=0.0)
        self.add_parameter("kd", 0.6, "N.m.s/rad", "derivative gain on dq_ref - rate",
                           vmin=0.0)
        self.add_parameter("tf", 0.005, "s", "derivative filter time constant (0: none)",
                           vmin=0.0)
        self.add_parameter("tau_max", 5.0, "N.m",
                           "torque limit: tau is clamped to [-tau_max, tau_max]", vmin=0.0)
        self.add_parameter("kff", 0.0, "N.m.s2/rad",
                           "reference acceleration feed-forward gain (0: off)")
        self.add_parameter("use_dq", 0, "1",
                           "rate source: 0 filtered derivative of q, 1 the dq input",
                           vmin=0, vmax=1, integer=True)
        self.add_slot_interface("measured joint rate (used if use_dq = 1)")

    def do_step(self, current_time, step_size):
        c = self.coefficients(step_size, current_time)
        self.tau, self._state = pid_step(c, self._state, self.q_ref, self.dq_ref,
                                         self.ddq_ref, self.q, self.dq)
        return True
