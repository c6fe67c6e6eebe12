"""The space on the real takes, fed treadmill takes, loops and its own output (issue 9's numbers).

Treadmill takes are made from each take's two-cycle cut played 8 times, turned to a random heading,
with noise added, and trimmed so they do not loop; one-cycle loops from each cut's first cycle.
"""
import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import GaitCycleError, Pose
from synthesis.contacts import belt_speed, foot_skate, heel
from synthesis.inplace import body_heading, close_seam, face_forward, move_body, tile_loop


def cosine(a, b):
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


def treadmill(space, walk, rng, repeats=8):
    """A treadmill take: the cut played on, random heading, 0.3 cm / 0.3 deg noise, not a loop."""
    pose = tile_loop(walk.cut, space.root_, repeats)
    pose = move_body(pose, space.root_, rng.uniform(-np.pi, np.pi), np.zeros((pose.n_frames, 3)))
    n, j = pose.rotations.shape[:2]
    jitter = Rotation.from_rotvec(rng.normal(0, np.radians(0.3), (n * j, 3)))
    rot = (Rotation.from_quat(pose.rotations.reshape(-1, 4)) * jitter).as_quat().reshape(n, j, 4)
    trans = pose.translations.copy()
    trans[:, space.root_] += rng.normal(0, 0.3, (n, 3))
    return pose.replace(rotations=rot[7:-3], translations=trans[7:-3], name=f"{walk.name}_treadmill")


@pytest.fixture(scope="module")
def every_fourth(real_space):
    return real_space.walks_[::4]


def test_treadmill_takes_at_any_heading_score_as_the_overground_take(real_space, every_fourth):
    rng = np.random.default_rng(7)
    cos, turns = [], []
    for w in every_fourth:
        take = treadmill(real_space, w, rng)
        prepared = real_space.prepare(take)
        assert not prepared.loop
        turns.append(np.degrees(np.arctan2(*body_heading(prepared.cut.positions(), real_space.sides_))))
        cos.append(cosine(real_space.scores(prepared), real_space.scores(w)))
    print(f"treadmill vs overground: median cosine {np.median(cos):.4f} (min {np.min(cos):.4f}); "
          f"heading after facing within {np.max(np.abs(turns)):.2g} deg of +Z")
    assert np.median(cos) > 0.95
    assert np.max(np.abs(turns)) < 1.0


def test_one_and_two_cycle_loops_are_taken(real_space, every_fourth):
    cos_two, cos_one = [], []
    for w in every_fourth:
        two = real_space.prepare(real_space.exaggerate(w, 0.0))
        assert two.loop and two.duration == pytest.approx(w.duration, rel=1e-3)
        cos_two.append(cosine(real_space.scores(two), real_space.scores(w)))
        frames = (w.events.middle - w.events.start) / (w.events.end - w.events.start) * (w.cut.n_frames - 1)
        one = close_seam(w.cut.sample(np.linspace(0, frames, int(round(frames)) + 1)), real_space.root_)
        prepared = real_space.prepare(one.replace(name=f"{w.name}_one_cycle"))
        assert prepared.loop
        assert prepared.duration == pytest.approx(2 * one.duration, rel=0.02)  # played twice
        cos_one.append(cosine(real_space.scores(prepared), real_space.scores(w)))
    print(f"two-cycle loops: median cosine {np.median(cos_two):.4f}; one-cycle loops {np.median(cos_one):.4f} "
          f"(min {np.min(cos_one):.3f}: both cycles are the first one)")
    assert np.median(cos_two) > 0.98
    assert np.median(cos_one) > 0.95


def test_the_space_takes_back_its_own_output(real_space, every_fourth):
    """Without the limits, the maths alone: the space reads its own exaggerations back."""
    unlimited = copy.copy(real_space).set_params(limits=False)
    scores = real_space.scores_
    median_norm = np.median(np.linalg.norm(scores, axis=1))
    index = {n: i for i, n in enumerate(real_space.names_)}
    for m in (2.0, 4.0):
        ratio, cos = [], []
        for w in every_fourth:
            a = scores[index[w.name]]
            b = real_space.scores(unlimited.exaggerate(w, m))
            ratio.append(np.linalg.norm(b) / ((1 + m / 4) * np.linalg.norm(a)))
            cos.append(cosine(a, b))
        err = np.median(np.abs(np.array(ratio) - 1))
        print(f"m = {m:g}: median |scale ratio - 1| {err:.4f}, median cosine {np.median(cos):.4f} (min {min(cos):.4f})")
        assert err < 0.05
        assert np.median(cos) > 0.98
    mean_norms = [np.linalg.norm(real_space.scores(real_space.exaggerate(w, -4.0))) for w in every_fourth[:10]]
    print(f"the mean walk re-projected: {np.max(mean_norms) / median_norm:.2%} of the median walker's norm at most")
    assert np.max(mean_norms) < 0.05 * median_norm


def _phase_points(pose, n=100):
    pos = pose.positions()
    f = np.linspace(0, len(pos) - 1, n)
    lo = np.minimum(np.floor(f).astype(int), len(pos) - 2)
    w = (f - lo)[:, None, None]
    return pos[lo] * (1 - w) + pos[lo + 1] * w


def _skate(space, pose):
    pos = pose.positions()[:-1]  # a loop: the last frame repeats the first
    toes = [space.skeleton_.children(f)[0] for f in space.feet_]
    feet = [np.stack([heel(pos[:, f], pos[:, t]), pos[:, t]], axis=1) for f, t in zip(space.feet_, toes)]
    speed = belt_speed(feet, pose.fps)
    return float(np.mean([foot_skate(f, speed, pose.fps)[0] for f in feet]))


def test_m0_is_the_walker(real_space):
    """Duration within 1 %, phase-normalised joint distance under 1 cm, skating within 0.5 cm."""
    dur, dist, excess = [], [], []
    for w in real_space.walks_:
        out = Pose.from_motion(real_space.exaggerate(w, 0.0))
        dur.append(abs(out.duration / w.duration - 1))
        dist.append(np.linalg.norm(_phase_points(out) - _phase_points(w.cut), axis=-1).mean())
        excess.append(_skate(real_space, out) - _skate(real_space, w.cut))
    print(f"m = 0 against the recorded loop, {len(dur)} walkers: duration error max {max(dur):.2e}, "
          f"joint distance median {np.median(dist):.3f} max {max(dist):.3f} cm, skating excess median "
          f"{np.median(excess):+.3f} cm (95th percentile {np.percentile(excess, 95):+.3f})")
    assert max(dur) < 0.01
    assert max(dist) < 1.0
    assert np.median(excess) <= 0.5


def test_the_papers_stride_rule_is_still_there(real_motions):
    from synthesis import GaitSpace
    space = GaitSpace(timing="stride").fit(real_motions[::5])
    w = space.walks_[0]
    flat = space.exaggerate(w, 0.0, retime=False)
    from synthesis.timing import stride_length
    stride = stride_length(flat.positions(), space.root_, space.feet_, flat.fps)
    assert space.exaggerate(w, 0.0).duration == pytest.approx(space.stride_fit_.predict(stride), abs=1e-9)


@pytest.mark.parametrize("turn,word", [(90.0, "sideways"), (-90.0, "sideways"), (180.0, "backwards")])
def test_a_sidestep_or_backward_take_gets_a_clear_error(real_space, real_motions, turn, word):
    take = Pose.from_motion(real_motions[3])
    root = take.skeleton.index("Hips")  # the body root under the takes' still dummy root
    # the body turned on the spot; its travel left as it was
    rot = take.rotations.copy()
    rot[:, root] = (Rotation.from_rotvec([0, np.radians(turn), 0]) * Rotation.from_quat(rot[:, root])).as_quat()
    with pytest.raises(GaitCycleError, match=f"{real_motions[3].name}: travels {word}"):
        real_space.prepare(take.replace(rotations=rot))


def test_the_built_in_walkers_plant_their_feet_like_real_takes(real_space, demo_space):
    """Mean foot skating per contact of the recorded two-cycle loops: built-in walkers below real people."""
    real = np.array([_skate(real_space, w.cut) for w in real_space.walks_])
    demo = np.array([_skate(demo_space, w.cut) for w in demo_space.walks_])
    print(f"foot skating per contact: built-in walkers mean {demo.mean():.2f} (median {np.median(demo):.2f}) cm, "
          f"real takes mean {real.mean():.2f} (median {np.median(real):.2f}) cm")
    assert demo.mean() < real.mean()


def test_face_forward_turns_the_positions_it_returns(real_space, real_motions):
    """The positions face_forward hands back (turned, not recomputed) are those of the turned walk."""
    from synthesis.retarget import retarget
    take = retarget(real_space.capture(real_motions[10])[0], real_space.skeleton_, real_space.root_,
                    real_space.feet_[0])
    turned = move_body(take, real_space.root_, 2.0, np.zeros((take.n_frames, 3)))
    faced, positions = face_forward(turned, real_space.root_, real_space.sides_)
    np.testing.assert_allclose(positions, faced.positions(), atol=1e-6)
    assert abs(np.degrees(np.arctan2(*body_heading(positions, real_space.sides_)))) < 1e-6
