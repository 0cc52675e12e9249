"""FMU files: content digest, archive safety, model description, safe extraction.

An FMU is a ZIP archive holding code, so it is treated as input:

* :func:`check_archive` refuses members with an absolute path, a drive letter, a ``..``
  component, a backslash, or that are symbolic links. It runs before anything else reads
  an archive, in :func:`model_description` (so ``cam-cosim check`` refuses what ``run``
  would refuse) and in :func:`extract_fmu`.
* :func:`model_description` reads and validates the model description once per file
  content (SHA-256, :func:`fmu_digest`) and requires FMI 2.0 co-simulation. Every name of
  the model description that becomes part of a path is checked there against the
  standard's syntax (:func:`path_name_problems`): the ``modelIdentifier`` of each interface
  (FMI 2.0, section 2.2.1: "the attribute must be a valid C identifier"; it names the
  shared library ``binaries/<platform>/<modelIdentifier>.so``).
  An FMU whose ``modelIdentifier`` is ``/tmp/evil``, ``../x`` or ``a/b`` is refused there,
  before any library is opened, by ``check``, ``run``, ``export``, ``info`` alike. The
  platform folder (``fmpy.platform``) and ``resources/`` are our own names, never the FMU's.
* :func:`extract_fmu` extracts only the members used (``modelDescription.xml``,
  ``binaries/``, ``resources/``; for an SSP its ``.ssd`` and the files the SSD references,
  named by :mod:`cam_cosim.scenario.ssp`), counting bytes as it copies, once per file content per
  process into a private
  temporary folder ``cam-cosim-fmu-*``, removed at exit. A process killed before it could
  remove its folder leaves it behind; each folder holds a lock file that its process keeps
  locked (``fcntl.flock``) while it lives, so the next process that extracts an FMU removes
  the folders whose lock is free (:func:`remove_stale_folders`).

Nothing from an archive is executed here; loading the FMU's shared library is the slave's
job (:mod:`cam_cosim.fmi.slave`).
"""

from __future__ import annotations

import atexit
import hashlib
import os
import re
import shutil
import stat
import tempfile
import threading
import time
import zipfile
from pathlib import Path, PurePosixPath
from types import MappingProxyType
from typing import Collection, Iterable, Mapping
from xml.etree import ElementTree

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: stale folders are left to the OS
    fcntl = None

from fmpy import read_model_description

from ..errors import FmuFileError, Problem, SimulationError
from ..safe_io import archive_problems, extract_member, input_file, write_failure

__all__ = ["fmu_digest", "check_archive", "model_description", "optional_inputs",
           "substep_limits", "extract_fmu", "remove_stale_folders", "distinct_files",
           "unit_definitions", "base_unit_attributes", "path_name_problems",
           "FOLDER_PREFIX", "VENDOR_TOOL"]

#: The tool name of the vendor annotation that lists inputs which may stay unconnected
#: (``<Tool name="cam-cosim"><OptionalInputs names="a b"/></Tool>``).
VENDOR_TOOL = "cam-cosim"

#: Prefix of the per-process extraction folders in the temporary directory.
FOLDER_PREFIX = "cam-cosim-fmu-"
_LOCK_NAME = ".owner.lock"
# A folder without a lock file is taken as stale once older than this (s): younger ones
# may be a process that has just created its folder and not yet its lock.
_UNLOCKED_GRACE_S = 60.0

_lock = threading.Lock()
_digests: dict[tuple[str, int, int], str] = {}
_descriptions: dict[str, object] = {}
_annotations: dict[str, tuple] = {}
_extracted: dict[tuple[str, int], Path] = {}
_folder: Path | None = None
_folder_lock_fd: int | None = None


#: FMI 2.0's syntax of a ``modelIdentifier``: a C identifier (ASCII), at most this long.
_C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,199}")


def path_name_problems(md) -> list[tuple[str, str]]:
    """The names of a model description that would become part of a path and break the
    standard's syntax: ``[(key, message)]``, empty when all are fine.

    Checked: each interface's ``modelIdentifier`` (a C identifier, FMI 2.0 section 2.2.1;
    the shared library's file name). Source files are never extracted (:func:`_used`).

    Parameters
    ----------
    md : fmpy.model_description.ModelDescription
    """
    problems = []
    for kind in ("coSimulation", "modelExchange"):
        interface = getattr(md, kind, None)
        if interface is None:
            continue
        element = "CoSimulation" if kind == "coSimulation" else "ModelExchange"
        identifier = interface.modelIdentifier
        if not isinstance(identifier, str) or not _C_IDENTIFIER.fullmatch(identifier):
            problems.append((f"{element}@modelIdentifier",
                             f"{_quoted(identifier)} is not a C identifier (FMI 2.0: letters, "
                             "digits and '_', not starting with a digit, at most 200); it "
                             "names the FMU's shared library, so it must not hold a path"))
    return problems


def _quoted(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _bad_fmu(path, key: str, message: str) -> FmuFileError:
    return FmuFileError([Problem(str(path), key, message)])


def fmu_digest(path: str | os.PathLike) -> str:
    """Return the SHA-256 hex digest of an FMU file's content.

    The digest is cached per (path, size, modification time), so asking again for an
    unchanged file does not read it again.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.

    Returns
    -------
    str
        64 hexadecimal digits.

    Raises
    ------
    FmuFileError
        If the file does not exist or cannot be read.
    """
    p, problem = input_file(path, "FMU" if Path(path).suffix.lower() != ".ssp"
                            else "SSP package")
    if problem is not None:
        raise _bad_fmu(path, "<file>", problem)
    try:
        st = p.stat()
        key = (str(p), st.st_size, st.st_mtime_ns)
        with _lock:
            if key in _digests:
                return _digests[key]
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError as e:
        raise _bad_fmu(path, "<file>", f"cannot read the FMU file ({e.strerror or e})") from e
    digest = h.hexdigest()
    with _lock:
        _digests[key] = digest
    return digest


def _member_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename
    if "\\" in name:
        return "archive member name contains a backslash"
    if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return "archive member has an absolute path"
    if ".." in PurePosixPath(name).parts:
        return "archive member escapes the extraction folder ('..')"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "archive member is a symbolic link"
    return None


def _kind(path) -> str:
    return "SSP package" if Path(path).suffix.lower() == ".ssp" else "FMU"


def check_archive(path: str | os.PathLike) -> list[zipfile.ZipInfo]:
    """Check that an FMU archive is a ZIP file whose members are all safe to extract.

    Read from the central directory only, before anything is extracted: member names, the
    member count, declared sizes, their total and compression ratios, and names that occur
    twice (:func:`cam_cosim.safe_io.archive_problems`).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    list of zipfile.ZipInfo
        The members.

    Raises
    ------
    FmuFileError
        Naming every unsafe member (absolute path, drive letter, ``..``, backslash,
        symbolic link), or if the file is not a readable ZIP archive.
    """
    try:
        with zipfile.ZipFile(path) as zf:
            members = zf.infolist()
    except (zipfile.BadZipFile, OSError) as e:
        raise _bad_fmu(path, "<archive>", f"not a readable ZIP archive ({e})") from e
    problems = [Problem(str(path), info.filename, msg) for info in members
                for msg in [_member_problem(info)] if msg]
    problems += [Problem(str(path), member, msg)
                 for member, msg in archive_problems(members, _kind(path))]
    if problems:
        raise FmuFileError(problems)
    return members


def model_description(path: str | os.PathLike):
    """Read (once per file content) and return an FMU's model description.

    The archive is checked with :func:`check_archive` first.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.

    Returns
    -------
    fmpy.model_description.ModelDescription
        Shared between callers: treat it as read-only.

    Raises
    ------
    FmuFileError
        If the file cannot be read, holds an unsafe member, or holds no valid FMI 2.0
        co-simulation model description.
    """
    digest = fmu_digest(path)
    with _lock:
        if digest in _descriptions:
            return _descriptions[digest]
    check_archive(path)
    try:
        md = read_model_description(str(path), validate=True)
    except Exception as e:  # fmpy raises bare Exception for schema problems
        raise _bad_fmu(path, "modelDescription.xml", f"invalid model description: {e}") from e
    if md.fmiVersion != "2.0":
        raise _bad_fmu(path, "modelDescription.xml",
                       f"fmiVersion is {md.fmiVersion!r}; expected '2.0'")
    if md.coSimulation is None:
        raise _bad_fmu(path, "modelDescription.xml",
                       "the FMU does not support co-simulation (no <CoSimulation> element)")
    bad_names = path_name_problems(md)
    if bad_names:   # before anything is extracted or a library opened
        raise FmuFileError([Problem(str(path), f"modelDescription.xml: {key}", message)
                            for key, message in bad_names])
    with _lock:
        _descriptions[digest] = md
    return md


def distinct_files(paths: Mapping[str, str | os.PathLike]) -> tuple[dict[str, str],
                                                                 dict[str, Path]]:
    """One file name per distinct FMU content, for a package holding several instances.

    Parameters
    ----------
    paths : Mapping[str, path]
        Per instance, its FMU file.

    Returns
    -------
    names : dict
        Per instance, the file name its FMU gets (``CamPidNative.fmu``; the same for
        instances of the same content; ``_2``, ``_3`` ... after the stem when two contents
        share a file name).
    files : dict
        File name -> the FMU file to copy there.
    """
    names: dict[str, str] = {}
    files: dict[str, Path] = {}
    by_digest: dict[str, str] = {}
    for instance, path in paths.items():
        path = Path(path)
        digest = fmu_digest(path)
        if digest not in by_digest:
            stem, n = path.stem, 1
            file_name = f"{stem}.fmu"
            while file_name in files:
                n += 1
                file_name = f"{stem}_{n}.fmu"
            by_digest[digest] = file_name
            files[file_name] = path
        names[instance] = by_digest[digest]
    return names, files


#: Attributes of an FMI / SSP ``BaseUnit``: the SI base units' exponents.
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def unit_definitions(paths: Iterable[str | os.PathLike], used: Collection[str]) -> dict:
    """The definitions (fmpy's ``Unit``) of the units named in ``used``, from the first of
    the FMUs at ``paths`` that defines each, by name, sorted."""
    found: dict = {}
    for path in dict.fromkeys(paths):
        for unit in model_description(path).unitDefinitions or ():
            if unit.name in used and unit.name not in found:
                found[unit.name] = unit
    return {name: found[name] for name in sorted(found)}


def base_unit_attributes(unit) -> dict[str, str]:
    """A unit's ``BaseUnit`` as XML attributes (the same in FMI 2.0 and SSP 1.0): the
    non-zero exponents, and ``factor`` / ``offset`` when not 1 / 0."""
    b = unit.baseUnit
    if b is None:
        return {}
    attrs = {a: str(getattr(b, a)) for a in _BASE_UNITS if getattr(b, a, 0)}
    if getattr(b, "factor", 1.0) != 1.0:
        attrs["factor"] = repr(float(b.factor))
    if getattr(b, "offset", 0.0) != 0.0:
        attrs["offset"] = repr(float(b.offset))
    return attrs


def optional_inputs(path: str | os.PathLike) -> frozenset:
    """Inputs the FMU declares may stay unconnected (its vendor annotation), by name.

    An FMU without the annotation (any FMU not built by cam-cosim) has none.

    Raises
    ------
    FmuFileError
        As :func:`model_description`.
    """
    return _annotation(path)[0]


def substep_limits(path: str | os.PathLike) -> Mapping[str, int]:
    """Parameters the FMU declares are the largest internal step of its integrator, each
    with the most internal steps one ``doStep`` may take (its vendor annotation:
    ``<SubstepLimit parameter="h_max" maxSubsteps="1000000"/>``).

    Raises
    ------
    FmuFileError
        As :func:`model_description`.
    """
    return _annotation(path)[1]


def _annotation(path) -> tuple[frozenset, Mapping[str, int]]:
    """cam-cosim's vendor annotation of an FMU, read once per file content."""
    model_description(path)   # checks the archive
    digest = fmu_digest(path)
    with _lock:
        if digest in _annotations:
            return _annotations[digest]
    names: set[str] = set()
    limits: dict[str, int] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
        for tool in root.iterfind("VendorAnnotations/Tool"):
            if tool.get("name") == VENDOR_TOOL:
                for element in tool.iterfind("OptionalInputs"):
                    names.update((element.get("names") or "").split())
                for element in tool.iterfind("SubstepLimit"):
                    try:
                        limit = int(element.get("maxSubsteps") or "")
                    except ValueError:
                        continue
                    if element.get("parameter") and limit >= 1:
                        limits[element.get("parameter")] = limit
    except (KeyError, ElementTree.ParseError, zipfile.BadZipFile, OSError):
        pass   # read as plain FMI: no optional inputs, no limits
    found = (frozenset(names), MappingProxyType(limits))
    with _lock:
        _annotations[digest] = found
    return found


def _lock_is_free(lock_file: Path) -> bool:
    """True when no live process holds the lock file (its owner is gone)."""
    if fcntl is None:
        return False
    try:
        fd = os.open(lock_file, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # held: its owner is alive
    finally:
        os.close(fd)  # releases our lock too, if we got it
    return True


def remove_stale_folders(root: str | os.PathLike | None = None) -> list[Path]:
    """Remove the extraction folders of processes that have died.

    A folder is stale when its lock file is not held by any process, or when it has no
    lock file and is older than a minute (a folder of an older cam-cosim, or a process
    killed between creating its folder and its lock).

    Parameters
    ----------
    root : path-like, optional
        The folder to look in; default the temporary directory.

    Returns
    -------
    list of Path
        The folders removed.
    """
    root = Path(root or tempfile.gettempdir())
    removed = []
    try:
        candidates = [p for p in root.iterdir() if p.name.startswith(FOLDER_PREFIX)]
    except OSError:
        return removed
    now = time.time()
    for folder in candidates:
        if folder == _folder or not folder.is_dir() or folder.is_symlink():
            continue
        lock_file = folder / _LOCK_NAME
        try:
            if lock_file.exists():
                stale = _lock_is_free(lock_file)
            else:
                stale = now - folder.stat().st_mtime > _UNLOCKED_GRACE_S
        except OSError:
            continue
        if stale:
            shutil.rmtree(folder, ignore_errors=True)
            if not folder.exists():
                removed.append(folder)
    return removed


def _release_folder() -> None:
    global _folder_lock_fd
    if _folder is not None:
        shutil.rmtree(_folder, ignore_errors=True)
    if _folder_lock_fd is not None:
        try:
            os.close(_folder_lock_fd)
        except OSError:
            pass
        _folder_lock_fd = None


def _process_folder() -> Path:
    """This process's extraction folder, created (and stale ones removed) on first use."""
    global _folder, _folder_lock_fd
    if _folder is None:
        remove_stale_folders()
        folder = Path(tempfile.mkdtemp(prefix=FOLDER_PREFIX))
        fd = os.open(folder / _LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o600)
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)   # held until this process exits
        _folder, _folder_lock_fd = folder, fd
        atexit.register(_release_folder)
    return _folder


def _used(name: str, kind: str) -> bool:
    """Whether a member is extracted: what loading the FMU (or reading the SSP) uses, and
    nothing else (no ``sources/``, ``documentation/``, stray files)."""
    top = name.split("/", 1)[0]
    if kind == "SSP package":
        return ("/" not in name and name.endswith(".ssd")) or top == "resources"
    return name == "modelDescription.xml" or top in ("binaries", "resources")


def extract_fmu(path: str | os.PathLike, copy: int = 0,
                members: Collection[str] | None = None) -> Path:
    """Extract an FMU (or any package checked like one: an SSP) safely, once per file
    content per process.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    copy : int, optional
        Index of a private copy. FMUs that declare ``canBeInstantiatedOnlyOncePerProcess``
        need one extracted (and so separately loaded) library per instance; every other
        FMU shares copy 0.
    members : collection of str, optional
        Extract only these members (an SSP package: its SSD and the files the SSD
        references); default what loading an FMU uses (:func:`_used`).

    Returns
    -------
    Path
        The folder holding ``modelDescription.xml``, ``binaries/`` and ``resources/``.

    Raises
    ------
    FmuFileError
        If the file is not a readable ZIP archive or a member is unsafe
        (see :func:`check_archive`).
    SimulationError
        If the extraction cannot be written (the disk full): nothing is left of it.
    """
    fmu = Path(path)
    digest = fmu_digest(fmu)
    wanted = None if members is None else frozenset(members)
    key = (digest, copy, wanted)
    with _lock:
        if key in _extracted:
            return _extracted[key]
    infos = check_archive(fmu)
    with _lock:
        if key in _extracted:
            return _extracted[key]
        which = "" if wanted is None else "-" + hashlib.sha256(
            "\0".join(sorted(wanted)).encode()).hexdigest()[:8]
        target = _process_folder() / f"{digest[:20]}-{copy}{which}"
        partial = target.with_name(target.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        try:
            partial.mkdir(parents=True)
            root = partial.resolve()
            with zipfile.ZipFile(fmu) as zf:
                for info in infos:
                    if not (_used(info.filename, _kind(fmu)) if wanted is None
                            else info.filename in wanted):
                        continue
                    dest = (partial / info.filename).resolve()
                    # Belt and braces after the name checks: the resolved path stays inside.
                    if dest != root and root not in dest.parents:
                        raise _bad_fmu(fmu, info.filename, "archive member escapes the folder")
                    extract_member(zf, info, dest)
        except zipfile.BadZipFile as e:
            shutil.rmtree(partial, ignore_errors=True)
            raise _bad_fmu(fmu, "<archive>", f"not a ZIP archive ({e})") from e
        except OSError as e:   # the disk full, no space for the temporary folder
            shutil.rmtree(partial, ignore_errors=True)
            raise SimulationError(f"cannot extract {fmu}: "
                                  f"{write_failure(e.filename or partial, e)}") from None
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
        partial.rename(target)
        _extracted[key] = target
        return target
