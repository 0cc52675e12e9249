"""Progress: bars on a terminal only (or when forced), a bar over the stages of one piece of
work, and a build's bar over its FMUs."""

from __future__ import annotations

import io
from pathlib import Path

from cam_cosim import api
from cam_cosim.output.progress import (FORCE_VARIABLE, NoProgress, is_terminal, progress_bar,
                                       stages)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_bars_only_on_a_terminal_unless_forced(monkeypatch):
    monkeypatch.delenv(FORCE_VARIABLE, raising=False)
    assert not is_terminal(io.StringIO()) and is_terminal(_Terminal())
    monkeypatch.setenv(FORCE_VARIABLE, "always")
    assert is_terminal(io.StringIO())
    monkeypatch.setenv(FORCE_VARIABLE, "never")
    assert not is_terminal(_Terminal())
    assert isinstance(progress_bar(3, "x", stream=_Terminal(), lines=False), NoProgress)


def test_a_bar_over_stages_counts_the_stages_before_the_one_running(monkeypatch):
    monkeypatch.delenv(FORCE_VARIABLE, raising=False)
    stream = _Terminal()
    with stages(("initialization", "assembly", "validation"), "export", stream=stream,
                mininterval=0) as bar:
        bar.start("initialization")
        assert bar.bar.n == 0
        bar.start("assembly")
        assert bar.bar.n == 1
        bar.start("validation")
        assert bar.bar.n == 2
    shown = stream.getvalue().replace("\r", "\n")
    assert "export (assembly): 1/3" in shown and "export (validation): 2/3" in shown
    assert "export (initialization): 1/3" not in shown   # a stage is shown with its count


def test_stages_draw_nothing_without_a_terminal(monkeypatch):
    monkeypatch.delenv(FORCE_VARIABLE, raising=False)
    stream = io.StringIO()
    with stages(("a", "b"), "work", stream=stream) as bar:
        bar.start("a")
        bar.start("b")
    assert stream.getvalue() == ""


def test_a_build_shows_a_bar_over_its_fmus_on_a_terminal(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv(FORCE_VARIABLE, "always")
    asked = []

    def build(name: str) -> Path:
        asked.append(name)
        return tmp_path / f"{name}.fmu"

    built, problems = api.build_fmus(build=build, progress=True)
    assert len(built) == len(asked) == len(api.BUILTIN_FMUS) and problems == {}
    err = capsys.readouterr().err
    assert "build pythonfmu: 100%" in err and f"{len(asked)}/{len(asked)}" in err
    api.build_fmus(build=build, progress=False)
    assert capsys.readouterr().err == ""
    monkeypatch.delenv(FORCE_VARIABLE)
    api.build_fmus(build=build, progress=True)     # captured output is no terminal
    assert capsys.readouterr().err == ""
