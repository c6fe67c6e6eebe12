"""The pipeline on the 175 real Bandai-Namco takes (../shared/data/bandai-namco-walks)."""
import copy

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import GaitCycleError, GaitSpace, Pose


def test_every_take_loads(real_motions):
    assert len(real_motions) == 175
    for m in real_motions:
        assert m.n_frames >= 150 and len(m.joint_names) == 22
        assert np.isfinite(m.positions()).all()


def test_at_least_95_percent_give_two_steady_cycles(real_space, real_motions):
    ok = 0
    for m in real_motions:
        try:
            real_space.prepare(m)
            ok += 1
        except GaitCycleError:
            pass
    assert ok / len(real_motions) >= 0.95
    for w in real_space.walks_:
        assert 1.4 < w.duration < 3.2  # seconds for two cycles
        assert 60 < w.stride < 180  # cm


def test_registration_beats_linear_time_normalisation(real_space):
    ref = real_space.reference_positions_
    registered, linear = [], []
    for w in real_space.walks_:
        registered.append(np.linalg.norm(w.aligned.positions() - ref, axis=-1).mean())
        lin = w.cut.sample(np.linspace(0, w.cut.n_frames - 1, len(ref))).positions()
        linear.append(np.linalg.norm(lin - ref, axis=-1).mean())
    registered, linear = np.array(registered), np.array(linear)
    print(f"mean joint distance to the reference: registered {registered.mean():.3f} cm, "
          f"linear {linear.mean():.3f} cm; better for {np.mean(registered < linear):.0%} of takes")
    assert registered.mean() < linear.mean()
    assert np.mean(registered <= linear + 1e-9) > 0.8


def test_m0_reproduces_each_aligned_sample(real_space, real_motions):
    by_name = {m.name: m for m in real_motions}
    worst = 0.0
    for w in real_space.walks_:
        out = real_space.exaggerate(by_name[w.name], 0.0, retime=False)
        worst = max(worst, np.abs(out.positions() - w.aligned.positions()).max())
    assert worst < 1e-6


def test_m4_doubles_the_deviation_without_limits(real_space, real_motions):
    s = copy.copy(real_space).set_params(limits=False)
    for m in real_motions[::25]:
        theta = s.vector(m)
        x = s.coder_.encode(Pose.from_motion(s.exaggerate(m, 4.0, retime=False)))
        np.testing.assert_allclose(x - s.mean_, 2 * (theta - s.mean_), atol=1e-6)


def test_a_left_out_walk_is_reconstructed(real_motions):
    errors = []
    out = (0, 60, 120)
    # one fit without the three: each is outside the sample it is projected into, as alone
    space = GaitSpace().fit([m for k, m in enumerate(real_motions) if k not in out])
    for k in out:
        walk = space.align(space.prepare(real_motions[k]))
        rec = space.inverse_transform(space.scores(real_motions[k]), retime=False)
        errors.append(np.linalg.norm(rec.positions() - walk.aligned.positions(), axis=-1).mean())
        # and m = 0, on its own timing, is its own cut frame for frame, as for a walker of the sample
        own = Pose.from_motion(space.exaggerate(real_motions[k], 0.0))
        assert own.n_frames == walk.cut.n_frames
        turn = Rotation.from_quat(own.rotations.reshape(-1, 4)).inv() * Rotation.from_quat(
            walk.cut.rotations.reshape(-1, 4))
        assert np.degrees(turn.magnitude().max()) < 0.01
        assert np.abs(own.positions() - walk.cut.positions()).max() < 0.01
    print(f"left-out reconstruction error (mean joint distance): {np.round(errors, 2).tolist()} cm")
    assert max(errors) < 5.0
    assert min(errors) > 1e-3  # outside the sample, so not exact


def test_stride_fit_is_the_least_squares_line_of_the_takes(real_space):
    fit = real_space.stride_fit_
    stride = np.array([w.stride for w in real_space.walks_])
    duration = np.array([w.duration for w in real_space.walks_])
    print(f"T = {fit.slope:.5f} l + {fit.intercept:.3f} s, r2 = {fit.r2:.3f}, n = {fit.n}")
    assert fit.n == len(real_space.walks_)
    # no other line does better in squared error, and r2 is the squared correlation of a line fit
    sse = np.sum((duration - fit.predict(stride)) ** 2)
    for ds, di in ((1e-4, 0), (-1e-4, 0), (0, 1e-3), (0, -1e-3)):
        assert np.sum((duration - ((fit.slope + ds) * stride + fit.intercept + di)) ** 2) > sse
    assert fit.r2 == pytest.approx(np.corrcoef(stride, duration)[0, 1] ** 2, rel=1e-9)
    assert fit.predict(np.median(stride)) == pytest.approx(np.median(duration), rel=0.1)


def test_a_take_with_a_wrong_frame_time_is_skipped_not_fitted(real_motions):
    from dataclasses import replace
    takes = real_motions[::15]
    good = GaitSpace(on_error="skip").fit(takes)
    bad = replace(takes[3], fps=takes[3].fps / 1000, name="frame-time-in-ms")
    slow = replace(takes[5], fps=takes[5].fps / 2.5, name="slow-by-2.5")
    space = GaitSpace(on_error="skip")
    with pytest.warns(UserWarning, match="skipped frame-time-in-ms"):
        space.fit(takes + [bad, slow])
    reasons = dict(space.skipped_)
    assert "not a motion capture rate" in reasons["frame-time-in-ms"]
    assert "times the sample's median" in reasons["slow-by-2.5"]
    assert space.names_ == good.names_  # the skeleton averages every take's bones, so the numbers differ a little
    assert space.stride_fit_.slope == pytest.approx(good.stride_fit_.slope, rel=0.02)
    assert space.stride_fit_.intercept == pytest.approx(good.stride_fit_.intercept, rel=0.02)
    with pytest.raises(GaitCycleError, match="frame-time-in-ms"):
        GaitSpace().fit(takes + [bad])
