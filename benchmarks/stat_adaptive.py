"""Does the adaptive design pay? (issue 47, STATISTICS.md)

    python benchmarks/stat_adaptive.py [--subjects 500] [--jobs -1]

A generator of its own, unlike the model observers and unlike the chooser's model: each simulated
participant's ln RT is a curve in m (no quartic) plus their own intercept, noise sd and, in two
scenarios, outliers or a practice drift; the noise of trial k is the same in every arm (common random
numbers), so every arm meets the same participants. Scenarios:

- inside: a skewed valley, depth ((m - m0) / 4)^2 above its lowest point and twice that below it,
  m0 ~ N(0.8, 0.8) kept within -3..3, depth 0.15-0.45 ln units;
- flat: no effect of m;
- edge: fastest at m = 4, ln RT falling 0.1-0.3 over the range;
- V-shaped: depth |m - m0| / 4 (no quartic, a kink at the lowest point);
- outliers: inside, with 3 % of trials 5-20 times as slow;
- practice: inside, with every RT 25 % faster by the end (ln RT - 0.3 (1 - e^(-k/40))).

Arms: the paper's nine levels x 16 in a random order; the 33 levels 0.25 apart, shown alike; the
adaptive design as shipped (experiment/adaptive.py's defaults); the adaptive design without its
safeguards (no burn-in, no fixed share, the best candidate always, no limit on runs); and
Kiefer-Wolfowitz stochastic approximation (pairs of trials at m -+ c_t, c_t = 1.5 t^(-1/6), a step
of 2/t, on the 0.25 grid). Every arm's lowest point and 95 % interval come from one estimator, the
chooser's own posterior (the quartic in ln RT with its practice term) fitted to the trials it ran, so
the designs are compared, not the estimators. The truth is the true curve's argmin on [-4, 4].

Printed (Markdown): per scenario and arm, the interval's median width at 144 trials; the trials
from which a participant's interval stays as narrow as the paper design's at 144 (checked every 36
trials; median and 90th percentile over participants; 288+ where it is not by 288); coverage of the
true lowest point at 144 with Clopper-Pearson 95 % limits; the median error of the posterior
median; how often the interval lies inside (-4, 4), calling a lowest point inside (for the flat and
edge truths a false call).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats as sstats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.jobs import map_jobs  # noqa: E402
from experiment.adaptive import AdaptiveSettings, choose, draw, posterior, trial_state, uniforms  # noqa: E402

PAPER = [float(m) for m in range(-4, 5)]
FINE = [-4.0 + 0.25 * i for i in range(33)]
CHECKS = (36, 72, 108, 144, 180, 216, 252, 288)
MOST = CHECKS[-1]
SCENARIOS = ("inside", "flat", "edge", "V-shaped", "outliers", "practice")
ARMS = ("paper 9 x 16", "fine, even", "adaptive", "adaptive, no safeguards", "Kiefer-Wolfowitz")
GRID = np.linspace(-4.0, 4.0, 8001)


@dataclass(frozen=True)
class Participant:
    scenario: str
    base: float
    sd: float
    m0: float
    depth: float
    noise: np.ndarray  # (MOST,) standard normal per trial
    slow: np.ndarray  # (MOST,) 1, or the factor of an outlier
    seed: int

    def curve(self, m):
        m = np.asarray(m, dtype=float)
        if self.scenario == "flat":
            return np.zeros_like(m)
        if self.scenario == "edge":
            return -self.depth * (m + 4.0) / 8.0
        if self.scenario == "V-shaped":
            return self.depth * np.abs(m - self.m0) / 4.0
        d = (m - self.m0) / 4.0  # the skewed valley: twice as steep below its lowest point
        return self.depth * np.where(d < 0, 2.0 * d * d, d * d)

    def rt(self, m: float, k: int) -> float:
        drift = -0.3 * (1.0 - math.exp(-k / 40.0)) if self.scenario == "practice" else 0.0
        return math.exp(self.base + float(self.curve(m)) + drift + self.sd * self.noise[k]) * self.slow[k]

    @property
    def truth(self) -> float | None:
        """The true curve's lowest point on [-4, 4] (None where it is flat)."""
        return None if self.scenario == "flat" else float(GRID[np.argmin(self.curve(GRID))])


def participant(scenario: str, rng: np.random.Generator) -> Participant:
    slow = np.where(rng.random(MOST) < 0.03, rng.uniform(5.0, 20.0, MOST), 1.0) if scenario == "outliers" else \
        np.ones(MOST)
    return Participant(scenario, float(rng.normal(math.log(1.6), 0.2)), float(rng.uniform(0.25, 0.4)),
                       float(np.clip(rng.normal(0.8, 0.8), -3.0, 3.0)),
                       float(rng.uniform(0.1, 0.3) if scenario == "edge" else rng.uniform(0.15, 0.45)),
                       rng.standard_normal(MOST), slow, int(rng.integers(2 ** 32)))


def interval(history: list, seed: int, draws: int = 512) -> tuple[float, float, float]:
    """(posterior median, 2.5 %, 97.5 %) of the lowest point (m) from the chooser's posterior."""
    d = draw(posterior(history), uniforms(trial_state(seed, 10_000), 8 * draws))
    low = np.sort(4.0 * d.lowest)
    return float(np.median(low)), float(low[int(0.025 * draws)]), float(low[math.ceil(0.975 * draws) - 1])


def run_arm(arm: str, p: Participant, *, trials: int = MOST) -> list[tuple]:
    """The arm's first `trials` trials on participant p: (m, rt)."""
    rng = np.random.default_rng(p.seed)
    history: list[tuple[float, float]] = []
    if arm in ("paper 9 x 16", "fine, even"):
        levels = PAPER if arm.startswith("paper") else FINE
        order = np.concatenate([rng.permutation(levels) for _ in range(trials // len(levels) + 1)])
        return [(float(m), p.rt(float(m), k)) for k, m in enumerate(order[:trials])]
    if arm.startswith("adaptive"):
        s = AdaptiveSettings() if arm == "adaptive" else replace(AdaptiveSettings(), burn_in=0, fixed_share=0.0,
                                                                 pick_among=1, max_run=50)
        for k in range(trials):
            m = choose(history, p.seed, s).m
            history.append((m, p.rt(m, k)))
        return history
    m_t = 0.0  # Kiefer-Wolfowitz, on the grid of the stimuli
    for t in range(1, trials // 2 + 1):
        c = 1.5 * t ** (-1 / 6)
        lo, hi = (float(np.clip(round((m_t + s * c) * 4) / 4, -4, 4)) for s in (-1, 1))
        y_lo, y_hi = math.log(p.rt(lo, len(history))), math.log(p.rt(hi, len(history) + 1))
        history += [(lo, math.exp(y_lo)), (hi, math.exp(y_hi))]
        m_t = float(np.clip(m_t - (2.0 / t) * (y_hi - y_lo) / max(hi - lo, 0.25), -4, 4))
    return history


def one(item: tuple[str, int]) -> dict:
    scenario, seed = item
    p = participant(scenario, np.random.default_rng([SCENARIOS.index(scenario), seed]))
    out = {"truth": p.truth}
    for arm in ARMS:
        history = run_arm(arm, p)
        out[arm] = {n: interval(history[:n], p.seed) for n in CHECKS}
    return out


def table(results: dict[str, list[dict]]) -> str:
    lines = ["| scenario | arm | width at 144 (median) | trials to the paper's width: median, 90th pct | "
             "coverage at 144 (95 % CP) | median error | called inside |", "|---|---|---|---|---|---|---|"]
    for scenario, rows in results.items():
        paper_w = np.array([r["paper 9 x 16"][144][2] - r["paper 9 x 16"][144][1] for r in rows])
        for arm in ARMS:
            w = np.array([[r[arm][n][2] - r[arm][n][1] for n in CHECKS] for r in rows])
            # from which check on the interval stays as narrow (one whose draws all sit at an edge is narrow early)
            reach = np.array([next((n for i, n in enumerate(CHECKS) if (wr[i:] <= pw + 1e-12).all()), MOST + 1)
                              for wr, pw in zip(w, paper_w)])
            at = [r[arm][144] for r in rows]
            inside = np.mean([lo > -4 + 1e-9 and hi < 4 - 1e-9 for _, lo, hi in at])
            cells = [scenario, arm, f"{np.median(w[:, CHECKS.index(144)]):.2f}",
                     f"{_n(np.median(reach))}, {_n(np.percentile(reach, 90))}"]
            if rows[0]["truth"] is None:
                cells += ["(no lowest point)", "", f"{100 * inside:.1f} %"]
            else:
                hit = sum(lo <= r["truth"] <= hi for r, (_, lo, hi) in zip(rows, at))
                lo_cp, hi_cp = _clopper_pearson(hit, len(rows))
                err = np.median([med - r["truth"] for r, (med, _, _) in zip(rows, at)])
                cells += [f"{100 * hit / len(rows):.1f} % ({100 * lo_cp:.1f}-{100 * hi_cp:.1f})", f"{err:+.2f}",
                          f"{100 * inside:.1f} %"]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _n(x: float) -> str:
    return f"{MOST}+" if x > MOST else f"{x:.0f}"


def _clopper_pearson(k: int, n: int) -> tuple[float, float]:
    lo = 0.0 if k == 0 else sstats.beta.ppf(0.025, k, n - k + 1)
    hi = 1.0 if k == n else sstats.beta.ppf(0.975, k + 1, n - k)
    return float(lo), float(hi)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=500, help="simulated participants per scenario")
    ap.add_argument("--jobs", type=int, default=-1)
    args = ap.parse_args()
    results = {}
    for scenario in SCENARIOS:
        results[scenario] = map_jobs(one, [(scenario, i) for i in range(args.subjects)], n_jobs=args.jobs)
        print(f"{scenario}: done", file=sys.stderr, flush=True)
    print(f"`python benchmarks/stat_adaptive.py --subjects {args.subjects}`: {args.subjects} simulated participants "
          "per scenario, the same ones in every arm.\n")
    print(table(results))


if __name__ == "__main__":
    main()
