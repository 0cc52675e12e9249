"""Putting a foreign controller FMU in a slot needs nothing but an edit of the scenario.

The FMU here is built in the test from its own source with plain pythonfmu: it is not one of
ours (no cam-cosim base class, no units, pythonfmu's default model description).
"""

from __future__ import annotations

import shutil
import uuid
from pathlib import Path

import numpy as np
import pytest

from cam_cosim.engine.execution import Execution
from cam_cosim.scenario.load import load_scenario

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]

FOREIGN_PD = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class {cls}(Fmi2Slave):
    """A PD joint controller written without cam-cosim."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp = 60.0
        self.kd = 0.8
        self.limit = 5.0
        self.q_ref = self.dq_ref = self.ddq_ref = self.q = self.dq = 0.0
        self.tau = 0.0
        for name in ("kp", "kd", "limit"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        for name in ("q_ref", "dq_ref", "ddq_ref", "q", "dq"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.register_variable(Real("tau", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        u = self.kp * (self.q_ref - self.q) + self.kd * (self.dq_ref - self.dq)
        self.tau = max(-self.limit, min(self.limit, u))
        return True
'''


@pytest.fixture(scope="module")
def foreign_fmu(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp("foreign")
    cls = f"ForeignPd{uuid.uuid4().hex[:8]}"   # unique: FMUs share one module cache
    script = folder / f"{cls.lower()}.py"
    script.write_text(FOREIGN_PD.format(cls=cls))
    return FmuBuilder.build_FMU(script, dest=folder / "out")


def test_swapping_a_slot_needs_only_the_scenario(tmp_path, foreign_fmu, cli_cache):
    shutil.copytree(ROOT / "tests" / "data" / "case_b_1ms", tmp_path / "scenarios")
    fmu_dir = tmp_path / "scenarios" / "third_party"
    fmu_dir.mkdir()
    shutil.copy(foreign_fmu, fmu_dir / "pd.fmu")
    scenario = tmp_path / "scenarios" / "case_b_cable.toml"
    # The only change: a variant that names the foreign FMU (a path relative to the
    # scenario) in both controller slots, with its own parameters.
    scenario.write_text(scenario.read_text() + '''
[compare.foreign_pd]
label = "third-party PD"
instances.ctrl1 = { fmu = "third_party/pd.fmu", parameters = { kp = 60.0, kd = 0.8 } }
instances.ctrl2 = { fmu = "third_party/pd.fmu", parameters = { kp = 40.0, kd = 0.5 } }
''')
    loaded = load_scenario(scenario, variants=["foreign_pd"])
    with Execution(loaded.variant("foreign_pd")) as ex:
        result = ex.run(stop=1.0)
    assert result.complete, result.error
    d = result.data
    # The command for [t_k, t_k+h) is the foreign law on the values at t_k, read at t_k+1
    # (Jacobi). At t_0 the arm is at rest, so only the proportional term acts.
    assert d["ctrl1.tau"][0] == 0.0
    expected = np.clip(60.0 * (d["ref1.q_ref"][0] - d["arm.q1"][0]), -5.0, 5.0)
    assert d["ctrl1.tau"][1] == pytest.approx(expected)
    # and the loop it closes is stable and tracks the step (it is a real controller)
    late = d["time"] > 0.8
    assert np.all(np.abs(d["ref1.q_ref"][late] - d["arm.q1"][late]) < 0.1)
    assert np.abs(d["ctrl2.tau"]).max() <= 5.0
