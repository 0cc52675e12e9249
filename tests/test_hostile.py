"""Hostile use: interrupts, inputs sized to exhaust the machine, writes that fail.

The interrupt tests send real signals to the process group of a ``cam-cosim`` child, as a
terminal sends Ctrl-C, on short runs of the pythonfmu FMUs (whose Python runs in our
interpreter, where an interrupt can land inside ``do_step``).
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cam_cosim import interrupts
from cam_cosim.errors import Interrupted
from cosim_testkit import short_case_b

REPO = Path(__file__).resolve().parents[1]

needs_signals = pytest.mark.skipif(not hasattr(os, "killpg"), reason="needs POSIX signals")


# --------------------------------------------------------------------------- interrupts


@needs_signals
def test_a_signal_inside_fmu_calls_waits_for_a_safe_point():
    before = signal.getsignal(signal.SIGINT)   # SIG_IGN under nohup or a background job
    with interrupts.handling():
        with pytest.raises(Interrupted) as info:
            with interrupts.deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)          # the handler has run: nothing raised yet
                assert interrupts.pending() == signal.SIGINT
                interrupts.check()        # the safe point
        assert info.value.signum == signal.SIGINT and interrupts.pending() is None
        # a second signal while one is pending raises at once, still as the interrupt
        with pytest.raises(Interrupted):
            with interrupts.deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.01)
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.01)
                pytest.fail("the second signal should have raised")
        # outside FMU calls a signal raises at once
        with pytest.raises(Interrupted):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)
    assert signal.getsignal(signal.SIGINT) is before          # the handler is restored


def _scenario(tmp_path: Path, extra: str, stop: float = 0.3) -> Path:
    """Case B on the cable arm, shortened, plus ``extra`` (a [sweep] table)."""
    return short_case_b(tmp_path, extra, stop)


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "cam_cosim.cli", *map(str, args)]


def _interrupt(args, ready, sig=signal.SIGINT, timeout=120.0):
    """Start the command in its own process group, wait until ``ready()``, send ``sig`` to
    the group; return (exit code, stdout, stderr, seconds it took to stop)."""
    child = subprocess.Popen(args, start_new_session=True, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout
        while not ready():
            if child.poll() is not None or time.monotonic() > deadline:
                out, err = child.communicate()
                pytest.fail(f"never ready (exit {child.returncode}): {err[-2000:]}")
            time.sleep(0.02)
        sent = time.monotonic()
        os.killpg(child.pid, sig)
        out, err = child.communicate(timeout=60)
        return child.returncode, out, err, time.monotonic() - sent
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)


def _lines(path: Path, n: int):
    return lambda: path.exists() and len(path.read_text().splitlines()) >= n


def _points(out: Path):
    with open(out / "points.csv", newline="") as f:
        rows = list(csv.reader(f))
    wall = rows[0].index("wall_s")
    return [r[:wall] + r[wall + 1:] for r in rows]


SWEEP = """
[sweep]
variants = ["pid_hand"]
grid = { "arm.Ks1" = [40.0, 50.0, 60.0, 70.0, 80.0] }
"""


@needs_signals
@pytest.mark.integration
@pytest.mark.parametrize("workers", [1, 2])
def test_an_interrupted_sweep_marks_the_run_in_progress_and_resumes_bit_for_bit(
        tmp_path, cli_cache, workers):
    import cam_cosim
    import cam_cosim.cli

    path = _scenario(tmp_path, SWEEP, stop=0.2)
    part = tmp_path / "part"
    code, out, err, took = _interrupt(
        _cli("sweep", path, "--out", part, "--workers", workers, "--no-plots",
             "--no-progress"), _lines(part / "points.csv", 2))
    assert code == 130 and err.strip().splitlines()[-1] == "interrupted", err
    assert "Traceback" not in err and took < 10
    rows = _points(part)
    status = rows[0].index("status")
    assert [r[status] for r in rows[1:]][-1] == "interrupted"
    assert all(r[status] in ("ok", "interrupted") for r in rows[1:]), rows
    assert not (part / "summary.md").exists()
    # --resume (here in this process) runs the interrupted point again: the file is that
    # of a sweep never stopped
    assert cam_cosim.cli.main(["sweep", "--resume", str(part), "--workers", "1",
                               "--no-plots", "--no-progress"]) == 0
    scenario = cam_cosim.load_scenario(path)
    cam_cosim.sweep(scenario, tmp_path / "whole", workers=1, progress=False, plots=False,
                    echo=lambda s: None)
    assert _points(part) == _points(tmp_path / "whole")


@needs_signals
@pytest.mark.integration
def test_an_interrupted_run_keeps_the_variants_done_and_marks_the_one_running(tmp_path,
                                                                            cli_cache):
    path = _scenario(tmp_path, "", stop=5.0)
    out = tmp_path / "out"
    # the first variant's results are kept in memory until the end: wait for its line
    lines: list[str] = []
    # one variant after the other (--workers 1): on workers both would run at once
    child = subprocess.Popen(_cli("run", path, "--out", out, "--no-plots", "--workers", "1",
                                  "--variant", "pid_hand", "--variant", "fntsmc_leso_hand"),
                             start_new_session=True, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        while not lines or not lines[-1].startswith("[pid_hand]"):
            lines.append(child.stdout.readline())
            assert lines[-1] or child.poll() is None, child.stderr.read()
        time.sleep(0.3)   # into the second variant (about a second long)
        os.killpg(child.pid, signal.SIGINT)
        rest, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
    assert child.returncode == 130 and err.strip().splitlines()[-1] == "interrupted", err
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["interrupted"] is True
    assert summary["variants"]["pid_hand"]["status"] == "complete"
    assert summary["variants"]["fntsmc_leso_hand"]["status"] == "interrupted"
    assert (out / "pid_hand.csv").read_text().startswith("time,")
    marked = (out / "fntsmc_leso_hand.csv").read_text().splitlines()[0]
    assert marked.startswith("# incomplete: interrupted at t=")
    assert "FAILED" not in rest + err


@needs_signals
@pytest.mark.integration
def test_an_interrupted_tuning_resumes_to_the_uninterrupted_result(tmp_path, cli_cache):
    import cam_cosim
    import cam_cosim.cli

    text = (REPO / "scenarios" / "case_a.toml").read_text()
    text = text.replace("stop = 5.0", "stop = 0.2").replace(
        "window = [1.0, 5.0]", "window = [0.0, 0.2]").replace(
        'parameters_file = "gains/', f'parameters_file = "{REPO}/scenarios/gains/')
    path = tmp_path / "a.toml"
    path.write_text(text)
    budget = ["--population", "3", "--iterations", "1", "--runs", "1", "--no-progress"]
    part = tmp_path / "part"
    code, out, err, took = _interrupt(
        _cli("tune", path, "--out", part, "--workers", "1", *budget),
        _lines(part / "evaluations.csv", 4))
    assert code == 130 and err.strip().splitlines()[-1] == "interrupted", err
    log = (part / "evaluations.csv").read_text()
    assert "failed" not in log and "error" not in log and "1000000.0" not in log
    assert cam_cosim.cli.main(["tune", "--resume", str(part), "--workers", "1",
                               "--no-progress"]) == 0
    assert cam_cosim.cli.main(["tune", str(path), "--out", str(tmp_path / "whole"),
                               "--workers", "1", *budget]) == 0
    a, b = (json.loads((d / "issa" / "run_00" / "result.json").read_text())
            for d in (part, tmp_path / "whole"))
    assert (a["x"], a["fun"], a["history"]) == (b["x"], b["fun"], b["history"])


# --------------------------------------------------------------------------- bounded input


def _check(*args):
    import cam_cosim.cli

    return cam_cosim.cli.main(["check", *map(str, args)])


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_a_device_or_a_fifo_as_scenario_is_refused_before_reading(tmp_path, capsys):
    started = time.monotonic()
    assert _check("/dev/zero") == 2
    assert "is a device; expected a regular scenario file" in capsys.readouterr().err
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    assert _check(fifo) == 2
    assert "is a FIFO" in capsys.readouterr().err
    assert time.monotonic() - started < 5


def test_symlink_loops_are_named_not_a_traceback(tmp_path, capsys):
    loop = tmp_path / "loop.toml"
    loop.symlink_to(tmp_path / "loop.toml")
    assert _check(loop) == 2
    assert "symbolic-link loop" in capsys.readouterr().err
    (tmp_path / "g.toml").symlink_to(tmp_path / "g.toml")
    (tmp_path / "f.fmu").symlink_to(tmp_path / "f.fmu")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[simulation]\nstop = 1.0\nstep = 0.1\n'
                        '[instances.a]\nfmu = "f.fmu"\n'
                        '[instances.b]\nfmu = "pid"\nparameters_file = "g.toml"\n')
    assert _check(scenario) == 2
    err = capsys.readouterr().err
    assert "instances.a.fmu" in err and "instances.b.parameters_file" in err
    assert err.count("symbolic-link loop") == 2 and "Traceback" not in err


def test_an_oversized_scenario_is_refused_with_the_cap(tmp_path, capsys):
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(17 << 20)   # sparse: no disk used
    assert _check(big) == 2
    assert "over the 16 MiB a scenario may have" in capsys.readouterr().err


def _ssp(path: Path, members):
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members:
            zf.writestr(name, data)
    return path


def test_archives_are_checked_from_their_central_directory(tmp_path, capsys):
    import warnings

    from cam_cosim.fmu_files import check_archive, extract_fmu
    from cam_cosim.errors import FmuFileError

    # 64 MiB of zeros compress about 1000 to 1: refused before anything is extracted
    bomb = _ssp(tmp_path / "bomb.ssp", [("SystemStructure.ssd", b"<a/>"),
                                        ("resources/x.fmu", bytes(64 << 20))])
    assert _check(bomb) == 2
    err = capsys.readouterr().err
    assert "resources/x.fmu: compressed" in err and "zip bomb" in err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # zipfile warns of the duplicate name
        twice = _ssp(tmp_path / "twice.ssp", [("SystemStructure.ssd", b"<a/>"),
                                              ("SystemStructure.ssd", b"<b/>")])
    with pytest.raises(FmuFileError, match="two members of this name"):
        check_archive(twice)
    # members nothing uses are not extracted
    fine = _ssp(tmp_path / "fine.ssp", [("SystemStructure.ssd", b"<a/>"),
                                        ("documentation/big.bin", bytes(1000)),
                                        ("resources/p.ssv", b"<p/>")])
    root = extract_fmu(fine)
    assert (root / "SystemStructure.ssd").exists() and (root / "resources" / "p.ssv").exists()
    assert not (root / "documentation").exists()


def test_a_member_holding_more_than_it_declares_is_stopped(tmp_path):
    import zipfile

    from cam_cosim.safe_io import extract_member

    path = tmp_path / "a.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("resources/a.bin", bytes(1000))
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("resources/a.bin")
        info.file_size = 10   # a lying header
        with pytest.raises(zipfile.BadZipFile):
            extract_member(zf, info, tmp_path / "out.bin")


def test_animate_on_a_cut_or_empty_csv_is_a_clean_message(tmp_path, capsys):
    import cam_cosim.cli

    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.resolved.toml").write_text('[instances.arm]\nfmu = "manipulator"\n')
    (run / "v.csv").write_text("")
    assert cam_cosim.cli.main(["animate", str(run)]) == 2
    assert "cannot read v.csv" in capsys.readouterr().err
    (run / "v.csv").write_text("time,arm.q1,arm.q2\n0.0,0.1,0.2\n0.1,0.1")
    assert cam_cosim.cli.main(["animate", str(run)]) == 2
    err = capsys.readouterr().err
    assert "fewer than two rows" in err and "Traceback" not in err


def test_a_huge_scenario_is_refused_in_seconds_with_the_cap(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text("[simulation]\nstop = 0.01\nstep = 0.001\n"
                    + "".join(f'[instances.d{i}]\nfmu = "disturbance"\n' for i in range(10_001))
                    + "[record]\nvariables = [" + ",".join(['"d0.x"'] * 100_001) + "]\n")
    started = time.monotonic()
    assert _check(path) == 2
    err = capsys.readouterr().err
    assert "instances: 10001 entries, more than the 10000" in err
    assert "record.variables: 100001 entries, more than the 100000" in err
    assert time.monotonic() - started < 20


def test_messages_quote_a_bounded_piece_and_count_the_rest():
    from cam_cosim.errors import Problem, ScenarioError

    value = "x" * 50_000_000
    p = Problem("s.toml", "instances.a.parameters.k", f"expected a number, got {value!r}")
    assert len(str(p)) < 1000 and str(p).endswith("…(50000025 characters)")
    text = str(ScenarioError([Problem("s.toml", f"connections[{i}].to", "taken twice")
                              for i in range(20_000)]))
    assert text.startswith("20000 problems") and "... and 19800 more problems" in text
    assert len(text) < 20_000


def test_labels_and_fmu_log_text_are_printed_escaped():
    from cam_cosim.errors import FmuCallError, Problem

    p = Problem("s.toml", "compare.a.label", "a\x1b[31mred\x07\nerror: forged")
    assert "\x1b" not in str(p) and "\n" not in str(p) and "\\x1b[31m" in str(p)
    e = FmuCallError("ctrl1", "fmi2DoStep", 4, 0.5, ["boom\x1b]0;title\x07"])
    assert "\x1b" not in str(e) and "\\x07" in str(e)


def test_names_differing_only_by_case_are_refused(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text('[simulation]\nstop = 0.1\nstep = 0.01\n'
                    '[instances.d]\nfmu = "disturbance"\n[instances.D]\nfmu = "disturbance"\n'
                    '[compare.pid]\nlabel = "a"\n[compare.PID]\nlabel = "b"\n')
    assert _check(path) == 2
    err = capsys.readouterr().err
    assert "instances.D: instance names 'd' and 'D' differ only by case" in err
    assert "compare.PID: variant names 'pid' and 'PID' differ only by case" in err


def test_impossible_sizes_and_worker_counts_are_refused_up_front(tmp_path, capsys):
    import cam_cosim.cli

    scenario = REPO / "scenarios" / "case_a.toml"
    out = tmp_path / "t"
    assert cam_cosim.cli.main(["tune", str(scenario), "--population", "1000000000000",
                               "--out", str(out)]) == 2
    assert "at most 100000 fits" in capsys.readouterr().err and not out.exists()
    sweep = REPO / "scenarios" / "case_b_montecarlo_rigid.toml"
    assert cam_cosim.cli.main(["sweep", str(sweep), "--samples", "1000000000",
                               "--out", str(out)]) == 2
    assert "--samples: expected an integer from 1 to 100000" in capsys.readouterr().err
    assert cam_cosim.cli.main(["sweep", str(sweep), "--workers", "10000",
                               "--out", str(out)]) == 2
    assert "more than 256" in capsys.readouterr().err and not out.exists()


@pytest.mark.integration
def test_a_connected_input_is_no_tuning_parameter(tmp_path, cli_cache, capsys):
    text = (REPO / "scenarios" / "case_a.toml").read_text().replace(
        'parameters = { "ctrl1.wo" = [10.0, 3000.0, "log"]',
        'parameters = { "ctrl1.q" = [0.0, 1.0], "ctrl1.wo" = [10.0, 3000.0, "log"]').replace(
        'parameters_file = "gains/', f'parameters_file = "{REPO}/scenarios/gains/')
    path = tmp_path / "a.toml"
    path.write_text(text)
    assert _check(path) == 2
    err = capsys.readouterr().err
    assert "tune.parameters.ctrl1.q" in err and "only Real parameters can be tuned" in err


# --------------------------------------------------------------------------- writes


def test_a_results_file_is_whole_or_absent_when_the_disk_fills(tmp_path):
    resource = pytest.importorskip("resource")
    import numpy as np

    from cam_cosim.errors import SimulationError
    from cam_cosim.results import write_csv

    data = np.zeros(20_000, dtype=[("time", float), ("x", float)])
    data["x"] = np.pi
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, hard))
    try:
        with pytest.raises(SimulationError) as info:
            write_csv(tmp_path / "pid.csv", data, complete=True)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert str(info.value) == f"cannot write {tmp_path / 'pid.csv'}: file too large"
    assert list(tmp_path.iterdir()) == []   # no half file, no temporary left


@pytest.mark.integration
def test_a_run_whose_disk_fills_stops_cleanly_with_exit_1(tmp_path, cli_cache):
    resource = pytest.importorskip("resource")

    import cam_cosim

    path = _scenario(tmp_path, "", stop=4.0)
    cam_cosim.load_scenario(path)   # builds the FMUs (before the file-size limit)
    out = tmp_path / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (500_000, resource.RLIM_INFINITY))

    done = subprocess.run(_cli("run", path, "--out", out, "--no-plots", "--variant",
                               "pid_hand"), preexec_fn=limit, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert f"error: cannot write {out / 'pid_hand.csv'}: file too large" in done.stderr
    assert not (out / "pid_hand.csv").exists()


def test_a_results_folder_is_held_by_one_run_and_a_new_run_replaces_the_old(tmp_path):
    from cam_cosim.errors import UsageError
    from cam_cosim.results import clear_previous_run
    from cam_cosim.safe_io import folder_lock

    with folder_lock(tmp_path):
        with pytest.raises(UsageError, match=r"is in use by another run \(process \d+\)"):
            with folder_lock(tmp_path):
                pass
    with folder_lock(tmp_path):   # released: taken again
        pass
    for name in ("pid.csv", "ladrc.csv", "metrics.json", "plots/a.png", "notes.txt"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("x")
    clear_previous_run(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]   # no lock left


def test_export_into_a_folder_that_cannot_be_written(tmp_path, capsys):
    import cam_cosim.cli

    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    scenario = _scenario(tmp_path, "")
    assert cam_cosim.cli.main(["export", str(scenario), "--variant", "pid_hand", "-o",
                               "/proc/self/x.ssp"]) == 2
    err = capsys.readouterr().err
    assert "error: command line: --out: cannot write /proc/self/x.ssp" in err
    assert "Traceback" not in err
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.resolved.toml").write_text('[instances.arm]\nfmu = "manipulator"\n')
    (run / "v.csv").write_text("time,arm.q1,arm.q2\n0.0,0.1,0.2\n0.1,0.1,0.3\n")
    assert cam_cosim.cli.main(["animate", str(run), "--out", "/proc/self/a.gif"]) == 2
    err = capsys.readouterr().err
    assert "error: command line: --out: cannot write /proc/self/a.gif" in err
    assert "Traceback" not in err
