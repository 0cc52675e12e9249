"""What the margin condition costs a tuning candidate, on the compiled lane and on the
Python loop, against the three conditions of the shipped tuning procedure.

Usage::

    python benchmarks/bench_margins.py [--scenario scenarios/tuning_fntsmc_leso_robust.toml]
                                       [--gains scenarios/gains/tuned_fntsmc_leso.toml]
                                       [--fmus native] [--repeat 2] [--json PATH]

Measured in the same run, best of ``--repeat`` (the machine is shared), CPU
(``time.process_time``) and wall, on one candidate (the shipped gains of ``--gains``):

* **margin condition, lane**: the candidate's loops measured at every ``[margins]`` point,
  the joints injected together (one run a point, no linearity check,
  :meth:`~cam_cosim.margins.measure.LoopMeter.peaks_together`), as the tuning's margin
  condition does it: on a held :class:`~cam_cosim.margins.measure.LoopMeter` (FMUs
  instantiated once per worker, reset between candidates), the injection run by the
  compiled stepping lane;
* **margin condition, Python loop**: the same with the lane off
  (``JacobiAlgorithm.use_lane = False``): Python sets the injection before every step;
* **one joint at a time, lane**: the measurement of ``cam-cosim margins`` (one run a joint
  and point, no linearity check, the sensitivity peak only), which the condition used
  before the joints were injected together;
* **conditions**: the candidate on the procedure's three conditions
  (:class:`~cam_cosim.tuning.objective.TuningObjective` without a cutoff, the lane on);
* **candidate with the margin condition**: the same objective with the condition (what a
  candidate of ``tuning_*_robust.toml`` costs when it finishes its conditions).

Printed: each cost, *Python loop / lane* (what the lane saves the margin condition) and
*margin / conditions* (issue 33 asks for at most 1).
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

import cam_cosim  # noqa: E402
from cam_cosim.engine import algorithm  # noqa: E402
from cam_cosim.margins.measure import LoopMeter  # noqa: E402
from cam_cosim.tuning.margin_condition import margin_condition_of  # noqa: E402
from cam_cosim.tuning.objective import TuningObjective  # noqa: E402
from cam_cosim.tuning.tuning import tuning_conditions  # noqa: E402


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return (time.perf_counter() - w, time.process_time() - c), out


def _candidate(spec, gains: Path) -> list[float]:
    doc = tomllib.loads(gains.read_text())
    return [float(doc[name.split(".", 1)[0]][name.split(".", 1)[1]]) for name in spec.names]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/tuning_fntsmc_leso_robust.toml")
    parser.add_argument("--gains", default="scenarios/gains/tuned_fntsmc_leso.toml")
    parser.add_argument("--fmus", default="native")
    parser.add_argument("--repeat", type=int, default=2)
    add_json_argument(parser)
    args = parser.parse_args(argv)
    figures = Figures("bench_margins")
    scenario = cam_cosim.load_scenario(args.scenario, run=False, tuning=True, fmus=args.fmus)
    resolved = scenario.tuning
    spec = resolved.system.tune
    x = _candidate(spec, Path(args.gains))
    params = dict(zip(spec.names, x))
    margins = resolved.system.margins
    n_joints = len(margins.joints)
    n = len(margins.points)
    seconds = sum((margins.settle if s is None else s)
                  + (margins.transient_periods + margins.periods * n_joints) / margins.f_min
                  for _name, s, _pairs in margins.points)
    seconds_apart = sum((margins.settle if s is None else s)
                        + (margins.transient_periods + margins.periods) / margins.f_min
                        for _name, s, _pairs in margins.points) * n_joints
    best: dict[str, tuple[float, float]] = {}
    ms = {}

    def keep(key, cost):
        best[key] = min(best.get(key, (1e9, 1e9)), cost, key=lambda c: c[1])

    conditions = tuning_conditions(resolved, spec, scenario.tuning_variants)
    plain = TuningObjective(resolved, spec, conditions)
    with_margin = TuningObjective(resolved, spec, conditions,
                                  margin=margin_condition_of(resolved, spec))
    with LoopMeter(resolved, margins) as meter:
        meter.peaks_together(params)   # FMUs loaded, lane built
        plain.evaluate(x)
        with_margin.evaluate(x)
        for _ in range(args.repeat):
            for key, lane in (("margin_lane", True), ("margin_python", False)):
                algorithm.JacobiAlgorithm.use_lane = lane
                cost, (got, problems) = _timed(lambda: meter.peaks_together(params))
                if problems:
                    raise SystemExit(f"cannot measure: {problems[0].message}")
                keep(key, cost)
                ms[key] = max(r.ms for pts in got.values() for r in pts.values())
            algorithm.JacobiAlgorithm.use_lane = True
            cost, (got, problems) = _timed(lambda: meter.measure(
                parameters=params, linearity=False, ms_only=True))
            keep("apart_lane", cost)
            ms["apart_lane"] = max(m.margins.ms for pts in got.values() for m in pts.values())
            algorithm.JacobiAlgorithm.use_lane = True
            cost, ev = _timed(lambda: plain.evaluate(x))
            keep("conditions", cost)
            figures["conditions_objective"] = ev.value
            cost, ev = _timed(lambda: with_margin.evaluate(x))
            keep("candidate_with_margin", cost)
            figures["candidate_with_margin_objective"] = ev.value
            figures["candidate_with_margin_status"] = ev.status
    plain.close()
    with_margin.close()
    assert ms["margin_lane"] == ms["margin_python"], "the lane measured another Ms"
    print(f"{args.scenario} ({args.fmus}), the candidate {args.gains}: the margin condition "
          f"= {n} runs ({n_joints} joints together at each of {len(margins.points)} points, "
          f"{seconds:g} s simulated), worst Ms {ms['margin_lane']:.4g} (one joint at a "
          f"time: {n * n_joints} runs, {seconds_apart:g} s, worst Ms "
          f"{ms['apart_lane']:.4g}); best of {args.repeat}")
    for key, (wall, cpu) in best.items():
        figures[f"{key}.wall_s"] = wall
        figures[f"{key}.cpu_s"] = cpu
        print(f"  {key:22s} wall {wall:7.3f} s   CPU {cpu:7.3f} s")
    figures["candidate_ms"] = ms["margin_lane"]
    figures["candidate_ms_apart"] = ms["apart_lane"]
    figures["margin_runs"] = n
    figures["margin_simulated_s"] = seconds
    figures["apart_simulated_s"] = seconds_apart
    figures["apart_over_together_cpu"] = best["apart_lane"][1] / best["margin_lane"][1]
    figures["python_over_lane_cpu"] = best["margin_python"][1] / best["margin_lane"][1]
    figures["margin_lane_over_conditions_cpu"] = (best["margin_lane"][1]
                                                  / best["conditions"][1])
    figures["margin_python_over_conditions_cpu"] = (best["margin_python"][1]
                                                    / best["conditions"][1])
    figures["with_over_without_cpu"] = (best["candidate_with_margin"][1]
                                        / best["conditions"][1])
    print(f"  margin condition, Python loop / lane (CPU): {figures['python_over_lane_cpu']:.1f}")
    print(f"  one joint at a time / together (CPU): {figures['apart_over_together_cpu']:.2f}")
    print(f"  margin condition / the three conditions (CPU): lane "
          f"{figures['margin_lane_over_conditions_cpu']:.2f}, Python loop "
          f"{figures['margin_python_over_conditions_cpu']:.2f}")
    print(f"  a candidate with / without the margin condition (CPU): "
          f"{figures['with_over_without_cpu']:.2f}")
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
