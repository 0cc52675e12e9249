"""The build cache's entries: a built file stored with its digest, verified before use.

The cache (``$CAM_COSIM_CACHE``, :func:`cam_cosim.fmi.fmu_catalog.cache_dir`) holds the built
pythonfmu FMUs, the native twins and the compiled stepping lane, each in a folder named by
the content key of its sources (``fmus/<key>/``, ``native/<key>/``, ``lane/<key>/``). A file
there is code this process loads, so it is never taken on trust:

* :func:`store` puts a built file into its entry together with ``<file>.sha256``, its
  SHA-256 digest: both are staged in a new folder beside the entry and the folder is
  renamed into place, so that a reader sees a whole entry or none, and two processes
  building the same entry at once leave one of them, whole.
* :func:`cached` gives the entry's file only if its digest matches the one stored. A file
  that does not match (truncated, overwritten, garbage) or has no digest is removed, and a
  line on standard error says so (``cached FMU ... is corrupt; removed and rebuilt``): the
  caller builds it again. A file once verified is not hashed again while it stays the
  same (same size, modification time and inode).
"""

from __future__ import annotations

import errno
import hashlib
import os
import secrets
import shutil
import sys
import threading
from pathlib import Path
from typing import Callable

from ..safe_io import write_failure, write_file

__all__ = ["DIGEST_SUFFIX", "cached", "store", "discard", "file_digest"]

#: The suffix of the file holding an entry's digest.
DIGEST_SUFFIX = ".sha256"

_lock = threading.Lock()
_verified: dict[tuple, str] = {}


def file_digest(path: Path) -> str:
    """The SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _identity(path: Path) -> tuple:
    st = os.stat(path)
    return (str(path), st.st_size, st.st_mtime_ns, st.st_ino)


def _warn(text: str) -> None:
    print(f"warning: {text}", file=sys.stderr)


def cached(folder: Path, pattern: str, what: str,
           warn: Callable[[str], None] = _warn) -> Path | None:
    """The verified file of a cache entry, or None when there is none to use.

    Parameters
    ----------
    folder : Path
        The entry (``<cache>/<kind>/<key>``).
    pattern : str
        The file's name, or a glob (``*.fmu``).
    what : str
        What it is, for the message (``"FMU"``, ``"library"``).
    warn : callable
        Where the line about a corrupt entry goes (default standard error).
    """
    try:
        found = sorted(p for p in folder.glob(pattern) if not p.name.endswith(DIGEST_SUFFIX))
    except OSError:
        return None
    if not found:
        return None
    path = found[0]
    try:
        key = _identity(path)
        with _lock:
            if key in _verified:
                return path
        stored = (path.parent / (path.name + DIGEST_SUFFIX)).read_text("ascii").strip()
        ok = stored == file_digest(path)
    except (OSError, UnicodeDecodeError):
        stored, ok = None, False
    if ok:
        with _lock:
            _verified[key] = stored
        return path
    reason = "has no stored digest" if stored is None else "is corrupt (its digest differs)"
    warn(f"cached {what} {path} {reason}; removed and rebuilt")
    discard(folder)
    return None


def discard(folder: Path) -> None:
    """Remove a cache entry (renamed away first: a reader never sees half of it)."""
    trash = folder.with_name(f".{folder.name}.{secrets.token_hex(6)}.discarded")
    try:
        os.rename(folder, trash)
    except OSError:
        return
    shutil.rmtree(trash, ignore_errors=True)


def store(folder: Path, built: Path, name: str | None = None) -> Path:
    """Put a built file into the cache entry ``folder`` with its digest; return the file.

    If another process stored the entry meanwhile, its file is kept (and returned) and
    this one dropped.

    Raises
    ------
    SimulationError
        If the cache cannot be written (named): no space left, no permission.
    """
    name = name or built.name
    for _ in range(2):
        stage = folder.with_name(f".{folder.name}.{secrets.token_hex(6)}.tmp")
        try:
            folder.parent.mkdir(parents=True, exist_ok=True)
            stage.mkdir()
            with open(built, "rb") as f:
                data = f.read()
            write_file(stage / name, data)
            write_file(stage / (name + DIGEST_SUFFIX), hashlib.sha256(data).hexdigest() + "\n")
        except OSError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            raise write_failure(stage / name, exc) from None
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        try:
            os.rename(stage, folder)
            return folder / name
        except OSError:
            # The entry is there already: another process stored it, or a leftover
            # without a verified file (removed by cached(); then this one goes in).
            shutil.rmtree(stage, ignore_errors=True)
            existing = cached(folder, name, "file")
            if existing is not None:
                return existing
    raise write_failure(folder / name, OSError(errno.EEXIST, "the cache entry is in the way"))
