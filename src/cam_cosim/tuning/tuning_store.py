"""What a tuning keeps on disk, so that an interrupted tuning loses nothing.

A tuning's output folder holds:

* ``tune.json`` -- the settings it was started with (scenario, algorithms, population,
  iterations, runs, seed). Resuming with a population, iterations or seed that contradict
  them is refused, naming each one (:func:`check_resume_settings`); runs and algorithms may
  be added.
* ``fingerprint.json`` -- what the evaluations depend on (the system, its FMUs' contents,
  the objective's settings); a folder holding a tuning of something else is refused
  rather than mixed with it (:func:`claim_out_dir`).
* ``evaluations.csv`` -- every evaluation, appended and flushed as soon as it is done
  (:class:`EvaluationLog`); also the cache that makes a resumed run take the evaluations of
  the interrupted iteration from the log rather than compute them again.
* ``<alg>/run_<k>/checkpoint.json`` and ``result.json`` -- the optimizer state after every
  iteration, and each finished run (written whole, :func:`cam_cosim.safe_io.write_file`).

Values are written with ``repr`` so they read back bit-identically.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Mapping, Sequence

from ..errors import Problem, ScenarioError, StateFileError, UsageError
from ..safe_io import input_file, open_log, read_capped, write_failure, write_file
from ..state_files import (Checkpoint, Fingerprint, RunResult, TuneSettings, check_row,
                           read_state)
from ..scenario.resolve import ResolvedSystem
from ..scenario.system import TuneSpec
from .objective import Condition, Evaluation
from .optimize import STATE_FORMAT

__all__ = ["EvaluationLog", "read_evaluations", "check_tuning_folder", "fingerprint",
           "system_digest", "claim_out_dir",
           "SETTINGS_FILE", "check_resume_settings", "read_settings", "write_settings"]

#: The settings file of a tuning folder.
SETTINGS_FILE = "tune.json"


def _read_log(path: Path) -> bytes:
    """The log's bytes: a regular file, not a link (a FIFO or ``/dev/zero`` planted there
    is refused, never read), at most its cap.

    Raises
    ------
    StateFileError
        Naming the file.
    """
    if path.is_symlink():
        raise StateFileError([Problem(str(path), "<file>", "is a link; expected the "
                                                           "tuning's own log file")])
    checked, problem = input_file(path, "state")
    if problem is not None:
        raise StateFileError([Problem(str(path), "<file>", problem)])
    try:
        return read_capped(checked, "state")
    except OSError as exc:
        raise write_failure(path, exc) from None


_FIXED_COLUMNS = ("algorithm", "run", "iteration")
_RESULT_COLUMNS = ("objective", "status", "wall_time_s", "simulated_s")


def read_evaluations(path: Path, raw: bytes, header: Sequence[str] | None = None) -> list:
    """The rows of an ``evaluations.csv`` (its whole lines ``raw``), each checked against
    :class:`cam_cosim.state_files.EvaluationRow`.

    Parameters
    ----------
    path : Path
        For messages.
    raw : bytes
    header : sequence of str, optional
        The columns expected; default any of the log's form (the parameters between the
        fixed columns).

    Raises
    ------
    ScenarioError
        If the header is not the one expected.
    StateFileError
        For a row that is not of the schema, or text that is not CSV (naming the line).
    """
    rows = []
    with io.StringIO(raw.decode("utf-8", "replace"), newline="") as fh:
        reader = csv.reader(fh)
        try:
            found = next(reader, None)
            ok = (found == list(header)) if header is not None else (
                found is not None and len(found) >= 7
                and tuple(found[:3]) == _FIXED_COLUMNS
                and tuple(found[-4:]) == _RESULT_COLUMNS)
            if not ok:
                expected = list(header) if header is not None else \
                    [*_FIXED_COLUMNS, "<parameters>", *_RESULT_COLUMNS]
                raise ScenarioError([Problem(str(path), "header",
                                             f"expected columns {expected}, found {found}")])
            n = len(found) - 7
            for line, row in enumerate(reader, start=2):
                rows.append(check_row(path, line, row, n))
        except csv.Error as exc:
            raise StateFileError([Problem(str(path), f"line {reader.line_num}",
                                          f"not CSV ({exc})")]) from None
    return rows


def check_tuning_folder(out_dir: Path) -> None:
    """Read every state file of a tuning folder through its schema before anything of the
    folder is written: ``tune.json``, ``fingerprint.json``, ``evaluations.csv``, each
    run's ``result.json`` and ``checkpoint.json``.

    Raises
    ------
    StateFileError
        Naming the first file that is not what a tuning writes, its field and what was
        expected; nothing is changed.
    """
    out_dir = Path(out_dir)
    for name, schema in (("tune.json", TuneSettings), ("fingerprint.json", Fingerprint)):
        if os.path.lexists(out_dir / name):
            read_state(out_dir / name, schema)
    log = out_dir / "evaluations.csv"
    if os.path.lexists(log):
        raw = _read_log(log)
        read_evaluations(log, raw[:raw.rfind(b"\n") + 1])
    for run_dir in sorted(out_dir.glob("*/run_*")):
        for name, schema in (("result.json", RunResult), ("checkpoint.json", Checkpoint)):
            if os.path.lexists(run_dir / name):
                doc = read_state(run_dir / name, schema)
                if name == "checkpoint.json" and doc.optimizer.format != STATE_FORMAT:
                    raise StateFileError([Problem(
                        str(run_dir / name), "optimizer.format",
                        f"expected {STATE_FORMAT!r} (this cam-cosim's optimizer state), got "
                        f"{doc.optimizer.format!r}")])


class EvaluationLog:
    """Append-only CSV of every evaluation; also the cache that makes resume lose nothing.

    Columns: algorithm, run, iteration, then one column per parameter, objective, status,
    wall_time_s, simulated_s. A last line cut short (the process killed while writing it) is
    dropped on opening.

    A ``stopped`` evaluation (run ended at its cutoff, value a lower bound) answers for a
    later request of the same point only when its bound is at least the new cutoff: the
    point then loses against that cutoff too. Otherwise the point is evaluated again and
    the new row supersedes it.

    Parameters
    ----------
    path : Path
    names : sequence of str
        The tuned parameter names (columns).

    Raises
    ------
    ScenarioError
        If an existing log has other columns.
    """

    def __init__(self, path: Path, names: Sequence[str]):
        self.path = Path(path)
        self.names = tuple(names)
        self.cache: dict[tuple, Evaluation] = {}
        header = ["algorithm", "run", "iteration", *self.names, "objective", "status",
                  "wall_time_s", "simulated_s"]
        if os.path.lexists(self.path) and (self.path.is_symlink() or not self.path.is_file()
                                           or self.path.stat().st_size > 0):
            raw = _read_log(self.path)
            if not raw.endswith(b"\n"):
                # The last line was cut short: keep the whole lines only (rewritten whole,
                # never through a link).
                raw = raw[:raw.rfind(b"\n") + 1]
                write_file(self.path, raw)
            for r in read_evaluations(self.path, raw, header):
                self._remember((r.algorithm, r.run, tuple(r.x)),
                               Evaluation(r.objective, r.status, r.wall_time_s,
                                          r.simulated_s))
        else:
            head = io.StringIO(newline="")
            csv.writer(head).writerow(header)
            write_file(self.path, head.getvalue())
        self._fh = open_log(self.path, newline="")
        self._writer = csv.writer(self._fh)

    def _remember(self, key: tuple, ev: Evaluation) -> bool:
        """Keep ``ev`` unless a better-informed evaluation of the point is kept already."""
        old = self.cache.get(key)
        if old is not None and (not old.stopped or (ev.stopped and ev.value <= old.value)):
            return False
        self.cache[key] = ev
        return True

    def get(self, algorithm: str, run: int, x, cutoff: float = math.inf) -> Evaluation | None:
        """The logged evaluation of ``x`` in that run, if it answers for ``cutoff``."""
        ev = self.cache.get((algorithm, run, tuple(float(v) for v in x)))
        if ev is None or (ev.stopped and not ev.value >= cutoff):
            return None
        return ev

    def append(self, algorithm: str, run: int, iteration: int, x, ev: Evaluation) -> None:
        """Log one evaluation (unless the point is logged already) and flush it."""
        key = (algorithm, run, tuple(float(v) for v in x))
        if not self._remember(key, ev):
            return
        self._writer.writerow([algorithm, run, iteration, *(repr(float(v)) for v in x),
                               repr(float(ev.value)), ev.status, f"{ev.wall_time:.6f}",
                               repr(float(ev.simulated))])
        # Flushed per row: a killed process loses nothing it finished.
        self._fh.flush()

    def sync(self) -> None:
        """Make the log durable (after a batch)."""
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def system_digest(resolved: ResolvedSystem) -> str:
    """SHA-256 of what a resolved system's runs depend on: its FMUs' contents and its
    description, file locations, variants, ``[tune]`` and ``[sweep]`` left out."""
    digest = hashlib.sha256()
    contents: dict[Path, str] = {}
    for name, path in resolved.fmu_paths.items():
        if path is not None and path not in contents:
            contents[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        digest.update(f"{name}:{contents.get(path, '-')}\n".encode())
    system = resolved.system
    bare = replace(system, instances={n: replace(i, fmu=Path(str(i.fmu)).name, fmu_path=None,
                                                 key="", origins={})
                                      for n, i in system.instances.items()},
                   variants={}, tune=None, sweep=None, source=None)
    digest.update(repr(bare).encode())
    return digest.hexdigest()


def fingerprint(resolved: ResolvedSystem, spec: TuneSpec,
                conditions: Sequence[Condition] | None = None) -> dict:
    """What the evaluations of a tuning depend on, as JSON data.

    The runs count and the algorithms are left out (adding runs or algorithms to a tuning
    is fine), and so are file locations (the FMU files' contents are hashed instead). A
    robust tuning adds its conditions (:class:`~cam_cosim.tuning.objective.Condition`: the
    ``[sweep]`` points it scores on, or its variants with their systems' digests); the robust
    settings at their defaults are left out, so a tuning saved before they existed resumes.
    """
    settings = {k: v for k, v in spec.__dict__.items() if k not in ("runs", "algorithm")}
    for key, default in (("conditions", "nominal"), ("aggregate", "mean"),
                         ("saturation_weight", 0.0), ("saturation_level", None),
                         ("ms_max", None), ("margin_weight", None)):
        if settings.get(key) == default:
            del settings[key]
    if conditions is not None and spec.conditions != "nominal":
        # A variant condition is its own system: its digest, as the tuned system's.
        settings["condition_points"] = [
            [c.label, dict(c.values)] + ([] if c.system is None else [system_digest(c.system)])
            for c in conditions]
    return json.loads(json.dumps({"settings": settings,
                                  "system_sha256": system_digest(resolved)}))


def claim_out_dir(out_dir: Path, fp: dict) -> None:
    """Write the fingerprint to a new tuning folder, or check it against the saved one.

    Raises
    ------
    UsageError
        If the folder holds a tuning with other settings or of another system.
    """
    path = out_dir / "fingerprint.json"
    if os.path.lexists(path):
        saved = read_state(path, Fingerprint).model_dump()
        if saved != fp:
            diff = [k for k in fp["settings"]
                    if saved.get("settings", {}).get(k) != fp["settings"][k]]
            if saved.get("system_sha256") != fp["system_sha256"]:
                diff.append("the system (scenario or FMUs)")
            raise UsageError.single("--out", f"{out_dir} holds a tuning with other settings ("
                                    + ", ".join(diff) + "); choose another output folder")
    else:
        write_file(path, json.dumps(fp, indent=2))


def read_settings(out_dir: Path) -> dict:
    """The settings a tuning folder was started with.

    Raises
    ------
    UsageError
        If the folder holds no tuning.
    StateFileError
        If its settings file is not of the schema (:class:`cam_cosim.state_files.TuneSettings`).
    """
    path = Path(out_dir) / SETTINGS_FILE
    if not os.path.lexists(path):
        raise UsageError.single("--resume", f"{out_dir} is not a tuning folder (no "
                                            f"{SETTINGS_FILE})")
    return read_state(path, TuneSettings).model_dump(exclude_unset=True)


def write_settings(out_dir: Path, settings: Mapping) -> None:
    """Save a tuning's settings (see :func:`read_settings`)."""
    write_file(Path(out_dir) / SETTINGS_FILE, json.dumps(dict(settings), indent=2))


def check_resume_settings(saved: Mapping, requested: Mapping, key: str = "--resume") -> None:
    """Refuse requested settings that contradict those of the tuning being resumed.

    Parameters
    ----------
    saved : mapping
        The folder's settings.
    requested : mapping
        Settings asked for now; None values mean "not asked", and are not compared.
    key : str
        The argument named in the message.

    Raises
    ------
    UsageError
        Naming every contradicting setting, with both values.
    """
    problems = [Problem("command line", f"--{name}",
                        f"contradicts the tuning being resumed ({key}), which has "
                        f"{name} = {saved.get(name)!r}, not {value!r}; leave it out or "
                        "start a new tuning")
                for name, value in requested.items()
                if value is not None and name in saved and saved[name] != value]
    if problems:
        raise UsageError(problems)
