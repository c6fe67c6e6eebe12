"""Each subject's own curve: the analysis of uneven, continuous levels (adaptive and mixed sessions).

Where subjects were shown different levels (the adaptive design chooses each participant's levels
from their own RTs), a level's grand mean is over whichever subjects were shown it, and a curve
through those means mixes how RT depends on m with who was shown where. Instead each subject's own
polynomial is fitted by least squares to their correct trials, at whatever levels they were shown,
and the group's curve is the mean of the subjects' curves. Its lowest point's confidence set is the
slope's test over the subjects' own slopes (analysis/inference.py: minimum_set), as for fixed
levels; the m effect is Hotelling's T^2 on the subjects' non-constant coefficients. Their coverage
of the true curve's lowest point is measured in STATISTICS.md (benchmarks/stat_adaptive_analysis.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sstats

from .inference import ALPHA, Functional, design, minimum_set


@dataclass
class SubjectCurves:
    """subjects: those fitted; coef: (n, degree + 1) each one's ascending coefficients (RT in s);
    cov: (degree + 1, degree + 1) the coefficients' sampling covariance (one subject only, else
    None); df: its residual degrees of freedom (one subject); levels: the distinct levels fitted;
    dropped: [{subject, levels, why}] subjects left out."""

    subjects: list[str]
    coef: np.ndarray
    cov: np.ndarray | None
    df: int
    levels: np.ndarray
    dropped: list[dict]

    @property
    def degree(self) -> int:
        return self.coef.shape[1] - 1


def min_levels(degree: int) -> int:
    """Distinct levels a subject's own curve needs: one more than its coefficients, so it is no
    interpolation."""
    return degree + 2


def fit_subject_curves(correct: pd.DataFrame, degree: int) -> SubjectCurves:
    """Each subject's least-squares polynomial through their correct trials (subject, m, rt).
    ValueError when no subject holds min_levels(degree) distinct levels."""
    coefs, names, dropped, last = [], [], [], None
    for subject, own in correct.groupby("subject", sort=True):
        m, rt = own["m"].to_numpy(float), own["rt"].to_numpy(float)
        distinct = len(np.unique(m))
        if distinct < min_levels(degree):
            dropped.append({"subject": str(subject), "levels": distinct,
                            "why": f"correct trials at {distinct} levels (a degree-{degree} curve of its own needs "
                                   f"{min_levels(degree)})"})
            continue
        x = design(m, degree)
        coefs.append(np.linalg.lstsq(x, rt, rcond=None)[0])
        names.append(str(subject))
        last = (x, rt)
    if not coefs:
        raise ValueError(f"no subject has correct trials at {min_levels(degree)} or more levels: no curve of its own "
                         "can be fitted")
    cov, df = None, 0
    if len(coefs) == 1:  # one subject: its coefficients' covariance over its trials
        x, rt = last
        df = len(rt) - (degree + 1)
        cov = np.linalg.inv(x.T @ x) * float(np.sum((rt - x @ coefs[0]) ** 2)) / max(df, 1)
    fitted = correct[correct["subject"].astype(str).isin(names)]
    return SubjectCurves(names, np.array(coefs), cov, df, np.unique(fitted["m"].to_numpy(float)), dropped)


def functional(curves: SubjectCurves) -> Functional:
    """Any linear function of the group curve's coefficients (rows G): the mean of the subjects'
    own values, its SE from their spread (Student's t, n - 1 degrees of freedom); one subject: from
    its coefficients' covariance over its trials."""
    n = len(curves.subjects)
    if n >= 2:
        def what(g):
            each = curves.coef @ g.T
            return each.mean(axis=0), each.std(axis=0, ddof=1) / np.sqrt(n), n - 1, \
                f"Student's t over the {n} subjects' own curves, each fitted to its own trials ({n - 1} degrees " \
                "of freedom)"
    else:
        def what(g):
            return g @ curves.coef[0], np.sqrt(np.einsum("kj,ji,ki->k", g, curves.cov, g)), curves.df, \
                "Student's t over the one subject's trials (its own least-squares curve)"
    return what


def group_coefficients(curves: SubjectCurves) -> tuple[np.ndarray, np.ndarray, int]:
    """The group curve's coefficients (the subjects' mean), their SEs and degrees of freedom."""
    what = functional(curves)
    mean, se, df, _ = what(np.eye(curves.degree + 1))
    return mean, se, df


def resample(curves: SubjectCurves, n_boot: int, *, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """(B, degree + 1) resampled group curves and how they were drawn: subjects resampled (two or
    more); one subject: its coefficients drawn from their sampling distribution."""
    n = len(curves.subjects)
    if n >= 2:
        coefs = curves.coef[rng.integers(n, size=(n_boot, n))].mean(axis=1)
        method = "subjects' own curves resampled"
    else:
        coefs = rng.multivariate_normal(curves.coef[0], curves.cov, size=n_boot)
        method = "the one subject's curve drawn from its coefficients' sampling distribution"
    return coefs, {"n_boot": int(n_boot), "drawn": int(n_boot), "dropped": 0, "method": method}


def effect_test(curves: SubjectCurves, correct: pd.DataFrame) -> dict:
    """Does RT depend on m? Five subjects or more (for a quartic): Hotelling's T^2 that the mean of
    the subjects' non-constant coefficients is zero. Fewer: an F test over the trials, RT on each
    subject's own intercept and the polynomial against the intercepts alone (it takes the trials as
    independent, so it is said)."""
    n, d = len(curves.subjects), curves.degree
    if n > d:
        c = curves.coef[:, 1:]
        mean, cov = c.mean(axis=0), np.atleast_2d(np.cov(c, rowvar=False))
        t2 = float(n * mean @ np.linalg.solve(cov, mean))
        f = (n - d) / (d * (n - 1)) * t2
        p = float(sstats.f.sf(f, d, n - d))
        return {"test": f"Hotelling's T^2 on the {n} subjects' own curves (their {d} non-constant coefficients)",
                "F": f, "df1": d, "df2": n - d, "epsilon": 1.0, "p": p, "subjects": n,
                "levels": int(len(curves.levels)), "evidence": p < ALPHA}
    fitted = correct[correct["subject"].astype(str).isin(curves.subjects)]
    rt = fitted["rt"].to_numpy(float)
    intercepts = pd.get_dummies(fitted["subject"].astype(str)).to_numpy(float)
    full = np.hstack([intercepts, design(fitted["m"].to_numpy(float), d)[:, 1:]])
    rss = [float(np.sum((rt - x @ np.linalg.lstsq(x, rt, rcond=None)[0]) ** 2)) for x in (intercepts, full)]
    df2 = len(rt) - full.shape[1]
    if df2 < 1 or rss[1] <= 0:
        return {"test": None, "p": None, "note": "too few trials for a test across levels", "evidence": False}
    f = ((rss[0] - rss[1]) / d) / (rss[1] / df2)
    p = float(sstats.f.sf(f, d, df2))
    return {"test": f"F test over the trials of {n} subject{'s' if n > 1 else ''} (each its own intercept; trials "
                    "taken as independent)", "F": float(f), "df1": d, "df2": int(df2), "epsilon": 1.0, "p": p,
            "subjects": n, "levels": int(len(curves.levels)), "evidence": p < ALPHA}


def per_subject(correct: pd.DataFrame, degree: int) -> list[dict]:
    """Each subject's own curve on its own range: its lowest point, whether inside, and its
    SET_LEVEL confidence set from its own trials; None where it holds too few levels."""
    out = []
    for subject, own in correct.groupby("subject", sort=True):
        levels = np.unique(own["m"].to_numpy(float))
        entry = {"subject": str(subject), "levels": int(len(levels)), "best_m": None, "interior": None,
                 "ci_low": None, "ci_high": None}
        if len(levels) >= min_levels(degree):
            curves = fit_subject_curves(own, degree)
            xs = np.linspace(levels.min(), levels.max(), 801)
            best = xs[int(np.argmin(design(xs, degree) @ curves.coef[0]))]
            inside, _ = minimum_set(functional(curves), degree, xs)
            inside[int(np.argmin(np.abs(xs - best)))] = True
            entry.update(best_m=float(best), interior=bool(levels.min() < best < levels.max()),
                         ci_low=float(xs[inside].min()), ci_high=float(xs[inside].max()))
        out.append(entry)
    return out
