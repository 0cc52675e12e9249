"""The shipped gains files say where they come from, and run at the step they were made at.

Every parameters file under ``scenarios/gains/`` carries a ``[tuning-provenance]`` table
(:data:`cam_cosim.scenario.toml_writer.PROVENANCE_TABLE`): ``method = "tuned"`` (written by
``cam-cosim tune``: the scenario, the control step, the seed and the budget), ``"hand"``
(chosen by hand, at a step) or ``"paper"`` (the paper's Table 2, which states no step). A
tuned or hand-set file is used only where its controllers step at the step it was made at:
gains tuned at 1 ms are not evaluated at 0.1 ms (docs/cases.md, "The step").
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from cam_cosim.scenario.parse import read_scenario
from cam_cosim.scenario.toml_writer import PROVENANCE_TABLE

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
GAINS = sorted((SCENARIOS / "gains").rglob("*.toml"))
TUNED_KEYS = {"scenario", "step_s", "algorithm", "seed", "seeds", "runs", "population",
              "iterations", "evaluations", "objective", "value"}


def _provenance(path: Path) -> dict:
    return tomllib.loads(path.read_text()).get(PROVENANCE_TABLE, {})


def _scenarios():
    """The shipped scenarios (not the parameters files under gains/)."""
    return sorted(p for p in SCENARIOS.rglob("*.toml") if "gains" not in p.parts
                  and p.name != "example_gains.toml")


def _files_of(instance) -> set[Path]:
    """The parameters files an instance's values came from."""
    return {Path(o.file).resolve() for o in instance.origins.values()
            if o.file != "command line" and not o.key.startswith(("instances.", "compare."))}


def _uses():
    """``(scenario, variant, slot, gains file, control step s)`` of every slot of every
    shipped scenario that takes a parameters file, leaving out the slots its own [tune]
    tunes (there the tuner sets the gains). Scenarios are read as the parser reads them:
    what they extend merged in."""
    out = []
    for path in _scenarios():
        system = read_scenario(path)
        step = system.simulation.step
        tuned = {name.split(".", 1)[0] for name in (system.tune.names if system.tune else ())}
        slots = [("base", name, inst) for name, inst in system.instances.items()]
        for variant, vt in system.variants.items():
            slots += [(variant, name, inst) for name, inst in vt.instances.items()]
        for variant, name, inst in slots:
            if name in tuned:
                continue
            for gains in _files_of(inst):
                out.append((str(path.relative_to(SCENARIOS)), variant, name, gains,
                            step * inst.rate))
    return out


@pytest.mark.parametrize("path", GAINS, ids=[str(p.relative_to(SCENARIOS)) for p in GAINS])
def test_every_gains_file_says_what_made_it(path):
    prov = _provenance(path)
    assert prov.get("method") in ("tuned", "hand", "paper"), f"{path}: no provenance"
    if prov["method"] == "paper":
        return
    assert prov["step_s"] > 0 and isinstance(prov.get("scenario"), str)
    if prov["method"] == "hand":
        return
    assert TUNED_KEYS <= set(prov), sorted(TUNED_KEYS - set(prov))
    # the scenario that tuned it is shipped, tunes exactly these values at this step
    source = SCENARIOS / f"{prov['scenario']}.toml"
    assert source.is_file(), f"{path}: tuned by {prov['scenario']}, which is not shipped"
    system = read_scenario(source)   # as the parser reads it: what it extends merged in
    tuned = list(system.tune.names)
    values = tomllib.loads(path.read_text())
    for name in tuned:
        inst, param = name.split(".", 1)
        assert param in values[inst], f"{path}: {name} missing"
    rates = {system.instances[n.split(".", 1)[0]].rate for n in tuned}
    assert len(rates) == 1
    assert math.isclose(prov["step_s"], system.simulation.step * rates.pop())
    assert prov["seed"] in prov["seeds"] and len(prov["seeds"]) == prov["runs"]
    assert prov["evaluations"] <= prov["population"] * (prov["iterations"] + 1)


def test_every_tuned_or_hand_set_file_runs_at_the_step_it_was_made_at():
    wrong = []
    for scenario, variant, slot, gains, step in _uses():
        prov = _provenance(gains)
        if prov.get("method") in ("tuned", "hand") and not math.isclose(step,
                                                                         prov["step_s"]):
            wrong.append(f"{scenario} [{variant}] {slot}: {gains.name} made at "
                         f"{prov['step_s']} s, run at {step} s")
    assert not wrong, "\n".join(wrong)
    assert len(_uses()) > 20   # the walk finds the shipped slots
