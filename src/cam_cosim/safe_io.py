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

Results are written to a temporary name beside the target and renamed into place
(:func:`atomic_writer`): a reader sees the complete file or none. A write that fails for
lack of space, a read-only filesystem or a permission (:func:`write_failure`) becomes one
clean :class:`~cam_cosim.errors.SimulationError` naming the file.

Sizes are in bytes.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Iterator

from .errors import SimulationError, UsageError

__all__ = ["CAPS", "ARCHIVE_CAPS", "ArchiveCaps", "input_file", "read_capped",
           "archive_problems", "extract_member", "atomic_writer", "export_target",
           "export_target_problem",
           "write_failure",
           "format_size", "folder_lock", "LOCK_NAME"]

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
            raise OSError(errno.EINVAL, f"not a regular file")
        data = f.read(cap + 1)
    if len(data) > cap:
        raise OSError(errno.EFBIG, f"larger than the {format_size(cap)} cap")
    return data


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
    with zf.open(info) as src, open(dest, "wb") as out:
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
                 errno.ENOENT: "the folder is gone", errno.EIO: "input/output error"}


def write_failure(path: str | os.PathLike, exc: OSError) -> SimulationError:
    """The clean error for a failed write of ``path``."""
    reason = _WRITE_ERRORS.get(exc.errno, exc.strerror or str(exc))
    error = SimulationError(f"cannot write {path}: {reason}")
    error.path = str(path)
    return error


@contextmanager
def atomic_writer(path: str | os.PathLike, mode: str = "w", **kw) -> Iterator[IO]:
    """Write ``path`` through a temporary file beside it, renamed into place when complete.

    Raises
    ------
    SimulationError
        From :func:`write_failure`, if the file cannot be written (nothing is left behind).
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise write_failure(path, exc) from None
    try:
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        raise write_failure(path, exc) from None
    except BaseException:
        _remove(tmp)
        raise


def export_target_problem(out: str | os.PathLike, suffix: str) -> str | None:
    """What is wrong with ``out`` as the file of an export ending in ``suffix``, or None."""
    out = Path(out)
    if out.suffix.lower() != suffix:
        return f"{out}: expected a file ending in {suffix}"
    if not out.parent.is_dir():
        return f"{out.parent} is not an existing folder"
    return None


@contextmanager
def export_target(out: str | os.PathLike, suffix: str, key: str = "--out") -> Iterator[Path]:
    """A temporary file beside ``out`` to write an export into, renamed to ``out`` when the
    block ends without error (with the mode the umask gives new files).

    ``out`` must end in ``suffix`` and its folder must exist. Nothing is left behind when
    the block fails.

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
    try:
        fd, tmp = tempfile.mkstemp(suffix=suffix, prefix=".export-", dir=out.parent)
    except OSError as exc:   # read-only, no permission, not a folder one can write (/proc)
        raise UsageError.single(key, str(write_failure(out, exc))) from None
    os.close(fd)
    try:
        try:
            yield Path(tmp)
            os.chmod(tmp, new_file_mode())   # mkstemp made it 0600
            os.replace(tmp, out)
        except OSError as exc:   # the disk full while writing
            raise write_failure(out, exc) from None
    finally:
        _remove(tmp)


def _remove(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The mode ``open()`` gives a new file under the process's umask (``0o666 & ~umask``,
    usually ``0o644``): what a file made by :func:`tempfile.mkstemp` (``0o600``) is given
    before it is renamed into place."""
    return 0o666 & ~_umask()


try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no folder locks
    fcntl = None

#: The lock file a run holds in its results folder.
LOCK_NAME = ".cam-cosim.lock"


@contextmanager
def folder_lock(folder: str | os.PathLike, key: str = "--out") -> Iterator[Path]:
    """Hold a results folder for one run: a second run into it is refused meanwhile.

    The lock (``fcntl.flock`` on ``.cam-cosim.lock``) dies with its process, so a killed
    run leaves no stale lock; a run that ends removes the file (while it still holds the
    lock: a run that opened the file meanwhile finds it gone and takes a new one).

    Raises
    ------
    UsageError
        If another live process holds the folder.
    """
    from .errors import UsageError

    folder = Path(folder)
    path = folder / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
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
        os.close(fd)   # the run before removed it as we took it: take the new one
    try:
        if fcntl is not None:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield folder
    finally:
        try:
            if fcntl is not None and _same_file(fd, path):
                os.unlink(path)   # still held: no other run can hold this file now
        except OSError:
            pass   # a folder made read-only meanwhile keeps its lock file; harmless
        os.close(fd)   # releases the lock


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)
