"""Foreign FMUs in our slots, our FMUs in a foreign host.

* A PID controller FMU written in C (``tests/c/pid_fmu.c``), built here with the C compiler
  against the FMI 2.0 headers fmpy ships, goes into Case B's controller slots through the
  scenario alone and gives the Python PID's results.
* A C host (``tests/c/host.c``) loads one of our pythonfmu FMUs with the environment
  ``cam-cosim host-env`` prints, and steps it to the pure model's numbers.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.cli import main
from cam_cosim.fmi.fmu_files import model_description
from cam_cosim.fmi.hosting import host_environment
from cam_cosim.scenario.toml_writer import dump_document, dump_scenario
from cam_cosim_fmus.models.pid import pid_coefficients, pid_step

pytestmark = pytest.mark.integration

HERE = Path(__file__).resolve().parents[1]   # tests/
SCENARIOS = HERE.parent / "scenarios"
C = HERE / "c"


@pytest.fixture(scope="module")
def cc():
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (cc or gcc) on this machine")
    return compiler


@pytest.fixture(scope="module")
def fmi_headers():
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    assert (headers / "fmi2Functions.h").is_file()
    return headers


@pytest.fixture(scope="module")
def c_pid_fmu(cc, fmi_headers, tmp_path_factory):
    """CPid.fmu, built from tests/c/pid_fmu.c."""
    root = tmp_path_factory.mktemp("cpid")
    binaries = root / "fmu" / "binaries" / "linux64"
    binaries.mkdir(parents=True)
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-shared", "-fPIC",
                    f"-I{fmi_headers}", str(C / "pid_fmu.c"), "-o",
                    str(binaries / "CPid.so")], check=True)
    fmu = root / "CPid.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.write(C / "pid_modelDescription.xml", "modelDescription.xml")
        zf.write(binaries / "CPid.so", "binaries/linux64/CPid.so")
    return fmu


def test_the_c_pid_is_a_valid_fmu_with_the_pid_slot_interface(c_pid_fmu, builtin_fmu):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(c_pid_fmu)) == []
    ours = {v.name: (v.causality, v.type) for v in
            model_description(builtin_fmu("pid")).modelVariables}
    theirs = {v.name: (v.causality, v.type) for v in
              model_description(c_pid_fmu).modelVariables}
    assert theirs == ours


def test_the_c_pid_in_case_bs_slots_gives_the_python_pids_results(c_pid_fmu, fmu_cache,
                                                                  tmp_path, monkeypatch):
    monkeypatch.setenv("CAM_COSIM_CACHE", str(fmu_cache))
    stop = 1.5
    scenario = cam_cosim.load_scenario(SCENARIOS / "rigid" / "case_b.toml", variants=["pid_hand"])
    python_run = cam_cosim.run(scenario, "pid_hand", stop=stop)
    # The same system with only the two controller FMUs named differently: data, not code.
    system = scenario.variant("pid_hand").system
    doc = tomllib.loads(dump_scenario(system))
    for slot in ("ctrl1", "ctrl2"):
        assert doc["instances"][slot]["fmu"] == "pid"
        doc["instances"][slot]["fmu"] = str(c_pid_fmu)
    path = tmp_path / "case_b_c_pid.toml"
    path.write_text(dump_document(doc))
    c_run = cam_cosim.run(cam_cosim.load_scenario(path), stop=stop)
    assert python_run.complete and c_run.complete
    for name in ("arm.q1", "arm.q2", "ctrl1.tau", "ctrl2.tau"):
        np.testing.assert_allclose(c_run.data[name], python_run.data[name], rtol=0,
                                   atol=1e-9, err_msg=name)
    assert np.max(np.abs(python_run.data["ctrl1.tau"])) > 0.1     # it did control


@pytest.fixture(scope="module")
def host(cc, fmi_headers, tmp_path_factory):
    exe = tmp_path_factory.mktemp("host") / "host"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2",
                    f"-I{fmi_headers}", str(C / "host.c"), "-o", str(exe), "-ldl"],
                   check=True)
    return exe


def test_a_c_host_runs_our_pid_fmu_with_the_printed_environment(host, builtin_fmu, tmp_path,
                                                                 capsys):
    try:
        env_lines = host_environment()
    except cam_cosim.UsageError as exc:
        pytest.skip(str(exc))
    assert main(["host-env"]) == 0
    printed = dict(line.split("=", 1) for line in capsys.readouterr().out.splitlines())
    assert printed == env_lines
    fmu = builtin_fmu("pid")
    folder = tmp_path / "pid"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder)
    md = model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    h, n = 1e-3, 50
    args = [str(host), str(folder), md.coSimulation.modelIdentifier, md.guid, repr(h), str(n),
            f"{vr['q_ref']}=0.3,{vr['q']}=0.1", f"{vr['tau']}"]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    bare = subprocess.run(args, env=env, capture_output=True, text=True)
    assert bare.returncode == 1 and "_Py_NoneStruct" in bare.stderr
    done = subprocess.run(args, env={**env, **env_lines}, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    rows = np.array([[float(x) for x in line.split(",")] for line in done.stdout.split()])
    assert rows.shape == (n, 2)
    c = pid_coefficients(10.0, 5.0, 0.6, 0.005, 5.0, 0.0, 0, h)   # the FMU's defaults
    state, expected = (), []
    for _ in range(n):
        tau, state = pid_step(c, state, 0.3, 0.0, 0.0, 0.1, 0.0)
        expected.append(tau)
    np.testing.assert_array_equal(rows[:, 1], expected)
    assert len(set(expected)) > 1      # the integral moved it
