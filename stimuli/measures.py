"""What a person could walk: measures of a shipped clip, taken from its points alone.

These are the set's independent checks. They read only the figure points a participant sees (cm,
+Y up, facing +Z, walking in place, a loop) and share no rule with the synthesis or the clean-up
that made them: joint angles from the positions (not the rotations the limits act on), gait events
from the feet's travel relative to the pelvis (not the clean-up's height rule for contact), the belt
speed from stride and cycle (not from the feet's own speed), angular speeds of the bones' directions
(not of the joints' rotations).

- Knee and elbow flexion (degrees): the 3-D angle between the two bones, signed by which way the
  joint bends, judged by the pelvis's axes (hip to hip, and forward): a knee bends its shank back, an
  elbow its forearm forward, across or away from the body; negative is extension past straight (a
  shank or forearm swung the other way), a forearm folded back onto the upper arm near -180.
- Bone angular speed (degrees per second): how fast each bone's direction turns, frame to frame.
- Knee and elbow angle speed (degrees per second): how fast the angle between the two bones opens or
  closes, frame to frame (the unsigned angle, so passing straight is no jump).
- Gait events (Zeni et al. 2008, heel and toe): a foot strikes where its ankle is farthest ahead of
  the pelvis and leaves the floor where its toes are farthest behind; a cycle is a left strike to the
  next, and it must hold exactly one right strike (the walk alternates its feet).
- Belt speed (cm/s): the feet's backward speed in the middle of their stances; stride = belt speed
  times the cycle.
- Stance slide (cm per stance): in the overground frame (belt speed added back), how far the flat
  foot (the midpoint of ankle and toes) moves over the floor in the middle half of its stance, where a
  planted foot stands still (rolling onto the heel and off the toes lies outside it), while it is on
  the floor (ankle or toes within DOWN_CM of their lowest: where an exaggerated push-off goes on
  after the foot has left the floor, its gait events come late).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from synthesis.peaks import find_peaks


@dataclass(frozen=True)
class Limb:
    """Point indices of a three-point limb: root end, middle joint, far end (hip, knee, ankle;
    shoulder, elbow, hand)."""

    top: int
    joint: int
    end: int


def flexion(points: np.ndarray, limb: Limb, extension: np.ndarray, sideways: np.ndarray | None = None) -> np.ndarray:
    """(F,) signed flexion of a limb's middle joint in degrees.

    points: (F, P, 3). The size is the angle between the two bones (0: straight). The sign comes
    from the axis the far bone turns about (the normal of the two bones): - where that axis points
    along `extension` (F, 3) more than along `sideways` (F, 3), either way, + otherwise. A knee
    extends about -lateral (its shank swings forward past straight); an elbow about +lateral (its
    forearm swings back past straight) and bends forward (about -lateral) or across or away from the
    body (about the front-back axis), which is flexion too.
    """
    upper = points[:, limb.joint] - points[:, limb.top]
    lower = points[:, limb.end] - points[:, limb.joint]
    cross = np.cross(upper, lower)
    size = np.degrees(np.arctan2(np.linalg.norm(cross, axis=1), np.sum(upper * lower, axis=1)))
    along = np.sum(cross * extension, axis=1)
    aside = np.abs(np.sum(cross * sideways, axis=1)) if sideways is not None else 0.0
    return np.where(along > aside, -1.0, 1.0) * size


def angle_speed(points: np.ndarray, limb: Limb, rate: float) -> float:
    """The fastest (degrees per second) a limb's middle joint opens or closes round a loop: the
    frame-to-frame change of the unsigned angle between its two bones."""
    upper = points[:, limb.joint] - points[:, limb.top]
    lower = points[:, limb.end] - points[:, limb.joint]
    size = np.degrees(np.arctan2(np.linalg.norm(np.cross(upper, lower), axis=1), np.sum(upper * lower, axis=1)))
    return float(np.abs(np.roll(size, -1) - size).max() * rate)


def body_axes(points: np.ndarray, parts) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3) unit left-right (left minus right hip) and forward axes of the pelvis, frame by frame."""
    lateral = points[:, parts.legs[0].hip] - points[:, parts.legs[1].hip]
    lateral /= np.maximum(np.linalg.norm(lateral, axis=1, keepdims=True), 1e-9)
    forward = np.cross(lateral, [0.0, 1.0, 0.0])
    forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-9)
    return lateral, forward


def bone_turns(points: np.ndarray, parents: list[int], rate: float) -> np.ndarray:
    """(F, P) how fast (degrees per second) each bone's direction turns from each frame to the next
    round the loop; the bone of point p runs from its parent to p (0 for the root and zero-length bones)."""
    out = np.zeros(points.shape[:2])
    kids = [p for p, par in enumerate(parents) if par >= 0]
    if not kids:
        return out
    bone = points[:, kids] - points[:, [parents[p] for p in kids]]
    size = np.linalg.norm(bone, axis=-1)
    ok = size.min(axis=0) > 1e-6
    unit = bone / np.maximum(size, 1e-9)[..., None]
    nxt = np.roll(unit, -1, axis=0)
    turn = np.arctan2(np.linalg.norm(np.cross(unit, nxt), axis=-1), np.sum(unit * nxt, axis=-1))
    out[:, np.array(kids)[ok]] = np.degrees(turn[:, ok]) * rate
    return out


def bone_speeds(points: np.ndarray, parents: list[int], rate: float) -> np.ndarray:
    """(P,) largest angular speed (degrees per second) of each bone's direction over a loop
    (:func:`bone_turns`)."""
    return bone_turns(points, parents, rate).max(axis=0)


def _circular_peaks(signal: np.ndarray, min_gap: int) -> np.ndarray:
    """Sub-frame maxima of a looping (F,) signal, each in [0, F)."""
    n = len(signal)
    tiled = np.concatenate([signal, signal, signal])
    peaks = find_peaks(tiled, distance=max(1, min_gap), prominence=0.3 * max(np.ptp(signal), 1e-9))
    peaks = peaks[(peaks >= n) & (peaks < 2 * n)]
    y0, y1, y2 = tiled[peaks - 1], tiled[peaks], tiled[peaks + 1]
    denom = y0 - 2 * y1 + y2
    shift = np.where(np.abs(denom) > 1e-12, 0.5 * (y0 - y2) / np.where(denom == 0, 1.0, denom), 0.0)
    return np.sort((peaks - n + np.clip(shift, -0.5, 0.5)) % n)


@dataclass(frozen=True)
class Events:
    """Gait events of a loop in fractional frames: heel strikes and toe-offs of each foot."""

    strikes: tuple[np.ndarray, np.ndarray]
    toe_offs: tuple[np.ndarray, np.ndarray]


def gait_events(points: np.ndarray, root: int, ankles: tuple[int, int], toes: tuple[int, int],
                *, rate: float) -> Events:
    """Heel strikes and toe-offs of a looping clip facing +Z (points: (F, P, 3))."""
    gap = int(0.35 * rate)  # no two strikes of one foot closer than 0.35 s (a cycle lasts 0.7 s or more)
    ahead = [points[:, a, 2] - points[:, root, 2] for a in ankles]
    behind = [points[:, root, 2] - points[:, t, 2] for t in toes]
    return Events(tuple(_circular_peaks(s, gap) for s in ahead), tuple(_circular_peaks(s, gap) for s in behind))


def alternates(events: Events, n: int) -> bool:
    """Whether the strikes alternate left, right, left, ... round the loop, with at least one each."""
    left, right = events.strikes
    if len(left) == 0 or len(left) != len(right):
        return False
    order = np.argsort(np.concatenate([left, right]))
    sides = np.concatenate([np.zeros(len(left)), np.ones(len(right))])[order]
    return bool(np.all(sides[1:] != sides[:-1]) and sides[0] != sides[-1])


def _stances(strikes: np.ndarray, toe_offs: np.ndarray, n: int) -> list[tuple[float, float]]:
    """(strike, the next toe-off after it) of each stance of one foot; the toe-off may lie past the
    loop's end (frames count on)."""
    return [(float(s), float(s + ((toe_offs - s) % n).min())) for s in strikes] if len(toe_offs) else []


def belt_speed(points: np.ndarray, ankles: tuple[int, int], toes: tuple[int, int], events: Events,
               *, rate: float) -> float:
    """The treadmill speed (cm/s) of a walk in place: the median backward speed of the ankles and
    toes over the middle half of every stance (strike to toe-off), when the foot is flat."""
    n = len(points)
    speeds = []
    for a, t, strikes, offs in zip(ankles, toes, events.strikes, events.toe_offs):
        for s, e in _stances(strikes, offs, n):
            frames = _flat(s, e, n) % n
            for p in (a, t):
                speeds.append(-(points[(frames + 1) % n, p, 2] - points[frames, p, 2]) * rate)
    return float(np.median(np.concatenate(speeds))) if speeds else float("nan")


def _flat(s: float, e: float, n: int) -> np.ndarray:
    """Frames (mod n) of the middle half of a stance from s to e, when the foot is flat."""
    return np.arange(int(np.ceil(s + 0.25 * (e - s))), int(np.floor(s + 0.75 * (e - s))) + 1)


# a foot counts as on the floor (for the slide) while its ankle or its toes lie within this (cm) of
# their own lowest height over the loop
DOWN_CM = 2.5


def stance_slide(points: np.ndarray, ankle: int, toe: int, stances: list[tuple[float, float]], *, belt: float,
                 rate: float) -> np.ndarray:
    """(stances,) how far (cm, floor plane) the flat foot moves in the middle half of each stance
    (strike, toe-off: fractional frames, the toe-off may lie past the loop's end), in the overground
    frame (belt speed cm/s added back along +Z): the path of the midpoint of ankle and toes, over the
    steps where the foot is on the floor (its ankle or toes within DOWN_CM of their lowest; a foot
    already lifted off is not sliding)."""
    n = len(points)
    down = (points[:, ankle, 1] <= points[:, ankle, 1].min() + DOWN_CM) | (points[:, toe, 1] <= points[:, toe,
        1].min() + DOWN_CM)
    out = []
    for s, e in stances:
        frames = _flat(s, e, n)
        if len(frames) < 2:
            out.append(0.0)
            continue
        xz = 0.5 * (points[frames % n][:, ankle] + points[frames % n][:, toe])[:, [0, 2]]
        xz[:, 1] += belt * frames / rate
        steps = np.hypot(*np.diff(xz, axis=0).T)
        both = down[frames[:-1] % n] & down[frames[1:] % n]
        out.append(float(steps[both].sum()))
    return np.array(out)


@dataclass(frozen=True)
class ClipMeasures:
    """One clip as a person would be judged by (units in the names; a loop of two cycles)."""

    knee_min_deg: float
    knee_max_deg: float
    elbow_min_deg: float
    elbow_max_deg: float
    knee_speed_max_deg_s: float
    elbow_speed_max_deg_s: float
    bone_speed_max_deg_s: float
    cycle_s: float
    cadence_steps_min: float
    stride_cm: float
    belt_speed_cm_s: float
    stance_slide_cm: float
    stance_slide_max_cm: float
    alternates: bool

    def as_dict(self) -> dict:
        return {k: (bool(v) if isinstance(v, (bool, np.bool_)) else round(float(v), 4))
                for k, v in asdict(self).items()}


def measure_clip(points: np.ndarray, parts, parents: list[int], rate: float) -> tuple[ClipMeasures, np.ndarray]:
    """The measures of a (F, P, 3) loop at `rate` Hz, and its (P,) bone speeds (deg/s).

    parts: a :class:`stimuli.quality.FigurePoints` (which points are hips, knees, hands, ...).
    """
    legs = [Limb(leg.hip, leg.knee, leg.ankle) for leg in parts.legs]
    arms = [Limb(arm.shoulder, arm.elbow, arm.hand) for arm in parts.arms]
    lateral, forward = body_axes(points, parts)
    knees = np.concatenate([flexion(points, limb, -lateral) for limb in legs])
    elbows = np.concatenate([flexion(points, limb, lateral, forward) for limb in arms])
    rate_of = lambda limbs: max(angle_speed(points, limb, rate) for limb in limbs)
    speeds = bone_speeds(points, parents, rate)
    ankles = tuple(leg.ankle for leg in parts.legs)
    toes = tuple(leg.toes for leg in parts.legs)
    ev = gait_events(points, parts.root, ankles, toes, rate=rate)
    n = len(points)
    ok = alternates(ev, n)
    cycles = len(ev.strikes[0])
    cycle = n / rate / cycles if cycles else float("nan")
    belt = belt_speed(points, ankles, toes, ev, rate=rate)
    stride = belt * cycle
    stances = tuple(_stances(s, o, n) for s, o in zip(ev.strikes, ev.toe_offs))
    slides = np.concatenate([stance_slide(points, a, t, st, belt=belt, rate=rate) for a, t, st in zip(ankles, toes,
                                                                                                      stances)])
    return ClipMeasures(
        knee_min_deg=float(knees.min()), knee_max_deg=float(knees.max()),
        elbow_min_deg=float(elbows.min()), elbow_max_deg=float(elbows.max()),
        knee_speed_max_deg_s=rate_of(legs), elbow_speed_max_deg_s=rate_of(arms),
        bone_speed_max_deg_s=float(speeds.max()),
        cycle_s=cycle, cadence_steps_min=120.0 / cycle if cycles else float("nan"),
        stride_cm=stride, belt_speed_cm_s=belt,
        stance_slide_cm=float(np.median(slides)) if slides.size else float("nan"),
        stance_slide_max_cm=float(slides.max()) if slides.size else float("nan"),
        alternates=ok,
    ), speeds
