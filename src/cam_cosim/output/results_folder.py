"""The owner of a results folder: creates, claims, locks, marks it and clears only its own.

``run``, ``sweep`` and ``tune`` write into a folder through one :class:`ResultsFolder`;
``export`` writes one file, through :func:`cam_cosim.safe_io.check_export_output`. The rule
they keep: **a command writes only into what is its own, and never deletes or replaces a
file it did not write.**

The marker
    A results folder holds ``.cam-cosim-folder.json`` (:data:`MARKER`): which command wrote
    it (``kind``: ``run``, ``sweep``, ``tune``) and every file and folder, relative, that it
    wrote (``files``). It is written when the folder is claimed and kept up to date as the
    command writes (every writer of :mod:`cam_cosim.safe_io` tells the owner,
    :func:`cam_cosim.safe_io.watching_writes`), so a killed command leaves it accurate.
    It is read through its schema (:class:`cam_cosim.state_files.FolderMarker`).

What a command does with a folder (:meth:`ResultsFolder.check`), before anything is built
    * none, or an empty folder: created and claimed;
    * a folder of its own kind holding only files of that kind (listed in the marker, or
      recognised by name as that kind writes them, :data:`KIND_FILES`): claimed. ``run``
      removes the earlier run's files first (the folder never mixes two runs); ``sweep``
      and ``tune`` keep theirs (they resume from them, checking their fingerprints);
    * a folder of another kind, or holding any file the command did not write (a user's
      ``mydata.csv``): **refused** with a :class:`~cam_cosim.errors.UsageError` (exit 2)
      naming the kind or up to five such files, nothing touched. (Refusing was chosen over
      writing into a fresh subfolder: a command's output stays where the user said.)
    * the folder is, or would clear or write, one of the command's own inputs (the
      scenario, a slot's FMU, a parameters file, :func:`cam_cosim.safe_io.command_inputs`):
      refused.

``export`` writes one file, not a folder: an exported ``.fmu`` or ``.ssp`` says in itself
that cam-cosim made it (the container's ``generationTool``, the SSD's ``org.cam-cosim``
annotations), which stands for the marker. Its target is refused when it is a folder, an
input, or an existing file that no export of cam-cosim wrote.

Folders of an earlier cam-cosim (no marker)
    are recognised by their files: ``tune.json`` makes a tuning, ``sweep.json`` a sweep,
    ``metrics.json`` or ``scenario.resolved.toml`` a run, provided every other file is one
    that kind writes. A run's CSV counts as the run's only when it starts as a results CSV
    does (``time,`` or ``# incomplete:``), so a user's ``mydata.csv`` beside old results is
    refused, never removed. The marker is written when such a folder is claimed.

A link at a name the command writes is replaced (as every writer does), never followed; the
file it points to is not the folder's and is never touched.
"""

from __future__ import annotations

import datetime as _dt
import fnmatch
import json
import os
import re
import shutil
import stat
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Iterable, Iterator

from ..errors import SimulationError, UsageError
from ..safe_io import (LOCK_NAME, folder_lock, same_file, watching_writes, writable_folder, write_failure, write_file)
from ..state_files import FolderMarker, read_state
from ..version import __version__

__all__ = ["ResultsFolder", "MARKER", "KINDS", "KIND_FILES", "default_out_dir",
           "prepare_out_dir"]

#: The marker file of a results folder.
MARKER = ".cam-cosim-folder.json"
#: The commands that own a results folder.
KINDS = ("run", "sweep", "tune", "margins")
#: Most entries a folder may hold for a command to look through it.
MAX_ENTRIES = 100_000

#: What each kind writes, as ``fnmatch`` patterns of relative paths (``/`` separated). A
#: run's ``*.csv`` is checked by content too (:func:`_results_csv`).
KIND_FILES = {
    "run": ("metrics.json", "scenario.resolved.toml", "report.html", "*.csv", "resolved",
            "resolved/*.toml", "plots", "plots/*.png", "animation_*.gif", "animation_*.mp4",
            "margins", "margins/margins.json", "margins/report.html", "margins/margins_*.png"),
    "margins": ("margins.json", "report.html", "margins_bode_*.png", "margins_nyquist_*.png"),
    "sweep": ("sweep.json", "points.csv", "summary.md", "summary.json",
              "scenario.resolved.toml", "report.html", "plots", "plots/*.png"),
    "tune": ("tune.json", "fingerprint.json", "evaluations.csv", "summary.json", "report.md",
             "report.html", "scenario.resolved.toml", "tuned_*.toml", "convergence.png",
             "plots", "plots/*.png", "*/run_[0-9][0-9]*", "*/run_[0-9][0-9]*/checkpoint.json",
             "*/run_[0-9][0-9]*/result.json"),
}
#: The file whose presence makes a folder without a marker a folder of that kind.
_SIGNATURES = (("tune", ("tune.json",)), ("sweep", ("sweep.json",)),
               ("run", ("metrics.json", "scenario.resolved.toml")), ("margins", ("margins.json",)))


def default_out_dir(name: str, root: Path | None = None, prefix: str = "") -> Path:
    """``results/<name>/<prefix><UTC timestamp>/`` below ``root`` (default: current folder).

    ``name`` must already be checked as a file name (the resolver does).
    """
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S_%fZ")
    return (root or Path.cwd()) / "results" / name / f"{prefix}{stamp}"



def prepare_out_dir(path: str | os.PathLike, key: str = "--out") -> Path:
    """Create an output folder and make sure it can be written to.

    Parameters
    ----------
    path : path-like
    key : str
        The argument that named it, for the message.

    Returns
    -------
    Path
        The folder (it exists and is writable).

    Raises
    ------
    UsageError
        If it cannot be created (a parent is a file, no permission) or written to. Folders
        created by this call are removed again.
    """
    path = Path(path)
    created = []
    probe = path
    while not probe.exists() and probe != probe.parent:
        created.append(probe)
        probe = probe.parent
    try:
        path.mkdir(parents=True, exist_ok=True)
        reason = writable_folder(path)
    except OSError as e:
        reason = e.strerror or str(e)
    if reason is not None:
        for folder in created:  # deepest first
            shutil.rmtree(folder, ignore_errors=True)
        raise UsageError.single(key, f"cannot write the output folder {path}: {reason}")
    return path


def _matches(rel: str, patterns: Iterable[str]) -> bool:
    """``fnmatch`` by path component: ``*`` never spans a ``/``."""
    return any(p.count("/") == rel.count("/") and fnmatch.fnmatchcase(rel, p)
               for p in patterns)


#: A writer's temporary file (``.NAME.<12 hex digits><suffix>``, ``.NAME.tmp``).
_TEMP = re.compile(r"\..+\.(?:[0-9a-f]{12}(?:\.[A-Za-z0-9]{1,16})?|tmp)")


def _is_temp(name: str) -> bool:
    """A temporary file of a writer (:func:`cam_cosim.safe_io.atomic_writer`), left by a
    killed process, or the writable probe: never a result, never removed here."""
    return name != MARKER and bool(_TEMP.fullmatch(name))


def _results_csv(path: Path) -> bool:
    """Whether ``path`` starts as a results CSV of a run does."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return False
        head = os.read(fd, 64)
    finally:
        os.close(fd)
    return head.startswith((b"time,", b"time\n", b"# incomplete: "))


class ResultsFolder:
    """One command's results folder (see the module's description).

    Parameters
    ----------
    path : path-like
    kind : str
        ``"run"``, ``"sweep"`` or ``"tune"``.
    key : str
        The argument that named it, for messages (``--out``, ``--resume``).
    inputs : iterable of path
        The command's own input files (:func:`command_inputs`): never the folder, never
        cleared or written.
    """

    def __init__(self, path: str | os.PathLike, kind: str, *, key: str = "--out",
                 inputs: Iterable[str | os.PathLike] = ()):
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        self.path = Path(path)
        self.kind = kind
        self.key = key
        self.inputs = [Path(p) for p in inputs]
        self._files: set[str] = set()

    # -- looking ----------------------------------------------------------------------------

    def _entries(self) -> list[str]:
        """Every entry below the folder, relative, ``/`` separated (links not followed)."""
        out: list[str] = []
        for top, dirs, files in os.walk(self.path, followlinks=False):
            rel = os.path.relpath(top, self.path)
            for name in dirs + files:
                out.append(name if rel == "." else f"{rel}/{name}".replace(os.sep, "/"))
            if len(out) > MAX_ENTRIES:
                raise UsageError.single(self.key, f"{self.path} holds more than {MAX_ENTRIES} "
                                                  "files; choose another folder")
        return out

    def _marker(self) -> FolderMarker | None:
        path = self.path / MARKER
        return read_state(path, FolderMarker) if os.path.lexists(path) else None

    def found_kind(self) -> str | None:
        """What wrote the folder: its marker's kind, or the kind its files show (a folder
        of an earlier cam-cosim); None for a folder no command of ours wrote."""
        marker = self._marker()
        if marker is not None:
            return marker.kind
        for kind, names in _SIGNATURES:
            if any(os.path.lexists(self.path / n) for n in names):
                return kind
        return None

    def _ours(self, rel: str, kind: str, listed: set[str]) -> bool:
        name = rel.rsplit("/", 1)[-1]
        if rel in (MARKER, LOCK_NAME) or _is_temp(name):
            return True
        if rel in listed:
            return True
        path = self.path / rel
        if kind == "tune" and "/" not in rel and path.is_dir() and not path.is_symlink():
            # An algorithm's folder: what it holds is checked entry by entry.
            return True
        if not _matches(rel, KIND_FILES[kind]):
            return False
        if kind == "run" and rel.endswith(".csv") and "/" not in rel and not path.is_symlink():
            return _results_csv(path)
        return True

    def check(self) -> None:
        """Refuse a folder that is not this command's to write (see the module).

        Raises
        ------
        UsageError
            The folder is an input or would hold one, is a file or a link, is of another
            kind, or holds files the command did not write (up to five named). Nothing is
            touched.
        StateFileError
            Its marker is not of the marker's schema.
        """
        path = self.path
        for item in self.inputs:
            if same_file(path, item):
                raise UsageError.single(self.key, f"{path} is one of the command's inputs "
                                                  "(the scenario, an FMU, a parameters file)")
        if not os.path.lexists(path):
            return
        if path.is_symlink() or not path.is_dir():
            raise UsageError.single(self.key, f"{path} exists and is not a folder; choose a "
                                              "new or empty folder")
        # The lock and writers' temporary files are bookkeeping, not results.
        entries = [e for e in self._entries()
                   if e != LOCK_NAME and not _is_temp(e.rsplit("/", 1)[-1])]
        if not entries:
            return
        kind = self.found_kind()
        if kind is None:
            shown = ", ".join(sorted(entries)[:5]) + (" ..." if len(entries) > 5 else "")
            raise UsageError.single(self.key, f"{path} is not empty and no cam-cosim results "
                                              f"folder (it holds {shown}); {self.kind} writes "
                                              "only into a new, empty or its own folder")
        if kind != self.kind:
            raise UsageError.single(self.key, f"{path} holds the results of a {kind}, not of "
                                              f"a {self.kind}; choose another folder")
        marker = self._marker()
        listed = set(marker.files) if marker is not None else set()
        foreign = [e for e in entries if not self._ours(e, kind, listed)]
        if foreign:
            shown = ", ".join(sorted(foreign)[:5]) + (" ..." if len(foreign) > 5 else "")
            raise UsageError.single(self.key, f"{path} holds files that no {kind} of cam-cosim "
                                              f"wrote ({shown}); they are left as they are: "
                                              "move them or choose another folder")
        own = {e for e in entries if e not in (MARKER, LOCK_NAME)
               and not _is_temp(e.rsplit("/", 1)[-1])}
        for item in self.inputs:
            for rel in own:
                if same_file(path / rel, item):
                    raise UsageError.single(self.key, f"{path / rel} is one of the command's "
                                                      "inputs; a results folder must not hold "
                                                      "them: copy it elsewhere first")
        self._files = own

    # -- holding ----------------------------------------------------------------------------

    def _clear(self) -> None:
        """Remove the files of an earlier command of this kind (all of them are its own:
        :meth:`check` refused anything else); folders only when emptied."""
        for rel in sorted(self._files, key=lambda r: -r.count("/")):
            path = self.path / rel
            try:
                if path.is_dir() and not path.is_symlink():
                    if not any(path.iterdir()):
                        path.rmdir()
                else:
                    path.unlink()
            except FileNotFoundError:
                pass
            except OSError as exc:
                raise write_failure(path, exc) from None
        self._files = set()

    def _write_marker(self) -> None:
        write_file(self.path / MARKER, json.dumps(
            {"kind": self.kind, "files": sorted(self._files), "cam_cosim_version": __version__},
            indent=1))

    def _written(self, written: Path) -> None:
        try:
            rel = Path(os.path.abspath(written)).relative_to(os.path.abspath(self.path))
        except ValueError:
            return
        rel_text = rel.as_posix()
        if rel_text in (MARKER, LOCK_NAME, ".") or rel_text in self._files:
            return
        self._files.add(rel_text)
        parent = rel.parent
        while parent != Path("."):
            self._files.add(parent.as_posix())
            parent = parent.parent
        try:
            self._write_marker()
        except SimulationError:
            pass   # a full disk: the file itself was written; the last marker is retried

    @contextmanager
    def held(self, clear: bool = False) -> Iterator[Path]:
        """Create, check, lock and mark the folder for the block; record what it writes.

        Parameters
        ----------
        clear : bool
            Remove the earlier files of this kind first (a run: the folder never mixes
            two runs).

        Yields
        ------
        Path
            The folder.

        Raises
        ------
        UsageError
            From :meth:`check`, or if the folder cannot be created or written, or another
            live process holds it (nothing is left of folders created here).
        """
        self.check()
        prepare_out_dir(self.path, self.key)
        with ExitStack() as stack:
            stack.enter_context(folder_lock(self.path, self.key))
            self.check()   # under the lock: what another process left meanwhile
            if clear:
                self._clear()
            self._write_marker()
            stack.enter_context(watching_writes(self._written))
            try:
                yield self.path
            finally:
                try:
                    self._write_marker()
                except SimulationError:
                    pass   # a full disk: the marker written last stays (an earlier list)
