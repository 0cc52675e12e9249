"""FMU adapter "ladrc": joint LADRC (math in :mod:`cam_cosim_fmus.models.ladrc`).

Shared controller interface: inputs ``q_ref``, ``dq_ref``, ``ddq_ref``, ``q``, ``dq`` (``dq``
is unused: the LESO estimates the rate); output ``tau``. ``do_step(t_k, h)`` computes
``tau`` for ``[t_k, t_k + h)`` from the inputs set at ``t_k``; ``h`` is the sample time of
the observer discretisation. Diagnostic outputs give the LESO estimate used for that
``tau``. All outputs are 0 before the first step.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import JointControllerFmu
from cam_cosim_fmus.models.ladrc import ladrc_coefficients, ladrc_step


class CamLadrc(JointControllerFmu):
    """LADRC: tau = (wc^2 (q_ref - z1) + 2 wc (dq_ref - z2) + ddq_ref - z3)/b0, saturated."""

    description = ("Joint LADRC (Gao's bandwidth parameterisation) with a zero-order-hold "
                   "current-observer LESO fed the saturated torque")
    default_experiment = DefaultExperiment(0.0, 1.0, 1e-3)
    make_coefficients = staticmethod(ladrc_coefficients)
    coefficient_parameters = ('b0', 'wc', 'wo', 'tau_max')

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("b0", 1.0 / 0.03, "rad/(N.m.s2)",
                           "input gain of the model ddq = b0*tau + f (about 1/inertia)",
                           vmin=0.0)
        self.add_parameter("wc", 20.0, "rad/s",
                           "controller bandwidth: kp = wc^2, kd = 2*wc", vmin=0.0)
        self.add_parameter("wo", 100.0, "rad/s",
                           "LESO bandwidth: discrete observer poles at exp(-wo*h)", vmin=0.0)
        self.add_parameter("tau_max", 5.0, "N.m",
                           "torque limit: tau is clamped to [-tau_max, tau_max]", vmin=0.0)
        self.add_slot_interface("measured joint rate (unused; keeps the shared controller interface)")
        self.add_output("q_hat", 0.0, "rad", "LESO estimate z1 of the joint angle")
        self.add_output("dq_hat", 0.0, "rad/s", "LESO estimate z2 of the joint rate")
        self.add_output("f_hat", 0.0, "rad/s2",
                        "LESO estimate z3 of the total disturbance f = ddq - b0*tau")

    def do_step(self, current_time, step_size):
        c = self.coefficients(step_size, current_time)
        self.tau, self._state, (self.q_hat, self.dq_hat, self.f_hat) = ladrc_step(
            c, self._state, self.q_ref, self.dq_ref, self.ddq_ref, self.q)
        return True
