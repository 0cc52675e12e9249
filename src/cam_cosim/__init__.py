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

import importlib

__all__ = [
    "load_scenario", "run", "run_scenario", "tune", "sweep", "build_fmus", "animate", "export_ssp",
    "export_container",
    "Scenario", "VariantOutcome", "RunReport", "TuneReport", "SweepReport",
    "CamCosimError", "InputError", "ScenarioError", "FmuFileError", "UsageError",
    "SimulationError", "Problem", "__version__",
]

#: Where each public name is defined, imported on first use (PEP 562): importing the
#: package, and so starting the command line, costs nothing of the API's imports (numpy,
#: fmpy, the engine, the tuner), which a command loads only when it runs.
_MODULE_OF = dict.fromkeys(["CamCosimError", "InputError", "ScenarioError", "FmuFileError",
                            "UsageError", "SimulationError", "Problem"], "errors")
_MODULE_OF["__version__"] = "version"


def __getattr__(name: str):
    if name not in __all__ and name != "api":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # importlib, not ``from . import``: that looks the name up here first, and so again.
    module = importlib.import_module(f"{__name__}.{_MODULE_OF.get(name, 'api')}")
    value = module if name == "api" else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
