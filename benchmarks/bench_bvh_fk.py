"""BVH read + forward kinematics of real takes: this package against fairmotion and bvhio.

Run: python benchmarks/bench_bvh_fk.py [--rounds 5]
Reference libraries: `pip install bvhio`; fairmotion 0.0.4 pins torch==1.4.0, for which no wheel
exists on Python 3.11 or later, so it can only be installed without its dependencies
(`pip install --no-deps fairmotion`); its BVH reader and FK use only numpy and scipy, which are
here, so the figure is its reader's as its users run it, on this interpreter.
The three readers alternate call by call in every round; per take the median over rounds (range).
"""
from __future__ import annotations

import argparse

import numpy as np
from common import alternate, emit, med, real_files, spread, table

from synthesis import read_bvh

ap = argparse.ArgumentParser()
ap.add_argument("--rounds", type=int, default=5)
args = ap.parse_args()

files = real_files()
# a take near 250 frames and the longest one
sizes = {p: read_bvh(p).n_frames for p in files}
chosen = [min(files, key=lambda p: abs(sizes[p] - 250)), max(files, key=sizes.get)]


def ours(path):
    return read_bvh(path).positions()


def fairmotion_fk(path):
    from fairmotion.data import bvh
    return bvh.load(str(path)).to_matrix(local=False)[..., :3, 3]


def bvhio_fk(path):
    import bvhio
    root = bvhio.readAsHierarchy(str(path))
    joints = root.layout()
    frames = len(root.Keyframes)
    out = np.empty((frames, len(joints), 3))
    for f in range(frames):
        root.loadPose(f, recursive=True)
        for j, (joint, _, _) in enumerate(joints):
            out[f, j] = tuple(joint.PositionWorld)
    return out


available = {"ours": ours}
missing = []
for name, fn, module in (("fairmotion 0.0.4", fairmotion_fk, "fairmotion"), ("bvhio", bvhio_fk, "bvhio")):
    try:
        __import__(module)
        available[name] = fn
    except ImportError:
        missing.append(module)

rows = []
for path in chosen:
    times = alternate({k: (lambda f=f: f(path)) for k, f in available.items()}, rounds=args.rounds, inner=3, warmup=1)
    row = [path.name, sizes[path], spread(times["ours"], 2)]
    for name in available:
        if name != "ours":
            row += [spread(times[name], 1), f"{med(times[name]) / med(times['ours']):.0f}x"]
    rows.append(row)
    print(path.name, {k: [round(x, 2) for x in v] for k, v in times.items()})
header = ["take", "frames", "ours ms"]
for name in available:
    if name != "ours":
        header += [f"{name} ms", "ratio of medians"]
lines = [f"`python benchmarks/bench_bvh_fk.py --rounds {args.rounds}`: read a real take and compute every joint's "
         f"global position; {args.rounds} rounds, each the median of 3 calls per reader, the readers taking turns. "
         "ms per take, median over rounds (range).", "", table(header, rows), ""]

path = chosen[0]
a = ours(path)
if "fairmotion 0.0.4" in available:
    from fairmotion.data import bvh as fm_bvh
    loaded = fm_bvh.load(str(path))
    split = alternate({"parse": lambda: fm_bvh.load(str(path)), "fk": lambda: loaded.to_matrix(local=False)},
                      rounds=args.rounds, inner=3, warmup=1)
    b = fairmotion_fk(path)
    lines.append(f"fairmotion on {path.name}: parse {spread(split['parse'], 1)} ms, FK {spread(split['fk'], 1)} ms. "
                 "Its parser builds a 4x4 transform in Python for every channel of every joint in every frame "
                 f"({sizes[path]} frames x 22 joints x 6 channels here), so its time grows with frames x channels. "
                 "Its positions are wrong on these files: it adds each joint's OFFSET to the joint's position "
                 "channels, and every joint here has them, so relative to the Hips its joints lie up to "
                 f"{np.abs((a[:, 2:] - a[:, 1:2]) - (b[:, 2:] - b[:, 1:2])).max():.0f} cm from ours and the Hips "
                 f"{np.abs(a[:, 1] - b[:, 1]).max():.0f} cm away.")
if "bvhio" in available:
    lines.append(f"bvhio: joint positions agree with ours within {np.abs(a - bvhio_fk(path)).max():.1e} cm.")
if missing:
    lines.append(f"Not installed, not timed: {', '.join(missing)}.")
emit("bvh_fk", "\n".join(lines))
