"""fairmotion's BVH parse time on one take, for comparing library versions.

Run in each virtual environment to compare, alternating:
    python benchmarks/fairmotion_parse.py ../shared/data/bandai-namco-walks/dataset-2_walk_active_001.bvh
Prints the median and range over 7 parses with the numpy and scipy versions of that environment.
"""
import statistics
import sys
import time

import numpy
import scipy
from fairmotion.data import bvh

f = sys.argv[1]
bvh.load(f)
ts = []
for _ in range(7):
    t = time.perf_counter()
    bvh.load(f)
    ts.append((time.perf_counter() - t) * 1e3)
print(f"numpy {numpy.__version__} scipy {scipy.__version__}: fairmotion load median {statistics.median(ts):.1f} ms "
      f"(range {min(ts):.1f}-{max(ts):.1f})")
