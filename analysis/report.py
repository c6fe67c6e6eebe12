"""The analysis of a results folder, and its report files (report.md/json, summary.csv, figures)."""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from .load import load_results
from .stats import estimate, fit_polynomial, leave_one_level_out, mixed_model
from .stats import per_level as per_level_table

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


def _split_simulated(trials: pd.DataFrame, include_simulated: bool) -> tuple[pd.DataFrame, str, list[str]]:
    """Which sessions the fit uses: human ones only when both kinds are present, unless asked.
    Returns the trials, what they are ('human', 'simulated' or 'human and simulated') and notes."""
    sim = trials["simulated"].astype(bool)
    if not sim.any():
        return trials, "human", []
    if sim.all():
        return trials, "simulated", []
    n_sim = trials.loc[sim].groupby(["subject", "session"]).ngroups
    if include_simulated:
        return trials, "human and simulated", [f"{n_sim} simulated sessions are fitted together with the human ones "
                                               "(--include-simulated)"]
    return trials[~sim], "human", [f"{n_sim} simulated sessions left out of the fit: human sessions only "
                                   "(--include-simulated fits both)"]


def analyze(folder: str | Path, exclude: list[str] = (), rt_max: float = 30.0, rt_min: float = 0.15,
            rule: str = "mad", k: float = 3.0, n_boot: int = 2000, seed: int = 0,
            include_simulated: bool = False) -> dict:
    """Everything the report says, as plain data (see the module notes and report.md)."""
    loaded = load_results(folder)
    if loaded.trials.empty:
        why = "; ".join(f"{Path(f).name}: {r}" for f, r in loaded.skipped) or "no session files found"
        raise AnalysisError(f"{folder}: no usable session files ({why})")
    trials, dropped = _exclude(loaded.trials, list(exclude))
    if trials.empty:
        raise AnalysisError("every session was excluded")
    all_sessions = trials.groupby(["subject", "session"])["simulated"].any()
    trials, data_kind, split_notes = _split_simulated(trials, include_simulated)
    rng = np.random.default_rng(seed)
    try:
        est = estimate(trials, rule, k, rt_min, rt_max, n_boot, rng)
    except ValueError as err:
        raise AnalysisError(str(err)) from None
    main, usable, correct, cells, per_level, quartic = est.main, est.usable, est.correct, est.cells, est.levels, est.fit
    cells_all = usable.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean")
    per_all = per_level_table(cells_all, usable).set_index("m")
    acc_cells = main.pivot_table(index="subject", columns="m", values="correct", aggfunc="mean")
    acc = acc_cells.mean(axis=0)
    acc_se = acc_cells.std(axis=0, ddof=1) / np.sqrt(acc_cells.count(axis=0)) if len(acc_cells) > 1 else acc * np.nan
    per_level["mean_rt_all"] = per_level["m"].map(per_all["mean_rt"])
    per_level["se_all"] = per_level["m"].map(per_all["se"])
    per_level["accuracy"] = per_level["m"].map(acc)
    per_level["accuracy_se"] = per_level["m"].map(acc_se)
    m = per_level["m"].to_numpy()
    quartic_all = fit_polynomial(m, per_level["mean_rt_all"].to_numpy(), 4)
    lo, hi = quartic.tested_range
    comparison = []
    for degree in (2, 3, 4):
        if degree < len(m):
            f = fit_polynomial(m, per_level["mean_rt"].to_numpy(), degree)
            comparison.append({"degree": degree, "aic": None if f.saturated else f.aic,
                               "bic": None if f.saturated else f.bic, "r2": f.r2, "saturated": f.saturated,
                               "loo_rmse_s": leave_one_level_out(m, per_level["mean_rt"].to_numpy(), degree),
                               "best_m": f.best_m})
    ranked = [c for c in comparison if not c["saturated"]]
    best_aic = min(ranked, key=lambda c: c["aic"])["degree"] if ranked else None
    planned = _planned_levels(loaded.files) or sorted(m.tolist())
    missing = [x for x in planned if not np.any(np.isclose(m, x))]
    sessions = trials.groupby(["subject", "session"])["simulated"].any()
    result = {
        "data": data_kind,
        "input": {"folder": str(folder), "files": loaded.files, "notes": loaded.notes + split_notes,
                  "skipped": [{"file": f, "reason": r} for f, r in loaded.skipped], "excluded": dropped},
        "subjects": sorted(trials["subject"].unique().tolist()),
        "sessions": int(len(sessions)),
        "simulated_sessions": int(sessions.sum()),
        "sessions_found": int(len(all_sessions)),
        "simulated_sessions_found": int(all_sessions.sum()),
        "observers": _observers(loaded.files) if data_kind != "human" else [],
        "cleaning": {**asdict(est.cleaning), "main_trials": int(len(main)), "rt_trials": int(len(usable)),
                     "correct_rt_trials": int(len(correct))},
        "levels": {"tested": sorted(m.tolist()), "planned": planned, "missing": missing},
        "per_level": per_level.replace({np.nan: None}).to_dict(orient="records"),
        "quartic": asdict(quartic),
        "quartic_all_trials": asdict(quartic_all),
        "bootstrap": est.bootstrap,
        "mixed_model": mixed_model(correct, quartic.degree, lo, hi) if not quartic.saturated else
        {"fitted": False, "note": "not fitted: the polynomial has as many coefficients as there are levels"},
        "model_comparison": comparison,
        "best_degree_by_aic": best_aic,
        "paper_best_m": PAPER_BEST_M,
        "summary_table": _summary(main, usable, correct),
    }
    return result


def _observers(files: list[str]) -> list[str]:
    """The model observers named in the sidecars of simulated sessions."""
    names = set()
    for f in files:
        try:
            meta = json.loads(Path(f).with_suffix(".json").read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(meta.get("Observer"), dict) and meta.get("simulated"):
            names.add(str(meta["Observer"].get("observer")))
    return sorted(names)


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


def data_label(r: dict) -> str:
    """What the fitted sessions are, in words, for the report's first line and figure titles."""
    if r["data"] == "human":
        return ""
    who = f"model observer{'s' if len(r['observers']) != 1 else ''} {', '.join(r['observers']) or '(unnamed)'}"
    if r["data"] == "simulated":
        return f"SIMULATED DATA: every session was answered by the {who}, not by people."
    return f"HUMAN AND SIMULATED DATA: the fit includes sessions answered by the {who}."


def answer_line(r: dict) -> str:
    """The study's answer in one sentence, or why there is none."""
    q, b = r["quartic"], r["bootstrap"]
    curve = "quartic" if q["degree"] == 4 else f"degree-{q['degree']} polynomial"
    if q["saturated"]:
        return (f"No answer: the {curve} has as many coefficients as there are levels ({q['n_levels']}), so it "
                f"interpolates the level means; no test is possible and its lowest point (m = {fmt(q['best_m'])}) is "
                f"not an estimate. Test at least {q['degree'] + 2} levels (the paper: 9).")
    where = "at the end of the tested range" if q["best_on_boundary"] else "inside the tested range"
    return (f"The fitted {curve} is lowest at **m = {fmt(q['best_m'])}** ({where} [{fmt(q['tested_range'][0], 1)}, "
            f"{fmt(q['tested_range'][1], 1)}]), predicted RT {fmt(q['best_rt'])} s. Bootstrap 95 % CI of the best m: "
            f"[{fmt(b['ci_low'])}, {fmt(b['ci_high'])}] ({b['method']}, {b['n_boot']} resamples). "
            f"The paper found m = {r['paper_best_m']}.")


def markdown(r: dict) -> str:
    q, mm = r["quartic"], r["mixed_model"]
    label = data_label(r)
    lines = ([f"**{label}**", ""] if label else []) + [
        "# Gait search: which exaggeration is recognised fastest", "",
        f"Sessions fitted: {r['sessions']} ({r['simulated_sessions']} simulated) from {len(r['subjects'])} subjects "
        f"({', '.join(r['subjects'])}), folder `{r['input']['folder']}`; found {r['sessions_found']} "
        f"({r['simulated_sessions_found']} simulated).", "",
        "## Answer", "", answer_line(r), "",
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
        aic, bic = ("saturated, not ranked",) * 2 if c["saturated"] else (fmt(c["aic"], 2), fmt(c["bic"], 2))
        lines.append(f"| {c['degree']} | {aic} | {bic} | {fmt(c['r2'])} | {fmt(c['loo_rmse_s'])} | {fmt(c['best_m'])} |")
    lines += ["", f"Lowest AIC among the fits that leave residual degrees of freedom: "
                  f"{'degree ' + str(r['best_degree_by_aic']) if r['best_degree_by_aic'] else 'none'}."]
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
