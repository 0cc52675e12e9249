"""Every shipped scenario, every variant, on the pythonfmu and the native FMUs: the same
recorded values, bit for bit. Also one sweep and one tuning, and the SSP export.

The pythonfmu runs are the slow part, so the suite compares the first ``CI_HORIZON`` seconds
of each variant (every recorded value of those rows); ``CAM_COSIM_FULL_HORIZON=1`` compares
the full horizon of every scenario (a few minutes; docs/performance.md gives the last run).
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.fmi import native_build
from cam_cosim.fmi.fmu_catalog import parse_builtin
from cam_cosim.scenario.parse import read_scenario

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not native_build.native_available(),
                       reason="no C compiler: the native FMUs cannot be built here"),
]

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
FULL = os.environ.get("CAM_COSIM_FULL_HORIZON", "") not in ("", "0")
#: Seconds of each variant compared in the test suite.
CI_HORIZON = 0.6


def _runnable() -> list[str]:
    """Every shipped scenario (in scenarios/ and its rigid/), as the parser reads it: a
    file with instances, its own or those it extends (not a parameters file)."""
    names = []
    for path in sorted(SCENARIOS.rglob("*.toml")):
        if "gains" not in path.parts and path.name != "example_gains.toml" \
                and read_scenario(path).instances:
            names.append(path.relative_to(SCENARIOS).as_posix())
    return names


def _same_records(a, b, what):
    assert a.complete == b.complete, what
    assert a.data.dtype.names == b.data.dtype.names, what
    assert len(a.data) == len(b.data), what
    for name in a.data.dtype.names:
        x, y = a.data[name], b.data[name]
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        if not same.all():
            row = int(np.argmin(same))
            pytest.fail(f"{what}: {name} differs first at row {row} (t = "
                        f"{a.data['time'][row]!r}): pythonfmu {x[row]!r}, native {y[row]!r}")


@pytest.mark.parametrize("scenario", _runnable())
def test_every_variant_gives_the_same_bits_on_both_sets(scenario, session_cache):
    py = cam_cosim.load_scenario(SCENARIOS / scenario)
    c = cam_cosim.load_scenario(SCENARIOS / scenario, fmus="native")
    assert list(py.variants) == list(c.variants)
    for name, resolved in c.variants.items():
        for inst in resolved.system.instances.values():
            builtin = parse_builtin(inst.fmu)
            assert builtin is None or builtin[0] == "native", (name, inst.name, inst.fmu)
    for name in py.variants:
        sim = py.variants[name].system.simulation
        stop = None if FULL else min(sim.stop, sim.start + CI_HORIZON)
        a = cam_cosim.run(py, name, stop=stop)
        b = cam_cosim.run(c, name, stop=stop)
        _same_records(a, b, f"{scenario} [{name}]")
        assert a.metrics == b.metrics


def _trimmed(tmp_path: Path, source: str, overrides: str) -> Path:
    """A small scenario in ``tmp_path`` that extends a shipped one with ``overrides``."""
    path = tmp_path / f"trimmed_{Path(source).name}"
    path.write_text(f"extends = {json.dumps(str(SCENARIOS / source))}\n{overrides}")
    return path


def _rows(path: Path, drop=("wall",)) -> list[dict]:
    with path.open() as f:
        return [{k: v for k, v in row.items() if not any(d in k for d in drop)}
                for row in csv.DictReader(line for line in f if not line.startswith("#"))]


def test_a_sweep_gives_the_same_points_on_both_sets(tmp_path, session_cache):
    path = _trimmed(tmp_path, "rigid/case_b_montecarlo.toml", "[sweep]\nsamples = 2\n")
    reports = {}
    for fmus in ("pythonfmu", "native"):
        scenario = cam_cosim.load_scenario(path, stop=1.2, fmus=fmus)
        out = tmp_path / fmus
        reports[fmus] = cam_cosim.sweep(scenario, out, workers=1, progress=False,
                                        plots=False, echo=lambda s: None)
    py_rows = _rows(tmp_path / "pythonfmu" / "points.csv")
    c_rows = _rows(tmp_path / "native" / "points.csv")
    assert py_rows and py_rows == c_rows


def test_a_tuning_gives_the_same_evaluations_on_both_sets(tmp_path, session_cache):
    results = {}
    for fmus in ("pythonfmu", "native"):
        scenario = cam_cosim.load_scenario(SCENARIOS.parent / "tests" / "data" / "case_a_1ms_rigid.toml", run=False,
                                           tuning=True, stop=1.5, fmus=fmus)
        out = tmp_path / fmus
        cam_cosim.tune(scenario, out, ["issa"], population=4, iterations=2, runs=1, seed=3,
                       workers=1, progress=False, echo=lambda s: None)
        results[fmus] = _rows(out / "evaluations.csv", drop=("wall", "time_s", "seconds"))
    assert results["pythonfmu"] and results["pythonfmu"] == results["native"]


def test_the_export_of_a_native_system_carries_only_native_fmus(tmp_path, session_cache):
    import zipfile
    scenario = cam_cosim.load_scenario(SCENARIOS / "case_b.toml", variants=["pid"],
                                       fmus="native")
    ssp = cam_cosim.export_ssp(scenario.variant("pid"), tmp_path / "b.ssp")
    with zipfile.ZipFile(ssp) as z:
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
        assert fmus
        for name in fmus:
            with zipfile.ZipFile(z.open(name)) as inner:
                members = inner.namelist()
                assert not any(m.startswith("resources/") for m in members), name
    back = cam_cosim.load_scenario(ssp)
    a = cam_cosim.run(back, stop=0.2)
    b = cam_cosim.run(scenario, "pid", stop=0.2)
    # the package carries [record] in our annotation: it records what the scenario does
    for name in ("time", "arm.q1", "arm.q2"):
        np.testing.assert_array_equal(a.data[name], b.data[name])
