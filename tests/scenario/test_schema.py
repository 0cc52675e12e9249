"""The one schema: the parser takes its keys from it, the docs' key tables are rendered
from it (and checked in, not stale), and the commented example shows every key of it.

Run as a script, it rewrites the tables of docs/scenario_format.md from the schema::

    python tests/scenario/test_schema.py
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest

from cam_cosim.scenario import parse
from cam_cosim.scenario.paper import _FIGURE_KEYS, _TABLE_KEYS, _VALUE_KEYS
from cam_cosim.scenario.parse import read_scenario
from cam_cosim.scenario.schema import SCHEMA, expected, render_docs, render_table
from cam_cosim.scenario.system import Metrics, Simulation, TuneSpec

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs" / "scenario_format.md"
EXAMPLE = REPO / "scenarios" / "example_commented.toml"


def test_the_parser_checks_the_keys_of_the_schema():
    assert parse._TOP_KEYS == expected("")
    assert parse._SIMULATION_KEYS == expected("simulation")
    assert parse._INSTANCE_KEYS == expected("instances")
    assert parse._METRICS_KEYS == expected("metrics")
    assert parse._PLOT_GROUP_KEYS == expected("plots.groups")
    assert (_TABLE_KEYS, _VALUE_KEYS, _FIGURE_KEYS) == (
        expected("paper"), expected("paper.values"), expected("paper.figures"))


def test_every_key_has_its_type_default_meaning_and_expected_form():
    for table in SCHEMA.values():
        names = [k.name for k in table.keys]
        assert len(names) == len(set(names)), table.name
        for key in table.keys:
            assert key.type and key.default and key.meaning and key.expected, (table.name, key)
            assert "|" not in key.type + key.default + key.meaning, (table.name, key.name)
            if key.required:
                assert key.default == "required", (table.name, key.name)


def test_the_documented_defaults_are_those_of_the_description():
    """A default in the docs is the one a scenario without the key gets."""
    shown = {t: {k.name: k.default for k in SCHEMA[t].keys} for t in SCHEMA}

    def literal(text):
        return tomllib.loads(f"v = {text.strip('`')}")["v"]

    for name, value in (("start", Simulation().start), ("algorithm", Simulation().algorithm),
                        ("time_grid", Simulation().time_grid), ("fmus", Simulation().fmus)):
        assert literal(shown["simulation"][name]) == value, name
    assert literal(shown["metrics"]["settling_band"]) == Metrics().settling_band
    spec = {f.name: f.default for f in fields(TuneSpec)}
    for name in ("objective", "effort_weight", "saturation_weight", "algorithm", "population",
                 "iterations", "runs", "seed", "penalty", "conditions", "aggregate"):
        assert literal(shown["tune"][name]) == spec[name], name
    assert math.isclose(literal(shown["tune"]["penalty"]), spec["penalty"])


def test_the_docs_key_tables_are_rendered_from_the_schema_and_not_stale():
    text = DOCS.read_text()
    assert render_docs(text) == text, (
        "docs/scenario_format.md is stale: run python tests/scenario/test_schema.py")
    blocks = re.findall(r"<!-- schema:([a-z._]*) -->", text)
    assert sorted(blocks) == sorted(["builtins"] + ["top" if t == "" else t for t in SCHEMA])
    for name in SCHEMA:
        assert render_table(name) in text


def test_a_stale_table_is_noticed(tmp_path):
    text = DOCS.read_text().replace("| `stop` | number (s) | required |",
                                    "| `stop` | number (s) | optional |")
    assert render_docs(text) != text


def _example_keys() -> dict[str, set[str]]:
    """Per schema table, the keys the commented example sets."""
    doc = tomllib.loads(EXAMPLE.read_text())

    def union(items):
        return set().union(*map(set, items)) if items else set()

    return {
        "": set(doc),
        "simulation": set(doc["simulation"]),
        "instances": union(doc["instances"].values()),
        "connections": union(doc["connections"]),
        "record": set(doc["record"]),
        "events": union(doc["events"]),
        "metrics": set(doc["metrics"]),
        "metrics.errors": union(doc["metrics"]["errors"]),
        "plots": set(doc["plots"]),
        "plots.groups": union(doc["plots"]["groups"]),
        "compare": union(doc["compare"].values()),
        "tune": set(doc["tune"]),
        "sweep": set(doc["sweep"]),
        "margins": set(doc["margins"]),
        "margins.joints": union(doc["margins"]["joints"]),
        "paper": set(doc["paper"]),
        "paper.values": union(doc["paper"]["values"]),
        "paper.figures": union(doc["paper"]["figures"]),
    }


def test_the_commented_example_loads_and_shows_every_key_of_the_schema():
    system = read_scenario(EXAMPLE)
    assert system.metrics.unit_label == "deg"
    assert math.isclose(system.metrics.unit_scale, 180 / math.pi)
    assert set(system.variants) == {"fntsmc_leso", "ladrc", "pid", "fntsmc_fast_observer"}
    text = EXAMPLE.read_text()
    set_keys = _example_keys()
    # What cannot be set in this one file is shown commented out: what it would extend,
    # `variant` (it needs a variant to tune), the trajectory (the arm has no 3D path) and
    # the two other forms of [sweep].
    commented = {"": {"extends", "drop"}, "tune": {"variant"},
                 "plots": {"trajectory", "trajectory_reference"},
                 "sweep": {"points", "samples", "distributions"}}
    for name, table in SCHEMA.items():
        keys = {k.name for k in table.keys}
        assert set_keys[name] == keys - commented.get(name, set()), name
        for key in commented.get(name, ()):
            assert f"# {key} = " in text, key


@pytest.mark.parametrize("name", sorted(SCHEMA))
def test_every_table_renders(name):
    rendered = render_table(name)
    assert rendered.count("\n") == len(SCHEMA[name].keys) + 2


if __name__ == "__main__":
    text = DOCS.read_text()
    new = render_docs(text)
    if new != text:
        DOCS.write_text(new)
    print(f"{DOCS}: {'rewritten' if new != text else 'up to date'}")
