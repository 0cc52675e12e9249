"""Case C's real-time factor through the FMUs, beside Case B's, and the FMI call budget.

Usage::

    python benchmarks/bench_case_c.py [--stop 3] [--repeat 3] [--json PATH]

For each scenario (its first variant, FNTSMC-LESO with the Table 2 gains), measured in the
same run with :func:`time.perf_counter`, best of ``--repeat`` reused runs, the scenarios
interleaved:

* **real-time factor**: simulated seconds per wall second (target: Case C at least 20);
* **us per FMU-step**: wall time over the number of ``fmi2DoStep`` calls of all instances
  (each instance steps every ``rate`` base steps), master included;
* **us per base step**.

Then the budget that decides the target: the cheapest FMU-step the master can make -- one
batched ``fmi2GetReal``, one ``fmi2SetReal`` and one ``fmi2DoStep`` on the simplest
built-in FMU (the joint reference, whose model is a few arithmetic operations) in a bare
loop -- times the FMU-steps a simulated second needs gives the lowest wall time per
simulated second, hence the highest real-time factor any master could reach with these
FMUs at this layout; the same for the single-rate layout (every FMU at 0.1 ms) and for
everything at 1 ms.

The horizon (``--stop``, default 3 s of the 35) is shortened for time; the cost per
simulated second of Case C is the same over the flight and the arm's motion (fixed steps,
no event iteration), which the run checks by timing a second horizon too.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

from cam_cosim.engine.execution import Execution  # noqa: E402
from cam_cosim.scenario.load import load_scenario  # noqa: E402
from cam_cosim.fmi.slave import RealBuffer  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
CASES = (("case_b", SCENARIOS / "case_b.toml"), ("case_c", SCENARIOS / "case_c.toml"),
         ("case_c_coupled", SCENARIOS / "rigid" / "case_c_coupled.toml"))

#: Target real-time factor of Case C.
TARGET_RTF = 20.0


def fmu_steps(resolved, n_steps: int) -> int:
    """``fmi2DoStep`` calls of a run of ``n_steps`` base steps."""
    return sum(-(-n_steps // rate) for rate in resolved.rates)


def call_floor(repeat: int, calls: int = 20000) -> float:
    """Seconds of a GetReal of one output and a DoStep on a joint reference (no inputs)."""
    scenario = load_scenario(SCENARIOS / "case_b.toml")
    resolved = next(iter(scenario.variants.values()))
    best = float("inf")
    with Execution(resolved) as execution:
        execution.run(stop=0.01, raise_errors=True)   # instantiated and initialized
        slave = execution.slaves["ref1"]
        slave.reset()
        slave.setup_experiment(0.0, 1e9)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        index = resolved.index
        out = RealBuffer([index.variable("ref1.q_ref").value_reference])
        h = 1e-4
        for _ in range(repeat):
            t0 = time.perf_counter()
            for k in range(calls):
                slave.get_real(out)
                slave.do_step(k * h, h)
            best = min(best, (time.perf_counter() - t0) / calls)
        slave.terminate()
    return best


def set_floor(repeat: int, calls: int = 20000) -> float:
    """Seconds of one batched ``fmi2SetReal`` of one input (a controller's ``q``)."""
    scenario = load_scenario(SCENARIOS / "case_b.toml")
    resolved = next(iter(scenario.variants.values()))
    best = float("inf")
    with Execution(resolved) as execution:
        execution.run(stop=0.01, raise_errors=True)
        slave = execution.slaves["ctrl1"]
        slave.reset()
        slave.setup_experiment(0.0, 1e9)
        slave.enter_initialization_mode()
        slave.exit_initialization_mode()
        buf = RealBuffer([resolved.index.variable("ctrl1.q").value_reference])
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(calls):
                slave.set_real(buf)
            best = min(best, (time.perf_counter() - t0) / calls)
        slave.terminate()
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=3.0,
                        help="simulated seconds per run (default 3)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    if args.repeat < 1 or not args.stop > 0:
        parser.error("--repeat must be >= 1 and --stop > 0")
    figures = Figures("bench_case_c")
    figures["stop_s"] = args.stop

    runs = {}
    for name, path in CASES:
        scenario = load_scenario(path)
        variant = next(iter(scenario.variants))
        resolved = scenario.variant(variant)
        runs[name] = (resolved, Execution(resolved))
    times = {name: [] for name in runs}
    try:
        for _ in range(args.repeat):
            for name, (resolved, execution) in runs.items():
                t0 = time.perf_counter()
                execution.run(stop=args.stop, raise_errors=True)
                times[name].append(time.perf_counter() - t0)
        # The cost per simulated second does not depend on the horizon: time twice as long.
        resolved, execution = runs["case_c"]
        t0 = time.perf_counter()
        execution.run(stop=2 * args.stop, raise_errors=True)
        double = time.perf_counter() - t0
    finally:
        for _, execution in runs.values():
            execution.close()

    print(f"{args.stop:g} s simulated per run, best of {args.repeat}, interleaved")
    header = (f"{'scenario':<16} {'step':>7} {'FMUs':>5} {'FMU-steps/s':>12} {'wall s':>8} "
              f"{'RTF':>7} {'us/FMU-step':>12} {'us/step':>8}")
    print(header)
    print("-" * len(header))
    per_second = {}
    for name, (resolved, _) in runs.items():
        sim = resolved.system.simulation
        n = round(args.stop / sim.step)
        calls = fmu_steps(resolved, n)
        wall = min(times[name])
        rtf = args.stop / wall
        per_second[name] = calls / args.stop
        print(f"{name:<16} {sim.step:>7g} {len(resolved.names):>5} {calls / args.stop:>12.0f} "
              f"{wall:>8.3f} {rtf:>7.3f} {wall / calls * 1e6:>12.2f} {wall / n * 1e6:>8.1f}")
        figures[f"{name}.step_s"] = sim.step
        figures[f"{name}.instances"] = len(resolved.names)
        figures[f"{name}.fmu_steps_per_sim_s"] = calls / args.stop
        figures[f"{name}.wall_s"] = wall
        figures[f"{name}.real_time_factor"] = rtf
        figures[f"{name}.us_per_fmu_step"] = wall / calls * 1e6
        figures[f"{name}.us_per_base_step"] = wall / n * 1e6
    scale = double / min(times["case_c"])
    print(f"case_c over {2 * args.stop:g} s took {scale:.2f} x the time of {args.stop:g} s "
          f"(2 if the cost per simulated second is constant)")
    figures["case_c.double_horizon_ratio"] = scale

    floor = call_floor(args.repeat)
    set_cost = set_floor(args.repeat)
    step_floor = floor + set_cost
    print(f"\ncheapest FMU-step (GetReal + DoStep of a joint reference, + one SetReal): "
          f"{floor * 1e6:.2f} + {set_cost * 1e6:.2f} = {step_floor * 1e6:.2f} us")
    figures["floor.get_do_step_us"] = floor * 1e6
    figures["floor.set_real_us"] = set_cost * 1e6
    figures["floor.fmu_step_us"] = step_floor * 1e6
    resolved = runs["case_c"][0]
    n_inst = len(resolved.names)
    layouts = {
        "case_c (multi-rate, as shipped)": per_second["case_c"],
        "case_c, every FMU at 0.1 ms": n_inst / resolved.system.simulation.step,
        "case_c, every FMU at 1 ms": n_inst / 1e-3,
    }
    print(f"{'layout':<34} {'FMU-steps per sim s':>20} {'floor wall per sim s':>21} "
          f"{'best RTF':>9}")
    for label, steps in layouts.items():
        wall = steps * step_floor
        print(f"{label:<34} {steps:>20.0f} {wall * 1e3:>18.1f} ms {1 / wall:>9.2f}")
        key = label.split("(")[0].strip().replace(", ", "_").replace(" ", "_")
        figures[f"budget.{key}.fmu_steps_per_sim_s"] = steps
        figures[f"budget.{key}.best_rtf"] = 1 / wall
    need = 1.0 / (TARGET_RTF * per_second["case_c"])
    print(f"\n{TARGET_RTF:g}x real time at the shipped layout allows {need * 1e6:.2f} us per "
          f"FMU-step; the cheapest one costs {step_floor * 1e6:.2f} us")
    figures["target.rtf"] = TARGET_RTF
    figures["target.us_per_fmu_step_allowed"] = need * 1e6
    ok = args.stop / min(times["case_c"]) >= TARGET_RTF
    print(f"case_c real-time factor {args.stop / min(times['case_c']):.3f} vs target "
          f"{TARGET_RTF:g}: {'PASS' if ok else 'MISS'}")
    figures["target.met"] = bool(ok)
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
