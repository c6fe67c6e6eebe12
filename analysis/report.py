"""The analysis of a results folder, and its report files (report.md/json, summary.csv, figures)."""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from .load import load_results
from .stats import bootstrap_best_m, clean, fit_polynomial, leave_one_level_out, mixed_model

PAPER_BEST_M = 0.821898
FORMATS = ("md", "json", "csv", "png", "pdf")


class AnalysisError(ValueError):
    pass


def _exclude(trials: pd.DataFrame, exclude: list[str]) -> tuple[pd.DataFrame, list[str]]:
    """Drop 'sub-03', '03' or 'sub-03/ses-1' (session of a subject)."""
    keep = np.ones(len(trials), bool)
    dropped = []
    for item in exclude:
        parts = item.replace("sub-", "").replace("ses-", "").split("/")
        hit = trials["subject"] == parts[0]
        if len(parts) > 1:
            hit &= trials["session"] == parts[1]
        if not hit.any():
            raise AnalysisError(f"--exclude {item}: no such subject or session in the results")
        keep &= ~hit.to_numpy()
        dropped.append(item)
    return trials[keep], dropped


def _planned_levels(files: list[str]) -> list[float]:
    levels = set()
    for f in files:
        sidecar = Path(f).with_suffix(".json")
        try:
            meta = json.loads(sidecar.read_text())
            levels |= {float(m) for m in meta["ProtocolSettings"]["stimuli"]["levels"]}
        except (OSError, KeyError, TypeError, json.JSONDecodeError):
            continue
    return sorted(levels)


def _per_level(cells: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """Grand mean and SE per level: over subject means (SE = SD / sqrt(n)), over trials for one subject."""
    rows = []
    for m in cells.columns:
        vals = cells[m].dropna().to_numpy()
        t = trials.loc[np.isclose(trials["m"], m), "rt"].to_numpy()
        if len(vals) >= 2:
            se = vals.std(ddof=1) / np.sqrt(len(vals))
        else:
            se = t.std(ddof=1) / np.sqrt(len(t)) if len(t) >= 2 else float("nan")
        rows.append({"m": float(m), "mean_rt": float(vals.mean()), "se": float(se), "n_subjects": int(len(vals)),
                     "n_trials": int(len(t))})
    return pd.DataFrame(rows)


def analyze(folder: str | Path, exclude: list[str] = (), rt_max: float = 30.0, rt_min: float = 0.15,
            rule: str = "mad", k: float = 3.0, n_boot: int = 2000, seed: int = 0) -> dict:
    """Everything the report says, as plain data (see the module notes and report.md)."""
    loaded = load_results(folder)
    if loaded.trials.empty:
        why = "; ".join(f"{Path(f).name}: {r}" for f, r in loaded.skipped) or "no session files found"
        raise AnalysisError(f"{folder}: no usable session files ({why})")
    trials, dropped = _exclude(loaded.trials, list(exclude))
    if trials.empty:
        raise AnalysisError("every session was excluded")
    main, cleaning = clean(trials, rule, k, rt_min, rt_max)
    usable = main[main["rt"].notna() & ~main["outlier"]]
    correct = usable[usable["correct"]]
    if correct.empty:
        raise AnalysisError("no correct trials with a reaction time remain after cleaning")
    cells = correct.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean")
    cells_all = usable.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean")
    per_level = _per_level(cells, correct)
    per_all = _per_level(cells_all, usable).set_index("m")
    acc_cells = main.pivot_table(index="subject", columns="m", values="correct", aggfunc="mean")
    acc = acc_cells.mean(axis=0)
    acc_se = acc_cells.std(axis=0, ddof=1) / np.sqrt(acc_cells.count(axis=0)) if len(acc_cells) > 1 else acc * np.nan
    per_level["mean_rt_all"] = per_level["m"].map(per_all["mean_rt"])
    per_level["se_all"] = per_level["m"].map(per_all["se"])
    per_level["accuracy"] = per_level["m"].map(acc)
    per_level["accuracy_se"] = per_level["m"].map(acc_se)
    m = per_level["m"].to_numpy()
    quartic = fit_polynomial(m, per_level["mean_rt"].to_numpy(), 4)
    quartic_all = fit_polynomial(m, per_level["mean_rt_all"].to_numpy(), 4)
    rng = np.random.default_rng(seed)
    lo, hi = quartic.tested_range
    boot = bootstrap_best_m(cells, correct, quartic.degree, lo, hi, n_boot, rng)
    comparison = []
    for degree in (2, 3, 4):
        if degree < len(m):
            f = fit_polynomial(m, per_level["mean_rt"].to_numpy(), degree)
            comparison.append({"degree": degree, "aic": f.aic, "bic": f.bic, "r2": f.r2,
                               "loo_rmse_s": leave_one_level_out(m, per_level["mean_rt"].to_numpy(), degree),
                               "best_m": f.best_m})
    planned = _planned_levels(loaded.files) or sorted(m.tolist())
    missing = [x for x in planned if not np.any(np.isclose(m, x))]
    sessions = trials.groupby(["subject", "session"])["simulated"].any()
    result = {
        "input": {"folder": str(folder), "files": loaded.files, "notes": loaded.notes,
                  "skipped": [{"file": f, "reason": r} for f, r in loaded.skipped], "excluded": dropped},
        "subjects": sorted(trials["subject"].unique().tolist()),
        "sessions": int(len(sessions)),
        "simulated_sessions": int(sessions.sum()),
        "cleaning": {**asdict(cleaning), "main_trials": int(len(main)), "rt_trials": int(len(usable)),
                     "correct_rt_trials": int(len(correct))},
        "levels": {"tested": sorted(m.tolist()), "planned": planned, "missing": missing},
        "per_level": per_level.replace({np.nan: None}).to_dict(orient="records"),
        "quartic": asdict(quartic),
        "quartic_all_trials": asdict(quartic_all),
        "bootstrap": boot,
        "mixed_model": mixed_model(correct, quartic.degree, lo, hi),
        "model_comparison": comparison,
        "paper_best_m": PAPER_BEST_M,
        "summary_table": _summary(main, usable, correct),
    }
    return result


def _summary(main: pd.DataFrame, usable: pd.DataFrame, correct: pd.DataFrame) -> list[dict]:
    keys = ["subject", "m"]
    table = main.groupby(keys).agg(n_trials=("trial", "size"), accuracy=("correct", "mean"))
    table["mean_rt_correct"] = correct.groupby(keys)["rt"].mean()
    table["n_correct_rt"] = correct.groupby(keys)["rt"].size()
    table["mean_rt_all"] = usable.groupby(keys)["rt"].mean()
    table = table.reset_index().fillna({"n_correct_rt": 0})
    table["n_correct_rt"] = table["n_correct_rt"].astype(int)
    return table.replace({np.nan: None}).to_dict(orient="records")


def fmt(x, digits: int = 4) -> str:
    """How report.md writes a number (report.json keeps full precision)."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def markdown(r: dict) -> str:
    q, b, mm = r["quartic"], r["bootstrap"], r["mixed_model"]
    where = "at the end of the tested range" if q["best_on_boundary"] else "inside the tested range"
    curve = "quartic" if q["degree"] == 4 else f"degree-{q['degree']} polynomial"
    lines = [
        "# Gait search: which exaggeration is recognised fastest", "",
        f"Sessions: {r['sessions']} ({r['simulated_sessions']} simulated) from {len(r['subjects'])} subjects "
        f"({', '.join(r['subjects'])}), folder `{r['input']['folder']}`.", "",
        "## Answer", "",
        f"The fitted {curve} is lowest at "
        f"**m = {fmt(q['best_m'])}** ({where} [{fmt(q['tested_range'][0], 1)}, {fmt(q['tested_range'][1], 1)}]), "
        f"predicted RT {fmt(q['best_rt'])} s. Bootstrap 95 % CI of the best m: "
        f"[{fmt(b['ci_low'])}, {fmt(b['ci_high'])}] ({b['method']}, {b['n_boot']} resamples). "
        f"The paper found m = {r['paper_best_m']}.", "",
    ]
    if q["note"]:
        lines += [f"Note: {q['note']}.", ""]
    if r["levels"]["missing"]:
        lines += [f"Missing levels (planned, no usable data): {', '.join(fmt(x, 1) for x in r['levels']['missing'])}.", ""]
    lines += ["## Mean RT per level (correct first clicks)", "",
              "| m | mean RT s | SE s | subjects | trials | mean RT s, all trials | accuracy |", "|---|---|---|---|---|---|---|"]
    for p in r["per_level"]:
        lines.append(f"| {fmt(p['m'], 1)} | {fmt(p['mean_rt'])} | {fmt(p['se'])} | {p['n_subjects']} | {p['n_trials']} | "
                     f"{fmt(p['mean_rt_all'])} | {fmt(p['accuracy'])} |")
    lines += ["", "## The quartic (OLS on the level means)", "",
              f"R² = {fmt(q['r2'])}, levels = {q['n_levels']}.", "",
              "| term | coefficient | SE | 95 % CI | p |", "|---|---|---|---|---|"]
    for k, c in enumerate(q["coef"]):
        lines.append(f"| m^{k} | {fmt(c, 6)} | {fmt(q['se'][k], 6)} | [{fmt(q['ci_low'][k], 6)}, {fmt(q['ci_high'][k], 6)}] | "
                     f"{fmt(q['pvalues'][k])} |")
    lines += ["", "Critical points: " + ("; ".join(f"{c['kind']} at m = {fmt(c['m'])} (RT {fmt(c['rt'])} s"
                                                  f"{'' if c['in_range'] else ', outside the range'})"
                                                  for c in q["critical_points"]) or "none") + ".", ""]
    qa = r["quartic_all_trials"]
    lines += [f"All trials (RT to the click on the target, first click right or wrong): lowest at m = {fmt(qa['best_m'])}.", ""]
    lines += ["## Robustness", "", "Mixed model, log RT ~ polynomial in m, random intercept per subject (MixedLM): "]
    if mm["fitted"]:
        lines[-1] += (f"lowest at m = {fmt(mm['best_m'])}; subject SD {fmt(mm['subject_sd'])}, residual SD "
                      f"{fmt(mm['residual_sd'])} (log s); {mm['n_trials']} trials, converged: {mm['converged']}.")
    else:
        lines[-1] += mm["note"] + "."
    lines += ["", "Is a quartic justified? Polynomials of degree 2-4 on the level means:", "",
              "| degree | AIC | BIC | R² | leave-one-level-out RMSE s | best m |", "|---|---|---|---|---|---|"]
    for c in r["model_comparison"]:
        lines.append(f"| {c['degree']} | {fmt(c['aic'], 2)} | {fmt(c['bic'], 2)} | {fmt(c['r2'])} | {fmt(c['loo_rmse_s'])} | "
                     f"{fmt(c['best_m'])} |")
    cl = r["cleaning"]
    lines += ["", "## Data", "",
              f"Practice trials dropped: {cl['counts']['practice']}. Main trials: {cl['main_trials']}; without an RT "
              f"(timed out): {cl['counts']['no_rt']}; outliers: {cl['counts']['outliers']} (RT outside "
              f"[{cl['rt_min']}, {cl['rt_max']}] s, then rule '{cl['rule']}' with k = {cl['k']}: log RT residuals from the other trials of each subject x level cell against the subject's spread). "
              f"RT trials: {cl['rt_trials']}, of which correct: {cl['correct_rt_trials']}.", ""]
    for s in r["input"]["skipped"]:
        lines.append(f"- skipped `{s['file']}`: {s['reason']}")
    for n in r["input"]["notes"]:
        lines.append(f"- {n}")
    if r["input"]["excluded"]:
        lines.append(f"- excluded: {', '.join(r['input']['excluded'])}")
    return "\n".join(lines) + "\n"


def write_report(r: dict, out: Path, formats=FORMATS) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if "json" in formats:
        (out / "report.json").write_text(json.dumps(r, indent=1, default=float))
        written.append(out / "report.json")
    if "md" in formats:
        (out / "report.md").write_text(markdown(r))
        written.append(out / "report.md")
    if "csv" in formats:
        pd.DataFrame(r["summary_table"]).to_csv(out / "summary.csv", index=False)
        written.append(out / "summary.csv")
    figure_formats = [f for f in ("png", "pdf") if f in formats]
    if figure_formats:
        from .figures import plot_accuracy, plot_rt
        for f in figure_formats:
            written += [plot_rt(r, out / f"fig7_rt_by_level.{f}"), plot_accuracy(r, out / f"accuracy_by_level.{f}")]
    return written
