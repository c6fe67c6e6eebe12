"""A body of capsules: how near a limb comes to the torso or to the other limb, from a figure's points.

This is one of the set's independent judges. The clean-up keeps arm points away from the spine
line (body root to neck, :mod:`synthesis.clearance`); this model is another body: capsules round the
figure's own segments, a torso of three (pelvis to spine, spine to chest, chest to neck) and a
pelvis across the hip joints, and the limbs' upper arm, forearm, hand, thigh, shank and foot. The
clearance of two capsules is the distance between their centre lines less both radii (cm; negative:
they overlap). Radii are shares of the figure's height, lowest point to the top of the head
(anthropometric proportions of an adult); the verdict never compares a clearance with a fixed
number, only with what the recorded walkers' own figures give for the same pair, so the radii only
decide which part of the torso an arm is nearest.

Measured pairs (each the least clearance over the loop, over both sides):

- ``upper_arm``, ``forearm``, ``hand``: an arm segment against the torso and the pelvis (the upper
  arm from a third of the way down, so its shoulder end, which is attached to the chest, does not
  count);
- ``thigh``, ``shank``, ``foot``: a leg segment against the same segment of the other leg (one shank
  through the other);
- ``forearm_axis``: the forearm (elbow to wrist) against the trunk's axis, the straight line from
  the pelvis to the neck (a plain distance, no radii): a hand brought to the body's midline, which
  the capsules miss where every recorded arm swings past the hip joints anyway.
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np

# capsule radii as shares of the figure's height
RADII = {"torso": 0.055, "pelvis": 0.05, "upper_arm": 0.02, "forearm": 0.017, "hand": 0.015,
         "thigh": 0.035, "shank": 0.025, "foot": 0.02}
ARM_SEGMENTS = ("upper_arm", "forearm", "hand")
LEG_SEGMENTS = ("thigh", "shank", "foot")
AXIS_SEGMENTS = ("forearm_axis",)
# where along the upper arm (from the shoulder) the judged part starts
UPPER_ARM_FROM = 1.0 / 3.0


def segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """(...) least distance between segments a0-a1 and b0-b1 (each (..., 3)), frame by frame.

    The closest points are found by the usual clamped solution (Ericson, Real-Time Collision
    Detection, 5.1.9); degenerate (zero-length) segments are points. Compiled (a numba gufunc,
    made on first use): a build measures some 9,000 pairs of segments over every frame of a clip.
    """
    arrays = [np.asarray(x, dtype=float) for x in (a0, a1, b0, b1)]
    if any(x.ndim == 0 or x.shape[-1] != 3 for x in arrays):
        raise ValueError(f"segment ends must be points (..., 3), got shapes {[x.shape for x in arrays]}")
    ends = np.stack(np.broadcast_arrays(*arrays), axis=-2)  # (..., 4, 3): a0, a1, b0, b1
    with np.errstate(invalid="ignore"):  # a NaN point gives NaN, as it did in numpy, unsaid
        return _segment_distance()(ends)


@functools.cache
def _segment_distance():
    from core.compiled import gufunc
    return gufunc(_segments_apart, ["void(f8[:, :], f8[:])"], "(k,n)->()")


def _segments_apart(ends, out):
    def unit_clip(x):  # np.clip(x, 0, 1), NaN kept
        return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x

    a0, a1, b0, b1 = ends[0], ends[1], ends[2], ends[3]
    d1 = (a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2])
    d2 = (b1[0] - b0[0], b1[1] - b0[1], b1[2] - b0[2])
    r = (a0[0] - b0[0], a0[1] - b0[1], a0[2] - b0[2])
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    tiny = 1e-12
    denom = a * e - b * b
    s = unit_clip((b * f - c * e) / (denom if denom > tiny else 1.0)) if denom > tiny else 0.0
    t = (b * s + f) / (e if e > tiny else 1.0) if e > tiny else 0.0
    # t outside [0, 1] (or b a point): clamp it and take the nearest s for that end of b
    t_c = unit_clip(t)
    if t != t_c or e <= tiny:
        s = unit_clip((b * t_c - c) / (a if a > tiny else 1.0))
    if not a > tiny:
        s = 0.0
        t_c = unit_clip(f / (e if e > tiny else 1.0)) if e > tiny else 0.0
    g = (a0[0] + s * d1[0] - (b0[0] + t_c * d2[0]), a0[1] + s * d1[1] - (b0[1] + t_c * d2[1]),
         a0[2] + s * d1[2] - (b0[2] + t_c * d2[2]))
    out[0] = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])


@dataclass(frozen=True)
class BodyPoints:
    """Point indices of the figure's body parts in a (F, P, 3) array.

    torso: the spine's points from the pelvis up (hips, spine, chest, neck); hips: (left, right) hip
    joints; arms: per side (shoulder joint, elbow, wrist, hand tip or -1); legs: per side (hip, knee,
    ankle, toes).
    """

    torso: tuple[int, ...]
    hips: tuple[int, int]
    arms: tuple[tuple[int, int, int, int], tuple[int, int, int, int]]
    legs: tuple[tuple[int, int, int, int], tuple[int, int, int, int]]

    @classmethod
    def of(cls, names: list[str]) -> "BodyPoints":
        """The parts of a stimulus set's figure from its point names (``manifest["skeleton"]["points"]``)."""
        at = {n: i for i, n in enumerate(names)}
        arm = lambda s: (at[f"UpperArm_{s}"], at[f"LowerArm_{s}"], at[f"Hand_{s}"], at.get(f"Hand_{s}_end", -1))
        leg = lambda s: (at[f"UpperLeg_{s}"], at[f"LowerLeg_{s}"], at[f"Foot_{s}"], at[f"Toes_{s}"])
        return cls(tuple(at[n] for n in ("Hips", "Spine", "Chest", "Neck")), (at["UpperLeg_L"], at["UpperLeg_R"]),
                   (arm("L"), arm("R")), (leg("L"), leg("R")))


@dataclass(frozen=True)
class Clearances:
    """The least clearance (cm) over a loop of each judged pair (see the module's docstring)."""

    upper_arm: float
    forearm: float
    hand: float
    thigh: float
    shank: float
    foot: float
    forearm_axis: float

    def as_dict(self) -> dict:
        """By pair, cm (None for a segment the figure lacks: a hand without a tip)."""
        return {k: round(float(v), 4) if np.isfinite(v) else None for k, v in asdict(self).items()}


def figure_height(points: np.ndarray) -> float:
    """Median over frames of the figure's height, lowest point to highest (cm)."""
    return float(np.median(points[..., 1].max(axis=1) - points[..., 1].min(axis=1)))


def clearance_curves(points: np.ndarray, body: BodyPoints, height: float | None = None) -> dict[str, np.ndarray]:
    """Per judged pair, (F,) the least clearance (cm) in each frame over both sides."""
    h = figure_height(points) if height is None else height
    r = {k: v * h for k, v in RADII.items()}
    torso = [(points[:, body.torso[k]], points[:, body.torso[k + 1]]) for k in range(len(body.torso) - 1)]
    pelvis = (points[:, body.hips[0]], points[:, body.hips[1]])
    out = {k: np.full(len(points), np.inf) for k in ARM_SEGMENTS + LEG_SEGMENTS + AXIS_SEGMENTS}
    axis = (points[:, body.torso[0]], points[:, body.torso[-1]])
    for shoulder, elbow, wrist, tip in body.arms:
        s, e, w = points[:, shoulder], points[:, elbow], points[:, wrist]
        segments = {"upper_arm": (s + UPPER_ARM_FROM * (e - s), e), "forearm": (e, w)}
        if tip >= 0:
            segments["hand"] = (w, points[:, tip])
        for name, (a0, a1) in segments.items():
            to_torso = np.min([segment_distance(a0, a1, b0, b1) for b0, b1 in torso], axis=0) - r["torso"]
            to_pelvis = segment_distance(a0, a1, *pelvis) - r["pelvis"]
            out[name] = np.minimum(out[name], np.minimum(to_torso, to_pelvis) - r[name])
        out["forearm_axis"] = np.minimum(out["forearm_axis"], segment_distance(e, w, *axis))
    (lh, lk, la, lt), (rh, rk, ra, rt) = body.legs
    for name, (i0, i1, j0, j1) in {"thigh": (lh, lk, rh, rk), "shank": (lk, la, rk, ra),
                                   "foot": (la, lt, ra, rt)}.items():
        out[name] = segment_distance(points[:, i0], points[:, i1], points[:, j0], points[:, j1]) - 2 * r[name]
    return out


def clearances(points: np.ndarray, body: BodyPoints, height: float | None = None) -> Clearances:
    """The least clearance of each judged pair over a (F, P, 3) loop (cm)."""
    curves = clearance_curves(points, body, height)
    return Clearances(**{k: float(v.min()) for k, v in curves.items()})
