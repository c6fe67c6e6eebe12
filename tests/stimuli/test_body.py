"""The capsule body (stimuli/body.py): segment distances against a brute-force search, and an arm
put through the torso reads as nearer than one swinging beside it."""
import numpy as np

from stimuli.body import BodyPoints, clearance_curves, clearances, segment_distance


def test_segment_distance_is_the_least_distance_between_the_segments():
    rng = np.random.default_rng(0)
    a0, a1, b0, b1 = (rng.normal(size=(300, 3)) for _ in range(4))
    b1[:5] = b0[:5]  # points
    a1[5:10] = a0[5:10]
    b1[10:15] = b0[10:15] + (a1 - a0)[10:15] * 0.5  # parallel
    got = segment_distance(a0, a1, b0, b1)
    # brute force along the first segment, 1/20,000 of it a step; to each of its points the exact
    # distance to the second segment (the point's projection onto it, clamped to its ends)
    s = np.linspace(0, 1, 20001)[:, None, None]
    p = a0 + s * (a1 - a0)  # (S, 300, 3)
    d = b1 - b0
    t = np.clip(np.sum((p - b0) * d, axis=-1) / np.maximum(np.sum(d * d, axis=-1), 1e-300), 0, 1)[..., None]
    brute = np.linalg.norm(p - (b0 + t * d), axis=-1).min(axis=0)
    assert np.all(got <= brute + 1e-9)
    assert np.abs(got - brute).max() < 1e-4  # the step along the first segment is 1/20,000 of it


def _figure(n: int, hand_x: np.ndarray) -> tuple[np.ndarray, BodyPoints]:
    """A standing figure (cm) whose left wrist lies at x = hand_x (n,) in front of the belly."""
    names = ["Hips", "Spine", "Chest", "Neck", "UpperArm_L", "LowerArm_L", "Hand_L", "UpperArm_R", "LowerArm_R",
             "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"]
    base = np.array([[0, 95, 0], [0, 110, 0], [0, 125, 0], [0, 145, 0],
                     [18, 140, 0], [20, 112, 0], [20, 88, 5], [-18, 140, 0], [-20, 112, 0], [-20, 88, 5],
                     [9, 90, 0], [10, 48, 0], [10, 8, 0], [10, 0, 14], [-9, 90, 0], [-10, 48, 0], [-10, 8, 0],
                     [-10, 0, 14]], dtype=float)
    pts = np.repeat(base[None], n, axis=0)
    pts[:, 6, 0] = hand_x
    pts[:, 6, 2] = 12.0
    return pts, BodyPoints.of(names)


def test_a_forearm_through_the_belly_is_nearer_than_one_beside_it():
    n = 20
    hand_x = np.linspace(20.0, -5.0, n)  # the wrist swings from beside the body to across the belly
    pts, body = _figure(n, hand_x)
    curves = clearance_curves(pts, body, height=170.0)
    forearm = curves["forearm"]
    assert forearm[0] > 0 > forearm[-1]  # clear beside the body, overlapping the torso across it
    assert np.all(np.diff(forearm) <= 1e-9)  # nearer all the way in
    c = clearances(pts, body, height=170.0)
    assert c.forearm == forearm.min() and np.isinf(c.hand)  # no hand tip: that segment is not judged
    assert c.as_dict()["hand"] is None
    assert c.shank > 0 and c.thigh > 0  # legs apart


def test_segment_distance_broadcasts_says_what_it_needs_and_keeps_a_gap_a_gap():
    import pytest

    a0, a1 = np.zeros((4, 3)), np.tile([1.0, 0.0, 0.0], (4, 1))
    b0 = np.array([[0.0, 2.0, 0.0]])  # one segment against four
    np.testing.assert_allclose(segment_distance(a0, a1, b0, b0 + [1.0, 0.0, 0.0]), 2.0)
    a0[2] = np.nan  # a point not captured: no distance, not a number
    got = segment_distance(a0, a1, b0, b0 + [1.0, 0.0, 0.0])
    assert np.isnan(got[2]) and np.isfinite(np.delete(got, 2)).all()
    with pytest.raises(ValueError, match="points \\(..., 3\\)"):
        segment_distance(np.zeros((4, 2)), a1, b0, b0)
