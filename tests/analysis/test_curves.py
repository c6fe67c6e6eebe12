"""The analysis of uneven levels by each subject's own curve (analysis/curves.py, issue 47): checked
against rules it does not use itself (closed forms, statsmodels, scipy's t test)."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats as sstats
from statsmodels.regression.linear_model import OLS

from analysis import curves
from analysis.inference import design
from analysis.stats import estimate


def _subjects(n, *, centre=1.0, depth=0.05, sd=0.15, trials=60, seed=0, uneven=True):
    """n subjects, RT = 1.5 + depth (m - own centre)^2 + noise, each at levels of their own: uneven,
    each subject's trials crowded around its own lowest point (as the adaptive design does)."""
    rng = np.random.default_rng(seed)
    grid = np.arange(-4.0, 4.01, 0.25)
    rows = []
    for s in range(n):
        own = centre + rng.normal(0.0, 0.5)
        near = grid[np.abs(grid - own) < 2.0]
        m = np.concatenate([np.arange(-4.0, 5.0), rng.choice(near if uneven else grid, trials - 9)])
        rt = 1.5 + depth * (m - own) ** 2 + rng.normal(0.0, sd, len(m))
        rows.append(pd.DataFrame({"subject": f"s{s:02d}", "m": m, "rt": rt, "correct": True, "practice": False}))
    return pd.concat(rows, ignore_index=True)


def test_each_subject_curve_is_its_least_squares_fit_and_one_with_few_levels_is_named():
    trials = _subjects(3)
    few = pd.DataFrame({"subject": "s99", "m": [0.0, 1.0, 2.0, 0.0], "rt": [1.0, 1.1, 1.2, 1.0]})
    fitted = curves.fit_subject_curves(pd.concat([trials, few], ignore_index=True), 4)
    assert fitted.subjects == ["s00", "s01", "s02"]
    assert fitted.dropped[0]["subject"] == "s99" and "3 levels" in fitted.dropped[0]["why"]
    own = trials[trials["subject"] == "s01"]
    ref = OLS(own["rt"].to_numpy(), design(own["m"].to_numpy(), 4)).fit()
    np.testing.assert_allclose(fitted.coef[1], ref.params, atol=1e-10)


def test_one_subject_ses_are_statsmodels_ols_ses():
    own = _subjects(1, seed=3)
    fitted = curves.fit_subject_curves(own, 4)
    ref = OLS(own["rt"].to_numpy(), design(own["m"].to_numpy(), 4)).fit()
    _, se, df = curves.group_coefficients(fitted)
    np.testing.assert_allclose(se, ref.bse, rtol=1e-9)
    assert df == ref.df_resid


def test_hotelling_with_one_coefficient_is_the_one_sample_t_test():
    trials = _subjects(7, seed=5, depth=0.0)
    trials["rt"] += 0.02 * trials["m"] * (trials["subject"].str[-1].astype(int) % 3)
    fitted = curves.fit_subject_curves(trials, 1)
    test = curves.effect_test(fitted, trials)
    t = sstats.ttest_1samp(fitted.coef[:, 1], 0.0)
    assert test["F"] == pytest.approx(t.statistic ** 2, rel=1e-9) and test["p"] == pytest.approx(t.pvalue, rel=1e-9)
    assert (test["df1"], test["df2"]) == (1, 6)


def test_the_group_curve_is_the_mean_of_the_subjects_curves_and_its_set_holds_the_lowest_point():
    trials = _subjects(12, seed=7)
    est = estimate(trials, method="subject curves", n_boot=200)
    fitted = curves.fit_subject_curves(est.correct, 4)
    np.testing.assert_allclose(est.fit.coef, fitted.coef.mean(axis=0), atol=1e-12)
    b = est.bootstrap
    assert est.effect["evidence"] and b["ci_low"] < 1.0 < b["ci_high"] and b["ci_high"] - b["ci_low"] < 3.0
    assert not b["reaches_low"] and not b["reaches_high"]
    assert est.method == "subject curves" and est.dropped_levels == []


def test_level_means_of_uneven_levels_are_pulled_by_who_was_shown_them_and_subject_curves_are_not():
    """Where slow subjects are shown high levels (as an adaptive design would show a subject whose
    lowest point lies high), the grand means mix subjects in; each subject's own curve does not."""
    rng = np.random.default_rng(11)
    rows = []
    for s in range(16):
        slow = s % 2  # the slow half is shown mostly high levels
        m = np.concatenate([np.arange(-4.0, 5.0), rng.choice(np.arange(1.0, 4.01, 0.25) if slow else
                                                             np.arange(-4.0, 0.01, 0.25), 40)])
        rt = 1.2 + 0.8 * slow + 0.04 * (m - 0.0) ** 2 + rng.normal(0.0, 0.05, len(m))
        rows.append(pd.DataFrame({"subject": f"s{s:02d}", "m": m, "rt": rt, "correct": True, "practice": False}))
    trials = pd.concat(rows, ignore_index=True)
    by_curves = estimate(trials, method="subject curves", n_boot=200)
    assert abs(by_curves.fit.best_m) < 0.3
    assert by_curves.bootstrap["ci_low"] < 0.0 < by_curves.bootstrap["ci_high"]
    by_means = estimate(trials, n_boot=200)
    assert by_means.fit.best_m < -1.0  # the high levels' means are the slow subjects'


def test_no_subject_with_enough_levels_says_so():
    few = pd.DataFrame({"subject": "s1", "m": [0.0, 1.0, 2.0, 3.0], "rt": [1.0, 1.1, 1.2, 1.3], "correct": True,
                        "practice": False})
    with pytest.raises(ValueError, match="no subject has correct trials at 6 or more levels"):
        estimate(few, method="subject curves")
    with pytest.raises(ValueError, match="method must be one of"):
        estimate(few, method="curves")
