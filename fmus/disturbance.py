"""FMU adapter "disturbance": zero / cosine / seeded Gaussian torque
(math in :mod:`cam_cosim_fmus.models.disturbance`).

Timing: the output available at communication point ``t_k`` is the torque held over
``[t_k, t_k + h)``: the cosine evaluated at ``t_k``, or noise sample number ``k`` (``k`` counts
communication steps from the start; it is the only internal state, so a reset restarts the
same sequence and a restored FMU state continues it exactly). ``do_step(t, h)`` therefore
sets the output for ``t + h`` and sample ``k + 1``; initialization sets sample 0 at the
start time.
"""

import math

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models.disturbance import check_interval, disturbance_torque


class CamDisturbance(CamFmu):
    """Disturbance torque: mode 0 zero, 1 A cos(omega t + phase) + offset, 2 Gaussian."""

    description = ("Joint disturbance torque held over each communication step: zero (mode 0),"
                   " cosine (mode 1) or seeded, reproducible Gaussian noise (mode 2)")
    default_experiment = DefaultExperiment(0.0, 1.0, 1e-3)
    state_attributes = ("_k",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._start_time = 0.0
        self._k = 0
        self.add_parameter("mode", 0, "1", "0 zero, 1 cosine, 2 Gaussian noise",
                           vmin=0, vmax=2, integer=True)
        self.add_parameter("amplitude", 2.0, "N.m", "cosine amplitude (mode 1)")
        self.add_parameter("omega", math.pi, "rad/s", "cosine angular frequency (mode 1)")
        self.add_parameter("phase", 0.0, "rad", "cosine phase (mode 1)")
        self.add_parameter("offset", 0.0, "N.m", "constant added in modes 1 and 2")
        self.add_parameter("sigma", 1.0, "N.m", "noise standard deviation (mode 2)",
                           vmin=0.0)
        self.add_parameter("seed", 0, "1", "noise seed (mode 2): same seed, same sequence",
                           integer=True)
        self.add_parameter("clip", 0.0, "N.m",
                           "noise clip: |tau - offset| <= clip if clip > 0 (mode 2)", vmin=0.0)
        self.add_parameter("t_on", 0.0, "s", "switch-on time: tau = 0 before")
        self.add_output("tau", 0.0, "N.m", "disturbance torque (sign: the plant's tau_ext)")

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._start_time = start_time

    def exit_initialization_mode(self):
        self.check_range()
        self._k = 0
        self._evaluate(self._start_time)

    def _evaluate(self, t):
        try:
            self.tau = disturbance_torque(t, self._k, self.mode, self.amplitude, self.omega,
                                          self.phase, self.offset, self.sigma, self.seed,
                                          self.clip, self.t_on)
        except ValueError as exc:
            self.fail(f"t = {t:.9g} s: {exc}")

    def do_step(self, current_time, step_size):
        self._k += 1
        self._evaluate(current_time + step_size)
        return True

    def on_state_restored(self):
        k = self._k
        if isinstance(k, bool) or not isinstance(k, int):
            self.fail(f"restored state: _k = {k!r} is not an integer")
        try:
            check_interval(k)
        except ValueError as exc:
            self.fail(f"restored state: {exc}")
