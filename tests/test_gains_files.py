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


def _tuning_scenario(prov: dict) -> Path | None:
    """The shipped scenario a provenance names (its file, anywhere under scenarios/)."""
    found = sorted(SCENARIOS.rglob(f"{prov['scenario']}.toml"))
    return found[0] if len(found) == 1 else None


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
    source = _tuning_scenario(prov)
    assert source is not None, f"{path}: tuned by {prov['scenario']}, which is not shipped"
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


#: A tuned gain this close to a bound of the search that made it (a fraction of the bound's
#: value) is on the bound: the search wanted to go further. The issue's 0.1 % leaves out the
#: rigid profile's PID ctrl2.kd, 29.74 against 30 (0.86 %), which is as much on it.
ON_BOUND = 0.01
#: The table of a gains file that says, per ``instance.parameter`` on a bound, why the
#: bound is physical (or numerical), so that the search could not go further.
BOUND_NOTES = "bound-notes"


def gains_on_bounds(values: dict, names, bounds) -> list[tuple[str, float, float]]:
    """``(name, value, bound)`` of each tuned gain within :data:`ON_BOUND` of a bound of
    its search that the gains file's :data:`BOUND_NOTES` table does not explain."""
    notes = values.get(BOUND_NOTES, {})
    out = []
    for name, (lo, hi) in zip(names, bounds):
        inst, param = name.split(".", 1)
        v = float(values[inst][param])
        for bound in (lo, hi):
            if abs(v - bound) <= ON_BOUND * abs(bound) and not (
                    isinstance(notes.get(name), str) and notes[name].strip()):
                out.append((name, v, bound))
    return out


def test_a_gain_on_a_bound_is_found_unless_a_note_says_why():
    names, bounds = ["c.k2", "c.wo"], [(0.1, 500.0), (10.0, 3000.0)]
    on = {"c": {"k2": 499.9998, "wo": 2976.1}}
    assert gains_on_bounds(on, names, bounds) == [("c.k2", 499.9998, 500.0),
                                                  ("c.wo", 2976.1, 3000.0)]
    off = {"c": {"k2": 494.0, "wo": 10.05}}
    assert gains_on_bounds(off, names, bounds) == [("c.wo", 10.05, 10.0)]
    noted = dict(on, **{BOUND_NOTES: {"c.k2": "the torque limit: above it ...",
                                      "c.wo": " "}})
    assert gains_on_bounds(noted, names, bounds) == [("c.wo", 2976.1, 3000.0)]


@pytest.mark.parametrize("path", GAINS, ids=[str(p.relative_to(SCENARIOS)) for p in GAINS])
def test_no_tuned_gain_sits_on_a_bound_of_its_search_without_a_reason(path):
    """docs/cases.md, "No tuned gain on a bound": a shipped tuned gain within 1 % of a
    ``[tune]`` bound of the scenario its provenance names is a search that wanted more,
    unless the gains file's ``[bound-notes]`` says why the bound is physical."""
    prov = _provenance(path)
    if prov.get("method") != "tuned":
        return
    tune = read_scenario(_tuning_scenario(prov)).tune
    values = tomllib.loads(path.read_text())
    on = gains_on_bounds(values, tune.names, tune.bounds)
    assert not on, "\n".join(f"{path.name}: {n} = {v:g} on the bound {b:g} of "
                             f"{prov['scenario']} with no [{BOUND_NOTES}] entry"
                             for n, v, b in on)
