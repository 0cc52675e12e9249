"""libcosim (the Open Simulation Platform's master, through libcosimpy) runs our exported
Case B SSP and agrees with our master: an independent check of the export and the master."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.fmi import native_build

pytestmark = pytest.mark.integration

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
N_STEPS = 15000            # 1.5 s at 0.1 ms: the step response and the disturbance


def _libcosim():
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as exc:   # its wheels exist for CPython 3.11 on x86-64 Linux only
        pytest.skip(f"libcosimpy cannot be imported here ({exc}); it is installed by the "
                    "test extra on CPython 3.11, x86-64 Linux")
    log_output_level(CosimLogLevel.ERROR)
    return CosimExecution, CosimObserver


def _sets():
    from cam_cosim.fmi.native_build import native_available
    native = pytest.param("native", marks=pytest.mark.skipif(
        not native_available(), reason="no C compiler: no native FMUs here"))
    return ["pythonfmu", native]


@pytest.fixture(scope="module", params=_sets())
def case_b(fmu_cache, request):
    """Case B on the pythonfmu FMUs, and on their native twins (which libcosim loads with
    no Python in the process's way, and which our master runs on its compiled lane)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CAM_COSIM_CACHE", str(fmu_cache))
        yield cam_cosim.load_scenario(SCENARIOS / "rigid" / "case_b.toml",
                                      variants=["fntsmc_leso_hand", "table2"],
                                      fmus=request.param)


@pytest.mark.skipif(not native_build.native_available(),
                    reason="no C compiler: no native FMUs here")
def test_libcosims_default_thread_pool_runs_the_native_export_to_the_same_numbers(
        fmu_cache, tmp_path, monkeypatch):
    """Without numWorkerThreads = 0, libcosim steps the FMUs in parallel threads; native
    FMUs hold no interpreter lock, and give the serial numbers exactly."""
    _libcosim()
    from cam_cosim.scenario.ssp import SSD_NAME
    import zipfile
    monkeypatch.setenv("CAM_COSIM_CACHE", str(fmu_cache))
    resolved = cam_cosim.load_scenario(SCENARIOS / "case_b.toml", variants=["table2"],
                                       fmus="native").variant("table2")
    serial = _export(resolved, tmp_path / "serial.ssp", time_grid="nanoseconds")
    pooled = tmp_path / "pooled.ssp"
    with zipfile.ZipFile(serial) as zin, zipfile.ZipFile(pooled, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == SSD_NAME:
                data = data.replace(b' numWorkerThreads="0"', b"")
            zout.writestr(info, data)
    np.testing.assert_array_equal(_libcosim_joint_angles(pooled, resolved),
                                  _libcosim_joint_angles(serial, resolved))
    np.testing.assert_array_equal(*_ours(serial, _libcosim_joint_angles(serial, resolved)))


def _export(resolved, path: Path, time_grid: str = "float") -> Path:
    sim = dataclasses.replace(resolved.system.simulation, time_grid=time_grid)
    resolved = dataclasses.replace(
        resolved, system=dataclasses.replace(resolved.system, simulation=sim))
    return cam_cosim.export_ssp(resolved, path)


def _libcosim_joint_angles(ssp: Path, resolved) -> np.ndarray:
    CosimExecution, CosimObserver = _libcosim()
    execution = CosimExecution.from_ssp_file(str(ssp))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    assert set(index) == set(resolved.system.instances)
    refs = [resolved.index.variable(f"arm.{v}").value_reference for v in ("q1", "q2")]
    theirs = np.empty((N_STEPS, 2))
    for k in range(N_STEPS):
        execution.step()
        theirs[k] = observer.last_real_values(index["arm"], refs)
    return theirs


def _ours(ssp: Path, theirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Our run of the package, and libcosim's values (one row per step) at the points we
    record: the package carries [record] (every 1 ms, every tenth step)."""
    scenario = cam_cosim.load_scenario(ssp)
    run = cam_cosim.run(scenario, stop=N_STEPS * 1e-4)
    assert run.complete
    every = scenario.variant("base").record_every
    return np.c_[run.data["arm.q1"], run.data["arm.q2"]][1:], theirs[every - 1::every]


def test_libcosim_runs_our_export_to_the_same_joint_angles(case_b, tmp_path):
    _libcosim()
    resolved = case_b.variant("fntsmc_leso_hand")
    ssp = _export(resolved, tmp_path / "case_b.ssp")
    ours_q, theirs = _ours(ssp, _libcosim_joint_angles(ssp, resolved))
    assert ours_q.shape == theirs.shape
    assert np.max(np.abs(ours_q[-1])) > 0.5          # the arm followed the 45 deg step
    # Agreement to rounding: libcosim's integer-nanosecond clock gives t_k and h_k that
    # differ from our start + k h by an ulp now and then.
    np.testing.assert_allclose(theirs, ours_q, rtol=0, atol=1e-9)


def test_on_libcosims_time_grid_our_master_gives_libcosims_numbers_exactly(case_b, tmp_path):
    """libcosim's t_k (integer nanoseconds) and h_k = t_{k+r} - t_k through our master: the
    same numbers bit for bit, even for Table 2's sliding mode, which turns the ulp
    differences of the default grid into a visible difference."""
    _libcosim()
    resolved = case_b.variant("table2")
    ssp = _export(resolved, tmp_path / "table2_ns.ssp", time_grid="nanoseconds")
    assert cam_cosim.load_scenario(ssp).system.simulation.time_grid == "nanoseconds"
    ours_q, theirs = _ours(ssp, _libcosim_joint_angles(ssp, resolved))
    np.testing.assert_array_equal(ours_q, theirs)
    # On our default grid the same system differs from libcosim's by rounding only, which
    # the discontinuous control law amplifies (1.2e-5 rad at 1.5 s when measured).
    default, _ = _ours(_export(resolved, tmp_path / "table2.ssp"), theirs)
    assert 0 < np.max(np.abs(default - theirs)) < 1e-3
