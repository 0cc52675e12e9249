"""How long the command line takes to start: ``cam-cosim --version`` against ``import fmpy``.

Usage::

    python benchmarks/bench_startup.py [--pairs 15] [--src DIR] [--json PATH]

Runs, interleaved, ``--pairs`` times each (the machine is shared: interleaving keeps a slow
spell from favouring one command), each in a fresh interpreter:

* **fmpy**: ``python -c "import fmpy"``, the floor of any tool built on FMPy;
* **version**: ``cam-cosim --version`` (target: at most 2x fmpy);
* **help**: ``cam-cosim --help``;
* **run_help**: ``cam-cosim run --help``;
* **usage_error**: ``cam-cosim nosuchcommand`` (argparse's "invalid choice", exit 2);
* **check**: ``cam-cosim check scenarios/case_b.toml --fmus native`` (it reads the FMUs'
  model descriptions, so it pays for fmpy; FMUs from the build cache).

Prints, per command, the median wall time and the median CPU time (user + system of the
child), and the median of the per-pair ratios over fmpy (the pair's own fmpy run, the one
interleaved with it). ``--src DIR`` runs cam-cosim from another checkout's ``src`` (e.g.
``git archive`` of an older commit), for a before/after on the same machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _cam_cosim() -> list[str]:
    """The installed console script beside this interpreter (what a user runs), else the
    module."""
    script = Path(sys.executable).with_name("cam-cosim")
    if script.is_file():
        return [str(script)]
    found = shutil.which("cam-cosim")
    return [found] if found else [sys.executable, "-m", "cam_cosim.cli"]


def _commands() -> dict[str, list[str]]:
    cam = _cam_cosim()
    return {
        "fmpy": [sys.executable, "-c", "import fmpy"],
        "version": cam + ["--version"],
        "help": cam + ["--help"],
        "run_help": cam + ["run", "--help"],
        "usage_error": cam + ["nosuchcommand"],
        "check": cam + ["check", str(ROOT / "scenarios" / "case_b.toml"), "--fmus", "native"],
    }


#: The exit code each command must give (a failure is not timed as if it were a start).
EXPECTED = {"usage_error": 2}


def _timed(command: list[str], env: dict) -> tuple[float, float, subprocess.CompletedProcess]:
    """Wall and CPU seconds (user + system of the child) of one run of ``command``, and
    the run."""
    before = os.times()
    start = time.perf_counter()
    done = subprocess.run(command, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    after = os.times()
    return wall, (after.children_user - before.children_user
                  + after.children_system - before.children_system), done


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=15,
                        help="interleaved runs of each command (default 15)")
    parser.add_argument("--src", type=Path, metavar="DIR",
                        help="run cam-cosim from this src folder (default: as installed)")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    env = dict(os.environ)
    if args.src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(args.src.resolve())]
                                            + ([env["PYTHONPATH"]] if env.get("PYTHONPATH")
                                               else []))
    commands = _commands()
    figures = Figures("bench_startup")
    figures["pairs"] = args.pairs
    figures["source"] = str(args.src) if args.src is not None else "installed"
    wall: dict[str, list[float]] = {name: [] for name in commands}
    cpu: dict[str, list[float]] = {name: [] for name in commands}
    ratio: dict[str, list[float]] = {name: [] for name in commands if name != "fmpy"}
    for name, command in commands.items():   # warm the file cache and the FMU cache once
        _, _, done = _timed(command, env)
        if done.returncode != EXPECTED.get(name, 0):
            print(f"{name}: {' '.join(command)} exited {done.returncode}: {done.stderr[-500:]}")
            return 1
    for i in range(args.pairs):
        order = list(commands) if i % 2 == 0 else list(reversed(commands))
        pair: dict[str, float] = {}
        for name in order:
            w, c, _ = _timed(commands[name], env)
            wall[name].append(w)
            cpu[name].append(c)
            pair[name] = w
        for name in ratio:
            ratio[name].append(pair[name] / pair["fmpy"])
    print(f"start-up, median of {args.pairs} interleaved runs each "
          f"({figures['source']}; {os.cpu_count()} cores)")
    print(f"{'command':12s} {'wall':>9s} {'cpu':>9s} {'/ import fmpy':>14s}")
    for name in commands:
        w, c = statistics.median(wall[name]), statistics.median(cpu[name])
        figures[f"{name}.wall_s"] = round(w, 4)
        figures[f"{name}.cpu_s"] = round(c, 4)
        figures[f"{name}.wall_min_s"] = round(min(wall[name]), 4)
        shown = ""
        if name in ratio:
            r = statistics.median(ratio[name])
            figures[f"{name}.ratio_to_fmpy"] = round(r, 3)
            shown = f"{r:13.2f}x"
        print(f"{name:12s} {w:8.3f}s {c:8.3f}s {shown:>14s}")
    target = figures["version.ratio_to_fmpy"] <= 2.0
    figures["version.target_ratio"] = 2.0
    figures["version.target_met"] = target
    print(f"cam-cosim --version / import fmpy = {figures['version.ratio_to_fmpy']:.2f} "
          f"(target at most 2.0: {'met' if target else 'NOT met'})")
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
