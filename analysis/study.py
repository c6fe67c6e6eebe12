"""The analysis of a results folder: read, validate, keep human and simulated sessions apart,
clean, fit, check; returns an `AnalysisResult` (analysis/result.py). Rendering is analysis/report.py."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from core.commands import CommandError

from . import curves as subject_curves
from .inference import PAPER_BEST_M, digits_for, per_subject, subjects_differ
from .load import ORIGINS, SessionFileError, load_results
from .quality import session_quality
from .result import AnalysisResult, DegreeFit, Inputs, LevelMean, Levels, finite_or_none
from .stats import PolyFit, curves_fit, estimate, fit_polynomial, leave_one_level_out, mixed_model
from .stats import per_level as per_level_table


class AnalysisError(CommandError, ValueError):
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


def _achieved_m(trials: pd.DataFrame) -> pd.Series:
    """Each row's achieved m (NaN where its row does not say: recorded before 0.5.0, or a set that does not)."""
    if "achieved_m" not in trials:
        return pd.Series(np.nan, index=trials.index)
    return pd.to_numeric(trials["achieved_m"].replace("n/a", np.nan), errors="coerce")


def achieved_table(trials: pd.DataFrame) -> list[dict]:
    """Per nominal level, what its targets' stimuli achieved: {nominal, median, low, high, targets}
    over the targets (each target's stimulus once); [] where the rows do not say."""
    got = trials.assign(achieved=_achieved_m(trials)).dropna(subset=["achieved"])
    got = got[~got["practice"].astype(bool)].drop_duplicates(["m", "target"])
    return [{"nominal": float(m), "median": round(float(g["achieved"].median()), 4),
             "low": round(float(g["achieved"].min()), 4), "high": round(float(g["achieved"].max()), 4),
             "targets": int(len(g))} for m, g in got.groupby("m")]


def _achieved_levels(trials: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """The trials with each level m replaced by the mean exaggeration its targets' stimuli achieved
    (the rows' achieved_m), and a note saying what each level became. AnalysisError naming the
    sessions whose rows do not say (recorded before 0.5.0, or from a set that does not)."""
    got = _achieved_m(trials)
    missing = trials.loc[got.isna() & ~trials["practice"].astype(bool), ["subject", "session"]].drop_duplicates()
    if len(missing):
        named = ", ".join(f"sub-{a}/ses-{b}" for a, b in missing.itertuples(index=False))
        raise AnalysisError(f"--level achieved: the rows of {named} do not say what their stimuli achieved (recorded "
                            "before version 0.5.0, or from a stimulus set that does not); analyse them by the nominal "
                            "level (the default)")
    means = got.groupby(trials["m"]).mean()
    out = trials.copy()
    out["m"] = trials["m"].map(lambda m: round(float(means[m]), 4))
    note = "levels are the exaggeration the stimuli achieved (--level achieved; mean over targets): " + ", ".join(
        f"m = {m:+g} -> {means[m]:+.2f}" for m in sorted(means.index))
    return out, note


def analyze(folder: str | Path, exclude: list[str] = (), *, rt_max: float = 30.0, rt_min: float = 0.15,
            rule: str = "mad", k: float = 3.0, n_boot: int = 4000, seed: int = 0,
            include_simulated: bool = False, level: str = "nominal") -> AnalysisResult:
    """The study's answer from a results folder (see analysis/result.py for what it holds).

    level: 'nominal' fits RT against the level each trial asked for; 'achieved' against the mean
    exaggeration that level's stimuli achieved (the rows' achieved_m), so a level the limits held
    back stands where its stimuli are."""
    loaded, trials, dropped, all_sessions, data_kind, notes, achieved, nominal_levels = _to_fit(
        folder, list(exclude), include_simulated, level)
    method, method_notes = _method_for(trials)
    try:
        est = estimate(trials, rule, k, rt_min, rt_max=rt_max, n_boot=n_boot, rng=np.random.default_rng(seed),
                       method=method)
    except ValueError as err:
        raise AnalysisError(str(err)) from None
    notes = notes + method_notes + [f"sub-{d['subject']} left out of the fit: {d['why']}" for d in est.dropped_subjects]
    quartic = est.fit
    levels = _level_means(est)
    m = np.array([lv.m for lv in levels if lv.fitted])
    weights = est.counts.sum(axis=0).to_numpy(float)
    lo, hi = quartic.tested_range
    comparison, own_curves, all_trials = _by_method(est, levels, weights)
    ranked = [c for c in comparison if c.aic is not None]
    planned = _planned_levels(loaded.files) or sorted(m.tolist())
    sessions = trials.groupby(["subject", "session"])["simulated"].any()
    origins, origin_notes = _origins(trials)
    split_notes = notes
    return AnalysisResult(
        data=data_kind,
        input=Inputs(str(folder), loaded.files, loaded.notes + split_notes + origin_notes,
                     [{"file": f, "reason": r} for f, r in loaded.skipped], dropped,
                     {k: int(v) for k, v in origins.items()}),
        subjects=sorted(trials["subject"].unique().tolist()),
        sessions=int(len(sessions)), simulated_sessions=int(sessions.sum()),
        sessions_found=int(len(all_sessions)), simulated_sessions_found=int(all_sessions.sum()),
        observers=_observers(loaded.files) if data_kind != "human" else [],
        cleaning={**{k_: v for k_, v in vars(est.cleaning).items()}, "main_trials": int(len(est.main)),
                  "rt_trials": int(len(est.usable)), "correct_rt_trials": int(len(est.correct_all)),
                  "fitted_correct_rt_trials": int(len(est.correct))},
        levels=Levels(sorted(m.tolist()), planned, _missing(planned, m, est.dropped_levels, nominal_levels,
                                                            level=level),
                      est.dropped_levels, level, achieved),
        effect=est.effect,
        answer=_with_other_scale(_answer(est), achieved, level),
        per_subject=own_curves,
        subjects_differ=subjects_differ(est.correct),
        per_level=levels,
        quartic=quartic,
        quartic_all_trials=all_trials,
        bootstrap=est.bootstrap,
        mixed_model=mixed_model(est.correct, quartic.degree, lo, hi) if not quartic.saturated else
        {"fitted": False, "note": "not fitted: the polynomial has as many coefficients as there are levels"},
        model_comparison=comparison,
        best_degree_by_aic=min(ranked, key=lambda c: c.aic).degree if ranked else None,
        paper_best_m=PAPER_BEST_M,
        summary_table=_summary(est.main, est.usable, est.correct_all),
        session_quality=session_quality(trials),
        method=method,
    )




def _to_fit(folder, exclude: list[str], include_simulated: bool, level: str):
    """The trials to fit, read and checked: (loaded, trials, sessions excluded, every session found (its
    simulated flag), the data's kind, notes, the achieved-level table, the nominal levels)."""
    if level not in ("nominal", "achieved"):
        raise AnalysisError(f"level must be 'nominal' or 'achieved', got {level!r}")
    try:
        loaded = load_results(folder)
    except SessionFileError as err:
        raise AnalysisError(str(err)) from None
    if loaded.trials.empty:
        why = "; ".join(f"{Path(f).name}: {r}" for f, r in loaded.skipped) or "no session files found"
        raise AnalysisError(f"{folder}: no usable session files ({why})")
    trials, dropped = _exclude(loaded.trials, list(exclude))
    if trials.empty:
        raise AnalysisError("every session was excluded")
    all_sessions = trials.groupby(["subject", "session"])["simulated"].any()
    trials, data_kind, split_notes = _split_simulated(trials, include_simulated)
    split_notes = split_notes + _off_design(trials, _planned_levels(loaded.files))
    achieved = achieved_table(trials)
    nominal_levels = sorted(float(m) for m in trials.loc[~trials["practice"].astype(bool), "m"].unique())
    if level == "achieved":
        trials, note = _achieved_levels(trials)
        split_notes = split_notes + [note]
    return loaded, trials, dropped, all_sessions, data_kind, split_notes, achieved, nominal_levels


def adaptive_sessions(trials: pd.DataFrame) -> list[str]:
    """The sessions ('sub-03/ses-1') that ran the adaptive design (their rows' level_rule)."""
    if "level_rule" not in trials:  # the earlier layout's tables: no adaptive design then
        return []
    rule = trials["level_rule"].astype(str)
    ran = trials.loc[rule.isin(["burn_in", "fixed", "adaptive"]), ["subject", "session"]].drop_duplicates()
    return [f"sub-{r.subject}/ses-{r.session}" for r in ran.itertuples()]


def _method_for(trials: pd.DataFrame) -> tuple[str, list[str]]:
    """How the curve is fitted, and a note saying why: each subject's own curve where any session ran
    the adaptive design (its levels differ between subjects and were chosen from their own RTs),
    else the paper's level means."""
    adaptive = adaptive_sessions(trials)
    if not adaptive:
        return "level means", []
    fixed = trials.groupby(["subject", "session"]).ngroups - len(adaptive)
    mix = f" and {fixed} of the fixed design" if fixed else ""
    return "subject curves", [f"{len(adaptive)} sessions of the adaptive design{mix}: fitted by each subject's own "
                              "curve (the answer's first note says how)"]


def _degree_comparison(m: np.ndarray, rt: np.ndarray, weights: np.ndarray) -> list[DegreeFit]:
    """Polynomials of degree 2-4 on the level means, where there are more levels than the degree."""
    comparison = []
    for degree in (2, 3, 4):
        if degree < len(m):
            f = fit_polynomial(m, rt, degree, weights)
            comparison.append(DegreeFit(degree, None if f.saturated else f.aic, None if f.saturated else f.bic, f.r2,
                                        f.saturated, leave_one_level_out(m, rt, degree), f.best_m))
    return comparison


def _by_method(est, levels: list[LevelMean], weights: np.ndarray) -> tuple[list[DegreeFit], list[dict], PolyFit]:
    """What the report adds to the fit, as the estimate's method makes it: the degree comparison,
    each subject's own curve, and the curve of all trials (right or wrong first click)."""
    degree = est.fit.degree
    if est.method == "subject curves":
        return (_curves_comparison(est.correct), subject_curves.per_subject(est.correct, degree),
                curves_fit(subject_curves.fit_subject_curves(est.usable, degree)))
    m = np.array([lv.m for lv in levels if lv.fitted])
    rt = np.array([lv.mean_rt for lv in levels if lv.fitted])
    return (_degree_comparison(m, rt, weights), per_subject(est.cells, est.counts, est.correct, degree),
            fit_polynomial(m, np.array([lv.mean_rt_all for lv in levels if lv.fitted], float), 4))


def _curves_comparison(correct: pd.DataFrame) -> list[DegreeFit]:
    """The subjects' own curves of degree 2-4: where each puts the group's lowest point (no AIC or
    leave-one-level-out: there is no one table of level means to fit)."""
    out = []
    for degree in (2, 3, 4):
        try:
            fit = curves_fit(subject_curves.fit_subject_curves(correct, degree))
        except ValueError:
            continue
        out.append(DegreeFit(degree, None, None, float("nan"), False, float("nan"), fit.best_m))
    return out


def _origins(trials: pd.DataFrame) -> tuple[dict, list[str]]:
    """How many sessions came from each place ({origin: count}), and a note naming them where any
    came from elsewhere than the lab."""
    origins = trials.groupby(["subject", "session"])["origin"].first().value_counts().to_dict()
    origin_notes = []
    if set(origins) - {"lab"}:
        where = trials.groupby(["subject", "session"])["origin"].first()
        origin_notes.append("sessions by where they were recorded: " + "; ".join(
            f"{n} {o} ({ORIGINS[o]}): " + ", ".join(f"sub-{a}/ses-{b}" for (a, b), v in where.items() if v == o)
            for o, n in sorted(origins.items())))
    return origins, origin_notes


def _off_design(trials: pd.DataFrame, planned: list[float]) -> list[str]:
    """A note naming each main trial at a level the protocols do not have (a table edited by hand):
    fitted like the others, and said."""
    if not planned:
        return []
    main = trials[~trials["practice"].astype(bool)]
    odd = main[~np.isclose(main["m"].to_numpy(float)[:, None], np.array(planned)[None]).any(axis=1)]
    if odd.empty:
        return []
    where = "; ".join(f"m = {m:g}: " + ", ".join(f"sub-{a}/ses-{b} trial {t}" for a, b, t in
                                                g[["subject", "session", "trial"]].itertuples(index=False))
                      for m, g in odd.groupby("m"))
    return [f"trials at levels not in the protocol's design ({', '.join(f'{x:g}' for x in planned)}), fitted as "
            f"recorded: {where}"]


def _missing(planned: list[float], tested: np.ndarray, dropped: list[dict], nominal: list[float],
             *, level: str) -> list[float]:
    """The planned levels with no main trial at all: by the nominal levels the trials were run at
    (on the achieved scale a level with trials stands elsewhere, and is not missing)."""
    if level == "achieved":
        return [x for x in planned if not np.any(np.isclose(nominal, x))]
    return [x for x in planned if not np.any(np.isclose(tested, x)) and not any(np.isclose(d["m"], x) for d in dropped)]


def other_scale(best_m: float, achieved: list[dict], level: str) -> float | None:
    """The best m on the other scale (achieved for a nominal fit, nominal for an achieved one), read
    off the nominal -> achieved medians piecewise linearly; None without that table."""
    if len(achieved) < 2:
        return None
    nominal = np.array([a["nominal"] for a in achieved])
    median = np.array([a["median"] for a in achieved])
    if level == "achieved":
        order = np.argsort(median)
        return float(np.interp(best_m, median[order], nominal[order]))
    return float(np.interp(best_m, nominal, median))


def _with_other_scale(answer: dict, achieved: list[dict], level: str) -> dict:
    """The answer with the best m on the other scale ({scale, best_m, differs}: differs, whether
    it lies farther from the best m than the confidence set's half-width), where there is one."""
    if answer.get("best_m") is None:
        return answer
    other = other_scale(answer["best_m"], achieved, level)
    if other is None:
        return answer
    half = 0.5 * (answer["ci_high"] - answer["ci_low"])
    return {**answer, "other_scale": {"scale": "nominal" if level == "achieved" else "achieved",
                                      "best_m": round(other, 6), "differs": bool(abs(other - answer["best_m"]) > half)}}


def _answer(est) -> dict:
    """What the study names: the best m (None without evidence of an m effect, or for a saturated
    fit, with the reason), its confidence set, the digits they are worth, and whether the set reaches
    an end of the range."""
    q, b, e = est.fit, est.bootstrap, est.effect
    accuracy = est.main.groupby("m")["correct"].agg(["mean", "size"])
    peak = None
    if len(accuracy) >= 4 and np.ptp(accuracy["mean"]) > 0:  # accuracy's own best: a quadratic through the levels
        f = fit_polynomial(accuracy.index.to_numpy(float), -accuracy["mean"].to_numpy(float), 2,
                           accuracy["size"].to_numpy(float))
        peak = f.best_m
    if q.saturated:
        return {"best_m": None, "why": "saturated", "digits": 2, "accuracy_peak_m": peak}
    out = {"best_m": est.answer, "ci_low": b["ci_low"], "ci_high": b["ci_high"], "level": b["level"],
           "digits": digits_for(b["ci_high"] - b["ci_low"]), "reaches_low": b["reaches_low"],
           "reaches_high": b["reaches_high"], "paper_in_set": b["paper_in_set"],
           "why": None if e.get("evidence") else "no evidence that RT depends on m", "accuracy_peak_m": peak}
    return out


def _level_means(est) -> list[LevelMean]:
    """Per level with main trials: correct-trial means (the fitted ones, and those of a level left
    out), all-trial means, accuracy, and the counts of its rows."""
    cells_all = est.usable.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean")
    per_all = per_level_table(cells_all, est.usable).set_index("m")
    cells_correct = est.correct_all.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean")
    per_correct = per_level_table(cells_correct, est.correct_all).set_index("m") if len(cells_correct.columns) else None
    acc_cells = est.main.pivot_table(index="subject", columns="m", values="correct", aggfunc="mean")
    acc = acc_cells.mean(axis=0)
    acc_se = acc_cells.std(axis=0, ddof=1) / np.sqrt(acc_cells.count(axis=0)) if len(acc_cells) > 1 else acc * np.nan
    fitted = set(est.levels["m"].tolist())
    timed = est.main["timed_out"] if "timed_out" in est.main else est.main["rt"].isna()
    out = []
    for m in sorted(est.main["m"].unique()):
        get = lambda series: finite_or_none(series.get(m, np.nan))
        rows = est.main[np.isclose(est.main["m"], m)]
        n_timed = int(timed[rows.index].astype(bool).sum())
        n_correct = int(rows["correct"].astype(bool).sum())
        here = per_correct.loc[m] if per_correct is not None and m in per_correct.index else None
        out.append(LevelMean(float(m), None if here is None else finite_or_none(here["mean_rt"]),
                             None if here is None else finite_or_none(here["se"]),
                             0 if here is None else int(here["n_subjects"]), 0 if here is None
                             else int(here["n_trials"]),
                             get(per_all["mean_rt"]), get(per_all["se"]), get(acc), get(acc_se), int(len(rows)),
                             n_correct,
                             int(len(rows)) - n_correct - n_timed, n_timed, float(m) in fitted))
    return out


def _observers(files: list[str]) -> list[str]:
    """The model observers named in the sidecars of simulated sessions."""
    names = set()
    for f in files:
        try:
            meta = json.loads(Path(f).with_suffix(".json").read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(meta.get("Observer"), dict) and meta.get("Simulated", meta.get("simulated")):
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


