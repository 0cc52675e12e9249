"""FMU adapter "fntsmc_leso": joint FNTSMC-LESO, paper eq. (18)-(26)
(math in :mod:`cam_cosim_fmus.models.fntsmc`).

Shared controller interface: inputs ``q_ref``, ``dq_ref``, ``ddq_ref``, ``q``, ``dq`` (``dq``
used only with ``use_dq = 1``); output ``tau``. ``do_step(t_k, h)`` computes ``tau`` for
``[t_k, t_k + h)`` from the inputs set at ``t_k``; ``h`` is the sample time of the observer
discretisation. Diagnostic outputs: the sliding variable and the LESO estimate used for
that ``tau``. All outputs are 0 before the first step.

Defaults: ``wo``, ``beta``, ``k1``, ``k2`` are joint 1 of the paper's Table 2; ``gamma`` = 1.5
and ``p`` = 0.5 as the paper's section 4.1 gives them (r1 = r2 = 1.5, p1 = p2 = 0.5);
``sig_tanh`` = 1, the printed sig of eq. (20); ``mbar`` is about the joint-side inertia of
joint 1 of the project's arm; ``tau_max`` its motor limit.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import JointControllerFmu
from cam_cosim_fmus.models.fntsmc import fntsmc_coefficients, fntsmc_step


class CamFntsmcLeso(JointControllerFmu):
    """FNTSMC-LESO: tau = Mbar(ddq_ref - z3 + sig(de)^(2-g)/(beta g)) + k1 s + k2 sig(s)^p."""

    description = ("Joint fast nonsingular terminal sliding-mode control with a zero-order-"
                   "hold current-observer LESO, e = q_ref - q, s = e + beta*sig(de)^gamma")
    default_experiment = DefaultExperiment(0.0, 1.0, 1e-3)
    make_coefficients = staticmethod(fntsmc_coefficients)
    coefficient_parameters = ('mbar', 'wo', 'beta', 'gamma', 'k1', 'k2', 'p', 'tau_max', 'literal_eq22', 'sig_tanh', 'use_dq')

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("mbar", 0.03, "kg.m2",
                           "nominal joint inertia Mbar of u = Mbar*ddq + N; LESO b0 = 1/Mbar",
                           vmin=0.0)
        self.add_parameter("wo", 500.25, "rad/s",
                           "LESO bandwidth: discrete observer poles at exp(-wo*h)", vmin=0.0)
        self.add_parameter("beta", 0.045, "1",
                           "surface gain beta > 0 of s = e + beta*sig(de)^gamma "
                           "(unit s^gamma with rad as 1)", vmin=0.0)
        self.add_parameter("gamma", 1.5, "1", "surface exponent, 1 <= gamma < 2",
                           vmin=1.0, vmax=2.0)
        self.add_parameter("k1", 9.55, "N.m/rad", "linear reaching gain (torque per rad of s)",
                           vmin=0.0)
        self.add_parameter("k2", 394.70, "N.m",
                           "terminal reaching gain: torque k2*sig(s)^p (N.m per rad^p)",
                           vmin=0.0)
        self.add_parameter("p", 0.5, "1", "reaching-law exponent, 0 < p <= 1",
                           vmin=0.0, vmax=1.0)
        self.add_parameter("tau_max", 5.0, "N.m",
                           "torque limit: tau is clamped to [-tau_max, tau_max]", vmin=0.0)
        self.add_parameter("literal_eq22", 0, "1",
                           "equivalent-control coefficient: 0 correct 1/(beta*gamma), "
                           "1 beta*gamma as printed in the paper's eq. (22)",
                           vmin=0, vmax=1, integer=True)
        self.add_parameter("sig_tanh", 1, "1",
                           "sig(x)^a: 1 the paper's printed |x|^a*tanh(x) (eq. 20, the "
                           "default), 0 the exact |x|^a*sign(x)",
                           vmin=0, vmax=1, integer=True)
        self.add_parameter("use_dq", 0, "1",
                           "rate error from: 0 the LESO estimate z2, 1 the dq input",
                           vmin=0, vmax=1, integer=True)
        self.add_slot_interface("measured joint rate (used if use_dq = 1)")
        self.add_output("s", 0.0, "rad", "sliding variable s = e + beta*sig(de)^gamma")
        self.add_output("q_hat", 0.0, "rad", "LESO estimate z1 of the joint angle")
        self.add_output("dq_hat", 0.0, "rad/s", "LESO estimate z2 of the joint rate")
        self.add_output("f_hat", 0.0, "rad/s2",
                        "LESO estimate z3 of x3 = -N/Mbar (the paper's x3)")

    def do_step(self, current_time, step_size):
        c = self.coefficients(step_size, current_time)
        self.tau, self._state, (self.q_hat, self.dq_hat, self.f_hat), self.s = fntsmc_step(
            c, self._state, self.q_ref, self.dq_ref, self.ddq_ref, self.q, self.dq)
        return True
