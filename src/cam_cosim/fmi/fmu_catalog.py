"""The built-in FMUs: which there are, where their sources live, and the two sets of them.

Every built-in FMU exists twice:

* ``pythonfmu`` (the default): the adapter ``fmus/NAME.py`` built with pythonfmu
  (:mod:`cam_cosim.fmi.fmu_build`); it runs the readable Python models of
  :mod:`cam_cosim_fmus.models` inside the host's Python;
* ``native``: its C twin ``fmus/native/NAME.c`` (:mod:`cam_cosim.fmi.native_build`), a plain
  shared library with the same variables and the same results, bit for bit, and no Python.

A scenario names a built-in by its name (``fmu = "pid"``), which means the scenario's set
(``[simulation] fmus``, default ``"pythonfmu"``), or by ``SET:NAME`` (``"native:pid"``,
``"pythonfmu:pid"``), which means that set whatever the scenario's.

The build cache lives in ``$CAM_COSIM_CACHE`` (default ``~/.cache/cam-cosim``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cam_cosim_fmus

__all__ = ["BUILTIN_FMUS", "FmuSpec", "FMU_SETS", "DEFAULT_FMU_SET", "cache_dir",
           "fmu_sources_dir", "parse_builtin", "in_set", "builtin_role"]

#: The sets of built-in FMUs, the default first.
FMU_SETS = ("pythonfmu", "native")
DEFAULT_FMU_SET = "pythonfmu"


@dataclass(frozen=True)
class FmuSpec:
    """A built-in FMU: its adapter script (in ``fmus/``), what it is, the label of a
    variant that swaps it in and names none, and its role in a system (the report's
    profile)."""

    script: str
    summary: str
    label: str
    role: str


#: Built-in FMUs by the name scenarios use, in order: the FMU side's own list
#: (:data:`cam_cosim_fmus.CATALOG`, beside the adapters).
BUILTIN_FMUS: dict[str, FmuSpec] = {name: FmuSpec(**entry)
                                    for name, entry in cam_cosim_fmus.CATALOG.items()}


def fmu_sources_dir() -> Path:
    """The folder of everything bundled into an FMU: the repository's ``fmus/``, installed
    as the package ``cam_cosim_fmus`` (the adapters, ``fmu_base.py``, ``models/`` with
    each model's C twin beside it, and ``native/``)."""
    return Path(cam_cosim_fmus.__file__).resolve().parent


def cache_dir() -> Path:
    """Root of the build cache (``$CAM_COSIM_CACHE`` or ``~/.cache/cam-cosim``)."""
    root = os.environ.get("CAM_COSIM_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "cam-cosim"


def parse_builtin(fmu: str) -> tuple[str, str] | None:
    """``(set, name)`` if ``fmu`` names a built-in FMU, else None.

    ``"pid"`` is ``("pythonfmu", "pid")`` (a bare name is the default set until
    :func:`in_set` maps it); ``"native:pid"`` is ``("native", "pid")``.
    """
    if not isinstance(fmu, str):
        return None
    if fmu in BUILTIN_FMUS:
        return DEFAULT_FMU_SET, fmu
    fmu_set, sep, name = fmu.partition(":")
    if sep and fmu_set in FMU_SETS and name in BUILTIN_FMUS:
        return fmu_set, name
    return None


def in_set(fmu: str, fmu_set: str) -> str:
    """What ``fmu`` means in a scenario whose set is ``fmu_set``.

    A bare built-in name becomes ``SET:NAME`` for a set other than the default; an explicit
    ``SET:NAME`` and anything that is not a built-in stay as they are.
    """
    if fmu in BUILTIN_FMUS and fmu_set != DEFAULT_FMU_SET:
        return f"{fmu_set}:{fmu}"
    return fmu


def builtin_role(fmu: str) -> str | None:
    """The role of a built-in FMU (``"plant"``, ``"references"``, ``"disturbance"``,
    ``"control"``) named as a scenario names it (``pid``, ``native:pid``); None for a file."""
    builtin = parse_builtin(fmu)
    return BUILTIN_FMUS[builtin[1]].role if builtin is not None else None
