"""cam-cosim: FMI 2.0 co-simulation of a cable-driven aerial manipulator.

The public API (see :mod:`cam_cosim.api` for an example):

* :func:`load_scenario` -- read a scenario file and check it against its FMUs;
* :func:`run` -- run one variant and get its recorded data and metrics;
* :func:`run_scenario` -- run every variant and write the results folder;
* :func:`tune` -- tune the ``[tune]`` parameters with ISSA, SSA or ABC;
* :func:`sweep` -- run every variant at every point of ``[sweep]`` (grid, Monte Carlo);
* :func:`build_fmus` -- build the built-in FMUs;
* :func:`animate` -- draw a run's vehicle and arm as a GIF or MP4;
* :func:`export_ssp` -- write one variant as an SSP 1.0 package (``run`` reads ``.ssp``);
* :func:`export_container` -- write one variant as one co-simulation FMU holding every FMU.

Errors are in :mod:`cam_cosim.errors` (re-exported here): :class:`InputError` for bad input
(its subclasses :class:`ScenarioError`, :class:`FmuFileError`, :class:`UsageError`),
:class:`SimulationError` for a failed run.
"""

from .api import (RunReport, Scenario, SweepReport, TuneReport, VariantOutcome, animate,
                  build_fmus, export_container, export_ssp, load_scenario, run, run_scenario,
                  sweep, tune)
from .errors import (CamCosimError, FmuFileError, InputError, Problem, ScenarioError,
                     SimulationError, UsageError)
from .version import __version__

__all__ = [
    "load_scenario", "run", "run_scenario", "tune", "sweep", "build_fmus", "animate", "export_ssp",
    "export_container",
    "Scenario", "VariantOutcome", "RunReport", "TuneReport", "SweepReport",
    "CamCosimError", "InputError", "ScenarioError", "FmuFileError", "UsageError",
    "SimulationError", "Problem", "__version__",
]
