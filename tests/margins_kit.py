"""Pure-Python slaves with a known loop, for the margins' tests: a sampled double
integrator (``J ddq = u - tau_m``, exact over a step with the input held) under a discrete
PD, in a system the margins measurement can run (:func:`pd_loop_system`)."""

from cam_cosim.scenario.resolve import resolve
from cam_cosim.scenario.system import Connection, Instance, Record, Simulation, System
from cosim_testkit import MockSlave, MockVar

__all__ = ["J", "H", "KP", "KD", "DoubleIntegrator", "PD", "pd_loop_system"]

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


