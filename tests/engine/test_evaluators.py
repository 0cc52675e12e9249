"""Evaluators: the scheduler address is input, and worker processes die with their parent."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cam_cosim.cli import main
from cam_cosim.engine import evaluators
from cam_cosim.engine.evaluators import check_scheduler_address
from cam_cosim.errors import UsageError

ROOT = Path(__file__).resolve().parents[2]
CASE_A = ROOT / "tests" / "data" / "case_a_1ms_rigid.toml"


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "127.0.0.1:8786",
                                     "tls://scheduler.example:443", "tcp://[::1]:8786",
                                     "inproc://10.0.0.1/1234/1"])
def test_scheduler_addresses_of_dask_forms_are_accepted(address):
    assert check_scheduler_address(address) == address


@pytest.mark.parametrize("address, fragment", [
    ("garbage", "got 'garbage'"),
    ("http://127.0.0.1:8786", "the scheme 'http'"),
    ("tcp://127.0.0.1", "got 'tcp://127.0.0.1'"),
    ("tcp://127.0.0.1:99999", "99999"),
    ("tcp://host name:1", "host name"),
])
def test_malformed_scheduler_addresses_are_refused(address, fragment):
    with pytest.raises(UsageError, match="--scheduler") as info:
        check_scheduler_address(address)
    assert fragment in str(info.value)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.integration
def test_an_unreachable_scheduler_is_bad_input_within_the_timeout(tmp_path, cli_cache,
                                                                  builtin_fmu, monkeypatch,
                                                                  capsys):
    for name in ("manipulator", "joint_reference", "disturbance", "fntsmc_leso"):
        builtin_fmu(name)   # built before: the one line said is the error, in any test order
    monkeypatch.setattr(evaluators, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc = main(["tune", str(CASE_A), "--out", str(out), "--no-progress",
               "--scheduler", f"tcp://127.0.0.1:{_free_port()}"])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert rc == 2 and "no Dask scheduler answered" in err and "within 1 s" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert elapsed < 20
    assert not out.exists()
    for address in ("garbage", "http://127.0.0.1:8786"):
        assert main(["tune", str(CASE_A), "--out", str(out), "--scheduler", address]) == 2
        assert "--scheduler" in capsys.readouterr().err
        assert not out.exists()


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")   # a zombie has exited; only its parent can reap it


@pytest.mark.integration
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_worker_processes_die_when_the_tuner_is_killed(tmp_path, cli_cache):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    tuner = subprocess.Popen([sys.executable, "-m", "cam_cosim.cli", "tune", str(CASE_A),
                              "--workers", "2", "--population", "20", "--iterations", "50",
                              "--runs", "1", "--no-progress", "--out", str(out)],
                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300   # a loaded machine: the loop ends when it can
        workers = []
        while time.monotonic() < deadline:   # the pool is up once evaluations are logged
            log = out / "evaluations.csv"
            if log.exists() and log.read_text().count("\n") > 2:
                workers = _children(tuner.pid)
                break
            time.sleep(0.2)
        assert len(workers) >= 2, "the tuner did not start its workers"
        tuner.send_signal(signal.SIGKILL)
        tuner.wait(10)
        deadline = time.monotonic() + 10
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [p for p in workers if _alive(p)], "workers outlived the killed tuner"
    finally:
        if tuner.poll() is None:
            tuner.kill()
