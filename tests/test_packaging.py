"""A non-editable install holds every module and every C source: pyproject.toml lists every
package of src/cam_cosim and fmus/, and its package data every C file beside them (the
tests run on an editable install, which would not notice a package left out)."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _folder(package: str) -> Path:
    top, _, rest = package.partition(".")
    base = ROOT / SETUP["package-dir"].get(top, Path(SETUP["package-dir"][""]) / top)
    return base.joinpath(*rest.split(".")) if rest else base


def test_every_package_is_listed():
    found = set()
    for top, folder in (("cam_cosim", ROOT / "src" / "cam_cosim"),
                        ("cam_cosim_fmus", ROOT / "fmus")):
        for init in folder.rglob("__init__.py"):
            parts = init.parent.relative_to(folder).parts
            found.add(".".join((top,) + parts))
    assert set(SETUP["packages"]) == found


def test_every_c_source_is_package_data():
    data = SETUP["package-data"]
    missing = []
    for package in SETUP["packages"]:
        folder = _folder(package)
        listed = data.get(package, [])
        for path in folder.rglob("*"):
            if path.suffix not in (".c", ".h"):
                continue
            owner = ".".join([package] + list(path.parent.relative_to(folder).parts))
            if owner in SETUP["packages"] and owner != package:
                continue   # the subpackage's own data
            rel = path.relative_to(folder).as_posix()
            if not any(fnmatch.fnmatch(rel, pattern) for pattern in listed):
                missing.append(f"{package}: {rel}")
    assert not missing, missing
