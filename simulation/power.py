"""Power analysis: how many participants find the best exaggeration reliably?

For each number of subjects and each repetition, simulated subjects answer the protocol's trials;
per-level mean RTs of correct first clicks are fitted with the quartic and the best m's bootstrap
95 % CI is computed (subjects resampled) exactly as `analyze` does. Reported per number of
subjects: how often the CI excludes m = 0 (the walker as recorded, i.e. exaggeration or
anti-caricature helps), and the spread of the estimated best m.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.stats import bootstrap_best_m, fit_polynomial

from .sessions import Simulator


def _subject_means(sim: Simulator, subject: str, rng: np.random.Generator, levels: np.ndarray) -> np.ndarray:
    _, specs = sim.trials(subject)
    main = [s for s in specs if not s.practice]
    res = sim.answer(main, rng)
    m = np.array([s.m for s in main])
    rt, ok = res["rt"], res["correct"]
    out = np.full(len(levels), np.nan)
    for k, lvl in enumerate(levels):
        sel = (m == lvl) & ok
        if sel.any():
            out[k] = rt[sel].mean()
    return out


def power_table(sim: Simulator, subjects: list[int], reps: int, seed: int, n_boot: int = 500) -> pd.DataFrame:
    levels = np.array(sorted(sim.protocol.stimuli.levels))
    rows = []
    root = np.random.SeedSequence(seed)
    for n, child in zip(subjects, root.spawn(len(subjects))):
        best, excludes, boundary = [], 0, 0
        for r, stream in enumerate(child.spawn(reps)):
            rng = np.random.default_rng(stream)
            cells = np.stack([_subject_means(sim, f"pw{n}r{r}s{k}", rng, levels) for k in range(n)])
            frame = pd.DataFrame(cells, columns=levels)
            usable = frame.columns[frame.notna().all(axis=0)]
            frame = frame[usable]
            fit = fit_polynomial(usable.to_numpy(float), frame.mean(axis=0).to_numpy(), 4)
            boot = bootstrap_best_m(frame, None, fit.degree, *fit.tested_range, n_boot, rng)
            best.append(fit.best_m)
            excludes += not (boot["ci_low"] <= 0.0 <= boot["ci_high"])
            boundary += fit.best_on_boundary
        best = np.array(best)
        rows.append({"subjects": n, "reps": reps, "power_ci_excludes_0": excludes / reps,
                     "best_m_mean": best.mean(), "best_m_sd": best.std(ddof=1) if reps > 1 else 0.0,
                     "best_m_q25": np.percentile(best, 25), "best_m_q75": np.percentile(best, 75),
                     "share_best_on_boundary": boundary / reps})
    return pd.DataFrame(rows)


def write_power(table: pd.DataFrame, out: Path, observer: str) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "power.csv", index=False)
    lines = [f"# Power: {observer} observer", "",
             "| subjects | reps | P(CI of best m excludes 0) | best m mean | SD | IQR | best m at a range end |",
             "|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        lines.append(f"| {r.subjects} | {r.reps} | {r.power_ci_excludes_0:.3f} | {r.best_m_mean:.3f} | {r.best_m_sd:.3f} | "
                     f"{r.best_m_q25:.3f} to {r.best_m_q75:.3f} | {r.share_best_on_boundary:.3f} |")
    (out / "power.md").write_text("\n".join(lines) + "\n")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(table["subjects"], table["power_ci_excludes_0"], "o-")
    a1.set_ylim(0, 1.02)
    a1.set_xlabel("subjects")
    a1.set_ylabel("P(95 % CI of best m excludes 0)")
    a1.set_title("power")
    a2.errorbar(table["subjects"], table["best_m_mean"], yerr=table["best_m_sd"], fmt="o-", capsize=3)
    a2.set_xlabel("subjects")
    a2.set_ylabel("estimated best m (mean ± SD)")
    a2.set_title("spread of the estimate")
    fig.tight_layout()
    fig.savefig(out / "power.png", dpi=130)
    plt.close(fig)
    return [out / "power.csv", out / "power.md", out / "power.png"]
