"""Issue 33's fronts: every tuned run of the campaign measured as the docs report it.

Usage::

    python docs/data/fronts_2026-12-25/evaluate_fronts.py CAMPAIGN_DIR [--monte-carlo best|all|none]
                                                          [--out results.json] [--figure fronts.png]

``CAMPAIGN_DIR`` holds one ``cam-cosim tune`` folder per scenario of ``scenarios/fronts/``
(``front_<controller>_<level>`` and ``plain_itae_<controller>_ms2``; the commands are in
those files). For every run of every folder (its ``issa/run_NN/result.json``: the run's
best candidate), on the native FMUs, with the run's gains set on the controller's variant:

* the sensitivity peaks measured by ``cam-cosim margins scenarios/case_b.toml`` (both holds,
  both joints; Case C's hover is the 0 deg hold): the worst ``Ms``, the least gain and phase
  margins;
* Cases A, B and C (``case_a.toml``, ``case_b.toml``, ``case_c.toml``): each joint's RMSE
  (deg), each torque's ripple (RMS above 5 Hz, N.m), time at the limit (fraction) and
  the limit-cycle flag, and whether the run is smooth by ``tests/test_smooth_gains.py``'s
  contract;
* with ``--monte-carlo``, the number of the 200 arms of ``case_b_montecarlo.toml`` that
  cycle or whose run fails (diverges) (``best``: the best run of each folder only).

Writes ``results.json`` (every figure) and, with matplotlib, ``fronts.png``: Case C's
summed RMSE against the worst Ms, each controller's runs and its front (the best run at
each level).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

import cam_cosim
from cam_cosim.output.metrics import limit_cycle_note
from cam_cosim.tuning import sweeps

ROOT = Path(__file__).resolve().parents[3]
SCENARIOS = ROOT / "scenarios"
#: tests/test_smooth_gains.py's contract: (largest ripple N.m, largest fraction at the limit)
CONTRACT = {"case_a": (0.1, 0.01), "case_b": (0.1, 0.01), "case_c": (1.5, 0.05)}
FOLDER = re.compile(r"^(front|plain_itae)_(fntsmc_leso|ladrc|pid)_(free|ms[0-9p]+)$")


def _level(tag: str) -> float:
    return math.inf if tag == "free" else float(tag[2:].replace("p", "."))


def _runs(folder: Path) -> list[dict]:
    out = []
    for result in sorted((folder / "issa").glob("run_*/result.json")):
        doc = json.loads(result.read_text())
        out.append({"run": doc["run"], "seed": doc["seed"], "objective": doc["fun"],
                    "x": doc["x"]})
    return out


def _margins(variant: str, gains: dict, tmp: Path) -> dict:
    scenario = cam_cosim.load_scenario(SCENARIOS / "case_b.toml", gains, fmus="native",
                                       variants=[variant])
    try:
        doc = cam_cosim.api.measure_margins(scenario, tmp / "margins", variants=[variant],
                                            plots=False, progress=False, page=False,
                                            echo=lambda s: None)
    except cam_cosim.errors.ScenarioError as exc:   # not measurable: unstable at a hold
        return {"ms": math.inf, "gain_margin_db": None, "phase_margin_deg": None,
                "points": 0, "not_measured": str(exc).splitlines()[1].strip()}
    entry = doc["variants"][variant]
    points = [m for joint, pts in entry.items() if joint != "label" for m in pts.values()]

    def least(key):
        values = [m[key] for m in points if m.get(key) is not None]
        return min(values) if values else None
    return {"ms": max(m["ms"] for m in points), "gain_margin_db": least("gain_margin_db"),
            "phase_margin_deg": least("phase_margin_deg"), "points": len(points)}


#: Case A names FNTSMC-LESO's variant after its tuner.
CASE_A_NAMES = {"fntsmc_leso": "issa"}


def _case(case: str, variant: str, gains: dict) -> dict:
    if case == "case_a":
        variant = CASE_A_NAMES.get(variant, variant)
    scenario = cam_cosim.load_scenario(SCENARIOS / f"{case}.toml", gains, fmus="native",
                                       variants=[variant])
    out = cam_cosim.run(scenario, variant)
    if not out.complete:
        return {"complete": False, "error": str(out.error)}
    errors = out.metrics["errors"]
    ripple_max, limit_max = CONTRACT[case]
    torques, smooth = {}, True
    for name, t in out.metrics["torques"].items():
        note = limit_cycle_note(t)
        torques[name] = {"ripple_rms": t["ripple_rms"],
                         "saturated_fraction": t["saturated_fraction"], "flag": note}
        smooth &= (note is None and t["ripple_rms"] <= ripple_max
                   and t["saturated_fraction"] <= limit_max)
    return {"complete": True, "rmse": [errors["joint1"]["rmse"], errors["joint2"]["rmse"]],
            "torques": torques, "smooth": bool(smooth)}


def _monte_carlo(variant: str, gains: dict, tmp: Path) -> int:
    scenario = cam_cosim.load_scenario(SCENARIOS / "case_b_montecarlo.toml", gains,
                                       fmus="native", variants=[variant])
    report = cam_cosim.sweep(scenario, tmp / "mc", workers=2, progress=False, plots=False,
                             variants=[variant], echo=lambda s: None)
    header, rows = sweeps.read_points(tmp / "mc" / sweeps.POINTS_FILE)
    smooth = sweeps._smooth(rows, header, scenario.system.metrics)
    status = header.index("status")
    failed = np.array([row[status] != "ok" for row in rows])   # diverged arms count too
    assert report.jobs == len(rows)
    return int((~smooth | failed).sum())


def evaluate(campaign: Path, monte_carlo: str) -> dict:
    results = {}
    for folder in sorted(p for p in campaign.iterdir() if p.is_dir()):
        match = FOLDER.match(folder.name)
        if not match or not (folder / "summary.json").is_file():
            continue
        kind, controller, tag = match.groups()
        summary = json.loads((folder / "summary.json").read_text())
        names = summary["parameters"]
        runs = _runs(folder)
        best = min(runs, key=lambda r: r["objective"]) if runs else None
        for r in runs:
            gains = dict(zip(names, r["x"]))
            with tempfile.TemporaryDirectory() as tmp:
                r["margins"] = _margins(controller, gains, Path(tmp))
                for case in ("case_a", "case_b", "case_c"):
                    r[case] = _case(case, controller, gains)
                if monte_carlo == "all" or (monte_carlo == "best" and r is best):
                    r["monte_carlo_cycling"] = _monte_carlo(controller, gains, Path(tmp))
            c = r["case_c"]
            r["case_c_rmse_sum"] = sum(c["rmse"]) if c["complete"] else None
            r["smooth"] = all(r[k].get("smooth", False) for k in ("case_a", "case_b",
                                                                   "case_c"))
            r["gains"] = gains
            print(f"{folder.name} run {r['run']}: objective {r['objective']:.4g}, Ms "
                  f"{r['margins']['ms']:.3g}, Case C {r['case_c_rmse_sum']}, smooth "
                  f"{r['smooth']}, MC {r.get('monte_carlo_cycling')}", flush=True)
        results[folder.name] = {"kind": kind, "controller": controller, "level": tag,
                                "ms_max": None if tag == "free" else _level(tag),
                                "wall_time_s": sum(x["wall_time_s"] for x in
                                                   summary["algorithms"]["issa"]["runs"]),
                                "best_run": None if best is None else best["run"],
                                "runs": runs}
    return results


def figure(results: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"fntsmc_leso": "tab:blue", "ladrc": "tab:orange", "pid": "tab:green"}
    labels = {"fntsmc_leso": "FNTSMC-LESO", "ladrc": "LADRC", "pid": "PID"}
    fig, ax = plt.subplots(figsize=(8, 5))
    for controller, color in colors.items():
        front = []
        for name, entry in results.items():
            if entry["kind"] != "front" or entry["controller"] != controller:
                continue
            for r in entry["runs"]:
                if r["case_c_rmse_sum"] is None or r["margins"]["ms"] is None:
                    continue
                marker = "o" if r["smooth"] else "x"
                ax.plot(r["margins"]["ms"], r["case_c_rmse_sum"], marker, color=color,
                        alpha=0.45, ms=6)
                if (r.get("monte_carlo_cycling") or 0) > 4:   # more than 2 % of 200
                    ax.plot(r["margins"]["ms"], r["case_c_rmse_sum"], "o", ms=11,
                            mfc="none", mec="black", lw=0.8)
            best = [r for r in entry["runs"] if r["run"] == entry["best_run"]]
            if (best and best[0]["case_c_rmse_sum"] is not None
                    and best[0]["margins"]["ms"] is not None):
                front.append((best[0]["margins"]["ms"], best[0]["case_c_rmse_sum"]))
        front.sort()
        if front:
            ax.plot(*zip(*front), "-", color=color, lw=2, label=f"{labels[controller]}: "
                    "best run of each level")
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for axis, ticks in ((ax.xaxis, [1.3, 1.6, 2, 3, 5, 10, 20, 50, 100]),
                        (ax.yaxis, [1, 2, 3, 5, 10, 20, 50, 100])):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(NullFormatter())
        axis.set_ticks(ticks)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("worst sensitivity peak Ms over Case B's holds and both joints "
                  "(measured through the FMUs)")
    ax.set_ylabel("Case C RMSE, joint 1 + joint 2 (deg)")
    ax.set_title("Tracking against margin: ISSA at Ms <= 1.3, 1.6, 2, 3 and unconstrained, "
                 "3 seeds each\n(o smooth in Cases A-C, x not; ringed: cycles on more than "
                 "2 % of the 200 Monte Carlo arms)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _finite(value):
    """``value`` with every inf and NaN as None (JSON has neither)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", type=Path, nargs="?")
    parser.add_argument("--merge", type=Path, nargs="+", metavar="JSON",
                        help="instead of evaluating, merge these results files (one per "
                             "folder, written by earlier calls) into --out and draw them")
    parser.add_argument("--add-monte-carlo", action="store_true",
                        help="with --merge: count the Monte Carlo cycles of every run that "
                             "has no count yet")
    parser.add_argument("--monte-carlo", choices=("best", "all", "none"), default="best")
    here = Path(__file__).resolve().parent
    parser.add_argument("--out", type=Path, default=here / "results.json")
    parser.add_argument("--figure", type=Path, default=here / "fronts.png")
    args = parser.parse_args(argv)
    if args.merge:
        results = {}
        for path in args.merge:
            results.update(json.loads(path.read_text()))
        if args.add_monte_carlo:
            for name, entry in results.items():
                for r in entry["runs"]:
                    if r.get("monte_carlo_cycling") is None:
                        with tempfile.TemporaryDirectory() as tmp:
                            r["monte_carlo_cycling"] = _monte_carlo(
                                entry["controller"], r["gains"], Path(tmp))
                        print(f"{name} run {r['run']}: Monte Carlo "
                              f"{r['monte_carlo_cycling']}", flush=True)
                        # progress kept: an interrupted merge loses no count
                        args.out.write_text(json.dumps(_finite(results), indent=1) + "\n")
    elif args.campaign is not None:
        results = evaluate(args.campaign, args.monte_carlo)
    else:
        parser.error("give CAMPAIGN_DIR or --merge")
    args.out.write_text(json.dumps(_finite(results), indent=1) + "\n")
    figure(results, args.figure)
    print(f"wrote {args.out} and {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
