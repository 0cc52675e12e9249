"""Pure-Python slaves with a known loop, for the margins' tests: a sampled double
integrator (``J ddq = u - tau_m``, exact over a step with the input held) under a discrete
PD, in a system the margins measurement can run (:func:`pd_loop_system`)."""

from cam_cosim.scenario.resolve import resolve
from cam_cosim.scenario.system import Connection, Instance, Record, Simulation, System
from cosim_testkit import MockSlave, MockVar

__all__ = ["J", "H", "KP", "KD", "K12", "DoubleIntegrator", "PD", "TunedPD", "TwoAxes", "pd_loop_system",
           "two_axes_system"]

J, H = 0.05, 1e-3          # kg.m^2, s
KP, KD = 2.0, 0.4           # N.m/rad, N.m.s/rad


class DoubleIntegrator(MockSlave):
    """``J ddq = u - tau_m``, exact over a step with the input held (ZOH)."""

    SPEC = (MockVar("u", "input"), MockVar("tau_m", "input"),
            MockVar("u_max", "parameter", "fixed", 5.0), MockVar("q0", "parameter", "fixed", 0.0),
            MockVar("q", "output"), MockVar("dq", "output"))

    def on_init(self):
        self["q"] = self["q0"]

    def step(self, t, h):
        a = (self["u"] - self["tau_m"]) / J
        self["q"] = self["q"] + h * self["dq"] + 0.5 * h * h * a
        self["dq"] = self["dq"] + h * a


class PD(MockSlave):
    """``u_k = -(KP q_k + KD (q_k - q_{k-1}) / h)``, published at once (as the FMUs)."""

    SPEC = (MockVar("q", "input"), MockVar("u", "output"))

    def on_init(self):
        self._prev = None

    def step(self, t, h):
        q = self["q"]
        prev = q if self._prev is None else self._prev
        self["u"] = -(KP * q + KD * (q - prev) / h)
        self._prev = q


def pd_loop_system():
    """``(resolved system, make_slave)`` of the loop: the plant ``plant`` (inputs ``u``,
    ``tau_m``), the controller ``pd``."""
    classes = {"plant": DoubleIntegrator, "pd": PD}
    system = System(simulation=Simulation(0.0, 1.0, H),
                    instances={n: Instance(n, "mock") for n in classes},
                    connections=(Connection("plant.q", "pd.q"), Connection("pd.u", "plant.u")),
                    record=Record(("plant.q",)))
    variables = {n: c(n).variables for n, c in classes.items()}
    resolved = resolve(system, variables=variables, build=None)
    return resolved, (lambda inst: classes[inst.name](inst.name))




K12 = 0.3                   # N.m/rad: the spring between the two axes of TwoAxes


class TwoAxes(MockSlave):
    """Two double integrators ``J ddq_i = u_i - tau_m_i - K12 (q_i - q_j)`` coupled by a
    spring, each exact over a step for its own input held (the spring's force held too:
    a linear, coupled two-joint plant)."""

    SPEC = (MockVar("u1", "input"), MockVar("u2", "input"), MockVar("tau_m1", "input"),
            MockVar("tau_m2", "input"), MockVar("u_max", "parameter", "fixed", 5.0),
            MockVar("q1", "output"), MockVar("q2", "output"))

    def on_init(self):
        self._dq = [0.0, 0.0]

    def step(self, t, h):
        q = [self["q1"], self["q2"]]
        for i, (u, tau) in enumerate((("u1", "tau_m1"), ("u2", "tau_m2"))):
            a = (self[u] - self[tau] - K12 * (q[i] - q[1 - i])) / J
            self[f"q{i + 1}"] = q[i] + h * self._dq[i] + 0.5 * h * h * a
            self._dq[i] = self._dq[i] + h * a


class TunedPD(MockSlave):
    """:class:`PD` with its gains as parameters ``kp`` (N.m/rad) and ``kd`` (N.m.s/rad)."""

    SPEC = (MockVar("q", "input"), MockVar("u", "output"),
            MockVar("kp", "parameter", "fixed", KP), MockVar("kd", "parameter", "fixed", KD))

    def on_init(self):
        self._prev = None

    def step(self, t, h):
        q = self["q"]
        prev = q if self._prev is None else self._prev
        self["u"] = -(self["kp"] * q + self["kd"] * (q - prev) / h)
        self._prev = q


def two_axes_system():
    """``(resolved system, make_slave)``: the plant ``plant`` (:class:`TwoAxes`) under two
    PD controllers ``pd1`` and ``pd2`` (:class:`TunedPD`)."""
    classes = {"plant": TwoAxes, "pd1": TunedPD, "pd2": TunedPD}
    system = System(simulation=Simulation(0.0, 1.0, H),
                    instances={n: Instance(n, "mock") for n in classes},
                    connections=(Connection("plant.q1", "pd1.q"), Connection("pd1.u", "plant.u1"),
                                 Connection("plant.q2", "pd2.q"), Connection("pd2.u", "plant.u2")),
                    record=Record(("plant.q1",)))
    variables = {n: c(n).variables for n, c in classes.items()}
    resolved = resolve(system, variables=variables, build=None)
    return resolved, (lambda inst: classes[inst.name](inst.name))
