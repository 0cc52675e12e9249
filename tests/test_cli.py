"""The command line, in-process: exit codes, messages, files written."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from cam_cosim.cli import main
from cam_cosim.output.results import read_csv

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
CASE_B = ROOT / "tests" / "data" / "case_b_1ms" / "case_b_cable.toml"


def _copy_case_b(tmp_path: Path) -> Path:
    """Case B and its gain files in a scratch folder (so tests can edit it)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    shutil.copy(CASE_B, tmp_path / "case_b.toml")
    shutil.copytree(CASE_B.parent / "gains", tmp_path / "gains")
    return tmp_path / "case_b.toml"


def test_run_writes_results_and_the_resolved_scenario_reproduces_them(tmp_path, cli_cache,
                                                                      capsys):
    out = tmp_path / "out"
    rc = main(["run", str(CASE_B), "--out", str(out), "--stop", "1.5", "--variant", "pid",
               "--no-plots"])
    assert rc == 0
    for name in ("pid.csv", "metrics.json", "scenario.resolved.toml"):
        assert (out / name).is_file(), name
    data, complete, _ = read_csv(out / "pid.csv")
    assert complete and data["time"][-1] == pytest.approx(1.5)
    printed = capsys.readouterr().out
    assert "RMSE" in printed
    assert max(len(line) for line in printed.splitlines()) <= 100   # a 100-column terminal
    assert not (out / ".cam-cosim.lock").exists()   # the run ended: its lock is gone

    again = tmp_path / "again"
    assert main(["run", str(out / "scenario.resolved.toml"), "--out", str(again),
                 "--variant", "pid", "--no-plots"]) == 0
    data2, _, _ = read_csv(again / "pid.csv")
    assert data2.dtype.names == data.dtype.names
    for name in data.dtype.names:
        np.testing.assert_array_equal(data2[name], data[name])


def test_run_writes_plots(tmp_path, cli_cache):
    out = tmp_path / "out"
    assert main(["run", str(CASE_B), "--out", str(out), "--stop", "1.5"]) == 0
    pngs = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert "joint1_angle.png" in pngs and "torque_ctrl2_tau.png" in pngs
    assert all((out / "plots" / p).stat().st_size > 5000 for p in pngs)


def test_set_override_changes_the_run(tmp_path, cli_cache):
    a, b = tmp_path / "a", tmp_path / "b"
    args = ["run", str(CASE_B), "--stop", "1.2", "--variant", "pid", "--no-plots"]
    assert main(args + ["--out", str(a)]) == 0
    assert main(args + ["--out", str(b), "--set", "ctrl1.kp=10"]) == 0
    da, _, _ = read_csv(a / "pid.csv")
    db, _, _ = read_csv(b / "pid.csv")
    assert not np.array_equal(da["ctrl1.tau"], db["ctrl1.tau"])
    np.testing.assert_array_equal(da["ref1.q_ref"], db["ref1.q_ref"])


def test_bad_scenario_reports_every_problem_with_exit_code_2(tmp_path, cli_cache, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("""
[simulation]
stop = 1.0
step = -0.001
colour = "blue"

[instances.arm]
fmu = "no_such_fmu"

[[connections]]
from = "ghost.y"
to = "arm.u1"
""")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for key in ("simulation.step", "simulation.colour", "instances.arm.fmu",
                "connections[0].from"):
        assert key in err, key
    assert str(bad) in err
    assert main(["run", str(bad)]) == 2


def test_variable_problems_are_reported_against_the_fmus(tmp_path, cli_cache, capsys):
    scenario = _copy_case_b(tmp_path)
    text = scenario.read_text()
    text = text.replace('from = "arm.q1"\nto = "ctrl1.q"', 'from = "arm.q1"\nto = "arm.q2"')
    text = text.replace('from = "arm.dq2"', 'from = "arm.no_such_output"')
    text = text.replace("qf = 0.7853981633974483, t_step = 0.0 }\n\n[instances.ref2]",
                        "qf = 0.7853981633974483, t_step = 0.0, bogus = 1 }\n\n"
                        "[instances.ref2]")
    scenario.write_text(text)
    assert main(["check", str(scenario), "--strict"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "arm.q2" in err                      # output-to-output connection
    assert "no_such_output" in err               # unknown variable
    assert "bogus" in err                        # unknown parameter
    assert "input 'q' is not connected" in err   # ctrl1.q: an error under --strict


def test_out_of_range_parameter_is_bad_input(tmp_path, cli_cache, capsys):
    rc = main(["check", str(CASE_B)])
    assert rc == 0
    capsys.readouterr()
    rc = main(["run", str(CASE_B), "--set", "arm.m1=-1", "--out", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "m1" in err and "Traceback" not in err


FAILING_CONTROLLER = '''
from pythonfmu import DefaultExperiment
from cam_cosim_fmus.fmu_base import CamFmu


class CliTestFailingController(CamFmu):
    """A controller that raises inside do_step once t reaches t_fail."""

    description = "test controller that fails at t_fail"
    default_experiment = DefaultExperiment(0.0, 1.0, 1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("t_fail", 0.25, "s", "time of the failure")
        for name, unit in (("q_ref", "rad"), ("dq_ref", "rad/s"), ("ddq_ref", "rad/s2"),
                           ("q", "rad"), ("dq", "rad/s")):
            self.add_input(name, 0.0, unit, name)
        self.add_output("tau", 0.0, "N.m", "torque")

    def do_step(self, current_time, step_size):
        if current_time >= self.t_fail - 1e-12:
            raise RuntimeError("deliberate failure for the test")
        self.tau = 2.0 * (self.q_ref - self.q)
        return True
'''


def test_failing_fmu_stops_cleanly_and_keeps_results(tmp_path, cli_cache, capsys):
    from cam_cosim.fmi.fmu_build import build_fmu

    script = tmp_path / "failing.py"
    script.write_text(FAILING_CONTROLLER)
    fmu = build_fmu(script, tmp_path / "fmus")
    scenario = _copy_case_b(tmp_path)
    # Slot ctrl2 gets the failing FMU (and no gains file: its parameters are not ours).
    text = re.sub(r'\[instances\.ctrl2\]\nfmu = "fntsmc_leso"\nparameters_file = "[^"]*"',
                  f'[instances.ctrl2]\nfmu = "{fmu.relative_to(tmp_path).as_posix()}"',
                  scenario.read_text())
    assert fmu.name in text
    scenario.write_text(text)
    out = tmp_path / "out"
    rc = main(["run", str(scenario), "--out", str(out), "--variant", "fntsmc_leso",
               "--no-plots"])
    captured = capsys.readouterr()
    assert rc == 1
    text_out = captured.out + captured.err
    assert "ctrl2" in text_out and "deliberate failure" in text_out
    assert "0.25" in text_out
    data, complete, error = read_csv(out / "fntsmc_leso.csv")
    assert not complete and "ctrl2" in error
    # every communication point before the failure is kept
    assert data["time"][-1] == pytest.approx(0.25)
    assert len(data) == 251


def test_info_lists_variables_with_units(cli_cache, capsys):
    assert main(["info", "pid"]) == 0
    out = capsys.readouterr().out
    assert "CamPid" in out
    line = next(l for l in out.splitlines() if l.strip().startswith("kp "))
    assert "parameter" in line and "N.m/rad" in line
    assert main(["info", "no/such.fmu"]) == 2


def test_build_writes_valid_fmus(tmp_path, cli_cache, capsys):
    out = tmp_path / "fmus"
    assert main(["build", "--out", str(out), "--validate"]) == 0
    assert len(list(out.glob("*.fmu"))) == 9
    assert "validate_fmu" in capsys.readouterr().out


def test_help_on_every_command(capsys):
    for cmd in ("run", "check", "build", "info", "tune"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        assert "usage" in capsys.readouterr().out


# --------------------------------------------------------------------------- hostile input
# Each of these got through once: a traceback, a file outside the output folder, a wait,
# or a silent surprise. Bad input is exit code 2, one message, nothing written.


def _edit(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return path


def _nothing_written(root: Path) -> bool:
    return not any(p.name == "results" or p.name == "x" for p in root.rglob("*"))


@pytest.mark.parametrize("name", ["../../../x", "ABSOLUTE", "..", "a b"])
def test_a_scenario_name_that_would_leave_the_results_folder_is_refused(
        tmp_path, cli_cache, capsys, monkeypatch, name):
    work = tmp_path / "deep" / "er" / "work"
    work.mkdir(parents=True)
    if name == "ABSOLUTE":
        name = str(tmp_path / "x")
    scenario = _edit(_copy_case_b(work), 'name = "case_b_cable"', f'name = "{name}"')
    monkeypatch.chdir(work)
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "simulation.name" in err and "file or folder name" in err
    assert main(["run", str(scenario), "--variant", "pid", "--no-plots"]) == 2
    assert _nothing_written(tmp_path)


@pytest.mark.parametrize("variant", ['"../../../x"', '"ABSOLUTE"', '""'])
def test_a_variant_name_that_would_leave_the_output_folder_is_refused(
        tmp_path, cli_cache, capsys, variant):
    if variant == '"ABSOLUTE"':
        variant = f'"{tmp_path / "x"}"'
    scenario = _edit(_copy_case_b(tmp_path / "s"), "[compare.pid]", f"[compare.{variant}]")
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert f"compare.{variant}" in err and "(variant" not in err
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--no-plots"]) == 2
    assert not out.exists() and not (tmp_path / "x").exists()


def _zip(path: Path, members: dict) -> Path:
    import zipfile

    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def test_check_refuses_an_fmu_that_run_would_refuse(tmp_path, cli_cache, capsys, builtin_fmu):
    import zipfile

    good = builtin_fmu("pid")
    with zipfile.ZipFile(good) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist()}
    scenario = _copy_case_b(tmp_path / "s")
    evil = _zip(tmp_path / "s" / "evil.fmu", {**members, "../../escaped.txt": "x"})
    _edit(scenario, 'instances.ctrl1 = { fmu = "pid", parameters_file = "gains/cable_tuned_pid.toml" }',
          'instances.ctrl1 = { fmu = "evil.fmu", parameters_file = "gains/cable_tuned_pid.toml" }')
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "compare.pid.instances.ctrl1.fmu" in err and "../../escaped.txt" in err
    assert "escapes the extraction folder" in err
    assert not (tmp_path / "escaped.txt").exists() and evil.exists()


def test_a_recording_that_cannot_fit_in_memory_is_refused_by_check(tmp_path, cli_cache, capsys):
    scenario = _edit(_copy_case_b(tmp_path), "step = 1e-3", "step = 1e-9")
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "GiB" in err and "larger step" in err and "Traceback" not in err
    # A fine step with a coarse recording fits: check says how to record less.
    _edit(scenario, "step = 1e-9", "step = 1e-7")
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "[record] interval" in err
    _edit(scenario, "[record]\n", "[record]\ninterval = 1e-3\n")
    assert main(["check", str(scenario)]) == 0


def test_a_rate_larger_than_the_run_is_refused(tmp_path, cli_cache, capsys):
    scenario = _edit(_copy_case_b(tmp_path), '[instances.arm]\nfmu = "manipulator"',
                     '[instances.arm]\nfmu = "manipulator"\nrate = 100000000000000000')
    assert main(["check", str(scenario)]) == 2
    assert "instances.arm.rate" in capsys.readouterr().err


def test_toml_nested_too_deeply_is_a_syntax_problem(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 200_000 + "]" * 200_000 + "\n")
    assert main(["check", str(deep)]) == 2
    err = capsys.readouterr().err
    assert "<syntax>" in err and "nested too deeply" in err and "Traceback" not in err


def test_an_output_folder_under_a_file_is_refused_before_anything_runs(tmp_path, cli_cache,
                                                                      capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    rc = main(["run", str(CASE_B), "--variant", "pid", "--out", str(blocker / "x")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "Not a directory" in err
    assert blocker.read_text() == "not a folder"


def test_problems_of_a_variant_and_of_set_name_their_own_key(tmp_path, cli_cache, capsys):
    scenario = _copy_case_b(tmp_path)
    _edit(scenario, 'instances.ctrl1 = { fmu = "pid", parameters_file = "gains/cable_tuned_pid.toml" }',
          'instances.ctrl1 = { fmu = "pid", parameters_file = "gains/cable_tuned_pid.toml", '
          'parameters = { kp = -1.0 } }')
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "compare.pid.instances.ctrl1.parameters.kp: -1.0 is below the minimum" in err
    assert "instances.ctrl1.parameters.kp" not in err.replace("compare.pid.instances", "")
    assert main(["run", str(CASE_B), "--variant", "pid", "--set", "ctrl2.tau_max=-3",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "command line: --set ctrl2.tau_max: -3 is below the minimum" in err
    assert not (tmp_path / "o").exists()


def test_a_file_problem_and_an_fmu_problem_are_reported_together(tmp_path, cli_cache, capsys):
    scenario = _edit(_copy_case_b(tmp_path), "step = 1e-3", "step = 3e-3")
    _edit(scenario, "parameters = { mode = 1, amplitude = 2.0, omega = 3.141592653589793 }",
          "parameters = { mode = 1, amplitude = 2.0, omegaa = 3.141592653589793 }")
    assert main(["check", str(scenario)]) == 2
    err = capsys.readouterr().err
    assert "simulation.step" in err and "instances.dist1.parameters.omegaa" in err


def test_a_warning_is_printed_once(tmp_path, cli_cache, capsys):
    scenario = _edit(_copy_case_b(tmp_path), '[[connections]]\nfrom = "dist2.tau"\n'
                                             'to = "arm.tau_ext2"\n', "")
    assert main(["run", str(scenario), "--variant", "pid", "--no-plots", "--stop", "1.2",
                 "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert err.count("input 'tau_ext2' is not connected") == 1


def test_gauss_seidel_names_the_connections_that_close_a_loop(tmp_path, cli_cache, capsys):
    scenario = _edit(_copy_case_b(tmp_path), 'algorithm = "jacobi"',
                     'algorithm = "gauss-seidel"')
    assert main(["check", str(scenario)]) == 0
    err = capsys.readouterr().err
    assert err.count("closes a loop") == 2
    assert "connections[5]: 'ctrl1.tau' -> 'arm.u1'" in err and "one-step delay" in err


def test_set_reaches_the_slot_whatever_fmu_a_variant_puts_there(tmp_path, cli_cache, capsys):
    # As docs/scenario_format.md says: every variant's slot ctrl1 gets it, and a variant
    # whose FMU has no such parameter is named.
    assert main(["check", str(CASE_B)]) == 0
    rc = main(["run", str(CASE_B), "--set", "ctrl1.kp=3", "--out", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--set ctrl1.kp: (variants 'fntsmc_leso', 'fntsmc_leso_hand') instance 'ctrl1' " \
           "has no variable 'kp'" in err
    assert "--set ctrl1.kp: (variants 'ladrc', 'ladrc_hand') instance 'ctrl1' has no " \
           "variable 'kp'" in err
    out = tmp_path / "pid"
    assert main(["run", str(CASE_B), "--set", "ctrl1.kp=3", "--variant", "pid",
                 "--variant", "pid_hand", "--stop", "1.1", "--no-plots",
                 "--out", str(out)]) == 0
    import tomllib

    resolved = tomllib.loads((out / "scenario.resolved.toml").read_text())
    for variant in ("pid", "pid_hand"):
        assert resolved["compare"][variant]["instances"]["ctrl1"]["parameters"]["kp"] == 3
        assert resolved["compare"][variant]["instances"]["ctrl2"]["parameters"]["kp"] != 3


def test_a_failed_variant_is_marked_in_the_table_the_metrics_and_the_legends(
        tmp_path, cli_cache, capsys):
    from cam_cosim.fmi.fmu_build import build_fmu

    script = tmp_path / "failing.py"
    script.write_text(FAILING_CONTROLLER)
    fmu = build_fmu(script, tmp_path / "fmus")
    scenario = _copy_case_b(tmp_path)
    scenario.write_text(scenario.read_text() + f'''
[compare.broken]
label = "broken"
instances.ctrl1 = {{ fmu = "{fmu.as_posix()}", parameters = {{ t_fail = 0.5 }} }}
''')
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--variant", "pid", "--variant", "broken",
                 "--stop", "1.5", "--out", str(out)]) == 1
    table = capsys.readouterr().out
    assert "broken (FAILED at t = 0.5 s)" in table
    metrics = json.loads((out / "metrics.json").read_text())["variants"]
    assert metrics["broken"]["status"] == "failed" and metrics["broken"]["failed_at_s"] == 0.5
    assert metrics["pid"]["status"] == "complete"


def test_an_infinite_output_stops_the_run_without_numpy_warnings(tmp_path, capsys):
    import warnings

    from cosim_testkit import build_test_fmus

    fmus = build_test_fmus(tmp_path_factory=_Factory(tmp_path))
    scenario = tmp_path / "inf.toml"
    scenario.write_text(f'''
[simulation]
stop = 1.0
step = 0.01

[instances.src]
fmu = "{fmus['integrator'].as_posix()}"
parameters = {{ x0 = 1.0 }}

[instances.bad]
fmu = "{fmus['nan'].as_posix()}"
parameters = {{ nan_at = 0.5, infinite = 1 }}

[[connections]]
from = "src.y"
to = "bad.u"

[[connections]]
from = "bad.y"
to = "src.u"
''')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["run", str(scenario), "--out", str(tmp_path / "o"), "--no-plots"]) == 1
    assert [w for w in caught if issubclass(w.category, RuntimeWarning)] == []
    text = "".join(capsys.readouterr())
    assert "instance 'bad'" in text and "'y' is inf" in text and "t=0.51" in text


class _Factory:
    """A stand-in for pytest's tmp_path_factory, for build_test_fmus."""

    def __init__(self, root):
        self.root = root

    def mktemp(self, name):
        path = self.root / name
        path.mkdir(exist_ok=True)
        return path


# --------------------------------------------------------------------------- the short form
# `cam-cosim SCENARIO.toml [run options]` is `cam-cosim run SCENARIO.toml [run options]`.


def test_a_scenario_given_first_runs_as_run_does(tmp_path, cli_cache):
    options = ["--variant", "pid", "--stop", "1.2", "--no-plots", "--no-progress"]
    assert main([str(CASE_B), *options, "--out", str(tmp_path / "short")]) == 0
    assert main(["run", str(CASE_B), *options, "--out", str(tmp_path / "long")]) == 0
    short, complete, _ = read_csv(tmp_path / "short" / "pid.csv")
    long, _, _ = read_csv(tmp_path / "long" / "pid.csv")
    assert complete and short.dtype.names == long.dtype.names
    for name in short.dtype.names:
        np.testing.assert_array_equal(short[name], long[name])


def test_a_first_argument_naming_an_existing_file_is_a_scenario(tmp_path, capsys):
    odd = tmp_path / "scenario.cfg"          # any name: it exists
    odd.write_text("[simulation\n")
    assert main([str(odd), "--fmus", "native", "--variant", "pid"]) == 2   # run's options
    err = capsys.readouterr().err
    assert "scenario.cfg" in err and "invalid choice" not in err and "Traceback" not in err


def test_a_first_argument_ending_in_toml_is_a_scenario_even_when_missing(tmp_path, capsys):
    assert main([str(tmp_path / "missing.TOML"), "--stop", "1"]) == 2
    err = capsys.readouterr().err
    assert "missing.TOML" in err and "not found" in err and "invalid choice" not in err


def test_a_first_argument_naming_a_command_is_that_command(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "check").write_text("[simulation]\n")   # a file of that name too
    with pytest.raises(SystemExit) as exc:
        main(["check", "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("usage: cam-cosim check")


def test_anything_else_is_an_invalid_choice_that_mentions_the_short_form(tmp_path, capsys):
    for first in ("rnu", str(tmp_path / "no_such_folder" / "case_b")):
        with pytest.raises(SystemExit) as exc:
            main([first, "--fmus", "native"])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert f"invalid choice: {first!r}" in err, err
        assert "cam-cosim SCENARIO.toml [run options]" in err and "Traceback" not in err


def test_cam_cosim_alone_prints_the_help(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: cam-cosim SCENARIO.toml [run options]\n")
    assert "COMMAND" in out and "--no-progress" in out


def test_help_and_the_readme_show_the_short_form_first(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    help_text = capsys.readouterr().out
    assert help_text.splitlines()[0] == "usage: cam-cosim SCENARIO.toml [run options]"
    readme = (ROOT / "README.md").read_text()
    quickstart = readme[readme.index("## Quickstart"):readme.index("## Commands")]
    commands = re.findall(r"```bash\n(.*?)\n```", quickstart, flags=re.S)
    assert len(commands) == 2, commands       # install and run; install and test
    assert commands[0].split("&&")[-1].strip() == "cam-cosim scenarios/case_b.toml"
    table = readme[readme.index("## Commands"):]
    first = re.search(r"^\| `(cam-cosim [^`]*)` \|", table, flags=re.M).group(1)
    assert first == "cam-cosim SCENARIO.toml"
