"""Case C as shipped: the flight follows its reference, the noise is the seed's, and the
coupled scenario carries the arm's weight through the reaction."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim_fmus.models import flight_reference as fr

pytestmark = pytest.mark.integration

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.fixture(scope="module")
def case_c(session_cache):
    return cam_cosim.load_scenario(SCENARIOS / "case_c.toml")


def test_the_quadrotor_climbs_along_its_reference_while_the_arm_holds(case_c):
    out = cam_cosim.run(case_c, "table2", stop=2.5)
    assert out.complete, out.error
    d = out.data
    t = d["time"]
    z_ref = np.array([fr.flight_reference(tk, fr.DEFAULT_FLIGHT_REFERENCE)[2] for tk in t])
    np.testing.assert_allclose(d["flight.z_ref"], z_ref, atol=1e-12)
    assert d["quad.z"][-1] > 0.3     # airborne and climbing at 2.5 s (z_ref = 0.326 m)
    assert np.max(np.abs(d["quad.z"] - z_ref)) < 0.01
    # the joints hold 0 against the noise: on the paper profile Table 2's gains limit-cycle
    # about it (docs/cases.md), a few degrees each way, centred within a degree
    assert abs(np.mean(d["arm.q1"])) < np.radians(1.0)
    assert np.radians(1.0) < np.max(np.abs(d["arm.q1"])) < np.radians(15.0)
    assert np.std(d["dist1.tau"]) > 0.3


def test_the_same_seed_gives_the_same_run_and_another_seed_another(case_c):
    a = cam_cosim.run(case_c, "table2", stop=0.5).data
    b = cam_cosim.run(case_c, "table2", stop=0.5).data
    assert a.tobytes() == b.tobytes()
    c = cam_cosim.run(case_c, "table2", stop=0.5, parameters={"dist1.seed": 11}).data
    assert not np.array_equal(a["dist1.tau"], c["dist1.tau"])
    np.testing.assert_array_equal(a["dist2.tau"], c["dist2.tau"])
    # a new sample every 0.1 s: five different values in the first half second
    assert len(np.unique(a["dist1.tau"][:-1])) == 5


def test_coupled_the_arm_weighs_on_the_quadrotor_through_its_reaction(session_cache):
    scenario = cam_cosim.load_scenario(SCENARIOS / "rigid" / "case_c_coupled.toml",
                                       overrides=["dist1.sigma=0", "dist2.sigma=0"])
    out = cam_cosim.run(scenario, "table2", stop=2.5)
    assert out.complete, out.error
    d = out.data
    links = 0.1 + 0.08   # the arm model's link masses (kg)
    # hanging at rest on the ground, then climbing: the links' weight (and inertia) pulls
    # down on the mount; no sideways force, no moment without motion
    assert d["arm.reaction_fz"][0] == pytest.approx(-links * 9.81, rel=1e-9)
    np.testing.assert_allclose(d["arm.reaction_fx"], 0.0, atol=1e-9)
    np.testing.assert_allclose(d["arm.reaction_my"], 0.0, atol=1e-9)
    assert d["quad.z"][-1] > 0.3
    # the autopilot lifts 2.06 kg with a 1.88 kg body: it tracks the climb as uncoupled
    z_ref = d["flight.z_ref"]
    assert np.max(np.abs(d["quad.z"] - z_ref)) < 0.01
