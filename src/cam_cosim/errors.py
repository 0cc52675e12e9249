"""The one exception hierarchy of cam-cosim.

Every error the library raises on purpose derives from :class:`CamCosimError`. Each
concrete class also subclasses the closest standard exception, so that ``except ValueError``
(bad input) or ``except RuntimeError`` (a failed simulation) still works for callers who do
not know this package.

Two families:

* **Bad input** -- :class:`InputError` and its subclasses :class:`ScenarioError` (a scenario,
  a parameters file, an SSP package or a command-line override), :class:`FmuFileError` (an
  FMU archive that cannot be used) and :class:`UsageError` (a command-line argument or an
  API argument: an output folder, a scheduler address, settings that contradict a
  checkpoint), and its subclass :class:`CompilerError` (a ``$CC`` that cannot be run,
  fails or writes nothing; also a :class:`BuildError`). Each carries every
  :class:`Problem` found, not just the first. The command line exits with code 2.
* **A failed run** -- :class:`SimulationError` and its subclasses (:class:`FmuCallError`,
  :class:`NonFiniteOutputError`, :class:`InitializationError`), :class:`BuildError`,
  :class:`TuningSetupError`. The command line exits with code 1.

:class:`Interrupted` is no error: a SIGINT or SIGTERM (a ``KeyboardInterrupt``, so that
``except Exception`` never swallows it and a model failure is never confused with it); the
command line exits with 128 + the signal (130 for Ctrl-C).

:class:`OptimizerError` is a programming error of the optimizer API (bad bounds or options),
a :class:`ValueError` outside both families.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from .text import MAX_PROBLEMS, QUOTE_CHARS, clip, printable

__all__ = [
    "CamCosimError",
    "Problem",
    "InputError",
    "ScenarioError",
    "FmuFileError",
    "UsageError",
    "StateFileError",
    "BuildError",
    "CompilerError",
    "SimulationError",
    "FmuCallError",
    "NonFiniteOutputError",
    "InitializationError",
    "TuningSetupError",
    "OptimizerError",
    "Interrupted",
]


class CamCosimError(Exception):
    """Base class of every error raised by cam-cosim."""


@dataclass(frozen=True)
class Problem:
    """One problem found in an input.

    Attributes
    ----------
    file : str
        The file the problem is in (``"command line"`` for an argument).
    key : str
        The dotted key (``instances.ctrl1.parameters.k1``), an argument (``--out``) or
        ``"<syntax>"``.
    message : str
        What is wrong and what is expected.
    """

    file: str
    key: str
    message: str

    def __post_init__(self):
        # A message quotes a bounded piece of a value and no control characters: a 50 MB
        # value is not echoed, and a label cannot paint the terminal.
        for name in ("file", "key", "message"):
            text = str(getattr(self, name))
            limit = 3 * QUOTE_CHARS if name == "message" else QUOTE_CHARS
            object.__setattr__(self, name, printable(clip(text, limit)))

    def __str__(self) -> str:
        return f"{self.file}: {self.key}: {self.message}"


class InputError(CamCosimError, ValueError):
    """Bad input: carries every problem found.

    Parameters
    ----------
    problems : iterable of Problem
        All problems found; at least one.
    """

    #: What the input is, for the message header ("3 problems in scenario").
    what = "input"

    def __init__(self, problems: Iterable[Problem]):
        self.problems = list(problems)
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in {self.what}"
        shown = [f"  {p}" for p in self.problems[:MAX_PROBLEMS]]
        if n > MAX_PROBLEMS:
            shown.append(f"  ... and {n - MAX_PROBLEMS} more problems (the first "
                         f"{MAX_PROBLEMS} are listed)")
        super().__init__(head + ":\n" + "\n".join(shown))


class ScenarioError(InputError):
    """A scenario (or its parameters files, an SSP package, an override) is invalid."""

    what = "scenario"


class FmuFileError(InputError):
    """An FMU file cannot be used: unreadable, not an FMI 2.0 co-simulation FMU, or an
    archive with unsafe members (absolute paths, ``..``, symbolic links)."""

    what = "FMU file"


class UsageError(InputError):
    """A command-line or API argument is invalid (output folder, scheduler, settings)."""

    what = "arguments"

    def __init__(self, problems: Iterable[Problem]):
        problems = list(problems)
        if len(problems) == 1:
            # One argument: one line, no header.
            self.problems = problems
            CamCosimError.__init__(self, str(problems[0]))
        else:
            super().__init__(problems)

    @classmethod
    def single(cls, key: str, message: str, file: str = "command line") -> "UsageError":
        """A usage error with one problem."""
        return cls([Problem(file, key, message)])


class StateFileError(UsageError):
    """A file read back from a results folder (a checkpoint, a tuning's settings, a
    folder's marker, ``metrics.json``) is not what the product writes there: not a regular
    file, too large, not JSON, or not of its schema (:mod:`cam_cosim.state_files`)."""

    what = "state file"


class BuildError(CamCosimError, RuntimeError):
    """Building an FMU from its sources failed."""


class CompilerError(UsageError, BuildError):
    """The C compiler (``$CC``) cannot be run as given, fails, or writes nothing: a problem
    of the environment, so bad input (the command line exits 2), and a failed build."""


class SimulationError(CamCosimError, RuntimeError):
    """A co-simulation could not go on.

    Attributes
    ----------
    instance : str or None
        The instance at fault, if one is.
    time : float or None
        Simulation time (s) at which the fault was detected.
    """

    def __init__(self, message: str, instance: str | None = None, time: float | None = None):
        self.instance = instance
        self.time = time
        super().__init__(message)


class FmuCallError(SimulationError):
    """An FMI function returned a status worse than warning, or raised inside the FMU.

    Attributes
    ----------
    function : str
        FMI function name, e.g. ``"fmi2DoStep"``.
    status : int
        The FMI status code returned (2 discard, 3 error, 4 fatal, 5 pending).
    log : list of str
        Messages the FMU logged for this instance just before the failure (for a Python
        FMU, the text of the exception raised inside it).
    """

    STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

    def __init__(self, instance: str, function: str, status: int, time: float | None,
                 log: list[str] | None = None):
        self.function = function
        self.status = status
        # An FMU's log text is printed: bounded, no control characters.
        self.log = [printable(clip(line, 3 * QUOTE_CHARS)) for line in (log or [])]
        name = self.STATUS_NAMES.get(status, str(status))
        at = f" at t={time:.6g} s" if time is not None else ""
        msg = f"instance '{instance}': {function} returned {name}{at}"
        if self.log:
            msg += "\n    FMU log: " + "\n    FMU log: ".join(self.log[-5:])
        super().__init__(msg, instance=instance, time=time)


class NonFiniteOutputError(SimulationError):
    """An FMU produced a NaN or infinite output.

    Attributes
    ----------
    variable : str
        The variable name within the instance.
    value : float
        The offending value.
    """

    def __init__(self, instance: str, variable: str, value: float, time: float):
        self.variable = variable
        self.value = value
        super().__init__(
            f"instance '{instance}': output '{variable}' is {value!r} at t={time:.6g} s",
            instance=instance, time=time)


class InitializationError(SimulationError):
    """Initial values did not settle along the connections, or initialization failed."""


class TuningSetupError(CamCosimError, RuntimeError):
    """The system cannot be set up for tuning (in this process or in a worker).

    Raised instead of penalising every candidate when the fault is not the candidate's:
    e.g. an FMU that cannot be loaded or instantiated. Takes one message, so that it
    crosses process boundaries intact.
    """


class OptimizerError(CamCosimError, ValueError):
    """Invalid optimizer input: bounds, options, budget, evaluator output or resume state."""


class Interrupted(KeyboardInterrupt):
    """The user stopped the work: SIGINT (Ctrl-C) or SIGTERM (see :mod:`cam_cosim.interrupts`).

    Attributes
    ----------
    signum : int
        The signal number.
    result : object or None
        Set by :meth:`cam_cosim.engine.execution.Execution.run`: the rows recorded before the
        interrupt (a :class:`~cam_cosim.engine.execution.RunResult`).
    """

    def __init__(self, signum: int = 2):
        self.signum = int(signum)
        self.result = None
        super().__init__(f"interrupted by signal {self.signum}")
