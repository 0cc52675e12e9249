"""Progress of long commands: a bar on a terminal, a line per finished item elsewhere.

:func:`progress_bar` gives a :class:`tqdm.tqdm` bar when its stream (standard error) is a
terminal. Redirected to a file or a pipe, a bar would fill the log with ``\\r`` lines; there
the same calls print one plain line per finished item instead (:class:`LineProgress`), or
nothing at all for a bar over something that is not an item (``lines=False``: the
simulated time of a run). ``--no-progress`` turns both off. :func:`stages` is a bar over the
named steps of one piece of work (a container's export). ``CAM_COSIM_PROGRESS=always``
(or ``never``) decides instead of the terminal test, to see (or hide) the bars in a log.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from typing import Iterator, Sequence, TextIO

from tqdm import tqdm

__all__ = ["progress_bar", "stages", "Stages", "LineProgress", "NoProgress", "is_terminal",
           "FORCE_VARIABLE"]

#: The environment variable that forces the bars on (``always``) or off (``never``).
FORCE_VARIABLE = "CAM_COSIM_PROGRESS"


def is_terminal(stream: TextIO | None = None) -> bool:
    """True when ``stream`` (default ``sys.stderr``) is an interactive terminal, or when
    :data:`FORCE_VARIABLE` says ``always`` (``never``: False whatever the stream)."""
    forced = os.environ.get(FORCE_VARIABLE, "").strip().lower()
    if forced in ("always", "never"):
        return forced == "always"
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):   # closed, or no file at all
        return False


class NoProgress:
    """The progress calls, doing nothing."""

    n = 0

    def update(self, n: int = 1) -> None:
        self.n += n

    def set_postfix_str(self, text: str = "", refresh: bool = True) -> None:
        pass

    def set_description_str(self, text: str = "", refresh: bool = True) -> None:
        pass

    def reset(self, total: float | None = None) -> None:
        self.n = 0

    def write(self, text: str) -> None:
        print(text, file=sys.stderr)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LineProgress(NoProgress):
    """One line per finished item: ``desc: 3/7 variants``, with the item's postfix.

    Parameters
    ----------
    total : int or None
    desc : str
    unit : str
    stream : file, optional
        Default ``sys.stderr``.
    """

    def __init__(self, total: float | None, desc: str = "", unit: str = "it",
                 stream: TextIO | None = None):
        self.total, self.desc, self.unit = total, desc, unit
        self.stream = stream
        self.n = 0
        self._postfix = ""

    def set_postfix_str(self, text: str = "", refresh: bool = True) -> None:
        self._postfix = text

    def update(self, n: int = 1) -> None:
        self.n += n
        of = f"/{self.total:g}" if self.total is not None else ""
        tail = f" ({self._postfix})" if self._postfix else ""
        head = f"{self.desc}: " if self.desc else ""
        print(f"{head}{self.n:g}{of} {self.unit}{tail}", file=self.stream or sys.stderr,
              flush=True)

    def write(self, text: str) -> None:
        print(text, file=self.stream or sys.stderr, flush=True)


def progress_bar(total: float | None, desc: str = "", unit: str = "it", *,
                 enabled: bool = True, lines: bool = True, leave: bool = True,
                 position: int | None = None, stream: TextIO | None = None, **kwargs):
    """A progress bar on a terminal; elsewhere a line per item (or nothing).

    Parameters
    ----------
    total : float or None
        Items (or units) to do.
    desc, unit : str
        Shown before the count and after it.
    enabled : bool
        False (``--no-progress``): nothing at all.
    lines : bool
        Without a terminal: print a line per update (True) or nothing (False).
    leave : bool
        Keep the bar on screen when closed.
    position : int, optional
        The bar's line (for a bar under another).
    stream : file, optional
        Where bars and lines go (default ``sys.stderr``).
    **kwargs
        Passed to :class:`tqdm.tqdm` (``bar_format``, ``unit_scale``...).

    Returns
    -------
    tqdm.tqdm, LineProgress or NoProgress
    """
    if not enabled:
        return NoProgress()
    if not is_terminal(stream):
        return LineProgress(total, desc, unit, stream) if lines else NoProgress()
    return tqdm(total=total, desc=desc or None, unit=unit, leave=leave, position=position,
                file=stream or sys.stderr, dynamic_ncols=True, **kwargs)


class Stages:
    """A bar over the named stages of one piece of work: ``desc (assembly): 2/4 |██  |``.

    Use :func:`stages`; :meth:`start` begins a stage, the ones before it done.
    """

    def __init__(self, names: Sequence[str], bar, desc: str = ""):
        self.names, self.bar, self.desc = tuple(names), bar, desc

    def start(self, name: str) -> None:
        """Begin stage ``name`` (one of the names given): the bar counts those before it."""
        index = self.names.index(name)
        self.bar.set_description_str(f"{self.desc} ({name})" if self.desc else name,
                                     refresh=index <= self.bar.n)
        if index > self.bar.n:
            self.bar.update(index - self.bar.n)


@contextmanager
def stages(names: Sequence[str], desc: str, *, enabled: bool = True,
           stream: TextIO | None = None, **kwargs) -> Iterator[Stages]:
    """A bar over the named stages of one piece of work, on a terminal only (nothing
    elsewhere: the command's summary line says what was done).

    Parameters
    ----------
    names : sequence of str
        The stages, in order.
    desc : str
        Shown before the count.
    enabled : bool
        False (``--no-progress``): nothing.
    stream : file, optional
        Default ``sys.stderr``.
    **kwargs
        Passed to :class:`tqdm.tqdm` (``mininterval``...).

    Yields
    ------
    Stages
        ``start(name)`` at the beginning of each stage. The bar is left off the screen
        when the block ends, whether or not the work finished.
    """
    bar = progress_bar(len(names), desc, "stage", enabled=enabled, lines=False,
                       leave=False, stream=stream,
                       bar_format="{desc}: {n}/{total} |{bar}| [{elapsed}]", **kwargs)
    work = Stages(names, bar, desc)
    try:
        yield work
    finally:
        bar.close()
