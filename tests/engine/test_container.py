"""The whole system as one FMU (cam_cosim.engine.container, ``cam-cosim export --container``).

The containers are built once per module (a few seconds each): Case B ``fntsmc_leso`` as the
scenario has it, the same with ``--set`` overrides, and Case C ``fntsmc_leso`` (with its
flight loop and three rates) twice: with the export's initialization order and with the
scenario's, to show what the order changes.
"""

from __future__ import annotations

import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cam_cosim.cli import main
from cam_cosim.engine import container
from cam_cosim.engine.container import container_info, export_container, initialization_order
from cam_cosim.engine.execution import Execution
from cam_cosim.fmi import native_build
from cam_cosim.fmi.fmu_files import model_description
from cam_cosim.output.results import read_csv
from cam_cosim.scenario.load import load_scenario

REPO = Path(__file__).resolve().parents[2]
CASE_B = REPO / "scenarios" / "case_b.toml"
CASE_C = REPO / "scenarios" / "case_c.toml"

try:
    import fmu_manipulation_toolbox  # noqa: F401
    HAVE_TOOLBOX = True
except ImportError:   # pragma: no cover - the test extra installs it
    HAVE_TOOLBOX = False

_MARKS = (pytest.mark.integration,
          pytest.mark.skipif(not native_build.native_available(),
                             reason="no C compiler: the native FMUs cannot be built here"),
          pytest.mark.skipif(not HAVE_TOOLBOX, reason="the FMU Manipulation Toolbox is not "
                             "installed (pip install -e '.[test]' installs it)"))


def needs_container(test):
    """Marks a test that builds or runs a container: integration, a C compiler, the
    toolbox."""
    for mark in _MARKS:
        test = mark(test)
    return test


def _fmpy_run(path, stop, step, outputs=None):
    """FMPy's simulate_fmu at the scenario's step; the runtime's messages kept."""
    from fmpy import simulate_fmu

    messages = []

    def logger(component, instance, status, category, message):
        messages.append((status, message.decode()))

    result = simulate_fmu(str(path), stop_time=stop, output_interval=step, logger=logger,
                          output=outputs)
    return result, messages


def _at(result, times):
    """The rows of FMPy's result at our recorded times (FMPy records every step)."""
    index = np.searchsorted(result["time"], times - 1e-12)
    assert np.array_equal(result["time"][index], times)
    return result[index]


@pytest.fixture(scope="module")
def built(tmp_path_factory, session_cache):
    """Case B fntsmc_leso: our CSV and the container, both through the command line."""
    out = tmp_path_factory.mktemp("container")
    assert main(["run", str(CASE_B), "--variant", "fntsmc_leso", "--fmus", "native",
                 "--out", str(out / "ours"), "--no-plots", "--no-progress"]) == 0
    fmu = out / "case_b.fmu"
    assert main(["export", str(CASE_B), "--variant", "fntsmc_leso", "--fmus", "native",
                 "--container", "-o", str(fmu)]) == 0
    ours, complete, _ = read_csv(out / "ours" / "fntsmc_leso.csv")
    assert complete
    return out, fmu, ours


@needs_container
def test_the_container_is_a_valid_fmu_that_says_what_it_holds(built, capsys):
    from fmpy.validation import validate_fmu

    out, fmu, ours = built
    assert validate_fmu(str(fmu)) == []
    md = model_description(fmu)
    assert md.modelName == "case_b (fntsmc_leso)"
    assert md.description.startswith("Paper Case B, paper profile: 45 deg joint steps")
    assert "Variant fntsmc_leso: FNTSMC-LESO (ISSA)." in md.description
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 5.0, 1e-4)
    by_causality: dict[str, set] = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, set()).add(v.name)
    # The [record] variables are its outputs, named instance.variable, with their units.
    assert by_causality["output"] == set(ours.dtype.names[1:])
    assert {v.unit for v in md.modelVariables if v.name == "arm.q1"} == {"rad"}
    # Every parameter of every instance, at the scenario's value; the free inputs too.
    values = {v.name: v.start for v in md.modelVariables}
    gains = tomllib.loads((REPO / "scenarios" / "gains" / "tuned_fntsmc_leso.toml").read_text())
    assert values["ctrl1.k1"] == repr(gains["ctrl1"]["k1"])
    assert values["ctrl2.wo"] == repr(gains["ctrl2"]["wo"])
    assert values["ref1.qf"] == "0.7853981633974483" and values["arm.rigid"] == "0"
    assert {"arm.tau_m1", "arm.base_ax"} <= by_causality["input"]
    assert all(n.startswith("link.") for n in by_causality["local"])
    held = container_info(fmu)
    assert (held["scenario"], held["variant"], held["scheduling"]) == (
        "case_b", "fntsmc_leso", "parallel")
    assert held["levels"].split() == ["1:arm,ctrl1,ctrl2", "10:ref1,ref2,dist1,dist2"]
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        assert {"documentation/case_b.json", "documentation/scenario.toml",
                "documentation/licenses/fmu-manipulation-toolbox.txt"} <= names
        assert "Renault" in zf.read("documentation/licenses/fmu-manipulation-toolbox.txt"
                                    ).decode()
    assert main(["info", str(fmu)]) == 0
    text = capsys.readouterr().out
    assert "container of scenario case_b (case_b.toml), variant fntsmc_leso" in text
    assert "holds ref1, ref2, dist1, dist2 (every 10 base steps)" in text
    assert "8 outputs, 14 inputs, 78 parameters" in text


@needs_container
def test_fmpy_runs_the_container_to_our_csv_bit_for_bit(built):
    out, fmu, ours = built
    result, messages = _fmpy_run(fmu, 5.0, 1e-4)
    rows = _at(result, ours["time"])
    for name in ours.dtype.names[1:]:
        assert np.array_equal(rows[name], ours[name]), name   # the bound: 0, every bit
    # What the runtime logs when instantiated, for the container and its sub-container
    # (docs/other-tools.md explains each): nothing else, and no call failed.
    assert sorted(set(messages)) == sorted({
        (1, "FMUContainer 'V2.0'"), (3, "Solver configure...."),
        (1, "Container use PARALLEL mode with MONO thread."),
        (1, "rate_10.fmu: FMUContainer 'V2.0'"), (3, "rate_10.fmu: Solver configure...."),
        (1, "rate_10.fmu: Container use PARALLEL mode with MONO thread.")})


@needs_container
def test_our_master_runs_the_container_to_the_same_trajectory(built):
    out, fmu, ours = built
    names = ", ".join(f'"system.{n}"' for n in ours.dtype.names[1:])
    scenario = out / "round_trip.toml"
    scenario.write_text(f'[simulation]\nname = "round_trip"\nstop = 5.0\nstep = 1e-4\n\n'
                        f'[instances.system]\nfmu = "{fmu}"\n\n'
                        f'[record]\ninterval = 1e-3\nvariables = [{names}]\n')
    assert main(["run", str(scenario), "--out", str(out / "rt"), "--no-plots",
                 "--no-progress", "--strict"]) == 0   # strict: its free inputs are optional
    again, complete, _ = read_csv(out / "rt" / "base.csv")
    assert complete and np.array_equal(again["time"], ours["time"])
    for name in ours.dtype.names[1:]:
        assert np.array_equal(again[f"system.{name}"], ours[name]), name


@needs_container
def test_a_parameter_set_before_export_shows_in_the_container(built, tmp_path):
    out, default_fmu, default = built
    sets = ["ctrl1.k1=60.0", "ref2.qf=0.5"]   # a top-level FMU and one in the sub-container
    fmu = tmp_path / "set.fmu"
    assert main(["export", str(CASE_B), "--variant", "fntsmc_leso", "--fmus", "native",
                 "--container", "-o", str(fmu), *sum((["--set", s] for s in sets), [])]) == 0
    values = {v.name: v.start for v in model_description(fmu).modelVariables}
    assert (values["ctrl1.k1"], values["ref2.qf"]) == ("60.0", "0.5")
    scenario = load_scenario(CASE_B, variants=["fntsmc_leso"], fmus="native",
                             overrides=[s for s in sets])
    with Execution(scenario.variant()) as execution:
        ours = execution.run(stop=1.0).data
    result, _ = _fmpy_run(fmu, 1.0, 1e-4)
    rows = _at(result, ours["time"])
    for name in ours.dtype.names[1:]:
        assert np.array_equal(rows[name], ours[name]), name
    n = len(ours)
    assert np.all(rows["ref2.q_ref"][1:] == 0.5)
    assert not np.array_equal(rows["arm.q1"], default["arm.q1"][:n])
    assert not np.array_equal(rows["arm.q2"], default["arm.q2"][:n])


# --------------------------------------------------------------------------- Case C


def _scenario_order(nodes, first, edges, values):
    """The toolbox's order if the export kept the scenario's (sub-containers first)."""
    return sorted(nodes, key=lambda n: n not in first), []


@needs_container
def test_case_c_initialization_order_makes_the_flight_bit_for_bit(tmp_path, session_cache):
    # Take-off is at 1 s; in the scenario's order the rotors start at 0 rad/s instead of
    # the autopilot's 930 rad/s, which shows from 1.003 s on.
    scenario = load_scenario(CASE_C, variants=["fntsmc_leso"], fmus="native")
    resolved = scenario.variant()
    with Execution(resolved) as execution:
        ours = execution.run(stop=2.0).data
    done = export_container(resolved, tmp_path / "case_c.fmu")
    assert done.warnings == [] and done.plan.differing == ()
    assert {m[1] for m in done.messages} >= {
        "Loop of links through the embedded FMU 'autopilot.fmu': it is initialized without "
        "the values its inputs get from the loop.",
        "Input 'Port rate_10.fmu/container.ts_multiplier' is not connected"}
    outputs = [n for n in ours.dtype.names[1:]]
    rows = _at(_fmpy_run(done.path, 2.0, 1e-4, outputs)[0], ours["time"])
    for name in outputs:   # the parameters autopilot.w_min, w_max too
        assert np.array_equal(rows[name], ours[name]), name
    plain = export_container(resolved, tmp_path / "scenario_order.fmu",
                             order=_scenario_order)
    rows = _at(_fmpy_run(plain.path, 2.0, 1e-4, outputs)[0], ours["time"])
    late = ours["time"] > 1.0
    assert np.array_equal(rows["quad.z"][~late], ours["quad.z"][~late])
    assert 0 < np.max(np.abs(rows["quad.z"] - ours["quad.z"])) < 1e-12


def test_initialization_order_starts_each_loop_where_our_master_gives_zero():
    # Case C's flight loop: the quadrotor's rotor-speed inputs are 930 rad/s in our
    # master's initialization, the autopilot's state inputs 0.
    edges = [("quad", "autopilot", "autopilot.z"), ("flight", "autopilot", "autopilot.z_ref"),
             ("autopilot", "quad", "quad.w1")]
    values = {"autopilot.z": 0.0, "autopilot.z_ref": 0.0, "quad.w1": 930.1}
    order, differing = initialization_order(["quad", "autopilot", "flight"], (), edges,
                                            values)
    assert order == ["flight", "autopilot", "quad"] and differing == []
    # Sub-containers are ranked first whatever their place in the loop.
    order, differing = initialization_order(["quad", "autopilot", "flight"], {"quad"},
                                            edges, values)
    assert order[0] == "quad" and differing == ["quad.w1"]
    # No FMU of the loop gets zeros (a negative zero is not what the container gives):
    # the first in scenario order of those with the fewest, and what differs.
    values["autopilot.z"] = -0.0
    order, differing = initialization_order(["quad", "autopilot", "flight"], (), edges,
                                            values)
    assert order == ["flight", "quad", "autopilot"] and differing == ["quad.w1"]


# --------------------------------------------------------------------------- refusals

_REFUSED = """
[simulation]
stop = 1.0
step = 1e-3
fmus = "native"

[instances.arm]
fmu = "manipulator"
[instances.ref]
fmu = "joint_reference"
[instances.ctrl]
fmu = "pid"
rate = 10

[[connections]]
from = "ref.q_ref"
to = "ctrl.q_ref"
[[connections]]
from = "arm.q1"
to = "ctrl.q"
gain = 2.0
[[connections]]
from = "ctrl.tau"
to = "arm.u1"

[[events]]
time = 0.5
set = "arm.tau_ext1"
value = 1.0
"""


@pytest.mark.integration
@pytest.mark.skipif(not native_build.native_available(), reason="needs a C compiler")
def test_what_a_container_cannot_be_is_refused_with_every_reason(tmp_path, cli_cache,
                                                                 capsys):
    path = tmp_path / "refused.toml"
    path.write_text(_REFUSED)
    fmu = tmp_path / "refused.fmu"
    assert main(["export", str(path), "--container", "-o", str(fmu)]) == 2
    err = capsys.readouterr().err
    assert "4 problems in scenario" in err
    assert "events[0]: arm.tau_ext1 at 0.5 s: a container FMU has no scenario events" in err
    assert "connections[1]: arm.q1 -> ctrl.q with gain 2.0" in err
    assert "connections[0]: ref.q_ref (rate 1) feeds ctrl.q_ref (rate 10)" in err
    assert "connections[1]: arm.q1 (rate 1) feeds ctrl.q (rate 10)" in err
    assert not fmu.exists() and list(tmp_path.iterdir()) == [path]


@pytest.mark.integration
def test_pythonfmu_scenarios_are_refused(tmp_path, cli_cache, capsys):
    path = tmp_path / "python.toml"
    path.write_text('[simulation]\nstop = 1.0\nstep = 1e-3\n\n[instances.ctrl]\nfmu = "pid"\n')
    fmu = tmp_path / "python.fmu"
    assert main(["export", str(path), "--container", "-o", str(fmu)]) == 2
    err = capsys.readouterr().err
    assert "simulation.fmus: the built-in FMUs of ctrl are the pythonfmu set" in err
    assert "--fmus native" in err
    assert not fmu.exists()


def test_the_output_file_and_the_toolbox_are_checked_first(tmp_path, capsys, monkeypatch):
    assert main(["export", str(CASE_B), "--container", "-o", str(tmp_path / "x.ssp")]) == 2
    assert "expected a file ending in .fmu (--container writes one FMU)" in \
        capsys.readouterr().err
    assert main(["export", str(CASE_B), "-o", str(tmp_path / "x.fmu")]) == 2
    assert "(or give --container to write one FMU)" in capsys.readouterr().err

    def missing(name):
        raise container.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(container.metadata, "version", missing)
    with pytest.raises(container.UsageError, match=r"pip install 'cam-cosim\[container\]'"):
        container._toolbox()
    monkeypatch.setattr(container.metadata, "version", lambda name: "2.1.0")
    with pytest.raises(container.UsageError, match="tested with fmu-manipulation-toolbox"):
        container._toolbox()


def test_the_pinned_toolbox_is_the_one_the_extras_install():
    import tomllib

    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    assert container.TOOLBOX_REQUIREMENT in extras["container"]
    assert container.TOOLBOX_REQUIREMENT in extras["test"]
