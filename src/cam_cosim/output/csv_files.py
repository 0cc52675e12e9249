"""The results CSV of a variant: written by a run (:mod:`cam_cosim.output.results`), read
back by ``report DIR`` (:mod:`cam_cosim.output.report`) and by tools.

A header line of field names, ``time`` first (s; every other column in the unit of its
FMU variable), and one line per recorded row, values written with Python's shortest
round-trip ``repr`` (read back exactly). An incomplete result is marked by a first line
``# incomplete: <error>``.
"""

from __future__ import annotations

import csv
import io
import os
import warnings
from typing import Callable

import numpy as np

from ..safe_io import atomic_writer, input_file, read_capped

__all__ = ["INCOMPLETE_PREFIX", "write_csv", "read_csv"]

#: First line of a CSV file holding an incomplete result.
INCOMPLETE_PREFIX = "# incomplete: "


def _one_line(error) -> str:
    text = str(error) if error is not None else "unknown error"
    return " | ".join(part.strip() for part in text.splitlines() if part.strip()) or "error"


def write_csv(path: str | os.PathLike, array: np.ndarray, complete: bool,
              error: BaseException | str | None = None) -> None:
    """Write a structured result array to CSV.

    Parameters
    ----------
    path : path-like
    array : numpy.ndarray
        Structured array, ``time`` first (a recorder result).
    complete : bool
        False marks the file: its first line is ``# incomplete: <error>``.
    error : exception or str, optional
        What stopped the run, for the marker line (newlines become `` | ``).
    """
    names = array.dtype.names
    if not names:
        raise ValueError("expected a structured array")
    # Through a temporary name: a reader sees the whole file or none, also when the disk
    # fills up (then a SimulationError names the file).
    with atomic_writer(path, "w", newline="", encoding="utf-8") as f:
        if not complete:
            f.write(INCOMPLETE_PREFIX + _one_line(error) + "\n")
        csv.writer(f, lineterminator="\n").writerow(names)
        for row in array.tolist():
            f.write(",".join(map(repr, row)) + "\n")


def read_csv(path: str | os.PathLike, *, on_cut: Callable[[int], None] | None = None
             ) -> tuple[np.ndarray, bool, str | None]:
    """Read a file written by :func:`write_csv`.

    A last line cut short is left out; ``on_cut``, if given, is called with its length in
    bytes (our writer never leaves one: such a file was cut by something else).

    Returns
    -------
    array : numpy.ndarray
        Structured float64 array with the header's field names.
    complete : bool
        False when the file starts with the incomplete marker.
    error : str or None
        The marker's text.

    Raises
    ------
    ValueError
        If the file is no regular file, is over 2 GiB, or is not such a CSV.
    """
    checked, problem = input_file(path, "results CSV")
    if problem is not None:
        raise ValueError(problem)
    text = read_capped(checked, "results CSV").decode("utf-8", "replace")
    if text and not text.endswith("\n"):
        # A last line cut short (the writer killed, the disk full) is not a row.
        whole = text[: text.rfind("\n") + 1]
        if on_cut is not None:
            on_cut(len(text.encode("utf-8")) - len(whole.encode("utf-8")))
        text = whole
    lines = text.splitlines()
    complete, error = True, None
    if lines and lines[0].startswith(INCOMPLETE_PREFIX):
        complete, error = False, lines[0][len(INCOMPLETE_PREFIX):]
        lines = lines[1:]
    if not lines:
        raise ValueError(f"{path}: no header line")
    names = next(csv.reader([lines[0]]))
    body = "\n".join(lines[1:])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an empty body is a valid (empty) result
        try:
            values = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=np.float64)
        except ValueError as exc:
            raise ValueError(f"{path}: not a results CSV ({str(exc)[:200]})") from None
    if values.size == 0:
        values = values.reshape(0, len(names))
    if values.shape[1] != len(names):
        raise ValueError(f"{path}: {values.shape[1]} values per line, {len(names)} names")
    out = np.zeros(len(values), dtype=[(nm, np.float64) for nm in names])
    out.view(np.float64).reshape(len(values), len(names))[:] = values
    return out, complete, error
