"""Does the answer hold on data the project did not make? (issue 27, STATISTICS.md)

    python benchmarks/stat_coverage.py [--studies 200] [--subjects 5,10,20,40] [--boot 1000]

A generator of its own, unlike the model observers: for each subject and trial an ex-Gaussian RT
(a normal part and an exponential tail) around a curve that is no quartic, each subject with its
own intercept, its own depth and its own lowest point; wrong first clicks more likely far from the
lowest point (those trials are no correct RTs, as in a study); 2 % outliers of 15-60 s and a
timeout at 20 s; the paper protocol's nine levels, 16 trials per level and subject. Four curve
shapes, each with its population's lowest point near m = 0.8:

- asymmetric: steep below the minimum, shallow above (a skewed valley);
- flat-bottomed: nearly flat between m = -0.5 and 2, rising outside;
- steep at one end: a gentle slope down to the minimum, a wall above m = 3;
- flat: no effect of m at all (for the false positives and the differences printed without one).

The truth, as the report defines it: the lowest point on the tested range of the weighted
least-squares quartic through the true level means (weights: the expected correct trials per
level). Every study goes through `analysis.stats.estimate`, as `analyze` does; printed: per shape
and number of subjects, how often an m effect is found, how often the confidence set covers the
truth (with a 95 % binomial interval), its median width, how often the difference at the best m
against m = 0 excludes 0 on flat data (it is printed only with an effect), and how often that
difference's limits cover the true difference where there is an effect.
"""
from __future__ import annotations

import argparse
import sys
import zlib
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sstats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis.inference import design, weighted_coefficients  # noqa: E402
from analysis.stats import estimate  # noqa: E402

LEVELS = np.arange(-4.0, 5.0)
PER_LEVEL = 16
CENTRE = 0.8


def shape(kind: str, m: np.ndarray, centre: float) -> np.ndarray:
    """Seconds above the lowest RT at levels m for a subject whose own lowest point is `centre`."""
    d = np.asarray(m, dtype=float) - centre
    if kind == "asymmetric":
        return np.where(d < 0, 0.06 * d ** 2, 0.012 * d ** 2)
    if kind == "flat-bottomed":
        return 0.03 * np.maximum(np.abs(d - 0.45) - 1.25, 0.0) ** 2
    if kind == "steep-end":
        return 0.004 * d ** 2 + 0.25 * np.maximum(d + centre - 3.0, 0.0) ** 2
    if kind == "flat":
        return np.zeros_like(d)
    raise ValueError(kind)


def p_correct(excess: np.ndarray) -> np.ndarray:
    """A first click on the target: less likely the further the level is from the lowest point."""
    return np.clip(0.92 - 0.9 * excess, 0.45, 0.92)


def subject_trials(kind: str, subject: str, rng) -> list[dict]:
    base = rng.normal(1.6, 0.25)
    depth = np.exp(rng.normal(0.0, 0.3))
    own = CENTRE + (rng.normal(0.0, 1.0) if kind != "flat" else 0.0)
    rows = []
    for m in LEVELS:
        excess = depth * float(shape(kind, np.array([m]), own)[0])
        for _ in range(PER_LEVEL):
            rt = base + excess + rng.normal(0.0, 0.18) + rng.exponential(0.35)
            if rng.random() < 0.02:
                rt = rng.uniform(15.0, 60.0)
            correct = rng.random() < p_correct(excess)
            timed_out = rt > 20.0
            rows.append({"subject": subject, "m": float(m), "rt": None if timed_out else rt,
                         "correct": bool(correct) and not timed_out, "practice": False})
    return rows


def truth(kind: str, rng, subjects: int = 4000) -> tuple[float, float]:
    """The lowest point of the weighted quartic through the true level means on [-4, 4], and its
    height against m = 0 (s): from a large population of the generator's subjects (without
    outliers, which cleaning removes)."""
    means, weights = np.zeros(len(LEVELS)), np.zeros(len(LEVELS))
    for _ in range(subjects):
        base, depth = rng.normal(1.6, 0.25), np.exp(rng.normal(0.0, 0.3))
        own = CENTRE + (rng.normal(0.0, 1.0) if kind != "flat" else 0.0)
        excess = depth * shape(kind, LEVELS, own)
        means += base + excess + 0.35
        weights += p_correct(excess)
    means /= subjects
    xs = np.linspace(-4.0, 4.0, 8001)
    coef = weighted_coefficients(means[None], weights[None], LEVELS, 4)[0]
    curve = design(xs, 4) @ coef
    k = int(np.argmin(curve))
    return float(xs[k]), float(curve[k] - curve[np.argmin(np.abs(xs))])


def binomial(k: int, n: int) -> str:
    lo, hi = sstats.beta.ppf([0.025, 0.975], [k, k + 1], [n - k + 1, n - k])
    return f"{100 * k / n:.1f} % ({100 * np.nan_to_num(lo):.1f}-{100 * np.nan_to_num(hi, nan=1.0):.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--studies", type=int, default=200)
    ap.add_argument("--subjects", default="5,10,20,40")
    ap.add_argument("--shapes", default="asymmetric,flat-bottomed,steep-end,flat")
    ap.add_argument("--boot", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print("| curve | subjects | studies | m effect found | set covers the truth | median set width | "
          "difference vs m = 0 excludes 0 (flat) / covers the truth (effect) |")
    print("|---|---|---|---|---|---|---|")
    for kind in args.shapes.split(","):
        true_m, true_delta = truth(kind, np.random.default_rng(args.seed + 99))
        for n in (int(x) for x in args.subjects.split(",")):
            found = covered = tested = delta_hit = delta_n = 0
            widths = []
            for r in range(args.studies):
                rng = np.random.default_rng([args.seed, n, r,
                                             zlib.crc32(kind.encode())])  # str hash() differs per process
                trials = pd.DataFrame([t for s in range(n) for t in subject_trials(kind, f"s{s}", rng)])
                est = estimate(trials, n_boot=args.boot, rng=rng)
                b = est.bootstrap
                if b is None:
                    continue
                tested += 1
                found += bool(est.effect.get("evidence"))
                covered += b["ci_low"] <= true_m <= b["ci_high"]
                widths.append(b["ci_high"] - b["ci_low"])
                d = b["delta_vs_0"]
                if kind == "flat":  # the difference the report would print if it printed it without an effect
                    delta_n += 1
                    delta_hit += not (d["ci_low"] <= 0.0 <= d["ci_high"])
                elif est.effect.get("evidence"):
                    delta_n += 1
                    delta_hit += d["ci_low"] <= true_delta <= d["ci_high"]
            print(f"| {kind} (truth m = {true_m:.3f}) | {n} | {tested} | {100 * found / max(tested, 1):.1f} % | "
                  f"{binomial(covered, tested) if kind != 'flat' else 'no truth'} | {np.median(widths):.2f} | "
                  f"{binomial(delta_hit, delta_n) if delta_n else 'n/a'} |", flush=True)


if __name__ == "__main__":
    main()
