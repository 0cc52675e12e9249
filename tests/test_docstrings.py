"""Every public name of every cam_cosim module has a docstring, and every module an __all__."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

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


def test_readme_lists_every_module_once():
    """README's module table and the package agree (a new module is documented)."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    listed = re.findall(r"^  \| `([a-z_]+)/?` \|", readme, flags=re.M)
    modules = [m.name for m in pkgutil.iter_modules(cam_cosim.__path__)]
    assert sorted(listed) == sorted(modules), (set(listed) ^ set(modules))
