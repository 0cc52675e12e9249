"""The ``[tune]`` and ``[sweep]`` tables of a scenario, checked on their own.

What their values mean belongs to the tuner and the sweeps (:mod:`cam_cosim.tuning`); here
they are read into :class:`~cam_cosim.scenario.system.TuneSpec` and
:class:`~cam_cosim.scenario.system.SweepSpec` with every problem collected, against the
keys of :data:`cam_cosim.scenario.schema.SCHEMA`. Bounds and values that need the FMUs
(names, ranges) are checked by :func:`cam_cosim.scenario.resolve.resolve`.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping

from ..text import describe
from .fields import (NAME, Problems, dotted, integer_of, is_number, number_of, signal_of,
                     string_of, table_of, window_of)
from .schema import (DISTRIBUTIONS, ERROR_METRICS, MAX_SWEEP_POINTS, OBJECTIVES, OPTIMIZERS,
                     RANKABLE, TUNE_CONDITIONS, TUNE_SCALES, expected)
from .system import Distribution, MarginJoint, MarginsSpec, SweepSpec, TuneSpec

__all__ = ["tune_table", "sweep_table", "margins_table"]

_TUNE_KEYS = expected("tune")
_SWEEP_KEYS = expected("sweep")
_MARGINS_KEYS = expected("margins")
_JOINT_KEYS = expected("margins.joints")
#: Error metrics a sweep's target may name.
_ERROR_METRIC_KEYS = tuple(ERROR_METRICS)


def tune_table(p: Problems, doc: dict, names: set[str], variant_names: Iterable[str],
               incomplete: set[str]) -> TuneSpec | None:
    """``[tune]`` as a :class:`~cam_cosim.scenario.system.TuneSpec` (None without one; a
    section that cannot be read in full is added to ``incomplete``)."""
    if "tune" not in doc:
        return None
    before = p.count()
    tbl = table_of(p, doc["tune"], "tune", _TUNE_KEYS)
    if tbl is None:
        incomplete.add("tune")
        return TuneSpec()
    values: dict[str, Any] = {}
    names_, bounds, scales = [], [], []
    if "parameters" in tbl:
        params = tbl["parameters"]
        if not isinstance(params, dict) or not params:
            p.add("tune.parameters", f"expected {_TUNE_KEYS['parameters']} (at least one), "
                                     f"got {describe(params)}")
        else:
            for name, value in params.items():
                k = dotted("tune.parameters", name)
                if signal_of(p, name, k, names, "a key \"instance.parameter\"") is None:
                    continue
                scale = value[2] if isinstance(value, list) and len(value) == 3 else "linear"
                if (not isinstance(value, list) or len(value) not in (2, 3)
                        or not all(is_number(v) and math.isfinite(v) for v in value[:2])
                        or (len(value) == 3 and scale not in TUNE_SCALES)):
                    p.add(k, f"expected bounds [lo, hi] (two finite numbers), optionally with "
                             f"a search scale [lo, hi, \"log\"], got {describe(value)}")
                elif not value[0] < value[1]:
                    p.add(k, f"expected lo < hi, got [{value[0]!r}, {value[1]!r}]")
                elif scale == "log" and not value[0] > 0:
                    p.add(k, f"a log search scale needs lo > 0, got [{value[0]!r}, "
                             f"{value[1]!r}, \"log\"]")
                else:
                    names_.append(name)
                    bounds.append((float(value[0]), float(value[1])))
                    scales.append(scale)
    checks = {
        "objective": lambda: string_of(p, tbl, "objective", "tune", _TUNE_KEYS["objective"],
                                     choices=OBJECTIVES),
        "algorithm": lambda: string_of(p, tbl, "algorithm", "tune", _TUNE_KEYS["algorithm"],
                                     choices=OPTIMIZERS),
        "variant": lambda: string_of(p, tbl, "variant", "tune", _TUNE_KEYS["variant"],
                                   choices=tuple(variant_names)),
        "population": lambda: integer_of(p, tbl, "population", "tune",
                                       _TUNE_KEYS["population"], 2),
        "iterations": lambda: integer_of(p, tbl, "iterations", "tune",
                                       _TUNE_KEYS["iterations"], 1),
        "runs": lambda: integer_of(p, tbl, "runs", "tune", _TUNE_KEYS["runs"], 1),
        "seed": lambda: integer_of(p, tbl, "seed", "tune", _TUNE_KEYS["seed"], 0),
        "window": lambda: window_of(p, tbl, "window", "tune"),
        "conditions": lambda: _conditions(p, tbl, tuple(variant_names)),
        "aggregate": lambda: _aggregate(p, tbl),
    }
    for name, check in checks.items():
        if name in tbl:
            value = check()
            if value is not None:
                values[name] = value
    for name, minimum, strict in (("effort_weight", 0.0, False), ("penalty", 0.0, True),
                                  ("time_limit", 0.0, True), ("saturation_weight", 0.0, False),
                                  ("saturation_level", 0.0, True)):
        if name in tbl:
            value = number_of(p, tbl, name, "tune", _TUNE_KEYS[name])
            if value is not None and (value <= minimum if strict else value < minimum):
                p.add(f"tune.{name}", f"expected {_TUNE_KEYS[name]}, got {value!r}")
            elif value is not None:
                values[name] = value
    for name, minimum in (("ms_max", 1.0), ("margin_weight", 0.0)):
        if name in tbl:
            value = number_of(p, tbl, name, "tune", _TUNE_KEYS[name])
            if value is not None and not value > minimum:
                p.add(f"tune.{name}", f"expected {_TUNE_KEYS[name]}, got {value!r}")
            elif value is not None:
                values[name] = value
    if "margin_weight" in tbl and "ms_max" not in tbl:
        p.add("tune.margin_weight", f"expected with `ms_max` ({_TUNE_KEYS['ms_max']}): a "
                                    "weight applies the margin condition ms_max sets")
    if values.get("saturation_weight", 0.0) > 0.0 and "saturation_level" not in values \
            and "saturation_level" not in tbl:
        p.add("tune.saturation_level", f"expected {_TUNE_KEYS['saturation_level']}: "
                                       "saturation_weight > 0 needs the level")
    if p.count() > before:
        incomplete.add("tune")
    return TuneSpec(names=tuple(names_), bounds=tuple(bounds), scales=tuple(scales),
                    **values)


def _conditions(p: Problems, tbl: Mapping[str, Any], variant_names: tuple[str, ...]
                ) -> str | tuple[str, ...] | None:
    """``[tune] conditions``: "nominal", "sweep" or a list of distinct variant names."""
    value = tbl["conditions"]
    if isinstance(value, str) and value in TUNE_CONDITIONS:
        return value
    if not isinstance(value, list) or not value:
        p.add("tune.conditions", f"expected {_TUNE_KEYS['conditions']}, got "
                                 f"{describe(value)}")
        return None
    ok = True
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in variant_names:
            p.add(f"tune.conditions[{i}]",
                  f"expected the name of a [compare] variant (one of "
                  f"{', '.join(variant_names) or 'none: the scenario has no [compare]'}), "
                  f"got {describe(name)}")
            ok = False
        elif name in value[:i]:
            p.add(f"tune.conditions[{i}]", f"variant {name!r} is listed twice")
            ok = False
    if ok and "variant" in tbl:
        p.add("tune.variant", "a [tune] with a list of variant conditions tunes those "
                              "systems; drop `variant` (or the list)")
        ok = False
    return tuple(value) if ok else None


def _aggregate(p: Problems, tbl: Mapping[str, Any]) -> str | None:
    value = tbl["aggregate"]
    if isinstance(value, str) and (value in ("mean", "max") or (
            len(value) in (2, 3) and value[0] == "p" and value[1:].isdigit()
            and 1 <= int(value[1:]) <= 99)):
        return value
    p.add("tune.aggregate", f"expected {_TUNE_KEYS['aggregate']}, got {describe(value)}")
    return None


def _points(p: Problems, items: list, key: str, names: set[str], own: tuple[str, ...] = ()):
    """The valid entries of a ``points`` array (``[sweep]``'s, ``[margins]``'s): each
    ``(name, entry, its key, ((instance.parameter, value), ...))``, the names distinct
    (default ``p<i>``); ``own`` are the entry's keys that are not parameters."""
    seen = set()
    for i, item in enumerate(items):
        k = f"{key}[{i}]"
        if not isinstance(item, dict):
            p.add(k, f"expected a table, got {describe(item)}")
            continue
        label = item.get("name", f"p{i}")
        if not isinstance(label, str) or not NAME.match(label):
            p.add(f"{k}.name", f"expected a name (letters, digits, underscore), got "
                               f"{describe(label)}")
            continue
        if label in seen:
            p.add(f"{k}.name", f"duplicate point name {label!r}")
            continue
        seen.add(label)
        pairs = []
        for name, v in item.items():
            if name == "name" or name in own:
                continue
            kk = dotted(k, name)
            if signal_of(p, name, kk, names, "\"instance.parameter\" = value") is None:
                continue
            got = _sweep_value(p, v, kk)
            if got is not None:
                pairs.append((name, got))
        yield label, item, k, tuple(pairs)


def _sweep_value(p: Problems, value: Any, key: str) -> Any:
    """A point's value: a finite number or a boolean (None and a problem otherwise)."""
    if isinstance(value, bool) or (is_number(value) and math.isfinite(value)):
        return value
    p.add(key, f"expected a finite number or boolean, got {describe(value)}")
    return None


def _distribution(p: Problems, value: Any, key: str) -> Distribution | None:
    form = _SWEEP_KEYS["distributions"].split("= ", 1)[1]
    if (not isinstance(value, list) or not value or value[0] not in DISTRIBUTIONS
            or not all(is_number(v) and math.isfinite(v) for v in value[1:])):
        p.add(key, f"expected {form}, got {describe(value)}")
        return None
    kind, args = value[0], [float(v) for v in value[1:]]
    if kind in ("uniform", "loguniform"):
        if len(args) != 2 or not args[0] < args[1]:
            p.add(key, f"expected [\"{kind}\", lo, hi] with lo < hi, got {describe(value)}")
            return None
        if kind == "loguniform" and not args[0] > 0:
            p.add(key, f"a log-uniform distribution needs lo > 0, got {args[0]!r}")
            return None
        return Distribution(kind, args[0], args[1])
    if len(args) not in (2, 4) or not args[1] > 0 or (len(args) == 4 and not (
            args[2] < args[3] and args[2] < args[0] + 10 * args[1]
            and args[3] > args[0] - 10 * args[1])):
        p.add(key, "expected [\"normal\", mean, sd] with sd > 0, or [\"normal\", mean, sd, "
                   f"lo, hi] with lo < hi overlapping mean +- 10 sd, got {describe(value)}")
        return None
    return Distribution("normal", *args)


def sweep_table(p: Problems, doc: dict, names: set[str], variant_names: Iterable[str],
                incomplete: set[str], metrics=None) -> SweepSpec | None:
    """``[sweep]`` as a :class:`~cam_cosim.scenario.system.SweepSpec` (None without one);
    ``metrics`` gives the error names a ``target`` may use."""
    if "sweep" not in doc:
        return None
    before = p.count()
    tbl = table_of(p, doc["sweep"], "sweep", _SWEEP_KEYS)
    if tbl is None:
        incomplete.add("sweep")
        return SweepSpec()
    forms = [k for k in ("grid", "points", "distributions") if k in tbl]
    if len(forms) != 1:
        p.add("sweep", "expected exactly one of `grid`, `points` or `distributions` (with "
                       f"`samples`), got {', '.join(forms) or 'none'}")
    grid, points, dists = [], [], []
    if "grid" in tbl:
        value = tbl["grid"]
        if not isinstance(value, dict) or not value:
            p.add("sweep.grid", f"expected {_SWEEP_KEYS['grid']} (at least one), "
                                f"got {describe(value)}")
        else:
            size = 1
            for name, values in value.items():
                k = dotted("sweep.grid", name)
                if signal_of(p, name, k, names, "a key \"instance.parameter\"") is None:
                    continue
                if not isinstance(values, list) or not values:
                    p.add(k, f"expected a non-empty array of values, got {describe(values)}")
                    continue
                got = [_sweep_value(p, v, f"{k}[{i}]") for i, v in enumerate(values)]
                if None not in got:
                    if len(set(map(repr, got))) != len(got):
                        p.add(k, "the values repeat: a grid point would run twice")
                    grid.append((name, tuple(got)))
                    size *= len(got)
            if size > MAX_SWEEP_POINTS:
                p.add("sweep.grid", f"the grid has {size} points, more than the "
                                    f"{MAX_SWEEP_POINTS} allowed")
    if "points" in tbl:
        value = tbl["points"]
        if not isinstance(value, list) or not value:
            p.add("sweep.points", f"expected {_SWEEP_KEYS['points']} (at least one), "
                                  f"got {describe(value)}")
            value = []
        for label, _item, _key, pairs in _points(p, value, "sweep.points", names):
            points.append((label, pairs))
    samples = 0
    if "distributions" in tbl:
        value = tbl["distributions"]
        if not isinstance(value, dict) or not value:
            p.add("sweep.distributions", f"expected {_SWEEP_KEYS['distributions']}, "
                                         f"got {describe(value)}")
        else:
            for name, d in value.items():
                k = dotted("sweep.distributions", name)
                if signal_of(p, name, k, names, "a key \"instance.parameter\"") is None:
                    continue
                got = _distribution(p, d, k)
                if got is not None:
                    dists.append((name, got))
        if "samples" not in tbl:
            p.add("sweep.samples", f"missing: a Monte Carlo sweep needs "
                                   f"{_SWEEP_KEYS['samples']}")
    if "samples" in tbl:
        samples = integer_of(p, tbl, "samples", "sweep", _SWEEP_KEYS["samples"], 1) or 0
        if samples > MAX_SWEEP_POINTS:
            p.add("sweep.samples", f"expected at most {MAX_SWEEP_POINTS} samples, "
                                   f"got {samples}")
        if "distributions" not in tbl:
            p.add("sweep.samples", "samples are drawn from `distributions`, which is missing")
    seed = integer_of(p, tbl, "seed", "sweep", _SWEEP_KEYS["seed"], 0) if "seed" in tbl else 0
    variants: list[str] = []
    if "variants" in tbl:
        value = tbl["variants"]
        known = tuple(variant_names)
        if not isinstance(value, list) or not value:
            p.add("sweep.variants", f"expected {_SWEEP_KEYS['variants']}, "
                                    f"got {describe(value)}")
        else:
            for i, v in enumerate(value):
                if v not in known:
                    p.add(f"sweep.variants[{i}]", f"unknown variant {v!r}; variants: "
                                                  f"{', '.join(known) or 'none'}")
                elif v in variants:
                    p.add(f"sweep.variants[{i}]", f"variant {v!r} given twice")
                else:
                    variants.append(v)
    rank_by = string_of(p, tbl, "rank_by", "sweep", _SWEEP_KEYS["rank_by"], default="rmse",
                      choices=RANKABLE)
    target = []
    if "target" in tbl:
        value = tbl["target"]
        errors = {e.name for e in metrics.errors} if metrics is not None else set()
        if not isinstance(value, dict) or not value:
            p.add("sweep.target", f"expected {_SWEEP_KEYS['target']}, got {describe(value)}")
            value = {}
        for name, v in value.items():
            k = dotted("sweep.target", name)
            signal, _, metric = name.rpartition(".")
            if signal not in errors or metric not in _ERROR_METRIC_KEYS:
                p.add(k, "expected \"<error>.<metric>\" with an error of [metrics] ("
                         + (", ".join(sorted(errors)) or "none") + ") and a metric of "
                         + ", ".join(_ERROR_METRIC_KEYS) + f", got {name!r}")
            elif not is_number(v) or not (v > 0 and math.isfinite(v)):
                p.add(k, f"expected a positive number, got {describe(v)}")
            else:
                target.append((name, float(v)))
    if p.count() > before:
        incomplete.add("sweep")
    return SweepSpec(grid=tuple(grid), points=tuple(points), samples=samples,
                     seed=seed if seed is not None else 0, distributions=tuple(dists),
                     variants=tuple(variants), rank_by=rank_by or "rmse",
                     target=tuple(target))


def margins_table(p: Problems, doc: dict, names: set[str], variant_names: Iterable[str],
                  incomplete: set[str]) -> MarginsSpec | None:
    """``[margins]`` as a :class:`~cam_cosim.scenario.system.MarginsSpec` (None without
    one). Whether the variables exist on the FMUs is checked when the loops are measured
    (:func:`cam_cosim.margins.measure.check_margins_spec`)."""
    if "margins" not in doc:
        return None
    tbl = table_of(p, doc["margins"], "margins", _MARGINS_KEYS,
                   required=("joints", "points"))
    if tbl is None:
        incomplete.add("margins")
        return MarginsSpec()
    joints, seen = [], set()
    value = tbl.get("joints", [])
    if not isinstance(value, list) or ("joints" in tbl and not value):
        p.add("margins.joints", f"expected {_MARGINS_KEYS['joints']} (at least one), got "
                                f"{describe(value)}")
        value = []
    for i, item in enumerate(value):
        k = f"margins.joints[{i}]"
        item = table_of(p, item, k, _JOINT_KEYS, required=("name", "plant_input", "injection"))
        if item is None:
            continue
        name = item.get("name")
        if "name" in item and (not isinstance(name, str) or not NAME.match(name)):
            p.add(f"{k}.name", f"expected {_JOINT_KEYS['name']}, got {describe(name)}")
            continue
        if name in seen:
            p.add(f"{k}.name", f"duplicate joint name {name!r}")
            continue
        seen.add(name)
        got = {w: signal_of(p, item[w], f"{k}.{w}", names, _JOINT_KEYS[w])
               for w in ("plant_input", "injection", "limit") if w in item}
        sign = item.get("sign", -1)
        if sign not in (1, -1) or isinstance(sign, bool):
            p.add(f"{k}.sign", f"expected {_JOINT_KEYS['sign']}, got {describe(sign)}")
        if (None in got.values() or "name" not in item or "plant_input" not in got
                or "injection" not in got):
            continue
        joints.append(MarginJoint(name, got["plant_input"], got["injection"], float(sign),
                                  got.get("limit"), k))
    points = []
    value = tbl.get("points", [])
    if not isinstance(value, list) or ("points" in tbl and not value):
        p.add("margins.points", f"expected {_MARGINS_KEYS['points']}, got {describe(value)}")
        value = []
    for label, item, k, pairs in _points(p, value, "margins.points", names, ("settle",)):
        settle = number_of(p, item, "settle", k, "a positive number of seconds")
        if settle is not None and not settle > 0:
            p.add(f"{k}.settle", f"expected a positive number of seconds, got {settle!r}")
        points.append((label, settle, pairs))
    spec = {}
    for name, form in (("settle", "positive"), ("amplitude", "positive"), ("f_min", "positive"),
                       ("f_max", "positive")):
        v = number_of(p, tbl, name, "margins", _MARGINS_KEYS[name])
        if v is not None:
            if not v > 0:
                p.add(f"margins.{name}", f"expected {_MARGINS_KEYS[name]}, got {v!r}")
            else:
                spec[name] = v
    if spec.get("f_max", 250.0) <= spec.get("f_min", 0.5):
        p.add("margins.f_max", f"expected {_MARGINS_KEYS['f_max']}, got "
                               f"{spec.get('f_max', 250.0)!r} against f_min "
                               f"{spec.get('f_min', 0.5)!r}")
    transient = number_of(p, tbl, "transient_periods", "margins",
                          _MARGINS_KEYS["transient_periods"])
    if transient is not None:
        if transient < 0.1:
            p.add("margins.transient_periods",
                  f"expected {_MARGINS_KEYS['transient_periods']}, got {transient!r}")
        else:
            spec["transient_periods"] = (int(transient) if float(transient).is_integer()
                                         else float(transient))
    for name, least in (("frequencies", 40), ("periods", 1)):
        v = integer_of(p, tbl, name, "margins", _MARGINS_KEYS[name], least)
        if v is not None:
            spec[name] = v
    variants: list[str] = []
    known = tuple(variant_names)
    for i, v in enumerate(tbl.get("variants", [])
                          if isinstance(tbl.get("variants", []), list) else [None]):
        if v not in known:
            p.add(f"margins.variants[{i}]", f"unknown variant {v!r}; variants: "
                                            f"{', '.join(known) or 'none'}")
        elif v not in variants:
            variants.append(v)
    return MarginsSpec(joints=tuple(joints), points=tuple(points),
                       variants=tuple(variants), **spec)
