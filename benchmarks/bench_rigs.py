"""Every rig in one rotation space, and sides told right (issue 28): shared takes rewritten onto
other rigs (other joint names and joint frames, no toes or neck, no names at all), pooled with the
shared sample and in a sample of their own rig; and the real takes mapped with their names taken out.

    python benchmarks/bench_rigs.py [--checkout DIR]

--checkout runs another checkout's synthesis package (main before a change) on the same rewrites.
Prints, per rig: how far apart the take exaggerated at m = 0 pooled and alone is (joint rotations,
degrees, median / 95th percentile / largest, and points, cm, largest, at 61 equal phases of its two
cycles), and the least knee and elbow flexion (degrees, negative: bent the wrong way) over
m = 0..4, pooled and alone; then how many of the real takes with their joint names taken out are
mapped onto the same joints as their names give.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkout", type=Path, help="the synthesis package of this checkout instead")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from tests.synthesis.test_figure import (
        MIXAMO,
        MOTIONBUILDER,
        MOTIVE,
        UNREAL,
        XSENS,
        least_flexion,
        nameless,
        no_neck,
        no_toes,
        renamed,
        reoriented,
    )
    if args.checkout:
        for name in [m for m in sys.modules if m == "synthesis" or m.startswith("synthesis.")]:
            del sys.modules[name]
        sys.path.insert(0, str(args.checkout.resolve()))
    from scipy.spatial.transform import Rotation

    import synthesis
    from synthesis import GaitSpace, Motion, Pose, read_bvh
    from synthesis.figure import to_figure
    print(f"synthesis from {Path(synthesis.__file__).parent.parent}")
    warnings.simplefilter("ignore")
    data = ROOT.parent / "shared" / "data"
    files = sorted((data / "bandai-namco-walks").glob("*.bvh"))
    if not files:
        sys.exit(f"real data not found at {data}")
    takes = [read_bvh(f) for f in files]
    rigs = {
        "Mixamo names, other joint frames": lambda m: renamed(reoriented(m, seed=11), MIXAMO),
        "MotionBuilder names, other joint frames": lambda m: renamed(reoriented(m, seed=12), MOTIONBUILDER),
        "Motive names, other joint frames": lambda m: renamed(reoriented(m, seed=13), MOTIVE),
        "Unreal names, other joint frames": lambda m: renamed(reoriented(m, seed=14), UNREAL),
        "Xsens names, other joint frames": lambda m: renamed(reoriented(m, seed=15), XSENS),
        "no names, no toes, no neck, other joint frames": lambda m: nameless(no_neck(no_toes(reoriented(m, seed=16)))),
    }
    print("| rig | m = 0 pooled vs alone: joint rotation deg, median / p95 / max | point cm, max | "
          "knee min deg, pooled / alone | elbow min deg, pooled / alone |")
    print("|---|---|---|---|---|")
    for rig, make in rigs.items():
        lab = [make(m) for m in takes[1::35]]
        others = [m for i, m in enumerate(takes) if i % 35 != 1][::4]
        try:
            spaces = {"pooled": GaitSpace().fit(others + lab), "alone": GaitSpace().fit(lab)}
        except Exception as err:  # the reference may refuse a rig: say so, go on
            print(f"| {rig} | refused: {str(err)[:120]} | | | |")
            continue
        rot, pts = [], 0.0
        least = {(k, w): np.inf for k in spaces for w in ("knee", "elbow")}
        for take in lab:
            # the two spaces' reference timelines differ: compare at the same phases of the two cycles
            at0 = {}
            for k, s in spaces.items():
                pose = Pose.from_motion(s.exaggerate(take, 0.0))
                pose = pose.sample(np.linspace(0, pose.n_frames - 1, 61))
                at0[k] = pose.rotations, pose.positions()
            a, b = (Rotation.from_quat(at0[k][0].reshape(-1, 4)) for k in ("pooled", "alone"))
            rot.append(np.degrees((a.inv() * b).magnitude()))
            pts = max(pts, float(np.linalg.norm(at0["pooled"][1] - at0["alone"][1], axis=-1).max()))
            for k, s in spaces.items():
                for m in (0.0, 1.0, 2.0, 3.0, 4.0):
                    knee, elbow = least_flexion(s.exaggerate(take, m).positions())
                    least[k, "knee"], least[k, "elbow"] = min(least[k, "knee"], knee), min(least[k, "elbow"], elbow)
        rot = np.concatenate(rot)
        print(f"| {rig} | {np.median(rot):.3f} / {np.percentile(rot, 95):.3f} / {rot.max():.3f} | {pts:.3f} | "
              f"{least['pooled', 'knee']:.1f} / {least['alone', 'knee']:.1f} | "
              f"{least['pooled', 'elbow']:.1f} / {least['alone', 'elbow']:.1f} |")
    real = files + sorted(ROOT.parent.glob("shared/data/cmu-walks/*.bvh"))
    same = refused = 0
    for f in real:
        m = read_bvh(f)
        names = {n: f"bone{i}" for i, n in enumerate(m.skeleton.names)}
        bare = Motion(m.skeleton.replace(names=tuple(names[n] for n in m.skeleton.names)), m.channels, m.fps, m.name)
        try:
            _, named = to_figure(Pose.from_motion(m))
            _, found = to_figure(Pose.from_motion(bare))
        except Exception:
            refused += 1
            continue
        same += all((j and names[j]) == found.joints[r] for r, j in named.joints.items())
    print(f"real takes with their names taken out (175 shared, {len(real) - len(files)} CMU): {same} of {len(real)} "
          f"mapped onto the joints their names give, {refused} refused")


if __name__ == "__main__":
    main()
