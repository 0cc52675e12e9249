"""Scenario inheritance (``extends``, ``drop``): tables merged key by key, the variant's
overrides on top, problems said where they were written; and the shipped scenarios that
inherit resolve to exactly what their old full copies resolved to.

``tests/data/resolved_before.json.gz`` holds, for every scenario shipped before the
scenarios inherited (and the two test fixtures), the system its full copy described at
commit 65af9ed: :func:`described` of it, written by the same function. A parameter read
from a parameters file is held as that file and key (not its value), so that retuned gains
do not touch the comparison, while everything the scenario itself says is compared value
for value, key order included.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from cam_cosim.errors import ScenarioError
from cam_cosim.scenario.parse import parse_scenario, read_scenario
from cam_cosim.scenario.toml_writer import dump_scenario, scenario_document

REPO = Path(__file__).resolve().parents[2]
BEFORE = REPO / "tests" / "data" / "resolved_before.json.gz"

#: Where each scenario of before lives now (the same path unless it moved).
NOW = {}


def described(system, root: Path = REPO) -> dict:
    """The resolved description of a system (:func:`scenario_document`), with each
    parameter that came from a parameters file written as ``<file: key>``."""
    doc = scenario_document(system)

    def slots(tables, instances):
        for name, table in tables.items():
            origins = instances[name].origins
            params = {}
            for param, value in table["parameters"].items():
                origin = origins.get(param)
                if (origin is not None and origin.file != "command line"
                        and not origin.key.startswith(("instances.", "compare."))):
                    rel = Path(origin.file).resolve().relative_to(root).as_posix()
                    params[param] = f"<{rel}: {origin.key}>"
                else:
                    params[param] = value
            table["parameters"] = params

    slots(doc["instances"], system.instances)
    for variant, entry in doc.get("compare", {}).items():
        slots(entry["instances"], system.variants[variant].instances)
    return doc


def _before() -> dict:
    return json.loads(gzip.decompress(BEFORE.read_bytes()))


@pytest.mark.parametrize("old", sorted(_before()))
def test_each_scenario_resolves_to_what_its_full_copy_resolved_to(old):
    before = _before()[old]
    path = REPO / NOW.get(old, old)
    parsed = parse_scenario(path)
    assert not parsed.problems, parsed.problems
    now = described(parsed.system)
    # Equal as data and in order (variants, instances, parameters run in this order).
    assert json.dumps(now, indent=0) == json.dumps(before, indent=0), old


def test_the_comparison_sees_a_changed_value():
    before = _before()["scenarios/case_b.toml"]
    parsed = parse_scenario(REPO / "scenarios" / "case_b.toml", ["arm.rigid=1"])
    assert json.dumps(described(parsed.system)) != json.dumps(before)
