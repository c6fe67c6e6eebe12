"""The answer's behaviour where the truth is known to be no answer or an edge (STATISTICS.md).

    python benchmarks/stat_flat_and_edges.py --stimuli stimulus-sets/paper-demo --protocol protocols/paper.toml

Flat: template-observer studies with m shuffled within each subject (RT does not depend on m): how
often `analyze`'s estimate names a best m (the m-effect test's false positives). Edge: the norm
observer, whose RT falls towards the upper end (lowest near m = 3.3 of the tested -3..4; it never
finds the target at m = -4, which the level rule leaves out): how often a best m is named, how often
its confidence set reaches m = 4 (the report then says the minimum may lie at or beyond it), and how
often it names the wrong end. Every study goes through `analysis.stats.estimate`, as `analyze` does.
Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis.stats import estimate  # noqa: E402
from observers import load_params  # noqa: E402
from simulation.power import _subject_trials  # noqa: E402
from simulation.sessions import Simulator  # noqa: E402
from stimuli import load, load_protocol  # noqa: E402


def study(sim, n, tag, rng, *, shuffle=False):
    trials = pd.concat([_subject_trials(sim, f"{tag}s{k}", rng) for k in range(n)], ignore_index=True)
    if shuffle:
        main = ~trials["practice"]
        for _, idx in trials[main].groupby("subject").groups.items():
            trials.loc[idx, "m"] = rng.permutation(trials.loc[idx, "m"].to_numpy())
    return estimate(trials, rng=rng)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--stimuli", required=True)
    ap.add_argument("--protocol", default="protocols/paper.toml")
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--subjects", default="5,20")
    args = ap.parse_args()
    stim, protocol = load(args.stimuli), load_protocol(args.protocol)
    sims = {"flat": Simulator.create(stim, protocol, load_params(None, "template")),
            "edge": Simulator.create(stim, protocol, load_params(None, "norm"))}
    print("| case | subjects | studies | best m named | set reaches m = 4 | named at the wrong end |")
    print("|---|---|---|---|---|---|")
    for case in ("flat", "edge"):
        for n in (int(v) for v in args.subjects.split(",")):
            named = reach = wrong = 0
            for r in range(args.reps):
                rng = np.random.default_rng([11, n, r, case == "edge"])
                est = study(sims[case], n, f"{case}{n}r{r}", rng, shuffle=case == "flat")
                if est.answer is None:
                    continue
                named += 1
                hi = est.fit.tested_range[1]
                reach += bool(est.bootstrap["reaches_high"]) and hi == 4.0
                wrong += est.fit.best_m <= est.fit.tested_range[0] + 1e-9
            print(f"| {case} | {n} | {args.reps} | {named / args.reps:.3f} | {reach / args.reps:.3f} | "
                  f"{wrong / args.reps:.3f} |", flush=True)


if __name__ == "__main__":
    main()
