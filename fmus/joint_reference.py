"""FMU adapter "joint_reference": joint step / cycloidal reference
(math in :mod:`cam_cosim_fmus.models.joint_reference`).

Timing: the outputs available at communication point ``t_k`` (after initialization for
``t_0``, after ``do_step(t_{k-1}, h)`` otherwise) are the reference *at* ``t_k``; a master
holds them over ``[t_k, t_k + h)``. So ``do_step(t, h)`` sets the outputs to the value at
``t + h``, and initialization to the value at the start time.
"""

from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models.joint_reference import joint_reference


class CamJointReference(CamFmu):
    """Joint reference: mode 0 step q0 -> qf at t_step, mode 1 cycloid q0 -> qf over duration."""

    description = ("Joint reference angle, rate and acceleration: step (mode 0) or "
                   "cycloidal motion (mode 1), sampled at each communication point")
    default_experiment = DefaultExperiment(0.0, 1.0, 1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._start_time = 0.0
        self.add_parameter("mode", 0, "1", "0 step, 1 cycloidal", vmin=0, vmax=1,
                           integer=True)
        self.add_parameter("q0", 0.0, "rad", "initial angle (before the step / motion)")
        self.add_parameter("qf", 0.0, "rad", "final angle (after the step / motion)")
        self.add_parameter("t_step", 0.0, "s", "step time (mode 0): q_ref = qf from t_step")
        self.add_parameter("t0", 0.0, "s", "start of the cycloidal motion (mode 1)")
        self.add_parameter("duration", 1.0, "s", "duration of the cycloidal motion (mode 1)",
                           vmin=0.0)
        self.add_output("q_ref", 0.0, "rad", "reference joint angle")
        self.add_output("dq_ref", 0.0, "rad/s",
                        "reference joint rate (0 for a step: its impulse is omitted)")
        self.add_output("ddq_ref", 0.0, "rad/s2", "reference joint acceleration")

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._start_time = start_time

    def exit_initialization_mode(self):
        self.check_range()
        self._evaluate(self._start_time)

    def _evaluate(self, t):
        try:
            self.q_ref, self.dq_ref, self.ddq_ref = joint_reference(
                t, self.mode, self.q0, self.qf, self.t_step, self.t0, self.duration)
        except ValueError as exc:
            self.fail(f"t = {t:.9g} s: {exc}")

    def do_step(self, current_time, step_size):
        self._evaluate(current_time + step_size)
        return True
