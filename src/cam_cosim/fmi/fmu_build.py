"""Build cam-cosim's FMUs from their sources, and cache them by source content.

Each built-in FMU is one adapter script in ``fmus/`` (installed as the package
``cam_cosim_fmus``). Its imports of ``cam_cosim_fmus.models`` and ``cam_cosim_fmus.fmu_base`` are
rewritten to a package bundled into the FMU's resources under a name unique to that FMU and
to its source content (``<identifier>_<hash>_lib``). Two reasons:

* every ``.fmu`` is self-contained: it runs in any Python 3 with pythonfmu's binary, without
  cam-cosim installed;
* pythonfmu FMUs loaded in one Python host share one interpreter and so one module cache;
  unique module names let any number of our FMUs (and two versions of one) load together.

The cache lives in ``$CAM_COSIM_CACHE`` (default ``~/.cache/cam-cosim``) under
``fmus/<key>/``, where the key hashes the adapter, every bundled file and the pythonfmu
version, so that an edited source is rebuilt automatically and a fresh checkout never needs
a manual build step. Each entry is stored with its digest and verified before use
(:mod:`cam_cosim.fmi.build_cache`): a corrupt one is removed and rebuilt, never loaded.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Callable

import pythonfmu
from pythonfmu.builder import FmuBuilder

from . import native_build
from ..errors import BuildError
from ..safe_io import write_file
from .build_cache import cached, store
from .fmu_catalog import (BUILTIN_FMUS, DEFAULT_FMU_SET, FmuSpec, cache_dir, fmu_sources_dir,
                          in_set, parse_builtin)

__all__ = ["BUILTIN_FMUS", "FmuSpec", "build_fmu", "ensure_built", "cached_fmu", "build_all",
           "cache_dir", "fmu_sources_dir", "locate_fmu", "AnnouncedBuilds", "BUILD_SECONDS"]

#: About how long one built-in FMU takes to build, by set (s; measured on a 2-core
#: machine under load: the nine native twins in 26 s, the nine pythonfmu FMUs in 4 s).
BUILD_SECONDS = {"native": 3.0, "pythonfmu": 0.5}

_BUNDLED_IMPORT = re.compile(r"\bcam_cosim_fmus\.(models|fmu_base)\b")


def _bundled_files() -> list[tuple[str, Path]]:
    """(relative name inside the bundle, source path) for every bundled module."""
    root = fmu_sources_dir()
    files = [("fmu_base.py", root / "fmu_base.py")]
    for p in sorted((root / "models").glob("*.py")):
        files.append((f"models/{p.name}", p))
    return files


def _content_key(script: Path) -> str:
    h = hashlib.sha256()
    h.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    h.update(script.name.encode() + b"\0" + script.read_bytes())
    for rel, path in _bundled_files():
        h.update(rel.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:12]


def _model_class_name(source: str, script: Path) -> str:
    names = re.findall(r"^class\s+(\w+)\s*\(", source, flags=re.M)
    if len(names) != 1:
        raise BuildError(f"{script}: expected exactly one class, found {names or 'none'}")
    return names[0]


def build_fmu(script: str | os.PathLike, out_dir: str | os.PathLike) -> Path:
    """Build one FMU from an adapter script into ``out_dir``.

    Parameters
    ----------
    script : path-like
        The adapter (one ``CamFmu`` subclass). Imports of ``cam_cosim_fmus.models`` and
        ``cam_cosim_fmus.fmu_base`` are bundled; nothing else of cam-cosim may be imported.
    out_dir : path-like
        Destination folder; the FMU is ``<ClassName>.fmu``.

    Returns
    -------
    Path
        The written ``.fmu``.
    """
    script = Path(script).resolve()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    source = script.read_text()
    if re.search(r"\bcam_cosim\.\w+|\bcam_cosim_fmus\.(?!models\b|fmu_base\b)\w+", source):
        raise BuildError(f"{script}: an FMU adapter may import only cam_cosim_fmus.models and "
                         "cam_cosim_fmus.fmu_base (they are bundled); found another cam_cosim "
                         "import")
    class_name = _model_class_name(source, script)
    key = _content_key(script)
    module = f"{class_name.lower()}_{key}"
    lib = f"{module}_lib"
    saved_modules = set(sys.modules)
    with tempfile.TemporaryDirectory(prefix="cam_cosim_build_") as tmp:
        stage = Path(tmp)
        (stage / lib / "models").mkdir(parents=True)
        (stage / lib / "__init__.py").write_text('"""Bundled cam-cosim model code."""\n')
        for rel, path in _bundled_files():
            shutil.copy2(path, stage / lib / rel)
        staged_script = stage / f"{module}.py"
        staged_script.write_text(_BUNDLED_IMPORT.sub(lib + r".\1", source))
        try:
            built = FmuBuilder.build_FMU(
                staged_script, dest=stage / "out", project_files=[stage / lib],
                canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        except Exception as exc:  # pythonfmu raises bare exceptions; give it a type
            raise BuildError(f"building {script.name} failed: {exc}") from exc
        finally:
            # The build imported the staged modules in this process; forget them so that the
            # FMU, when loaded, imports its own bundled copy from its resources folder.
            for name in set(sys.modules) - saved_modules:
                if name == module or name.startswith(lib):
                    del sys.modules[name]
            while str(stage) in sys.path:
                sys.path.remove(str(stage))
        _check_archive(built)
        target = out_dir / f"{class_name}.fmu"
        write_file(target, Path(built).read_bytes())   # readers never see half an FMU
    return target


def _check_archive(path: Path) -> None:
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    if "modelDescription.xml" not in names:
        raise BuildError(f"{path}: no modelDescription.xml in the built FMU")


def ensure_built(name_or_script: str | os.PathLike, cache: Path | None = None) -> Path:
    """Return a built FMU for a built-in name (or adapter path), building it if missing or stale.

    Parameters
    ----------
    name_or_script : str or path-like
        A built-in name (a key of :data:`BUILTIN_FMUS`, or ``SET:NAME`` such as
        ``"native:pid"``, :func:`cam_cosim.fmi.fmu_catalog.parse_builtin`) or the path of an
        adapter script.
    cache : Path, optional
        Cache root; default :func:`cache_dir`.

    Returns
    -------
    Path
        The cached ``.fmu``, keyed by the content of every source that goes into it.
    """
    builtin = parse_builtin(name_or_script) if isinstance(name_or_script, str) else None
    if builtin is not None and builtin[0] == "native":
        return native_build.ensure_native(builtin[1], cache)
    script, folder = _cache_folder(name_or_script, builtin, cache)
    existing = cached(folder, "*.fmu", "FMU")
    if existing is not None:
        return existing
    with tempfile.TemporaryDirectory(prefix="cam_cosim_fmu_") as tmp:
        return store(folder, build_fmu(script, tmp))


def _cache_folder(name_or_script, builtin, cache: Path | None) -> tuple[Path, Path]:
    """``(adapter script, its cache folder)`` of a pythonfmu FMU."""
    if builtin is not None:
        script = fmu_sources_dir() / BUILTIN_FMUS[builtin[1]].script
    else:
        script = Path(name_or_script)
    if not script.is_file():
        raise BuildError(f"no FMU source {script}")
    return script, (cache or cache_dir()) / "fmus" / _content_key(script)


def cached_fmu(name_or_script: str | os.PathLike, cache: Path | None = None) -> Path | None:
    """The FMU :func:`ensure_built` would return, if it is built already (and verified,
    :func:`cam_cosim.fmi.build_cache.cached`); None if it must be built first (nothing is built
    here).

    Parameters
    ----------
    name_or_script, cache
        As for :func:`ensure_built`.
    """
    builtin = parse_builtin(name_or_script) if isinstance(name_or_script, str) else None
    if builtin is not None and builtin[0] == "native":
        return native_build.cached_native(builtin[1], cache)
    _, folder = _cache_folder(name_or_script, builtin, cache)
    return cached(folder, "*.fmu", "FMU")


class AnnouncedBuilds:
    """``build(name) -> Path`` for the scenario loader that says, once per FMU set, before
    the first FMU that is not in the cache is built, that FMUs are being built.

    Parameters
    ----------
    echo : callable
        Where the line goes (the command line: standard error).
    """

    def __init__(self, echo: Callable[[str], None]):
        self.echo = echo
        self.said: set[str] = set()

    def announce(self, names) -> None:
        """Say that the FMUs among ``names`` that are not cached are about to be built."""
        todo: dict[str, int] = {}
        for name in names:
            builtin = parse_builtin(name)
            try:
                if builtin is not None and cached_fmu(name) is None:
                    todo[builtin[0]] = todo.get(builtin[0], 0) + 1
            except (native_build.NoCompilerError, OSError):
                continue   # building says what is wrong
        for fmu_set in todo:
            if fmu_set not in self.said:
                self.said.add(fmu_set)
                each = BUILD_SECONDS.get(fmu_set, 1.0)
                self.echo(f"building the {fmu_set} FMUs (once: they are kept in "
                          f"{cache_dir()}; about {each:g} s each)…")

    def __call__(self, name: str) -> Path:
        self.announce([name])
        return ensure_built(name)


def build_all(out_dir: str | os.PathLike | None = None,
              fmu_set: str = DEFAULT_FMU_SET,
              build: Callable[[str], Path] = ensure_built) -> dict[str, Path]:
    """Build (or fetch from the cache) every built-in FMU of a set.

    Parameters
    ----------
    out_dir : path-like, optional
        If given, copy the FMUs there, named by their model identifiers (``CamPid.fmu``,
        ``CamPidNative.fmu``, ...).
    fmu_set : str
        ``"pythonfmu"`` (default) or ``"native"`` (:data:`cam_cosim.fmi.fmu_catalog.FMU_SETS`).
    build : callable
        ``build(name) -> Path`` (default :func:`ensure_built`; :class:`AnnouncedBuilds`
        says that it builds).

    Returns
    -------
    dict
        Built-in name -> path of the FMU (in ``out_dir`` if given, else in the cache).
    """
    result = {}
    for name in BUILTIN_FMUS:
        path = build(in_set(name, fmu_set))
        if out_dir is not None:
            out = Path(out_dir)
            out.mkdir(parents=True, exist_ok=True)
            path = write_file(out / path.name, path.read_bytes())
        result[name] = path
    return result


def locate_fmu(fmu: str, base_dir: str | os.PathLike | None = None,
               build: Callable[[str], Path] = ensure_built) -> tuple[Path | None, bool, str]:
    """Where the FMU named in a scenario is: the one rule for ``fmu = "..."``.

    A built-in name (a key of :data:`BUILTIN_FMUS`, or ``SET:NAME``) wins over a file of the
    same name and is built on demand; anything else is a path, relative to ``base_dir`` (the
    scenario's folder).

    Parameters
    ----------
    fmu : str
        The value of ``fmu``.
    base_dir : path-like, optional
        Folder that relative paths are relative to (default: the current folder).
    build : callable, optional
        ``build(name) -> Path`` for built-ins (default :func:`ensure_built`); None leaves
        built-ins unbuilt.

    Returns
    -------
    path : Path or None
        The absolute path of the ``.fmu`` file; None for a missing file, or a built-in
        when ``build`` is None.
    builtin : bool
        Whether ``fmu`` names a built-in.
    looked_for : str
        What was looked for, for a message (the built-in name, or the absolute path).

    Raises
    ------
    BuildError
        If building a built-in FMU fails.
    """
    if parse_builtin(fmu) is not None:
        return (None if build is None else Path(build(fmu))), True, fmu
    try:
        path = (Path(base_dir or ".") / fmu).resolve()
        exists = path.is_file()
    except (OSError, ValueError, RuntimeError):  # a NUL, a name too long, a symlink loop
        return None, False, str(Path(base_dir or ".") / fmu)
    return (path if exists else None), False, str(path)
