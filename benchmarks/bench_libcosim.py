"""Case B through libcosim and through our master, on the same exported SSP and FMUs.

Usage::

    python benchmarks/bench_libcosim.py [--pairs 5] [--stop 5.0] [--variant fntsmc_leso_hand]
                                        [--json PATH]

Exports one variant of ``scenarios/rigid/case_b.toml`` with :func:`cam_cosim.export_ssp` and runs,
interleaved, ``--pairs`` times each (the machine is shared; interleaving keeps a slow spell
from favouring one):

* **ours**: :class:`cam_cosim.engine.execution.Execution` on the imported SSP, reused
  (``fmi2Reset``, parameters, initialization, the steps, recording every variable at every step:
  the package without our ``cam:Scenario`` annotation, which would carry the scenario's
  ``[record]``);
* **ours, scenario recording**: the same system loaded from the TOML scenario, which records
  its chosen signals every 1 ms (how the product is used);
* **libcosim serial**: ``libcosimpy`` on the same package with the OSP annotation
  ``numWorkerThreads="0"`` as exported, a last-value observer (which reads every variable
  every step), timed over ``simulate_until`` (the FMUs are loaded before the clock starts);
* **libcosim threads**: the same without ``numWorkerThreads``: libcosim's default pool.

With ``--fmus both`` (the default) all of it is done for the pythonfmu FMUs and then for
their native twins (figures prefixed ``pythonfmu.`` and ``native.``); on native FMUs our
master runs its compiled lane.

Prints the median of the per-pair ratios ours / libcosim for each configuration (target:
at most 1.0 against serial) and the largest difference of the joint angles at the stop time
(libcosim against ours).
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import tempfile
import time
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_report import Figures, add_json_argument, ensure_importable  # noqa: E402

ensure_importable()

import cam_cosim  # noqa: E402
from cam_cosim.engine.execution import Execution  # noqa: E402
from cam_cosim.scenario.ssp import SSD_NAME  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _threaded_copy(src: Path, dst: Path) -> Path:
    """The package without ``numWorkerThreads``: libcosim's default thread pool."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == SSD_NAME:
                data = data.replace(b' numWorkerThreads="0"', b"")
            zout.writestr(info, data)
    return dst


def _unannotated_copy(src: Path, dst: Path) -> Path:
    """The package without our ``cam:Scenario`` annotation: imported, it records every
    output connector at every step, as libcosim's last-value observer reads them."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == SSD_NAME:
                data = re.sub(rb'<ssc:Annotation type="org\.cam-cosim\.scenario">.*?'
                              rb'</ssc:Annotation>', b"", data, flags=re.S)
            zout.writestr(info, data)
    return dst


def _libcosim_run(ssp: Path, stop: float, refs: list[int]):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    execution = CosimExecution.from_ssp_file(str(ssp))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    arm = {i.name.decode(): i.index for i in execution.slave_infos()}["arm"]
    t0 = time.perf_counter()
    execution.simulate_until(int(round(stop * 1e9)))
    wall = time.perf_counter() - t0
    q = observer.last_real_values(arm, refs)
    del execution
    return wall, q


def _measure(args, fmus: str, figures: Figures, prefix: str) -> None:
    """Time ours and libcosim's on the exported variant with the ``fmus`` set."""
    scenario = cam_cosim.load_scenario(ROOT / "scenarios" / "rigid" / "case_b.toml",
                                       variants=[args.variant], fmus=fmus)
    with tempfile.TemporaryDirectory() as tmp:
        serial = cam_cosim.export_ssp(scenario.variant(), Path(tmp) / "serial.ssp")
        threads = _threaded_copy(serial, Path(tmp) / "threads.ssp")
        every_step = _unannotated_copy(serial, Path(tmp) / "every_step.ssp")
        ours_scenario = cam_cosim.load_scenario(every_step, stop=args.stop)
        resolved = ours_scenario.variant()
        refs = [resolved.index.variable(f"arm.{v}").value_reference for v in ("q1", "q2")]
        toml = scenario.variant()
        walls: dict[str, list[float]] = {"ours": [], "ours_scenario": [], "serial": [],
                                         "threads": []}
        diff = 0.0
        with Execution(resolved) as execution, Execution(toml) as recorded:
            execution.run()   # warm: extraction, imports
            recorded.run(stop=args.stop)
            for _ in range(args.pairs):
                t0 = time.perf_counter()
                result = execution.run()
                walls["ours"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                recorded.run(stop=args.stop)
                walls["ours_scenario"].append(time.perf_counter() - t0)
                ours_q = [float(result.data[f"arm.{v}"][-1]) for v in ("q1", "q2")]
                for name, path in (("serial", serial), ("threads", threads)):
                    wall, q = _libcosim_run(path, args.stop, refs)
                    walls[name].append(wall)
                    diff = max(diff, *(abs(a - b) for a, b in zip(q, ours_q)))
    steps = int(round(args.stop / resolved.system.simulation.step))
    print(f"Case B {args.variant} on the {fmus} FMUs, {args.stop} s, {steps} steps, "
          f"{args.pairs} interleaved pairs (median)")
    for name in walls:
        med = statistics.median(walls[name])
        figures[f"{prefix}{name}.median_s"] = med
        print(f"  {name:13s} {med:8.3f} s   {1e6 * med / steps:7.1f} us/step")
    for mine in ("ours", "ours_scenario"):
        for name in ("serial", "threads"):
            ratio = statistics.median(o / t for o, t in zip(walls[mine], walls[name]))
            figures[f"{prefix}ratio.{mine}_over_{name}"] = ratio
            print(f"  {mine} / libcosim {name:8s} {ratio:6.2f}x" +
                  ("   (target <= 1.0x)" if name == "serial" else ""))
    figures[f"{prefix}target_met"] = figures[f"{prefix}ratio.ours_over_serial"] <= 1.0
    figures[f"{prefix}max_abs_q_difference_rad"] = diff
    print(f"  joint angles at {args.stop} s: libcosim - ours, max |.| = {diff:.3g} rad")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--stop", type=float, default=5.0, help="stop time (s)")
    parser.add_argument("--variant", default="fntsmc_leso_hand")
    parser.add_argument("--fmus", choices=("pythonfmu", "native", "both"), default="both",
                        help="which set of built-in FMUs to export (default both, one after "
                             "the other)")
    add_json_argument(parser)
    args = parser.parse_args(argv)
    try:
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    except ImportError as exc:
        print(f"libcosimpy is not installed ({exc}): pip install -e '.[test]' on CPython "
              "3.11, x86-64 Linux", file=sys.stderr)
        return 2
    log_output_level(CosimLogLevel.ERROR)
    figures = Figures("bench_libcosim")
    sets = ("pythonfmu", "native") if args.fmus == "both" else (args.fmus,)
    for fmus in sets:
        _measure(args, fmus, figures, prefix="" if len(sets) == 1 else f"{fmus}.")
    figures.write(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
