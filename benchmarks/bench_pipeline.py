"""The whole synthesis pipeline: BVH files -> fitted gait space.

Run: python benchmarks/bench_pipeline.py   (real takes from ../shared/data, and the demo population)
Prints wall times for reading, fitting (retarget, in place, gait cycles, registration, PCA, stride
fit) and one exaggerated walk per level.
"""
from __future__ import annotations

import time

import numpy as np

from common import real_files
from synthesis import GaitSpace, demo_walkers, read_bvh
from synthesis.dtw import dtw_path

dtw_path(np.ones((3, 3)), 2)  # load the compiled kernel from numba's cache before timing

t0 = time.perf_counter()
motions = [read_bvh(p) for p in real_files()]
t1 = time.perf_counter()
space = GaitSpace().fit(motions)
t2 = time.perf_counter()
walks = [space.exaggerate(motions[0], m) for m in range(-4, 5)]
t3 = time.perf_counter()
print(f"real takes: {len(motions)} files, read {t1 - t0:.2f} s, fit {t2 - t1:.2f} s, "
      f"total {t2 - t0:.2f} s; 9 exaggerated walks {1e3 * (t3 - t2):.0f} ms")
print(f"  reference {space.names_[space.reference_]}, {len(space.components_)} components, "
      f"PC1-3 {np.round(100 * space.explained_variance_ratio_[:3], 1).tolist()} %, "
      f"stride fit T = {space.stride_fit_.slope:.5f} l + {space.stride_fit_.intercept:.3f} s (r2 {space.stride_fit_.r2:.3f})")

t0 = time.perf_counter()
demo = demo_walkers()
t1 = time.perf_counter()
dspace = GaitSpace().fit(demo)
t2 = time.perf_counter()
print(f"demo population: {len(demo)} walkers generated in {t1 - t0:.2f} s, fit {t2 - t1:.2f} s")
