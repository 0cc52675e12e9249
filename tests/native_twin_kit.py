"""Drive a native FMU and its pythonfmu twin side by side, and say where they differ.

Used by tests/test_native.py (property tests: random parameters and inputs, many steps) and
handy at a prompt while writing a C twin::

    python tests/native_twin_kit.py pid 20      # 20 random cases of the pid twin

Both FMUs run through cam-cosim's own importer (:class:`cam_cosim.slave.FmuSlave`), the same
calls in the same order; every Real variable of both is read after initialization and after
every step, and the two records must be equal (NaN equal to NaN).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cam_cosim.errors import FmuCallError
from cam_cosim.fmu_build import ensure_built
from cam_cosim.native_build import ensure_native
from cam_cosim.slave import FmuSlave

__all__ = ["TwinCase", "PROFILES", "random_case", "run_twin", "compare", "first_difference"]


@dataclass
class TwinCase:
    """One run: parameter values, a step size, a number of steps and the inputs per step."""

    parameters: dict
    h: float
    steps: int
    inputs: Callable[[int], dict]  # step k -> {input name: value}, set before step k
    start: float = 0.0
    description: str = ""


@dataclass
class Profile:
    """How to draw random cases of one FMU.

    ``parameters(rng, declared)`` returns the parameter values to set (``declared`` maps
    each parameter to its start value); ``input_scale`` is the size of each input's random
    walk per step (default ``default_scale``); ``steps`` and ``steps_sizes`` the horizon.
    """

    parameters: Callable[[np.random.Generator, dict], dict] | None = None
    input_scale: dict = field(default_factory=dict)
    default_scale: float = 0.1
    input_offset: dict = field(default_factory=dict)
    steps: int = 300
    step_sizes: tuple = (1e-3, 1e-4, 5e-4)


def _scaled(rng, declared, low=0.5, high=1.5, skip=()):
    out = {}
    for name, start in declared.items():
        if name in skip or isinstance(start, int):
            continue
        out[name] = float(start) * float(rng.uniform(low, high)) if start else 0.0
    return out


def _pid_parameters(rng, declared):
    p = _scaled(rng, declared)
    p["kff"] = float(rng.uniform(-0.1, 0.1))
    p["use_dq"] = int(rng.integers(0, 2))
    return p


#: Per-FMU ways of drawing cases; an FMU without an entry gets the defaults.
PROFILES: dict[str, Profile] = {
    "pid": Profile(parameters=_pid_parameters, input_scale={"ddq_ref": 1.0}),
}


def _declared_parameters(slave: FmuSlave) -> dict:
    out = {}
    for v in slave.model_description.modelVariables:
        if v.causality == "parameter":
            out[v.name] = int(v.start) if v.type == "Integer" else float(v.start)
    return out


def random_case(name: str, seed: int) -> TwinCase:
    """A random case of the built-in FMU ``name``, a pure function of ``seed``."""
    rng = np.random.default_rng(seed)
    profile = PROFILES.get(name, Profile())
    probe = FmuSlave(ensure_built(name), "probe")
    try:
        declared = _declared_parameters(probe)
        inputs = [v.name for v in probe.model_description.modelVariables
                  if v.causality == "input" and v.type == "Real"]
    finally:
        probe.close()
    params = (profile.parameters or (lambda r, d: _scaled(r, d, 0.8, 1.25)))(rng, declared)
    h = float(rng.choice(profile.step_sizes))
    steps = profile.steps
    scales = np.array([profile.input_scale.get(i, profile.default_scale) for i in inputs])
    offsets = np.array([profile.input_offset.get(i, 0.0) for i in inputs])
    walk = np.cumsum(rng.normal(size=(steps + 1, len(inputs))) * scales, axis=0) + offsets
    table = {k: dict(zip(inputs, map(float, walk[k]))) for k in range(steps + 1)}
    return TwinCase(params, h, steps, table.__getitem__, description=f"{name} seed {seed}")


def run_twin(path, case: TwinCase, *, name="twin", state_check: int | None = None):
    """Run one FMU through a case; return (record, status text or None).

    The record has one row per communication point (after initialization, then after each
    step), every Real variable in value-reference order. A failing call ends the record and
    its message is returned. ``state_check = k`` saves the FMU state after step ``k``, runs
    20 steps, restores the state (through serialize/deserialize) and runs them again, so the
    record holds the replayed rows.
    """
    slave = FmuSlave(path, name)
    md = slave.model_description
    reals = [v for v in md.modelVariables if v.type == "Real"]
    by_name = {v.name: v for v in md.modelVariables}
    vrs = [v.valueReference for v in reals]
    rows = []
    error = None
    try:
        slave.instantiate()
        slave.setup_experiment(case.start)
        _set(slave, by_name, case.parameters)
        slave.enter_initialization_mode()
        _set(slave, by_name, case.inputs(0))
        slave.exit_initialization_mode()
        rows.append(slave.get_real_values(vrs).copy())
        k = 0
        saved = None
        while k < case.steps:
            _set(slave, by_name, case.inputs(k))
            t = case.start + k * case.h
            slave.do_step(t, case.h)
            k += 1
            rows.append(slave.get_real_values(vrs).copy())
            if state_check is not None and k == state_check and saved is None:
                state = slave.get_state()
                data = slave.serialize_state(state)
                slave.free_state(state)
                saved = (k, data, len(rows))
            elif saved is not None and saved[1] is not None and k == saved[0] + 20:
                restored = slave.deserialize_state(saved[1])
                slave.set_state(restored)
                slave.free_state(restored)
                k = saved[0]
                del rows[saved[2]:]
                saved = (k, None, None)
    except FmuCallError as exc:
        error = " | ".join(exc.log) if exc.log else str(exc)
    finally:
        slave.close()
    return (np.array(rows) if rows else np.zeros((0, len(vrs)))), [v.name for v in reals], error


def _set(slave, by_name, values: dict):
    reals = [(by_name[n].valueReference, float(v)) for n, v in values.items()
             if by_name[n].type == "Real"]
    ints = [(by_name[n].valueReference, int(v)) for n, v in values.items()
            if by_name[n].type == "Integer"]
    if reals:
        slave.set_real_values([r for r, _ in reals], [v for _, v in reals])
    if ints:
        slave.set_integer([r for r, _ in ints], [v for _, v in ints])


def first_difference(a: np.ndarray, b: np.ndarray, names: list[str]) -> str | None:
    """Where two records first differ (NaN equal to NaN), or None if they are equal."""
    if a.shape != b.shape:
        return f"records of {a.shape[0]} and {b.shape[0]} rows"
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    if same.all():
        return None
    row, col = np.argwhere(~same)[0]
    x, y = a[row, col], b[row, col]
    ulps = abs(int(np.float64(x).view(np.int64)) - int(np.float64(y).view(np.int64)))
    return (f"row {row}, {names[col]}: python {x!r}, native {y!r} "
            f"({ulps} ulp{'s' if ulps != 1 else ''}; {int((~same).sum())} values differ)")


def compare(name: str, case: TwinCase, state_check: int | None = None) -> str | None:
    """Run both twins through a case; None if identical, else what differs."""
    py, names, py_error = run_twin(ensure_built(name), case, name="py",
                                   state_check=state_check)
    c, _, c_error = run_twin(ensure_native(name), case, name="c", state_check=state_check)
    if (py_error is None) != (c_error is None):
        return f"python error {py_error!r}, native error {c_error!r}"
    diff = first_difference(py, c, names)
    if diff:
        return diff
    if py_error is not None and not _same_message(py_error, c_error):
        return f"messages differ: python {py_error!r}, native {c_error!r}"
    return None


def _same_message(py: str, c: str) -> bool:
    # pythonfmu wraps the exception text; the native message must be contained in it.
    return c.split(" | ")[-1].strip() in py


if __name__ == "__main__":  # pragma: no cover - a developer's tool
    fmu = sys.argv[1]
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    bad = 0
    for seed in range(count):
        case = random_case(fmu, seed)
        result = compare(fmu, case, state_check=case.steps // 2)
        print(f"{case.description} (h = {case.h:g}): {result or 'identical'}")
        bad += result is not None
    sys.exit(1 if bad else 0)
