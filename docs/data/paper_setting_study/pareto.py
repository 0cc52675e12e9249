"""Draw docs/img/paper_setting_study_pareto.png from the study's points (run from the repo root).

Every run of the two studies: its distance to the paper's RMSE (decades) against the larger
torque ripple of its two joints (RMS above 5 Hz, N.m), rigid and cable arms, sign and tanh.
    python docs/data/paper_setting_study/pareto.py
"""

import csv
import gzip
import math
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
CASES = (("Case B", "points_case_b.csv.gz", (0.492, 0.161), 0.1),
         ("Case C (the arm's half)", "points_case_c.csv.gz", (0.638, 0.832), 1.0))


def _rows(name, paper):
    for r in csv.DictReader(gzip.open(HERE / name, "rt")):
        if r["status"] != "ok":
            continue
        a, b = float(r["joint1.rmse"]), float(r["joint2.rmse"])
        d = math.sqrt((math.log10(a / paper[0]) ** 2 + math.log10(b / paper[1]) ** 2) / 2)
        ripple = max(float(r["ctrl1.tau.ripple_rms"]), float(r["ctrl2.tau.ripple_rms"]))
        yield d, ripple, float(r["arm.rigid"]) > 0.5, float(r["ctrl1.sig_tanh"]) > 0.5


fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
for ax, (title, name, paper, smooth) in zip(axes, CASES):
    rows = list(_rows(name, paper))
    for rigid in (False, True):
        for tanh in (False, True):
            pts = [(rp, d) for d, rp, rg, th in rows if rg == rigid and th == tanh]
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=7, alpha=0.6,
                       marker="o" if tanh else "x",
                       label=f"{'rigid' if rigid else 'cable'}, {'tanh' if tanh else 'sign'}")
    ax.axvline(smooth, color="k", lw=0.8, ls="--")
    ax.axhline(0.3, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("torque ripple above 5 Hz, the larger joint (N·m RMS)")
    ax.set_title(f"{title}: Table 2's gains over the open settings")
    ax.grid(True, which="both", alpha=0.3)
axes[0].set_ylabel("distance to the paper's RMSE (decades)")
axes[0].set_ylim(0, 3)
axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
fig.tight_layout()
out = HERE.parents[1] / "img" / "paper_setting_study_pareto.png"
fig.savefig(out, dpi=110)
print(out)
