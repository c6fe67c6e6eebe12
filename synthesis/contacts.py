"""Foot contacts of walks in place: how far stance feet slide, and the clean-up of synthesised ones.

A walk in place is a walk on a treadmill: during stance the foot should move backward with the
belt at a constant speed v and not otherwise. The walk's belt speed is the median backward speed
of its feet's contact points (:func:`belt_speed`). Adding v t to the forward coordinate gives the
overground walk, where a foot point touching the floor should stand still; whatever it still moves
is foot skating.

Contact: a foot touches the floor at its heel and at its toes (ball). Skeletons have no heel
joint, so the heel is a point fixed in the foot's frame (ankle to toes) that lies under the ankle
when the foot is flat (:func:`heel`). A point touches while it is within `tolerance` cm
(default 1 cm) of its own lowest height in the clip: the heel from heel strike to heel rise, the
toes from foot flat to toe-off. Between two frames a foot slides by the smaller floor-plane move of
its touching points, so neither rolling over the heel nor over the toes counts as skating. Clips are
loops (frame F-1 is followed by frame 0), so contacts may wrap around the end.

The clean-up (:func:`follow_feet`, :func:`lift_feet`) works relative to the walker's own recording:
a synthesised stance foot is made to move over the floor as the recorded one does at the same phase,
the leg swung about the hip (its knee untouched), and a foot that would sink under the floor is
lifted with two-bone IK that never bends a knee backwards (:func:`two_bone`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .gait_events import periodic_heel_strikes


@dataclass(frozen=True)
class Leg:
    """Point indices of one leg in a (F, P, 3) array: hip, knee, ankle, toes, and the points below
    the ankle that move rigidly with it (toes, toe tip)."""

    hip: int
    knee: int
    ankle: int
    toes: int
    foot: tuple[int, ...] = ()


def heel(ankle: np.ndarray, toes: np.ndarray) -> np.ndarray:
    """(F, 3) heel points of a foot from its ankle and toes (F, 3): the point that lies under the
    ankle at toe height in the frame where the ankle is lowest (foot flat), carried rigidly with
    the foot's frame (ankle-to-toes axis, the lateral axis, their normal) in every other frame."""
    along = toes - ankle
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-9)
    lateral = np.cross(along, [0.0, 1.0, 0.0])
    lateral /= np.maximum(np.linalg.norm(lateral, axis=1, keepdims=True), 1e-9)
    normal = np.cross(lateral, along)
    k = int(np.argmin(ankle[:, 1]))
    offset = np.array([ankle[k, 0], toes[k, 1], ankle[k, 2]]) - ankle[k]
    coef = offset @ along[k], offset @ normal[k], offset @ lateral[k]
    return ankle + coef[0] * along + coef[1] * normal + coef[2] * lateral


def foot_points(points: np.ndarray, leg: Leg) -> np.ndarray:
    """(F, 2, 3) the heel and toes of a leg's foot: the points that touch the floor."""
    return np.stack([heel(points[:, leg.ankle], points[:, leg.toes]), points[:, leg.toes]], axis=1)


def circular_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True in a looping boolean array; a run may wrap past the end."""
    n = len(mask)
    if not mask.any():
        return []
    if mask.all():
        return [(0, n)]
    shift = int(np.argmin(mask))  # start scanning at a False, so no run is split by the wrap
    rolled = np.roll(mask, -shift)
    edges = np.diff(np.concatenate([[0], rolled.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [((s + shift) % n, e - s) for s, e in zip(starts, ends)]


def circular_smooth_max(push: np.ndarray, half: int) -> np.ndarray:
    """A smooth curve through a looping (F,) push that is never below it: a moving maximum, then a
    moving average of the same width, then the larger of that and the push itself."""
    n = len(push)
    idx = (np.arange(n)[:, None] + np.arange(-half, half + 1)[None, :]) % n
    widened = push[idx].max(axis=1)
    return np.maximum(widened[idx].mean(axis=1), push)


def touching(foot: np.ndarray, tolerance: float = 1.0) -> np.ndarray:
    """(F, K) which of a foot's K points (foot: (F, K, 3)) touch the floor in each frame."""
    height = foot[..., 1]
    return height <= height.min(axis=0) + tolerance


def _steps(foot: np.ndarray, speed: float, fps: float, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame k (to k+1, looping): whether the foot touches in both frames, and its slide (cm)
    in the overground frame: the least floor-plane move among points touching in both frames."""
    touch = touching(foot, tolerance)
    both = touch & np.roll(touch, -1, axis=0)
    move = np.roll(foot, -1, axis=0) - foot
    move[..., 2] += speed / fps
    dist = np.hypot(move[..., 0], move[..., 2])
    dist = np.where(both, dist, np.inf)
    slide = dist.min(axis=1)
    return np.isfinite(slide), np.where(np.isfinite(slide), slide, 0.0)


def belt_speed(feet: list[np.ndarray], fps: float, tolerance: float = 1.0) -> float:
    """The treadmill speed (cm/s) of a walk in place: the median backward speed of the points
    touching the floor (each foot (F, K, 3)), over frames where they touch in both."""
    speeds = []
    for foot in feet:
        touch = touching(foot, tolerance)
        both = touch & np.roll(touch, -1, axis=0)
        vz = -(np.roll(foot[..., 2], -1, axis=0) - foot[..., 2]) * fps
        speeds.append(vz[both])
    speeds = np.concatenate(speeds) if speeds else np.zeros(0)
    return float(np.median(speeds)) if speeds.size else 0.0


def foot_skate(foot: np.ndarray, speed: float, fps: float, tolerance: float = 1.0) -> tuple[float, float]:
    """Mean and largest slide (cm) of a foot (F, K, 3) per contact, in the overground frame."""
    contact, slide = _steps(foot, speed, fps, tolerance)
    runs = [slide[(start + np.arange(length)) % len(slide)].sum() for start, length in circular_runs(contact)]
    if not runs:
        return 0.0, 0.0
    return float(np.mean(runs)), float(np.max(runs))


def two_bone(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray, upper: float, lower: float,
             bend: np.ndarray | None = None, longest: np.ndarray | None = None,
             keep_length: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Knee (F, 3) and the ankle it reaches (F, 3), for a two-bone limb (hip, knee, ankle: (F, 3)
    each) aimed at target (F, 3) with fixed bone lengths.

    The limb is swung about the hip, whole, until it points at the target (the least rotation), so
    its knee keeps the side it bends to; and it is bent more or straightened in its own plane to reach
    the target's distance, at most `longest` (F,) cm from the hip, as far as its knee lies the way
    `bend` (F, 3) points from the hip-ankle line (forward, for a knee: flexed): in full from a
    centimetre on, not at all for a limb that is straight or extended past straight (bending that
    would bend it further the wrong way), smoothly in between. bend None: every limb in full.
    keep_length: only swing, every limb keeping its knee angle.
    """
    leg, aim = ankle - hip, target - hip
    own = np.linalg.norm(leg, axis=1, keepdims=True)
    a = leg / np.maximum(own, 1e-9)
    b = aim / np.maximum(np.linalg.norm(aim, axis=1, keepdims=True), 1e-9)
    cross = np.cross(a, b)
    angle = np.arctan2(np.linalg.norm(cross, axis=1), np.sum(a * b, axis=1))
    swing = Rotation.from_rotvec(cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-12) * angle[:, None])
    along = np.sum((knee - hip) * a, axis=1, keepdims=True)
    off = (knee - hip) - along * a  # the knee's offset from the hip-ankle line
    # how freely the length may change: fully once the knee lies a centimetre the flexing way, not at
    # all when it is straight or past it, in between smoothly
    free = np.ones_like(own) if bend is None else np.clip(np.sum(off * bend, axis=1, keepdims=True) /
                                                         np.maximum(np.linalg.norm(bend, axis=1, keepdims=True), 1e-9),
                                                         0.0, 1.0)
    cap = np.full_like(own, upper + lower - 1e-6)
    if longest is not None:
        cap = np.minimum(cap, np.asarray(longest, dtype=float).reshape(-1, 1))
    size = np.clip(np.linalg.norm(aim, axis=1, keepdims=True), abs(upper - lower) + 1e-6,
                   np.maximum(cap, abs(upper - lower) + 1e-6))
    dist = own if keep_length else own + free * (size - own)
    side = swing.apply(off) / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-9)
    cos_a = np.clip((upper ** 2 + dist ** 2 - lower ** 2) / (2 * upper * dist), -1, 1)
    new_knee = hip + upper * (cos_a * b + np.sqrt(1 - cos_a ** 2) * side)
    return new_knee, hip + dist * b


DOWN_FACTOR = 3.0


def loop_strikes(points: np.ndarray, root: int, ankles: tuple[int, int], fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Heel strikes of a closed loop (frame F - 1 followed by frame 0): fractional frames, sorted,
    and their sides (0 left, 1 right)."""
    ev = periodic_heel_strikes(np.concatenate([points, points[:1]]), root, ankles, fps)
    frames = np.concatenate([ev.left, ev.right])
    sides = np.concatenate([np.zeros(len(ev.left), int), np.ones(len(ev.right), int)])
    order = np.argsort(frames)
    return frames[order], sides[order]


def phase_map(strikes: tuple[np.ndarray, np.ndarray], ref_strikes: tuple[np.ndarray, np.ndarray], n: int,
              n_ref: int) -> np.ndarray:
    """(n,) the fractional frame of a reference loop (n_ref frames) matched to each frame of a loop
    (n frames): piecewise linear between matching heel strikes (each strike matched with the
    reference's strike of the same foot nearest in phase), or in proportion to the loops where
    their strikes do not match one to one."""
    frames = np.arange(n, dtype=float)
    (at, side), (ref_at, ref_side) = strikes, ref_strikes
    if len(at) == 0 or len(at) != len(ref_at) or sorted(side) != sorted(ref_side):
        return frames * n_ref / n
    match = []
    for a, sd in zip(at, side):
        gap = np.abs(((ref_at / n_ref - a / n) + 0.5) % 1.0 - 0.5) + 2.0 * (ref_side != sd)
        match.append(int(np.argmin(gap)))
    if len(set(match)) != len(match):
        return frames * n_ref / n
    ref = ref_at[match]
    ref = ref[0] + np.concatenate([[0.0], np.cumsum(np.diff(ref) % n_ref)])  # increasing round the loop
    if ref[-1] - ref[0] >= n_ref:
        return frames * n_ref / n
    xp = np.concatenate([at - n, at, at + n])
    fp = np.concatenate([ref - n_ref, ref, ref + n_ref])
    return np.interp(frames, xp, fp) % n_ref


def follow_feet(points: np.ndarray, reference: np.ndarray, legs: list[Leg], root: int, speed: float,
                ref_speed: float, fps: float, tolerance: float = 1.0, blend_s: float = 0.15, deadband: float = 0.5,
                most: float = 3.0) -> np.ndarray:
    """Stance feet of a synthesised loop made to move over the floor as the walker's own do; returns
    new (F, P, 3) points.

    reference: (G, P, 3) the walker's recorded loop at the same rate `fps`; speed, ref_speed: the two
    loops' belt speeds (cm/s, for the overground frame). Each frame of the loop is matched to a phase
    of the recording (between heel strikes, :func:`phase_map`). Where the recording's foot touches
    the floor at that phase (a heel or toe point within `tolerance` cm of its lowest) and the loop's
    foot is down too (within DOWN_FACTOR times that), the loop's touching point is moved so that, over the floor, it travels from the
    contact's start as the recording's does: a foot the walker plants stays planted, a roll it makes
    is kept. Differences within `deadband` cm are left alone (corrections grow from there), so a loop
    that already moves as the recording does is returned exactly as it was; a correction approaches
    `most` cm smoothly and never exceeds it, fades in and out over `blend_s` seconds at a contact's
    ends and is eased over 50 ms either way. The leg is swung about the hip to follow, its knee angle
    kept: the clean-up never bends or straightens a knee.
    """
    out = points.copy()
    n, g = len(points), len(reference)
    blend = max(1, int(round(blend_s * fps)))
    ankles = tuple(leg.ankle for leg in legs)
    phase = phase_map(loop_strikes(points, root, ankles, fps), loop_strikes(reference, root, ankles, fps), n, g)
    lo = np.floor(phase).astype(int) % g
    w = (phase - np.floor(phase))[:, None]
    for k, leg in enumerate(legs):
        foot, ref_foot = foot_points(points, leg), foot_points(reference, leg)
        ref_touch = touching(ref_foot, tolerance)
        # the loop's own foot may ride higher in its stance than at its lowest (an exaggerated bob), not in swing
        contact = ref_touch[lo].any(axis=1) & touching(foot, DOWN_FACTOR * tolerance).any(axis=1)
        # the point followed: the recording's first touching one (heel before toes) at that phase
        which = np.where(ref_touch[lo].any(axis=1), np.argmax(ref_touch[lo], axis=1), 0)
        ref_at = lambda f, p: (ref_foot[lo[f % n], p] * (1 - w[f % n]) + ref_foot[(lo[f % n] + 1) % g, p] * w[f % n])
        offset, weight = np.zeros((n, 2)), np.zeros(n)
        for start, length in circular_runs(contact):
            frames = np.arange(start - blend, start + length + blend)
            a, b, p = frames[:-1], frames[1:], which[frames[:-1] % n]
            # each step over the floor, by the same point at both of its ends
            step = (foot[b % n, p] - foot[a % n, p])[:, [0, 2]] + [0.0, speed / fps]
            ref_step = (ref_at(b, p) - ref_at(a, p))[:, [0, 2]]
            ref_step[:, 1] += ref_speed * ((phase[b % n] - phase[a % n]) % g) / fps
            diff = np.concatenate([[[0.0, 0.0]], np.cumsum(ref_step - step, axis=0)])
            diff -= diff[blend]
            size = np.linalg.norm(diff, axis=1, keepdims=True)
            past = np.maximum(size - deadband, 0.0)
            diff *= most * np.tanh(past / most) / np.maximum(size, 1e-12)
            ramp = np.ones(len(frames))
            r = np.arange(1, blend + 1) / (blend + 1)
            ramp[:blend], ramp[len(frames) - blend:] = r, r[::-1]
            idx = frames % n
            take = ramp > weight[idx]
            offset[idx[take]] = diff[take] * ramp[take, None]
            weight[idx[take]] = ramp[take]
        # a correction that changes from frame to frame as the two feet's steps differ, eased over
        # 50 ms either way so the leg does not jerk
        half = max(1, int(round(0.05 * fps)))
        idx = (np.arange(n)[:, None] + np.arange(-half, half + 1)[None, :]) % n
        for _ in range(2):
            offset = offset[idx].mean(axis=1)
        moved = np.flatnonzero(np.any(offset != 0, axis=1))
        if not len(moved):
            continue
        hip, knee, ankle = (points[moved, j] for j in (leg.hip, leg.knee, leg.ankle))
        target = ankle.copy()
        target[:, [0, 2]] += offset[moved]
        upper = float(np.linalg.norm(points[:, leg.knee] - points[:, leg.hip], axis=1).mean())
        lower = float(np.linalg.norm(points[:, leg.ankle] - points[:, leg.knee], axis=1).mean())
        new_knee, new_ankle = two_bone(hip, knee, ankle, target, upper, lower, keep_length=True)
        out[moved, leg.knee] = new_knee
        out[moved, leg.ankle] = new_ankle
        for p in leg.foot:
            out[moved, p] = points[moved, p] + new_ankle - ankle
    return out


def lift_feet(points: np.ndarray, legs: list[Leg], floor: float, smooth: int = 3) -> np.ndarray:
    """New (F, P, 3) points of a looping clip in which no foot point (heel, ankle, toes and the
    points below the ankle) goes below `floor` (cm): a foot that would is lifted by the shortfall,
    smoothed over neighbouring frames, with two-bone leg IK (knees bend forward). Frames where no
    foot is below are unchanged."""
    out = points.copy()
    n = points.shape[0]
    lateral = points[:, legs[0].hip] - points[:, legs[1].hip] if len(legs) == 2 else np.tile([1.0, 0, 0], (n, 1))
    forward = np.cross(lateral, [0.0, 1.0, 0.0])
    for leg in legs:
        feet = np.concatenate([foot_points(points, leg), points[:, [leg.ankle, *leg.foot]]], axis=1)
        short = np.maximum(floor - feet[..., 1].min(axis=1), 0.0)
        if not short.any():
            continue
        lift = circular_smooth_max(short, smooth)
        moved = np.flatnonzero(lift > 0)
        hip, knee, ankle = (points[moved, j] for j in (leg.hip, leg.knee, leg.ankle))
        target = ankle + lift[moved, None] * [0.0, 1.0, 0.0]
        upper = float(np.linalg.norm(points[:, leg.knee] - points[:, leg.hip], axis=1).mean())
        lower = float(np.linalg.norm(points[:, leg.ankle] - points[:, leg.knee], axis=1).mean())
        new_knee, new_ankle = two_bone(hip, knee, ankle, target, upper, lower, forward[moved])
        out[moved, leg.knee] = new_knee
        out[moved, leg.ankle] = new_ankle
        for p in leg.foot:
            out[moved, p] = points[moved, p] + new_ankle - ankle
    return out
