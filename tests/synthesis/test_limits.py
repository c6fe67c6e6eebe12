"""A person's range in the synthesis (issue 17): the limits, the tempo as a ratio, m = 0 the walker
out of the sample too, and invariance to a turned dummy root, a treadmill at any angle and the
frame rate. The stimuli as shipped are judged independently in tests/stimuli/test_person.py."""
import copy

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from synthesis import GaitSpace, Pose
from synthesis.inplace import tile_loop
from synthesis.limits import SPEED_LIMIT, PoseRange, global_rotations, soft_limit
from synthesis.timing import DURATION_LIMIT, TimingModel


def cosine(a, b):
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


def phase_distance(a, b, n=100):
    """Mean joint distance (cm) of two loops (last frame = first) at n evenly spaced phases."""
    def at(pos):
        f = np.linspace(0, len(pos) - 1, n, endpoint=False)
        lo = np.floor(f).astype(int)
        w = (f - lo)[:, None, None]
        return pos[lo] * (1 - w) + pos[lo + 1] * w
    return float(np.linalg.norm(at(a) - at(b), axis=-1).mean())


def test_soft_limit_keeps_what_is_inside_and_never_passes_a_bound():
    v = np.linspace(-30, 30, 601)
    out = soft_limit(v, np.zeros_like(v), -10.0, 10.0, width=5.0)
    inside = np.abs(v) <= 5
    np.testing.assert_array_equal(out[inside], v[inside])  # inside the knee points: exactly as it was
    assert out.max() < 10 and out.min() > -10
    assert np.all(np.diff(out) > 0)  # still increasing: the order of poses is kept
    # a walker already past the bound is its own bound: nothing beyond it, nothing pulled in
    own = np.full_like(v, 12.0)
    held = soft_limit(v, own, -10.0, 10.0, width=5.0)
    assert held.max() <= 12.0 + 1e-9 and held[v == 12.0] == pytest.approx(12.0)


def test_limits_leave_the_walker_and_everything_inside_alone(real_space):
    w = real_space.walks_[20]
    own = real_space.coder_.decode(real_space.coder_.encode(w.aligned), w.aligned.fps)
    limited, report = real_space.range_.limit(own, own, w.times)
    np.testing.assert_allclose(limited.rotations * np.sign(np.sum(limited.rotations * own.rotations, -1))[..., None],
                               own.rotations, atol=1e-9)
    assert not report.binds
    # m = 0 is the walker with limits on, to the last digit of the maths
    np.testing.assert_allclose(real_space.exaggerate(w, 0.0, retime=False).positions(), w.aligned.positions(),
                               atol=1e-6)


def test_limited_walks_turn_no_faster_than_the_cap(real_space):
    """In the synthesis's own terms (rotations on the reference timeline): every joint and bone of a
    limited m = 4 walk within SPEED_LIMIT times the sample's fastest, or the walker's own speed."""
    r = real_space.range_
    worst = 0.0
    for w in real_space.walks_[::9]:
        syn = real_space.synthesise(w, 4.0, retime=False)
        own = real_space.coder_.decode(real_space.coder_.encode(w.aligned), w.aligned.fps)
        times, _ = real_space.timing_model_.exaggerate(w.times, 2.0, True, syn.timing_share,
                                                       shortest=r.shortest_duration(global_rotations(own), w.times))
        cap = r.speed_cap(global_rotations(own), w.times)
        fast = r.fastest(global_rotations(Pose.from_motion(syn.motion)), times)
        ok = cap > 0
        worst = max(worst, float(np.max(fast[ok] / cap[ok])))
    print(f"fastest joint or bone against its cap: {worst:.3f}")
    # the shares are tested on what is shipped (the range and bend limits applied); where a parent's
    # motion alone carries a joint past its cap, the parent's share is halved for a few rounds only
    assert worst <= 1.02
    assert SPEED_LIMIT == 1.0  # no faster than anyone recorded


def test_the_joints_of_one_depth_searched_together_get_what_each_gets_alone(real_space, monkeypatch):
    """The range searches the joints of one depth of the tree in one array: the walks are the ones a
    search of each joint alone, parents first, gives, on real walkers whose limits bind at m = 4."""
    walks = real_space.walks_[5::40]
    together = [real_space.synthesise(w, 4.0) for w in walks]
    assert sum(len(s.limited.changed) for s in together) >= 2 * len(walks)  # the limits bind, in many joints

    def alone(self, job, todo):
        over = []
        for j in np.flatnonzero(todo):  # a BVH joint comes after its parent
            over += self._level(np.array([j]), job)
        return over
    monkeypatch.setattr(PoseRange, "_shares", alone)
    for w, syn in zip(walks, together):
        one = real_space.synthesise(w, 4.0)
        assert one.limited.changed == syn.limited.changed, w.name
        np.testing.assert_allclose(one.motion.positions(), syn.motion.positions(), atol=1e-9, err_msg=w.name)


def test_the_tempo_is_exaggerated_as_a_ratio_and_stays_in_the_range():
    rng = np.random.default_rng(3)
    curves = np.cumsum(rng.uniform(0.02, 0.05, (30, 64)), axis=1)
    curves = np.concatenate([np.zeros((30, 1)), curves], axis=1)
    model = TimingModel.fit(curves)
    durations = curves[:, -1]
    k = int(np.argsort(durations)[-2])  # the second slowest: its exaggeration reaches past the slowest
    mean = np.exp(np.log(durations).mean())
    assert model.exaggerate(curves[k], 0.0, limit=False)[0][-1] == pytest.approx(mean)
    np.testing.assert_allclose(model.exaggerate(curves[k], 1.0, limit=False)[0], curves[k], atol=1e-12)
    assert model.exaggerate(curves[k], 2.0, limit=False)[0][-1] == pytest.approx(mean * (durations[k] / mean) ** 2)
    limited, got = model.exaggerate(curves[k], 3.0)
    assert limited[-1] == pytest.approx(DURATION_LIMIT[1] * durations.max())
    assert 1.0 < got < 3.0
    assert np.all(np.diff(limited) > 0)


def test_out_of_the_sample_m0_is_the_walker_and_m_minus4_the_mean(real_motions):
    """x = theta0 + (1 + m/4)(theta - theta0) up to the walker: a walk the space was not fitted on is
    itself at m = 0 (within 0.25 cm of its own cycles, as in the sample), and m = -4 is the same mean
    walk for everyone."""
    out = real_motions[::7]
    space = GaitSpace().fit([m for i, m in enumerate(real_motions) if i % 7])
    dist = []
    for m in out:
        w = space.prepare(m)
        dist.append(phase_distance(space.exaggerate(w, 0.0).positions(), w.cut.positions()))
    print(f"m = 0 of {len(out)} walks outside the sample: {np.median(dist):.3f} cm median, {max(dist):.3f} max")
    assert max(dist) < 0.25
    mean_walk = space.exaggerate(space.walks_[0], -4.0, retime=False).positions()
    np.testing.assert_allclose(space.exaggerate(out[0], -4.0, retime=False).positions(), mean_walk, atol=1e-9)


def _dummy_turned(pose: Pose, degrees: float) -> Pose:
    """The take with its still dummy root (joint 0, above the Hips) turned about the vertical."""
    rot = pose.rotations.copy()
    rot[:, 0] = (Rotation.from_rotvec([0, np.radians(degrees), 0]) * Rotation.from_quat(rot[:, 0])).as_quat()
    return pose.replace(rotations=rot)


@pytest.mark.parametrize("degrees", [30.0, 90.0, 180.0])
def test_a_turned_dummy_root_does_not_change_the_walker(real_space, real_motions, degrees):
    cos = []
    for m in real_motions[::25]:
        pose = Pose.from_motion(m)
        assert pose.skeleton.names[0] == "joint_Root" and pose.skeleton.parents[1] == 0  # the Bandai takes' dummy root
        cos.append(cosine(real_space.scores(pose), real_space.scores(_dummy_turned(pose, degrees))))
    print(f"{degrees:g} degrees: cosine min {min(cos):.6f}")
    assert min(cos) > 0.999


def test_a_treadmill_take_placed_at_any_angle_scores_as_overground(real_space):
    """Median over takes, as for the treadmill takes of test_real_fidelity: the take repeats the
    cut's two cycles, and the steady pair nearest its middle may start with the second of them,
    another walk on the two-cycle timeline (cosine 0.85 at worst)."""
    rng = np.random.default_rng(5)
    cos = []
    for w in real_space.walks_[::9]:
        take = tile_loop(w.cut, real_space.root_, 8)
        take = _dummy_turned(take.replace(rotations=take.rotations[5:-3], translations=take.translations[5:-3]),
                             rng.uniform(-180, 180))
        cos.append(cosine(real_space.scores(take), real_space.scores(w)))
    print(f"treadmill takes turned about the vertical: cosine median {np.median(cos):.4f}, min {min(cos):.4f}")
    assert np.median(cos) > 0.95


def smooth_at(pose: Pose, fps: float) -> Pose:
    """The take as a smooth capture at `fps`: cubic splines through its quaternions and translations."""
    t = np.arange(pose.n_frames) / pose.fps
    q = pose.rotations.copy()
    flips = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]  # one hemisphere over time, so the spline does not cross zero
    tt = np.arange(0, t[-1], 1 / fps)
    rq = CubicSpline(t, q, axis=0)(tt)
    rq /= np.linalg.norm(rq, axis=-1, keepdims=True)
    return pose.replace(rotations=rq, translations=CubicSpline(t, pose.translations, axis=0)(tt), fps=fps)


def _every(pose: Pose, step: int, offset: int = 0) -> Pose:
    return pose.replace(rotations=pose.rotations[offset::step], translations=pose.translations[offset::step],
                        fps=pose.fps / step)


@pytest.mark.parametrize("limits", [False, True])
def test_the_frame_rate_does_not_change_the_walk(real_space, real_motions, limits):
    """One smooth walk sampled at 30, 60 and 120 fps: m = 0 and m = 4 within what sampling it half a
    frame later at 30 fps gives (x 1.25; 3-4 times it before every cut was taken at one rate). With
    the limits, in the median: where a walker is at the sample's fastest, the speed cap moves with
    the frame its fastest instant falls on, at any rate."""
    space = copy.copy(real_space).set_params(limits=limits)
    rows = []
    for motion in real_motions[::24]:
        smooth = smooth_at(Pose.from_motion(motion), 120.0)
        base = _every(smooth, 4)
        for m in (0.0, 4.0):
            ref = space.exaggerate(base, m)
            d = lambda p: phase_distance(space.exaggerate(p, m).positions(), ref.positions())
            rows.append((m, d(_every(smooth, 4, 2)), d(_every(smooth, 2)), d(smooth)))
    rows = np.array(rows)
    for m in (0.0, 4.0):
        half, f60, f120 = rows[rows[:, 0] == m, 1:].T
        print(f"limits {limits}, m = {m:g}: half a frame {np.median(half):.3f} (max {half.max():.3f}) cm, 60 fps "
              f"{np.median(f60):.3f} ({f60.max():.3f}), 120 fps {np.median(f120):.3f} ({f120.max():.3f})")
        for f in (f60, f120):
            # + 1 mm: the loop is closed at its seam, the rest is the recording exactly, so half a
            # frame later at 30 fps moves it less (0.08 cm) than when the closing was spread (0.13)
            assert np.median(f) <= 1.25 * np.median(half) + 0.1
            if not limits:
                assert f.max() <= 1.25 * half.max() + 0.05


def test_without_limits_m4_is_the_maths_alone(real_space):
    s = copy.copy(real_space).set_params(limits=False)
    w = s.walks_[7]
    syn = s.synthesise(w, 4.0)
    assert not syn.limited.binds and not syn.binds
    assert syn.duration_factor == 2.0 and syn.timing_share == 1.0


def test_the_compiled_speed_test_passes_and_fails_as_the_numpy_speeds_say():
    # the limits' search tests candidates with synthesis.limit_speeds; the speeds it compares are
    # measured here by the numpy functions the range is fitted with, on random turning joints
    from synthesis.limit_speeds import within_caps
    from synthesis.limits import _bend, angular_speeds, direction_speeds
    from synthesis.pose import compose

    rng = np.random.default_rng(5)
    frames, m, k = 40, 3, 6
    times = np.cumsum(rng.uniform(0.02, 0.04, frames))
    drift = rng.normal(scale=0.05, size=(frames, m, k, 3)).cumsum(axis=0)
    q = Rotation.from_rotvec(drift.reshape(-1, 3)).as_quat().reshape(frames, m, k, 4)
    above = Rotation.from_rotvec(rng.normal(scale=0.05, size=(frames, m, 3)).cumsum(axis=0).reshape(-1, 3)
                                 ).as_quat().reshape(frames, m, 4)
    bones = rng.normal(size=(m, 2, 3)) * 10
    bones[1, 1] = 0.0  # a padded bone: no speed
    bend_in, bend_out = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    bend_out[2] = 0.0  # no outgoing bone: no bend
    world = compose(above[:, :, None], q)
    fast = np.concatenate([angular_speeds(world, times).max(axis=0)[..., None],
                           direction_speeds(world, bones[:, None], times).max(axis=0)], axis=-1)  # (m, k, 3)
    size = np.abs(_bend(q, bend_in[:, None], bend_out[:, None], np.ones((m, 1, 3))))
    bend_rate = (np.abs(np.diff(size, axis=0)) / np.diff(times)[:, None, None]).max(axis=0)  # (m, k)
    # caps between the candidates' speeds: some pass, some fail, on each measure in turn
    for which in range(4):
        caps = np.full((m, 3), np.inf)
        bend_caps = np.full(m, np.inf)
        if which < 3:
            caps[:, which] = np.median(fast[:, :, which], axis=1)
            want = fast[:, :, which] <= caps[:, which, None] + 1e-9
        else:
            bend_caps[:] = np.median(bend_rate, axis=1)
            want = (bend_rate <= bend_caps[:, None] + 1e-9) | (np.arange(m) == 2)[:, None]
        got = within_caps(q, above, times, bones=bones, caps=caps, bends=(bend_in, bend_out), bend_caps=bend_caps)
        np.testing.assert_array_equal(got, want)
        assert want.any() and not want.all()
    # a root (no parent) turns as its own rotations say; a speed that is not a number fails
    caps = np.full((m, 3), np.inf)
    caps[:, 0] = np.median(angular_speeds(q, times).max(axis=0), axis=1)
    got = within_caps(q, None, times, bones=bones, caps=caps, bends=(bend_in, bend_out), bend_caps=np.full(m, np.inf))
    np.testing.assert_array_equal(got, angular_speeds(q, times).max(axis=0) <= caps[:, :1] + 1e-9)
    q[5, 0, 0] = np.nan
    assert not within_caps(q, None, times, bones=bones, caps=np.full((m, 3), np.inf), bends=(bend_in, bend_out),
                           bend_caps=np.full(m, np.inf))[0, 0]


def test_the_compiled_box_search_tests_the_rotations_the_box_gives():
    # the search's candidates are box-limited rotations never made as arrays: made here in numpy
    # (soft_limit, scipy's rotation vectors, the quaternion product) and tested as such
    from synthesis.limit_speeds import box_within_caps, within_caps
    from synthesis.pose import compose

    rng = np.random.default_rng(8)
    frames, m = 30, 3
    times = np.arange(frames) / 30.0
    base = np.cumsum(rng.normal(scale=1.0, size=(frames, m, 3)), axis=0)
    extra = np.cumsum(rng.normal(scale=1.5, size=(frames, m, 3)), axis=0)
    shares = np.tile(np.linspace(0, 1, 9), (m, 1))
    lo, hi = base.min(axis=0) - 2.0, base.max(axis=0) + 2.0  # a box the walker is inside
    axes = Rotation.random(m, random_state=rng).as_matrix()
    means = Rotation.random(m, random_state=rng).as_quat()
    kept = soft_limit(base[:, :, None] + shares[None, :, :, None] * extra[:, :, None], base[:, :, None],
                      lo[:, None], hi[:, None], width=5.0)
    assert (kept != base[:, :, None] + shares[None, :, :, None] * extra[:, :, None]).any()  # the box binds
    rotvec = np.einsum("fmka,mab->fmkb", kept, axes)
    q = compose(means[:, None], Rotation.from_rotvec(rotvec.reshape(-1, 3), degrees=True).as_quat().reshape(
        rotvec.shape[:-1] + (4,)))
    bones, bends = rng.normal(size=(m, 1, 3)), (rng.normal(size=(m, 3)), rng.normal(size=(m, 3)))
    speed = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q[:-1] * q[1:], axis=-1)), 0, 1))) * 30.0
    caps = np.full((m, 2), np.inf)
    caps[:, 0] = np.median(speed.max(axis=0), axis=1)
    want = within_caps(q, None, times, bones=bones, caps=caps, bends=bends, bend_caps=np.full(m, np.inf))
    assert want.any() and not want.all()
    got = box_within_caps((base, extra), shares, None, times, box=(lo, hi, axes, means, 5.0), bones=bones, caps=caps,
                          bends=bends, bend_caps=np.full(m, np.inf))
    np.testing.assert_array_equal(got, want)
