"""Text we print: bounded in length and free of terminal control characters.

Anything a user or an FMU wrote may end up in a message (a label, a name, a value, an FMU's
log line). :func:`printable` escapes control characters (ESC, BEL, a newline inside a
label: ``\\x1b``, ``\\x07``, ``\\n``) so that a scenario can neither paint the terminal nor
forge an ``error:`` line; :func:`clip` keeps the first :data:`QUOTE_CHARS` characters of a
long text and says how long it was (``…(52428800 characters)``).
"""

from __future__ import annotations

import difflib
import re
from typing import Iterable

__all__ = ["printable", "clip", "describe", "did_you_mean", "QUOTE_CHARS", "MAX_PROBLEMS"]

#: Characters of a value quoted in a message.
QUOTE_CHARS = 200
#: Problems listed in one message; the rest are counted.
MAX_PROBLEMS = 200

_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029]")
_CONTROL_ALL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _escape(match: re.Match) -> str:
    c = match.group()
    return {"\n": "\\n", "\r": "\\r", "\t": "\\t"}.get(c, f"\\x{ord(c):02x}" if ord(c) < 256
                                                   else f"\\u{ord(c):04x}")


def printable(text: object, newlines: bool = False) -> str:
    """``text`` with control characters escaped (newlines kept when ``newlines``)."""
    s = str(text)
    return (_CONTROL if newlines else _CONTROL_ALL).sub(_escape, s)


def clip(text: object, limit: int = QUOTE_CHARS) -> str:
    """At most ``limit`` characters of ``text``, then ``…(N characters)``."""
    s = str(text)
    return s if len(s) <= limit else f"{s[:limit]}…({len(s)} characters)"


def describe(value: object) -> str:
    """What a TOML value is, for a message: ``"integer 3"``, ``"string 'x'"``, ``"a table"``."""
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, int):
        return f"integer {value}"
    if isinstance(value, float):
        return f"float {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__  # dates and times, which TOML also has


def did_you_mean(name: str, candidates: Iterable[str], n: int = 1) -> str:
    """``" (did you mean 'pid'?)"``: the closest of ``candidates`` to ``name``, matched
    without regard to case (``PID`` finds ``pid``), or ``""`` when none is close.

    Parameters
    ----------
    name : str
        What the user wrote.
    candidates : iterable of str
        What is there.
    n : int
        How many to suggest at most.
    """
    by_lower: dict[str, str] = {}
    for c in candidates:
        by_lower.setdefault(str(c).lower(), str(c))
    key = str(name).lower()
    close = [by_lower[key]] if key in by_lower else [
        by_lower[c] for c in difflib.get_close_matches(key, list(by_lower), n=n)]
    if not close:
        return ""
    return f" (did you mean {', '.join(repr(c) for c in close[:n])}?)"
