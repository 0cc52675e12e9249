"""``cam-cosim margins``: every variant's loops measured, then the files written.

Every problem of every variant (no ``[margins]``, a plant without the injection input, a
point not reached, an injection that saturates) is collected first and raised together as
one :class:`~cam_cosim.errors.ScenarioError`, before anything is written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..errors import ScenarioError
from ..output.progress import progress_bar
from ..output.results_folder import ResultsFolder, default_out_dir
from ..safe_io import command_inputs
from .measure import check_margins_spec, measure_variant
from .results import margins_document, margins_table, write_margins

__all__ = ["run_margins", "check_scenario"]


def check_scenario(scenario, variants=None) -> list[str]:
    """The variants to measure; raises :class:`ScenarioError` with every problem of the
    ``[margins]`` table against them (before anything runs)."""
    system = scenario.system
    spec = system.margins
    source = str(system.source or system.name)
    names = list(variants or (spec.variants if spec is not None and spec.variants else
                              scenario.variants))
    names = [n for n in names if n in scenario.variants] or names
    problems = []
    for name in names:
        problems += check_margins_spec(scenario.variant(name), spec, source)
        if problems:
            break
    if problems:
        raise ScenarioError(problems)
    return names


def run_margins(scenario, out_dir=None, *, variants=None, plots: bool = True,
                progress: bool = True, echo: Callable[[str], None] = print,
                page: bool = True) -> dict:
    """Measure the margins of the scenario's variants and write them into ``out_dir``.

    Parameters
    ----------
    scenario : cam_cosim.scenario.resolve.Scenario
        Loaded with its variants.
    out_dir : path-like, optional
        Default ``results/<scenario>/margins_<time>/``.
    variants : sequence of str, optional
        The variants to measure (default: ``[margins] variants``, else every one).
    plots, progress : bool
    page : bool
        Write the folder's own ``report.html`` (not in a run's folder: its report shows
        the margins).
    echo : callable
        The table and the folder's name.

    Returns
    -------
    dict
        The contents of ``margins.json``.

    Raises
    ------
    ScenarioError
        With every problem found; nothing is written then.
    """
    system = scenario.system
    spec = system.margins
    source = str(system.source or system.name)
    names = check_scenario(scenario, variants)
    folder = ResultsFolder(out_dir if out_dir is not None
                           else default_out_dir(system.name, prefix="margins_"),
                           "margins", inputs=command_inputs(system))
    folder.check()   # a folder that is not this command's is refused before anything runs
    runs = len(names) * len(spec.points) * len(spec.joints) * 2
    bar = progress_bar(runs, "margins", "run", enabled=progress, lines=False)
    measured, problems = {}, []
    try:
        for name in names:
            got, found = measure_variant(scenario.variant(name), spec, variant=name,
                                         source=source,
                                         tick=lambda what: (bar.set_postfix_str(what),
                                                            bar.update(1)))
            measured[name] = got
            problems += found
    finally:
        bar.close()
    if problems:
        raise ScenarioError(problems)
    fmus = system.simulation.fmus
    document = margins_document(system.name, fmus, spec, measured, scenario.labels)
    echo(margins_table(document))
    _write(document, folder, plots, page, echo)
    return document


def _write(document: dict, folder: ResultsFolder, plots: bool, page: bool, echo) -> Path:
    """Write the measurement into its folder, held by its owner as every command's is."""
    with folder.held(clear=True) as out:
        write_margins(out, document, plots=plots, page=page)
    echo(f"margins written to {out}")
    return out
