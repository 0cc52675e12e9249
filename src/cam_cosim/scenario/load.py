"""Load a scenario: read it and check it against its FMUs, in one pass.

:func:`load_scenario` is what ``run``, ``check``, ``tune``, ``sweep`` and ``export`` call:
:func:`cam_cosim.scenario.parse.parse_scenario` reads the file (and the files it extends),
:func:`cam_cosim.scenario.resolve.resolve_scenario` checks every system it describes
against the FMUs, and the problems of both are reported together, so a file with a bad
step and an unknown parameter hears of both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..errors import ScenarioError
from ..fmi.fmu_build import ensure_built
from .parse import parse_scenario
from .resolve import Scenario, resolve_scenario
from .ssp import ssp_problems

__all__ = ["load_scenario"]


def load_scenario(path, overrides: Iterable[str] | Mapping[str, Any] = (),
                  stop: float | None = None, *, variants: Sequence[str] | None = None,
                  strict: bool = False, run: bool = True, tuning: bool | None = False,
                  build: Callable[[str], Path] | None = ensure_built,
                  fmus: str | None = None) -> Scenario:
    """Read a scenario and resolve it against its FMUs: the one validation pass.

    Parameters
    ----------
    path, overrides, stop
        As for :func:`parse_scenario`.
    variants : sequence of str, optional
        Resolve only these ``[compare]`` variants (default all).
    strict : bool
        Unconnected inputs are errors, not warnings.
    run : bool
        Resolve the variants that ``run`` runs.
    tuning : bool or None
        Resolve the system ``[tune]`` tunes, with the tuning checks (None: if the scenario
        has a ``[tune]`` table, as ``cam-cosim check`` does).
    build : callable, optional
        Builds built-in FMUs (default :func:`cam_cosim.fmi.fmu_build.ensure_built`).
    fmus : str, optional
        The set of built-in FMUs, ``"pythonfmu"`` or ``"native"``, replacing the
        scenario's ``[simulation] fmus`` (as ``--fmus`` does).

    Returns
    -------
    Scenario
        The description and its resolved systems.

    Raises
    ------
    ScenarioError
        With every problem of the file and of every system resolved, together.
    UsageError
        If a variant named in ``variants`` does not exist.
    """
    parsed = parse_scenario(path, overrides, stop, build=None, fmus=fmus)
    try:
        return resolve_scenario(parsed.system, select=variants, run=run, tuning=tuning,
                                strict=strict, problems=parsed.problems,
                                incomplete=parsed.incomplete, failed=parsed.failed,
                                build=build)
    except ScenarioError as exc:
        if parsed.ssp_keys is None:
            raise
        # Name an SSP's problems by its elements, not by the scenario keys they became.
        raise ScenarioError(ssp_problems(exc.problems, str(path), parsed.ssp_keys)) from None
