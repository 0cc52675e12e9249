"""Reading a scenario's values: each checked, every problem collected with its origin.

:class:`Problems` collects the problems of a scenario, each said against the file and key
that wrote the value (a scenario that extends another hears of the other's keys there, a
``--set`` of a ``[simulation]`` key of the command line). The ``*_of`` functions read one
value of a table as the schema (:mod:`cam_cosim.scenario.schema`) expects it, or say what
is wrong and give None; :func:`read_toml` reads a TOML file under its size cap. The
section parsers (:mod:`cam_cosim.scenario.parse`, :mod:`cam_cosim.scenario.studies`) are
built of them.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ..errors import Problem
from ..safe_io import input_file, read_capped
from ..text import describe, did_you_mean
from .schema import expected
from .toml_writer import toml_key

__all__ = ["document_problems", "finite_number", "parse_toml_text", "integer_text_problem",
           "MAX_NESTING", "MAX_INTEGER_DIGITS",
           "Problems", "COMMAND_LINE", "NAME", "SIGNAL", "ABSENT", "SIZE_CAPS", "dotted",
           "parent_key", "written_by", "table_of", "is_number", "number_of", "integer_of", "string_of",
           "signal_of", "window_of", "array_of_tables", "parameter_value", "toml_position",
           "too_large", "read_toml"]

#: The "file" of what the command line sets (``--set``).
COMMAND_LINE = "command line"

# Instance names appear in "instance.variable", so they may not contain dots.
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# "instance.variable"; the variable part may itself contain dots and brackets ("x[1]").
SIGNAL = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.(\S+)$")
TOML_POSITION = re.compile(r"\s*\(at (line (\d+), column (\d+)|end of document)\)\s*$")
#: A default meaning "required": absent gives None.
ABSENT = object()

_TOP = expected("")


def written_by(origins: Mapping[str, str], key: str) -> str | None:
    """The file that wrote ``key``, or the nearest table holding it, in ``origins`` (key ->
    file, :mod:`cam_cosim.scenario.inherit`); None where ``origins`` does not say."""
    probe = key
    while probe:
        found = origins.get(probe)
        if found is not None:
            return found
        probe = parent_key(probe)
    return None


class Problems:
    """Collects the problems of one scenario.

    Each problem is said against the file that wrote its key: ``origins`` maps a key (as
    :func:`dotted` writes it) to that file, a key that is not there to its table's, and so
    on up to the scenario itself (``file``). A key the command line wrote is shown as
    ``--set KEY`` of the file :data:`COMMAND_LINE`.

    Parameters
    ----------
    file : str
        The scenario (or parameters file) the problems belong to.
    items : list of Problem, optional
        A list to share (:meth:`for_file`).
    origins : mapping, optional
        Key -> the file that wrote it, resolved (:mod:`cam_cosim.scenario.inherit`).
    source : Path, optional
        ``file`` resolved: the folder its relative paths are relative to.
    """

    def __init__(self, file: str, items: list[Problem] | None = None,
                 origins: Mapping[str, str] | None = None, source: Path | None = None):
        self.file = file
        self.items: list[Problem] = [] if items is None else items
        self.origins: Mapping[str, str] = origins or {}
        self.source = source

    def _writer(self, key: str) -> str | None:
        return written_by(self.origins, key)

    def file_of(self, key: str) -> str:
        """The file that wrote ``key`` (or the nearest table holding it), as problems name
        it."""
        found = self._writer(key)
        if found is None or (self.source is not None and found == str(self.source)):
            return self.file
        return found

    def folder_of(self, key: str) -> Path:
        """The folder the paths written at ``key`` are relative to: its file's."""
        found = self._writer(key)
        if found is None or found == COMMAND_LINE:
            return self.source.parent if self.source is not None else Path(self.file).parent
        return Path(found).parent

    def add(self, key: str, message: str) -> None:
        """Add a problem at ``key``, said against the file that wrote it."""
        file = self.file_of(key)
        shown = f"--set {key}" if file == COMMAND_LINE and not key.startswith("--") else key
        self.items.append(Problem(file, shown, message))

    def for_file(self, file: str) -> "Problems":
        """Problems of another file (a parameters file, an extended scenario), in the same
        list."""
        return Problems(file, self.items)

    def count(self) -> int:
        """How many problems so far."""
        return len(self.items)


def parent_key(key: str) -> str:
    """The key of the table or array holding ``key`` (``""`` at the top): the last ``.``
    or ``[`` outside quotes cut off (``compare.pid.instances`` of
    ``compare.pid.instances.ctrl1``, ``connections`` of ``connections[3]``)."""
    cut, quote = -1, None
    for i, ch in enumerate(key):
        if quote is not None:
            if ch == quote and key[i - 1] != "\\":
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch in ".[":
            cut = i
    return key[:cut] if cut > 0 else ""


def dotted(prefix: str, name: str) -> str:
    """Dotted key display, quoting names that are not bare TOML keys."""
    part = toml_key(name)
    return f"{prefix}.{part}" if prefix else part


def table_of(p: Problems, value: Any, key: str, allowed: Mapping[str, str],
             required: Sequence[str] = ()) -> dict | None:
    """Check that ``value`` is a table with only ``allowed`` keys and every ``required`` one."""
    if not isinstance(value, dict):
        p.add(key, f"expected a table, got {describe(value)}")
        return None
    for name in value:
        if name not in allowed:
            hint = did_you_mean(name, allowed)
            p.add(dotted(key, name),
                  f"unknown key{hint}; allowed keys: {', '.join(allowed)}")
    for name in required:
        if name not in value:
            p.add(dotted(key, name), f"missing required key: expected {allowed[name]}")
    return value


def is_number(value: Any) -> bool:
    """An int or float, not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def finite_number(value: Any) -> bool:
    """A number that can be used as one: a finite float, or an int that fits 64 bits (a
    larger int would overflow as a float or a C integer). Never raises."""
    if not is_number(value):
        return False
    if isinstance(value, int):
        return abs(value) <= _INT64
    return math.isfinite(value)


def number_of(p: Problems, tbl: dict, name: str, key: str, form: str,
              default: Any = ABSENT) -> Any:
    """A finite number as float; ``default`` if absent; None (and a problem) if bad."""
    if name not in tbl:
        return None if default is ABSENT else default
    value = tbl[name]
    if not is_number(value):
        p.add(dotted(key, name), f"expected {form}, got {describe(value)}")
        return None
    if not finite_number(value):
        got = _too_many_digits(value) if isinstance(value, int) else repr(value)
        p.add(dotted(key, name), f"expected a finite number ({form}), got {got}")
        return None
    return float(value)


def integer_of(p: Problems, tbl: dict, name: str, key: str, form: str, minimum: int | None,
               default: Any = ABSENT) -> Any:
    """An integer (not a bool) ``>= minimum``; ``default`` if absent; None (and a problem)
    if bad."""
    if name not in tbl:
        return None if default is ABSENT else default
    value = tbl[name]
    if (not isinstance(value, int) or isinstance(value, bool)
            or (minimum is not None and value < minimum)):
        p.add(dotted(key, name), f"expected {form}, got {describe(value)}")
        return None
    return value


def string_of(p: Problems, tbl: dict, name: str, key: str, form: str,
              default: Any = ABSENT, choices: Sequence[str] | None = None) -> Any:
    """A non-empty string (one of ``choices``); ``default`` if absent; None (and a problem)
    if bad."""
    if name not in tbl:
        return None if default is ABSENT else default
    value = tbl[name]
    if not isinstance(value, str) or not value or (choices is not None
                                                   and value not in choices):
        p.add(dotted(key, name), f"expected {form}, got {describe(value)}")
        return None
    return value


def signal_of(p: Problems, value: Any, key: str, instances: Iterable[str],
              what: str = "'instance.variable'") -> str | None:
    """A variable name ``instance.variable`` whose instance exists."""
    if not isinstance(value, str):
        p.add(key, f"expected {what}, got {describe(value)}")
        return None
    match = SIGNAL.match(value)
    if not match:
        p.add(key, f"expected {what} (e.g. 'arm.q1'), got {value!r}")
        return None
    known = sorted(instances)
    # With no instances at all, that is already reported; do not repeat it per signal.
    if known and match.group(1) not in known:
        p.add(key, f"unknown instance '{match.group(1)}' in {value!r}; "
                   f"instances: {', '.join(known) or '(none)'}")
        return None
    return value


def window_of(p: Problems, tbl: dict, name: str, key: str) -> tuple[float, float] | None:
    """``[t0, t1]``: two finite numbers (their place in the horizon is the resolver's)."""
    if name not in tbl:
        return None
    value = tbl[name]
    form = "[t0, t1] in seconds with start <= t0 < t1 <= stop"
    if (not isinstance(value, list) or len(value) != 2
            or not all(is_number(v) and math.isfinite(v) for v in value)):
        p.add(dotted(key, name), f"expected {form}, got {describe(value)}")
        return None
    return (float(value[0]), float(value[1]))


def array_of_tables(p: Problems, doc: dict, name: str, key: str) -> list:
    """The array of tables ``doc[name]`` (``[]`` if absent or, with a problem, not one)."""
    if name not in doc:
        return []
    value = doc[name]
    if not isinstance(value, list):
        p.add(key, f"expected {_TOP.get(name, 'an array of tables')}, "
                   f"got {describe(value)}")
        return []
    return value


def parameter_value(p: Problems, value: Any, key: str) -> tuple[bool, Any]:
    """``(True, value)`` for a finite number, a boolean or a string, else ``(False, None)``
    and a problem."""
    if isinstance(value, (bool, str)) or (is_number(value) and math.isfinite(value)):
        return True, value
    p.add(key, f"expected a finite number, boolean or string, got {describe(value)}")
    return False, None


# --------------------------------------------------------------------------- files


def toml_position(message: str) -> tuple[str, str]:
    """Split tomllib's "msg (at line L, column C)" into ("msg", "line L, column C")."""
    match = TOML_POSITION.search(message)
    if not match:
        return message, "unknown position"
    where = (f"line {match.group(2)}, column {match.group(3)}" if match.group(2)
             else "end of document")
    return message[:match.start()], where


#: The largest scenario checked: more is refused at once, before any FMU is looked at
#: (checking stays well under a minute at these sizes). Keys are dotted TOML paths.
SIZE_CAPS = {"instances": 10_000, "connections": 100_000, "record.variables": 100_000,
             "events": 100_000, "compare": 1_000}


def too_large(p: Problems, doc: dict) -> bool:
    """Report the tables over :data:`SIZE_CAPS`; True if any is."""
    over = False
    for where, cap in SIZE_CAPS.items():
        value = doc
        for part in where.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        if isinstance(value, (list, dict)) and len(value) > cap:
            p.add(where, f"{len(value)} entries, more than the {cap} a scenario may have")
            over = True
    return over


#: The deepest a scenario's tables and arrays may nest (dotted keys included: ``a.b.c = 1``
#: is three levels); the deepest a scenario of the product needs is 5.
MAX_NESTING = 32
#: The most digits of an integer in a scenario or a ``--set`` value: what fits 64 bits.
MAX_INTEGER_DIGITS = 19
_INT64 = 2**63 - 1
# Python reads integers of at most 4300 digits (sys.get_int_max_str_digits); longer ones
# stop tomllib with a bare ValueError: found in the text to name the line.
_VERY_LONG_DIGITS = re.compile(r"\d(?:_?\d){999,}")
# A dotted key of more parts than a scenario may nest: found in the text, because tomllib
# takes time quadratic in the parts of one key (100000 parts: minutes) before it returns.
_LONG_DOTTED_KEY = re.compile(r"(?:(?:[A-Za-z0-9_-]+|\"[^\"\n]{0,200}\"|'[^'\n]{0,200}')"
                              r"[ \t]*\.[ \t]*){%d}" % MAX_NESTING)


def _too_many_digits(value: int) -> str:
    digits = int(abs(value).bit_length() * 0.30103) + 1
    return (f"an integer of about {digits} digits: more than fits 64 bits (at most "
            f"{MAX_INTEGER_DIGITS} digits); write a large number as a float (1e20)")


def integer_text_problem(text: str) -> str | None:
    """Why an integer written as text (a ``--set`` value) is too long to convert, or None:
    checked on its digits before ``int()`` is called."""
    digits = sum(c.isdigit() for c in text)
    if digits > MAX_INTEGER_DIGITS:
        return (f"an integer of {digits} digits: more than fits 64 bits (at most "
                f"{MAX_INTEGER_DIGITS} digits); write a large number as a float (1e20)")
    return None


def document_problems(doc: Any, prefix: str = "") -> list[tuple[str, str]]:
    """What is out of bounds in a parsed TOML document, before anything recurses into it:
    ``[(dotted key, message)]``.

    Tables and arrays nested deeper than :data:`MAX_NESTING` (a dotted key of that many
    parts too) and integers that do not fit 64 bits (they would overflow when converted
    to a float or a C integer). The walk is iterative and stops descending at the limit.
    """
    problems: list[tuple[str, str]] = []
    todo = [(doc, prefix, 0)]
    while todo and len(problems) < 100:
        value, key, depth = todo.pop()
        if isinstance(value, (dict, list)):
            if depth >= MAX_NESTING:
                problems.append((key or "<document>",
                                 f"nested deeper than {MAX_NESTING} levels (tables, arrays "
                                 "or the parts of a dotted key); a scenario needs a few"))
                continue
            items = (value.items() if isinstance(value, dict) else
                     ((f"[{i}]", v) for i, v in enumerate(value)))
            for name, child in items:
                sub = (f"{key}{name}" if name.startswith("[") else dotted(key, name)) \
                    if key or not str(name).startswith("[") else name
                todo.append((child, sub, depth + 1))
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > _INT64:
            problems.append((key or "<document>", _too_many_digits(value)))
    return problems


def read_toml(p: Problems, path: Path, key: str, kind: str = "scenario") -> dict | None:
    """Parse a TOML file (a regular file under the cap of ``kind``, see
    :mod:`cam_cosim.safe_io`); problems are reported against ``p.file`` at ``key``."""
    checked, problem = input_file(path, kind)
    if problem is not None:
        p.add(key, problem)
        return None
    try:
        text = read_capped(checked, kind).decode("utf-8")
    except OSError as exc:
        p.add(key, f"cannot read {path}: {exc.strerror or exc}")
        return None
    except UnicodeDecodeError as exc:
        p.add("<syntax>", f"not UTF-8 text (byte {exc.start}); TOML files are UTF-8")
        return None
    doc, problems = parse_toml_text(text)
    for where, message in problems:
        p.add(where, message)
    return doc


def parse_toml_text(text: str) -> tuple[dict | None, list[tuple[str, str]]]:
    """Parse TOML text within bounds: ``(document, [])``, or ``(None, [(key, message)])``.

    Before tomllib sees it: no dotted key of more than :data:`MAX_NESTING` parts (tomllib
    takes time quadratic in them). While it parses: an integer of more than 4300 digits,
    a nesting past Python's recursion limit, and syntax errors, each one message. After:
    :func:`document_problems` (depth, 64-bit integers). Every TOML text the product reads
    (a scenario, a parameters file, a results folder's resolved scenario) goes through here.
    """
    found = _LONG_DOTTED_KEY.search(text)
    if found:
        return None, [("<syntax>", f"line {text.count(chr(10), 0, found.start()) + 1}: a "
                                   f"dotted key of more than {MAX_NESTING} parts (each part "
                                   "nests a table); a scenario needs a few")]
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message, where = toml_position(str(exc))
        return None, [("<syntax>", f"TOML syntax error at {where}: {message}")]
    except RecursionError:
        return None, [("<syntax>", "arrays or inline tables are nested too deeply to read "
                                   "(more than Python's recursion limit); a scenario needs a "
                                   "few levels")]
    except ValueError:   # an integer of more than 4300 digits
        found = _VERY_LONG_DIGITS.search(text)
        line = text.count("\n", 0, found.start()) + 1 if found else "?"
        return None, [("<syntax>", f"line {line}: an integer of more than 1000 digits: more "
                                   f"than fits 64 bits (at most {MAX_INTEGER_DIGITS} digits)")]
    bad = document_problems(doc)
    return (None, bad) if bad else (doc, [])
