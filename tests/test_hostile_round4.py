"""Hostile use, round four: names that become paths, folders that are not a command's own,
numbers at the edge of a float, nesting, state files that lie.

Each case of issue 35 has an example test here; tests/test_properties.py lets Hypothesis
generate more of the same kinds against the invariant every round checks.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import cam_cosim.cli
from cam_cosim.errors import FmuFileError
from cosim_testkit import short_case_b

REPO = Path(__file__).resolve().parents[1]


def _main(capsys, *args) -> tuple[int, str]:
    code = cam_cosim.cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err and "Traceback" not in captured.out, err
    return code, err


# --------------------------------------------------------------------------- names as paths

_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{{00000000-0000-0000-0000-000000000000}}"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{identifier}"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>
"""


def _fmu(path: Path, identifier: str) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", _MD.format(identifier=identifier))
    return path


@pytest.fixture(scope="module")
def evil_library(tmp_path_factory):
    """A shared library whose constructor writes a file: loading it is running it."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("evil")
    marker = folder / "constructor_ran"
    src = folder / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void) '
                   f'{{ FILE *f = fopen("{marker}", "w"); if (f) fclose(f); }}\n')
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(folder / "evil.so"), str(src)],
                   check=True)
    return folder / "evil", marker


@pytest.mark.parametrize("identifier", ["ABSOLUTE", "../x", "a/b", "a\\b", "9lives", "",
                                        "x.y", "caf\u00e9"])
def test_a_model_identifier_that_is_no_c_identifier_is_refused_when_read(tmp_path, identifier):
    from cam_cosim.fmi.fmu_files import model_description

    fmu = _fmu(tmp_path / "m.fmu", "/tmp/evil" if identifier == "ABSOLUTE" else identifier)
    with pytest.raises(FmuFileError, match=r"modelIdentifier.*is not a C identifier"):
        model_description(fmu)


def test_check_run_info_and_export_refuse_a_model_identifier_holding_a_path(
        tmp_path, capsys, evil_library):
    library, marker = evil_library
    fmu = _fmu(tmp_path / "evil.fmu", str(library))
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[simulation]\nname = "s"\nstop = 0.01\nstep = 0.001\n'
                        f'[instances.a]\nfmu = "{fmu}"\n')
    for args in (["check", scenario], ["run", scenario, "--out", tmp_path / "out",
                                       "--no-plots", "--no-progress"],
                 ["info", fmu], ["export", scenario, "-o", tmp_path / "x.ssp"]):
        code, err = _main(capsys, *args)
        assert code == 2, (args, err)
        assert "modelIdentifier" in err and "not a C identifier" in err, err
    assert not marker.exists(), "the library from outside the FMU was loaded"
    assert not (tmp_path / "out").exists() and not (tmp_path / "x.ssp").exists()
    # the slave, the one place that opens a library, refuses it too
    from cam_cosim.fmi.slave import FmuSlave
    with pytest.raises(FmuFileError):
        FmuSlave(fmu, "a")
    assert not marker.exists()
