"""The paper's own numbers and captions, as a scenario's ``[paper]`` table gives them.

A scenario that reproduces one of the paper's cases says what the paper reports for it, so
that ``report.html`` (:mod:`cam_cosim.output.report`) sets our metrics beside the paper's and
titles our figures with the paper's captions::

    [paper]
    unit = "deg"                    # the unit of the paper's error values (default: ours)
    values = [
        { metric = "joint1.rmse", value = 0.638, variants = ["table2", "fntsmc_leso"],
          controller = "FNTSMC-LESO", source = "§5, Case C" },
        { metric = "objective", value = 0.013, algorithm = "issa", source = "§5, Case A" },
    ]
    figures = [
        { file = "joint1_angle.png", caption = "Fig. 16: Response of joint 1 in Case C" },
    ]

``metric`` is ``ERROR.KEY`` (an error signal of ``[metrics]`` and a key of
:data:`cam_cosim.scenario.system.ERROR_METRICS`, e.g. ``joint1.rmse``; the paper's "MAE", the
maximum absolute error, is ``max_abs_error``), ``TORQUE.KEY`` (a torque signal and a key of
:data:`~cam_cosim.scenario.system.TORQUE_METRICS`) or ``objective`` (a tuning's best objective, for
an ``algorithm``). ``variants`` are the ``[compare]`` variants the value is set beside
(``base`` for a scenario without variants). ``derived`` (optional) says that the paper
does not print the value itself but what it is computed from (``"percentage"``: "0.492 is
74.66% of it"; ``"difference"``: "0.341 lower than"), and the report says so beside it.
``figures`` lists the figures in the paper's order, each with its caption; a report shows
them first, in that order, with the caption as the title. Nothing here is run or
evaluated: the table is data.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

from ..text import describe
from .schema import DERIVATIONS, expected

__all__ = ["PaperValue", "PaperFigure", "Paper", "parse_paper", "paper_document",
           "paper_for_variant", "derivation_text", "convergence_caption",
           "FIGURE_FILE", "CITATION", "DERIVATIONS"]

#: The paper this project reproduces, as the reports cite it.
CITATION = ("Li Ding, Rui Ma, Zhengtian Wu, Rongzhi Qi and Wenrui Ruan, \u201cOptimal "
            "Joint Space Control of a Cable-Driven Aerial Manipulator\u201d")

#: A figure's file name: letters, digits, ``_``, ``-``, ``.``, ending in ``.png``.
FIGURE_FILE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*\.png$")

_TABLE_KEYS = expected("paper")
_VALUE_KEYS = expected("paper.values")
_FIGURE_KEYS = expected("paper.figures")
_UNITS = ("rad", "deg", "m")


@dataclass(frozen=True)
class PaperValue:
    """One number the paper reports.

    Attributes
    ----------
    metric : str
        ``ERROR.KEY``, ``TORQUE.KEY`` or ``objective``.
    value : float
        The paper's value, in ``unit`` (errors) or as printed (others).
    source : str
        Where the paper gives it.
    variants : tuple of str
        The variants it is set beside.
    algorithm : str or None
        For ``objective``: the tuning algorithm.
    controller : str or None
        The paper's name of the controller.
    unit : str or None
        The unit of an error value (None: the error's own unit in the run).
    derived : str or None
        A key of :data:`DERIVATIONS` when the paper prints not the value but what it is
        computed from.
    key : str
        Where it was written (``paper.values[3]``), for messages.
    """

    metric: str
    value: float
    source: str
    variants: tuple[str, ...] = ()
    algorithm: str | None = None
    controller: str | None = None
    unit: str | None = None
    key: str = "paper.values"
    derived: str | None = None

    @property
    def signal(self) -> str | None:
        """The error or torque signal of ``metric`` (None for ``objective``)."""
        return None if self.metric == "objective" else self.metric.rsplit(".", 1)[0]

    @property
    def stat(self) -> str:
        """The metric key (``rmse``, ``max_abs_error``, ..., ``objective``)."""
        return self.metric.rsplit(".", 1)[-1]


@dataclass(frozen=True)
class PaperFigure:
    """A figure of the paper: the file of ours that draws it, and the paper's caption."""

    file: str
    caption: str


@dataclass(frozen=True)
class Paper:
    """A scenario's ``[paper]`` table."""

    values: tuple[PaperValue, ...] = ()
    figures: tuple[PaperFigure, ...] = ()
    unit: str | None = None

    def caption(self, file: str) -> str | None:
        """The paper's caption of the figure ``file``, or None."""
        return next((f.caption for f in self.figures if f.file == file), None)

    def captions(self) -> dict[str, str]:
        """File name -> caption, in the paper's order."""
        return {f.file: f.caption for f in self.figures}


_describe = describe


def _known_keys(add, tbl: Mapping, key: str, allowed: Mapping[str, str]) -> None:
    for name in tbl:
        if name not in allowed:
            add(f"{key}.{name}", f"unknown key; allowed keys: {', '.join(allowed)}")


def _text(add, tbl: Mapping, name: str, key: str, form: str, required: bool) -> str | None:
    if name not in tbl:
        if required:
            add(f"{key}.{name}", f"missing required key: expected {form}")
        return None
    value = tbl[name]
    if not isinstance(value, str) or not value.strip():
        add(f"{key}.{name}", f"expected {form}, got {_describe(value)}")
        return None
    return value


def parse_paper(value: Any, add: Callable[[str, str], None], *,
                errors: Iterable[str], torques: Iterable[str], variants: Iterable[str],
                algorithms: Iterable[str], error_keys: Iterable[str],
                torque_keys: Iterable[str]) -> Paper | None:
    """Check and read a ``[paper]`` table, reporting every problem through ``add``.

    Parameters
    ----------
    value : Any
        The ``[paper]`` value of the TOML document.
    add : callable
        ``add(key, message)`` records one problem (the scenario's collector).
    errors, torques : iterable of str
        The ``[metrics]`` error and torque signal names.
    variants : iterable of str
        The variant names (``base`` for a scenario without ``[compare]``).
    algorithms : iterable of str
        The tuning algorithms an ``objective`` may name.
    error_keys, torque_keys : iterable of str
        The metric keys of an error and of a torque signal.

    Returns
    -------
    Paper or None
        None when the table is not a table.
    """
    if not isinstance(value, dict):
        add("paper", f"expected a table [paper], got {_describe(value)}")
        return None
    errors, torques = set(errors), set(torques)
    variants, algorithms = list(variants), list(algorithms)
    error_keys, torque_keys = list(error_keys), list(torque_keys)
    _known_keys(add, value, "paper", _TABLE_KEYS)
    unit = _text(add, value, "unit", "paper.unit", _TABLE_KEYS["unit"], False)
    if unit is not None and unit not in _UNITS:
        add("paper.unit", f"expected {_TABLE_KEYS['unit']}, got {unit!r}")
        unit = None

    def items(name: str) -> list:
        raw = value.get(name, [])
        if not isinstance(raw, list):
            add(f"paper.{name}", f"expected {_TABLE_KEYS[name]}, got {_describe(raw)}")
            return []
        return raw

    out_values = []
    for i, item in enumerate(items("values")):
        key = f"paper.values[{i}]"
        if not isinstance(item, dict):
            add(key, f"expected a table {{ metric, value, source, ... }}, got "
                     f"{_describe(item)}")
            continue
        _known_keys(add, item, key, _VALUE_KEYS)
        ok = True
        metric = _text(add, item, "metric", key, _VALUE_KEYS["metric"], True)
        if metric is not None and metric != "objective":
            signal, _, stat = metric.rpartition(".")
            if signal in errors:
                if stat not in error_keys:
                    add(f"{key}.metric", f"{stat!r} is no metric of an error signal; "
                                         f"expected one of {', '.join(error_keys)}")
                    ok = False
            elif signal in torques:
                if stat not in torque_keys:
                    add(f"{key}.metric", f"{stat!r} is no metric of a torque signal; "
                                         f"expected one of {', '.join(torque_keys)}")
                    ok = False
            else:
                known = sorted(errors | torques)
                add(f"{key}.metric", f"{metric!r} names no [metrics] signal; expected "
                                     f"{_VALUE_KEYS['metric']} with a signal of "
                                     f"{', '.join(known) or '(none)'}")
                ok = False
        number = item.get("value")
        if "value" not in item:
            add(f"{key}.value", f"missing required key: expected {_VALUE_KEYS['value']}")
            ok = False
        elif (not isinstance(number, (int, float)) or isinstance(number, bool)
              or number != number or number in (float("inf"), float("-inf"))):
            add(f"{key}.value", f"expected {_VALUE_KEYS['value']}, got {_describe(number)}")
            ok = False
        source = _text(add, item, "source", key, _VALUE_KEYS["source"], True)
        controller = _text(add, item, "controller", key, _VALUE_KEYS["controller"], False)
        own_unit = _text(add, item, "unit", key, _VALUE_KEYS["unit"], False)
        if own_unit is not None and own_unit not in _UNITS:
            add(f"{key}.unit", f"expected {_VALUE_KEYS['unit']}, got {own_unit!r}")
            ok = False
        derived = _text(add, item, "derived", key, _VALUE_KEYS["derived"], False)
        if derived is not None and derived not in DERIVATIONS:
            add(f"{key}.derived", f"expected {_VALUE_KEYS['derived']}, got {derived!r}")
            ok = False
        names: tuple[str, ...] = ()
        if "variants" in item:
            raw = item["variants"]
            if not isinstance(raw, list) or not raw or not all(isinstance(v, str)
                                                               for v in raw):
                add(f"{key}.variants", f"expected {_VALUE_KEYS['variants']}, got "
                                       f"{_describe(raw)}")
                ok = False
            else:
                unknown = [v for v in raw if v not in variants]
                if unknown:
                    add(f"{key}.variants", f"unknown variant(s) {', '.join(unknown)}; the "
                                           f"scenario has {', '.join(variants)}")
                    ok = False
                names = tuple(raw)
        algorithm = None
        if "algorithm" in item:
            algorithm = _text(add, item, "algorithm", key, _VALUE_KEYS["algorithm"], False)
            if algorithm is not None and algorithm not in algorithms:
                add(f"{key}.algorithm", f"expected one of {', '.join(algorithms)}, got "
                                        f"{algorithm!r}")
                ok = False
        if metric == "objective":
            if algorithm is None and "algorithm" not in item:
                add(f"{key}.algorithm", "an objective needs the algorithm it is of")
                ok = False
            if names:
                add(f"{key}.variants", "an objective is a tuning's: name an algorithm, not "
                                       "variants")
                ok = False
        elif metric is not None:
            if "variants" not in item:
                add(f"{key}.variants", f"missing required key: expected "
                                       f"{_VALUE_KEYS['variants']}")
                ok = False
            if "algorithm" in item:
                add(f"{key}.algorithm", "only an objective is of an algorithm")
                ok = False
        if ok and metric is not None and source is not None:
            out_values.append(PaperValue(metric=metric, value=float(number), source=source,
                                         variants=names, algorithm=algorithm,
                                         controller=controller, unit=own_unit or unit,
                                         key=key, derived=derived))
    out_figures = []
    seen: set[str] = set()
    for i, item in enumerate(items("figures")):
        key = f"paper.figures[{i}]"
        if not isinstance(item, dict):
            add(key, f"expected a table {{ file, caption }}, got {_describe(item)}")
            continue
        _known_keys(add, item, key, _FIGURE_KEYS)
        file = _text(add, item, "file", key, _FIGURE_KEYS["file"], True)
        caption = _text(add, item, "caption", key, _FIGURE_KEYS["caption"], True)
        if file is not None and not FIGURE_FILE.match(file):
            add(f"{key}.file", f"expected {_FIGURE_KEYS['file']}, got {file!r}")
            file = None
        if file is not None and file in seen:
            add(f"{key}.file", f"{file!r} has a caption already")
            file = None
        if file is not None and caption is not None:
            seen.add(file)
            out_figures.append(PaperFigure(file, caption))
    return Paper(values=tuple(out_values), figures=tuple(out_figures), unit=unit)


def paper_for_variant(paper: Paper, variant: str | None, as_name: str = "base") -> Paper:
    """The table for a system of one variant (an SSP export): the values set beside
    ``variant`` are set beside ``as_name``, those of other variants left out (objectives,
    which are of an algorithm, are kept)."""
    values = []
    for v in paper.values:
        if not v.variants:
            values.append(v)
        elif variant in v.variants or as_name in v.variants:
            values.append(PaperValue(v.metric, v.value, v.source, (as_name,), v.algorithm,
                                     v.controller, v.unit, v.key, v.derived))
    return Paper(values=tuple(values), figures=paper.figures, unit=paper.unit)


def convergence_caption(paper: "Paper | None", algorithms: Sequence[str]) -> str:
    """The caption of ``convergence.png``: the paper's (Fig. 4, "the three algorithms")
    when the tuning ran the algorithms the paper compares, else one naming those it ran.

    Parameters
    ----------
    paper : Paper or None
        The scenario's ``[paper]`` table.
    algorithms : sequence of str
        The algorithms the tuning ran.
    """
    ran = [a.upper() for a in algorithms]
    theirs = paper.caption("convergence.png") if paper is not None else None
    compared = {v.algorithm for v in (paper.values if paper is not None else ())
                if v.metric == "objective"}
    if theirs and set(algorithms) >= compared and len(algorithms) > 1:
        return theirs
    own = ("Convergence of " + (", ".join(ran[:-1]) + " and " + ran[-1] if len(ran) > 1
                                else ran[0] if ran else "the tuning")
           + ": the best objective against evaluations")
    return own + (f" (the paper's {theirs.split(':')[0]} compares "
                  f"{', '.join(sorted(a.upper() for a in compared))})"
                  if theirs and compared else "")


def derivation_text(value: PaperValue) -> str | None:
    """What the report says of a derived value ("derived from the paper's percentage"),
    or None for a value the paper prints."""
    return DERIVATIONS.get(value.derived) if value.derived is not None else None


def paper_document(paper: Paper) -> dict:
    """The ``[paper]`` table of ``paper`` as TOML data (reads back to an equal Paper)."""
    doc: dict[str, Any] = {}
    if paper.unit is not None:
        doc["unit"] = paper.unit
    values = []
    for v in paper.values:
        entry: dict[str, Any] = {"metric": v.metric, "value": v.value, "source": v.source}
        if v.variants:
            entry["variants"] = list(v.variants)
        if v.algorithm is not None:
            entry["algorithm"] = v.algorithm
        if v.controller is not None:
            entry["controller"] = v.controller
        if v.unit is not None and v.unit != paper.unit:
            entry["unit"] = v.unit
        if v.derived is not None:
            entry["derived"] = v.derived
        values.append(entry)
    doc["values"] = values
    doc["figures"] = [{"file": f.file, "caption": f.caption} for f in paper.figures]
    return doc
