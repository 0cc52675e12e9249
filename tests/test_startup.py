"""The command line's start: it imports only what a command uses, and Ctrl-C (SIGTERM) at
any moment of ``main`` -- while its modules are imported too -- is exit 130 (143) and one
line, no traceback.

Each case runs in a fresh interpreter (what is imported is the point). The interrupts are
sent by the child to itself from an import hook, when a named module starts to be imported
inside ``main``: the same moment on a fast machine and a slow one. The time it takes is in
benchmarks/bench_startup.py, not here.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASE_B = ROOT / "scenarios" / "case_b.toml"

#: What a command that does not simulate must not pay for: the plots, the statistics, the
#: distributed scheduler and the tuner (with its sweeps).
HEAVY = ("matplotlib", "scipy", "dask", "distributed", "cam_cosim.tuning",
         "cam_cosim.engine.container", "cam_cosim.output.plots")

#: What a command's start must not pay for either: --version, --help and a usage error
#: need neither numpy, nor fmpy, nor the progress bars.
LIGHT_START = ("numpy", "fmpy", "pythonfmu", "tqdm")

_LOADED = r"""
import json, sys
{body}
print(json.dumps(sorted(sys.modules)), file=sys.__stdout__)
"""


def _loaded(body: str, env: dict | None = None) -> list[str]:
    """The modules loaded in a fresh interpreter after ``body``."""
    code = _LOADED.format(body=body)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def _heavy(modules: list[str], heavy=HEAVY) -> list[str]:
    return [m for m in modules if any(m == h or m.startswith(h + ".") for h in heavy)]


def _main(*args: str) -> str:
    """A body that runs ``main(args)``, --help's and usage errors' SystemExit included,
    its output silenced."""
    return ("import contextlib, io\n"
            "from cam_cosim.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()), "
            "contextlib.redirect_stderr(io.StringIO()):\n"
            "    try:\n"
            f"        main({list(args)!r})\n"
            "    except SystemExit:\n"
            "        pass\n")


def test_importing_the_command_line_loads_nothing_heavy():
    modules = _loaded("import cam_cosim.cli")
    # Not even numpy or fmpy: the package and the API load their heavy half on first use.
    assert not _heavy(modules, HEAVY + LIGHT_START), _heavy(modules, HEAVY + LIGHT_START)


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["run", "--help"],
                                  ["tune", "--help"], ["nosuchcommand"], []])
def test_help_version_and_a_usage_error_load_nothing_heavy(args):
    modules = _loaded(_main(*args))
    assert not _heavy(modules, HEAVY + LIGHT_START), _heavy(modules, HEAVY + LIGHT_START)


def test_the_public_api_still_imports_as_before():
    modules = _loaded("import cam_cosim\n"
                      "from cam_cosim import load_scenario, run, tune, sweep, Scenario, "
                      "InputError, __version__\n"
                      "assert callable(tune) and callable(sweep) and Scenario\n"
                      "import cam_cosim.api\n"
                      "assert cam_cosim.api.TuneSpec().population == "
                      "cam_cosim.api.TUNE_DEFAULTS['population']\n")
    assert "cam_cosim.tuning.tuning" in modules and "numpy" in modules   # loaded when asked


@pytest.mark.integration   # check reads the FMUs (built once into the session's cache)
def test_check_loads_nothing_it_does_not_use(cli_cache):
    modules = _loaded(_main("check", str(CASE_B)), env=dict(os.environ))
    assert "cam_cosim.scenario.resolve" in modules      # it did check
    assert not _heavy(modules), _heavy(modules)


@pytest.mark.integration   # runs Case B on the native FMUs (built once into the cache)
def test_run_without_plots_loads_no_plotting(tmp_path, cli_cache):
    modules = _loaded(_main("run", str(CASE_B), "--fmus", "native", "--no-plots",
                            "--no-progress", "--out", str(tmp_path / "out")),
                      env=dict(os.environ))
    assert (tmp_path / "out" / "report.html").is_file()   # it did run, and report
    assert not _heavy(modules), _heavy(modules)


# --------------------------------------------------------------------------- interrupts

needs_signals = pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix",
                                   reason="needs POSIX signals")

#: The child: a hook that sends the signal when MODULE starts to be imported, then main.
_TRIP = r"""
import importlib.abc, os, signal, sys

module, sig, args = sys.argv[1], getattr(signal, sys.argv[2]), sys.argv[3:]


class Trip(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == module:
            sys.meta_path.remove(self)
            print(f"sending {sig.name} as {name} is imported", file=sys.stdout, flush=True)
            os.kill(os.getpid(), sig)
        return None


from cam_cosim.cli import main

assert module not in sys.modules, f"{module} is imported before main"
sys.meta_path.insert(0, Trip())
sys.exit(main(args))
"""


def _interrupted_while_importing(module: str, args: list[str], tmp_path: Path,
                                 sig: str = "SIGINT", env: dict | None = None):
    env = dict(os.environ if env is None else env)
    env.setdefault("CAM_COSIM_CACHE", str(tmp_path / "cache"))   # nothing built before
    done = subprocess.run([sys.executable, "-c", _TRIP, module, sig, *args],
                          capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert f"sending {sig} as {module} is imported" in done.stdout, (done.stdout, done.stderr)
    return done


@needs_signals
@pytest.mark.parametrize("module,args", [
    ("cam_cosim.version", ["--version"]),                       # argparse's action
    ("numpy", ["check", str(CASE_B)]),                          # the first heavy import
    ("fmpy", ["check", str(CASE_B)]),
    ("cam_cosim.scenario.resolve", ["check", str(CASE_B)]),
    ("numpy", [str(CASE_B), "--fmus", "native", "--no-plots"]),  # the short form of run
    ("cam_cosim.tuning.tuning_store", ["tune", str(CASE_B)]),
])
def test_ctrl_c_while_a_command_imports_its_modules_is_exit_130_in_one_line(
        module, args, tmp_path):
    done = _interrupted_while_importing(module, args, tmp_path)
    assert done.returncode == 130, done.stderr
    assert done.stderr == "interrupted\n", done.stderr
    assert not list(tmp_path.glob("results")), "nothing written"


@needs_signals
def test_sigterm_while_a_command_imports_its_modules_is_exit_143(tmp_path):
    done = _interrupted_while_importing("fmpy", ["check", str(CASE_B)], tmp_path, "SIGTERM")
    assert done.returncode == 143 and done.stderr == "interrupted\n", done.stderr


@needs_signals
@pytest.mark.integration   # the run's FMUs, from the session's cache
def test_ctrl_c_while_a_run_imports_its_engine_is_exit_130(tmp_path, cli_cache):
    done = _interrupted_while_importing(
        "cam_cosim.engine.runner", ["run", str(CASE_B), "--variant", "pid", "--stop", "1.2",
                                    "--no-plots", "--out", str(tmp_path / "out")],
        tmp_path, env=dict(os.environ))
    assert done.returncode == 130 and done.stderr.splitlines()[-1] == "interrupted", \
        done.stderr
    assert "Traceback" not in done.stderr


@needs_signals
def test_a_second_signal_while_the_first_is_said_is_only_recorded(tmp_path):
    """Once the command is saying "interrupted", later signals are only recorded."""
    code = ("import os, signal, sys\n"
            "from cam_cosim import interrupts\n"
            "def body():\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "def say(line):\n"
            "    os.kill(os.getpid(), signal.SIGTERM)   # while the line is printed\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "    print(line, file=sys.stderr)\n"
            "sys.exit(interrupts.command(body, say))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 130 and done.stderr == "interrupted\n", done.stderr
