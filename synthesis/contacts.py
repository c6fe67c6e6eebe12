"""Foot contacts of walks in place: how far stance feet slide, and a leg-IK clean-up that pins them.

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
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


def two_bone(hip: np.ndarray, knee: np.ndarray, target: np.ndarray, upper: float, lower: float) -> np.ndarray:
    """Knee positions (F, 3) that put the ankle at target with fixed bone lengths, keeping each
    frame's knee in the plane of hip, target and the original knee (the pole)."""
    axis = target - hip
    dist = np.clip(np.linalg.norm(axis, axis=1, keepdims=True), abs(upper - lower) + 1e-6, upper + lower - 1e-6)
    u = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-9)
    pole = knee - hip
    pole = pole - np.sum(pole * u, axis=1, keepdims=True) * u
    pole /= np.maximum(np.linalg.norm(pole, axis=1, keepdims=True), 1e-9)
    cos_a = np.clip((upper ** 2 + dist ** 2 - lower ** 2) / (2 * upper * dist), -1, 1)
    return hip + upper * (cos_a * u + np.sqrt(1 - cos_a ** 2) * pole)


def pin_feet(points: np.ndarray, legs: list[Leg], speed: float, fps: float, tolerance: float = 1.0,
             blend: int = 4) -> np.ndarray:
    """Pin touching feet to the treadmill belt with two-bone leg IK; returns new (F, P, 3) points.

    During each contact (frames where any of the leg's touching points touches) the foot is moved
    so that its touching point follows the belt exactly: its overground floor position is held at
    the contact's start. Heights are kept. The correction fades in and out over `blend` frames
    either side. Thigh and shank keep their lengths; the points below the ankle move with it.
    """
    out = points.copy()
    n = points.shape[0]
    for leg in legs:
        foot = foot_points(points, leg)
        touch = touching(foot, tolerance)
        offset = np.zeros((n, 2))
        weight = np.zeros(n)
        for start, length in circular_runs(touch.any(axis=1)):
            frames = np.arange(start - blend, start + length + blend)
            idx = frames % n
            # the point followed in each frame: the first touching one (heel before toes)
            which = np.where(touch[idx].any(axis=1), np.argmax(touch[idx], axis=1), 0)
            xz = foot[idx, which][:, [0, 2]]
            xz[:, 1] += speed * frames / fps
            # where the followed point should be: held at the start; where the followed point changes
            # (heel to toes) the target jumps with it, so the correction stays continuous
            jumps = np.zeros_like(xz)
            handover = np.flatnonzero(which[1:] != which[:-1]) + 1
            handover = handover[handover > blend]
            jumps[handover] = xz[handover] - xz[handover - 1]
            want = xz[blend] + np.cumsum(jumps, axis=0)
            w = np.ones(len(frames))
            ramp = np.arange(1, blend + 1) / (blend + 1)
            w[:blend], w[len(frames) - blend:] = ramp, ramp[::-1]
            take = w > weight[idx]
            offset[idx[take]] = (want[take] - xz[take]) * w[take, None]
            weight[idx[take]] = w[take]
        ankle = points[:, leg.ankle]
        target = ankle.copy()
        target[:, [0, 2]] += offset
        upper = float(np.linalg.norm(points[:, leg.knee] - points[:, leg.hip], axis=1).mean())
        lower = float(np.linalg.norm(points[:, leg.ankle] - points[:, leg.knee], axis=1).mean())
        knee = two_bone(points[:, leg.hip], points[:, leg.knee], target, upper, lower)
        reach = target - knee
        new_ankle = knee + lower * reach / np.maximum(np.linalg.norm(reach, axis=1, keepdims=True), 1e-9)
        delta = new_ankle - ankle
        out[:, leg.knee] = knee
        out[:, leg.ankle] = new_ankle
        for p in leg.foot:
            out[:, p] = points[:, p] + delta
    return out
