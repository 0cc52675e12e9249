"""Building FMUs from their adapters: bundling, the content-keyed cache, locating FMUs."""

from __future__ import annotations

import zipfile

import pytest

from cam_cosim.errors import BuildError
from cam_cosim.fmi.fmu_build import (BUILTIN_FMUS, build_fmu, ensure_built, fmu_sources_dir,
                                     locate_fmu)

ADAPTER = '''
from pythonfmu import DefaultExperiment

from cam_cosim_fmus.fmu_base import CamFmu
from cam_cosim_fmus.models.pid import pid_coefficients


class BuildTestGain(CamFmu):
    """y = k * u (version {version})."""

    description = "build test"
    default_experiment = DefaultExperiment(0.0, 1.0, 0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("k", 2.0, "1", "gain")
        self.add_input("u", 0.0, "1", "in")
        self.add_output("y", 0.0, "1", "out")

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u
        return True
'''


def test_every_builtin_has_its_adapter():
    for name, spec in BUILTIN_FMUS.items():
        assert (fmu_sources_dir() / spec.script).is_file(), name


def test_locate_fmu_prefers_builtins_and_resolves_paths_against_the_scenario(tmp_path):
    (tmp_path / "pid").write_text("a file named like a built-in")
    path, builtin, looked = locate_fmu("pid", tmp_path, build=lambda n: tmp_path / f"{n}.fmu")
    assert (path, builtin, looked) == (tmp_path / "pid.fmu", True, "pid")
    assert locate_fmu("pid", tmp_path, build=None) == (None, True, "pid")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.fmu").write_bytes(b"PK")
    assert locate_fmu("sub/mine.fmu", tmp_path) == ((tmp_path / "sub" / "mine.fmu").resolve(),
                                                    False, str((tmp_path / "sub" / "mine.fmu")
                                                               .resolve()))
    path, builtin, looked = locate_fmu("nope.fmu", tmp_path)
    assert path is None and not builtin and looked.endswith("nope.fmu")
    assert locate_fmu("bad\0name", tmp_path)[0] is None


def test_an_adapter_may_import_only_the_bundled_modules(tmp_path):
    script = tmp_path / "bad.py"
    script.write_text(ADAPTER.format(version=1).replace(
        "from cam_cosim_fmus.models.pid import pid_coefficients",
        "from cam_cosim.scenario.parse import load_scenario"))
    with pytest.raises(BuildError, match="only cam_cosim_fmus.models and cam_cosim_fmus.fmu_base"):
        build_fmu(script, tmp_path / "out")
    two = tmp_path / "two.py"
    two.write_text(ADAPTER.format(version=1) + "\n\nclass Another(BuildTestGain):\n    pass\n")
    with pytest.raises(BuildError, match="exactly one class"):
        build_fmu(two, tmp_path / "out")


@pytest.mark.integration
def test_the_fmu_bundles_its_code_under_a_unique_name_and_the_cache_follows_the_source(
        tmp_path):
    script = tmp_path / "gain.py"
    script.write_text(ADAPTER.format(version=1))
    cache = tmp_path / "cache"
    first = ensure_built(script, cache=cache)
    assert ensure_built(script, cache=cache) == first          # cached: not built again
    with zipfile.ZipFile(first) as zf:
        names = zf.namelist()
        lib = [n for n in names if n.endswith("_lib/models/pid.py")]
        assert len(lib) == 1 and lib[0].startswith("resources/")
        module = lib[0].split("/")[1]
        assert module.startswith("buildtestgain_") and module.endswith("_lib")
        staged = next(n for n in names if n.startswith("resources/buildtestgain_")
                      and n.endswith(".py"))
        source = zf.read(staged).decode()
    assert "cam_cosim." not in source and f"{module}.models.pid" in source
    script.write_text(ADAPTER.format(version=2))               # an edited source
    second = ensure_built(script, cache=cache)
    assert second != first and second.is_file() and first.is_file()


def test_a_missing_adapter_is_a_build_error(tmp_path):
    with pytest.raises(BuildError, match="no FMU source"):
        ensure_built(tmp_path / "nope.py", cache=tmp_path)
