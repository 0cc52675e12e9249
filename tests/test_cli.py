"""The command line, in-process: exit codes, messages, files written."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from cam_cosim.cli import main
from cam_cosim.results import read_csv

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
CASE_B = ROOT / "scenarios" / "case_b.toml"


def _copy_case_b(tmp_path: Path) -> Path:
    """Case B and its gain files in a scratch folder (so tests can edit it)."""
    shutil.copy(CASE_B, tmp_path / "case_b.toml")
    shutil.copytree(ROOT / "scenarios" / "gains", tmp_path / "gains")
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
    assert "RMSE" in capsys.readouterr().out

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
from cam_cosim.fmu_base import CamFmu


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
    from cam_cosim.fmu_build import build_fmu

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
