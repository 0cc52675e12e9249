"""[margins] read and checked: bad input gets every problem, exit 2, nothing written."""

import shutil
from pathlib import Path

import pytest

from cam_cosim.cli import main
from cam_cosim.scenario.parse import parse_scenario

ROOT = Path(__file__).resolve().parents[2]


def _copy(tmp_path, text_change=None, drop_margins=False):
    for f in ("case_b.toml",):
        shutil.copy(ROOT / "scenarios" / f, tmp_path / f)
    shutil.copytree(ROOT / "scenarios" / "gains", tmp_path / "gains")
    path = tmp_path / "case_b.toml"
    text = path.read_text()
    if drop_margins:
        start = text.index("[margins]")
        text = text[:start] + text[text.index("[paper]"):]
    if text_change:
        text = text_change(text)
    path.write_text(text)
    return path


def test_the_shipped_tables_parse():
    for name in ("case_b", "case_c", "case_c_coupled"):
        parsed = parse_scenario(ROOT / "scenarios" / f"{name}.toml")
        assert not parsed.problems
        spec = parsed.system.margins
        assert [j.injection for j in spec.joints] == ["arm.tau_m1", "arm.tau_m2"]
        assert spec.frequencies >= 40 and spec.f_min <= 0.5 and spec.f_max >= 200


def test_bad_keys_are_all_reported(tmp_path):
    path = _copy(tmp_path, lambda t: t.replace("frequencies = 200", "frequencies = 10")
                 .replace("amplitude = 0.1 ", "amplitude = -1 ")
                 .replace('sign = -1, limit = "arm.u_max" },\n    { name = "joint2"',
                          'sign = 2, limit = "arm.u_max" },\n    { name = "joint2"'))
    problems = parse_scenario(path).problems
    keys = {p.key for p in problems}
    assert {"margins.frequencies", "margins.amplitude", "margins.joints[0].sign"} <= keys


@pytest.mark.parametrize("value, accepted", [("0.5", 0.5), ("2", 2), ("0.05", None),
                                             ('"1"', None)])
def test_the_transient_is_a_number_of_periods_down_to_a_tenth(tmp_path, value, accepted):
    path = _copy(tmp_path, lambda t: t.replace("frequencies = 200",
                                               f"frequencies = 200\ntransient_periods = {value}"))
    parsed = parse_scenario(path)
    keys = {p.key for p in parsed.problems}
    if accepted is None:
        assert keys == {"margins.transient_periods"}, parsed.problems
        assert "a number of periods >= 0.1" in parsed.problems[0].message
    else:
        assert not parsed.problems
        assert parsed.system.margins.transient_periods == accepted


def _refused(tmp_path, capsys, path, command="margins", *extra) -> str:
    """Run the command on ``path``: exit 2, nothing written; its error output."""
    out = tmp_path / "out"
    assert main([command, str(path), "--fmus", "native", "--out", str(out), "--no-progress",
                 *extra]) == 2
    assert not out.exists()
    return capsys.readouterr().err


def test_no_operating_points_exits_2_and_writes_nothing(tmp_path, capsys):
    err = _refused(tmp_path, capsys, _copy(tmp_path, drop_margins=True))
    assert "declares no operating points" in err


def test_a_plant_without_the_injection_input_exits_2(tmp_path, capsys):
    path = _copy(tmp_path, lambda t: t.replace('injection = "arm.tau_m1"',
                                               'injection = "arm.tau_mX"'))
    assert "has no variable 'tau_mX'" in _refused(tmp_path, capsys, path)


def test_run_with_margins_but_no_operating_points_exits_2_before_running(tmp_path, capsys):
    err = _refused(tmp_path, capsys, _copy(tmp_path, drop_margins=True), "run", "--margins",
                   "--no-plots")
    assert "declares no operating points" in err


def test_a_point_setting_an_unknown_parameter_exits_2_naming_it(tmp_path, capsys):
    path = _copy(tmp_path, lambda t: t.replace('{ name = "hold0", "ref1.q0" = 0.0',
                                               '{ name = "hold0", "ref1.q0_typo" = 0.0'))
    assert "margins.points[0].ref1.q0_typo" in _refused(tmp_path, capsys, path)
