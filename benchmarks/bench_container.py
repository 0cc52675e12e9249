"""Case B as one container FMU under FMPy, against our master on the same native FMUs.

Usage::

    python benchmarks/bench_container.py [--pairs 5] [--variant fntsmc_leso]
                                         [--agreement] [--json PATH]

Exports ``scenarios/case_b.toml``'s variant (5 s, 0.1 ms steps, native FMUs) with
:func:`cam_cosim.export_container` three times, once per scheduling of the FMU Manipulation
Toolbox (``parallel``, the export's; ``multithread``; ``sequential``), and runs, interleaved,
``--pairs`` times each (the machine is shared; interleaving keeps a slow spell from
favouring one):

* **ours**: :func:`cam_cosim.run` of the variant (instantiation included; the compiled
  stepping lane, as ``cam-cosim run`` does);
* **fmpy**: ``fmpy.simulate_fmu`` of the parallel container, extracted once, at the
  scenario's step (50 000 calls of ``fmi2DoStep``, FMPy recording every one);
* **fmpy_1ms**: the same at the scenario's recording interval (5 000 calls, ten container
  steps each: the same values at those times);
* **ours_on_container**: our master stepping the parallel container at the scenario's step
  (the round trip: a scenario of one FMU), for the container's own cost without FMPy's;
* **multithread**, **sequential**: the other two schedulings at the scenario's step.

Prints the median of the per-pair ratios over ours and, for each scheduling, the largest
difference of the recorded variables from ours (0 means bit for bit).

``--agreement`` also exports every variant of Case B and of Case C (35 s, three rates, the
flight loop), runs each container under FMPy at the scenario's step over the whole run and
compares every recorded variable at every recorded time with our run; and, for Case C's
``fntsmc_leso``, the container with the scenario's order of FMUs instead of the export's
(what the initialization order changes).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

import cam_cosim  # noqa: E402
from cam_cosim.engine.execution import Execution  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCHEDULINGS = ("parallel", "multithread", "sequential")


def _quiet(*args) -> None:
    """An FMPy logger that keeps the runtime's three instantiation lines off the output."""


def _fmpy(path, stop: float, interval: float, outputs=None):
    from fmpy import simulate_fmu

    t0 = time.perf_counter()
    result = simulate_fmu(str(path), stop_time=stop, output_interval=interval,
                          logger=_quiet, output=outputs)
    return time.perf_counter() - t0, result


def _difference(result, ours, names=None) -> float:
    """Largest |FMPy - ours| over the recorded variables (all, or ``names``) at our
    recorded times."""
    # FMPy counts its own time (start + n * interval): at a coarser interval than the step
    # it can differ from ours, start + k * step, in the last bit; the rows are the same.
    index = np.searchsorted(result["time"], ours["time"] - 1e-9)
    rows = result[index]
    assert np.max(np.abs(rows["time"] - ours["time"])) < 1e-9
    return max(float(np.max(np.abs(rows[n] - ours[n]))) for n in names or ours.dtype.names[1:])


def _extracted(path: Path, into: Path) -> Path:
    with zipfile.ZipFile(path) as zf:
        zf.extractall(into)
    return into


def _timing(args, figures: Figures, tmp: Path) -> None:
    scenario = cam_cosim.load_scenario(ROOT / "scenarios" / "case_b.toml",
                                       variants=[args.variant], fmus="native")
    resolved = scenario.variant()
    sim = resolved.system.simulation
    every = resolved.record_every * sim.step
    folders = {}
    for scheduling in SCHEDULINGS:
        t0 = time.perf_counter()
        done = cam_cosim.export_container(resolved, tmp / f"{scheduling}.fmu",
                                          scheduling=scheduling)
        figures[f"build_s.{scheduling}"] = time.perf_counter() - t0
        folders[scheduling] = _extracted(done.path, tmp / scheduling)
    ours = cam_cosim.run(scenario, args.variant).data   # warm: imports, extraction
    # Our master stepping the container (the round trip), for the container's own cost.
    names = ", ".join(f'"system.{n}"' for n in ours.dtype.names[1:])
    one = tmp / "one.toml"
    one.write_text(f'[simulation]\nstop = {sim.stop!r}\nstep = {sim.step!r}\n\n'
                   f'[instances.system]\nfmu = "{tmp / "parallel.fmu"}"\n\n'
                   f'[record]\ninterval = {every!r}\nvariables = [{names}]\n')
    round_trip = cam_cosim.load_scenario(one)
    walls: dict[str, list[float]] = {k: [] for k in ("ours", "fmpy", "fmpy_1ms",
                                                     "ours_on_container", "multithread",
                                                     "sequential")}
    differences: dict[str, float] = {}
    angles: dict[str, float] = {}
    for _ in range(args.pairs):
        t0 = time.perf_counter()
        ours = cam_cosim.run(scenario, args.variant).data
        walls["ours"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        again = cam_cosim.run(round_trip).data
        walls["ours_on_container"].append(time.perf_counter() - t0)
        differences["ours_on_container"] = max(
            differences.get("ours_on_container", 0.0),
            max(float(np.max(np.abs(again[f"system.{n}"] - ours[n])))
                for n in ours.dtype.names[1:]))
        angles["ours_on_container"] = 0.0
        for name, folder, interval in (("fmpy", folders["parallel"], sim.step),
                                       ("fmpy_1ms", folders["parallel"], every),
                                       ("multithread", folders["multithread"], sim.step),
                                       ("sequential", folders["sequential"], sim.step)):
            wall, result = _fmpy(folder, sim.stop, interval)
            walls[name].append(wall)
            differences[name] = max(differences.get(name, 0.0), _difference(result, ours))
            angles[name] = max(angles.get(name, 0.0),
                               _difference(result, ours, ["arm.q1", "arm.q2"]))
    steps = resolved.n_steps
    print(f"Case B {args.variant}, native FMUs, {sim.stop} s, {steps} steps, "
          f"{args.pairs} interleaved pairs (median)")
    for name, values in walls.items():
        median = statistics.median(values)
        figures[f"{name}.median_s"] = median
        print(f"  {name:17s} {median:8.3f} s   {1e6 * median / steps:7.2f} us/step")
    for name in walls:
        if name != "ours":
            ratio = statistics.median(c / o for c, o in zip(walls[name], walls["ours"]))
            figures[f"ratio.{name}_over_ours"] = ratio
            figures[f"max_abs_difference.{name}"] = differences[name]
            figures[f"max_abs_difference_q_rad.{name}"] = angles[name]
            print(f"  {name:17s} / ours {ratio:7.2f}x   max |container - ours| = "
                  f"{differences[name]:.3g}" + ("  (bit for bit)" if differences[name] == 0
                                                else f" (joint angles {angles[name]:.3g} "
                                                     "rad)"))


def _scenario_order(nodes, first, edges, values):
    return sorted(nodes, key=lambda n: n not in first), []


def _agreement(figures: Figures, tmp: Path) -> None:
    print("Every variant, the whole run, FMPy at the scenario's step against our run:")
    cases = (("case_b", ROOT / "scenarios" / "case_b.toml"),
             ("case_c", ROOT / "scenarios" / "case_c.toml"))
    for case, path in cases:
        scenario = cam_cosim.load_scenario(path, fmus="native")
        for variant, resolved in scenario.variants.items():
            with Execution(resolved) as execution:
                ours = execution.run().data
            sim = resolved.system.simulation
            done = cam_cosim.export_container(resolved, tmp / f"{case}_{variant}.fmu")
            names = list(ours.dtype.names[1:])
            _, result = _fmpy(done.path, sim.stop, sim.step, names)
            difference = _difference(result, ours)
            figures[f"agreement.{case}.{variant}.max_abs_difference"] = difference
            figures[f"agreement.{case}.{variant}.columns"] = len(names)
            figures[f"agreement.{case}.{variant}.rows"] = len(ours)
            print(f"  {case} {variant:18s} {len(names):2d} variables x {len(ours)} times: "
                  f"max |container - ours| = {difference:.3g}")
            if case == "case_c" and variant == "fntsmc_leso":
                plain = cam_cosim.export_container(resolved, tmp / "scenario_order.fmu",
                                                   order=_scenario_order)
                _, result = _fmpy(plain.path, sim.stop, sim.step, names)
                index = np.searchsorted(result["time"], ours["time"] - 1e-9)
                for name in ("quad.z", "autopilot.w1"):
                    d = np.abs(result[index][name] - ours[name])
                    first = float(ours["time"][np.flatnonzero(d)[0]]) if d.any() else None
                    figures[f"scenario_order.{name}.max_abs_difference"] = float(d.max())
                    figures[f"scenario_order.{name}.first_time_s"] = first
                    print(f"    with the scenario's order of FMUs: {name} differs by up to "
                          f"{d.max():.3g} (from t = {first} s)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--variant", default="fntsmc_leso")
    parser.add_argument("--agreement", action="store_true",
                        help="also compare every variant of Case B and Case C")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    figures = Figures("bench_container")
    with tempfile.TemporaryDirectory() as tmp:
        _timing(args, figures, Path(tmp))
        if args.agreement:
            _agreement(figures, Path(tmp))
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
