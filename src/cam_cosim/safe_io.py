"""Reading input files and archives within bounds, and writing result files whole.

Every file the product reads (a scenario, a parameters file, an FMU, an SSP package, a
result CSV for ``animate``) goes through :func:`input_file`: the path is resolved once
(a symbolic-link loop is a clear problem), it must be a regular file (not a FIFO, a device
such as ``/dev/zero``, or a folder) and its size must be under the cap of its kind
(:data:`CAPS`), all before a byte is read. :func:`read_capped` then reads at most the cap
even if the file grows meanwhile.

Archives (FMUs, SSP packages) are checked from their central directory before anything is
extracted (:func:`archive_problems`): the member count, each member's declared size, the
total, and the compression ratio of the large members, against :data:`ARCHIVE_CAPS`
(our largest FMU is under 1 MB, 33 members, ratio 7). Names that occur twice are refused.
:func:`extract_member` counts bytes while it copies, so a member whose header lies about
its size is stopped at the declared size.

Every file the product writes -- results, reports, figures, checkpoints, cached FMUs and
libraries -- goes through the one writer here: a temporary file of a unique name beside
the target, created ``O_CREAT | O_EXCL | O_NOFOLLOW`` (so never an existing file, and never
through a link planted in the folder), renamed onto the target when complete
(:func:`atomic_writer`, :func:`atomic_path` for writers that want a file name,
:func:`write_file`). A reader sees the complete file or none, and a link planted at the
target is replaced, not followed. Logs that grow as work goes (:func:`open_log`) and the
folder lock are opened ``O_NOFOLLOW`` too, and folders the product writes into are created
by :func:`make_folder`, which refuses a link. A write that fails for lack of space, a
read-only filesystem or a permission (:func:`write_failure`) becomes one clean
:class:`~cam_cosim.errors.SimulationError` naming the file.

Files read back from a results folder (``report``, ``animate``) go through
:func:`folder_file`: a regular file that resolves inside the folder, under its cap.

Sizes are in bytes.
"""

from __future__ import annotations

import errno
import os
import secrets
import stat
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Iterable, Iterator

from .errors import SimulationError, UsageError

__all__ = ["CAPS", "ARCHIVE_CAPS", "ArchiveCaps", "input_file", "read_capped", "folder_file",
           "archive_problems", "extract_member", "atomic_writer", "atomic_path", "write_file",
           "open_log", "make_folder", "writable_folder", "export_target",
           "export_target_problem", "write_failure", "format_size", "folder_lock",
           "LOCK_NAME", "watching_writes", "check_export_output", "command_inputs",
           "same_file"]

MiB = 1 << 20
GiB = 1 << 30

#: Size cap per kind of input file (bytes).
CAPS = {
    "scenario": 16 * MiB,
    "parameters file": 16 * MiB,
    "FMU": 512 * MiB,
    "SSP package": 2 * GiB,
    "SSD": 64 * MiB,
    "results CSV": 2 * GiB,
    "resolved scenario": 16 * MiB,
    "results file": 64 * MiB,
    "state": 64 * MiB,
    "figure": 64 * MiB,
}


@dataclass(frozen=True)
class ArchiveCaps:
    """What an archive's central directory may declare.

    Attributes
    ----------
    members : int
        Members at most.
    member : int
        Uncompressed bytes of one member at most.
    total : int
        Uncompressed bytes of all members at most.
    ratio : float
        Uncompressed over compressed size at most, for members over ``ratio_from`` bytes.
    ratio_from : int
    """

    members: int = 10_000
    member: int = 512 * MiB
    total: int = 1 * GiB
    ratio: float = 200.0
    ratio_from: int = 1 * MiB


#: Caps of an FMU archive and of an SSP package (which holds FMUs).
ARCHIVE_CAPS = {"FMU": ArchiveCaps(), "SSP package": ArchiveCaps(total=2 * GiB)}


def format_size(n: int) -> str:
    """``16 MiB``, ``2 GiB``, ``512 bytes``."""
    for unit, size in (("GiB", GiB), ("MiB", MiB), ("KiB", 1024)):
        if n >= size:
            value = n / size
            return f"{value:.0f} {unit}" if value == int(value) else f"{value:.1f} {unit}"
    return f"{n} bytes"


def input_file(path: str | os.PathLike, kind: str) -> tuple[Path | None, str | None]:
    """Resolve and check an input file before reading it.

    Parameters
    ----------
    path : path-like
    kind : str
        A key of :data:`CAPS` (``"scenario"``, ``"FMU"`` ...).

    Returns
    -------
    path : Path or None
        The resolved path (a regular file under the cap), or None.
    problem : str or None
        Why it cannot be read: not found, a symbolic-link loop, not a regular file, over
        the cap (named in the message).
    """
    cap = CAPS[kind]
    try:
        resolved = Path(path).resolve(strict=True)
        st = resolved.stat()
    except RuntimeError:   # Python 3.11 reports a loop so
        return None, f"{path} is a symbolic-link loop"
    except FileNotFoundError:
        return None, f"cannot read {path}: {kind} not found"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return None, f"{path} is a symbolic-link loop"
        return None, f"cannot read {path}: {exc.strerror or exc}"
    if not stat.S_ISREG(st.st_mode):
        what = ("a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        return None, f"{path} is {what}; expected a regular {kind} file"
    if st.st_size > cap:
        return None, (f"{path} is {format_size(st.st_size)}, over the {format_size(cap)} "
                      f"a {kind} may have")
    return resolved, None


def read_capped(path: Path, kind: str) -> bytes:
    """Read a file checked by :func:`input_file`, at most its cap (a file that grew past it
    raises ``OSError(EFBIG)``)."""
    cap = CAPS[kind]
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)   # never wait on a FIFO swapped in
    fd = os.open(path, flags)
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file")
        data = f.read(cap + 1)
    if len(data) > cap:
        raise OSError(errno.EFBIG, f"larger than the {format_size(cap)} cap")
    return data


def folder_file(folder: str | os.PathLike, rel: str | os.PathLike,
                kind: str) -> tuple[Path | None, str | None]:
    """A file of a results folder, checked before it is read (``report``, ``animate``).

    Parameters
    ----------
    folder : path-like
        The results folder.
    rel : path-like
        The file, relative to the folder (or a path inside it).
    kind : str
        A key of :data:`CAPS`.

    Returns
    -------
    path : Path or None
        The resolved path: a regular file under the cap that resolves inside the folder (a
        link to a file of the folder is fine; a link out of it is not).
    problem : str or None
        Why it is not read (missing, outside the folder, not a regular file, too large).
    """
    path = Path(folder) / rel
    try:
        root = Path(folder).resolve(strict=True)
        resolved = path.resolve(strict=True)
    except (OSError, RuntimeError):
        return input_file(path, kind)   # names the cause: missing, a loop, ...
    if resolved != root and root not in resolved.parents:
        return None, f"{path} leads out of the folder {folder} (to {resolved}); not read"
    return input_file(resolved, kind)


def archive_problems(infos: list[zipfile.ZipInfo], kind: str) -> list[tuple[str, str]]:
    """Check an archive's central directory: ``[(member, problem), ...]``, empty when fine.

    Checked: the member count, each declared size, the total, the compression ratio of large
    members, and names that occur twice.
    """
    caps = ARCHIVE_CAPS[kind]
    out: list[tuple[str, str]] = []
    if len(infos) > caps.members:
        return [("<archive>", f"{len(infos)} members, over the {caps.members} a {kind} may "
                              "have")]
    seen: set[str] = set()
    total = 0
    for info in infos:
        name = info.filename
        if name in seen:
            out.append((name, "the archive holds two members of this name"))
        seen.add(name)
        total += info.file_size
        if info.file_size > caps.member:
            out.append((name, f"declares {format_size(info.file_size)}, over the "
                              f"{format_size(caps.member)} a member may have"))
        elif (info.file_size > caps.ratio_from
              and info.file_size > caps.ratio * max(info.compress_size, 1)):
            out.append((name, f"compressed {info.file_size / max(info.compress_size, 1):.0f}"
                              f" to 1, over the {caps.ratio:.0f} to 1 allowed (a zip bomb?)"))
    if total > caps.total:
        out.append(("<archive>", f"its members declare {format_size(total)} in all, over "
                                 f"the {format_size(caps.total)} a {kind} may hold"))
    return out


def extract_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, dest: Path) -> None:
    """Extract one (checked) member to ``dest``, copying at most its declared size.

    Raises
    ------
    zipfile.BadZipFile
        If the member holds more bytes than its header declares.
    """
    if info.is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        return
    dest.parent.mkdir(parents=True, exist_ok=True)
    left = info.file_size
    with zf.open(info) as src, os.fdopen(os.open(dest, _CREATE, 0o666), "wb") as out:
        while True:
            block = src.read(min(1 << 20, left + 1))
            if not block:
                break
            left -= len(block)
            if left < 0:
                raise zipfile.BadZipFile(f"{info.filename} holds more than the "
                                         f"{info.file_size} bytes it declares")
            out.write(block)
    mode = (info.external_attr >> 16) & 0o777
    if mode:
        os.chmod(dest, mode | 0o600)


_WRITE_ERRORS = {errno.ENOSPC: "no space left on the device",
                 errno.EROFS: "the filesystem is read-only",
                 errno.EACCES: "permission denied", errno.EPERM: "operation not permitted",
                 errno.EDQUOT: "disk quota exceeded", errno.EFBIG: "file too large",
                 errno.ENOENT: "the folder is gone", errno.EIO: "input/output error",
                 errno.ELOOP: "it is a symbolic link, and nothing is written through one",
                 errno.EISDIR: "it is a folder", errno.ENOTDIR: "a part of its path is "
                                                            "not a folder"}

# A new file, never an existing one nor through a link: what every write here creates.
_CREATE = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
           | getattr(os, "O_CLOEXEC", 0))
# Longest part of a target's name kept in its temporary name (names are <= 255 bytes).
_TMP_NAME = 200


def write_failure(path: str | os.PathLike, exc: OSError) -> SimulationError:
    """The clean error for a failed write of ``path``."""
    reason = _WRITE_ERRORS.get(exc.errno, exc.strerror or str(exc))
    error = SimulationError(f"cannot write {path}: {reason}")
    error.path = str(path)
    return error


def _create_temp(path: Path, suffix: str = ".tmp") -> tuple[int, Path]:
    """A new temporary file of a unique name beside ``path``: ``(fd, its path)``.

    Created ``O_CREAT | O_EXCL | O_NOFOLLOW`` with mode ``0o666`` less the umask (what
    ``open()`` gives a new file): a name planted in the folder -- a file or a link -- is
    never opened. The name ends in ``suffix``.
    """
    for _ in range(100):
        tmp = path.parent / f".{path.name[:_TMP_NAME]}.{secrets.token_hex(6)}{suffix[:16]}"
        try:
            return os.open(tmp, _CREATE, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(path.parent))


@contextmanager
def _replacing(path: Path, suffix: str = ".tmp") -> Iterator[tuple[int, Path]]:
    """A new temporary file beside ``path`` (:func:`_create_temp`) for the block, as ``(fd,
    its path)`` (the block closes the fd); renamed onto ``path`` when the block ends,
    removed if it raises.

    Raises
    ------
    SimulationError
        From :func:`write_failure`, if the file cannot be written (nothing is left behind).
    """
    try:
        fd, tmp = _create_temp(path, suffix)
    except OSError as exc:
        raise write_failure(path, exc) from None
    try:
        yield fd, tmp
        os.replace(tmp, path)
        _written(path)
    except OSError as exc:
        _remove(tmp)
        raise write_failure(path, exc) from None
    except BaseException:
        _remove(tmp)
        raise


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A fresh temporary file beside ``path`` for a writer that wants a file name (the
    animation writers); renamed onto ``path`` when the block ends, removed if it raises.
    Its name ends as ``path``'s does (writers choose a format by it).

    Raises
    ------
    SimulationError
        From :func:`write_failure`, if the file cannot be written (nothing is left behind).
    """
    path = Path(path)
    with _replacing(path, path.suffix or ".tmp") as (fd, tmp):
        os.close(fd)
        yield tmp


@contextmanager
def atomic_writer(path: str | os.PathLike, mode: str = "w", **kw) -> Iterator[IO]:
    """Write ``path`` through a temporary file beside it, synced and renamed into place when
    complete: the one writer of every result file (:func:`_replacing`).

    Raises
    ------
    SimulationError
        From :func:`write_failure`, if the file cannot be written (nothing is left behind).
    """
    with _replacing(Path(path)) as (fd, tmp):
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def writable_folder(folder: str | os.PathLike) -> str | None:
    """Why nothing can be written into ``folder`` (read-only, no permission, gone, not a
    folder one can create files in such as ``/proc``), or None: a new file is created
    there and removed again."""
    try:
        fd, tmp = _create_temp(Path(folder) / ".cam-cosim-write-test")
    except OSError as exc:
        return _WRITE_ERRORS.get(exc.errno, exc.strerror or str(exc))
    os.close(fd)
    _remove(tmp)
    return None


def write_file(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` with :func:`atomic_writer`; return it."""
    if isinstance(data, str):
        with atomic_writer(path, "w", encoding="utf-8", newline="") as f:
            f.write(data)
    else:
        with atomic_writer(path, "wb") as f:
            f.write(data)
    return Path(path)


def open_log(path: str | os.PathLike, **kw) -> IO:
    """Open a log that grows as work goes (``points.csv``, ``evaluations.csv``) for
    appending, created if missing, never through a link (``O_NOFOLLOW``).

    Raises
    ------
    SimulationError
        From :func:`write_failure`.
    """
    flags = (os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
             | getattr(os, "O_CLOEXEC", 0))
    try:
        fd = os.open(path, flags, 0o666)
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise OSError(errno.EINVAL, "not a regular file")
    except OSError as exc:
        raise write_failure(path, exc) from None
    _written(Path(path))
    return os.fdopen(fd, "a", **kw)


def make_folder(path: str | os.PathLike) -> Path:
    """Create a folder the product writes into (``plots/``, ``resolved/``), or take it as
    it is if it is a folder already -- never a link to one.

    Raises
    ------
    SimulationError
        From :func:`write_failure`, if it cannot be created or is a link or a file.
    """
    path = Path(path)
    try:
        path.mkdir(exist_ok=True)
        if not stat.S_ISDIR(os.lstat(path).st_mode):
            raise OSError(errno.ELOOP if path.is_symlink() else errno.ENOTDIR,
                          "not a folder")
    except OSError as exc:
        raise write_failure(path, exc) from None
    _written(path)
    return path


#: Who is told of every file and folder the writers here create or replace
#: (:func:`watching_writes`): the owner of a results folder, which records what it wrote.
_watchers: list = []


@contextmanager
def watching_writes(callback) -> Iterator[None]:
    """Call ``callback(path)`` for every file or folder the writers of this module create or
    replace while the block runs (:class:`cam_cosim.output.results_folder.ResultsFolder`
    records so what its command wrote)."""
    _watchers.append(callback)
    try:
        yield
    finally:
        _watchers.remove(callback)


def _written(path: Path) -> None:
    for callback in tuple(_watchers):
        callback(path)


def export_target_problem(out: str | os.PathLike, suffix: str) -> str | None:
    """What is wrong with ``out`` as the file of an export ending in ``suffix`` (the
    suffix, no such folder, a folder where no file can be created), or None."""
    out = Path(out)
    if out.suffix.lower() != suffix:
        return f"{out}: expected a file ending in {suffix}"
    if os.path.lexists(out) and not out.is_file():
        return f"{out} exists and is not a file (a folder?); name a new {suffix} file"
    if out.is_file() and not out.is_symlink() and not _export_of_ours(out):
        return (f"{out} exists and is not an export of cam-cosim; it is left as it is: "
                "name a new file or remove it first")
    if not out.parent.is_dir():
        return f"{out.parent} is not an existing folder"
    reason = writable_folder(out.parent)   # read-only, no permission, /proc
    if reason is not None:
        return f"cannot write {out}: {reason}"
    return None


def command_inputs(system) -> list[Path]:
    """The files a command reads for a system: the scenario and those it extends, each
    instance's (and each variant's slot's) FMU, the parameters files.

    Parameters
    ----------
    system : cam_cosim.scenario.system.System
        (Read by its attributes only: this module sits below the scenario layer.)
    """
    found: list[Path] = []
    if system is None:
        return found
    found += [p for p in (system.source, *system.extends) if p is not None]
    instances = list(system.instances.values())
    for variant in system.variants.values():
        instances += list(variant.instances.values())
    for instance in instances:
        if instance.fmu_path is not None:
            found.append(Path(instance.fmu_path))
        for origin in instance.origins.values():
            if origin.file and origin.file not in ("command line", "<scenario>"):
                found.append(Path(origin.file))
    return found


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (or, when either cannot be looked at, one path)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def _export_of_ours(path: Path) -> bool:
    """Whether an existing ``.fmu`` / ``.ssp`` is one ``export`` wrote: a container FMU's
    ``generationTool`` is ``cam-cosim <version> with FMUContainer-<version>``, an exported
    SSD holds ``org.cam-cosim`` annotations."""
    member, mark = ("SystemStructure.ssd", b'"org.cam-cosim') if path.suffix.lower() == ".ssp" \
        else ("modelDescription.xml", b' with FMUContainer-')
    try:
        with zipfile.ZipFile(path) as zf:
            info = zf.getinfo(member)
            if info.file_size > 64 << 20:
                return False
            return mark in zf.read(member)
    except (KeyError, zipfile.BadZipFile, OSError, ValueError):
        return False


def check_export_output(out: str | os.PathLike, inputs: Iterable[str | os.PathLike],
                        key: str = "--out") -> None:
    """Refuse an export target that is not export's to write, before anything is built.

    Refused: one of the command's inputs (the scenario, a slot's FMU, a parameters file),
    anything but a file (a folder), and an existing file that no ``export`` of cam-cosim
    wrote (replacing it would lose it).

    Raises
    ------
    UsageError
    """
    out = Path(out)
    for item in inputs:
        if same_file(out, Path(item)):
            raise UsageError.single(key, f"{out} is one of the command's inputs (the scenario,"
                                         " an FMU of a slot, a parameters file); name a new "
                                         "file")
    if not os.path.lexists(out):
        return
    if out.is_symlink():
        return   # replaced, never written through (safe_io.export_target)
    if not out.is_file():
        raise UsageError.single(key, f"{out} exists and is not a file; name a new "
                                     f"{out.suffix or 'export'} file")
    if not _export_of_ours(out):
        raise UsageError.single(key, f"{out} exists and is not an export of cam-cosim; it is "
                                     "left as it is: name a new file or remove it first")


@contextmanager
def export_target(out: str | os.PathLike, suffix: str, key: str = "--out",
                  inputs: Iterable[str | os.PathLike] = ()) -> Iterator[Path]:
    """A new temporary file beside ``out`` to write an export into (:func:`atomic_path`),
    renamed to ``out`` when the block ends without error.

    ``out`` must end in ``suffix``, its folder must exist, and it must not be one of the
    ``inputs`` nor an existing file that no export wrote (:func:`check_export_output`).
    Nothing is left behind when the block fails.

    Raises
    ------
    UsageError
        Before anything is written: the wrong suffix, no such folder, or a folder where no
        file can be created (the command line exits with 2).
    SimulationError
        From :func:`write_failure`, when the write itself fails (a full disk).
    """
    out = Path(out)
    problem = export_target_problem(out, suffix)
    if problem is not None:
        raise UsageError.single(key, problem)
    check_export_output(out, inputs, key)
    with atomic_path(out) as tmp:
        yield tmp


def _remove(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no folder locks
    fcntl = None

#: The lock file a run holds in its results folder.
LOCK_NAME = ".cam-cosim.lock"


@contextmanager
def folder_lock(folder: str | os.PathLike, key: str = "--out") -> Iterator[Path]:
    """Hold a results folder for one run: a second run into it is refused meanwhile.

    The lock (``fcntl.flock`` on ``.cam-cosim.lock``, opened ``O_NOFOLLOW``: a link planted
    there is refused, never truncated through) dies with its process, so a killed run
    leaves no stale lock. A run that ends removes the file: the folder then holds its
    results and nothing else. (A process that opened the file just before it was removed
    finds, once it holds the lock, that the name no longer leads to it, and starts again.)

    Raises
    ------
    UsageError
        If another live process holds the folder, or the lock cannot be created.
    """
    folder = Path(folder)
    path = folder / LOCK_NAME
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        try:
            fd = os.open(path, flags, 0o644)
        except OSError as exc:
            raise UsageError.single(key, str(write_failure(path, exc))) from None
        if fcntl is None:
            break
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            raise UsageError.single(key, f"{folder} is in use by another run"
                                         f"{f' (process {holder})' if holder else ''}; "
                                         "wait for it or choose another folder") from None
        if _same_file(fd, path):
            break
        os.close(fd)   # removed by the run that held it meanwhile: take the new one
    else:  # pragma: no cover - a hundred runs racing for one folder
        raise UsageError.single(key, f"{folder} is in use by other runs")
    try:
        if fcntl is not None:
            try:   # who holds it, for the message of a second run; only a help
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            except OSError:
                pass
        yield folder
    finally:
        if fcntl is not None and _same_file(fd, path):
            _remove(path)   # while held: no other run holds this file
        os.close(fd)   # releases the lock


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        a, b = os.fstat(fd), os.lstat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)
