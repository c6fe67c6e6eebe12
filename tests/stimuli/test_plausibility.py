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


def test_the_nearest_frame_is_the_nearest_of_the_other_walkers_frames():
    # the compiled search against a brute force in float64 over every frame of every other walker
    rng = np.random.default_rng(2)
    ref = rng.normal(size=(600, 12)).astype(np.float32) * 10
    owner = np.repeat(np.arange(6), 100)
    judge = Plausibility(np.zeros(12), np.eye(12), ref, owner, tuple("abcdef"), np.zeros(600))
    query = (ref[:40] + rng.normal(size=(40, 12)) * 0.5).astype(np.float32)  # near walker 0's own frames
    for exclude in (0, 3, -1):
        others = ref[owner != exclude].astype(np.float64)
        brute = np.linalg.norm(query.astype(np.float64)[:, None] - others[None], axis=-1).min(axis=1)
        got = judge._nearest(query, exclude)
        assert np.all(got >= brute - 1e-9) and np.all(got <= brute + 1e-3)
    assert judge._nearest(query, 0).min() > judge._nearest(query, -1).max()  # its own frames are left out
