"""Hostile use: interrupts, inputs sized to exhaust the machine, writes that fail.

The interrupt tests send real signals to the process group of a ``cam-cosim`` child, as a
terminal sends Ctrl-C, on short runs of the pythonfmu FMUs (whose Python runs in our
interpreter, where an interrupt can land inside ``do_step``).
"""

from __future__ import annotations

import base64
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from cam_cosim import interrupts
from cam_cosim.errors import Interrupted, UsageError
from cosim_testkit import short_case_a, short_case_b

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

    path = short_case_a(tmp_path)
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

    from cam_cosim.fmi.fmu_files import check_archive, extract_fmu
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


def test_an_ssp_import_extracts_only_what_its_ssd_names(tmp_path):
    from cam_cosim.fmi.fmu_files import extract_fmu
    from cam_cosim.scenario.ssp import _package_members, read_ssp_document

    ssd = ('<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
           'SystemStructureDescription" name="s" version="1.0"><ssd:System name="s">'
           '<ssd:Elements><ssd:Component name="a" source="resources/a.fmu"><ssd:'
           'ParameterBindings><ssd:ParameterBinding source="./resources/a.ssv"/></ssd:'
           'ParameterBindings></ssd:Component><ssd:Component name="b" source="../b.fmu"/>'
           '</ssd:Elements></ssd:System></ssd:SystemStructureDescription>')
    path = _ssp(tmp_path / "p.ssp", [("SystemStructure.ssd", ssd),
                                     ("resources/a.fmu", b"not an FMU"),
                                     ("resources/a.ssv", b"<p/>"),
                                     ("resources/unused.bin", bytes(100_000)),
                                     ("resources/other.fmu", b"x")])
    assert _package_members(path) == {"SystemStructure.ssd", "resources/a.fmu",
                                      "resources/a.ssv"}
    root = extract_fmu(path, members=_package_members(path))
    found = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    assert found == ["SystemStructure.ssd", "resources/a.fmu", "resources/a.ssv"]
    doc, problems = read_ssp_document(path)   # what the reader extracts is the same
    assert any("b.fmu" in p.message for p in problems)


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
    sweep = REPO / "scenarios" / "rigid" / "case_b_montecarlo.toml"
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
    from cam_cosim.output.results import write_csv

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


def _run_under_file_limit(tmp_path: Path, stop: float, limit: int):
    """``run --variant pid_hand`` of the short Case B with no file larger than ``limit``
    bytes (``ulimit -f``): ``(the finished process, the results folder)``."""
    resource = pytest.importorskip("resource")

    import cam_cosim

    path = _scenario(tmp_path, "", stop=stop)
    cam_cosim.load_scenario(path)   # builds the FMUs (before the file-size limit)
    out = tmp_path / "out"

    def preexec():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

    done = subprocess.run(_cli("run", path, "--out", out, "--no-plots", "--variant",
                               "pid_hand", "--workers", "1"), preexec_fn=preexec,
                          capture_output=True, text=True, timeout=120)
    return done, out


@pytest.mark.integration
def test_a_run_whose_disk_fills_stops_cleanly_with_exit_1(tmp_path, cli_cache):
    done, out = _run_under_file_limit(tmp_path, 4.0, 500_000)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert f"error: cannot write {out / 'pid_hand.csv'}: file too large" in done.stderr
    assert not (out / "pid_hand.csv").exists()
    # the CSV is marked absent where a reader looks, and the rest is written
    entry = json.loads((out / "metrics.json").read_text())["variants"]["pid_hand"]
    assert entry["csv"] is None and entry["csv_error"].endswith("file too large")
    assert entry["status"] == "complete" and entry["metrics"]["errors"]
    assert "its CSV is absent" in (out / "report.html").read_text()


def test_a_results_folder_is_held_by_one_run_and_a_new_run_replaces_the_old(tmp_path):
    from cam_cosim.errors import UsageError
    from cam_cosim.output.results_folder import MARKER, ResultsFolder
    from cam_cosim.safe_io import folder_lock

    with folder_lock(tmp_path):
        with pytest.raises(UsageError, match=r"is in use by another run \(process \d+\)"):
            with folder_lock(tmp_path):
                pass
    with folder_lock(tmp_path):   # released: taken again
        pass
    assert list(tmp_path.iterdir()) == []   # a run that ends takes its lock file away
    for name in ("pid.csv", "ladrc.csv", "metrics.json", "plots/a.png", "notes.txt"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("time,x\n" if name.endswith(".csv") else "x")
    # A file no run wrote (notes.txt) makes the folder another's: refused, nothing touched.
    with pytest.raises(UsageError, match=r"holds files that no run of cam-cosim wrote "
                                         r"\(notes.txt\)"):
        with ResultsFolder(tmp_path, "run").held(clear=True):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ladrc.csv", "metrics.json",
                                                         "notes.txt", "pid.csv", "plots"]
    (tmp_path / "notes.txt").unlink()
    with ResultsFolder(tmp_path, "run").held(clear=True):
        assert sorted(p.name for p in tmp_path.iterdir()) == [".cam-cosim-folder.json",
                                                             ".cam-cosim.lock"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [MARKER]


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
    # the check made before the scenario is loaded (and a container is built) sees it too
    for out, container in (("/proc/self/x.fmu", True), ("/proc/self/x.ssp", False)):
        with pytest.raises(UsageError, match="cannot write /proc/self/x"):
            cam_cosim.api.check_export_target(out, container)


# --------------------------------------------------------------------------- round three:
# planted links, reads that leave the folder, malformed results, endless steps, dead workers,
# corrupt caches, compiler failures, full disks


def _run_folder(folder: Path, variants=None) -> Path:
    """A minimal results folder of ``run``: metrics.json and one real PNG figure."""
    from cam_cosim.output.plots import new_figure, save_figure

    (folder / "plots").mkdir(parents=True, exist_ok=True)
    doc = {"scenario": "s", "window_s": [0.0, 1.0], "unit": "deg",
           "variants": variants or {"pid": {"label": "PID", "complete": True,
                                            "status": "complete", "error": None,
                                            "failed_at_s": None, "wall_time_s": 0.5,
                                            "metrics": {"errors": {"joint1": {"rmse": 1.5}},
                                                        "torques": {}}}}}
    (folder / "metrics.json").write_text(json.dumps(doc))
    fig, ax = new_figure()
    ax.plot([0, 1], [1, 0])
    save_figure(fig, folder / "plots" / "angles.png")
    return folder


def test_a_link_planted_where_the_report_writes_is_replaced_not_written_through(tmp_path):
    import cam_cosim.cli

    run = _run_folder(tmp_path / "run")
    victim = tmp_path / "victim"
    victim.write_text("precious")
    # the old fixed temporary name, and the page itself
    (run / ".report.html.tmp").symlink_to(victim)
    (run / "report.html").symlink_to(victim)
    assert cam_cosim.cli.main(["report", str(run)]) == 0
    assert victim.read_text() == "precious"
    assert not (run / "report.html").is_symlink() and (run / "report.html").is_file()
    assert (run / "report.html").read_text().startswith("<!DOCTYPE html>")
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp") and not p.is_symlink()]


def test_every_writer_creates_a_new_file_never_through_a_link(tmp_path):
    from cam_cosim.errors import SimulationError
    from cam_cosim.safe_io import atomic_path, folder_lock, make_folder, open_log, write_file
    from cam_cosim.errors import UsageError

    victim = tmp_path / "victim"
    victim.write_text("precious")
    for name in ("a.csv", "b.png"):
        (tmp_path / name).symlink_to(victim)
    write_file(tmp_path / "a.csv", "x")
    with atomic_path(tmp_path / "b.png") as tmp:
        tmp.write_bytes(b"y")
    (tmp_path / "log.csv").symlink_to(victim)
    with pytest.raises(SimulationError, match="it is a symbolic link"):
        open_log(tmp_path / "log.csv")
    (tmp_path / "plots").symlink_to(tmp_path / "elsewhere")
    (tmp_path / "elsewhere").mkdir()
    with pytest.raises(SimulationError, match="plots: it is a symbolic link"):
        make_folder(tmp_path / "plots")
    lock = tmp_path / "locked"
    lock.mkdir()
    (lock / ".cam-cosim.lock").symlink_to(victim)
    with pytest.raises(UsageError, match="it is a symbolic link"):
        with folder_lock(lock):
            pass
    assert victim.read_text() == "precious"
    assert (tmp_path / "a.csv").read_text() == "x" and (tmp_path / "b.png").read_bytes() == b"y"
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_the_report_embeds_only_png_files_of_the_folder(tmp_path, capsys):
    import cam_cosim.cli

    run = _run_folder(tmp_path / "run")
    secret = tmp_path / "secret.txt"
    secret.write_text("root:x:0:0:the password file\n")
    (run / "plots" / "zz.png").symlink_to(secret)
    (run / "plots" / "fake.png").write_text("not a picture")
    (run / "plots" / "same.png").symlink_to(run / "plots" / "angles.png")  # inside: fine
    assert cam_cosim.cli.main(["report", str(run)]) == 0
    page = (run / "report.html").read_text()
    encoded = base64.b64encode(secret.read_bytes()).decode()
    assert "password" not in page and encoded[:20] not in page
    assert "(not a file of this folder: " in page and "(not a PNG: " in page
    assert page.count("data:image/png;base64,") == 2   # angles.png and same.png
    # metrics.json itself leading out of the folder is refused, naming it
    (run / "metrics.json").rename(tmp_path / "metrics.json")
    (run / "metrics.json").symlink_to(tmp_path / "metrics.json")
    assert cam_cosim.cli.main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert "metrics.json leads out of the folder" in err and "Traceback" not in err


@pytest.mark.parametrize("doc, key, says", [
    ([1, 2], "<document>", "expected a table, got a list"),
    ("a string", "<document>", "expected a table, got a string"),
    ({"variants": []}, "variants", "expected a table, got a list"),
    ({"variants": {"pid": 3}}, "variants.pid", "expected a table, got a number"),
    ({"variants": {"pid": {"metrics": [1]}}}, "variants.pid.metrics",
     "expected a table or null, got a list"),
    ({"variants": {"pid": {"failed_at_s": "abc", "complete": False}}},
     "variants.pid.failed_at_s", "expected a number or null, got a string 'abc'"),
    ({"variants": {"pid": {"complete": "yes"}}}, "variants.pid.complete",
     "expected true or false, got a string"),
])
def test_a_malformed_metrics_json_is_one_clean_message(tmp_path, capsys, doc, key, says):
    import cam_cosim.cli

    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.json").write_text(json.dumps(doc))
    assert cam_cosim.cli.main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert f"{run / 'metrics.json'}: {key}: {says}" in err, err
    assert "Traceback" not in err and not (run / "report.html").exists()


def test_a_metrics_json_that_is_no_json_is_named(tmp_path, capsys):
    import cam_cosim.cli

    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.json").write_text('{"variants": {')
    assert cam_cosim.cli.main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert f"{run / 'metrics.json'}: <syntax>: not JSON" in err and "Traceback" not in err


def test_animate_says_when_a_csv_is_cut_mid_row(tmp_path, capsys):
    import cam_cosim.cli

    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.resolved.toml").write_text('[instances.arm]\nfmu = "manipulator"\n')
    (run / "v.csv").write_text("time,arm.q1,arm.q2\n0.0,0.1,0.2\n0.1,0.1,0.3\n0.2,0.1,0.3\n"
                               "0.3,0.1")
    assert cam_cosim.cli.main(["animate", str(run), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "warning: v.csv ends in a line cut short (7 bytes, left out)" in err
    assert "its 3 whole rows" in err
    # a CSV leading out of the folder is not read
    (tmp_path / "elsewhere.csv").write_text("time,arm.q1,arm.q2\n0.0,0.1,0.2\n0.1,0.1,0.3\n")
    (run / "v.csv").unlink()
    (run / "v.csv").symlink_to(tmp_path / "elsewhere.csv")
    assert cam_cosim.cli.main(["animate", str(run), "--no-progress"]) == 2
    assert "leads out of the folder" in capsys.readouterr().err


@pytest.mark.parametrize("cc, says", [
    ('"gcc', "which cannot be read as a command (No closing quotation)"),
    ("/bin/true", "with /bin/true wrote no library: it exited 0 but Cam"),
    ("/bin/false", "with /bin/false failed (exit status 1); it printed nothing"),
])
def test_every_compiler_failure_is_one_clean_message_with_exit_2(tmp_path, monkeypatch, capsys,
                                                                 cc, says):
    import cam_cosim.cli

    if not os.path.exists("/bin/true"):
        pytest.skip("no /bin/true")
    monkeypatch.setenv("CC", cc)
    monkeypatch.setenv("CAM_COSIM_CACHE", str(tmp_path / "cache"))
    assert cam_cosim.cli.main(["build", "--native", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err, err
    assert any(line.startswith("error: environment: CC: ") for line in err.splitlines())


@pytest.mark.integration
def test_a_setting_over_the_substep_limit_is_refused_at_check_time(tmp_path, cli_cache, capsys):
    import cam_cosim.cli

    path = _scenario(tmp_path, "")

    out = tmp_path / "out"
    assert cam_cosim.cli.main(["run", str(path), "--variant", "pid_hand", "--set",
                               "arm.h_max=1e-13", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert ("command line: --set arm.h_max: h_max = 1e-13 s takes 9999999990 internal steps "
            "per communication step of 0.001 s, more than the 1000000 an FMU step may take; "
            "expected h_max >= 1e-09 s") in err, err
    assert not out.exists()
    # left at its default, the limit holds for a long step too; and for a swept value
    text = path.read_text().replace("step = 1e-3", "step = 1000.0").replace(
        "stop = 0.3", "stop = 1000.0").replace("window = [0.0, 0.3]", "window = [0.0, 1000.0]")
    (tmp_path / "long.toml").write_text(text)
    assert _check(tmp_path / "long.toml") == 2
    err = capsys.readouterr().err
    assert "instances.arm: h_max = 0.0005 s takes 2000000 internal steps" in err
    assert "(its default; set h_max)" in err
    swept = _scenario(tmp_path, '[sweep]\nvariants = ["pid_hand"]\n'
                                'grid = { "arm.h_max" = [5e-4, 1e-12] }\n')
    assert _check(swept) == 2
    err = capsys.readouterr().err
    assert 'sweep.grid."arm.h_max"[1]: (variant \'pid_hand\') h_max = 1e-12 s takes' in err


needs_cc_here = pytest.mark.skipif(
    not __import__("cam_cosim.fmi.native_build", fromlist=["x"]).native_available(),
    reason="no C compiler for the native twins")


@needs_cc_here
@pytest.mark.integration
def test_both_twins_refuse_a_step_over_the_limit_from_any_host_and_from_a_state(cli_cache):
    import struct

    from cam_cosim.errors import FmuCallError
    from cam_cosim.fmi.fmu_build import ensure_built
    from cam_cosim.fmi.native_build import ensure_native
    from cam_cosim.fmi.slave import FmuSlave

    said = {}
    for kind, get in (("python", ensure_built), ("native", ensure_native)):
        for name in ("manipulator", "quadrotor"):
            s = FmuSlave(get(name), "x")
            s.instantiate()
            s.setup_experiment(0.0)
            s.enter_initialization_mode()
            s.exit_initialization_mode()
            with pytest.raises(FmuCallError) as info:
                s.do_step(0.0, 1e6)
            said[kind, name] = [line for line in info.value.log if "internal steps" in line]
            s.close()
    for name, h_max in (("manipulator", "0.0005"), ("quadrotor", "0.002")):
        text = (f"communication step 1000000.0 s needs more than 1000000 internal steps of "
                f"h_max = {h_max} s, the most one step may take")
        assert any(text in line for line in said["python", name])
        assert said["native", name] == [f"[Error] {text}"]
    # a restored state that carries a tiny h_max: refused at the next step, not run
    s = FmuSlave(ensure_native("manipulator"), "x")
    s.instantiate()
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    state = s.get_state()
    blob = s.serialize_state(state)
    s.free_state(state)
    old = struct.pack("<d", 5e-4)
    bad = blob.replace(old, struct.pack("<d", 1e-13), 1)   # the variable h_max (first)
    restored = s.deserialize_state(bad)
    s.set_state(restored)
    s.free_state(restored)
    started = time.monotonic()
    with pytest.raises(FmuCallError, match="needs more than 1000000 internal steps of h_max "
                                           "= 1e-13 s"):
        s.do_step(0.0, 1e-3)
    assert time.monotonic() - started < 1.0
    s.close()


@needs_signals
@needs_cc_here
@pytest.mark.integration
def test_a_ctrl_c_is_answered_within_a_second_on_the_longest_native_steps(tmp_path, cli_cache):
    # 1e-3 s over h_max = 1.0000001e-9 s: 999999 substeps a step, the most allowed (about
    # 0.2 s a step on the native arm); the run would take hours
    import cam_cosim
    from cam_cosim.engine.lane import library_file
    from cam_cosim.fmi.native_build import find_compiler

    path = _scenario(tmp_path, "", stop=5.0)
    cam_cosim.load_scenario(path, fmus="native")   # the twins and the lane built here,
    library_file(find_compiler())                  # before the clock starts
    out = tmp_path / "out"
    started = time.monotonic()
    code, stdout, err, took = _interrupt(
        _cli("run", path, "--fmus", "native", "--variant", "pid_hand", "--no-plots",
             "--set", "arm.h_max=1.0000001e-9", "--out", out),
        lambda: time.monotonic() - started > 6.0 and (out / ".cam-cosim.lock").exists())
    assert code == 130 and err.strip().splitlines()[-1] == "interrupted", err
    assert took < 2.0, f"{took:.2f} s to stop"   # the results written in it too
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["variants"]["pid_hand"]["status"] == "interrupted"
    assert not (out / ".cam-cosim.lock").exists()


def _slow_variant(tmp_path: Path) -> Path:
    # pid_hand takes under a second; "slow" (the same, its arm at 50 substeps a step) tens
    # of seconds: a worker is surely still running it when the first prints its line
    gains = REPO / "tests" / "data" / "case_b_1ms" / "gains" / "cable_hand_pid.toml"
    pid = f'{{ fmu = "pid", parameters_file = "{gains}" }}'
    return _scenario(tmp_path, f'[compare.slow]\nlabel = "slow"\n'
                               f'instances.arm = {{ parameters = {{ h_max = 2e-5 }} }}\n'
                               f'instances.ctrl1 = {pid}\ninstances.ctrl2 = {pid}\n',
                     stop=1.5)


def _workers_of(pid: int) -> list[int]:
    """The spawned worker processes of a process (not its resource tracker)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"spawn_main" in cmd:
            found.append(int(entry.name))
    return found


def _parallel_run(tmp_path: Path, act) -> tuple:
    path = _slow_variant(tmp_path)
    out = tmp_path / "out"
    child = subprocess.Popen(_cli("run", path, "--out", out, "--no-plots", "--workers", "2",
                                  "--no-progress", "--variant", "pid_hand", "--variant",
                                  "slow"),
                             start_new_session=True, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        while not any(line.startswith("[pid_hand]") for line in lines):
            lines.append(child.stdout.readline())
            assert lines[-1] or child.poll() is None, child.stderr.read()
        act(child)
        rest, err = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
    return child.returncode, "".join(lines) + rest, err, out


@needs_signals
@pytest.mark.integration
@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to find the workers")
def test_a_killed_worker_keeps_the_variants_that_finished(tmp_path, cli_cache):
    def kill_a_worker(child):
        workers = _workers_of(child.pid)
        assert workers, "no worker process found"
        os.kill(workers[0], signal.SIGKILL)

    code, out_text, err, out = _parallel_run(tmp_path, kill_a_worker)
    assert code == 1 and "Traceback" not in err, err
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["variants"]["pid_hand"]["status"] == "complete"
    lost = summary["variants"]["slow"]
    assert lost["status"] == "failed" and "worker process running it died" in lost["error"]
    assert "evaluations" not in err + out_text
    assert (out / "pid_hand.csv").read_text().startswith("time,")
    assert (out / "slow.csv").read_text().startswith("# incomplete: lost: the worker")
    assert (out / "report.html").is_file() and not (out / ".cam-cosim.lock").exists()


@needs_signals
@pytest.mark.integration
def test_an_interrupted_parallel_run_marks_the_variants_running(tmp_path, cli_cache):
    code, out_text, err, out = _parallel_run(
        tmp_path, lambda child: os.killpg(child.pid, signal.SIGINT))
    assert code == 130 and err.strip().splitlines()[-1] == "interrupted", err
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["interrupted"] is True
    assert summary["variants"]["pid_hand"]["status"] == "complete"
    assert summary["variants"]["slow"]["status"] == "interrupted"
    assert (out / "slow.csv").read_text().startswith("# incomplete: interrupted")
    assert (out / "report.html").is_file() and "FAILED" not in out_text + err


@needs_cc_here
@pytest.mark.integration
@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_corrupt_cached_library_is_removed_and_rebuilt_never_loaded(tmp_path, damage):
    from cam_cosim.engine.lane import library_file
    from cam_cosim.fmi.native_build import find_compiler

    env = dict(os.environ, CAM_COSIM_CACHE=str(tmp_path / "cache"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CAM_COSIM_CACHE", env["CAM_COSIM_CACHE"])
        path = library_file(find_compiler())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"\x7fELF garbage")
    # loading it as it is was a SIGBUS (truncated) or an OSError (garbage)
    done = subprocess.run([sys.executable, "-c", "from cam_cosim.engine.lane import lane_library; "
                                                 "print(lane_library() is not None)"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "True", done.stderr
    assert (f"warning: cached library {path} is corrupt (its digest differs); removed and "
            "rebuilt") in done.stderr
    assert path.read_bytes() == data or path.stat().st_size > len(data) // 2


@pytest.mark.integration
def test_a_corrupt_cached_fmu_is_removed_and_rebuilt(tmp_path, capsys):
    from cam_cosim.fmi.fmu_build import ensure_built

    path = ensure_built("pid", cache=tmp_path)
    path.write_bytes(path.read_bytes()[:1000])
    again = ensure_built("pid", cache=tmp_path)
    assert f"warning: cached FMU {path} is corrupt (its digest differs); removed and rebuilt" \
        in capsys.readouterr().err
    assert again == path and __import__("zipfile").is_zipfile(again)
    assert ensure_built("pid", cache=tmp_path) == path and capsys.readouterr().err == ""


@pytest.mark.integration
def test_a_disk_that_fills_while_an_fmu_is_extracted_is_a_clean_failure(tmp_path, cli_cache):
    # ulimit -f 146: the pythonfmu runtime's library does not fit
    done, out = _run_under_file_limit(tmp_path, 0.2, 146 * 1024)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    said = done.stdout + done.stderr
    assert "[pid_hand] 0 rows" in said and "FAILED: cannot extract " in said
    assert ": file too large" in said
    summary = json.loads((out / "metrics.json").read_text())
    assert "cannot extract" in summary["variants"]["pid_hand"]["error"]
    assert not (out / ".cam-cosim.lock").exists()
    leftovers = [p for p in Path(tempfile.gettempdir()).glob("cam-cosim-fmu-*/*.partial")]
    assert leftovers == []


def test_every_write_of_a_run_fails_cleanly_when_the_disk_fills(tmp_path, monkeypatch):
    """Each file of a results folder, in turn, meets a full disk: a clean error naming it
    (or, for a CSV, the variant marked and the rest written), no temporary file left."""
    import errno

    import numpy as np

    from cam_cosim import safe_io
    from cam_cosim.errors import SimulationError
    from cam_cosim.output.results import VariantOutcome, write_results
    from cam_cosim.scenario.system import ErrorSignal, Instance, Metrics, Simulation, System

    system = System(simulation=Simulation(0.0, 0.2, 0.1), name="demo",
                    instances={"a": Instance("a", "x")},
                    metrics=Metrics(errors=(ErrorSignal("e", "a.r", "a.y"),), unit_label="rad"))
    data = np.zeros(3, dtype=[("time", float), ("a.r", float), ("a.y", float)])
    data["time"] = [0.0, 0.1, 0.2]
    data["a.r"] = 1.0

    def outcome():
        from cam_cosim.output.metrics import compute_metrics
        return VariantOutcome("base", "base", data, True, None, 0.1,
                              compute_metrics(data, system.metrics))

    real = safe_io._create_temp
    files: list[str] = []

    def counting(path, suffix=".tmp"):
        files.append(Path(path).name)
        return real(path, suffix)

    monkeypatch.setattr(safe_io, "_create_temp", counting)
    (tmp_path / "whole").mkdir()
    write_results(system, [outcome()], tmp_path / "whole", echo=lambda s: None)
    assert {"scenario.resolved.toml", "base.toml", "base.csv", "metrics.json",
            "report.html"} <= set(files) and any(f.endswith(".png") for f in files)
    for victim in dict.fromkeys(files):
        folder = tmp_path / f"full_{victim}"
        folder.mkdir()

        def full(path, suffix=".tmp", victim=victim):
            if Path(path).name == victim:
                raise OSError(errno.ENOSPC, "No space left on device")
            return real(path, suffix)

        monkeypatch.setattr(safe_io, "_create_temp", full)
        try:
            report = write_results(system, [outcome()], folder, echo=lambda s: None)
            assert victim == "base.csv", victim   # only a CSV lets the rest be written
            assert [str(e) for e in report.write_errors] == \
                [f"cannot write {folder / 'base.csv'}: no space left on the device"]
            doc = json.loads((folder / "metrics.json").read_text())
            assert doc["variants"]["base"]["csv"] is None
            assert "no space left" in doc["variants"]["base"]["csv_error"]
            assert "its CSV is absent" in (folder / "report.html").read_text()
        except SimulationError as exc:
            assert victim != "base.csv"
            assert str(exc).startswith("cannot write ") and victim in str(exc)
            assert str(exc).endswith(": no space left on the device")
        leftovers = [p for p in folder.rglob("*") if p.name.startswith(".")]
        assert leftovers == [], leftovers


@needs_signals
def test_an_interrupted_animation_leaves_no_file_behind(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.resolved.toml").write_text('[instances.arm]\nfmu = "manipulator"\n')
    t = [i * 0.01 for i in range(6001)]   # 60 s: 1200 frames, far more than the wait
    (run / "v.csv").write_text("time,arm.q1,arm.q2\n" + "".join(
        f"{x!r},{0.5 * x % 1.0!r},{0.2!r}\n" for x in t))
    # ready: the frames are being written, into a temporary file beside the target
    code, out, err, took = _interrupt(_cli("animate", run, "--no-progress"),
                                      lambda: any(run.glob(".animation_v.gif.*")))
    assert code == 130 and err.strip().splitlines()[-1] == "interrupted", err
    assert "Traceback" not in err and took < 10
    assert sorted(p.name for p in run.iterdir()) == ["scenario.resolved.toml", "v.csv"]


@pytest.mark.integration
def test_a_run_into_a_folder_of_planted_links_writes_through_none(tmp_path, cli_cache):
    import cam_cosim.cli

    path = _scenario(tmp_path, "", stop=0.05)
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("precious")
    names = (".report.html.tmp", "report.html", "pid_hand.csv", "metrics.json",
             "scenario.resolved.toml")
    for name in names:
        (out / name).symlink_to(victim)
    assert cam_cosim.cli.main(["run", str(path), "--out", str(out), "--variant", "pid_hand",
                               "--no-plots", "--workers", "1", "--no-progress"]) == 0
    assert victim.read_text() == "precious"
    for name in names[1:]:
        assert (out / name).is_file() and not (out / name).is_symlink(), name


@pytest.mark.integration
def test_a_full_disk_while_the_cache_is_written_is_one_clean_message(tmp_path, monkeypatch,
                                                                     capsys):
    import errno

    import cam_cosim.cli
    from cam_cosim import safe_io

    real = safe_io._create_temp

    def full(path, suffix=".tmp"):
        if Path(path).suffix == ".fmu":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, suffix)

    monkeypatch.setattr(safe_io, "_create_temp", full)
    monkeypatch.setenv("CAM_COSIM_CACHE", str(tmp_path / "cache"))
    assert cam_cosim.cli.main(["info", "pid"]) == 1
    err = capsys.readouterr().err
    assert "error: cannot write " in err and ": no space left on the device" in err
    assert "Traceback" not in err
    leftovers = [p for p in (tmp_path / "cache").rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []
