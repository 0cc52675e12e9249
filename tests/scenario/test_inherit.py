"""Scenario inheritance (``extends``, ``drop``): tables merged key by key, the variant's
overrides on top, problems said where they were written; and the shipped scenarios that
inherit resolve to exactly what their old full copies resolved to.

``tests/data/resolved_before.json.gz`` holds, for every scenario shipped before the
scenarios inherited (and the two test fixtures), the system its full copy described (the
copies of main at the merge of issue 29, 65af9ed's with the retuned gains' changes):
:func:`described` of it, written by the same function. A parameters file is held by its
path (its contents are the gains', retuned at will), while everything the scenario itself
says is compared value for value, key order included.
"""

from __future__ import annotations

import gzip
import json
from dataclasses import replace
from pathlib import Path

import pytest

from cam_cosim.errors import ScenarioError
from cam_cosim.scenario.parse import parse_scenario, read_scenario
from cam_cosim.scenario.resolve import resolve
from cam_cosim.scenario.toml_writer import dump_scenario, scenario_document

REPO = Path(__file__).resolve().parents[2]
BEFORE = REPO / "tests" / "data" / "resolved_before.json.gz"

#: Where each scenario of before lives now (the same path unless it moved).
NOW = {f"scenarios/{case}_rigid.toml": f"scenarios/rigid/{case}.toml"
       for case in ("case_a", "case_b", "case_b_undisturbed", "case_b_montecarlo", "case_c",
                    "case_c_coupled")}


def described(system, root: Path = REPO) -> dict:
    """The resolved description of a system (:func:`scenario_document`), each instance's
    parameters split into those the scenario (or the command line) sets, value for value,
    and the parameters files it reads (their contents are theirs, not the scenario's)."""
    doc = scenario_document(system)
    doc.pop("margins", None)   # [margins] came after the snapshot: a table added, not moved
    for key in ("ms_max", "margin_weight"):   # [tune]'s margin condition came after it too
        doc.get("tune", {}).pop(key, None)

    def slots(tables, instances):
        for name, table in tables.items():
            origins = instances[name].origins
            own, files = {}, []
            for param, value in table["parameters"].items():
                origin = origins.get(param)
                if (origin is not None and origin.file != "command line"
                        and not origin.key.startswith(("instances.", "compare."))):
                    rel = Path(origin.file).resolve().relative_to(root).as_posix()
                    if rel not in files:
                        files.append(rel)
                else:
                    own[param] = value
            table["parameters"] = own
            table["parameters_files"] = files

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


# --------------------------------------------------------------------------- semantics

PARENT = """\
# The parent: a small system.
[simulation]
name = "parent"
description = "the parent's own"
start = 0.0
stop = 2.0
step = 0.01

[instances.arm]
fmu = "manipulator"
parameters = { m1 = 1.0, rigid = 0 }

[instances.ctrl1]
fmu = "fntsmc_leso"
parameters_file = "gains.toml"

[instances.ref]
fmu = "joint_reference"
rate = 2

[[connections]]
from = "ref.q_ref"
to = "ctrl1.q_ref"

[[connections]]
from = "ctrl1.tau"
to = "arm.u1"

[record]
variables = ["arm.q1", "ctrl1.tau"]
interval = 0.02

[compare.a]
label = "A"

[compare.b]
label = "B"
instances.ctrl1 = { parameters = { k1 = 3.0 } }

[compare.c]
label = "C"
"""

GAINS = "[ctrl1]\nk1 = 1.0\nk2 = 2.0\n"


def tree(tmp_path, child: str, parent: str = PARENT, child_name: str = "child.toml"):
    (tmp_path / "base").mkdir(exist_ok=True)
    (tmp_path / "base" / "parent.toml").write_text(parent)
    (tmp_path / "base" / "gains.toml").write_text(GAINS)
    path = tmp_path / child_name
    path.write_text(child)
    return path


def problems(path, *args, **kw):
    return parse_scenario(path, *args, **kw).problems


def test_tables_merge_key_by_key_the_file_winning(tmp_path):
    system = read_scenario(tree(tmp_path, """\
extends = "base/parent.toml"
[simulation]
step = 0.02
[instances.arm]
parameters = { rigid = 1 }
[instances.dist]
fmu = "disturbance"
"""))
    assert (system.simulation.stop, system.simulation.step) == (2.0, 0.02)
    arm = system.instances["arm"]
    assert arm.fmu == "manipulator" and arm.parameters == {"m1": 1.0, "rigid": 1}
    assert list(system.instances) == ["arm", "ctrl1", "ref", "dist"]   # new keys after
    assert system.instances["ref"].rate == 2
    # the parent's parameters file, read from the parent's folder
    assert system.instances["ctrl1"].parameters == {"k1": 1.0, "k2": 2.0}
    origin = system.instances["ctrl1"].origins["k1"]
    assert Path(origin.file) == tmp_path / "base" / "gains.toml"
    assert arm.origins["m1"].file == str((tmp_path / "base" / "parent.toml").resolve())
    assert system.extends == ((tmp_path / "base" / "parent.toml").resolve(),)


def test_name_and_description_are_each_file_s_own(tmp_path):
    system = read_scenario(tree(tmp_path, 'extends = "base/parent.toml"\n'))
    assert system.name == "child" and system.simulation.description == ""


def test_connections_merge_by_their_input_and_other_arrays_are_replaced_whole(tmp_path):
    path = tree(tmp_path, """\
extends = "base/parent.toml"
[[connections]]
from = "arm.q1"
to = "ctrl1.q"
[[connections]]
from = "ctrl1.tau"
to = "arm.u1"
gain = -1.0
[[connections]]
from = "arm.q2"
to = "ctrl1.bad"
gain = "x"
[record]
variables = ["arm.q*"]
""")
    found = problems(path)
    assert [(p.file, p.key) for p in found] == [(str(path), "connections[3].gain")]
    system = parse_scenario(path).system
    assert [(c.source, c.target, c.gain) for c in system.connections] == [
        ("ref.q_ref", "ctrl1.q_ref", 1.0), ("ctrl1.tau", "arm.u1", -1.0),
        ("arm.q1", "ctrl1.q", 1.0)]
    assert system.key_files["connections[0]"] == str((tmp_path / "base" / "parent.toml")
                                                     .resolve())
    assert "connections[1]" not in system.key_files   # replaced here, in its place
    assert system.record.variables == ("arm.q*",) and system.record.interval == 0.02


def test_an_instance_that_names_another_fmu_replaces_the_inherited_one_in_place(tmp_path):
    system = read_scenario(tree(tmp_path, """\
extends = "base/parent.toml"
[instances.ctrl1]
fmu = "pid"
parameters = { kp = 5.0 }
[compare.b]
instances.ctrl1 = { fmu = "ladrc" }
"""))
    assert list(system.instances) == ["arm", "ctrl1", "ref"]
    assert system.instances["ctrl1"].fmu == "pid"
    assert system.instances["ctrl1"].parameters == {"kp": 5.0}   # no parameters_file left
    assert system.variants["b"].instances["ctrl1"].fmu == "ladrc"
    assert system.variants["b"].instances["ctrl1"].parameters == {}
    assert system.variants["b"].label == "B"


def test_drop_leaves_inherited_keys_out_and_a_table_declared_again_starts_afresh(tmp_path):
    system = read_scenario(tree(tmp_path, """\
extends = "base/parent.toml"
drop = ["compare.a", "compare.b", "record.interval", 'instances.arm.parameters.m1']
[compare.b]
label = "B again"
"""))
    assert list(system.variants) == ["c", "b"]
    assert system.variants["b"].instances == {} and system.variants["b"].label == "B again"
    assert system.record.interval is None
    assert system.instances["arm"].parameters == {"rigid": 0}


def test_a_drop_of_what_is_not_inherited_or_without_extends_is_a_problem(tmp_path):
    found = problems(tree(tmp_path, 'extends = "base/parent.toml"\n'
                                    'drop = ["compare.zzz", "not a key", 3]\n'))
    assert [(p.key, p.file) for p in found] == [("drop[0]", str(tmp_path / "child.toml"))] * 1 \
        + [("drop[1]", str(tmp_path / "child.toml")), ("drop[2]", str(tmp_path / "child.toml"))]
    assert "nothing to drop" in found[0].message and "parent.toml" in found[0].message
    (alone,) = problems(tree(tmp_path, PARENT.replace('[simulation]', 'drop = ["record"]\n'
                                                                       '[simulation]'),
                             child_name="base/alone.toml"))
    assert alone.key == "drop" and "extends none" in alone.message


def test_a_problem_in_an_inherited_key_names_the_file_that_wrote_it(tmp_path):
    parent = PARENT + '\n[metrics]\nunit = "furlong"\n'
    found = problems(tree(tmp_path, 'extends = "base/parent.toml"\n[simulation]\nstep = "x"\n',
                          parent))
    where = {p.key: p.file for p in found}
    assert where["metrics.unit"] == str((tmp_path / "base" / "parent.toml").resolve())
    assert where["simulation.step"] == str(tmp_path / "child.toml")


def test_a_syntax_error_in_the_extended_file_names_it(tmp_path):
    found = problems(tree(tmp_path, 'extends = "base/parent.toml"\n', "[simulation\n"))
    assert [(p.file, p.key) for p in found] == [
        (str((tmp_path / "base" / "parent.toml").resolve()), "<syntax>")]


@pytest.mark.parametrize("value, fragment", [
    ('"nope.toml"', "nope.toml"), ("3", "expected the path"), ('"x.ssp"', "TOML scenario"),
])
def test_extends_must_name_a_toml_scenario_that_is_there(tmp_path, value, fragment):
    (found,) = problems(tree(tmp_path, f"extends = {value}\n"))
    assert found.key == "extends" and fragment in found.message


def test_a_cycle_is_refused_naming_the_files(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    (found,) = problems(tmp_path / "a.toml")
    assert found.key == "extends" and found.file == str((tmp_path / "b.toml").resolve())
    assert "a cycle: a.toml extends b.toml extends a.toml" in found.message
    (tmp_path / "self.toml").write_text('extends = "self.toml"\n')
    (found,) = problems(tmp_path / "self.toml")
    assert "cannot extend itself" in found.message


def test_a_chain_deeper_than_eight_files_is_refused(tmp_path):
    (tmp_path / "f8.toml").write_text(PARENT)
    for i in range(8):
        (tmp_path / f"f{i}.toml").write_text(f'extends = "f{i + 1}.toml"\n')
    (found,) = problems(tmp_path / "f0.toml")
    assert found.key == "extends" and "more than 8 files" in found.message
    (tmp_path / "f7.toml").write_text('extends = "f8.toml"\n')   # f1 .. f8: eight files
    (gains := tmp_path / "gains.toml").write_text(GAINS)
    assert gains.exists() and problems(tmp_path / "f1.toml") == []


def test_the_command_line_reaches_simulation_keys(tmp_path):
    path = tree(tmp_path, 'extends = "base/parent.toml"\n')
    system = read_scenario(path, ["simulation.step=0.02", "arm.m1=2.0"])
    assert system.simulation.step == 0.02 and system.instances["arm"].parameters["m1"] == 2.0
    assert read_scenario(path, {"simulation.fmus": "native"}).simulation.fmus == "native"
    found = problems(path, ["simulation.step=x", "a:simulation.stop=3",
                            "simulation.nope=1"])
    shown = {(p.file, p.key) for p in found}
    assert ("command line", "--set simulation.step") in shown
    assert ("command line", "--set simulation.nope") in shown
    assert ("command line", "--set") in shown   # a variant may not change [simulation]
    with pytest.raises(ScenarioError, match="--set simulation.step: expected a positive"):
        read_scenario(path, ["simulation.step=x"])


def test_the_flat_scenario_extends_nothing_and_loads_back_to_the_same_system(tmp_path):
    path = tree(tmp_path, 'extends = "base/parent.toml"\n[instances.arm]\n'
                          'parameters = { rigid = 1 }\n')
    system = read_scenario(path)
    text = dump_scenario(system)
    assert "extends" not in text.split("\n", 1)[1] and "drop" not in text
    assert text.splitlines()[0].endswith(
        f"child.toml, which extends {(tmp_path / 'base' / 'parent.toml').resolve()}.")
    flat = tmp_path / "elsewhere" / "flat.toml"
    flat.parent.mkdir()
    flat.write_text(text)
    again = read_scenario(flat)
    assert again.instances == system.instances and again.variants == system.variants
    assert again.extends == ()


def test_what_the_resolver_finds_is_said_where_the_key_was_written(tmp_path):
    parent = PARENT.replace("interval = 0.02", "interval = 0.015")   # no multiple of 0.01
    path = tree(tmp_path, 'extends = "base/parent.toml"\n', parent)
    system = read_scenario(path, ["simulation.step=-1.0"])
    assert system.key_files["simulation.step"] == "command line"
    assert system.key_files["record.interval"] == str((tmp_path / "base" / "parent.toml")
                                                      .resolve())
    with pytest.raises(ScenarioError) as info:
        resolve(replace(system, instances={}, variants={}))
    assert ("command line", "--set simulation.step") in {(p.file, p.key)
                                                          for p in info.value.problems}
