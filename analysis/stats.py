"""The statistics of the study: mean RTs per level, the paper's quartic, and the checks beyond it.

Levels are exaggeration values m. A polynomial RT(m) = c0 + c1 m + ... + cd m^d is fitted by
weighted least squares (statsmodels WLS, each level weighed by its correct trials) to the grand mean
RT of each level; its critical points are the real roots of the derivative; the best level is where
the polynomial is lowest within the tested range (a critical point, or an end of the range, which is
then said). How sure that answer is: analysis/inference.py.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats as sstats

# the two models, not statsmodels.api: that loads all of statsmodels (its plots, time series, data
# sets), 0.45 s more in every command that analyses
from statsmodels.regression.linear_model import OLS, WLS
from statsmodels.regression.mixed_linear_model import MixedLM

from . import curves as subject_curves
from .inference import (
    PAPER_BEST_M,
    design,
    effect_test,
    level_means_functional,
    lowest_point_set,
    resample,
    usable_levels,
    weighted_coefficients,
)


@dataclass
class PolyFit:
    """coef, se, ci_low, ci_high, pvalues: ascending powers c0..cd (RT in seconds, m unitless)."""

    degree: int
    coef: list[float]
    se: list[float]
    ci_low: list[float]
    ci_high: list[float]
    pvalues: list[float]
    r2: float
    aic: float
    bic: float
    n_levels: int
    critical_points: list[dict]
    best_m: float
    best_rt: float
    best_on_boundary: bool
    tested_range: tuple[float, float]
    note: str = ""
    saturated: bool = False  # as many coefficients as levels: the curve interpolates the means, nothing is tested

    def predict(self, m):
        return np.polyval(self.coef[::-1], m)


def lowest_in_range(coef: np.ndarray, lo: float, hi: float) -> tuple[float, bool, list[dict]]:
    """Where a polynomial (ascending coefficients) is lowest on [lo, hi]; whether that is an end;
    its critical points with their kind."""
    poly = np.polynomial.Polynomial(coef)
    deriv, second = poly.deriv(), poly.deriv(2)
    crit = []
    if deriv.degree() >= 1 and np.any(deriv.coef != 0):
        for r in deriv.roots():
            if abs(r.imag) < 1e-9:
                x = float(r.real)
                curv = float(second(x))
                kind = "minimum" if curv > 0 else "maximum" if curv < 0 else "inflection"
                crit.append({"m": x, "rt": float(poly(x)), "kind": kind, "in_range": bool(lo <= x <= hi)})
    candidates = [lo, hi] + [c["m"] for c in crit if c["in_range"]]
    values = [float(poly(x)) for x in candidates]
    k = int(np.argmin(values))
    return float(candidates[k]), k < 2, sorted(crit, key=lambda c: c["m"])


def fit_polynomial(m: np.ndarray, rt: np.ndarray, degree: int = 4, weights: np.ndarray | None = None) -> PolyFit:
    """Least-squares fit of the level means, weighted by `weights` (WLS; None: ordinary least
    squares); the degree drops to (levels - 1) when there are too few levels.

    A fit with as many coefficients as levels (5 levels for the quartic) passes through every mean:
    it is marked `saturated`, has no AIC/BIC (NaN; its likelihood is unbounded) and no SEs, and
    its lowest point is no estimate of anything.
    """
    m, rt = np.asarray(m, float), np.asarray(rt, float)
    note = ""
    if len(m) <= degree:
        note = f"only {len(m)} levels: fitted a degree-{len(m) - 1} polynomial instead of degree {degree}"
        degree = len(m) - 1
    if degree < 1:
        raise ValueError("a fit needs at least two levels")
    res = (OLS(rt, design(m, degree)) if weights is None else
           WLS(rt, design(m, degree), weights=np.asarray(weights, float))).fit()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ci = np.asarray(res.conf_int(0.05)) if res.df_resid > 0 else np.full((degree + 1, 2), np.nan)
        se = np.asarray(res.bse) if res.df_resid > 0 else np.full(degree + 1, np.nan)
        pv = np.asarray(res.pvalues) if res.df_resid > 0 else np.full(degree + 1, np.nan)
    lo, hi = float(m.min()), float(m.max())
    best, boundary, crit = lowest_in_range(res.params, lo, hi)
    saturated = degree + 1 >= len(m)
    if saturated:
        note = (note + "; " if note else "") + (f"the degree-{degree} polynomial has as many coefficients as there are "
                                                 f"levels ({len(m)}): it interpolates the means; no test possible")
    return PolyFit(degree, res.params.tolist(), se.tolist(), ci[:, 0].tolist(), ci[:, 1].tolist(), pv.tolist(),
                   float(res.rsquared), float("nan") if saturated else float(res.aic),
                   float("nan") if saturated else float(res.bic), len(m), crit, best,
                   float(np.polynomial.Polynomial(res.params)(best)), boundary, (lo, hi), note, saturated)


def leave_one_level_out(m: np.ndarray, rt: np.ndarray, degree: int) -> float:
    """RMSE (s) of predicting each level's mean from a fit to the other levels; nan if too few."""
    errs = []
    for k in range(len(m)):
        keep = np.arange(len(m)) != k
        if keep.sum() <= degree:
            return float("nan")
        coef, *_ = np.linalg.lstsq(design(m[keep], degree), rt[keep], rcond=None)
        errs.append(float((design(m[k:k + 1], degree) @ coef)[0] - rt[k]))
    return float(np.sqrt(np.mean(np.square(errs))))


def mixed_model(trials: pd.DataFrame, degree: int, lo: float, hi: float) -> dict:
    """log RT ~ m + ... + m^degree with a random intercept per subject (statsmodels MixedLM)."""
    n_subj = trials["subject"].nunique()
    if n_subj < 2:
        return {"fitted": False, "note": "one subject: a random intercept per subject cannot be estimated"}
    data = trials.assign(log_rt=np.log(trials["rt"].to_numpy(float)))
    X = pd.DataFrame(design(data["m"].to_numpy(float), degree), columns=[f"m^{k}" for k in range(degree + 1)],
                     index=data.index)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = MixedLM(data["log_rt"], X, groups=data["subject"]).fit(reml=True)
        except (np.linalg.LinAlgError, ValueError) as err:
            return {"fitted": False, "note": f"MixedLM failed: {err}"}
    fe = res.fe_params.to_numpy()
    best, boundary, crit = lowest_in_range(fe, lo, hi)
    ci = res.conf_int().loc[X.columns]
    return {"fitted": True, "n_subjects": int(n_subj), "n_trials": int(len(data)), "converged": bool(res.converged),
            "coef": fe.tolist(), "ci_low": ci[0].tolist(), "ci_high": ci[1].tolist(),
            "subject_sd": float(np.sqrt(max(float(res.cov_re.iloc[0, 0]), 0.0))),
            "residual_sd": float(np.sqrt(res.scale)),
            "best_m": best, "best_on_boundary": boundary,
            "warnings": sorted({str(w.message).splitlines()[0] for w in caught})[:5]}


def _others(values: pd.Series, cells: list[pd.Series], centre: str) -> pd.Series:
    """For each trial, the median or mean (`centre`) of the other trials of its cell, NaNs left out
    (NaN where it has no other). One numpy step per cell: pandas' transform with a function and
    nanmedian took 30-45 ms for a study of 8 subjects, and a coverage study cleans thousands."""
    v = values.to_numpy(float)
    out = np.full(len(v), np.nan)
    for idx in values.groupby(cells, sort=False).indices.values():
        others = np.broadcast_to(v[idx], (len(idx), len(idx))).copy()
        np.fill_diagonal(others, np.nan)
        n = np.sum(~np.isnan(others), axis=1)
        rows = np.arange(len(idx))
        if centre == "median":
            ranked = np.sort(others, axis=1)  # NaNs last
            middle = 0.5 * (ranked[rows, np.maximum(n - 1, 0) // 2] + ranked[rows, n // 2])
        else:
            middle = np.where(np.isnan(others), 0.0, others).sum(axis=1) / np.maximum(n, 1)
        out[idx] = np.where(n > 0, middle, np.nan)
    return pd.Series(out, index=values.index)


@dataclass
class Cleaning:
    rule: str
    rt_min: float
    rt_max: float
    k: float
    counts: dict = field(default_factory=dict)
    cell_width: float | None = None  # the outlier rule's cells: subject x level (None), or m rounded to it


def clean(trials: pd.DataFrame, rule: str = "mad", k: float = 3.0, rt_min: float = 0.15,
          *, rt_max: float = 30.0, cell_width: float | None = None) -> tuple[pd.DataFrame, Cleaning]:
    """Drop practice trials and outliers; returns the trials kept for RT analyses (with column
    `outlier` on all main trials) and what was dropped.

    Rules: RTs outside [rt_min, rt_max] s are outliers; then, on log RT, each trial's residual from
    the median ('mad') or mean ('sd') of the *other* trials of its subject x level cell is compared
    with that subject's spread of residuals: over k robust SDs (1.4826 MAD) or k SDs is an outlier;
    'none' skips this. Residuals, not raw RTs, so that a slow level is not taken for outliers; the
    others' centre, so that the trial itself does not pull the centre towards it.
    Timed-out trials (no RT) count as errors and are left out of RT means.
    """
    info = Cleaning(rule, rt_min, rt_max, k, cell_width=cell_width)
    main = trials[~trials["practice"]].copy()
    info.counts["practice"] = int(trials["practice"].sum())
    no_rt = main["rt"].isna()
    info.counts["no_rt"] = int(no_rt.sum())
    bounds = (main["rt"] < rt_min) | (main["rt"] > rt_max)
    main["outlier"] = bounds.fillna(False)
    if rule != "none":
        log_rt = np.log(main["rt"].where(~no_rt & ~main["outlier"]))
        cell = [main["subject"], main["m"] if cell_width is None else (main["m"] / cell_width).round()]
        if rule == "mad":
            resid = log_rt - _others(log_rt, cell, "median")
            spread = 1.4826 * resid.abs().groupby(main["subject"]).transform("median")
        elif rule == "sd":
            resid = log_rt - _others(log_rt, cell, "mean")
            spread = resid.groupby(main["subject"]).transform("std")
        else:
            raise ValueError(f"outlier rule must be mad, sd or none, got {rule!r}")
        far = (resid.abs() > k * spread) & (spread > 0)
        main["outlier"] |= far.fillna(False)
    info.counts["outliers"] = int(main["outlier"].sum())
    info.counts["outliers_by_subject"] = {str(k): int(v) for k, v in main.groupby("subject")["outlier"].sum().items()}
    return main, info


def per_level(cells: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """Grand mean and SE per level: over subject means (SE = SD / sqrt(n)), over trials for one subject."""
    rows = []
    m_all, rt_all = trials["m"].to_numpy(float), trials["rt"].to_numpy(float)
    for m, column in zip(cells.columns, cells.to_numpy(float).T):
        vals = column[np.isfinite(column)]
        t = rt_all[np.isclose(m_all, m)]
        if len(vals) >= 2:
            se = vals.std(ddof=1) / np.sqrt(len(vals))
        else:
            se = t.std(ddof=1) / np.sqrt(len(t)) if len(t) >= 2 else float("nan")
        rows.append({"m": float(m), "mean_rt": float(vals.mean()), "se": float(se), "n_subjects": int(len(vals)),
                     "n_trials": int(len(t))})
    return pd.DataFrame(rows)


@dataclass
class Estimate:
    """The study's answer from a trial table: cleaned trials, level means, the polynomial, how sure.

    main: main trials with `outlier`; usable: with an RT and no outlier; correct_all: of those, first
    click correct; correct: the same on the levels the fit uses; cells, counts: subject x level mean RT and number of
    correct trials there; levels: per-level table; dropped_levels: levels left out and why
    (analysis/inference.py: usable_levels); fit: the weighted polynomial on the level means (method
    "level means") or the mean of the subjects' own curves ("subject curves", analysis/curves.py);
    effect: the test of an m effect; bootstrap: the lowest point's confidence set and what it is
    worth (None for a saturated fit); dropped_subjects: [{subject, levels, why}] subjects whose own
    curve could not be fitted (subject curves).
    """

    main: pd.DataFrame
    cleaning: Cleaning
    usable: pd.DataFrame
    correct_all: pd.DataFrame
    correct: pd.DataFrame
    cells: pd.DataFrame
    counts: pd.DataFrame
    levels: pd.DataFrame
    dropped_levels: list[dict]
    fit: PolyFit
    effect: dict
    bootstrap: dict | None
    method: str = "level means"
    dropped_subjects: list[dict] = field(default_factory=list)

    @property
    def answer(self) -> float | None:
        """The best m the study names: None without evidence of an m effect, or with a saturated fit."""
        return self.fit.best_m if self.effect.get("evidence") and not self.fit.saturated else None


METHODS = ("level means", "subject curves")


def estimate(trials: pd.DataFrame, rule: str = "mad", k: float = 3.0, rt_min: float = 0.15, *, rt_max: float = 30.0,
             n_boot: int = 4000, rng: np.random.Generator | None = None, degree: int = 4,
             method: str = "level means") -> Estimate:
    """Clean, average, test and fit exactly as `analyze` does; `simulate power` calls this too.

    trials: one row per trial with subject, m, rt (s), correct, practice. method: "level means"
    (the paper's: the weighted polynomial through the levels' grand means) or "subject curves"
    (the mean of each subject's own curve, for levels that differ between subjects). Raises
    ValueError when no correct trial with an RT is left, or fewer than two levels hold enough of
    them (no subject has enough levels for its own curve).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    # the subjects' own curves are for levels that differ between subjects: cells of whole levels
    main, cleaning = clean(trials, rule, k, rt_min, rt_max=rt_max,
                           cell_width=1.0 if method == "subject curves" else None)
    if main.empty:
        raise ValueError(f"only practice trials ({len(trials)}): no main trial to fit (a session stopped during its "
                         "practice?)")
    usable = main[main["rt"].notna() & ~main["outlier"]]
    correct = correct_all = usable[usable["correct"]]
    if correct.empty:
        raise ValueError("no correct trials with a reaction time remain after cleaning")
    rng = rng if rng is not None else np.random.default_rng(0)
    if method == "subject curves":
        return _by_subject_curves(main, cleaning, usable, correct, degree=degree, n_boot=n_boot, rng=rng)
    # every level with main trials, so a level without one correct trial is left out by name, not lost
    every = sorted(main["m"].unique())
    cells = correct.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean").reindex(columns=every)
    counts = correct.pivot_table(index="subject", columns="m", values="rt",
                                 aggfunc="size").reindex_like(cells).fillna(0)
    kept, dropped = usable_levels(cells, counts)
    if len(kept) < 2:
        why = "; ".join(f"m = {d['m']:g}: {d['why']}" for d in dropped)
        raise ValueError(f"fewer than two levels hold enough correct trials ({why})")
    cells, counts = cells[kept], counts[kept]
    correct = correct[correct["m"].isin(kept)]
    levels = per_level(cells, correct)
    weights = counts.sum(axis=0).to_numpy(float)
    m = levels["m"].to_numpy()
    fit = fit_polynomial(m, levels["mean_rt"].to_numpy(), degree, weights)
    effect = effect_test(cells, correct)
    boot = None
    if not fit.saturated:
        drawn = resample(cells, counts, correct, n_boot, rng=rng)
        coef = weighted_coefficients(levels["mean_rt"].to_numpy()[None], weights[None], m, fit.degree)[0]
        boot = lowest_point_set(coef, level_means_functional(cells, correct, weights, m, degree=fit.degree),
                                float(m.min()), float(m.max()), best_m=fit.best_m,
                                boot_coefs=weighted_coefficients(drawn.means, drawn.weights, m, fit.degree),
                                boot_info=drawn.info, paper_m=PAPER_BEST_M)
    return Estimate(main, cleaning, usable, correct_all, correct, cells, counts, levels, dropped, fit, effect, boot)


def _by_subject_curves(main: pd.DataFrame, cleaning: Cleaning, usable: pd.DataFrame, correct_all: pd.DataFrame, *,
                       degree: int, n_boot: int, rng: np.random.Generator) -> Estimate:
    """estimate() by the subjects' own curves (analysis/curves.py): every level kept, subjects
    without enough levels for a curve of their own left out by name."""
    curves = subject_curves.fit_subject_curves(correct_all, degree)
    correct = correct_all[correct_all["subject"].astype(str).isin(curves.subjects)]
    cells = correct.pivot_table(index="subject", columns="m", values="rt", aggfunc="mean")
    counts = correct.pivot_table(index="subject", columns="m", values="rt", aggfunc="size").reindex_like(cells)
    counts = counts.fillna(0)
    fit = curves_fit(curves)
    shown = correct_all.groupby("m")["rt"].size().reindex(sorted(main["m"].unique()), fill_value=0)
    dropped = [{"m": float(m), "correct_trials": 0, "subjects": 0, "why": "no correct trial with an RT"}
               for m, n in shown.items() if n == 0]
    coefs, info = subject_curves.resample(curves, n_boot, rng=rng)
    lo, hi = fit.tested_range
    boot = lowest_point_set(np.asarray(fit.coef), subject_curves.functional(curves), lo, hi, best_m=fit.best_m,
                            boot_coefs=coefs, boot_info=info, paper_m=PAPER_BEST_M)
    return Estimate(main, cleaning, usable, correct_all, correct, cells, counts, per_level(cells, correct), dropped,
                    fit, subject_curves.effect_test(curves, correct), boot, "subject curves", curves.dropped)


def curves_fit(curves: subject_curves.SubjectCurves) -> PolyFit:
    """The group curve (the mean of the subjects' own curves) as a PolyFit: its coefficients' SEs and
    limits by Student's t over the subjects (one subject: over its trials); no R^2, AIC or BIC (it
    is fitted to no one table of means)."""
    coef, se, df = subject_curves.group_coefficients(curves)
    t = sstats.t.ppf(0.975, df)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = 2 * sstats.t.sf(np.abs(coef / se), df)
    lo, hi = float(curves.levels.min()), float(curves.levels.max())
    best, boundary, crit = lowest_in_range(coef, lo, hi)
    return PolyFit(curves.degree, coef.tolist(), se.tolist(), (coef - t * se).tolist(), (coef + t * se).tolist(),
                   p.tolist(), float("nan"), float("nan"), float("nan"), int(len(curves.levels)), crit, best,
                   float(np.polynomial.Polynomial(coef)(best)), boundary, (lo, hi))
