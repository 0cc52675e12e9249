"""Running the variants: on worker processes the same files and numbers as one at a time;
progress is a bar on a terminal and a plain line per finished item elsewhere."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

import cam_cosim
from cam_cosim.cli import main
from cam_cosim.fmi import native_build
from cam_cosim.output.progress import LineProgress, NoProgress, progress_bar

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.mark.integration
@pytest.mark.skipif(not native_build.native_available(),
                    reason="no C compiler: the native FMUs cannot be built here")
def test_a_parallel_run_writes_the_files_and_numbers_of_a_serial_one(session_cache, tmp_path):
    scenario = cam_cosim.load_scenario(SCENARIOS / "rigid" / "case_b.toml", stop=1.2, fmus="native",
                                       variants=["table2", "pid", "ladrc_hand"])
    lines = {1: [], 2: []}
    for n in (1, 2):
        report = cam_cosim.run_scenario(scenario, tmp_path / f"w{n}", plots=False,
                                        workers=n, echo=lines[n].append)
        assert [o.name for o in report.outcomes] == ["table2", "pid", "ladrc_hand"]
        assert all(o.complete for o in report.outcomes)
    serial, parallel = tmp_path / "w1", tmp_path / "w2"
    names = sorted(p.relative_to(serial).as_posix() for p in serial.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(parallel).as_posix()
                           for p in parallel.rglob("*") if p.is_file())
    for name in names:
        if name.endswith((".csv", ".toml")):
            assert (serial / name).read_bytes() == (parallel / name).read_bytes(), name

    def numbers(folder):
        doc = json.loads((folder / "metrics.json").read_text())
        for v in doc["variants"].values():
            assert v.pop("wall_time_s") > 0
        assert doc.pop("finished_utc") and doc.pop("cam_cosim_version")   # when, with what
        return doc

    assert numbers(serial) == numbers(parallel)
    # One line per finished variant, in the scenario's order, the same either way.
    strip = [[line.split(" rows")[0] for line in lines[n] if line.startswith("[")]
             for n in (1, 2)]
    assert strip[0] == strip[1] == ["[table2] 1201", "[pid] 1201", "[ladrc_hand] 1201"]


def test_without_a_terminal_progress_is_a_line_per_item_and_never_a_carriage_return():
    stream = io.StringIO()
    bar = progress_bar(3, "variants", "variant", stream=stream)
    assert isinstance(bar, LineProgress)
    for name in ("a", "b", "c"):
        bar.set_postfix_str(name)
        bar.update(1)
    bar.close()
    assert stream.getvalue().splitlines() == ["variants: 1/3 variant (a)",
                                              "variants: 2/3 variant (b)",
                                              "variants: 3/3 variant (c)"]
    assert "\r" not in stream.getvalue()
    # A bar over what is no item (simulated time) prints nothing there; --no-progress none.
    assert isinstance(progress_bar(5.0, "t", "s", stream=stream, lines=False), NoProgress)
    assert isinstance(progress_bar(5, enabled=False), NoProgress)


def test_a_terminal_gets_a_bar(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    stream = Tty()
    bar = progress_bar(4, "frames", "frame", stream=stream)
    bar.update(4)
    bar.close()
    assert "4/4" in stream.getvalue() and "\r" in stream.getvalue()


def test_workers_must_be_at_least_one(capsys):
    assert main(["run", str(SCENARIOS / "case_b.toml"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
