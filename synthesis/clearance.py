"""Limbs kept out of the body: exaggerated arm swing can carry an arm into the torso, and an
exaggerated gait can swing one leg through the other, the failures the paper names for large m.

The rule here is distances of points to lines: along each arm (the upper arm half and three quarters
down, the elbow, the forearm a quarter, half and three quarters down, the wrist, the hand's tip) to
the trunk's lines (the spine through the body root, spine, chest and neck joints, and the pelvis from
one hip joint to the other), and between the legs (each of one leg's knee, shank a quarter, half and three quarters
down, ankle, foot middle and toes, and each of the other's). Each point has its own least
distance, the one the walker's recording (or the recorded walkers) come to. Where a point comes
nearer, the whole limb is turned out about its top joint (the arm at the shoulder, the leg at the
hip) about the body's forward axis: an abduction, by the least angle that clears every point of the
limb, changing no faster than TURN_DEG_S (so the turn adds little to how fast the limb's bones turn). The limb keeps
its shape (elbow or knee angle) and its swing forward and back; only a leg off the floor is turned (a foot on it stays
planted).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

ARM_POINTS = ("upper_arm_half", "upper_arm_three_quarters", "elbow", "forearm_quarter", "forearm_half",
              "forearm_three_quarters", "wrist", "tip")
LEG_POINTS = ("knee", "shank_quarter", "shank_half", "shank_three_quarters", "ankle", "mid-foot", "toes")
_MOST_DEG = 60.0
# how fast (deg/s) a limb's turn out may change: square to the limb's own swing, so it adds little to
# how fast its bones turn (60 to a thigh swinging at 300 deg/s makes 306)
TURN_DEG_S = 60.0
_STEP_DEG = 0.5


@dataclass(frozen=True)
class Arm:
    """Point indices of one arm in a (F, P, 3) array: shoulder, elbow, hand (wrist), and the points
    below the hand that move rigidly with it (the first, where there is one, is its tip)."""

    shoulder: int
    elbow: int
    hand: int
    below: tuple[int, ...] = ()


def spine_line_distance(point: np.ndarray, spine: np.ndarray) -> np.ndarray:
    """Distance (...) of points (..., 3) from the polyline through `spine` (..., S, 3) (the body root,
    spine, chest and neck joints), each frame's own."""
    return np.min([spine_distance(point, spine[..., k, :], spine[..., k + 1, :])[0]
                   for k in range(spine.shape[-2] - 1)],
                  axis=0)


def spine_distance(point: np.ndarray, root: np.ndarray, neck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (...) of points (..., 3) from the spine segment root-neck (..., 3), and the nearest
    points on it (..., 3)."""
    axis = neck - root
    t = np.clip(np.sum((point - root) * axis, axis=-1) / np.maximum(np.sum(axis * axis, axis=-1), 1e-9), 0, 1)
    nearest = root + t[..., None] * axis
    return np.linalg.norm(point - nearest, axis=-1), nearest


def arm_points(points: np.ndarray, arm: Arm) -> np.ndarray:
    """(F, 8, 3) the ARM_POINTS of an arm (the tip is the wrist where the hand has no tip)."""
    s, e, w = points[:, arm.shoulder], points[:, arm.elbow], points[:, arm.hand]
    tip = points[:, arm.below[0]] if arm.below else w
    return np.stack([s + 0.5 * (e - s), s + 0.75 * (e - s), e, e + 0.25 * (w - e), e + 0.5 * (w - e),
                     e + 0.75 * (w - e), w, tip], axis=1)


def arm_distances(points: np.ndarray, arm: Arm, spine: list[int], hips: tuple[int, int]) -> np.ndarray:
    """(F, 8) each of the ARM_POINTS' distance (cm) from the trunk's lines (`spine`: the body root,
    spine, chest and neck points; `hips`: the hip joints)."""
    return trunk_distance(arm_points(points, arm), points[:, None, spine], points[:, None, list(hips)])


def trunk_distance(point: np.ndarray, spine: np.ndarray, hips: np.ndarray) -> np.ndarray:
    """Distance (...) of points (..., 3) from the spine polyline (..., S, 3) and the pelvis line between
    the hips (..., 2, 3), the nearer of the two."""
    return np.minimum(spine_line_distance(point, spine), spine_distance(point, hips[..., 0, :], hips[..., 1, :])[0])


def leg_points(points: np.ndarray, leg) -> np.ndarray:
    """(F, 7, 3) the LEG_POINTS of a leg (a synthesis.contacts.Leg)."""
    k, a, t = points[:, leg.knee], points[:, leg.ankle], points[:, leg.toes]
    return np.stack([k, k + 0.25 * (a - k), 0.5 * (k + a), k + 0.75 * (a - k), a, 0.5 * (a + t), t], axis=1)


def leg_distances(points: np.ndarray, legs) -> np.ndarray:
    """(F, 7, 7) the distance (cm) between each of the left leg's LEG_POINTS and each of the right's."""
    a, b = (leg_points(points, leg) for leg in legs)
    return np.linalg.norm(a[:, :, None] - b[:, None, :], axis=-1)


def _turns(points: np.ndarray, top: np.ndarray, forward: np.ndarray, sign: float, *, angles: np.ndarray) -> np.ndarray:
    """(F, K, Q, 3) points (F, Q, 3) turned about the forward axis (F, 3) through `top` (F, 3) by each
    of `angles` (K,) degrees, the way `sign` says (+1 for the figure's left side)."""
    f, k = len(points), len(angles)
    rot = Rotation.from_rotvec((np.radians(sign * angles)[None, :, None] * forward[:, None, :]).reshape(-1, 3))
    rel = np.broadcast_to((points - top[:, None])[:, None], (f, k) + points.shape[1:])
    mats = rot.as_matrix().reshape(f, k, 3, 3)
    return np.einsum("fkij,fkqj->fkqi", mats, rel) + top[:, None, None]


def _body_axes(points: np.ndarray, hips: tuple[int, int]) -> np.ndarray:
    """(F, 3) the pelvis's forward axis (left minus right hip, crossed with up)."""
    lateral = points[:, hips[0]] - points[:, hips[1]]
    forward = np.cross(lateral, [0.0, 1.0, 0.0])
    return forward / np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-9)


def _turn_limb(points: np.ndarray, top: int, chain: list[int], angle: np.ndarray, *, forward: np.ndarray,
               sign: float) -> np.ndarray:
    """The points with `chain` turned about the forward axis through `top` by `angle` (F,) degrees."""
    out = points.copy()
    moved = np.flatnonzero(angle > 1e-6)
    if not len(moved):
        return out
    rot = Rotation.from_rotvec(np.radians(sign * angle[moved])[:, None] * forward[moved])
    for p in chain:
        out[moved, p] = rot.apply(points[moved, p] - points[moved, top]) + points[moved, top]
    return out


def _needed(dist_at, n: int, least: np.ndarray, chunk: int = 16) -> np.ndarray:
    """(n,) for each of n frames the least angle of the grid (0 to _MOST_DEG by _STEP_DEG degrees) at
    which every point is at least `least` (Q,) away, the grid's largest where none is;
    dist_at(frames (k,), angles (A,)) -> (k, A, Q) the points' distances turned by those angles. A
    chunk of angles at a time, for the frames still too near: most need a few degrees, so most of the
    grid is never computed, and the first clear angle is the one the whole grid gives."""
    angles = np.arange(0.0, _MOST_DEG + _STEP_DEG / 2, _STEP_DEG)
    need = np.full(n, angles[-1])
    todo = np.arange(n)
    for start in range(0, len(angles), chunk):
        if not len(todo):
            break
        grid = angles[start:start + chunk]
        ok = np.all(dist_at(todo, grid) >= least[None, None, :], axis=2)  # (k, A)
        hit = ok.any(axis=1)
        need[todo[hit]] = grid[np.argmax(ok[hit], axis=1)]
        todo = todo[~hit]
    return need


def clear_arms(points: np.ndarray, arms: list[Arm], spine: list[int], hips: tuple[int, int], *, least: np.ndarray,
               rate: float) -> np.ndarray:
    """New (F, P, 3) points of a looping clip in which no arm point (ARM_POINTS) comes nearer the trunk's
    lines (:func:`trunk_distance`; `spine`: the body root, spine, chest and neck points, `hips`: the
    hip joints) than `least` (8,) cm (per point, each arm):
    the arm turned out at the shoulder by the least angle that clears it, changing by at most
    TURN_DEG_S (`rate`: the loop's frames per second). Frames where every arm point is clear and no
    turn is coming or going are unchanged."""
    out = points
    forward = _body_axes(points, hips)
    least = np.asarray(least, dtype=float)
    for arm, sign in zip(arms, (1.0, -1.0)):
        unturned = arm_distances(out, arm, spine, hips)
        if np.all(unturned >= least - 1e-6):
            continue
        near = np.flatnonzero(np.any(unturned < least, axis=1))
        # the angle grid only where a point is too near unturned: elsewhere the least angle is 0
        sub = out[near]
        own, fwd = arm_points(sub, arm), forward[near]

        def dist_at(k: np.ndarray, angles: np.ndarray, sub=sub, own=own, *, fwd=fwd, arm=arm, sign=sign) -> np.ndarray:
            turned = _turns(own[k], sub[k, arm.shoulder], fwd[k], sign, angles=angles)
            return trunk_distance(turned, sub[k][:, None, None, spine], sub[k][:, None, None, list(hips)])
        need = np.zeros(len(out))
        need[near] = _needed(dist_at, len(near), least)
        need = _cone(need, TURN_DEG_S / rate)
        out = _turn_limb(out, arm.shoulder, [arm.elbow, arm.hand, *arm.below], need, forward=forward, sign=sign)
    return out


def clear_legs(points: np.ndarray, legs, least: np.ndarray, airborne: np.ndarray, *, rate: float) -> np.ndarray:
    """New (F, P, 3) points of a loop at `rate` Hz in which each of the legs' LEG_POINTS is at least
    `least` (7, 7: left point by right point) cm from each of the other leg's where a leg is off the floor (airborne
    (F, 2), left and right): that leg turned out at the hip by the least angle that clears them, changing by at most
    TURN_DEG_S while the leg is in the air (:func:`_cone`); a turn still needed as the foot comes down is kept,
    unchanged, while the foot stands (the foot lands that much wider and stays planted there) and eased away in the
    next swing."""
    hips = (legs[0].hip, legs[1].hip)
    forward = _body_axes(points, hips)
    if np.all(leg_distances(points, legs) >= least - 1e-6):
        return points
    out = points
    step = TURN_DEG_S / rate
    for k, (leg, other, sign) in enumerate(zip(legs, legs[::-1], (1.0, -1.0))):
        air = np.flatnonzero(airborne[:, k])
        if not len(air):
            continue
        mine, theirs = leg_points(out, leg)[air], leg_points(out, other)[air]
        hip, fwd = out[air, leg.hip], forward[air]

        def dist_at(f: np.ndarray, angles: np.ndarray, mine=mine, theirs=theirs, *, hip=hip, fwd=fwd, sign=sign):
            turned = _turns(mine[f], hip[f], fwd[f], sign, angles=angles)  # (A, K, 7, 3)
            dist = np.linalg.norm(turned[:, :, :, None] - theirs[f][:, None, None], axis=-1)  # (A, K, 7, 7)
            return dist.reshape(len(f), len(angles), -1)
        pairs = np.asarray(least, dtype=float) if k == 0 else np.asarray(least, dtype=float).T
        need = _needed(dist_at, len(air), pairs.ravel())
        if not need.any():
            continue
        # the turn changes only in the air: the airborne frames one after the other, round the loop
        in_air = _cone(need, step)
        angle = in_air[np.searchsorted(air, np.arange(len(points)), side="right") - 1]  # a stance holds the last
        out = _turn_limb(out, leg.hip, [leg.knee, leg.ankle, *leg.foot], angle, forward=forward, sign=sign)
    return out


def _cone(need: np.ndarray, step: float) -> np.ndarray:
    """(F,) the least looping curve at least `need` (F,) that changes by at most `step` from one
    frame to the next: at each frame, the most any frame's need less `step` per frame between them
    (round the loop, the shorter way)."""
    n = len(need)
    gap = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :])
    gap = np.minimum(gap, n - gap)
    return np.max(need[None, :] - step * gap, axis=1)
