"""The scenario format in one table: every key, its type, default and meaning.

The parser takes its allowed keys, required keys and the "expected ..." of its messages
from :data:`SCHEMA`; ``docs/scenario_format.md`` holds the key tables rendered from it
(:func:`render_docs`, checked for staleness by a test); ``scenarios/example_commented.toml``
shows every key of it (a test holds it to that). The words a scenario may use as values
(algorithms, objectives, ...) are here too. Times are in seconds.

After changing a key, ``python tests/scenario/test_schema.py`` rewrites the docs' tables.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..fmi.fmu_catalog import BUILTIN_FMUS, FMU_SETS

__all__ = ["Key", "Table", "SCHEMA", "expected", "required", "render_table", "render_builtins",
           "render_docs",
           "ALGORITHMS", "TIME_GRIDS", "TUNE_CONDITIONS", "OBJECTIVES", "OPTIMIZERS",
           "TUNE_DEFAULTS",
           "DISTRIBUTIONS", "DERIVATIONS", "ERROR_METRICS", "TORQUE_METRICS", "RANKABLE",
           "TUNE_SCALES", "MAX_DESCRIPTION", "MAX_SWEEP_POINTS", "MAX_EXTENDS"]

# --------------------------------------------------------------------------- vocabularies

#: Master algorithms (``[simulation] algorithm``).
ALGORITHMS = ("jacobi", "gauss-seidel")
#: How ``t_k`` is computed from ``k``: ``"float"``, ``t_k = start + k h``;
#: ``"nanoseconds"``, libcosim's clock, ``t_k = (start_ns + k h_ns) / 1e9``.
TIME_GRIDS = ("float", "nanoseconds")
#: What a robust tuning scores a candidate on (``[tune] conditions``): one of these, or a
#: list of ``[compare]`` variant names.
TUNE_CONDITIONS = ("nominal", "sweep")
#: Tuning objectives (``[tune] objective``).
OBJECTIVES = ("itae", "itse", "iae")
#: Tuning algorithms (``[tune] algorithm``, ``--compare``): the optimizers of
#: :mod:`cam_cosim.tuning.optimize` on the same budget of ``N (T + 1)`` evaluations, plus
#: ``abc_cycles``: ABC run for ``T`` full cycles (about ``N + 2 N T`` evaluations, the
#: paper's Table 1 setting).
OPTIMIZERS = ("issa", "ssa", "abc", "issa_literal", "abc_cycles")
#: The ``[tune]`` search settings a scenario (or the command line) may leave out:
#: :class:`cam_cosim.scenario.system.TuneSpec`'s defaults, the docs' and ``--help``'s.
TUNE_DEFAULTS = {"algorithm": "issa", "population": 20, "iterations": 50, "runs": 10,
                 "seed": 0}
#: Distributions of a Monte Carlo sweep (``[sweep] distributions``).
DISTRIBUTIONS = ("uniform", "normal", "loguniform")
#: Search scales of a tuned parameter (``[lo, hi, "log"]``): uniform in the value or its log.
TUNE_SCALES = ("linear", "log")
#: ``derived`` of a ``[paper]`` value: what the paper gives instead of the value, as said.
DERIVATIONS = {
    "percentage": "derived from the paper's percentage",
    "difference": "derived from the paper's difference",
    "ratio": "derived from the paper's ratio",
}
#: Per error signal, the metrics :func:`cam_cosim.output.metrics.compute_metrics` computes
#: (the names ``[paper]`` and ``[sweep]`` may use), with table labels; ``{u}`` is replaced
#: by the unit label.
ERROR_METRICS = {
    "rmse": "RMSE [{u}]",
    "max_abs_error": "MAE (max |e|) [{u}]",
    "mean_abs_error": "mean |e| [{u}]",
    "iae": "IAE [{u} s]",
    "ise": "ISE [{u}^2 s]",
    "itae": "ITAE [{u} s^2]",
    "itse": "ITSE [{u}^2 s^2]",
    "overshoot_percent": "overshoot [%]",
    "settling_time": "settling time [s]",
    "dominant_hz": "dominant oscillation [Hz]",
    "dominant_amplitude": "its amplitude [{u}]",
}
#: Per torque signal, the metrics :func:`cam_cosim.output.metrics.compute_metrics`
#: computes, with table labels. Torques are in N m (the joint torques of every built-in
#: controller).
TORQUE_METRICS = {
    "peak_abs": "peak |u| [N m]",
    "reversals_per_s": "reversals [1/s]",
    "chatter_rms": "chatter (2nd diff. rms) [N m]",
    "ripple_rms": "ripple > 5 Hz (rms) [N m]",
    "saturated_fraction": "at the limit [fraction]",
    "limit_cycle_hz": "limit cycle [Hz]",
    "oscillation_hz": "growing or decaying oscillation [Hz]",
    "oscillation_rate_per_s": "its envelope's rate [1/s]",
}
#: Error metrics a sweep can rank by (those of :data:`ERROR_METRICS` measured over a window).
RANKABLE = ("rmse", "max_abs_error", "mean_abs_error", "iae", "ise", "itae", "itse")
#: Longest ``[simulation] description`` (characters): one line, for model descriptions and
#: reports.
MAX_DESCRIPTION = 500
#: Most points a sweep may have (a grid's product or a Monte Carlo sample count).
MAX_SWEEP_POINTS = 100_000
#: Most files in a chain of ``extends`` (the scenario itself included).
MAX_EXTENDS = 8

_UNITS = "'rad', 'deg' or 'm'"


# --------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class Key:
    """One key of a table.

    Attributes
    ----------
    name : str
    type : str
        Its TOML type as the docs give it (Markdown).
    default : str
        Its default as the docs give it (Markdown): a value, ``required``, ``none``.
    meaning : str
        One line for the docs (Markdown).
    expected : str
        What the parser's messages say is expected (``expected <this>, got ...``).
    required : bool
        The parser refuses a table without it.
    """

    name: str
    type: str
    default: str
    meaning: str
    expected: str
    required: bool = False


@dataclass(frozen=True)
class Table:
    """One table of the format (or the entries of an array of tables).

    Attributes
    ----------
    name : str
        Its dotted name here (``simulation``, ``metrics.errors``; ``""``: the top level).
    title : str
        How the docs name it.
    keys : tuple of Key
    """

    name: str
    title: str
    keys: tuple[Key, ...]

    def expected(self) -> dict[str, str]:
        """Key name -> what the parser expects: also the list of allowed keys."""
        return {k.name: k.expected for k in self.keys}

    def required(self) -> tuple[str, ...]:
        """The keys the parser requires."""
        return tuple(k.name for k in self.keys if k.required)


def _t(name: str, title: str, *keys: Key) -> Table:
    return Table(name, title, keys)


_TOP = _t(
    "", "top level",
    Key("extends", "string (path)", "none",
        "a scenario this one is written on top of: its tables merged key by key, this file's "
        "values winning (see [Inheritance](#inheritance-extends-and-drop))",
        "the path (relative to this file) of a TOML scenario this one extends"),
    Key("drop", "array of dotted keys", "`[]`",
        "keys or tables of the extended scenario left out before this file's own are merged "
        "(`\"compare.table2\"`, `\"record.interval\"`)",
        "an array of dotted keys of the extended scenario to leave out "
        "('compare.NAME', 'record.interval', ...)"),
    Key("simulation", "table", "required", "start, stop, step and how the master steps",
        "a table [simulation]", required=True),
    Key("instances", "tables", "required", "the FMU instances, one table each",
        "tables [instances.NAME]", required=True),
    Key("connections", "array of tables", "`[]`", "outputs to inputs",
        "an array of tables [[connections]]"),
    Key("record", "table", "every variable, every step", "what is recorded",
        "a table [record]"),
    Key("events", "array of tables", "`[]`", "values set at given times",
        "an array of tables [[events]]"),
    Key("metrics", "table", "none", "the tracking errors and torques measured",
        "a table [metrics]"),
    Key("plots", "table", "none", "figures beyond the metrics' own", "a table [plots]"),
    Key("compare", "tables", "none", "variants run side by side", "tables [compare.NAME]"),
    Key("tune", "table", "none", "a tuning problem (`cam-cosim tune`)", "a table [tune]"),
    Key("sweep", "table", "none", "a grid, points or a Monte Carlo study (`cam-cosim sweep`)",
        "a table [sweep]"),
    Key("margins", "table", "none",
        "the loops and operating points `cam-cosim margins` measures the stability margins "
        "at", "a table [margins] (joints, points, the multisine)"),
    Key("paper", "table", "none", "the paper's values and captions, set beside ours",
        "a table [paper] (the paper's values and captions, cam_cosim.scenario.paper)"),
)

_SIMULATION = _t(
    "simulation", "`[simulation]` (required)",
    Key("name", "string", "file name without `.toml`",
        "scenario name: names the results folder, so letters, digits, `_`, `-`, `.` only; "
        "not inherited",
        "a name of letters, digits, '_', '-' and '.' (it names the results folder)"),
    Key("start", "number (s)", "`0.0`", "start time", "a number of seconds"),
    Key("stop", "number (s)", "required", "stop time, `> start`",
        "a number of seconds greater than start", required=True),
    Key("step", "number (s)", "required",
        "base communication step, `> 0`; `(stop - start) / step` must be an integer within "
        "1e-9 relative (the one \"whole number of steps\" rule, also for `[record] interval`)",
        "a positive number of seconds dividing stop - start", required=True),
    Key("algorithm", "string", "`\"jacobi\"`",
        "`\"jacobi\"` or `\"gauss-seidel\"`. Under Gauss-Seidel instances step in the order "
        "of the connection graph; a connection that closes a loop carries the previous "
        "step's value, and `check` names it (warning)",
        "one of " + ", ".join(repr(a) for a in ALGORITHMS)),
    Key("time_grid", "string", "`\"float\"`",
        "how the communication points are computed from the step count `k`: `\"float\"`, "
        "`t_k = start + k*step`; `\"nanoseconds\"`, libcosim's clock, "
        "`t_k = (start_ns + k*step_ns)/1e9` with steps `t_{k+r} - t_k` (start and step must "
        "be whole nanoseconds), to compare a run with libcosim's bit for bit "
        "([other-tools.md](other-tools.md))",
        "one of " + ", ".join(repr(g) for g in TIME_GRIDS)),
    Key("fmus", "string", "`\"pythonfmu\"`",
        "the set of built-in FMUs the bare built-in names mean: `\"pythonfmu\"` (the Python "
        "models in pythonfmu FMUs) or `\"native\"` (their C twins: same variables, same "
        "results bit for bit, no Python, much faster; [native.md](native.md)); `--fmus` on "
        "the command line replaces it",
        "the set of built-in FMUs, one of " + ", ".join(repr(s) for s in FMU_SETS)),
    Key("description", "string", "none",
        f"one line (at most {MAX_DESCRIPTION} characters, no control characters) saying what "
        "the scenario is; the container FMU of `cam-cosim export --container` carries it in "
        "its model description ([other-tools.md](other-tools.md#8-the-whole-system-as-one-fmu"
        "-cam-cosim-export---container)); not inherited",
        f"a one-line text of at most {MAX_DESCRIPTION} characters"),
    Key("label", "string", "`\"base\"`",
        "the label of the system's own run in tables and plots (a scenario without "
        "`[compare]`); a resolved variant (`resolved/<variant>.toml`) and an SSP export carry "
        "their variant's",
        "a string: the label of this system's own run in tables and plots (default 'base'; "
        "[compare] variants have their own)"),
)

_INSTANCE_KEYS = (
    Key("fmu", "string", "required", "a built-in FMU name, or a path to a `.fmu` file",
        "a built-in FMU name or a path to a .fmu file relative to the scenario (a built-in "
        "as SET:NAME picks a set: " + ", ".join(FMU_SETS) + ")", required=True),
    Key("parameters", "inline table", "`{}`",
        "start values, `name = number, boolean or string`",
        "an inline table of name = number, boolean or string"),
    Key("parameters_file", "string (path)", "none",
        "a TOML file of `[INSTANCE]` tables of parameter values",
        "a path (relative to the scenario) to a TOML file of [INSTANCE] tables"),
    Key("rate", "integer, `1 <= rate <= ` number of steps", "`1`",
        "step this instance every `rate` base steps",
        "a positive integer (step every `rate` base steps)"),
    Key("role", "string",
        "its built-in FMU's (`plant`, `references`, `disturbance`, `control`), else `other`",
        "what the report's profile calls it; an SSP export carries it",
        "a string: the instance's role in the report's profile (plant, references, "
        "disturbance, control, ...; default: its built-in FMU's, else 'other')"),
)
_INSTANCES = _t("instances", "`[instances.NAME]` (at least one)", *_INSTANCE_KEYS)

_CONNECTIONS = _t(
    "connections", "`[[connections]]`",
    Key("from", "`\"instance.variable\"`", "required", "an output",
        "an output 'instance.variable'", required=True),
    Key("to", "`\"instance.variable\"`", "required",
        "an input (at most one connection per input)", "an input 'instance.variable'",
        required=True),
    Key("gain", "number", "`1.0`", "`to = gain * from + offset`",
        "a number (to = gain * from + offset)"),
    Key("offset", "number", "`0.0`", "in the unit of `to`",
        "a number (to = gain * from + offset)"),
)

_RECORD = _t(
    "record", "`[record]`",
    Key("variables", "array of strings", "`[\"*.*\"]`",
        "`instance.variable` names or glob patterns (`\"arm.q*\"`, `\"ctrl*.tau\"`); the "
        "instance part of each must match a declared instance",
        "an array of 'instance.variable' names or globs ('arm.q*')"),
    Key("interval", "number (s)", "every step", "a positive whole multiple of `step`",
        "a positive whole multiple of the step, in seconds"),
)

_EVENTS = _t(
    "events", "`[[events]]`",
    Key("time", "number (s)", "required", "in `[start, stop]`",
        "a number of seconds in [start, stop]", required=True),
    Key("set", "`\"instance.variable\"`", "required", "the variable to change",
        "an 'instance.variable' to change", required=True),
    Key("value", "number or boolean", "required", "the new value", "a number or boolean",
        required=True),
)

_METRICS = _t(
    "metrics", "`[metrics]`",
    Key("errors", "array of `{ name, reference, measured, window, unit }`", "`[]`",
        "tracking errors `e = reference - measured`; `window` and `unit` (optional) are that "
        "error's own", "an array of tables {name, reference, measured}"),
    Key("window", "`[t0, t1]` (s)", "whole run",
        "where RMSE, MAE and the integrals are computed; `start <= t0 < t1 <= stop`",
        "[t0, t1] in seconds, start <= t0 < t1 <= stop"),
    Key("torques", "array of `\"instance.variable\"`", "`[]`",
        "signals whose peak absolute value is reported",
        "an array of 'instance.variable' names"),
    Key("settling_band", "number in (0, 1)", "`0.02`",
        "settling band, fraction of the step size",
        "a number in (0, 1): fraction of the step size"),
    Key("unit", "`\"rad\"`, `\"deg\"` or `\"m\"`", "`\"rad\"`",
        "unit of the reported errors; `\"deg\"` multiplies them by 180/π; `\"m\"` (lengths) "
        "leaves them as they are", f"{_UNITS} (the unit errors are reported in)"),
    Key("saturation_level", "number `> 0`", "none",
        "the level (the torques' unit, N·m) at and above which a `torques` sample counts as "
        "at its limit: the metric \"at the limit\", the fraction of the window's samples with "
        "`abs(τ) >= saturation_level` (NaN without it)",
        "a positive number: |torque| at or above it counts as at the limit"),
)

_ERROR_SIGNAL = _t(
    "metrics.errors", "`[metrics] errors` entries",
    Key("name", "string", "required", "letters, digits, underscore; unique",
        "a name (letters, digits, underscore)", required=True),
    Key("reference", "`\"instance.variable\"`", "required", "recorded",
        "a recorded 'instance.variable'", required=True),
    Key("measured", "`\"instance.variable\"`", "required", "recorded",
        "a recorded 'instance.variable'", required=True),
    Key("window", "`[t0, t1]` (s)", "`[metrics] window`", "this error's own window",
        "[t0, t1] in seconds: this error's own window (default: [metrics] window)"),
    Key("unit", "`\"rad\"`, `\"deg\"` or `\"m\"`", "`[metrics] unit`", "this error's own unit",
        f"{_UNITS}: this error's own unit (default: [metrics] unit)"),
)

_PLOTS = _t(
    "plots", "`[plots]`",
    Key("groups", "array of `{ name, signals, references, unit }`", "`[]`",
        "one figure `NAME.png` per group: one panel per signal, the variants overlaid",
        "an array of tables {name, signals, references, unit}"),
    Key("trajectory", "three `\"instance.variable\"`", "none",
        "`x, y, z` (m) of a 3D path: `trajectory_3d.png`, equal scales",
        "three recorded 'instance.variable' names: x, y, z (m) of a 3D path"),
    Key("trajectory_reference", "three `\"instance.variable\"`", "none",
        "the path's reference, drawn dashed (needs `trajectory`)",
        "three recorded 'instance.variable' names: the path's reference"),
)

_PLOT_GROUP = _t(
    "plots.groups", "`[plots] groups` entries",
    Key("name", "string", "required",
        "letters, digits, underscore; unique; not the name of a metrics figure "
        "(`<error>_angle`, `_value`, `_error`, `_error_window`, `torque_*`, `trajectory_3d`)",
        "a name (letters, digits, underscore): the figure is NAME.png", required=True),
    Key("signals", "array of `\"instance.variable\"`", "required",
        "a non-empty array of recorded signals, one panel each",
        "a non-empty array of recorded 'instance.variable' names, one panel each",
        required=True),
    Key("references", "array of `\"instance.variable\"`", "none",
        "as many as `signals`, each drawn dashed in its signal's panel",
        "an array of recorded 'instance.variable' names, one per signal"),
    Key("unit", "`\"rad\"`, `\"deg\"` or `\"m\"`", "the signals' own, unscaled",
        "the unit the panels are drawn in",
        f"{_UNITS} (default: the signals' own unit, unscaled)"),
)

_COMPARE = _t(
    "compare", "`[compare.NAME]`",
    Key("label", "string",
        "from the FMUs it swaps in (`PID`, `PID (fast)` for a variant `fast`), else the "
        "variant name", "shown in tables and plots", "a string"),
    Key("instances", "table of `SLOT = { fmu, parameters, parameters_file, rate }`", "`{}`",
        "replaced slots", "a table of SLOT = {fmu, parameters, parameters_file, rate}"),
)

_TUNE = _t(
    "tune", "`[tune]`",
    Key("parameters", "table `\"instance.parameter\" = [lo, hi]` or `[lo, hi, \"log\"]`",
        "required by `tune`",
        "search bounds, `lo < hi`; `\"log\"` (needs `lo > 0`) searches uniformly in log10 "
        "of the value, for bounds spanning decades",
        "a table of \"instance.parameter\" = [lo, hi] or [lo, hi, \"log\"]"),
    Key("objective", "`\"itae\"`, `\"itse\"` or `\"iae\"`", "`\"itae\"`",
        "objective integral of the tracking errors",
        "one of " + ", ".join(repr(o) for o in OBJECTIVES)),
    Key("effort_weight", "number `>= 0`", "`0.0`",
        "weight of a control-effort term, `Σ ∫ τ² dt` over the `[metrics]` torques",
        "a number >= 0"),
    Key("saturation_weight", "number `>= 0`", "`0.0`",
        "weight of the saturated-time term, `Σ ∫ 1[abs(τ) >= saturation_level] dt` (s) over "
        "the `[metrics]` torques",
        "a number >= 0 (weight of the time the [metrics] torques spend saturated)"),
    Key("saturation_level", "number `> 0`", "none",
        "the torque (N·m) at or above which a sample counts as saturated; required when "
        "`saturation_weight > 0`",
        "a positive number: |torque| at or above it counts as saturated"),
    Key("window", "`[t0, t1]` (s)", "whole run", "integration window of the objective",
        "[t0, t1] in seconds, start <= t0 < t1 <= stop"),
    Key("algorithm", "`\"issa\"`, `\"ssa\"`, `\"abc\"`, `\"issa_literal\"` or "
        "`\"abc_cycles\"`", f"`\"{TUNE_DEFAULTS['algorithm']}\"`", "optimiser",
        "one of " + ", ".join(repr(a) for a in OPTIMIZERS)),
    Key("population", "integer `>= 2`", f"`{TUNE_DEFAULTS['population']}`",
        "swarm / colony size", "an integer >= 2"),
    Key("iterations", "integer `>= 1`", f"`{TUNE_DEFAULTS['iterations']}`",
        "iterations per run", "an integer >= 1"),
    Key("runs", "integer `>= 1`", f"`{TUNE_DEFAULTS['runs']}`", "independent runs, best kept",
        "an integer >= 1"),
    Key("seed", "integer `>= 0`", f"`{TUNE_DEFAULTS['seed']}`",
        "random seed (run `k` on `seed + k`)", "an integer >= 0"),
    Key("penalty", "number `> 0`", "`1e6`",
        "objective value of a candidate whose simulation fails", "a positive number"),
    Key("time_limit", "number `> 0` (s)", "none",
        "wall-clock limit of one candidate's simulation", "a positive number of seconds"),
    Key("variant", "string", "none",
        "tune within this `[compare.NAME]` variant instead of the base system",
        "the name of a [compare.NAME] variant to tune instead of the base system"),
    Key("conditions", "`\"nominal\"`, `\"sweep\"` or array of variant names", "`\"nominal\"`",
        "`\"sweep\"`: robust tuning, each candidate is run at every point of `[sweep]` (the "
        "point's parameters applied with the candidate's; none may be tuned) and scored by "
        "`aggregate`; `[\"a\", \"b\", ...]`: each candidate is run on each listed `[compare]` "
        "variant (distinct names; every tuned parameter must exist in each; not with "
        "`variant`) and scored by `aggregate`",
        "\"nominal\", \"sweep\" (score each candidate on every [sweep] point) or a list of "
        "[compare] variant names (score it on each of those systems)"),
    Key("aggregate", "`\"mean\"`, `\"max\"` or `\"pNN\"`", "`\"mean\"`",
        "how a robust candidate's objectives make its score: the mean, the worst case, or "
        "the NN-th percentile (NN in 1..99, linear interpolation). Early stopping stays exact "
        "for mean and max; a percentile runs every condition to the end",
        "\"mean\", \"max\" or \"pNN\" (a percentile, NN in 1..99)"),
    Key("ms_max", "number `> 1`", "none (no margin condition)",
        "the margin condition: each candidate that finished its conditions has its loops "
        "measured at every `[margins]` point and joint (as `cam-cosim margins`, one run "
        "each, no linearity check), and its worst sensitivity peak `Ms` is held to this "
        "(needs `[margins]`; docs/usage.md, \"Stability margins\")",
        "a number > 1: the largest sensitivity peak Ms allowed over every [margins] point "
        "and joint"),
    Key("margin_weight", "number `> 0`", "none (a hard constraint)",
        "how `ms_max` is applied: absent, a candidate with `Ms > ms_max` (or whose loops "
        "cannot be measured) gets `penalty`; a weight adds `margin_weight * (Ms - ms_max)` "
        "to its score beyond `ms_max` (a soft penalty, at most `penalty`). Either keeps "
        "early stopping exact (the term is >= 0)",
        "a positive number: objective units per unit of Ms above ms_max (absent: a hard "
        "constraint)"),
)

_SWEEP = _t(
    "sweep", "`[sweep]`",
    Key("grid", "table `\"instance.parameter\" = [values...]`", "none",
        "every combination; the first parameter varies slowest; points `g0000, g0001, ...`",
        "a table of \"instance.parameter\" = [values...]: every combination"),
    Key("points", "array of `{ name, \"instance.parameter\" = value, ... }`", "none",
        "explicit points; a parameter a point does not set stays as the scenario has it; "
        "`name` (default `p<i>`) names the point",
        "an array of tables { name, \"instance.parameter\" = value, ... }"),
    Key("samples", "integer `>= 1`", "none",
        "Monte Carlo: points `mc0000 ...` drawn from `distributions`",
        "an integer >= 1: Monte Carlo points drawn from `distributions`"),
    Key("seed", "integer `>= 0`", "`0`",
        "the draw's seed: one `numpy.random.default_rng(seed)`, each parameter's column in "
        "the order given", "an integer >= 0: the Monte Carlo draw's seed"),
    Key("distributions", "table `\"instance.parameter\" = [...]`", "none",
        "`[\"uniform\", lo, hi]`, `[\"loguniform\", lo, hi]` (`lo > 0`), "
        "`[\"normal\", mean, sd]` or `[\"normal\", mean, sd, lo, hi]` (truncated, by "
        "inverting the CDF)",
        "a table of \"instance.parameter\" = [\"uniform\", lo, hi], [\"loguniform\", lo, hi] "
        "or [\"normal\", mean, sd] (optionally [\"normal\", mean, sd, lo, hi])"),
    Key("variants", "array of variant names", "all", "the `[compare]` variants swept",
        "an array of [compare] variant names to sweep (default: all)"),
    Key("rank_by", "an error metric: " + ", ".join(f"`{m}`" for m in RANKABLE), "`\"rmse\"`",
        "the variants are ranked at each point by its sum over the error signals in the "
        "`[metrics]` unit",
        "an error metric (" + ", ".join(RANKABLE) + ") whose sum over the errors ranks the "
        "variants"),
    Key("target", "table of `\"<error>.<metric>\"` = positive number", "none",
        "values every run is scored against (the paper's, say): `summary.md` ranks the runs "
        "by their distance to it, the root mean square of `log10(ours / target)` in decades, "
        "beside the torques' chatter, shows how far each parameter moves it, and "
        "`plots/heatmap_target_distance.png` maps it over the two axes that move it most",
        "a table of \"<error>.<metric>\" = a positive number (e.g. \"joint1.rmse\" = 0.492): "
        "the values every run is scored against"),
)

_MARGINS = _t(
    "margins", "`[margins]`",
    Key("joints", "array of tables (below)", "required",
        "the loops, each broken at a plant input the controller drives",
        "an array of tables { name, plant_input, injection, sign, limit }", required=True),
    Key("points", "array of `{ name, settle, \"instance.parameter\" = value, ... }`",
        "required",
        "the operating points: each the parameters its runs set (the references held, the "
        "plant's start pose) and optionally its own `settle`; `name` names it",
        "an array of tables { name, settle, \"instance.parameter\" = value, ... } (at least "
        "one)", required=True),
    Key("settle", "number (s) `> 0`", "`1.0`",
        "time given the loop to reach a point before the injection starts; the plant "
        "inputs must have stopped moving over its last 0.25 s",
        "a positive number of seconds"),
    Key("amplitude", "number `> 0`", "`0.05`",
        "the multisine's peak, in the plant input's unit (N.m); small enough that the "
        "torque never reaches its limit; the linearity check repeats at half of it",
        "a positive number: the injection's peak (N.m)"),
    Key("f_min", "number (Hz) `> 0`", "`0.5`",
        "the lowest tone; one period of it is the multisine's period",
        "a positive number of Hz"),
    Key("f_max", "number (Hz)", "`250.0`", "the highest tone, below Nyquist",
        "a number of Hz above f_min"),
    Key("frequencies", "integer `>= 40`", "`200`",
        "tones on a log grid from `f_min` to `f_max` (harmonics of `f_min`: at the low end "
        "every harmonic)", "an integer >= 40"),
    Key("transient_periods", "number `>= 0.1`", "`1`",
        "periods of the injection run before the measurement, for the loop to reach its "
        "periodic steady state (a fraction: part of a period)",
        "a number of periods >= 0.1"),
    Key("periods", "integer `>= 1`", "`1`", "periods measured (their spectra averaged)",
        "an integer >= 1"),
    Key("variants", "array of variant names", "all", "the `[compare]` variants measured",
        "an array of [compare] variant names (default: all)"),
)

_MARGINS_JOINT = _t(
    "margins.joints", "`[margins] joints` entries",
    Key("name", "string", "required", "names the loop in the outputs (`joint1`)",
        "a name (letters, digits, underscore)", required=True),
    Key("plant_input", "string `instance.input`", "required",
        "the break point: the plant input the controller's output drives (`arm.u1`)",
        "\"instance.input\" of the plant, driven by a connection", required=True),
    Key("injection", "string `instance.input`", "required",
        "a free input of the same plant the injection goes through (`arm.tau_m1`)",
        "\"instance.input\" of the plant, driven by no connection", required=True),
    Key("sign", "`1` or `-1`", "`-1`",
        "the plant receives `plant_input + sign * injection` (`-1`: a load torque "
        "subtracted from it, as the arm's `tau_m`)", "1 or -1"),
    Key("limit", "string `instance.parameter`", "none",
        "the plant's torque limit (`arm.u_max`): an injection driving the torque to it is "
        "refused", "\"instance.parameter\" of the plant holding its torque limit"),
)

_PAPER = _t(
    "paper", "`[paper]`",
    Key("unit", "`\"rad\"`, `\"deg\"` or `\"m\"`", "ours",
        "the unit of the paper's error values; converted to each error's own unit for the "
        "ratio", f"the unit of the paper's error values: {_UNITS} (default: ours)"),
    Key("values", "array of tables", "`[]`", "the paper's numbers (below)",
        "an array of tables { metric, value, source, variants or algorithm, controller }"),
    Key("figures", "array of tables", "`[]`", "the paper's figures, in its order (below)",
        "an array of tables { file, caption }, in the paper's order"),
)

_PAPER_VALUE = _t(
    "paper.values", "`[paper] values` entries",
    Key("metric", "string", "required",
        "`ERROR.KEY` (an error of `[metrics]` and one of `rmse`, `max_abs_error` -- the "
        "paper's MAE --, `mean_abs_error`, `iae`, `ise`, `itae`, `itse`, "
        "`overshoot_percent`, `settling_time`, ...), `TORQUE.KEY` (`peak_abs`, "
        "`reversals_per_s`, `chatter_rms`), or `objective` (a tuning's best)",
        "'ERROR.KEY' (e.g. 'joint1.rmse'), 'TORQUE.KEY' or 'objective'", required=True),
    Key("value", "number", "required", "the paper's number",
        "a finite number: the paper's value", required=True),
    Key("source", "string", "required",
        "where the paper gives it, e.g. `\"§5, Case B\"`, `\"Table 2\"`",
        "a non-empty string: where the paper gives it (e.g. '§5, Case B')", required=True),
    Key("variants", "array of variant names", "required for a metric",
        "the `[compare]` variants it is set beside (`base` without `[compare]`)",
        "an array of [compare] variant names the value is set beside"),
    Key("algorithm", "string", "none", "for `objective`: the algorithm (`issa`, `ssa`, ...)",
        "the tuning algorithm the objective is of (e.g. 'issa')"),
    Key("controller", "string", "none", "the paper's name of the controller (shown)",
        "the paper's name of the controller (e.g. 'FNTSMC-LESO')"),
    Key("unit", "`\"rad\"`, `\"deg\"` or `\"m\"`", "the table's", "this value's unit",
        f"the unit of this value: {_UNITS} (default: the table's)"),
    Key("derived", ", ".join(f"`\"{d}\"`" for d in DERIVATIONS), "none",
        "the paper prints not the value but what it is computed from; the report says "
        "\"derived from the paper's percentage\" beside it",
        "what the paper gives instead of the value: " + ", ".join(repr(d) for d in DERIVATIONS)),
)

_PAPER_FIGURE = _t(
    "paper.figures", "`[paper] figures` entries",
    Key("file", "string", "required",
        "a figure file of ours (`joint1_angle.png`, `torque_ctrl1_tau.png`, "
        "`convergence.png`, ...)",
        "a figure file name ending in .png (e.g. 'joint1_angle.png')", required=True),
    Key("caption", "string", "required", "the paper's caption; it becomes the figure's title",
        "a non-empty string: the paper's caption (e.g. 'Fig. 16: ...')", required=True),
)

#: Every table of the format by its dotted name (``""``: the top level).
SCHEMA: dict[str, Table] = {t.name: t for t in (
    _TOP, _SIMULATION, _INSTANCES, _CONNECTIONS, _RECORD, _EVENTS, _METRICS, _ERROR_SIGNAL,
    _PLOTS, _PLOT_GROUP, _COMPARE, _TUNE, _SWEEP, _MARGINS, _MARGINS_JOINT, _PAPER,
    _PAPER_VALUE, _PAPER_FIGURE)}


def expected(table: str) -> dict[str, str]:
    """Key name -> what the parser expects, for one table of :data:`SCHEMA`."""
    return SCHEMA[table].expected()


def required(table: str) -> tuple[str, ...]:
    """The keys a table of :data:`SCHEMA` must have."""
    return SCHEMA[table].required()


# --------------------------------------------------------------------------- the docs

_BLOCK = re.compile(r"(<!-- schema:(?P<name>[a-z._]*) -->\n)(?P<body>.*?)(<!-- /schema -->)",
                    re.S)


def render_table(table: str) -> str:
    """The Markdown key table of one table of :data:`SCHEMA`."""
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for k in SCHEMA[table].keys:
        rows.append(f"| `{k.name}` | {k.type} | {k.default} | {k.meaning} |")
    return "\n".join(rows) + "\n"


def render_builtins() -> str:
    """The Markdown table of the built-in FMUs (:data:`~cam_cosim.fmi.fmu_catalog.BUILTIN_FMUS`):
    the names ``fmu`` may take."""
    rows = ["| built-in `fmu` | what it is | role | a variant swapping it in is labelled |",
            "|---|---|---|---|"]
    for name, spec in BUILTIN_FMUS.items():
        rows.append(f"| `{name}` | {spec.summary} | `{spec.role}` | {spec.label} |")
    return "\n".join(rows) + "\n"


def render_docs(text: str) -> str:
    """``text`` with every block ``<!-- schema:NAME -->`` ... ``<!-- /schema -->`` holding
    the table :func:`render_table` renders for ``NAME`` (``top`` is the top level,
    ``builtins`` the built-in FMUs, :func:`render_builtins`).

    Raises
    ------
    KeyError
        For a block naming no table of :data:`SCHEMA`.
    """
    def fill(match: re.Match) -> str:
        name = match["name"]
        table = render_builtins() if name == "builtins" else render_table(
            "" if name == "top" else name)
        return match.group(1) + table + match.group(4)
    return _BLOCK.sub(fill, text)
