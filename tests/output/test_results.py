"""Results on disk: CSV round trips, the results folder of a run, output folders."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cam_cosim.engine.execution import RunResult
from cam_cosim.errors import FmuCallError, SimulationError, UsageError
from cam_cosim.output.results import (INCOMPLETE_PREFIX, failure_label, read_csv,
                                      run_outcome, write_csv, write_results)
from cam_cosim.output.results_folder import prepare_out_dir
from cam_cosim.scenario.system import ErrorSignal, Instance, Metrics, Simulation, System


def sample_array():
    arr = np.zeros(3, dtype=[("time", "f8"), ("a.y", "f8"), ("b.q[1]", "f8")])
    arr["time"] = [0.0, 0.1, 0.2]
    arr["a.y"] = [1 / 3, -2.5e-17, math.nan]
    arr["b.q[1]"] = [1e300, 0.1 + 0.2, math.inf]
    return arr


def test_csv_round_trip_is_exact_and_complete_file_has_no_marker(tmp_path):
    arr = sample_array()
    path = tmp_path / "out.csv"
    write_csv(path, arr, complete=True)
    assert path.read_text().splitlines()[0] == "time,a.y,b.q[1]"
    back, complete, error = read_csv(path)
    assert complete and error is None
    assert back.dtype.names == arr.dtype.names
    for name in arr.dtype.names:
        np.testing.assert_array_equal(back[name], arr[name])  # repr round-trips exactly


def test_incomplete_csv_is_marked_on_its_first_line(tmp_path):
    err = FmuCallError("ctrl", "fmi2DoStep", 4, 0.5, ["[Fatal] boom\nsecond line"])
    path = tmp_path / "partial.csv"
    write_csv(path, sample_array()[:2], complete=False, error=err)
    first = path.read_text().splitlines()[0]
    assert first.startswith(INCOMPLETE_PREFIX)
    assert "\n" not in first and "fmi2DoStep" in first and "boom" in first
    back, complete, error = read_csv(path)
    assert not complete and "boom" in error
    assert len(back) == 2


def test_empty_result_round_trips(tmp_path):
    arr = sample_array()[:0]
    path = tmp_path / "empty.csv"
    write_csv(path, arr, complete=False, error="initialization failed")
    back, complete, error = read_csv(path)
    assert len(back) == 0 and back.dtype.names == arr.dtype.names
    assert not complete and error == "initialization failed"


def test_write_csv_needs_a_structured_array(tmp_path):
    with pytest.raises(ValueError):
        write_csv(tmp_path / "x.csv", np.zeros(3), complete=True)


# --- output folders -------------------------------------------------------------------------


def test_prepare_out_dir_creates_nested_folders(tmp_path):
    out = prepare_out_dir(tmp_path / "a" / "b")
    assert out.is_dir() and list(out.iterdir()) == []


def test_prepare_out_dir_refuses_a_folder_under_a_file_and_leaves_nothing(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(UsageError) as info:
        prepare_out_dir(tmp_path / "file" / "sub" / "deeper")
    assert info.value.problems[0].key == "--out"
    assert "Not a directory" in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_prepare_out_dir_removes_what_it_created_when_it_cannot_write(tmp_path, monkeypatch):
    from cam_cosim import safe_io

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(safe_io, "_create_temp", refuse)
    with pytest.raises(UsageError, match="permission denied"):
        prepare_out_dir(tmp_path / "new" / "folder", key="--resume")
    assert not (tmp_path / "new").exists()


# --- the results folder ---------------------------------------------------------------------


def _system():
    return System(simulation=Simulation(0.0, 0.2, 0.1),
                  instances={"a": Instance("a", "x")}, name="demo",
                  metrics=Metrics(errors=(ErrorSignal("e", "a.r", "a.y"),), unit_label="rad"))


def _data(n):
    d = np.zeros(n, dtype=[("time", "f8"), ("a.r", "f8"), ("a.y", "f8")])
    d["time"] = np.arange(n) * 0.1
    d["a.r"] = 1.0
    d["a.y"] = np.linspace(0.0, 1.0, n)
    return d


def test_a_failed_outcome_is_labelled_with_its_time():
    error = SimulationError("boom", instance="a", time=0.1)
    result = RunResult(_data(2), False, error)
    outcome = run_outcome("v", "V", result, _system().metrics)
    assert outcome.display_label == "V (FAILED at t = 0.1 s)"
    assert failure_label(None) == "(FAILED)"
    fine = run_outcome("w", "W", RunResult(_data(3), True), _system().metrics)
    assert fine.display_label == "W" and fine.metrics["errors"]["e"]["rmse"] > 0


def test_write_results_writes_every_file_and_marks_failures(tmp_path):
    system = _system()
    ok = run_outcome("ok", "good", RunResult(_data(3), True), system.metrics)
    bad = run_outcome("bad", "broken", RunResult(_data(2), False,
                                                 SimulationError("x", time=0.1)),
                      system.metrics)
    lines = []
    report = write_results(system, [ok, bad], tmp_path, plots=True, echo=lines.append)
    assert report.failed
    assert {p.name for p in tmp_path.iterdir()} == {"ok.csv", "bad.csv", "metrics.json",
                                                   "scenario.resolved.toml", "plots",
                                                   "resolved", "report.html"}
    assert {p.name for p in (tmp_path / "resolved").iterdir()} == {"ok.toml", "bad.toml"}
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["variants"]["bad"]["status"] == "failed"
    assert doc["variants"]["bad"]["failed_at_s"] == 0.1
    assert doc["variants"]["ok"]["status"] == "complete"
    assert "broken (FAILED at t = 0.1 s)" in lines[0]
    _, complete, error = read_csv(tmp_path / "bad.csv")
    assert not complete and error == "x"
    assert report.plots and all(p.stat().st_size > 1000 for p in report.plots)
