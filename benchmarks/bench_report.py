"""What every benchmark shares: its figures, printed and written to ``--json PATH``.

A benchmark keeps each figure it prints in a :class:`Figures` (a flat mapping of dotted
names to numbers, booleans or strings), and :meth:`Figures.write` puts all of them in a
JSON file when ``--json`` is given, so that a program can check a result without parsing
the printed text.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
from pathlib import Path

__all__ = ["Figures", "add_json_argument", "ensure_importable"]


def ensure_importable() -> None:
    """Put the checkout's ``src`` on the path when cam_cosim is not installed."""
    import importlib.util

    if importlib.util.find_spec("cam_cosim") is None:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def add_json_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--json PATH`` to a benchmark's arguments."""
    parser.add_argument("--json", type=Path, metavar="PATH",
                        help="also write every figure printed to this JSON file")


class Figures:
    """The figures of one benchmark run, by dotted name."""

    def __init__(self, benchmark: str):
        self.values: dict[str, object] = {
            "benchmark": benchmark,
            "machine.cores": os.cpu_count(),
            "machine.python": platform.python_version(),
            "machine.load_before": round(os.getloadavg()[0], 2),
        }

    def __setitem__(self, name: str, value) -> None:
        if isinstance(value, float) and not math.isfinite(value):
            value = str(value)  # JSON has no inf/nan
        self.values[name] = value

    def __getitem__(self, name: str):
        return self.values[name]

    def write(self, path: Path | None) -> None:
        """Write the figures (and the load after the run) to ``path``, if given."""
        self.values["machine.load_after"] = round(os.getloadavg()[0], 2)
        if path is not None:
            Path(path).write_text(json.dumps(self.values, indent=2, sort_keys=True) + "\n")
            print(f"figures written to {path}")
