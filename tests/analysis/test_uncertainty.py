"""An answer that says how sure it is (issue 20): the m effect first, a confidence set that covers,
levels weighed by what they hold, edges said. Simulated studies with a known truth, at a size CI can
afford; the full tables (200 studies per row) are in STATISTICS.md with the commands."""
import numpy as np
import pandas as pd
import pytest

from analysis import analyze
from analysis.inference import rm_anova
from analysis.stats import estimate
from observers import load_params
from simulation.power import _subject_trials, truth
from simulation.sessions import Simulator

from .sessions import LEVELS, M0, curve, write_session


@pytest.fixture(scope="module")
def protocol(demo_protocol):
    """The demo protocol with four repetitions: 12 trials per level per subject."""
    return demo_protocol.model_copy(update={"design": demo_protocol.design.model_copy(update={"repetitions": 4})})


def _sim(demo_set, protocol, observer):
    return Simulator.create(demo_set, protocol, load_params(None, observer))


def _study(sim, n, tag, rng):
    return pd.concat([_subject_trials(sim, f"{tag}s{k}", rng) for k in range(n)], ignore_index=True)


def test_the_repeated_measures_anova_is_the_textbook_one():
    rng = np.random.default_rng(0)
    subjects, levels = 8, 5
    y = rng.normal(0, 1, (subjects, levels)) + rng.normal(0, 2, (subjects, 1)) + np.linspace(0, 1, levels)
    cells = pd.DataFrame(y, columns=np.arange(levels, dtype=float))
    from statsmodels.stats.anova import AnovaRM
    long = cells.reset_index().melt(id_vars="index", var_name="m", value_name="rt").rename(columns={"index": "subject"})
    ref = AnovaRM(long, "rt", "subject", within=["m"]).fit().anova_table
    got = rm_anova(cells)
    assert got["F"] == pytest.approx(float(ref["F Value"].iloc[0]), rel=1e-9)
    assert (got["df1"], got["df2"]) == (ref["Num DF"].iloc[0], ref["Den DF"].iloc[0])
    assert 1 / (levels - 1) <= got["epsilon"] <= 1 and got["p"] >= float(ref["Pr > F"].iloc[0]) - 1e-12


def test_a_flat_curve_gets_no_best_m(demo_set, protocol):
    """m shuffled within each subject: RT does not depend on m, so a best m is named in about 5 % of
    studies (the test's false positives), not in most of them."""
    sim = _sim(demo_set, protocol, "template")
    named = 0
    for r in range(40):
        rng = np.random.default_rng(500 + r)
        trials = _study(sim, 5, f"flat{r}", rng)
        main = ~trials["practice"]
        for _, idx in trials[main].groupby("subject").groups.items():
            trials.loc[idx, "m"] = rng.permutation(trials.loc[idx, "m"].to_numpy())
        est = estimate(trials, n_boot=1000, rng=rng)
        named += est.answer is not None
    print(f"flat curves: a best m named in {named} of 40 studies of 5 subjects")
    assert named <= 5


@pytest.mark.parametrize("observer,n", [("template", 5), ("norm", 10)])
def test_the_confidence_set_covers_the_truth(demo_set, protocol, observer, n):
    sim = _sim(demo_set, protocol, observer)
    target = truth(sim, 300, seed=1)
    covered, widths = 0, []
    for r in range(40):
        rng = np.random.default_rng(900 + r)
        b = estimate(_study(sim, n, f"cov{r}", rng), n_boot=2000, rng=rng).bootstrap
        covered += b["ci_low"] <= target <= b["ci_high"]
        widths.append(b["ci_high"] - b["ci_low"])
    print(f"{observer}, {n} subjects: truth m = {target:.2f}, covered in {covered} of 40 (median width "
          f"{np.median(widths):.2f})")
    assert covered >= 34  # 85 %: 95 % less two and a half binomial SEs of 40 studies


def _trials(rt_of_m, subjects: int, rng, per_level: int = 6, noise: float = 0.08) -> pd.DataFrame:
    rows = [{"subject": f"{s:02d}", "m": m, "rt": rt_of_m(m) + shift + rng.normal(0, noise), "correct": True,
             "practice": False}
            for s, shift in zip(range(subjects), rng.normal(0, 0.1, subjects)) for m in LEVELS
            for _ in range(per_level)]
    return pd.DataFrame(rows)


def test_an_edge_is_said_and_a_starved_level_left_out(demo_set, protocol, tmp_path):
    """RT falling all the way to m = 4 (lowest beyond it, at 6): the set reaches the end and the
    minimum may lie at or beyond it. A level where two lucky trials of one subject are the only
    correct ones is left out with its reason, and the tested range says so."""
    rng = np.random.default_rng(3)
    est = estimate(_trials(lambda m: 1.2 + 0.01 * (m - 6.0) ** 2, 10, rng), n_boot=2000, rng=rng)
    assert est.answer is not None and est.bootstrap["reaches_high"] and not est.bootstrap["reaches_low"]
    starved = _trials(curve, 10, rng)
    hard = starved["m"] == -4.0
    starved.loc[hard, "correct"] = False
    starved.loc[starved.index[hard][:2], "correct"] = True  # two lucky trials of one subject
    est = estimate(starved, n_boot=500, rng=rng)
    assert [d["m"] for d in est.dropped_levels] == [-4.0]
    why = est.dropped_levels[0]["why"]
    assert "2 correct trials" in why and "from 1 of 10 subjects" in why
    assert est.fit.tested_range == (-3.0, 4.0)


def test_the_report_gives_what_a_reviewer_asks_for(tmp_path):
    rng = np.random.default_rng(4)
    for s in range(6):
        write_session(tmp_path, f"{s + 1:02d}", [[curve(m) + rng.normal(0, 0.05) + 0.05 * s] * 3 for m in LEVELS])
    r = analyze(tmp_path, n_boot=2000).as_dict()
    a, b = r["answer"], r["bootstrap"]
    assert r["effect"]["evidence"] and r["effect"]["p"] < 0.05 and a["best_m"] == r["quartic"]["best_m"]
    assert a["ci_low"] <= M0 <= a["ci_high"] and a["paper_in_set"] is True
    assert b["delta_vs_0"]["ci_low"] <= b["delta_vs_0"]["rt_s"] <= b["delta_vs_0"]["ci_high"] <= 0
    assert b["delta_vs_paper"]["rt_s"] <= 0
    assert len(r["per_subject"]) == 6 and all(s["best_m"] is not None for s in r["per_subject"])
    assert {c["degree"] for c in r["model_comparison"]} == {2, 3, 4} and all(np.isfinite(c["loo_rmse_s"])
                                                                            for c in r["model_comparison"])
    md = (tmp_path / "report.md")
    from analysis.report import markdown
    from analysis.study import analyze as study
    text = markdown(study(tmp_path, n_boot=2000))
    assert "RT depends on m (repeated-measures ANOVA" in text and "RT at the best m minus RT at m = 0" in text
    assert "Each subject's own 4-degree curve" in text and "lies inside it" in text
    assert not md.exists()
