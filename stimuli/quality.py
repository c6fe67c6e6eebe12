"""Quality figures of one stimulus: foot skating, the floor, hands passing through the torso."""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from synthesis.clearance import spine_distance
from synthesis.contacts import belt_speed, foot_points, foot_skate

# a hand closer than this to the spine line (body root to neck) is inside the torso
TORSO_RADIUS_CM = 10.0


@dataclass(frozen=True)
class FigurePoints:
    """Which points of a figure array play which part (indices into the point axis)."""

    root: int
    neck: int
    hands: tuple[int, int]
    legs: tuple  # (synthesis.contacts.Leg, Leg)
    arms: tuple = ()  # (synthesis.clearance.Arm, Arm)
    spine: tuple = ()  # the body root, spine, chest and neck


@dataclass(frozen=True)
class Quality:
    """belt_speed_cm_s: the walk's treadmill speed; foot_skate_cm / foot_skate_max_cm: mean /
    largest slide of a stance foot per contact (cm, overground frame at that speed); lowest_cm: the lowest point's
    height over the floor (negative: below it);
    below_floor_frames: frames with any point below the floor (more than 0.5 cm); hand_torso_cm:
    the least distance of a hand from the spine line (hips to neck); hand_in_torso_frames: frames
    with a hand closer than the torso radius; loop_jump_cm: mean point distance between the clip's
    end and its start before the loop was closed."""

    belt_speed_cm_s: float
    foot_skate_cm: float
    foot_skate_max_cm: float
    lowest_cm: float
    below_floor_frames: int
    hand_torso_cm: float
    hand_in_torso_frames: int
    loop_jump_cm: float

    def as_dict(self) -> dict:
        return {k: round(float(v), 4) if isinstance(v, float) else int(v) for k, v in asdict(self).items()}


def measure(points: np.ndarray, parts: FigurePoints, rate: float, floor: float, *, loop_jump: float,
            torso_radius: float = TORSO_RADIUS_CM, contact_tolerance: float = 1.0) -> Quality:
    """Quality of a (F, P, 3) clip in cm at `rate` Hz walking in place.

    floor: the floor height (cm) the walks were recorded on; torso_radius: cm around the spine line.
    """
    feet = [foot_points(points, leg) for leg in parts.legs]
    speed = belt_speed(feet, rate, contact_tolerance)
    skates = [foot_skate(f, speed, rate, contact_tolerance) for f in feet]
    heights = points[..., 1].min(axis=1) - floor
    hand = np.stack([spine_distance(points[:, h], points[:, parts.root], points[:, parts.neck])[0]
                     for h in parts.hands])
    return Quality(
        belt_speed_cm_s=speed,
        foot_skate_cm=float(np.mean([s[0] for s in skates])),
        foot_skate_max_cm=float(max(s[1] for s in skates)),
        lowest_cm=float(heights.min()),
        below_floor_frames=int(np.sum(heights < -0.5)),
        hand_torso_cm=float(hand.min()),
        hand_in_torso_frames=int(np.sum(hand.min(axis=0) < torso_radius)),
        loop_jump_cm=float(loop_jump),
    )
