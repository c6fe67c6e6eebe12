"""How sure the answer is: whether RT depends on m at all, where its lowest point may lie, and what
that lowest point is worth in seconds.

- Levels held by too few correct trials are left out by a stated rule (`usable_levels`): at least
  MIN_LEVEL_TRIALS correct trials with an RT, from at least half the subjects. A level that one
  lucky correct trial would represent is not a mean.
- The m effect first (`effect_test`): a repeated-measures ANOVA of the subjects' level means
  (Huynh-Feldt corrected for the levels' unequal covariances; one subject: a one-way ANOVA over its
  trials). Without evidence (p >= ALPHA) no best m is named. Greenhouse-Geisser's correction, the
  other common one, found the template observer's effect in 23 % of 5-subject studies against
  Huynh-Feldt's 61 %, for false positives of 0 % and 7 % on flat curves (STATISTICS.md).
- Level means are weighed by what they hold: the polynomial is fitted by weighted least squares,
  each level by its number of correct trials (equal numbers: ordinary least squares).
- The lowest point's confidence set (`minimum_set`, 95 %): every m at which the fitted curve's slope
  is not told from zero by Student's t over the subjects' own slopes there (n - 1 degrees of
  freedom; the slope is a fixed weighted sum of the level means, so each subject's is the same sum
  of its own), and the curve not significantly bent down; an end of the range where the slope does
  not point into it. Its coverage of the truth (the same weighted polynomial through the true level
  means) is measured on generators unlike the model observers, curves that are not quartics among
  them (STATISTICS.md, benchmarks/stat_coverage.py). Where the curve is flat the set is wide, as it
  should be; it reaching an end of the tested range says the minimum may lie at or beyond it.
- What the lowest point is worth (`delta_vs_0`, `delta_vs_paper`): the curve's lowest point minus
  its value at m = 0 and at the paper's m; its limits the widest over every m of the confidence set
  of the curve at m minus there (Student's t over the subjects' own curves), so they carry the choice
  of the best m from the same data; printed only with evidence of an effect.
"""
from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sstats

ALPHA = 0.05
MIN_LEVEL_TRIALS = 3
PAPER_BEST_M = 0.821898  # Nakamura & Morishima's answer
# a linear function of a curve's coefficients, rows G (K, degree + 1) -> (estimate (K,), SE (K,),
# degrees of freedom, how)
Functional = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, int, str]]


def usable_levels(cells: pd.DataFrame, counts: pd.DataFrame) -> tuple[list[float], list[dict]]:
    """The levels the fit uses, and those it leaves out ([{m, correct_trials, subjects, why}]).

    cells: subject x level mean RT of correct trials (NaN: none); counts: the same, trial counts."""
    n = len(cells)
    kept, dropped = [], []
    for m in cells.columns:
        trials, subjects = int(counts[m].sum()), int(cells[m].notna().sum())
        why = []
        if trials < MIN_LEVEL_TRIALS:
            why.append(f"{trials} correct trials (fewer than {MIN_LEVEL_TRIALS})")
        if subjects < max(1, n / 2):
            why.append(f"correct trials from {subjects} of {n} subjects (fewer than half)")
        if why:
            dropped.append({"m": float(m), "correct_trials": trials, "subjects": subjects, "why": " and ".join(why)})
        else:
            kept.append(float(m))
    return kept, dropped


def effect_test(cells: pd.DataFrame, correct: pd.DataFrame) -> dict:
    """Does RT depend on m? {test, F, df1, df2, epsilon, p, subjects, levels, evidence} (test None
    with a note when none can be done). cells: subject x level means; correct: the trials."""
    if len(cells) >= 2:
        out = rm_anova(cells)
    else:
        out = oneway_anova(correct)
    out["evidence"] = out.get("p") is not None and out["p"] < ALPHA
    return out


def rm_anova(cells: pd.DataFrame) -> dict:
    """Repeated-measures ANOVA of one within-subject factor, the level m, on subject x level means
    (the subjects with every level), Huynh-Feldt corrected (its epsilon from Greenhouse-Geisser's,
    kept within [that, 1])."""
    full = cells.dropna(axis=0, how="any")
    n, k = full.shape
    if n < 2 or k < 2:
        return {"test": None, "p": None, "note": f"{n} subjects with every level: a repeated-measures test needs 2"}
    y = full.to_numpy(float)
    grand = y.mean()
    ss_m = n * np.sum((y.mean(axis=0) - grand) ** 2)
    resid = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + grand
    ss_e = float(np.sum(resid ** 2))
    df1, df2 = k - 1, (n - 1) * (k - 1)
    f = (ss_m / df1) / (ss_e / df2) if ss_e > 0 else float("inf")
    centre = np.eye(k) - 1.0 / k
    dc = centre @ np.cov(y, rowvar=False) @ centre
    denom = (k - 1) * np.trace(dc @ dc)
    gg = float(np.clip(np.trace(dc) ** 2 / denom, 1.0 / (k - 1), 1.0)) if denom > 0 else 1.0
    hf_den = (k - 1) * (n - 1 - (k - 1) * gg)
    eps = float(np.clip((n * (k - 1) * gg - 2) / hf_den, gg, 1.0)) if hf_den > 0 else 1.0
    p = float(sstats.f.sf(f, eps * df1, eps * df2)) if np.isfinite(f) else 0.0
    return {"test": "repeated-measures ANOVA, Huynh-Feldt corrected", "F": float(f), "df1": df1, "df2": df2,
            "epsilon": eps, "epsilon_gg": gg, "p": p, "subjects": int(n), "levels": int(k)}


def oneway_anova(trials: pd.DataFrame) -> dict:
    """One subject: a one-way ANOVA of its correct-trial RTs across the levels."""
    groups = [g["rt"].to_numpy(float) for _, g in trials.groupby("m")]
    if len(groups) < 2 or sum(len(g) for g in groups) <= len(groups):
        return {"test": None, "p": None, "note": "too few trials for a test across levels"}
    f, p = sstats.f_oneway(*groups)
    return {"test": "one-way ANOVA over the trials (one subject)", "F": float(f), "df1": len(groups) - 1,
            "df2": int(sum(len(g) for g in groups) - len(groups)), "epsilon": 1.0, "p": float(p), "subjects": 1,
            "levels": len(groups)}


def design(m: np.ndarray, degree: int) -> np.ndarray:
    return np.vander(np.asarray(m, dtype=float), degree + 1, increasing=True)


def weighted_coefficients(means: np.ndarray, weights: np.ndarray, levels: np.ndarray, degree: int) -> np.ndarray:
    """(B, degree + 1) ascending coefficients of weighted least-squares fits of level means (B, L)
    with weights (B, L), all at once."""
    x = design(levels, degree)
    a = np.einsum("lk,bl,lj->bkj", x, weights, x)
    rhs = np.einsum("lk,bl,bl->bk", x, weights, means)
    return np.linalg.solve(a, rhs[..., None])[..., 0]


@dataclass
class Resamples:
    """Bootstrap resamples of the level means: means and weights (B, L), and how many were drawn
    and dropped (a resample missing a level: no subject drawn had a correct trial there)."""

    means: np.ndarray
    weights: np.ndarray
    drawn: int
    dropped: int
    method: str

    @property
    def info(self) -> dict:
        """How the resamples were drawn, as the report says it."""
        return {"n_boot": int(len(self.means)), "drawn": self.drawn, "dropped": self.dropped, "method": self.method}


def resample(cells: pd.DataFrame, counts: pd.DataFrame, correct: pd.DataFrame, n_boot: int,
             *, rng: np.random.Generator) -> Resamples:
    """Subjects resampled (two or more), else the one subject's trials within each level."""
    levels = cells.columns.to_numpy(float)
    if len(cells) >= 2:
        values, weights = cells.to_numpy(float), counts.to_numpy(float)
        idx = rng.integers(len(values), size=(n_boot, len(values)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            means = np.nanmean(values[idx], axis=1)
        w = weights[idx].sum(axis=1)
        method = "subjects resampled"
    else:
        means, w = np.empty((n_boot, len(levels))), np.empty((n_boot, len(levels)))
        for k, level in enumerate(levels):
            rts = correct.loc[np.isclose(correct["m"], level), "rt"].to_numpy(float)
            means[:, k] = rts[rng.integers(len(rts), size=(n_boot, len(rts)))].mean(axis=1)
            w[:, k] = len(rts)
        method = "trials resampled within levels (one subject)"
    ok = np.all(np.isfinite(means), axis=1) & np.all(w > 0, axis=1)
    return Resamples(means[ok], w[ok], n_boot, int((~ok).sum()), method)


# the set's confidence level, and the one-sided level at which a point is also refused for being a
# maximum (the fitted curve significantly bent down there)
SET_LEVEL = 0.95
CONCAVE_ALPHA = 0.005
# and the level at which a point is refused for lying significantly above the fitted lowest point,
# by a critical value that holds for every pair of points at once (Scheffe's, over the curve's
# non-constant coefficients), so the lowest point's being chosen from the same data is carried
HIGHER_ALPHA = 0.01


def level_means_functional(cells: pd.DataFrame, correct: pd.DataFrame, weight: np.ndarray, levels: np.ndarray, *,
            degree: int) -> Functional:
    """Any fixed linear function of the weighted polynomial's coefficients (rows G, (K, degree + 1):
    the curve, its slope or its bend at some m) as its estimate, SE and degrees of freedom: what(G)
    -> (mean (K,), se (K,), df, how). The coefficients are a fixed weighted sum of the level means,
    so over the subjects each subject's own sum of its level means (a missing one counted at the
    level's mean) is averaged, its SE from their spread (Student's t with n - 1 degrees of freedom);
    one subject: its trials' spread within each level."""
    x = design(levels, degree)
    a = np.linalg.solve(x.T @ (weight[:, None] * x), x.T * weight[None])
    values = cells.to_numpy(float)
    means = np.nanmean(values, axis=0)
    if len(values) >= 2:
        filled = np.where(np.isfinite(values), values, means[None])
        n = len(values)

        def what(g):
            each = filled @ (g @ a).T  # (subjects, K)
            return each.mean(axis=0), each.std(axis=0, ddof=1) / np.sqrt(n), n - 1, \
                f"Student's t over the {n} subjects' own curves ({n - 1} degrees of freedom)"
    else:
        m, rt = correct["m"].to_numpy(float), correct["rt"].to_numpy(float)
        at = [rt[np.isclose(m, level)] for level in levels]
        var = np.array([r.var(ddof=1) / len(r) if len(r) >= 2 else 0.0 for r in at])
        df = max(int(len(correct)) - len(levels), 1)

        def what(g):
            f = g @ a
            return f @ means, np.sqrt((f ** 2) @ var), df, "Student's t over the one subject's trials"
    return what


def minimum_set(what: Functional, degree: int, xs: np.ndarray) -> tuple[np.ndarray, str]:
    """(grid,) which of the points xs may be the lowest point of the true curve (on the tested
    range), at SET_LEVEL; and how it was found. what: the estimate, SE and degrees of freedom of any
    linear function of the curve's coefficients (:func:`level_means_functional`, or analysis/curves.py's over the
    subjects' own curves).

    The curve's slope at x is such a function, so Student's t tests it. A point inside the range
    stays where its slope is not told from zero (two-sided) and the curve there is not
    significantly bent down (one-sided, CONCAVE_ALPHA): so the truth's own lowest point is refused
    at about SET_LEVEL's rate whatever the curve's shape. An end of the range stays where the slope
    there does not point into the range (one-sided: a lowest point at the low end has a slope of
    zero or more). Any point also leaves where the curve there lies significantly above the fitted
    lowest point (HIGHER_ALPHA, a critical value simultaneous over every pair of points): a far end
    the curve bends back down towards is no candidate when it is clearly slower than the best m."""
    powers = np.arange(degree + 1)
    slope_of = np.where(powers >= 1, powers, 0) * np.power(xs[:, None], np.maximum(powers - 1, 0))  # (grid, d + 1)
    bend_of = np.where(powers >= 2, powers * (powers - 1), 0) * np.power(xs[:, None], np.maximum(powers - 2, 0))
    slope, s_slope, df, how = what(slope_of)
    bend, s_bend, _, _ = what(bend_of)
    alpha, tiny = 1.0 - SET_LEVEL, 1e-12
    t_slope = slope / np.maximum(s_slope, tiny)
    inside = (np.abs(t_slope) <= sstats.t.ppf(1 - alpha / 2, df)) & \
        (bend / np.maximum(s_bend, tiny) >= -sstats.t.ppf(1 - CONCAVE_ALPHA, df))
    one_sided = sstats.t.ppf(1 - alpha, df)
    inside[0] = t_slope[0] >= -one_sided
    inside[-1] = t_slope[-1] <= one_sided
    value_of = design(xs, degree)  # (grid, d + 1)
    curve, _, _, _ = what(value_of)
    best = int(np.argmin(curve))
    above, s_above, _, _ = what(value_of - value_of[best][None])
    scheffe = np.sqrt(degree * sstats.f.ppf(1 - HIGHER_ALPHA, degree, df))
    inside &= above <= scheffe * s_above + tiny
    return inside, "the slope's test by " + how


def lowest_point_set(coef: np.ndarray, what: Functional, lo: float, hi: float, *, best_m: float,
                     boot_coefs: np.ndarray, boot_info: dict, paper_m: float, grid: int = 1401) -> dict:
    """The confidence set of the lowest point of the fitted curve on the tested range [lo, hi], and
    what the lowest point is worth. coef: the curve's ascending coefficients (degree + 1,); what: as
    for :func:`minimum_set`; boot_coefs: (B, degree + 1) resampled curves; boot_info: {n_boot,
    drawn, dropped, method} of those resamples.

    Returns: best_m (the fitted curve's lowest point), ci_low / ci_high (the set's ends: its hull when
    it is not one interval, `pieces` says), level (its nominal confidence), reaches_low / reaches_high
    (the set touches an end of the range: the minimum may lie at or beyond it), share_on_boundary (of
    resamples whose own curve is lowest at an end), delta_vs_0 / delta_vs_paper ({rt_s, ci_low,
    ci_high}: the curve at best m minus at m = 0 and at the paper's m, seconds, negative = faster),
    paper_in_set, band (the curve's pointwise band), median (of the resamples' own lowest points).
    """
    degree = len(coef) - 1
    xs = np.unique(np.append(np.linspace(lo, hi, grid), best_m))  # the fitted curve's exact lowest point among them
    value_of = design(xs, degree)  # (grid, degree + 1)
    curve = value_of @ coef
    k0 = int(np.argmin(np.abs(xs - best_m)))
    curves = boot_coefs @ value_of.T  # (B, grid)
    p = 1.0 - SET_LEVEL
    inside, how = minimum_set(what, degree, xs)
    inside[k0] = True  # the estimate itself (its slope is zero)
    pieces = int(np.sum(np.diff(inside.astype(int)) == 1) + inside[0])
    members = xs[inside]
    own_best = xs[np.argmin(curves, axis=1)]
    x0 = int(np.argmin(np.abs(xs - 0.0))) if lo <= 0 <= hi else None
    xp = int(np.argmin(np.abs(xs - paper_m))) if lo <= paper_m <= hi else None

    def delta(k):
        """The curve's lowest point minus its value at xs[k], with limits that carry the best m's
        having been chosen from the same data: over every m of the confidence set, the widest of
        the SET_LEVEL limits of the curve at m minus at xs[k] (Student's t over the subjects'
        own curves); measured coverage in STATISTICS.md."""
        if k is None:
            return None
        diff, se, df, _ = what(value_of - value_of[k][None])
        t = sstats.t.ppf(1 - p / 2, df)
        return {"rt_s": float(curve[k0] - curve[k]), "ci_low": float((diff - t * se)[inside].min()),
                "ci_high": float((diff + t * se)[inside].max())}
    band_lo, band_hi = np.quantile(curves, [p / 2, 1 - p / 2], axis=0)
    step = max(1, grid // 200)
    return {"best_m": float(xs[k0]), "best_rt": float(curve[k0]), "ci_low": float(members.min()),
            "ci_high": float(members.max()), "pieces": pieces, "level": SET_LEVEL, "set_method": how,
            "reaches_low": bool(inside[0]), "reaches_high": bool(inside[-1]),
            "share_on_boundary": float(np.mean((own_best <= lo + 1e-12) | (own_best >= hi - 1e-12))),
            "median": float(np.median(own_best)), **boot_info, "grid_step": float(xs[1] - xs[0]),
            "delta_vs_0": delta(x0), "delta_vs_paper": delta(xp),
            "paper_in_set": bool(xp is not None and inside[xp]),
            "band_m": xs[::step].tolist(), "band_low": band_lo[::step].tolist(), "band_high": band_hi[::step].tolist()}


def digits_for(width: float) -> int:
    """Decimals an estimate is worth with an interval this wide: two significant digits of the width."""
    if not np.isfinite(width) or width <= 0:
        return 2
    return int(max(0, min(4, 1 - np.floor(np.log10(width)))))


def per_subject(cells: pd.DataFrame, counts: pd.DataFrame, correct: pd.DataFrame, degree: int) -> list[dict]:
    """Each subject's own curve (weighted, on the levels it has): its lowest point, whether that lies
    inside the range, and its SET_LEVEL confidence set from the subject's own trials
    (:func:`minimum_set`, one subject); None where it holds too few levels for the degree (+ 1)."""
    out = []
    for subject, row in cells.iterrows():
        have = row.notna().to_numpy()
        levels = cells.columns.to_numpy(float)[have]
        entry = {"subject": str(subject), "levels": int(have.sum()), "best_m": None, "interior": None,
                 "ci_low": None, "ci_high": None}
        if have.sum() > degree + 1:
            weight = counts.loc[subject].to_numpy(float)[have]
            coef = weighted_coefficients(row.to_numpy(float)[have][None], weight[None], levels, degree)[0]
            xs = np.linspace(levels.min(), levels.max(), 801)
            best = xs[int(np.argmin(design(xs, degree) @ coef))]
            own = correct[correct["subject"] == subject]
            what = level_means_functional(row.to_frame().T.loc[:, have], own, weight, levels, degree=degree)
            inside, _ = minimum_set(what, degree, xs)
            inside[int(np.argmin(np.abs(xs - best)))] = True
            entry.update(best_m=float(best), interior=bool(levels.min() < best < levels.max()),
                         ci_low=float(xs[inside].min()), ci_high=float(xs[inside].max()))
        out.append(entry)
    return out


def subjects_differ(correct: pd.DataFrame) -> dict:
    """Do subjects differ in how RT depends on m (and so, possibly, in their lowest point)? The
    subject x level interaction of a two-way ANOVA over the correct trials: {F, df1, df2, p,
    evidence} ({p: None, note} with fewer than two subjects or no replicate trials)."""
    subjects, levels = correct["subject"].nunique(), correct["m"].nunique()
    cells = correct.groupby(["subject", "m"])["rt"]
    if subjects < 2 or levels < 2 or (cells.size() < 2).all():
        return {"p": None, "note": "fewer than two subjects, or no cell with two trials"}
    y = correct["rt"].to_numpy(float)
    grand = y.mean()
    fitted = cells.transform("mean").to_numpy(float)
    s_mean = correct.groupby("subject")["rt"].transform("mean").to_numpy(float)
    m_mean = correct.groupby("m")["rt"].transform("mean").to_numpy(float)
    ss_within = float(np.sum((y - fitted) ** 2))
    ss_inter = float(np.sum((fitted - s_mean - m_mean + grand) ** 2))
    n_cells = int(cells.ngroups)
    df1, df2 = (subjects - 1) * (levels - 1) - (subjects * levels - n_cells), len(y) - n_cells
    if df1 < 1 or df2 < 1 or ss_within <= 0:
        return {"p": None, "note": "too few trials for the test"}
    f = (ss_inter / df1) / (ss_within / df2)
    p = float(sstats.f.sf(f, df1, df2))
    return {"F": float(f), "df1": int(df1), "df2": int(df2), "p": p, "evidence": p < ALPHA,
            "test": "subject x level interaction, two-way ANOVA over the correct trials"}
