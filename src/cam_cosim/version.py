"""The version of cam-cosim, as installed (``pyproject.toml`` gives it).

A module of its own so that what records the version (tuning provenance, reports, the
container FMU) imports it without importing the package and its public API.
"""

from importlib import metadata as _metadata

__all__ = ["__version__"]

try:
    __version__ = _metadata.version("cam-cosim")
except _metadata.PackageNotFoundError:   # pragma: no cover - a source tree not installed
    __version__ = "0+unknown"
