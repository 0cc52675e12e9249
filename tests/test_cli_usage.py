"""The command line as a newcomer meets it: --version, every option's default and a true
help text, a line while FMUs are built, the README's test command, hints that ignore
case, and messages that say paths are relative to the scenario file. In-process, and
(but the one that builds an FMU) without FMUs."""

from __future__ import annotations

import argparse
import re
import shutil
from pathlib import Path

import pytest

from cam_cosim import __version__
from cam_cosim.cli import _parser, main
from cam_cosim.scenario.parse import parse_scenario

ROOT = Path(__file__).resolve().parents[1]


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"cam-cosim {__version__}"
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", __version__)   # pyproject's, as installed


def test_every_option_says_its_default_in_help():
    missing = []
    for name, parser in _subcommands().items():
        for action in parser._actions:
            if not action.option_strings or action.required or isinstance(
                    action, (argparse._HelpAction, argparse._StoreTrueAction,
                             argparse._VersionAction)):
                continue
            if "default" not in (action.help or ""):
                missing.append(f"{name} {action.option_strings[-1]}")
    assert not missing, f"no default in --help: {missing}"
    # The tuner's budget as the README gives it.
    text = _subcommands()["tune"].format_help()
    for default in ("else 20)", "else 50)", "else 10)", "else issa)"):
        assert default in " ".join(text.split()), default


def test_each_help_text_is_true():
    commands = _subcommands()
    fmus = next(a for a in commands["info"]._actions if "--fmus" in a.option_strings)
    assert "scenario" not in fmus.help and "bare built-in name" in fmus.help
    check = next(a for a in commands["check"]._actions if a.dest == "scenario")
    assert check.help and "scenario" in check.help
    for name, parser in commands.items():
        for action in parser._actions:
            if not action.option_strings and action.dest not in ("help",):
                assert action.help, f"{name} {action.dest} has no help text"


def test_the_readme_test_command_says_how_long_and_gives_the_fast_marker():
    readme = (ROOT / "README.md").read_text()
    block = readme[readme.index("<!-- test-command -->"):readme.index("<!-- /test-command -->")]
    around = readme[readme.index("<!-- test-command -->") - 600:
                    readme.index("<!-- /test-command -->") + 600]
    assert "python -m pytest -q" in block
    assert re.search(r"\d+ minutes", around), "the test command's duration"
    assert '-m "not integration"' in around, "the fast subset beside it"


@pytest.mark.integration   # builds one FMU (about half a second)
def test_a_line_says_that_fmus_are_built_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CAM_COSIM_CACHE", str(tmp_path / "cache"))
    assert main(["info", "pid"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"^building the pythonfmu FMUs \(once: they are kept in .*cache; about "
                     r"[\d.]+ s each\)…$", err, re.M), err
    assert main(["info", "pid"]) == 0     # cached: nothing said
    assert "building" not in capsys.readouterr().err


def test_built_in_names_are_hinted_whatever_their_case(tmp_path, capsys):
    assert main(["info", "PID"]) == 2
    assert "(did you mean 'pid'?)" in capsys.readouterr().err
    text = (ROOT / "scenarios" / "case_b.toml").read_text().replace(
        'fmu = "manipulator"', 'fmu = "Manipulator"', 1)
    path = tmp_path / "case_b.toml"
    path.write_text(text)
    shutil.copytree(ROOT / "scenarios" / "gains", tmp_path / "gains")
    problems = [p for p in parse_scenario(path).problems if p.key == "instances.arm.fmu"]
    assert len(problems) == 1 and "(did you mean 'manipulator'?)" in problems[0].message


def test_a_scenario_copied_elsewhere_is_told_its_paths_are_relative_to_it(tmp_path):
    path = tmp_path / "case_b.toml"
    shutil.copy(ROOT / "scenarios" / "case_b.toml", path)   # without its gains/ folder
    problems = [p for p in parse_scenario(path).problems if p.key.endswith("parameters_file")]
    assert problems
    for p in problems:
        assert "not found" in p.message and "gains/" in p.message
        assert f"relative to the scenario file's folder, {tmp_path}" in p.message
    text = path.read_text().replace('fmu = "manipulator"', 'fmu = "fmus/arm.fmu"', 1)
    path.write_text(text)
    (problem,) = [p for p in parse_scenario(path).problems if p.key == "instances.arm.fmu"]
    assert f"relative to the scenario file's folder, {tmp_path}" in problem.message


def test_help_says_where_no_progress_applies():
    from cam_cosim.cli import PROGRESS_COMMANDS

    commands = _subcommands()
    for name in PROGRESS_COMMANDS:
        options = {o for a in commands[name]._actions for o in a.option_strings}
        assert "--no-progress" in options, name
    without = [name for name, parser in commands.items() if name not in PROGRESS_COMMANDS
               and any("--no-progress" in a.option_strings for a in parser._actions)]
    assert not without, without
    epilog = " ".join(_parser().format_help().split("progress:")[-1].split())
    for name in PROGRESS_COMMANDS:
        assert re.search(rf"\b{name}\b", epilog), name
    assert "--no-progress" in epilog and "without a terminal" in epilog
