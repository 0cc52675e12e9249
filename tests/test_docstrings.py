"""Every public name of every cam_cosim module has a docstring, and every module an __all__."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import cam_cosim
import cam_cosim_fmus.models

#: Every module of cam_cosim (in its layer subpackages), the FMU-side base classes and the
#: pure models they bundle.
MODULES = sorted(
    [m.name for m in pkgutil.walk_packages(cam_cosim.__path__, "cam_cosim.") if not m.ispkg]
    + ["cam_cosim_fmus.fmu_base"]
    + [f"cam_cosim_fmus.models.{m.name}"
       for m in pkgutil.iter_modules(cam_cosim_fmus.models.__path__)])


@pytest.mark.parametrize("name", MODULES)
def test_module_documents_its_public_api(name):
    module = importlib.import_module(name)
    assert module.__doc__ and module.__doc__.strip(), f"{name} has no module docstring"
    public = getattr(module, "__all__", None)
    assert public is not None, f"{name} has no __all__"
    missing = []
    for attr in public:
        obj = getattr(module, attr)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            if not (obj.__doc__ and obj.__doc__.strip()):
                missing.append(attr)
    assert not missing, f"{name}: no docstring for {missing}"


@pytest.mark.parametrize("name", MODULES + ["cam_cosim_fmus"])
def test_module_openings_say_in_a_few_lines_what_the_module_is_for(name):
    """The first paragraph of a module docstring is at most five lines, the whole at most
    sixty (derivations belong in docs/)."""
    doc = importlib.import_module(name).__doc__.strip()
    assert len(doc.split("\n\n")[0].splitlines()) <= 5, name
    assert len(doc.splitlines()) <= 60, name


def _readme() -> str:
    return (Path(__file__).resolve().parents[1] / "README.md").read_text()


def _section(text: str, title: str) -> str:
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def test_readme_lists_every_module_once():
    """README's module map and the package agree (a new module is documented)."""
    listed = re.findall(r"^\| `((?:[a-z_]+/)*[a-z_]+)` \|", _section(_readme(), "Module map"),
                        flags=re.M)
    modules = [m.name.removeprefix("cam_cosim.").replace(".", "/")
               for m in pkgutil.walk_packages(cam_cosim.__path__, "cam_cosim.") if not m.ispkg]
    assert sorted(listed) == sorted(modules), (set(listed) ^ set(modules))


def _expanded(name: str) -> set[str]:
    """A name with ``{a,b}`` alternatives (a family of files in one row) as its names."""
    match = re.search(r"\{([^{}]*)\}", name)
    if match is None:
        return {name}
    return set().union(*(_expanded(name[:match.start()] + alt + name[match.end():])
                         for alt in match.group(1).split(",")))


def test_readme_lists_every_shipped_scenario():
    """README's scenario table names every scenario of scenarios/ (gains/ aside)."""
    table = _section(_readme(), "Shipped scenarios")
    listed = set()
    for name in re.findall(r"`((?:[a-z]+/)?[a-z0-9_{},]+\.toml)`", table):
        listed |= _expanded(name)
    root = Path(__file__).resolve().parents[1] / "scenarios"
    shipped = {p.relative_to(root).as_posix() for p in root.rglob("*.toml")
               if "gains" not in p.parts}
    assert shipped <= listed, shipped - listed


def test_readme_lists_every_built_in_fmu():
    from cam_cosim.fmi.fmu_catalog import BUILTIN_FMUS

    listed = re.findall(r"^\| `([a-z_]+)` \|", _section(_readme(), "Built-in FMUs"), flags=re.M)
    assert sorted(listed) == sorted(BUILTIN_FMUS)


def test_no_readme_paragraph_is_longer_than_five_lines():
    long = []
    in_code = False
    block: list[str] = []
    for line in _readme().splitlines() + [""]:
        if line.startswith("```"):
            in_code = not in_code
            continue
        if in_code or line.startswith(("|", "#", "<!--", "![")):
            line = ""
        if line.startswith("- "):   # a list item is a paragraph of its own
            if len(block) > 5:
                long.append(block[0])
            block = []
        if line.strip():
            block.append(line)
        else:
            if len(block) > 5:
                long.append(block[0])
            block = []
    assert not long, long
