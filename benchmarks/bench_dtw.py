"""DTW on a precomputed 300 x 300 cost matrix: this package against dtw-python and tslearn.

Run: python benchmarks/bench_dtw.py [--rounds 7]   (reference libraries: pip install dtw-python tslearn)
dtw-python's symmetricP1 step pattern is the only slope-constrained DTW among the libraries;
tslearn's dtw_path_from_metric(..., metric="precomputed") is unconstrained. The cost matrix is
the Kovar-Gleicher frame distance between two real walks (resampled to 300 frames), so the
paths are those of real registration work. All functions alternate call by call in every round.
"""
from __future__ import annotations

import argparse

import numpy as np
from common import alternate, emit, med, real_files, spread, table

from synthesis import GaitSpace, read_bvh
from synthesis.dtw import dtw_path
from synthesis.registration import frame_distances

ap = argparse.ArgumentParser()
ap.add_argument("--rounds", type=int, default=7)
args = ap.parse_args()

motions = [read_bvh(p) for p in real_files()[:2]]
space = GaitSpace().fit(motions)
walks = [w.cut.sample(np.linspace(0, w.cut.n_frames - 1, 300)) for w in space.walks_]
cost = frame_distances(walks[0].positions(), walks[1].positions())
print(f"cost matrix {cost.shape}, Kovar-Gleicher distances of {motions[0].name} and {motions[1].name}")

dtw_path(cost, 2)  # compile (cached on disk after the first run)
fns = {"ours, slope limit 1": lambda: dtw_path(cost, 1),
       "ours, slope limit 2 (default)": lambda: dtw_path(cost, 2),
       "ours, unconstrained": lambda: dtw_path(cost, None)}
missing = []
try:
    from dtw import dtw, symmetricP1
    fns["dtw-python symmetricP1"] = lambda: dtw(cost, step_pattern=symmetricP1)
except ImportError:
    missing.append("dtw-python")
try:
    from tslearn.metrics import dtw_path_from_metric
    fns["tslearn (unconstrained)"] = lambda: dtw_path_from_metric(cost, metric="precomputed")
except ImportError:
    missing.append("tslearn")
times = alternate(fns, rounds=args.rounds, inner=20)
for name, t in times.items():
    print(f"{name:30s} per-round medians (ms): {', '.join(f'{x:.3f}' for x in t)}")

rows = [[name, spread(t)] for name, t in times.items()]
lines = [f"`python benchmarks/bench_dtw.py --rounds {args.rounds}`: {args.rounds} rounds, each the median of 20 calls "
         "per function, the functions taking turns call by call. Time per call in ms, median over rounds (range).", "",
         table(["function", "ms per call"], rows), ""]
ours1, ours2, free = (med(times[k]) for k in ("ours, slope limit 1", "ours, slope limit 2 (default)",
                                              "ours, unconstrained"))
if "dtw-python symmetricP1" in times:
    dp = med(times["dtw-python symmetricP1"])
    lines.append(f"Ratio of medians: dtw-python symmetricP1 / ours = {dp / ours1:.1f}x at slope limit 1 (its range of "
                 f"slopes), {dp / ours2:.1f}x at slope limit 2.")
if "tslearn (unconstrained)" in times:
    ts = med(times["tslearn (unconstrained)"])
    lines.append(f"Ratio of medians: tslearn / ours = {ts / free:.2f}x unconstrained against unconstrained, "
                 f"{ts / ours2:.2f}x against ours at slope limit 2.")
    ts_path = np.array(dtw_path_from_metric(cost, metric="precomputed")[0])
    lines.append(f"Same path as tslearn when unconstrained: {np.array_equal(dtw_path(cost, None)[0], ts_path)}.")
if missing:
    lines.append(f"Not installed, not timed: {', '.join(missing)}.")
emit("dtw", "\n".join(lines))
