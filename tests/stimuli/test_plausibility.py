"""The plausibility judge (stimuli/plausibility.py) on the built-in walkers' recorded clips: leave one
walker out, what a recorded walker gets; a stimulus with a pose nobody takes is far from all of them."""
import numpy as np

from stimuli.plausibility import Plausibility, features


def _clips(demo_set):
    return {w: demo_set.positions(w, None).astype(float) for w in demo_set.walkers}


def test_leave_one_walker_out_and_a_pose_nobody_takes(demo_set):
    clips = _clips(demo_set)
    root, rate = demo_set.manifest["skeleton"]["root"], demo_set.display_rate
    judge = Plausibility.fit(clips, root, rate)
    names = list(clips)
    first = clips[names[0]]
    # a recorded walker against the others is what the leave-one-out distribution holds for it
    own = judge.distances(first, root, rate, names[0])
    assert np.allclose(own, judge.lowo_[judge.owner_ == 0], atol=1e-3)
    assert judge.limit_cm >= own.max() - 1e-6
    # with its own frames allowed, its own clip is at distance 0
    assert judge.distances(first, root, rate, None).max() < 1e-3
    # the same walk with both arms held straight out sideways: a pose nobody in the sample takes
    names_pts = demo_set.manifest["skeleton"]["points"]
    odd = first.copy()
    for side, sign in (("L", 1.0), ("R", -1.0)):
        s = names_pts.index(f"UpperArm_{side}")
        for k, p in enumerate(i for i, n in enumerate(names_pts) if n.startswith(("LowerArm_" + side, "Hand_" + side))):
            odd[:, p] = odd[:, s] + [sign * 28.0 * (k + 1), 0.0, 0.0]
    far = judge.distances(odd, root, rate, names[0])
    assert far.min() > judge.limit_cm
    assert features(first, root, rate).shape[0] == len(own)
