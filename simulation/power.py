"""Power analysis: how many participants find the best exaggeration reliably, and how honest the
answer's uncertainty is.

For each number of subjects and each repetition, simulated subjects answer the protocol's trials,
and the study goes through `analysis.stats.estimate`, the one function `analyze` uses: practice
dropped, the outlier rule, the level rule, per-level mean RTs of correct first clicks, the m-effect
test, the weighted quartic and the lowest point's confidence set (analysis/inference.py). A study
that loses levels so that the quartic would be saturated counts as no test
(`studies_without_a_test`). Reported per number of subjects: how often an m effect is found (and
so a best m named); how often the confidence set covers the truth (the lowest point of the same
fit on a large simulated sample, `truth_subjects` subjects) and its median width; how often a best
m is named whose set excludes m = 0 (the walker as recorded: exaggeration or anti-caricature
helps); and the spread of the estimated best m.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.stats import estimate
from core.jobs import map_jobs

from .sessions import Simulator, session_rows

DEGREE = 4


def _subject_trials(sim: Simulator, subject: str, rng: np.random.Generator) -> pd.DataFrame:
    """One simulated subject's trials in the columns `analysis.stats.estimate` reads (an adaptive
    design's trial by trial, each level chosen from the answers before it, as `simulate` writes them)."""
    seed, specs = sim.trials(subject)
    if sim.protocol.design.kind == "adaptive":
        rows = session_rows(sim, specs, seed, rng)
        return pd.DataFrame({"subject": subject, "m": [r["m"] for r in rows], "rt": [r["rt"] for r in rows],
                             "correct": [bool(r["correct"]) for r in rows], "practice": [r["practice"] for r in rows]})
    res = sim.answer(specs, rng)
    return pd.DataFrame({"subject": subject, "m": [float(s.m) for s in specs], "rt": res["rt"],
                         "correct": res["correct"].astype(bool), "practice": [s.practice for s in specs]})


def truth(sim: Simulator, subjects: int, seed: int) -> float:
    """The lowest point the study's fit finds on a large simulated sample: what its estimate aims at."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    trials = pd.concat([_subject_trials(sim, f"truth{k}", rng) for k in range(subjects)], ignore_index=True)
    return float(estimate(trials, n_boot=20, rng=rng, degree=DEGREE, method=_method(sim)).fit.best_m)


def _method(sim: Simulator) -> str:
    """How `analyze` fits the protocol's sessions (analysis/study.py: by the subjects' own curves for
    the adaptive design)."""
    return "subject curves" if sim.protocol.design.kind == "adaptive" else "level means"


def power_table(sim: Simulator, subjects: list[int], reps: int, seed: int, *, n_boot: int = 4000,
                truth_subjects: int = 400, n_jobs: int | None = None) -> pd.DataFrame:
    """Per number of subjects: how often an effect is found, how often the confidence set covers the
    truth, how often a named best m's set excludes 0, and the estimate's spread.

    Every simulated study goes through `analysis.stats.estimate`, the cleaning, outlier rule, level
    means (the subjects' own curves for an adaptive design), quartic and bootstrap of `analyze`; an
    adaptive session chooses its levels trial by trial, about 0.5 s a session of 144 trials, so its
    studies take that much longer. A protocol whose levels would make the quartic
    saturated (as many coefficients as levels) is refused: such a fit tests nothing. The studies run
    on n_jobs workers (joblib's; a Dask cluster through its backend, docs/fast-builds.md), each on
    its own random stream, so the table is the same whatever n_jobs is.
    """
    levels = sorted(sim.protocol.stimuli.levels)
    if len(levels) <= DEGREE + 1:
        raise ValueError(f"{sim.protocol.path}: {len(levels)} levels; a quartic through them has no residual degrees "
                         f"of freedom (it interpolates the means), so there is no power to compute. Use at least "
                         f"{DEGREE + 2} levels (the paper: 9)")
    target = truth(sim, truth_subjects, seed)
    root = np.random.SeedSequence(seed)
    studies = [(n, r, stream) for n, child in zip(subjects, root.spawn(len(subjects)))
               for r, stream in enumerate(child.spawn(reps))]
    outcomes = map_jobs(_study, studies, sim, n_boot, n_jobs=n_jobs)
    rows = []
    for n in subjects:
        done = [o for (k, _, _), o in zip(studies, outcomes) if k == n and o is not None]
        best = np.array([o["best_m"] for o in done])
        widths = [o["ci_high"] - o["ci_low"] for o in done]
        kept = max(len(best), 1)
        rows.append({"subjects": n, "reps": reps, "studies_without_a_test": reps - len(done), "truth": target,
                     "effect_found": sum(o["found"] for o in done) / reps,
                     "coverage": sum(o["ci_low"] <= target <= o["ci_high"] for o in done) / kept,
                     "ci_width_median": float(np.median(widths)) if widths else np.nan,
                     "power_ci_excludes_0": sum(o["found"] and not (o["ci_low"] <= 0.0 <= o["ci_high"])
                                                for o in done) / reps,
                     "best_m_mean": best.mean() if best.size else np.nan,
                     "best_m_sd": best.std(ddof=1) if best.size > 1 else 0.0,
                     "best_m_q25": np.percentile(best, 25) if best.size else np.nan,
                     "best_m_q75": np.percentile(best, 75) if best.size else np.nan,
                     "share_best_on_boundary": sum(o["on_boundary"] for o in done) / kept})
    return pd.DataFrame(rows)


def _study(study: tuple, sim: Simulator, n_boot: int) -> dict | None:
    """One simulated study of n subjects (repetition r, its own random stream): what its estimate
    found, or None where it has no test (an error, or levels lost to cleaning)."""
    n, r, stream = study
    rng = np.random.default_rng(stream)
    trials = pd.concat([_subject_trials(sim, f"pw{n}r{r}s{k}", rng) for k in range(n)], ignore_index=True)
    try:
        est = estimate(trials, n_boot=n_boot, rng=rng, degree=DEGREE, method=_method(sim))
    except ValueError:
        return None
    if est.fit.saturated:
        return None
    b = est.bootstrap
    return {"best_m": est.fit.best_m, "found": est.answer is not None, "ci_low": b["ci_low"], "ci_high": b["ci_high"],
            "on_boundary": bool(est.fit.best_on_boundary)}


def write_power(table: pd.DataFrame, out: Path, observer: str) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "power.csv", index=False)
    lines = [f"# Power: {observer} observer", "",
             f"Truth: the fit's lowest point on a large simulated sample, m = {table['truth'].iloc[0]:.3f}. Coverage: "
             "how often the confidence set of the lowest point holds it (binomial SE about 1.5 points at 200 studies).",
             "",
             "| subjects | reps | studies without a test | P(m effect found) | coverage of the truth | median set "
             "width | P(a best m named, its set excluding 0) | best m mean | SD | IQR | best m at a range end |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(f"| {r.subjects} | {r.reps} | {r.studies_without_a_test} | {r.effect_found:.3f} | "
                     f"{r.coverage:.3f} | "
                     f"{r.ci_width_median:.2f} | {r.power_ci_excludes_0:.3f} | {r.best_m_mean:.3f} | "
                     f"{r.best_m_sd:.3f} | "
                     f"{r.best_m_q25:.3f} to {r.best_m_q75:.3f} | {r.share_best_on_boundary:.3f} |")
    (out / "power.md").write_text("\n".join(lines) + "\n")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(table["subjects"], table["power_ci_excludes_0"], "o-")
    a1.set_ylim(0, 1.02)
    a1.set_xlabel("subjects")
    a1.set_ylabel("P(a best m named, its set excluding 0)")
    a1.set_title("power")
    a2.errorbar(table["subjects"], table["best_m_mean"], yerr=table["best_m_sd"], fmt="o-", capsize=3)
    a2.set_xlabel("subjects")
    a2.set_ylabel("estimated best m (mean ± SD)")
    a2.set_title("spread of the estimate")
    fig.tight_layout()
    fig.savefig(out / "power.png", dpi=130)
    plt.close(fig)
    return [out / "power.csv", out / "power.md", out / "power.png"]
