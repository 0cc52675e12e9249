"""What one margin measurement costs: a joint at an operating point, two runs (the
amplitude and half of it), against the same runs without the injection.

Usage::

    python benchmarks/bench_margins.py [--scenario scenarios/case_b.toml] [--variant pid]
                                       [--fmus native] [--repeat 2] [--json PATH]

Measured in the same run, best of ``--repeat`` (the machine is shared):

* **measurement**: :func:`cam_cosim.margins.measure.measure_variant` on one joint at one
  point (the scenario's first), wall and CPU (``time.process_time``) per measurement, as the
  measurement itself reports them; *no_linearity*: the same without the half-amplitude run
  (what the tuning's margin condition runs);
* **plain Python loop**: the same two runs' length (settle + transient and measured periods)
  of the variant through :class:`~cam_cosim.engine.execution.Execution` with the compiled
  lane off and no injection: *measurement / plain* is what the injection adds;
* **lane**: one such run on the compiled stepping lane (native FMUs only): *plain / lane*
  is what stepping from Python costs, the room a lane-side injection would have.

Printed: the per-measurement cost, the ratios, and the cost of one tuning candidate's
margin condition (every joint at every point).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

import cam_cosim  # noqa: E402
from cam_cosim.engine.execution import Execution  # noqa: E402
from cam_cosim.margins.measure import measure_variant  # noqa: E402


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/case_b.toml")
    parser.add_argument("--variant", default="pid")
    parser.add_argument("--fmus", default="native")
    parser.add_argument("--repeat", type=int, default=2)
    add_json_argument(parser)
    args = parser.parse_args(argv)
    figures = Figures("bench_margins")
    scenario = cam_cosim.load_scenario(args.scenario, variants=[args.variant], fmus=args.fmus)
    resolved = scenario.variant(args.variant)
    full = resolved.system.margins
    spec = dataclasses.replace(full, joints=full.joints[:1], points=full.points[:1])
    name, settle, pairs = spec.points[0]
    settle = spec.settle if settle is None else settle
    seconds = settle + (spec.transient_periods + spec.periods) / spec.f_min
    best = {}
    for _ in range(args.repeat):
        measured, problems = measure_variant(resolved, spec, variant=args.variant)
        if problems:
            raise SystemExit(f"cannot measure: {problems[0].message}")
        m = measured[spec.joints[0].name][name]
        best["measurement"] = min(best.get("measurement", (1e9, 1e9)), (m.wall_s, m.cpu_s))
        one = measure_variant(resolved, spec, variant=args.variant, linearity=False)[0]
        m1 = one[spec.joints[0].name][name]
        best["no_linearity"] = min(best.get("no_linearity", (1e9, 1e9)), (m1.wall_s, m1.cpu_s))
        with Execution(resolved) as ex:
            ex.algorithm.use_lane = False
            got = [_timed(lambda: ex.run(parameters=dict(pairs), stop=seconds))
                   for _ in range(2)]
            plain = (sum(g[0] for g in got), sum(g[1] for g in got))
            best["plain"] = min(best.get("plain", (1e9, 1e9)), plain)
            ex.algorithm.use_lane = True
            lane = _timed(lambda: ex.run(parameters=dict(pairs), stop=seconds))
            best["lane"] = min(best.get("lane", (1e9, 1e9)), (2 * lane[0], 2 * lane[1]))
    n = len(full.joints) * len(full.points)
    print(f"{args.scenario} {args.variant} ({args.fmus}): one measurement = 2 runs of "
          f"{seconds:g} s simulated, best of {args.repeat}")
    for key, (wall, cpu) in best.items():
        figures[f"{key}.wall_s"] = wall
        figures[f"{key}.cpu_s"] = cpu
        print(f"  {key:12s} wall {wall:7.3f} s   CPU {cpu:7.3f} s")
    figures["measurement_over_plain_cpu"] = best["measurement"][1] / best["plain"][1]
    figures["plain_over_lane_cpu"] = best["plain"][1] / best["lane"][1]
    figures["candidate_measurements"] = n
    figures["candidate_cpu_s"] = n * best["measurement"][1]
    figures["candidate_cpu_s_no_linearity"] = n * best["no_linearity"][1]
    print(f"  measurement / plain Python loop (CPU): {figures['measurement_over_plain_cpu']:.2f}")
    print(f"  plain Python loop / lane (CPU): {figures['plain_over_lane_cpu']:.1f}")
    print(f"  a candidate's margin condition ({n} measurements): "
          f"{figures['candidate_cpu_s']:.1f} s CPU, without the linearity check (as the "
          f"tuning's margin condition) {figures['candidate_cpu_s_no_linearity']:.1f} s")
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
