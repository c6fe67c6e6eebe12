"""A lab's own rigs (issue 49, items 2 and 3): shared takes rewritten onto a 19-joint rig with no
clavicles (LeftShoulder the upper arm, LeftElbow, LeftWrist, LeftHip, LeftKnee, LeftAnkle, LeftToe)
at 100 Hz, and onto one whose clavicle is LeftClavicle beside an upper arm named LeftShoulder. Each
is mapped joint for joint, and m = 0 bends every knee and elbow as the take does, signed, measured
on the take's own joints by this file's geometry (the hips' left-right axis). And short passes
across a small capture volume, with one whole gait cycle: used as that cycle played twice, and said."""
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from synthesis import GaitSpace, Motion, Pose
from synthesis.figure import to_figure
from synthesis.joint_map import FIGURE_NAMES
from tests.synthesis.test_figure import _flexion, _rebuilt, renamed, resampled

NO_CLAVICLE = {"UpperArm_L": "LeftShoulder", "LowerArm_L": "LeftElbow", "Hand_L": "LeftWrist",
               "UpperArm_R": "RightShoulder", "LowerArm_R": "RightElbow", "Hand_R": "RightWrist",
               "UpperLeg_L": "LeftHip", "LowerLeg_L": "LeftKnee", "Foot_L": "LeftAnkle", "Toes_L": "LeftToe",
               "UpperLeg_R": "RightHip", "LowerLeg_R": "RightKnee", "Foot_R": "RightAnkle", "Toes_R": "RightToe"}
CLAVICLE_SHOULDER = dict(NO_CLAVICLE, Shoulder_L="LeftClavicle", Shoulder_R="RightClavicle")


def without_clavicles(motion: Motion) -> Motion:
    """The clavicles taken out: each upper arm hangs from the chest, keeping its world rotation."""
    pose, sk = Pose.from_motion(motion), motion.skeleton
    clavicles = [sk.index("Shoulder_L"), sk.index("Shoulder_R")]
    keep = [j for j in range(sk.n_joints) if j not in clavicles]
    new = {old: i for i, old in enumerate(keep)}
    rot, trans, offs = pose.rotations.copy(), pose.translations.copy(), sk.offsets.copy()
    for c in clavicles:
        arm = next(j for j in range(sk.n_joints) if sk.parents[j] == c)
        rot[:, arm] = (Rotation.from_quat(rot[:, c]) * Rotation.from_quat(rot[:, arm])).as_quat()
        trans[:, arm] = trans[:, c] + trans[:, arm]
        offs[arm] = offs[c] + offs[arm]
    parent = lambda j: int(sk.parents[sk.parents[j]] if sk.parents[j] in clavicles else sk.parents[j])
    return _rebuilt(motion, [sk.names[j] for j in keep], [-1 if sk.parents[j] < 0 else new[parent(j)] for j in keep],
                    offs[keep], [sk.channels[j] for j in keep], [new[int(e)] for e in sk.end_sites], sk.end_offsets,
                    rot[:, keep], trans[:, keep])


def lab_19(motion: Motion) -> Motion:
    return renamed(resampled(without_clavicles(motion), 100.0), NO_CLAVICLE)


def _bends(points: np.ndarray, ix: dict) -> np.ndarray:
    """(4, F) signed flexion (deg) of the left knee, left elbow, right knee, right elbow: knees bend
    back, elbows forward, about the hips' left-right axis (negative: the wrong way)."""
    left = points[:, ix["UpperLeg_L"]] - points[:, ix["UpperLeg_R"]]
    return np.stack([_flexion(points, ix[f"{a}_{s}"], ix[f"{b}_{s}"], ix[f"{c}_{s}"], sign * left)
                     for s in "LR" for a, b, c, sign in (("UpperLeg", "LowerLeg", "Foot", 1.0),
                                                         ("UpperArm", "LowerArm", "Hand", -1.0))])


def test_a_rig_without_clavicles_and_one_with_a_clavicle_beside_a_shoulder_are_mapped(real_motions):
    take = real_motions[4]
    _, found = to_figure(Pose.from_motion(lab_19(take)))
    assert {r: found.joints[r] for r in NO_CLAVICLE} == NO_CLAVICLE
    assert found.joints["Shoulder_L"] is None and found.joints["Shoulder_R"] is None
    _, found = to_figure(Pose.from_motion(renamed(take, CLAVICLE_SHOULDER)))
    assert {r: found.joints[r] for r in CLAVICLE_SHOULDER} == CLAVICLE_SHOULDER


def test_m0_bends_as_the_take_on_a_labs_rig_pooled_and_alone(real_motions):
    """Every knee and elbow at m = 0 within 1 deg of the take's own bend away from the loop's seam,
    and at the seam (the first and last 12 %, where the loop is closed) within the take's own range
    over its two cycles, 1 deg either side: never bent the other way. (Measured: 0.00 deg pooled and
    up to 0.5 alone away from the seam, where the cut is resampled at 100 Hz; up to 6.5 at the seam.)"""
    lab = [lab_19(m) for m in real_motions[2::17][:10]]
    others = [m for i, m in enumerate(real_motions) if i % 17 != 2][::16][:10]
    figure_ix = {n: FIGURE_NAMES.index(n) for n in FIGURE_NAMES}
    for sample in (others + lab, lab):
        space = GaitSpace().fit(sample)
        assert {t.name for t in lab} <= set(space.names_)
        for take in lab:
            walk = next(w for w in space.walks_ if w.name == take.name)
            m0 = space.exaggerate(take, 0.0)
            n = m0.n_frames
            frames = walk.events.start + np.arange(n) * (walk.events.end - walk.events.start) / (n - 1)
            take_ix = {r: take.skeleton.names.index(j) for r, j in NO_CLAVICLE.items()}
            recorded = _bends(Pose.from_motion(take).sample(frames).positions(), take_ix)
            got = _bends(m0.positions(), figure_ix)
            inner = slice(int(0.12 * n), int(0.88 * n))
            assert np.abs(got - recorded)[:, inner].max() < 1.0, take.name
            lo, hi = recorded.min(axis=1, keepdims=True), recorded.max(axis=1, keepdims=True)
            assert np.all((got >= lo - 1.0) & (got <= hi + 1.0)), (take.name, got.min(axis=1), lo.ravel())


def _pass(motion: Motion, seconds: float) -> Motion:
    """The middle `seconds` of a take: a short pass across a small capture volume."""
    pose = Pose.from_motion(motion)
    mid, half = pose.n_frames // 2, int(seconds * pose.fps / 2)
    part = slice(mid - half, mid + half)
    return pose.replace(rotations=pose.rotations[part], translations=pose.translations[part],
                        name=f"{motion.name}_pass").to_motion()


def test_a_short_pass_with_one_cycle_is_that_cycle_played_twice(real_motions):
    """1.5-1.9 s passes: each with one whole cycle (two left heel strikes) is cut as that cycle played
    twice, in place, its loop closed, and the fit names it; one too short for a whole cycle (0.6 s) is
    skipped naming what it needs. Its m = 0 walks that cycle, twice."""
    passes = [_pass(m, s) for m, s in zip(real_motions[1::30][:5], (1.5, 1.6, 1.7, 1.9, 0.6))]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        space = GaitSpace(on_error="skip").fit(list(real_motions[::12]) + passes)
    said = " ".join(str(w.message) for w in caught)
    once = [w for w in space.walks_ if w.once]
    assert len(once) >= 2 and all(w.name.endswith("_pass") for w in once)
    assert all(w.name in said for w in once) and "played twice" in said
    skipped = dict(space.skipped_)
    assert "one whole cycle" in skipped[passes[-1].name]
    for w in once:
        half = (w.cut.n_frames - 1) / 2
        at = np.arange(int(half))
        first, second = (w.cut.sample(at + k * half).positions() for k in (0, 1))
        assert np.abs(first - second).max() < 0.5, w.name  # the second cycle is the first again
        m0 = space.exaggerate(w, 0.0)
        assert abs(m0.n_frames / w.cut.n_frames - 1) < 0.05
