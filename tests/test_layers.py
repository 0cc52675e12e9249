"""The house drawn from its imports: layers one above the other, no arrow up, no circle.

The subpackages of ``cam_cosim`` are layers (docs/extending.md draws them): a module may
import from its own layer and from the layers below it, never from one above. The FMU side
(``cam_cosim_fmus``, everything bundled into an FMU) imports nothing of the importer. An
import inside a function is there only for an optional or heavy dependency, and says so.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

import import_graph

ROOT = Path(__file__).resolve().parents[1]

#: The layers, from the bottom: a module's layer is the first entry its name starts with.
LAYERS = (
    ("cam_cosim_fmus",),
    ("cam_cosim.text", "cam_cosim.errors", "cam_cosim.safe_io", "cam_cosim.interrupts",
     "cam_cosim.state_files",
     "cam_cosim.version"),
    ("cam_cosim.fmi",),
    ("cam_cosim.scenario",),
    ("cam_cosim.output",),
    ("cam_cosim.engine",),
    ("cam_cosim.margins",),
    ("cam_cosim.tuning",),
    ("cam_cosim.api",),
    ("cam_cosim.cli",),
)

#: The imports allowed inside a function: optional or heavy dependencies, each with a
#: comment there saying so. The API (and so the command line) imports its heavy half when
#: a function needs it, so that ``--version``, ``--help`` and ``check`` start at once
#: (tests/test_startup.py); its re-exported names come the same way (``api._ELSEWHERE``).
FUNCTION_IMPORTS = {
    "cam_cosim.api": {".engine.container", ".engine.execution", ".engine.runner",
                      ".fmi.fmu_build", ".fmi.fmu_files", ".fmi.native_interface",
                      ".output.progress", ".output.results", ".output.results_folder",
                      ".scenario.parse",
                      ".scenario.toml_writer", ".tuning.sweeps", ".tuning.tuning_store",
                      "fmpy.validation"},
    "cam_cosim.cli": {".version"},
    "cam_cosim.output.results": {".plots"},
    "cam_cosim.output.report": {".live_plots", ".plots"},
    "cam_cosim.engine.evaluators": {"distributed"},
    "cam_cosim.margins.response": {"control", "scipy"},
    "cam_cosim.engine.container": {"fmu_manipulation_toolbox.assembly",
                                   "fmu_manipulation_toolbox.container",
                                   "fmu_manipulation_toolbox.operations"},
}


def _layer(module: str) -> int:
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return i
    raise AssertionError(f"{module} is in no layer of LAYERS")


@pytest.fixture(scope="module")
def house():
    return import_graph.measure(ROOT)


def test_no_import_goes_up_a_layer_and_none_closes_a_circle(house):
    up = [f"{i.importer} -> {i.imported} (line {i.line})" for i in house.imports
          if _layer(i.imported) > _layer(i.importer)]
    assert not up, "imports up a layer:\n" + "\n".join(up)
    assert house.cycles == []


def test_the_fmu_side_imports_nothing_of_the_importer(house):
    assert not [i for i in house.imports if i.importer.startswith("cam_cosim_fmus")
                and not i.imported.startswith("cam_cosim_fmus")]


def test_the_command_line_is_a_thin_layer_over_the_api(house):
    used = {i.imported for i in house.imports if i.importer == "cam_cosim.cli"}
    assert used <= {"cam_cosim.api", "cam_cosim.errors", "cam_cosim.interrupts",
                    "cam_cosim.version"}, used


def test_imports_inside_functions_are_only_optional_or_heavy_ones(house):
    modules = import_graph.project_modules(ROOT)
    found = {m: {name for _, name in v} for m, v in house.imports_inside_functions.items()}
    assert found == FUNCTION_IMPORTS
    for module in found:
        lines = modules[module].read_text().splitlines()
        for line, _ in house.imports_inside_functions[module]:
            said = "\n".join(lines[max(0, line - 4):line])
            assert "#" in said, f"{module}:{line}: an import inside a function, with no comment"


def test_the_api_names_it_imports_on_first_use_are_below_it():
    import cam_cosim
    from cam_cosim import api

    for name, (module, attr) in api._ELSEWHERE.items():
        assert name in api.__all__, name
        assert _layer(f"cam_cosim.{module}") < _layer("cam_cosim.api"), name
        assert getattr(api, name) is getattr(importlib.import_module(f"cam_cosim.{module}"),
                                             attr)
    for name in cam_cosim.__all__:
        assert getattr(cam_cosim, name) is not None, name
