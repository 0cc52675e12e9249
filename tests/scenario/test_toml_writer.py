"""The TOML writer: tomli-w underneath, floats bit for bit, our comment and checks on top."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from cam_cosim.errors import ScenarioError
from cam_cosim.scenario.toml_writer import dump_document, leading_comment, toml_key


def test_floats_read_back_bit_for_bit_and_numpy_scalars_are_plain_numbers():
    rng = np.random.default_rng(7)
    values = list(rng.standard_normal(200) * 10.0 ** rng.integers(-300, 300, 200))
    values += [0.1 + 0.2, 5e-324, 1.7976931348623157e308, -0.0]
    doc = {"a": {"x": values, "n": np.int64(3), "f": np.float64(0.1), "s": "q\"\\\u0001\n"},
           "rows": [{"k": 1.5}, {"k": 2.5}]}
    back = tomllib.loads(dump_document(doc, comment="line one\n\nline three"))
    assert [v.hex() for v in back["a"]["x"]] == [float(v).hex() for v in values]
    assert back["a"]["n"] == 3 and back["a"]["f"] == 0.1 and back["a"]["s"] == "q\"\\\u0001\n"
    assert back["rows"] == [{"k": 1.5}, {"k": 2.5}]


def test_the_comment_opens_the_file_and_is_its_description(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(dump_document({"a": 1}, comment="what it is\n\nand why"))
    assert path.read_text().startswith("# what it is\n#\n# and why\n")
    assert leading_comment(path) == "what it is\n\nand why"


@pytest.mark.parametrize("bad", [math.inf, math.nan, object()])
def test_what_a_scenario_cannot_hold_is_refused_naming_the_key(bad):
    with pytest.raises(ScenarioError) as info:
        dump_document({"t": {"k": [1.0, bad]}})
    assert info.value.problems[0].key == "t.k"


def test_keys_are_bare_when_they_can_be():
    assert toml_key("ctrl1") == "ctrl1" and toml_key("x[1]/y") == '"x[1]/y"'
