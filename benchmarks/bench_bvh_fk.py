"""BVH read + forward kinematics of real takes: this package against fairmotion and bvhio.

Run: python benchmarks/bench_bvh_fk.py   (needs `pip install -e .[bench]`)
Prints the median time per take and the ratio against each library, over the same files.
"""
from __future__ import annotations

import numpy as np

from common import real_files, timed
from synthesis import read_bvh

files = real_files()
# a take near 250 frames (the reference size) and the longest one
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


print(f"{'take':40s} {'frames':>6s} {'ours ms':>8s} {'fairmotion ms':>14s} {'ratio':>6s} {'bvhio ms':>9s} {'ratio':>7s}")
for path in chosen:
    t_ours = timed(lambda: ours(path))
    try:
        t_fm = timed(lambda: fairmotion_fk(path), repeat=10)
    except ImportError:
        t_fm = float("nan")
    try:
        t_bio = timed(lambda: bvhio_fk(path), repeat=3, warmup=1)
    except ImportError:
        t_bio = float("nan")
    print(f"{path.name:40s} {sizes[path]:6d} {t_ours:8.2f} {t_fm:14.2f} {t_fm / t_ours:5.1f}x {t_bio:9.1f} {t_bio / t_ours:6.1f}x")

try:
    from fairmotion.data import bvh as fm_bvh
    path = chosen[0]
    loaded = fm_bvh.load(str(path))
    print(f"fairmotion split on {path.name}: parse {timed(lambda: fm_bvh.load(str(path)), repeat=10):.1f} ms, "
          f"FK {timed(lambda: loaded.to_matrix(local=False), repeat=10):.1f} ms")
except ImportError:
    pass

# agreement: fairmotion adds the OFFSET to position channels (the root-offset bug), so compare
# bone vectors, which do not depend on it
path = chosen[0]
a = ours(path)
try:
    b = fairmotion_fk(path)
    bones_a = a[:, 2:] - a[:, 1:2]
    bones_b = b[:, 2:] - b[:, 1:2]
    print(f"fairmotion: max difference of joint positions relative to the Hips {np.abs(bones_a - bones_b).max():.2e} cm; "
          f"Hips differ by {np.abs(a[:, 1] - b[:, 1]).max():.1f} cm (its OFFSET added to the position channels)")
except ImportError:
    pass
try:
    c = bvhio_fk(path)
    print(f"bvhio: max difference of joint positions {np.abs(a - c).max():.2e} cm")
except ImportError:
    pass
