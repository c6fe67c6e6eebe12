"""The whole synthesis pipeline: BVH files -> fitted gait space, ours against another version.

Run: python benchmarks/bench_pipeline.py [--rounds 5] [--reference DIR]
  (real takes from ../shared/data; DIR: a checkout of another version of this project, e.g. made
  with `git worktree add ../ref <rev>`, timed the same way).
Each round times, in a fresh Python process so that nothing is cached between rounds: reading the
175 BVH files, fitting the space (retarget, face, gait cycles, registration, PCA, stride fit), and
9 exaggerated walks (m = -4..4). With --reference the two versions alternate round by round. Prints
every round, then the median and range of each step and the ratio of medians.
"""
from __future__ import annotations

import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ROUND = r"""
import json, time, warnings
warnings.simplefilter("ignore")
import numpy as np
from pathlib import Path
from synthesis import GaitSpace, read_bvh
from synthesis.dtw import dtw_path
dtw_path(np.ones((3, 3)), 2)  # the compiled kernel from numba's cache, before timing
files = sorted(Path(%r).glob("*.bvh"))
t0 = time.perf_counter()
motions = [read_bvh(p) for p in files]
t1 = time.perf_counter()
space = GaitSpace().fit(motions)
t2 = time.perf_counter()
walks = [space.exaggerate(motions[0], m) for m in range(-4, 5)]
t3 = time.perf_counter()
print(json.dumps({"read_s": t1 - t0, "fit_s": t2 - t1, "exaggerate_9_s": t3 - t2, "walks": len(space.walks_)}))
"""


def summary(rounds: list[dict], key: str) -> tuple[float, float, float]:
    values = [r[key] for r in rounds]
    return statistics.median(values), min(values), max(values)


def spread(rounds: list[dict], key: str) -> str:
    med, lo, hi = summary(rounds, key)
    return f"{med:.3f} ({lo:.3f}-{hi:.3f})"


def main() -> None:
    from common import REAL_DATA, checkouts, emit, fresh_round, real_files, table
    real_files()
    args, versions = checkouts(__doc__.splitlines()[0], ROOT)
    results = {name: [] for name in versions}
    for k in range(args.rounds):
        for name, checkout in versions.items():
            r = fresh_round(checkout, ROUND % str(REAL_DATA))
            results[name].append(r)
            print(f"round {k + 1} {name:9s}: read {r['read_s']:.2f} s, fit {r['fit_s']:.2f} s, "
                  f"9 walks {1e3 * r['exaggerate_9_s']:.0f} ms ({r['walks']} walks fitted)")
    labels = {"read_s": "read 175 BVH files", "fit_s": "fit", "exaggerate_9_s": "9 exaggerated walks"}
    rows = []
    for key, label in labels.items():
        row = [label] + [spread(results[name], key) for name in versions]
        if args.reference:
            row.append(f"{summary(results['ours'], key)[0] / summary(results['reference'], key)[0]:.2f}")
        rows.append(row)
    header = ["step", "ours s"] + (["reference s", "ratio of medians ours / reference"] if args.reference else [])
    text = (f"`python benchmarks/bench_pipeline.py --rounds {args.rounds}"
            + (" --reference DIR" if args.reference else "") + f"`: {args.rounds} rounds, each in a fresh process"
            + (", the versions alternating" if args.reference else "") + "; median over rounds (range).\n\n"
            + table(header, rows))
    emit("pipeline", text)


if __name__ == "__main__":
    main()
