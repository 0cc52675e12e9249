"""Shared test fixtures.

``builtin_fmu`` builds the built-in FMUs on demand into a cache private to the test session,
so that tests never depend on (or pollute) the user's cache.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory):
    """A build cache folder private to this test session."""
    return tmp_path_factory.mktemp("fmu_cache")


@pytest.fixture(scope="session")
def builtin_fmu(fmu_cache):
    """Return a function ``name -> Path`` giving the built FMU for a built-in name."""
    from cam_cosim.fmi.fmu_build import ensure_built

    def get(name: str):
        return ensure_built(name, cache=fmu_cache)

    return get


@pytest.fixture
def cli_cache(fmu_cache, monkeypatch):
    """Point the CLI's build cache (``$CAM_COSIM_CACHE``) at the session cache."""
    monkeypatch.setenv("CAM_COSIM_CACHE", str(fmu_cache))
    return fmu_cache


@pytest.fixture(scope="module")
def session_cache(fmu_cache):
    """The session's build cache as ``$CAM_COSIM_CACHE`` for a whole test module (for
    module-scoped fixtures that load scenarios)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CAM_COSIM_CACHE", str(fmu_cache))
        yield fmu_cache
