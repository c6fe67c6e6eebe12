"""The paper's Fig. 7 (mean RT per level with the fitted quartic) and accuracy per level."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .wording import MEASURED_COVERAGE, fmt  # noqa: E402


def _title(r: dict, text: str) -> str:
    kind = {"simulated": "SIMULATED: ", "human and simulated": "HUMAN + SIMULATED: "}.get(r["data"], "")
    return kind + text


def plot_rt(r: dict, path: Path) -> Path:
    q, b = r["quartic"], r["bootstrap"]
    lv = [p for p in r["per_level"] if p["fitted"]]
    m = np.array([p["m"] for p in lv])
    fig, ax = plt.subplots(figsize=(6, 4.2))
    if b is not None:
        ax.fill_between(b["band_m"], b["band_low"], b["band_high"], color="C0", alpha=0.15,
                        label="bootstrap band (pointwise, 2.5-97.5th percentiles)")
    xs = np.linspace(*q["tested_range"], 400)
    curves = r.get("method") == "subject curves"
    ax.plot(xs, np.polyval(q["coef"][::-1], xs), c="C0",
            label=(f"mean of the subjects' own degree-{q['degree']} curves" if curves else f"degree-{q['degree']} fit")
            + (" (interpolates the means: no test)" if q["saturated"] else ""))
    ax.errorbar(m, [p["mean_rt"] for p in lv], yerr=[p["se"] or 0 for p in lv], fmt="o", c="k", capsize=3,
                label="mean RT ± SE (over whoever was shown the level: not fitted)" if curves else "mean RT ± SE")
    out = [p for p in r["per_level"] if not p["fitted"] and p["mean_rt"] is not None]
    if out:  # a level the fit leaves out (too few correct trials) is drawn hollow, never dropped without a mark
        ax.plot([p["m"] for p in out], [p["mean_rt"] for p in out], "o", mec="k", mfc="white",
                label="left out of the fit (too few correct trials)")
    every = [p["m"] for p in r["per_level"]]
    ax.set_xlim(min(every) - 0.4, max(every) + 0.4)  # every level with trials in view, those left out too
    for p in (p for p in r["per_level"] if not p["fitted"] and p["mean_rt"] is None):  # no correct trial at all
        ax.annotate("no correct trial", (p["m"], 0.03), xycoords=("data", "axes fraction"), fontsize=6, rotation=90,
                    ha="center", va="bottom", color="0.4")
    if not q["saturated"] and r["answer"]["best_m"] is not None:
        d = r["answer"]["digits"]  # the digits the set supports, as report.md prints them
        ax.axvline(q["best_m"], c="C3", ls="--", lw=1)
        ax.plot([q["best_m"]], [q["best_rt"]], "v", c="C3", ms=9, label=f"lowest: m = {fmt(q['best_m'], d)}")
        y0 = ax.get_ylim()[0]
        ax.plot([b["ci_low"], b["ci_high"]], [y0, y0], c="C3", lw=5, alpha=0.6, solid_capstyle="butt",
                label=f"confidence set [{fmt(b['ci_low'], d)}, {fmt(b['ci_high'], d)}] "
                      f"(coverage {MEASURED_COVERAGE} % or more)")
    ax.set_xlabel(f"exaggeration level m ({r['levels']['scale']})")
    ax.set_ylabel("reaction time (s)")
    ax.set_title(_title(r, "Fig. 7: mean reaction time per exaggeration level"), fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_accuracy(r: dict, path: Path) -> Path:
    lv = r["per_level"]  # every level with trials, those the RT fit leaves out open
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.errorbar([p["m"] for p in lv], [p["accuracy"] for p in lv], yerr=[p["accuracy_se"] or 0 for p in lv],
                fmt="-", c="C2", capsize=3)
    for fitted, face in ((True, "C2"), (False, "white")):
        pts = [p for p in lv if p["fitted"] == fitted]
        if pts:
            ax.plot([p["m"] for p in pts], [p["accuracy"] for p in pts], "o", mec="C2", mfc=face,
                    label="in the RT fit" if fitted else "left out of the RT fit (too few correct trials)")
    if any(not p["fitted"] for p in lv):
        ax.legend(fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel(f"exaggeration level m ({r['levels']['scale']})")
    ax.set_ylabel("first click on the target (proportion)")
    ax.set_title(_title(r, "Accuracy per exaggeration level"), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
