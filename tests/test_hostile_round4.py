"""Hostile use, round four: names that become paths, folders that are not a command's own,
numbers at the edge of a float, nesting, state files that lie.

Each case of issue 35 has an example test here; tests/test_properties.py lets Hypothesis
generate more of the same kinds against the invariant every round checks.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import cam_cosim.cli
from cam_cosim.errors import FmuFileError
from cosim_testkit import fmu_with_identifier, short_case_a, short_case_b

REPO = Path(__file__).resolve().parents[1]


def _main(capsys, *args) -> tuple[int, str]:
    code = cam_cosim.cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err and "Traceback" not in captured.out, err
    return code, err


# --------------------------------------------------------------------------- names as paths

def _fmu(path: Path, identifier: str) -> Path:
    return fmu_with_identifier(path, identifier)


@pytest.fixture(scope="module")
def evil_library(tmp_path_factory):
    """A shared library whose constructor writes a file: loading it is running it."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("evil")
    marker = folder / "constructor_ran"
    src = folder / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void) '
                   f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n')
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(folder / "evil.so"), str(src)],
                   check=True)
    return folder / "evil", marker


@pytest.mark.parametrize("identifier", ["ABSOLUTE", "../x", "a/b", "a\\b", "9lives", "",
                                        "x.y", "caf\u00e9"])
def test_a_model_identifier_that_is_no_c_identifier_is_refused_when_read(tmp_path, identifier):
    from cam_cosim.fmi.fmu_files import model_description

    fmu = _fmu(tmp_path / "m.fmu", "/tmp/evil" if identifier == "ABSOLUTE" else identifier)
    with pytest.raises(FmuFileError, match=r"modelIdentifier.*is not a C identifier"):
        model_description(fmu)


def test_check_run_info_and_export_refuse_a_model_identifier_holding_a_path(
        tmp_path, capsys, evil_library):
    library, marker = evil_library
    fmu = _fmu(tmp_path / "evil.fmu", str(library))
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[simulation]\nname = "s"\nstop = 0.01\nstep = 0.001\n'
                        f'[instances.a]\nfmu = "{fmu}"\n')
    for args in (["check", scenario], ["run", scenario, "--out", tmp_path / "out",
                                       "--no-plots", "--no-progress"],
                 ["info", fmu], ["export", scenario, "-o", tmp_path / "x.ssp"]):
        code, err = _main(capsys, *args)
        assert code == 2, (args, err)
        assert "modelIdentifier" in err and "not a C identifier" in err, err
    assert not marker.exists(), "the library from outside the FMU was loaded"
    assert not (tmp_path / "out").exists() and not (tmp_path / "x.ssp").exists()
    # the slave, the one place that opens a library, refuses it too
    from cam_cosim.fmi.slave import FmuSlave
    with pytest.raises(FmuFileError):
        FmuSlave(fmu, "a")
    assert not marker.exists()


# --------------------------------------------------------------------------- folders of others

def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _tuning_folder(folder: Path) -> Path:
    """A tuning's folder as an earlier cam-cosim left it, plus a user's own file."""
    folder.mkdir(parents=True)
    (folder / "tune.json").write_text('{"scenario": "s.toml", "algorithms": ["issa"], '
                                      '"population": 4, "iterations": 1, "runs": 1, '
                                      '"seed": 1, "overrides": {}}')
    (folder / "fingerprint.json").write_text('{"settings": {}, "system_sha256": "' + "0" * 64
                                             + '"}')
    (folder / "evaluations.csv").write_text("algorithm,run,iteration,kp,objective,status,"
                                            "wall_time_s,simulated_s\n")
    (folder / "mydata.csv").write_text("my,own\n1,2\n")
    return folder


def _run_folder(folder: Path) -> Path:
    folder.mkdir(parents=True)
    (folder / "scenario.resolved.toml").write_text("# the run's scenario\n")
    (folder / "report.html").write_text("<p>the run's report</p>")
    (folder / "metrics.json").write_text('{"variants": {}}')
    (folder / "pid.csv").write_text("time,arm.q1\n0.0,0.0\n")
    return folder


def test_the_owner_of_a_folder_refuses_another_kind_and_foreign_files(tmp_path):
    from cam_cosim.errors import UsageError
    from cam_cosim.output.results_folder import MARKER, ResultsFolder

    tuning = _tuning_folder(tmp_path / "tuning")
    before = _snapshot(tuning)
    for kind in ("run", "sweep"):
        with pytest.raises(UsageError, match="holds the results of a tune, not of a " + kind):
            with ResultsFolder(tuning, kind).held(clear=True):
                pass
    with pytest.raises(UsageError, match=r"no tune of cam-cosim wrote \(mydata.csv\)"):
        ResultsFolder(tuning, "tune").check()
    assert _snapshot(tuning) == before and not (tuning / MARKER).exists()

    run = _run_folder(tmp_path / "run")
    before = _snapshot(run)
    with pytest.raises(UsageError, match="holds the results of a run, not of a tune"):
        ResultsFolder(run, "tune").check()
    assert _snapshot(run) == before
    # a folder of an earlier cam-cosim (no marker) that holds only a run's files: a new run
    # replaces them and marks the folder
    with ResultsFolder(run, "run").held(clear=True) as out:
        assert sorted(p.name for p in out.iterdir()) == [MARKER, ".cam-cosim.lock"]
        (out / "pid.csv").write_text("time\n")   # not through the writers: not listed
    # ... but a CSV that is no results CSV is the user's: refused, never removed
    (run / "mydata.csv").write_text("my,own\n")
    with pytest.raises(UsageError, match=r"mydata.csv"):
        ResultsFolder(run, "run").check()
    # a user's folder that is no results folder at all
    own = tmp_path / "own"
    own.mkdir()
    (own / "thesis.tex").write_text("x")
    with pytest.raises(UsageError, match="not empty and no cam-cosim results folder"):
        ResultsFolder(own, "run").check()
    assert (own / "thesis.tex").read_text() == "x" and len(list(own.iterdir())) == 1
    # a file where the folder should be
    with pytest.raises(UsageError, match="exists and is not a folder"):
        ResultsFolder(own / "thesis.tex", "run").check()


def test_the_marker_lists_what_the_command_wrote_and_only_that_is_cleared(tmp_path):
    from cam_cosim.output.results_folder import MARKER, ResultsFolder
    from cam_cosim.safe_io import make_folder, write_file

    out = tmp_path / "out"
    with ResultsFolder(out, "run").held(clear=True):
        write_file(out / "a.csv", "time,x\n")
        write_file(make_folder(out / "plots") / "angles.png", b"png")
        # the marker is kept up to date as the command writes (a killed run leaves it true)
        assert json.loads((out / MARKER).read_text())["files"] == ["a.csv", "plots",
                                                                   "plots/angles.png"]
        write_file(tmp_path / "elsewhere.txt", "x")   # outside the folder: not its file
    marker = json.loads((out / MARKER).read_text())
    assert marker["kind"] == "run" and "elsewhere.txt" not in str(marker["files"])
    with ResultsFolder(out, "run").held(clear=True):
        assert sorted(p.name for p in out.iterdir()) == [MARKER, ".cam-cosim.lock"]


def test_a_folder_holding_an_input_is_refused(tmp_path):
    from cam_cosim.errors import UsageError
    from cam_cosim.output.results_folder import ResultsFolder

    run = _run_folder(tmp_path / "run")
    scenario = run / "scenario.resolved.toml"
    with pytest.raises(UsageError, match="is one of the command's inputs"):
        ResultsFolder(run, "run", inputs=[scenario]).check()
    with pytest.raises(UsageError, match="is one of the command's inputs"):
        ResultsFolder(scenario, "run", inputs=[scenario]).check()
    assert scenario.read_text() == "# the run's scenario\n"


def test_a_marker_that_lies_is_named(tmp_path):
    from cam_cosim.errors import StateFileError
    from cam_cosim.output.results_folder import MARKER, ResultsFolder

    (tmp_path / MARKER).write_text('{"kind": "rm -rf", "files": []}')
    with pytest.raises(StateFileError, match=r"\.cam-cosim-folder\.json: kind: input should be"):
        ResultsFolder(tmp_path, "run").check()


def test_export_never_replaces_a_folder_an_input_or_a_file_it_did_not_write(tmp_path,
                                                                          capsys):
    from cam_cosim.errors import UsageError
    from cam_cosim.safe_io import check_export_output

    scenario = short_case_b(tmp_path)
    folder = tmp_path / "d.fmu"
    folder.mkdir()
    (folder / "keep").write_text("x")
    mine = tmp_path / "controller.fmu"
    mine.write_bytes(b"my controller")
    for out, extra in ((folder, ["--container"]), (tmp_path, ["--container"]),
                       (mine, ["--container"]), (tmp_path / "d.ssp", [])):
        if out.suffix == ".ssp":
            out.mkdir()
        code, err = _main(capsys, "export", scenario, "--variant", "pid_hand", "-o", out,
                          *extra)
        assert code == 2, (out, err)
    assert (folder / "keep").read_text() == "x" and mine.read_bytes() == b"my controller"
    # the slot's FMU (even one an export wrote) is refused as a target once loaded
    with pytest.raises(UsageError, match="one of the command's inputs"):
        check_export_output(mine, [tmp_path / "x.toml", mine])


_case_a = short_case_a


_BUDGET = ["--population", "3", "--iterations", "1", "--runs", "1", "--no-progress",
           "--workers", "1"]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory, session_cache):
    """A finished tuning's folder (Case A, 3 candidates, 1 iteration) and its scenario."""
    folder = tmp_path_factory.mktemp("tuned")
    scenario = _case_a(folder)
    assert cam_cosim.cli.main(["tune", str(scenario), "--out", str(folder / "t"),
                               *_BUDGET]) == 0
    return folder / "t", scenario


@pytest.mark.integration
def test_run_and_tune_into_a_folder_of_another_kind_touch_nothing(tmp_path, cli_cache, capsys,
                                                                  tuned):
    scenario = short_case_b(tmp_path, stop=0.02)
    tuning = tmp_path / "tuning"
    shutil.copytree(tuned[0], tuning)
    (tuning / "mydata.csv").write_text("my,own\n1,2\n")
    before = _snapshot(tuning)
    code, err = _main(capsys, "run", scenario, "--variant", "pid_hand", "--out", tuning,
                      "--no-plots", "--no-progress", "--workers", "1")
    assert code == 2 and "holds the results of a tune, not of a run" in err, err
    assert _snapshot(tuning) == before
    # its own kind, but a file it did not write: refused too
    code, err = _main(capsys, "tune", "--resume", tuning, "--workers", "1", "--no-progress")
    assert code == 2 and "mydata.csv" in err, err
    assert _snapshot(tuning) == before
    run = tmp_path / "run"
    code, err = _main(capsys, "run", scenario, "--variant", "pid_hand", "--out", run,
                      "--no-plots", "--no-progress", "--workers", "1")
    assert code == 0, err
    before = _snapshot(run)
    code, err = _main(capsys, "tune", _case_a(tmp_path), "--out", run, *_BUDGET)
    assert code == 2 and "holds the results of a run, not of a tune" in err, err
    assert _snapshot(run) == before
    # a run's own resolved scenario as the scenario of a run into its folder
    code, err = _main(capsys, "run", run / "scenario.resolved.toml", "--out", run,
                      "--no-plots", "--no-progress", "--workers", "1")
    assert code == 2 and "inputs" in err, err
    assert _snapshot(run) == before


# --------------------------------------------------------------------------- numbers, depth

_400, _5000 = "1" * 400, "1" * 5000


@pytest.mark.parametrize("setting, says", [
    ("simulation.stop=1e308", "steps; at most 1e+12"),
    ("simulation.step=5e-324", "steps; at most 1e+12"),
    (f"simulation.stop={_400}", "an integer of 400 digits: more than fits 64 bits"),
    (f"pid_hand:ctrl1.kp={_400}", "an integer of 400 digits: more than fits 64 bits"),
    (f"ctrl1.kp={_5000}", "an integer of 5000 digits: more than fits 64 bits"),
    (":ctrl1.kp=5", "an empty VARIANT prefix"),
    (":simulation.stop=1", "an empty VARIANT prefix"),
    ("ctrl1." + "x" * 500 + "=1", "a key of 506 characters; at most 400"),
])
def test_numbers_at_the_edge_and_empty_prefixes_in_set_are_refused(tmp_path, cli_cache, capsys,
                                                                   setting, says):
    scenario = short_case_b(tmp_path)
    code, err = _main(capsys, "run", scenario, "--variant", "pid_hand", "--out",
                      tmp_path / "out", "--set", setting, "--no-progress")
    assert code == 2 and says in err, err
    assert len(err) < 2000 and not (tmp_path / "out").exists()


@pytest.mark.parametrize("change, says", [
    (("amplitude = 2.0", f"amplitude = {_400}"),
     "instances.dist1.parameters.amplitude: an integer of about 400 digits"),
    (("amplitude = 2.0", f"amplitude = {_5000}"), "an integer of more than 1000 digits"),
    (("[record]", "[record]\ninterval = 1e308"), "record.interval: 1e+308 s is longer than the"),
    (("[record]", "[record]\ninterval = 5e-324"), "record.interval: expected a positive whole"),
    (("[simulation]", "[simulation]\nx" + ".a" * 100_000 + " = 1"),
     "a dotted key of more than 32 parts"),
    (("[simulation]", "[simulation]\nx" + ".a" * 40 + " = 1"),
     "a dotted key of more than 32 parts"),
    (("[simulation]", "[simulation]\nx = " + "[" * 40 + "]" * 40),
     "nested deeper than 32 levels"),
    (("[simulation]", "[simulation]\nx = " + "[" * 100_000 + "]" * 100_000),
     "nested too deeply"),
])
def test_numbers_and_nesting_in_a_scenario_are_checked_before_use(tmp_path, cli_cache, capsys,
                                                                  change, says):
    scenario = short_case_b(tmp_path)
    scenario.write_text(scenario.read_text().replace(*change, 1))
    code, err = _main(capsys, "check", scenario)
    assert code == 2 and says in err, err
    assert len(err) < 4000


def test_report_and_animate_on_a_resolved_scenario_nested_too_deep(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.json").write_text('{"variants": {}}')
    (run / "v.csv").write_text("time,arm.q1,arm.q2\n0.0,0.1,0.2\n")
    (run / "scenario.resolved.toml").write_text("x" + ".a" * 100_000 + " = 1\n")
    code, err = _main(capsys, "animate", run, "--out", tmp_path / "a.gif")
    assert code == 2 and "a dotted key of more than 32 parts" in err, err
    code, err = _main(capsys, "report", run)
    assert code in (0, 2), err   # the page is built without the scenario, or refused


# --------------------------------------------------------------------------- state files

_DEEP = "[" * 100_000 + "]" * 100_000


def _counters_as_strings(path: Path) -> None:
    doc = json.loads(path.read_text())
    doc["n_penalised"] = str(doc["n_penalised"])
    path.write_text(json.dumps(doc))


def _cut(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _fifo(path: Path) -> None:
    path.unlink()
    os.mkfifo(path)


def _dev_zero(path: Path) -> None:
    path.unlink()
    path.symlink_to("/dev/zero")


_STATE_CASES = [
    # (file, damage, what the message says)
    ("issa/run_00/checkpoint.json", _cut, "not JSON"),
    ("issa/run_00/checkpoint.json", "{}", "optimizer: required, missing"),
    ("issa/run_00/checkpoint.json", "[1, 2]", "<document>: expected a table, got a list"),
    ("issa/run_00/checkpoint.json", _DEEP, "nested deeper than 64"),
    ("issa/run_00/checkpoint.json", _counters_as_strings, "n_penalised: expected an "
                                                          "integer, got a string"),
    ("issa/run_00/checkpoint.json", lambda p: p.write_text(p.read_text().replace(
        '"cam_cosim.tuning.optimize/2"', '"cam_cosim.tuning.optimize/1"')),
     "optimizer.format: expected 'cam_cosim.tuning.optimize/2'"),
    ("issa/run_00/checkpoint.json", '{"optimizer": {"history": []}, "n_penalised": 0, '
     '"simulated_s": 0, "n_evaluated": 0, "wall_time_s": 0}', "optimizer.format: required, "
                                                              "missing"),
    ("issa/run_00/result.json", "", "not JSON"),
    ("issa/run_00/result.json", _cut, "not JSON"),
    ("issa/run_00/result.json", lambda p: p.write_text(p.read_text()[:-1] + ', "extra": 1}'),
     "extra: not a key of this file"),
    ("issa/run_00/result.json", lambda p: p.write_text(json.dumps(
        {**json.loads(p.read_text()), "x": "a string"})), "x: expected a list, got a string"),
    ("evaluations.csv", lambda p: p.write_text(p.read_text() + p.read_text().splitlines()[-1]
                                               .replace("issa,0,", "issa,word,", 1) + "\n"),
     "line 8: run: expected an integer, got a string"),
    ("evaluations.csv", lambda p: p.write_text(p.read_text() + "issa,0\n"),
     "line 8: expected 15 columns, found 2"),
    ("evaluations.csv", lambda p: p.write_bytes(p.read_bytes() + b"\x00\xff\xfe\x00\n"),
     "evaluations.csv"),
    ("fingerprint.json", "not json", "not JSON"),
    ("fingerprint.json", "[]", "<document>: expected a table, got a list"),
    ("tune.json", "not json", "not JSON"),
    ("tune.json", "[]", "<document>: expected a table, got a list"),
    ("tune.json", '{"a": ' + "1" * 5000 + "}", "more than 100 digits"),
]
_STATE_CASES += [(name, damage, "expected a regular|is a link") for name in (
    "issa/run_00/checkpoint.json", "issa/run_00/result.json", "evaluations.csv",
    "fingerprint.json", "tune.json") for damage in (_fifo, _dev_zero)]


@pytest.mark.integration
@pytest.mark.parametrize("name, damage, says", _STATE_CASES)
def test_tune_resume_validates_every_state_file_and_changes_nothing(tmp_path, cli_cache,
                                                                    capsys, tuned, name,
                                                                    damage, says):
    folder = tmp_path / "t"
    shutil.copytree(tuned[0], folder, symlinks=True)
    if "checkpoint" in name:   # as an interrupted run leaves it: no result yet
        (folder / "issa/run_00/result.json").unlink()
    target = folder / name
    if callable(damage):
        damage(target)
    else:
        target.write_text(damage)
    before = {str(p): (p.lstat().st_mtime_ns, p.lstat().st_size) for p in folder.rglob("*")}
    code, err = _main(capsys, "tune", "--resume", folder, "--workers", "1", "--no-progress")
    assert code == 2, err
    assert name.rsplit("/", 1)[-1] in err and re.search(says, err), err
    assert len(err) < 4000
    after = {str(p): (p.lstat().st_mtime_ns, p.lstat().st_size) for p in folder.rglob("*")}
    assert after == before
