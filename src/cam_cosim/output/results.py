"""Results on disk: CSV files, the results folder of a run, output folders.

A run writes, to ``results/<scenario>/<timestamp>/`` or to a chosen folder:

* ``<variant>.csv``: the recorded variables, ``time`` first (an incomplete run is marked);
* ``metrics.json``: per variant and error signal, RMSE, MAE, ITAE, overshoot, settling time,
  and peak torque per torque signal, computed over the ``[metrics]`` window, with the
  variant's status (``complete``, or ``failed`` with the error and its time) and its CSV
  (``csv``: the file name, or null with ``csv_error`` when it could not be written);
* ``scenario.resolved.toml``: the scenario as resolved (built-in FMUs, overrides, stop
  time), which ``cam-cosim run`` accepts to reproduce the run;
* ``resolved/<variant>.toml``: each variant's own system, complete on its own (its slots
  applied to ``[instances]``, no ``[compare]``, ``[tune]`` or ``[sweep]``), to rebuild or
  export one variant;
* ``plots/*.png``: angles against the reference, tracking errors and torques; a failed
  variant is marked in the legends;
* ``report.html``: all of it on one self-contained page (:mod:`cam_cosim.output.report`).

CSV files (:func:`write_csv`) have a header line of field names and one line per row, values
written with Python's shortest round-trip ``repr``. An incomplete result is marked by a first
line ``# incomplete: <error>``; :func:`read_csv` understands that line.

A run's folder has one owner (:class:`cam_cosim.output.results_folder.ResultsFolder`): it
creates, checks, locks and marks the folder, refuses one of another kind or holding files
no run wrote, and removes the earlier run's files (only those) before a new run starts: the
folder never mixes two runs. Its
:func:`~cam_cosim.output.results_folder.prepare_out_dir` makes a plain output folder too
(``fmus --out``).

Every file is written to a temporary name and renamed into place: a reader sees the whole
file or none. A CSV that cannot be written (no space left, a read-only filesystem, no
permission) is absent and marked in ``metrics.json`` and the report, which are still
written (:attr:`RunReport.write_errors`, exit 1); any other write that fails stops with a
:class:`~cam_cosim.errors.SimulationError` naming the file (exit 1), the files written
before it complete.
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..errors import SimulationError
from ..safe_io import make_folder, write_file
from ..scenario.system import System
from ..scenario.toml_writer import dump_scenario
from ..version import __version__
from .csv_files import INCOMPLETE_PREFIX, read_csv, write_csv
from .metrics import compute_metrics, format_table
from .report import RESOLVED_FILE, write_report

__all__ = [
    "VariantOutcome", "RunReport", "write_csv", "read_csv", "INCOMPLETE_PREFIX",
    "write_results", "failure_label", "run_outcome", "run_stamp",
]


@dataclass
class VariantOutcome:
    """What one variant's run produced.

    Attributes
    ----------
    name, label : str
        The variant's name (its CSV file) and its label (tables, legends).
    data : numpy.ndarray
        The recorded rows, ``time`` first.
    complete : bool
        Whether the run reached its stop time.
    error : SimulationError or None
        What stopped it early.
    wall_time : float
        Wall-clock duration (s).
    metrics : dict
        :func:`cam_cosim.output.metrics.compute_metrics` of the recorded rows.
    csv : Path or None
        The CSV file, once written.
    interrupted : bool
        The run was stopped by Ctrl-C or SIGTERM (not a failure).
    csv_error : SimulationError or None
        Why the CSV could not be written (the disk full...): it is absent, and
        ``metrics.json`` says so.
    """

    name: str
    label: str
    data: np.ndarray
    complete: bool
    error: Exception | None
    wall_time: float
    metrics: dict
    csv: Path | None = None
    interrupted: bool = False
    csv_error: Exception | None = None

    @property
    def status(self) -> str:
        """``complete``, ``failed`` or ``interrupted``."""
        if self.complete:
            return "complete"
        return "interrupted" if self.interrupted else "failed"

    @property
    def display_label(self) -> str:
        """The label, marked ``(FAILED at t = ... s)`` (or ``(INTERRUPTED at t = ... s)``)
        when the run did not complete."""
        if self.complete:
            return self.label
        mark = failure_label(self.error)
        return f"{self.label} {mark.replace('FAILED', 'INTERRUPTED') if self.interrupted else mark}"


@dataclass
class RunReport:
    """All variants of a run and where their files are."""

    out_dir: Path | None
    outcomes: list[VariantOutcome] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)
    html: Path | None = None

    @property
    def failed(self) -> bool:
        """True when any variant stopped before its stop time, or a file of it could not
        be written."""
        return any(not o.complete for o in self.outcomes) or bool(self.write_errors)

    @property
    def write_errors(self) -> list[Exception]:
        """The result files that could not be written (each variant's CSV)."""
        return [o.csv_error for o in self.outcomes if o.csv_error is not None]


def failure_label(error) -> str:
    """``(FAILED at t = 1.2 s)``, or ``(FAILED)`` when the time is unknown."""
    t = getattr(error, "time", None)
    return f"(FAILED at t = {t:.6g} s)" if t is not None else "(FAILED)"


def run_stamp() -> dict:
    """When a run, sweep or tuning finished (UTC, ISO 8601) and with which cam-cosim:
    ``{"finished_utc": ..., "cam_cosim_version": ...}``, for its files and its report."""
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return {"finished_utc": now, "cam_cosim_version": __version__}


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


def write_results(system: System, outcomes: Sequence[VariantOutcome], out_dir: Path,
                  plots: bool = True, echo: Callable[[str], None] = print,
                  interrupted: bool = False) -> RunReport:
    """Write every result file of a run into ``out_dir`` (already prepared).

    Parameters
    ----------
    system : System
        The scenario (for its name, metrics and the resolved scenario file).
    outcomes : sequence of VariantOutcome
        One per variant run.
    out_dir : Path
        The results folder.
    plots : bool
        Write PNG plots.
    echo : callable
        Where the metrics table and the folder name go.
    interrupted : bool
        The run was interrupted: ``metrics.json`` says so (the variants not run are not in
        it).

    Returns
    -------
    RunReport
    """
    out_dir = Path(out_dir)
    write_file(out_dir / RESOLVED_FILE, dump_scenario(system))
    make_folder(out_dir / "resolved")
    for o in outcomes:
        own = system.with_variant(o.name) if o.name in system.variants else system
        own = replace(own, variants={}, tune=None, sweep=None)
        write_file(out_dir / "resolved" / f"{o.name}.toml", dump_scenario(own))
    report = RunReport(out_dir=out_dir, outcomes=list(outcomes))
    for o in report.outcomes:
        try:
            write_csv(out_dir / f"{o.name}.csv", o.data, complete=o.complete, error=o.error)
            o.csv, o.csv_error = out_dir / f"{o.name}.csv", None
        except SimulationError as exc:   # absent, and marked: the rest is still written
            o.csv, o.csv_error = None, exc
    summary = {
        o.name: {"label": o.label, "complete": o.complete,
                 "status": o.status,
                 "error": None if o.error is None else str(o.error),
                 "failed_at_s": getattr(o.error, "time", None),
                 "wall_time_s": o.wall_time, "metrics": o.metrics,
                 "csv": None if o.csv is None else o.csv.name,
                 "csv_error": None if o.csv_error is None else str(o.csv_error)}
        for o in report.outcomes
    }
    summary_doc = {"scenario": system.name, "window_s": system.metrics.window,
                   "unit": system.metrics.unit_label, **run_stamp(), "variants": summary}
    if interrupted:
        summary_doc["interrupted"] = True
    write_file(out_dir / "metrics.json", json.dumps(summary_doc, indent=2, default=_jsonable))
    shown = [o for o in report.outcomes if o.metrics]
    if shown:
        echo(format_table({o.name: o.metrics for o in shown},
                          labels={o.name: o.display_label for o in shown},
                          flags={o.name: o.status.upper() for o in shown if not o.complete}))
    figures = []
    if plots:
        # matplotlib (under plots): heavy, loaded only when figures are drawn (run
        # --no-plots loads none of it).
        from .plots import figure_specs, write_figures
        omitted: list = []
        figures = figure_specs({o.name: o.data for o in report.outcomes if len(o.data)},
                               system.metrics,
                               labels={o.name: o.display_label for o in report.outcomes},
                               plots=system.plots,
                               captions=system.paper.captions() if system.paper else None,
                               omitted=omitted)
        report.plots = write_figures(figures, out_dir / "plots", omitted)
    # The report's zoomable plots draw the figures just drawn (not read back from the CSVs).
    report.html = write_report(out_dir, system, figures=figures)
    echo(f"results in {out_dir} (open {report.html.name})")
    return report


def run_outcome(name: str, label: str, result, metrics_spec,
                interrupted: bool = False) -> VariantOutcome:
    """A :class:`VariantOutcome` from an :class:`~cam_cosim.engine.execution.RunResult`
    (``interrupted``: the rows recorded before Ctrl-C or SIGTERM)."""
    metrics = compute_metrics(result.data, metrics_spec) if len(result.data) else {}
    error = result.error
    if interrupted:
        t = float(result.data["time"][-1]) if len(result.data) else None
        at = f" at t={t:.6g} s" if t is not None else ""
        error = SimulationError(f"interrupted{at} (Ctrl-C or SIGTERM)", time=t)
    elif not result.complete and error is None:
        error = SimulationError(f"stopped at t={result.stopped_at!r} s", time=result.stopped_at)
    return VariantOutcome(name, label, result.data, result.complete, error,
                          result.wall_time, metrics, interrupted=interrupted)
