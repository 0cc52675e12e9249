"""File permissions of what we write: those the user's umask gives any new file.

A file written to a temporary name and renamed into place (so that a reader never sees half
of it) is made by :func:`tempfile.mkstemp`, which creates it with mode ``0600`` whatever the
umask; :func:`as_umask_allows` gives it the mode ``open()`` would have given it
(``0666 & ~umask``: usually ``0644``), so an exported ``.ssp`` or an animation can be read by
whom the user's other files can.
"""

from __future__ import annotations

import os
import threading

__all__ = ["umask_mode", "as_umask_allows"]

_LOCK = threading.Lock()


def umask_mode() -> int:
    """``0o666`` less the process's umask: the mode of a newly created regular file."""
    with _LOCK:   # the umask can only be read by setting it; set it straight back
        mask = os.umask(0o022)
        os.umask(mask)
    return 0o666 & ~mask


def as_umask_allows(path: str | os.PathLike) -> None:
    """Give ``path`` (a file we created) the mode the umask gives new files."""
    os.chmod(path, umask_mode())
