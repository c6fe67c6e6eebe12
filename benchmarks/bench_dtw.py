"""DTW on a precomputed 300 x 300 cost matrix: this package against dtw-python and tslearn.

Run: python benchmarks/bench_dtw.py   (needs `pip install -e .[bench]`)
dtw-python's symmetricP1 step pattern is the only slope-constrained DTW among the libraries;
tslearn's dtw_path_from_metric(..., metric="precomputed") is unconstrained. The cost matrix is
the Kovar-Gleicher frame distance between two real walks (resampled to 300 frames), so the
paths are those of real registration work.
"""
from __future__ import annotations

import numpy as np

from common import real_files, timed
from synthesis import GaitSpace, read_bvh
from synthesis.dtw import dtw_path
from synthesis.registration import frame_distances

motions = [read_bvh(p) for p in real_files()[:2]]
space = GaitSpace().fit(motions)
walks = [w.cut.sample(np.linspace(0, w.cut.n_frames - 1, n)) for w, n in zip(space.walks_, (300, 300))]
cost = frame_distances(walks[0].positions(), walks[1].positions())
print(f"cost matrix {cost.shape}, Kovar-Gleicher distances of {motions[0].name} and {motions[1].name}")

dtw_path(cost, 2)  # compile (cached on disk after the first run)
t_one = timed(lambda: dtw_path(cost, 1), repeat=50)
t_ours = timed(lambda: dtw_path(cost, 2), repeat=50)
t_free = timed(lambda: dtw_path(cost, None), repeat=50)
# slope limit 1 allows long-run slopes 1/2..2, the range of dtw-python's symmetricP1
print(f"ours, slope limit 1:           {t_one:7.3f} ms")
print(f"ours, slope limit 2 (default): {t_ours:7.3f} ms")
print(f"ours, unconstrained:           {t_free:7.3f} ms")

try:
    from dtw import dtw, symmetricP1
    t_dp = timed(lambda: dtw(cost, step_pattern=symmetricP1), repeat=10)
    print(f"dtw-python symmetricP1:        {t_dp:7.3f} ms   -> ours is {t_dp / t_one:.1f}x faster at limit 1, "
          f"{t_dp / t_ours:.1f}x at limit 2")
except ImportError:
    print("dtw-python not installed")

try:
    from tslearn.metrics import dtw_path_from_metric
    dtw_path_from_metric(cost, metric="precomputed")
    t_ts = timed(lambda: dtw_path_from_metric(cost, metric="precomputed"), repeat=50)
    print(f"tslearn (unconstrained):       {t_ts:7.3f} ms   -> ours (slope 2) {t_ts / t_ours:.2f}x, "
          f"ours unconstrained {t_ts / t_free:.2f}x its speed")
    ts_path = np.array(dtw_path_from_metric(cost, metric="precomputed")[0])
    free, _ = dtw_path(cost, None)
    steps = np.diff(ts_path, axis=0)
    straight = (steps != [1, 1]).any(axis=1)
    longest = max((len(r) for r in "".join("1" if s else "0" for s in straight).split("0")), default=0)
    limited, _ = dtw_path(cost, max(longest, 1))
    print(f"same path as tslearn: unconstrained {np.array_equal(free, ts_path)}; with a slope limit of {longest} "
          f"(not binding on its path) {np.array_equal(limited, ts_path)}")
except ImportError:
    print("tslearn not installed")
