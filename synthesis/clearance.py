"""Arms kept out of the torso: exaggerated arm swing can carry a hand into the body, one of the
failures the paper names. A hand closer to the spine line (body root to neck) than the torso radius
is pushed out until it lies at the radius (along one direction for each stretch of frames it is
inside, the way out it needs there on average), with two-bone arm IK (upper arm and forearm keep
their lengths, the elbow stays in its own plane and never bends backwards), the push smoothed over
neighbouring frames.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import circular_runs, circular_smooth_max, two_bone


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


def clear_torso(points: np.ndarray, arms: list[Arm], root: int, neck: int, radius: float = 10.0,
                smooth: int = 3, passes: int = 10) -> np.ndarray:
    """New (F, P, 3) points of a looping clip in which no hand comes closer than `radius` (cm) to
    the spine line. Frames where no hand is inside are unchanged. An arm that cannot bend to get
    there (its elbow straight) is swung, which may fall short: the push is repeated on the result,
    up to `passes` times."""
    out = points
    for _ in range(passes):
        out, done = _clear_once(out, arms, root, neck, radius, smooth)
        if done:
            break
    return out


def _clear_once(points: np.ndarray, arms: list[Arm], root: int, neck: int, radius: float,
                smooth: int) -> tuple[np.ndarray, bool]:
    """One push of :func:`clear_torso`, and whether no hand was inside."""
    out = points.copy()
    done = True
    for arm in arms:
        hand = points[:, arm.hand]
        dist, nearest = spine_distance(hand, points[:, root], points[:, neck])
        # pushed to 0.1 cm past the radius, so the float32 files still measure outside it; within 0.05 of
        # it a hand counts as out, so a pushed hand is not pushed again
        push = np.maximum(radius + 0.1 - dist, 0.0) * (dist < radius + 0.05)
        if not push.any():
            continue
        done = False
        # out along one direction for each stretch of frames the hand is inside: the way out it needs on
        # average there (horizontal), so a hand swinging past the body is not pushed along a turning direction
        away = hand - nearest
        flat = away.copy()
        flat[:, 1] = 0.0
        direction = np.zeros_like(away)
        for start, length in circular_runs(circular_smooth_max(push, smooth) > 0):
            idx = (start + np.arange(length)) % len(push)
            mean = (flat[idx] * push[idx, None]).sum(axis=0)
            if np.linalg.norm(mean) < 1e-9:  # a hand on the line itself: out to its shoulder's side
                mean = (points[idx, arm.shoulder] - nearest[idx]).sum(axis=0) * [1.0, 0.0, 1.0]
            direction[idx] = mean / max(np.linalg.norm(mean), 1e-9)
        # as far along it as puts the hand at the radius
        along = np.sum(away * direction, axis=1)
        across = np.linalg.norm(away - along[:, None] * direction, axis=1)
        need = np.sqrt(np.maximum((radius + 0.1) ** 2 - np.minimum(across, radius + 0.1) ** 2, 0.0)) - along
        push = circular_smooth_max(np.where(push > 0, np.maximum(need, 0.0), 0.0), smooth)
        moved = push > 0
        target = hand + push[:, None] * direction
        shoulder, elbow = points[:, arm.shoulder], points[:, arm.elbow]
        upper = float(np.linalg.norm(elbow - shoulder, axis=1).mean())
        lower = float(np.linalg.norm(hand - elbow, axis=1).mean())
        # a flexed elbow lies behind the shoulder-hand line (the forearm swings forward, the figure faces +Z):
        # the side it must bend to where it is straight or over-straight
        behind = np.tile([0.0, 0.0, -1.0], (len(hand), 1))
        new_elbow, new_hand = two_bone(shoulder, elbow, hand, target, upper, lower, behind)
        delta = new_hand - hand
        out[moved, arm.elbow] = new_elbow[moved]
        out[moved, arm.hand] = new_hand[moved]
        for p in arm.below:
            out[moved, p] = points[moved, p] + delta[moved]
    return out, done
