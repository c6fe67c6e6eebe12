import numpy as np
import pytest

from synthesis import GaitSpace, Pose, demo_walkers, read_bvh, write_bvh


def test_learned_attributes(demo_space):
    s = demo_space
    n = len(s.walks_)
    assert s.mean_.shape == (s.components_.shape[1],)
    assert s.components_.shape[0] == len(s.explained_variance_ratio_) == n
    assert np.allclose(s.components_ @ s.components_.T, np.eye(n), atol=1e-8)
    assert s.explained_variance_ratio_.sum() == pytest.approx(1.0)
    assert np.all(np.diff(s.explained_variance_ratio_) <= 1e-12)
    assert s.scores_.shape == (n, n)


def test_m0_reproduces_each_aligned_sample(demo_space, demo):
    for motion, walk in zip(demo[:5], demo_space.walks_[:5]):
        out = demo_space.exaggerate(motion, 0.0, retime=False)
        np.testing.assert_allclose(out.positions(), walk.aligned.positions(), atol=1e-6)


def test_m4_doubles_and_m_minus4_is_the_mean(demo_space, demo):
    s = demo_space
    theta = s.vector(demo[2])
    for m, factor in ((4.0, 2.0), (-4.0, 0.0), (8.0, 3.0), (1.5, 1.375)):
        out = s.exaggerate(demo[2], m, retime=False)
        x = s.coder_.encode(Pose.from_motion(out))
        np.testing.assert_allclose(x - s.mean_, factor * (theta - s.mean_), atol=1e-6)
    mean_walk = s.exaggerate(demo[2], -4.0, retime=False)
    other_mean = s.exaggerate(demo[7], -4.0, retime=False)
    np.testing.assert_allclose(mean_walk.positions(), other_mean.positions(), atol=1e-6)


def test_scores_of_a_walk_outside_the_sample():
    walks = demo_walkers(12, seed=11)
    space = GaitSpace().fit(walks[:-1])
    alpha = space.scores(walks[-1])
    assert alpha.shape == (11,)
    theta = space.vector(walks[-1])
    np.testing.assert_allclose(alpha, (theta - space.mean_) @ space.components_.T)
    # the projection is the closest point of the space: its residual is orthogonal to every component
    resid = theta - space.mean_ - alpha @ space.components_
    assert np.abs(resid @ space.components_.T).max() < 1e-6


def test_stride_retiming(demo_space, demo):
    s = demo_space
    fit = s.stride_fit_
    assert 0 < fit.r2 <= 1 and fit.n == len(s.walks_)
    strides = np.array([w.stride for w in s.walks_])
    assert 90 < strides.min() and strides.max() < 170  # cm
    walk = s.exaggerate(demo[0], 4.0)
    assert walk.fps == pytest.approx(s.fps_, rel=0.05)
    # the re-timed duration is the line's prediction for the synthesised walk's stride
    from synthesis.timing import stride_length
    flat = s.exaggerate(demo[0], 4.0, retime=False)
    stride = stride_length(flat.positions(), s.root_, s.feet_, flat.fps)
    assert walk.duration == pytest.approx(fit.predict(stride), abs=1e-9)


def test_timing_in_pca_exaggerates_duration(demo):
    s = GaitSpace(timing="pca").fit(demo)
    durations = np.array([w.duration for w in s.walks_])
    i = int(np.argmax(np.abs(durations - durations.mean())))
    mean_duration = s.exaggerate(demo[i], -4.0).duration
    own = s.exaggerate(demo[i], 0.0).duration
    doubled = s.exaggerate(demo[i], 4.0).duration
    assert own == pytest.approx(durations[i], abs=0.02)
    assert doubled - mean_duration == pytest.approx(2 * (own - mean_duration), abs=0.03)


def test_euler_pose_vectors_reproduce_too(demo):
    s = GaitSpace(pose="euler").fit(demo[:10])
    out = s.exaggerate(demo[3], 0.0, retime=False)
    np.testing.assert_allclose(out.positions(), s.walks_[3].aligned.positions(), atol=1e-6)


def test_truncated_space_and_option_errors(demo):
    s = GaitSpace(n_components=0.9).fit(demo)
    assert np.cumsum(s.explained_variance_ratio_)[-1] >= 0.9 * 0.999 or len(s.components_) < len(demo)
    with pytest.raises(ValueError, match="n_components"):
        GaitSpace(n_components=500).fit(demo)
    with pytest.raises(ValueError, match="pose"):
        GaitSpace(pose="quaternion")
    with pytest.raises(RuntimeError, match="not fitted"):
        GaitSpace().scores(demo[0])


def test_exaggerated_walk_is_valid_bvh(demo_space, demo, tmp_path):
    walk = demo_space.exaggerate(demo[1], 4.0)
    write_bvh(walk, tmp_path / "x.bvh")
    again = read_bvh(tmp_path / "x.bvh")
    assert again.joint_names == demo[1].joint_names
    np.testing.assert_allclose(again.positions(), walk.positions(), atol=1e-4)
    # a loop: the last frame is the first phase again
    pos = walk.positions()
    assert np.linalg.norm(pos[-1] - pos[0], axis=-1).mean() < 2.0


def test_skips_or_names_takes_without_steady_cycles(demo):
    short = demo_walkers(1, seed=9, cycles=2.5)[0]
    with pytest.raises(ValueError, match="demo_00"):
        GaitSpace().fit(demo[:5] + [short])
    with pytest.warns(UserWarning, match="skipped 1"):
        s = GaitSpace(on_error="skip").fit(demo[:5] + [short])
    assert len(s.walks_) == 5 and s.skipped_[0][0] == "demo_00"
