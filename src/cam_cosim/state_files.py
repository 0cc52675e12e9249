"""The state files a command reads back, each validated against one declared schema.

A results folder is data from outside: anyone may have edited it, cut it short, or put a
FIFO or a link to ``/dev/zero`` where a file was. Every state file the product reads back
goes through :func:`read_state` (JSON documents) or :func:`check_row` (a CSV log's rows):

* the file is a regular file under its cap, read at most to the cap
  (:func:`cam_cosim.safe_io.input_file`, :func:`~cam_cosim.safe_io.read_capped`): a FIFO
  does not hang, ``/dev/zero`` does not exhaust memory;
* it is UTF-8 JSON nested at most :data:`MAX_DEPTH` deep, with no integer of more than
  :data:`MAX_DIGITS` digits (checked before Python's parser recurses or converts);
* it matches its schema, a pydantic model per file (:data:`SCHEMAS`): every field of the
  right type (no strings for counters), counts ``>= 0``, no key the product does not
  write (``extra="forbid"``) where the file is the product's alone.

A file that fails any of these is one :class:`~cam_cosim.errors.StateFileError` (exit 2)
naming the file, each field and what was expected; nothing is changed by reading.

The schemas, by file name:

* ``.cam-cosim-folder.json``: the marker of a results folder
  (:mod:`cam_cosim.output.results_folder`);
* ``checkpoint.json``, ``result.json``, ``fingerprint.json``, ``tune.json``: a tuning's
  (:mod:`cam_cosim.tuning.tuning_store`); ``evaluations.csv``'s rows (:class:`EvaluationRow`);
* ``sweep.json``: a sweep's settings;
* ``metrics.json``: a run's metrics, as ``report`` reads them.
"""

from __future__ import annotations

import json
import typing
import math
import os
import re
from pathlib import Path
from typing import Any, Callable, Literal

from pydantic import (BaseModel, ConfigDict, Field, StrictBool, StrictInt, StrictStr,
                      ValidationError, field_validator)

from .errors import Problem, StateFileError
from .safe_io import input_file, read_capped

__all__ = ["read_state", "check_document", "check_row", "check_point_row", "SCHEMAS",
           "MAX_DEPTH", "MAX_DIGITS", "EvaluationRow", "PointRow", "FolderMarker", "Checkpoint", "RunResult",
           "Fingerprint", "TuneSettings", "SweepSettings", "MetricsDocument"]

#: How deep a state file's JSON may nest (the deepest the product writes is 6).
MAX_DEPTH = 64
#: The most digits of an integer in a state file (the longest the product writes is a
#: 128-bit random state, 39 digits).
MAX_DIGITS = 100

Count = Field(ge=0, le=2**53)
_Strict = ConfigDict(extra="forbid", strict=True)
_Open = ConfigDict(extra="allow", strict=True)


def _number(value):
    """A JSON number (int or float, not bool); ``None`` stands for +inf in the optimizer's
    lists, so it is allowed where documented."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("expected a number")
    return float(value)


class FolderMarker(BaseModel):
    """``.cam-cosim-folder.json``: which command wrote the folder, and the files it wrote."""

    model_config = _Open
    kind: Literal["run", "sweep", "tune", "margins", "export"]
    files: list[StrictStr] = Field(max_length=1_000_000)
    cam_cosim_version: StrictStr = ""


class _Iteration(BaseModel):
    """What every record of an iteration holds (``None``: no finite value yet)."""

    model_config = _Strict
    iteration: StrictInt = Count
    n_evaluations: StrictInt = Count
    best: float | None
    mean: float | None
    n_stopped: StrictInt = Count


class OptimizerIteration(_Iteration):
    """One iteration in the optimizer's state: its best point in the search space."""

    best_x: list[float] = Field(max_length=10_000)


class OptimizerState(BaseModel):
    """The optimizer's state (:meth:`cam_cosim.tuning.optimize.minimize`'s ``callback``);
    ``None`` stands for +inf in ``fitness`` and ``best_f``. Whether its shapes and settings
    agree with the run resuming it, :meth:`minimize` checks."""

    model_config = _Strict
    format: StrictStr = Field(max_length=100)
    algorithm: StrictStr = Field(max_length=100)
    bounds: list[list[float]] = Field(max_length=10_000)
    population: StrictInt = Field(ge=1, le=2**31)
    iterations: StrictInt = Field(ge=0, le=2**31)
    max_evaluations: StrictInt | None = Field(ge=0)
    options: dict[StrictStr, Any]
    iteration: StrictInt = Count
    n_evaluations: StrictInt = Count
    n_nonfinite: StrictInt = Count
    n_stopped: StrictInt = Count
    bounded: list[StrictBool] = Field(max_length=1_000_000)
    positions: list[list[float]] = Field(max_length=1_000_000)
    fitness: list[float | None] = Field(max_length=1_000_000)
    best_x: list[float] = Field(max_length=10_000)
    best_f: float | None
    history: list[OptimizerIteration] = Field(max_length=1_000_000)
    extra: dict[StrictStr, Any]
    rng: dict[StrictStr, Any]


class Checkpoint(BaseModel):
    """``<alg>/run_<k>/checkpoint.json``: the optimizer state after an iteration, and the
    run's counters."""

    model_config = _Strict
    optimizer: OptimizerState
    n_penalised: StrictInt = Count
    simulated_s: float = Field(ge=0)
    n_evaluated: StrictInt = Count
    wall_time_s: float = Field(ge=0)

    @field_validator("simulated_s", "wall_time_s", mode="before")
    @classmethod
    def _finite(cls, value):
        value = _number(value)
        if not math.isfinite(value):
            raise ValueError("expected a finite number")
        return value


class HistoryEntry(_Iteration):
    """One iteration of a finished run's history: its best point as parameter values."""

    food_source: list[float] = Field(max_length=10_000)


class RunResult(BaseModel):
    """``<alg>/run_<k>/result.json``: a finished optimizer run
    (:class:`cam_cosim.tuning.tuning.RunOutcome`)."""

    model_config = _Strict
    algorithm: StrictStr
    run: StrictInt = Count
    seed: StrictInt
    x: list[float] = Field(max_length=10_000)
    fun: float
    history: list[HistoryEntry] = Field(max_length=1_000_000)
    n_evaluations: StrictInt = Count
    n_penalised: StrictInt = Count
    wall_time: float = Field(ge=0)
    n_stopped: StrictInt = Count
    simulated_fraction: float


class Fingerprint(BaseModel):
    """``fingerprint.json``: what a tuning's evaluations depend on."""

    model_config = _Strict
    settings: dict[StrictStr, Any]
    system_sha256: StrictStr = Field(pattern=r"^[0-9a-f]{64}$")


class TuneSettings(BaseModel):
    """``tune.json``: the settings a tuning was started with."""

    model_config = _Open
    scenario: StrictStr
    algorithms: list[StrictStr] = Field(min_length=1, max_length=100)
    population: StrictInt = Field(ge=1, le=2**31)
    iterations: StrictInt = Field(ge=0, le=2**31)
    runs: StrictInt = Field(ge=1, le=2**31)
    seed: StrictInt = Field(ge=-(2**63), le=2**64)
    overrides: dict[StrictStr, Any] = Field(default_factory=dict)
    finished_utc: StrictStr | None = None
    cam_cosim_version: StrictStr | None = None


class SweepSettings(BaseModel):
    """``sweep.json``: what a sweep runs (its fingerprint)."""

    model_config = _Open
    scenario: StrictStr | None = None
    points: StrictInt | None = Field(default=None, ge=0)
    names: list[StrictStr] | None = None
    variants: list[StrictStr] | None = None
    rank_by: StrictStr | None = None


class SignalMetrics(BaseModel):
    """One error or torque signal's metrics: numbers, text or null (and lists)."""

    model_config = ConfigDict(extra="allow")


class VariantMetrics(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)
    errors: dict[StrictStr, dict[StrictStr, float | StrictStr | None | list]] = {}
    torques: dict[StrictStr, dict[StrictStr, float | StrictStr | None]] = {}
    unit: StrictStr | None = None


class VariantEntry(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)
    label: StrictStr | None = None
    complete: StrictBool = False
    status: StrictStr | None = None
    error: StrictStr | None = None
    failed_at_s: float | None = None
    wall_time_s: float | None = None
    csv: StrictStr | None = None
    csv_error: StrictStr | None = None
    metrics: VariantMetrics | None = None


class MetricsDocument(BaseModel):
    """``metrics.json``: a run's metrics per variant, as ``report`` reads them."""

    model_config = ConfigDict(extra="allow", strict=True)
    scenario: StrictStr | None = None
    unit: StrictStr | None = None
    interrupted: StrictBool = False
    window_s: list[float] | None = None
    variants: dict[StrictStr, VariantEntry]


class EvaluationRow(BaseModel):
    """One row of ``evaluations.csv`` (strings as the CSV holds them, converted)."""

    model_config = ConfigDict(extra="forbid")
    algorithm: StrictStr = Field(min_length=1, max_length=100)
    run: int = Field(ge=0, le=2**31)
    iteration: int = Field(ge=0, le=2**31)
    x: list[float]
    objective: float
    status: StrictStr = Field(min_length=1, max_length=100)
    wall_time_s: float
    simulated_s: float


class PointRow(BaseModel):
    """One row of a sweep's ``points.csv`` (strings as the CSV holds them, converted):
    the point's index and name, the variant, the run's status, then its wall time, the
    point's values and the metrics, every one a number (``nan`` where none)."""

    model_config = ConfigDict(extra="forbid")
    point: int = Field(ge=0, le=2**31)
    name: StrictStr = Field(max_length=400)
    variant: StrictStr = Field(min_length=1, max_length=400)
    status: StrictStr = Field(min_length=1, max_length=2000)
    numbers: list[float]


#: The schema of each state file, by file name.
SCHEMAS: dict[str, type[BaseModel]] = {
    ".cam-cosim-folder.json": FolderMarker,
    "checkpoint.json": Checkpoint,
    "result.json": RunResult,
    "fingerprint.json": Fingerprint,
    "tune.json": TuneSettings,
    "sweep.json": SweepSettings,
    "metrics.json": MetricsDocument,
}

_LONG_INTEGER = re.compile(rb"\d{%d}" % (MAX_DIGITS + 1))


#: What a pydantic error type expects, in the words of every other message of ours.
_EXPECTED = {
    "dict_type": "a table", "model_type": "a table", "model_attributes_type": "a table",
    "list_type": "a list", "tuple_type": "a list",
    "string_type": "a string", "bool_type": "true or false",
    "float_type": "a number", "float_parsing": "a number", "int_type": "an integer",
    "int_parsing": "an integer", "int_from_float": "an integer",
    "finite_number": "a finite number",
}


def _kind(value) -> str:
    """A JSON value's kind, as the messages name it (``a list``, ``a string``...)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return "a number"
    return {str: "a string", list: "a list", dict: "a table"}.get(type(value), "a value")


def _nullable(schema: type[BaseModel], loc: tuple) -> bool:
    """Whether the field at ``loc`` of ``schema`` admits null (its annotation has None)."""
    annotation = schema
    for part in loc:
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1 and type(None) in typing.get_args(annotation):
            annotation, args = args[0], list(typing.get_args(args[0]))   # X | None: X
        origin = typing.get_origin(annotation)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            field = annotation.model_fields.get(str(part))
            if field is None:
                return False
            annotation = field.annotation
        elif origin is dict and len(args) == 2:
            annotation = args[1]
        elif origin is list and args:
            annotation = args[0]
        else:
            return False
    return type(None) in typing.get_args(annotation)


def _problems(path: Path, error: ValidationError,
              schema: type[BaseModel] | None = None) -> list[Problem]:
    out = []
    for e in error.errors(include_url=False)[:20]:
        loc = tuple(p for p in e["loc"])
        field = ".".join(str(p) for p in loc) or "<document>"
        value = e.get("input")
        got = repr(value)
        got = got if len(got) <= 60 else got[:57] + "..."
        expected = _EXPECTED.get(e["type"])
        if e["type"] == "missing":
            said = "required, missing"
        elif e["type"] == "extra_forbidden":
            said = f"not a key of this file (got {got})"
        elif expected is not None:
            if schema is not None and loc and _nullable(schema, loc):
                expected += " or null"
            said = f"expected {expected}, got {_kind(value)} {got}"
        else:
            said = f"{e['msg'].lower()} (got {got})"
        out.append(Problem(str(path), field, said))
    return out


def _depth(doc) -> int:
    """How deep a parsed JSON document nests (walked without recursion)."""
    deepest, todo = 0, [(doc, 1)]
    while todo:
        value, depth = todo.pop()
        if isinstance(value, (dict, list)):
            deepest = max(deepest, depth)
            if depth > MAX_DEPTH:
                break
            todo.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict)
                                                 else value))
    return deepest


def _parse(path: Path, data: bytes):
    if _LONG_INTEGER.search(data):
        raise StateFileError([Problem(str(path), "<syntax>",
                                      f"holds a number of more than {MAX_DIGITS} digits")])
    try:
        doc = json.loads(data.decode("utf-8"))
    except RecursionError:
        doc = None
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateFileError([Problem(str(path), "<syntax>",
                                      f"not JSON: {str(exc)[:200]}")]) from None
    if doc is None and data.strip() != b"null" or _depth(doc) > MAX_DEPTH:
        raise StateFileError([Problem(str(path), "<syntax>",
                                      f"nested deeper than {MAX_DEPTH} levels")])
    return doc


def read_state(path: str | os.PathLike, schema: type[BaseModel] | None = None,
               kind: str = "state") -> BaseModel:
    """Read a state file and validate it against its schema.

    Parameters
    ----------
    path : path-like
    schema : pydantic model class, optional
        Default the schema of the file's name (:data:`SCHEMAS`).
    kind : str
        The size cap (:data:`cam_cosim.safe_io.CAPS`).

    Returns
    -------
    pydantic.BaseModel
        The validated document (``.model_dump()`` gives it back as plain data).

    Raises
    ------
    StateFileError
        Not a regular file, over the cap, not JSON, too deep, or not of the schema: naming
        the file, each field and what was expected.
    """
    path = Path(path)
    schema = schema or SCHEMAS[path.name]
    checked, problem = input_file(path, kind)
    if problem is not None:
        raise StateFileError([Problem(str(path), "<file>", problem)])
    try:
        data = read_capped(checked, kind)
    except OSError as exc:
        raise StateFileError([Problem(str(path), "<file>",
                                      f"cannot read it ({exc.strerror or exc})")]) from None
    return check_document(path, _parse(path, data), schema)


def check_document(path: str | os.PathLike, doc, schema: type[BaseModel]) -> BaseModel:
    """Validate an already parsed document (``doc``) of ``path`` against ``schema``.

    Raises
    ------
    StateFileError
        As :func:`read_state`.
    """
    try:
        return schema.model_validate(doc)
    except ValidationError as exc:
        raise StateFileError(_problems(Path(path), exc, schema)) from None


def _csv_row(path: str | os.PathLike, line: int, row: list[str], n: int, longest: int,
             make: Callable[[list[str]], BaseModel]) -> BaseModel:
    """One CSV row of ``n`` columns, none longer than ``longest`` characters, through
    ``make`` (a schema's constructor), or a :class:`StateFileError` naming the file, the
    line and the column."""
    where = f"line {line}"
    if len(row) != n:
        raise StateFileError([Problem(str(path), where,
                                      f"expected {n} columns, found {len(row)}")])
    if any(len(v) > longest for v in row):
        raise StateFileError([Problem(str(path), where,
                                      f"a value longer than {longest} characters")])
    try:
        return make(row)
    except ValidationError as exc:
        raise StateFileError([Problem(p.file, f"{where}: {p.key}", p.message)
                              for p in _problems(Path(path), exc)]) from None


def check_point_row(path: str | os.PathLike, line: int, row: list[str], n: int) -> PointRow:
    """Validate one row of a sweep's ``points.csv`` of ``n`` columns.

    Raises
    ------
    StateFileError
        Naming the file, the line and the column.
    """
    return _csv_row(path, line, row, n, 2000, lambda r: PointRow(
        point=r[0], name=r[1], variant=r[2], status=r[3], numbers=r[4:]))


def check_row(path: str | os.PathLike, line: int, row: list[str], n: int) -> EvaluationRow:
    """Validate one row of ``evaluations.csv`` (``n`` tuned parameters).

    Raises
    ------
    StateFileError
        Naming the file, the line and the column.
    """
    return _csv_row(path, line, row, n + 7, 400, lambda r: EvaluationRow(
        algorithm=r[0], run=r[1], iteration=r[2], x=r[3:3 + n], objective=r[3 + n],
        status=r[4 + n], wall_time_s=r[5 + n], simulated_s=r[6 + n]))
