"""Arms kept out of the torso: exaggerated arm swing can carry a hand into the body, one of the
failures the paper names. A hand closer to the spine line (body root to neck) than the torso radius
is pushed straight out from the line to the radius, with two-bone arm IK (upper arm and forearm keep
their lengths, the elbow stays in its own plane), the push smoothed over neighbouring frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import two_bone


@dataclass(frozen=True)
class Arm:
    """Point indices of one arm in a (F, P, 3) array: shoulder, elbow, hand, and the points below
    the hand that move rigidly with it."""

    shoulder: int
    elbow: int
    hand: int
    below: tuple[int, ...] = ()


def spine_distance(point: np.ndarray, root: np.ndarray, neck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (F,) of points (F, 3) from the spine segment root-neck (F, 3), and the nearest
    points on it (F, 3)."""
    axis = neck - root
    t = np.clip(np.sum((point - root) * axis, axis=1) / np.maximum(np.sum(axis * axis, axis=1), 1e-9), 0, 1)
    nearest = root + t[:, None] * axis
    return np.linalg.norm(point - nearest, axis=1), nearest


def _circular_smooth_max(push: np.ndarray, half: int) -> np.ndarray:
    """A smooth curve through a looping (F,) push that is never below it: a moving maximum, then a
    moving average of the same width, then the larger of that and the push itself."""
    n = len(push)
    idx = (np.arange(n)[:, None] + np.arange(-half, half + 1)[None, :]) % n
    widened = push[idx].max(axis=1)
    return np.maximum(widened[idx].mean(axis=1), push)


def clear_torso(points: np.ndarray, arms: list[Arm], root: int, neck: int, radius: float = 10.0,
                smooth: int = 3) -> np.ndarray:
    """New (F, P, 3) points of a looping clip in which no hand comes closer than `radius` (cm) to
    the spine line. Frames where no hand is inside are unchanged."""
    out = points.copy()
    for arm in arms:
        hand = points[:, arm.hand]
        dist, nearest = spine_distance(hand, points[:, root], points[:, neck])
        # 0.1 cm past the radius, so the float32 files still measure outside it
        push = np.maximum(radius + 0.1 - dist, 0.0) * (dist < radius + 0.1)
        if not push.any():
            continue
        push = _circular_smooth_max(push, smooth)
        away = hand - nearest
        sideways = points[:, arm.shoulder] - nearest  # the way out when a hand sits on the line itself
        direction = np.where((dist > 1e-6)[:, None], away, sideways)
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-9)
        moved = push > 0
        target = hand + push[:, None] * direction
        shoulder, elbow = points[:, arm.shoulder], points[:, arm.elbow]
        upper = float(np.linalg.norm(elbow - shoulder, axis=1).mean())
        lower = float(np.linalg.norm(hand - elbow, axis=1).mean())
        new_elbow = two_bone(shoulder, elbow, target, upper, lower)
        reach = target - new_elbow
        new_hand = new_elbow + lower * reach / np.maximum(np.linalg.norm(reach, axis=1, keepdims=True), 1e-9)
        delta = new_hand - hand
        out[moved, arm.elbow] = new_elbow[moved]
        out[moved, arm.hand] = new_hand[moved]
        for p in arm.below:
            out[moved, p] = points[moved, p] + delta[moved]
    return out
