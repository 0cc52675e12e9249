"""Property tests: Hypothesis generates scenarios, ``--set`` values, state files and names
against the invariant every round of hostile input has checked.

The invariant: the command exits 0, 1, 2 or 130; no traceback; its output is bounded;
nothing is written outside ``--out``; no file the command did not write is changed.

Commands run in-process (``cam_cosim.cli.main``) on small inputs, with few examples each,
so that the whole file stays within a minute.
"""

from __future__ import annotations

import json
import re
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cam_cosim.cli
from cosim_testkit import fmu_with_identifier, short_case_b

_SETTINGS = dict(deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])
_MAX_OUTPUT = 20_000   # characters of stdout + stderr


def _tree(folder: Path) -> dict[str, bytes | str]:
    """Every entry below ``folder`` with its content (a link: its target)."""
    out: dict[str, bytes | str] = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_symlink():
            out[rel] = f"-> {p.readlink()}"
        elif p.is_file():
            out[rel] = p.read_bytes()
        else:
            out[rel] = "<folder>"
    return out


def _holds(capsys, args, root: Path, out: Path | None = None) -> int:
    """Run the command; check the invariant against ``root`` (everything there but
    ``out`` must be left as it was)."""
    before = {k: v for k, v in _tree(root).items()
              if out is None or not (root / k).is_relative_to(out)}
    code = cam_cosim.cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert code in (0, 1, 2, 130), (code, text[-2000:])
    assert "Traceback" not in text, text[-4000:]
    assert len(text) < _MAX_OUTPUT, len(text)
    after = {k: v for k, v in _tree(root).items()
             if out is None or not (root / k).is_relative_to(out)}
    assert after == before, set(after) ^ set(before) or "a file changed"
    return code


# --------------------------------------------------------------------------- values

_plain_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 5e-324, 0.0, -0.0, 1e-300, 1e300]),
    st.integers(min_value=-(10**30), max_value=10**30))
# an integer written with up to 6000 digits (Python converts at most 4300)
_numbers = st.one_of(_plain_numbers,
                     st.integers(min_value=1, max_value=6000).map(lambda n: "9" * n))
_set_text = st.one_of(
    _numbers.map(lambda v: v if isinstance(v, str) else repr(v)),
    st.sampled_from(["true", "false", '"text"', "'", "", "=", "nan", "inf", "-inf"]),
    st.text(alphabet=string.printable, max_size=40))
_targets = st.sampled_from(["ctrl1.kp", "pid_hand:ctrl1.kp", ":ctrl1.kp", "simulation.stop",
                            "simulation.step", "simulation.start", "dist1.amplitude",
                            "nope.x", "ctrl1.", "pid_hand:simulation.stop", "a" * 500])


@pytest.mark.integration
@settings(max_examples=20, **_SETTINGS)
@given(target=_targets, value=_set_text)
def test_any_set_value_holds_the_invariant(tmp_path_factory, cli_cache, capsys, target,
                                           value):
    root = tmp_path_factory.mktemp("set")
    scenario = short_case_b(root, stop=0.01)
    out = root / "out"
    _holds(capsys, ["run", scenario, "--variant", "pid_hand", "--out", out, "--no-plots",
                    "--no-progress", "--workers", "1", "--set", f"{target}={value}"],
           root, out)


# --------------------------------------------------------------------------- scenarios

_toml_scalars = st.one_of(_plain_numbers, st.integers(min_value=1, max_value=4000).map(
    lambda n: int("9" * n)), st.booleans(),
                          st.text(max_size=20))
_toml_values = st.recursive(_toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(min_size=1, max_size=8), inner,
                                                  max_size=3)), max_leaves=12)
_keys = st.sampled_from(["simulation.stop", "simulation.step", "simulation.name",
                         "simulation.algorithm", "record.interval", "record.variables",
                         "instances.ctrl1.parameters.kp", "instances.ctrl1.fmu",
                         "instances.dist1.parameters.amplitude", "metrics.window",
                         "compare.pid_hand.label", "compare.x", "extends", "new.key"])


def _set_key(doc: dict, dotted: str, value) -> None:
    *parents, last = dotted.split(".")
    for name in parents:
        nxt = doc.get(name)
        if not isinstance(nxt, dict):
            nxt = doc[name] = {}
        doc = nxt
    doc[last] = value


@pytest.mark.integration
@settings(max_examples=25, **_SETTINGS)
@given(changes=st.lists(st.tuples(_keys, _toml_values), min_size=1, max_size=3),
       depth=st.sampled_from([0, 0, 0, 40, 5000]))
def test_any_scenario_holds_the_invariant(tmp_path_factory, cli_cache, capsys, changes,
                                          depth):
    import tomllib

    import tomli_w

    root = tmp_path_factory.mktemp("scenario")
    doc = tomllib.loads(short_case_b(root, stop=0.01).read_text())
    for key, value in changes:
        _set_key(doc, key, value)
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):   # nothing TOML can write (a NaN key, ...)
        return
    if depth:
        text += "\n[deep]\n" + "x" + ".x" * depth + " = 1\n"
    path = root / "s.toml"
    path.write_text(text)
    _holds(capsys, ["check", path], root)


# --------------------------------------------------------------------------- state files

_json = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(allow_nan=False, allow_infinity=False),
              st.integers(min_value=-(2**70), max_value=2**70), st.text(max_size=10)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(
                                ["scenario", "algorithms", "population", "iterations", "runs",
                                 "seed", "overrides", "variants", "metrics", "errors",
                                 "torques", "label", "complete", "x", "fun", "kind", "files",
                                 "optimizer", "history"]), inner, max_size=5)),
    max_leaves=20)
_raw = st.one_of(_json.map(json.dumps), st.binary(max_size=200).map(
    lambda b: b.decode("latin-1")), st.sampled_from(["", "{", "[" * 100_000, "1" * 5000]))


@settings(max_examples=40, **_SETTINGS)
@given(tune=_raw, marker=st.one_of(st.none(), _raw))
def test_any_tuning_state_holds_the_invariant(tmp_path_factory, capsys, tune, marker):
    root = tmp_path_factory.mktemp("state")
    folder = root / "t"
    folder.mkdir()
    (folder / "tune.json").write_text(tune)
    (folder / "fingerprint.json").write_text('{"settings": {}, "system_sha256": "x"}')
    if marker is not None:
        (folder / ".cam-cosim-folder.json").write_text(marker)
    assert _holds(capsys, ["tune", "--resume", folder, "--workers", "1", "--no-progress"],
                  root) == 2


@settings(max_examples=40, **_SETTINGS)
@given(metrics=_raw)
def test_any_metrics_json_holds_the_invariant(tmp_path_factory, capsys, metrics):
    root = tmp_path_factory.mktemp("metrics")
    folder = root / "run"
    folder.mkdir()
    (folder / "metrics.json").write_text(metrics)
    before = _tree(root)
    code = cam_cosim.cli.main(["report", str(folder)])
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert code in (0, 1, 2, 130) and "Traceback" not in text and len(text) < _MAX_OUTPUT
    after = _tree(root)
    after.pop("run/report.html", None)   # the one file report writes
    assert after == before


# --------------------------------------------------------------------------- names

@settings(max_examples=40, **_SETTINGS)
@given(identifier=st.one_of(st.text(max_size=30), st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,20}",
                                                                fullmatch=True),
                            st.sampled_from(["/tmp/x", "../x", "a/b", "a\\b", "C:x", ".",
                                             "..", "x" * 300])))
def test_any_model_identifier_is_a_c_identifier_or_refused(tmp_path_factory, capsys,
                                                           identifier):
    root = tmp_path_factory.mktemp("names")
    fmu = fmu_with_identifier(root / "m.fmu", identifier)
    code = _holds(capsys, ["info", fmu], root)
    if code == 0:
        assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,199}", identifier), identifier
