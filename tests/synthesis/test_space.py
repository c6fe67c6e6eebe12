import copy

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
    s = copy.copy(demo_space).set_params(limits=False)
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


def test_stride_retiming(demo):
    s = GaitSpace(timing="stride").fit(demo)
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


def test_registration_timing_exaggerates_each_walkers_own_timing(demo_space, demo):
    """The duration as a ratio to the mean: m = -4 the geometric mean, m = 0 the walker's, m = 4 its
    ratio squared (without limits; with them, within the sample's range widened by DURATION_LIMIT)."""
    from synthesis.timing import DURATION_LIMIT
    s = copy.copy(demo_space).set_params(limits=False)
    durations = np.array([w.duration for w in s.walks_])
    i = int(np.argmax(np.abs(np.log(durations) - np.log(durations).mean())))
    mean_duration = s.exaggerate(demo[i], -4.0).duration
    own = s.exaggerate(demo[i], 0.0).duration
    doubled = s.exaggerate(demo[i], 4.0).duration
    assert mean_duration == pytest.approx(s.times_mean_[-1], abs=1e-9)
    assert mean_duration == pytest.approx(np.exp(np.log(durations).mean()), abs=1e-9)
    assert own == pytest.approx(durations[i], abs=1e-9)
    assert doubled / mean_duration == pytest.approx((own / mean_duration) ** 2, rel=1e-9)
    for m in (4.0, 8.0, 12.0):
        limited = demo_space.exaggerate(demo[i], m).duration
        assert DURATION_LIMIT[0] * durations.min() - 1e-9 <= limited <= DURATION_LIMIT[1] * durations.max() + 1e-9
    # within the cycle too: at m = 0 the frames fall where the walker's own frames fell
    walk = s.walks_[i]
    out = s.exaggerate(walk, 0.0)
    phase = np.linspace(0, 1, 50)
    sample = lambda pose: pose.sample(phase * (pose.n_frames - 1)).positions()
    from synthesis import Pose
    assert np.linalg.norm(sample(Pose.from_motion(out)) - sample(walk.cut), axis=-1).mean() < 0.5


def test_euler_pose_vectors_reproduce_too(demo):
    s = GaitSpace(pose="euler").fit(demo[:10])
    out = s.exaggerate(demo[3], 0.0, retime=False)
    np.testing.assert_allclose(out.positions(), s.walks_[3].aligned.positions(), atol=1e-6)


def test_truncated_space_and_option_errors(demo):
    s = GaitSpace(n_components=0.9).fit(demo)
    kept = np.cumsum(GaitSpace().fit(demo).explained_variance_ratio_)
    # the fewest components that reach 90 %: the kept ones do, one fewer does not
    assert len(s.components_) == int(np.argmax(kept >= 0.9)) + 1
    assert kept[len(s.components_) - 1] >= 0.9 and (len(s.components_) == 1 or kept[len(s.components_) - 2] < 0.9)
    with pytest.raises(ValueError, match="n_components"):
        GaitSpace(n_components=500).fit(demo)
    for bad, word in (({"pose": "quaternion"}, "pose"), ({"timing": "pca"}, "timing"), ({"loop": "yes"}, "loop"),
                      ({"window": -1}, "window"), ({"tolerance": 2.0}, "tolerance"), ({"on_error": "x"}, "on_error"),
                      ({"n_jobs": 0}, "n_jobs"), ({"n_jobs": "all"}, "n_jobs"), ({"cache": "yes"}, "cache")):
        space = GaitSpace(**bad)  # parameters are checked by fit, as scikit-learn does
        with pytest.raises(ValueError, match=word):
            space.fit(demo)
    with pytest.raises(RuntimeError, match="not fitted"):
        GaitSpace().scores(demo[0])


def test_params_clone_and_a_failed_fit_leaves_no_state(demo):
    s = GaitSpace(n_components=3, timing="stride")
    params = s.get_params()
    assert params["n_components"] == 3 and params["timing"] == "stride"
    copy = type(s)(**s.get_params())  # what sklearn.base.clone does
    assert copy.get_params() == params
    assert s.set_params(n_components=4) is s and s.n_components == 4
    with pytest.raises(ValueError, match="no parameter"):
        s.set_params(colour="red")
    fitted = GaitSpace().fit(demo[:6])
    before = fitted.mean_.copy()
    with pytest.raises(ValueError):
        fitted.set_params(n_components=500).fit(demo[:8])
    np.testing.assert_array_equal(fitted.mean_, before)  # the old fit is untouched
    assert len(fitted.walks_) == 6
    fresh = GaitSpace(n_components=500)
    with pytest.raises(ValueError):
        fresh.fit(demo[:6])
    assert not [k for k in vars(fresh) if k.endswith("_")]


def test_transform_is_scores_for_many(demo_space, demo):
    batch = demo_space.transform(demo[:3])
    assert batch.shape == (3, len(demo_space.components_))
    np.testing.assert_allclose(batch[1], demo_space.scores(demo[1]))
    np.testing.assert_allclose(demo_space.transform(demo_space.walks_[:2]), demo_space.scores_[:2], atol=1e-9)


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
    """A take without one whole gait cycle is refused or skipped, named; one with a single whole cycle
    and too few strikes for two (a short pass) is that cycle played twice."""
    once = GaitSpace().fit(demo[:5] + [demo_walkers(1, seed=9, cycles=2.5)[0]]).walks_[-1]
    assert once.once and once.name == "demo_00"
    short = demo_walkers(1, seed=9, cycles=0.8)[0]
    with pytest.raises(ValueError, match="demo_00"):
        GaitSpace().fit(demo[:5] + [short])
    with pytest.warns(UserWarning, match="skipped demo_00"):
        s = GaitSpace(on_error="skip").fit(demo[:5] + [short])
    assert len(s.walks_) == 5 and s.skipped_[0][0] == "demo_00"


def test_the_same_take_under_another_name_is_kept_once_and_said(real_data, tmp_path):
    """A take copied by hand (issue 30): byte for byte, or written again by another tool, under
    another file name; a walker beside its own double in a trial is no test."""
    import shutil
    import warnings

    from ..conftest import real_files
    files = real_files()[::30]
    shutil.copy(files[1], tmp_path / "copy_of_one.bvh")
    write_bvh(read_bvh(files[3]), tmp_path / "rewritten.bvh")
    motions = [read_bvh(p) for p in files] + [read_bvh(tmp_path / n) for n in ("copy_of_one.bvh", "rewritten.bvh")]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        space = GaitSpace().fit(motions)
    assert space.names_ == [p.stem for p in files]
    skipped = dict(space.skipped_)
    assert set(skipped) == {"copy_of_one", "rewritten"}
    assert f"the same take as {files[1].stem}" in skipped["copy_of_one"]
    assert f"the same take as {files[3].stem}" in skipped["rewritten"]
    assert any("copy_of_one" in str(w.message) for w in caught)


def test_a_walk_far_from_the_samples_median_cycle_or_stride_is_skipped_and_named():
    """the faults row (docs/faults.md): a cycle over 2 times the sample's median, or a stride over 2.5 times
    (or under 1/2.5), skips the walk naming the measure; one within both is kept; under 5 walks none is judged."""
    from types import SimpleNamespace

    def walk(name, cycle_s, stride_cm):
        return SimpleNamespace(name=name, duration=2 * cycle_s, stride=stride_cm)
    from synthesis.space import drop_outliers
    skipped = []
    walks = [walk(f"w{k}", 1.0 + 0.02 * k, 130 + k) for k in range(6)]
    walks += [walk("slow", 2.3, 130), walk("short", 1.0, 50), walk("edge", 2.0, 130 / 2.4)]
    kept = drop_outliers(walks, "skip", skipped)
    assert [w.name for w in kept] == [f"w{k}" for k in range(6)] + ["edge"]
    why = dict(skipped)
    assert sorted(why) == ["short", "slow"]
    assert why["slow"].startswith("slow: a cycle of 2.3 s is 2.17 times the sample's median (1.06 s)")
    assert why["short"].startswith("short: a stride of 50 cm is 0.38 times the sample's median (131 cm)")
    assert drop_outliers(walks[:3] + [walk("slow", 2.3, 130)], "raise", [])[-1].name == "slow"  # too few to judge


def test_a_space_fitted_on_two_workers_or_read_from_the_cache_is_the_one_fitted_on_one(demo, tmp_path, monkeypatch):
    """The learned space the same, bit for bit; the skipped takes said the same way each time."""
    monkeypatch.setenv("GAIT_EXAGGERATION_CACHE", str(tmp_path))
    short = demo_walkers(1, seed=9, cycles=0.8)[0]  # skipped, named
    takes = demo[:10] + [short]
    spaces = []
    for n_jobs, cache in ((None, False), (2, False), (2, True), (1, True)):  # the last one read from the cache
        with pytest.warns(UserWarning, match="skipped demo_00"):
            spaces.append(GaitSpace(on_error="skip", n_jobs=n_jobs, cache=cache).fit(takes))
    first = spaces[0]
    for s in spaces[1:]:
        for attr in ("mean_", "components_", "scores_", "explained_variance_", "times_mean_", "contacts_"):
            np.testing.assert_array_equal(getattr(s, attr), getattr(first, attr))
        assert (s.names_, s.skipped_, s.reference_) == (first.names_, first.skipped_, first.reference_)
        assert {n: c.as_dict() for n, c in s.captures_.items()} == {n: c.as_dict() for n, c in first.captures_.items()}
        for w, w0 in zip(s.walks_, first.walks_):
            np.testing.assert_array_equal(w.aligned.rotations, w0.aligned.rotations)
            np.testing.assert_array_equal(w.warp, w0.warp)
    assert len(list((tmp_path / "spaces").glob("*.pickle"))) == 1
    with pytest.raises(ValueError, match="demo_00"):  # on_error='raise' raises the same error from a worker
        GaitSpace(n_jobs=2).fit(takes)
