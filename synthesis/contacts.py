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

The clean-up of a synthesised walk (:func:`plant_feet`, :func:`lift_feet`) takes its contact timing
from the walker (when each heel and toe touches, exaggerated with the level as the pose is: the
gait space's :meth:`~synthesis.space.GaitSpace.contact_pattern`), not from the synthesised clip's
own heights: the body travels by what its weight-bearing feet move, so a foot alone on the floor
stands still, and where two feet touch at once each is held by swinging its leg about the hip,
knee angle kept; a foot that would sink under the floor lifts the body where it stands (or is about
to) and is raised with leg IK where it is in the air (its knee bent then), so no knee is bent
backwards and none snaps.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .pose import Pose

# a foot point touches the floor while it lies within this (cm) of its own lowest height in a clip
CONTACT_TOLERANCE_CM = 1.0
# how long (s) the clean-up holds a foot that leaves the floor still moving backwards
HOLD_ON_S = 0.2
# how fast (cm/s) a foot's lift over the floor comes and goes, so its knee bends no faster than a walker's
LIFT_CM_S = 5.0
# a foot this near (s) to standing on the floor lifts the body rather than bending its knee
NEAR_FLOOR_S = 0.1


@dataclass(frozen=True)
class Leg:
    """Point indices of one leg in a (F, P, 3) array: hip, knee, ankle, toes, and the points below
    the ankle that move rigidly with it (toes, toe tip)."""

    hip: int
    knee: int
    ankle: int
    toes: int
    foot: tuple[int, ...] = ()


def legs_of(skeleton, feet: Sequence[int]) -> list[Leg]:
    """The left and right foot (ankle and toe joints, `feet` the ankles) of a figure `skeleton` as Legs."""
    kids = skeleton.children
    return [Leg(0, 0, f, kids(f)[0] if kids(f) else f) for f in feet]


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


def _swing_legs(points: np.ndarray, legs: list[Leg], shift: list[np.ndarray]) -> np.ndarray:
    """The points with each leg swung about its hip, whole (knee angle kept, the foot rigidly with
    it), so that its ankle moves by `shift` (F, 3) as near as a swing can take it (a nearly straight
    stance knee would turn fast under the least change of the leg's length); unchanged where the
    shift is zero."""
    out = points.copy()
    for leg, d in zip(legs, shift):
        moved = np.flatnonzero(np.any(np.abs(d) > 1e-9, axis=1))
        if not len(moved):
            continue
        hip, knee, ankle = (points[moved, j] for j in (leg.hip, leg.knee, leg.ankle))
        a, b = ankle - hip, ankle + d[moved] - hip
        axis = np.cross(a, b)
        angle = np.arctan2(np.linalg.norm(axis, axis=1), np.sum(a * b, axis=1))
        turn = Rotation.from_rotvec(axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
                                    * angle[:, None])
        out[moved, leg.knee] = hip + turn.apply(knee - hip)
        out[moved, leg.ankle] = hip + turn.apply(a)
        for p in leg.foot:
            out[moved, p] = hip + turn.apply(points[moved, p] - hip)
    return out


def circular_mean(x: np.ndarray, half: int) -> np.ndarray:
    """A looping (F, ...) signal averaged over 2 half + 1 frames round each frame."""
    if half < 1:
        return x
    n = len(x)
    idx = (np.arange(n)[:, None] + np.arange(-half, half + 1)[None, :]) % n
    return x[idx].mean(axis=1)


def plant_feet(points: np.ndarray, legs: list[Leg], root: int, contact: np.ndarray, *, rate: float,
               slide: np.ndarray | None = None, ease_s: float = 0.05, pass_s: float = 0.15,
               release_s: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """A walk in place whose feet move over the floor while they touch it as `slide` says (stand
    still, by default); returns the new (F, P, 3) points of the loop and its belt velocity (2,) (cm/s
    along x and z; the overground walk is the clip plus that velocity times time).

    contact: (F, 2, 2) whether each leg's heel and toes touch the floor in each frame (the walker's
    contact timing, :meth:`synthesis.space.Synthesis.contact_at`). slide: (F, 2, 2, 2) how far (cm,
    floor plane x and z) each leg's heel and toes should move over the floor from each frame to the
    next while they touch (:func:`walker_slide`: as the walker's own recorded feet do at that phase);
    None: not at all. Two steps, neither of which bends a joint where the feet already move so:

    1. The body travels by what its weight-bearing points move: in each frame step the whole figure
       is moved over the floor so that the mean of the touching points of the feet on the floor
       (each foot weighing alike, eased over `ease_s` either way; a touching foot that moves forward
       under the body bears nothing, one moving backwards at half the usual speed of a stance foot
       or more bears in full) moves as `slide` says. A foot alone on the floor does so exactly; the
       body's horizontal sway changes, its shape does not.
    2. Where two feet touch at once their steps differ a little; each touching point is held on its
       path from where it first touched (overground) by swinging its leg about the hip, its knee
       angle kept (the foot rigidly with it), passing from the heel to the toes over `pass_s` and let
       go over `release_s` after the foot leaves the floor (slowly: a leg swung fast would turn
       faster than anyone's).
    """
    slide = np.zeros((len(points), len(legs), 2, 2)) if slide is None else slide
    out, belt = _track_the_stance(points, legs, root, contact, rate=rate, slide=slide, ease_s=ease_s)
    # 2: each touching point held on its path
    # the walk goes straight ahead: whatever sideways travel the weight-bearing steps add up to over
    # a loop is taken out of the body's track, and the feet are held against a belt along +Z only
    belt = np.array([0.0, belt[1]])
    passing = max(1, int(round(pass_s * rate)))
    release = max(1, int(round(release_s * rate)))
    moves = [_hold_foot(out, leg, contact[:, k], slide[:, k], belt=belt, rate=rate, passing=passing, release=release)
             for k, leg in enumerate(legs)]
    return _swing_legs(out, legs, moves), belt * rate / len(points)


def _track_the_stance(points: np.ndarray, legs: list[Leg], root: int, contact: np.ndarray, *, rate: float,
                      slide: np.ndarray, ease_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 1 of :func:`plant_feet`: the figure moved over the floor frame by frame so that its
    weight-bearing points move as `slide` says; (the points, the body's travel (2,) cm over the loop)."""
    n = len(points)
    feet = [foot_points(points, leg) for leg in legs]  # (F, 2, 3) heel, toes
    rel = [f[..., [0, 2]] - points[:, root, None][..., [0, 2]] for f in feet]  # (F, 2, 2) floor-plane, body-relative
    step = [np.roll(r, -1, axis=0) - r for r in rel]  # frame k to k + 1, looping
    both = contact & np.roll(contact, -1, axis=0)  # (F, 2, 2) touching at both ends of the step
    own = np.stack([np.sum(s * both[:, k, :, None], axis=1) / np.maximum(both[:, k].sum(axis=1), 1)[:, None]
                    for k, s in enumerate(step)], axis=1)  # (F, 2, 2) each foot's mean touching step
    wanted = np.stack([np.sum(slide[:, k] * both[:, k, :, None], axis=1) / np.maximum(both[:, k].sum(axis=1), 1)[:,
                                                                                                                 None]
                       for k in range(len(legs))], axis=1)  # (F, 2, 2) how far they should move over the floor
    # a foot bears the body only as far as it moves backwards under it, as a planted foot does: one
    # that touches while still swinging forward (or already lifting forward) bears nothing
    touching_steps = -own[..., 1][both.any(axis=2)]
    typical = float(np.median(touching_steps)) if touching_steps.size else 0.0
    backwards = np.clip(-own[..., 1] / max(0.5 * typical, 1e-9), 0.0, 1.0)
    bears = both.any(axis=2) * backwards  # (F, 2)
    half = int(round(ease_s * rate))
    weight = circular_mean(bears, half)
    total = weight.sum(axis=1, keepdims=True)
    on_floor = total[:, 0] > 1e-9
    body = np.zeros((n, 2))
    body[on_floor] = np.sum((wanted - own)[on_floor] * (weight[on_floor] / total[on_floor])[..., None], axis=1)
    if on_floor.any() and not on_floor.all():  # frames in the air travel at the walk's mean speed
        body[~on_floor] = body[on_floor].mean(axis=0)
    belt = body.sum(axis=0)  # the body's travel over one loop
    track = np.concatenate([[np.zeros(2)], np.cumsum(body, axis=0)[:-1]]) - np.arange(n)[:, None] / n * belt
    old = points[:, root][:, [0, 2]]
    shift = track - track.mean(axis=0) + old.mean(axis=0) - old
    out = points.copy()
    out[..., 0] += shift[:, 0, None]
    out[..., 2] += shift[:, 1, None]
    return out, belt


def _hold_foot(out: np.ndarray, leg: Leg, contact: np.ndarray, slide: np.ndarray, *, belt: np.ndarray, rate: float,
               passing: int, release: int) -> np.ndarray:
    """Step 2 of :func:`plant_feet` for one leg: (F, 3) how far its touching points must be moved to
    hold them on their paths (contact (F, 2) and slide (F, 2, 2) that leg's)."""
    n = len(out)
    travel = np.arange(n)[:, None] / n * belt[None, :]  # (F, 2) the belt's displacement (the loop from frame 0)
    longest = max(1, int(round(HOLD_ON_S * rate)))
    foot = foot_points(out, leg)[..., [0, 2]] + travel[:, None, :]  # (F, 2, 2) overground
    hold = contact.copy()
    touch = hold.any(axis=1)
    # a foot that leaves the floor still going backwards (an exaggerated push-off) is held on
    # until it swings forward, for HOLD_ON_S at most
    for start, length in circular_runs(touch):
        last = (start + length - 1) % n
        p = 1 if hold[last, 1] else 0
        for j in range(1, longest + 1):
            f = (last + j) % n
            if touch[f] or foot[f, p, 1] - foot[(f - 1) % n, p, 1] + (belt[1] if f == 0 else 0.0) >= 0.0:
                break
            hold[f, p] = True
    touch = hold.any(axis=1)
    fix = np.zeros((n, 2))
    held = np.zeros(n, dtype=bool)
    for start, length in circular_runs(touch):
        idx = (start + np.arange(length)) % n
        c = hold[idx]  # (L, 2)
        first = np.argmax(c, axis=0)  # where each point first touches in the run
        # a point's hold: where it first touched; unwrapping the belt across the loop's end
        unwrap = np.where(idx < idx[0], 1.0, 0.0)[:, None] * belt[None, :]
        at = foot[idx] + unwrap[:, None, :]
        # each point's path: from where it first touched, moving as `slide` says after that
        path = np.concatenate([np.zeros((1, 2, 2)), np.cumsum(slide[idx][:-1], axis=0)])
        anchor = at[first, [0, 1]][None] + path - path[first, [0, 1]][None]  # (L, 2, 2)
        # a point's share of the hold fades in and out over `pass_s`, so the leg does not swing fast
        # as the hold passes from the heel to the toes
        share = np.clip(np.stack([_ramp(c[:, p], passing) for p in range(2)], axis=1), 0.0, 1.0)
        want = share[..., None] * (anchor - at)
        fix[idx] = want.sum(axis=1) / np.maximum(share.sum(axis=1), 1e-9)[:, None]
        held[idx] = True
        after = (start + length + np.arange(1, release + 1)) % n
        fade = (1 - np.arange(1, release + 1) / (release + 1))[:, None]
        free = ~held[after] & ~touch[after]
        fix[after[free]] = (fix[idx[-1]] * fade)[free]
    d = np.zeros((n, 3))
    d[:, [0, 2]] = circular_mean(fix, passing) * touch_or_near(touch, release)[:, None]
    return d


def walker_slide(own: np.ndarray, own_times: np.ndarray, ref_contact: np.ndarray, clip_times: np.ndarray, *, n: int,
                 legs: list[Leg]) -> np.ndarray:
    """(n, 2, 2, 2) how far each leg's heel and toes move over the floor (cm, x and z) from each frame
    of a synthesised loop of n frames to the next, as the walker's own recorded feet do at the same
    phase (0 where the walker's own foot point is off the floor then).

    own: (G, P, 3) the walker's recorded loop (its two cycles, walking in place); own_times (R,):
    seconds into it of each reference frame (its registration curve, 0 to its duration);
    ref_contact: (R, 2, 2) its contact pattern on the reference timeline; clip_times (R,): seconds
    into the synthesised loop of each reference frame (0 to its duration). The recording's floor
    moves under it at the median backward speed of its touching points (its belt): what its feet
    move besides is their slide."""
    g = len(own)
    # the walker's heel and toes overground at each reference frame, the loop's travel carried on
    t_own = own_times * (g / own_times[-1])  # fractional frames of the recorded loop
    lo = np.floor(t_own).astype(int)
    w = (t_own - lo)[:, None, None]
    pts = own[lo % g] * (1 - w) + own[(lo + 1) % g] * w
    over = np.stack([foot_points(pts, leg)[..., [0, 2]] for leg in legs], axis=1)  # (R, 2, 2, 2)
    touching = ref_contact[:-1] & ref_contact[1:]
    back = -np.diff(over[..., 1], axis=0) / np.diff(own_times)[:, None, None]
    speed = float(np.median(back[touching])) if touching.any() else 0.0
    over[..., 1] += speed * own_times[:, None, None]
    # each clip frame's place on the reference timeline, and the walker's step between them
    frames = np.arange(n + 1) * clip_times[-1] / n
    ref = np.interp(frames, clip_times, np.arange(len(clip_times)))
    k = np.minimum(np.floor(ref).astype(int), len(clip_times) - 2)
    u = (ref - k)[:, None, None, None]
    at = over[k] * (1 - u) + over[k + 1] * u  # (n + 1, 2, 2, 2)
    step = np.diff(at, axis=0)
    on = ref_contact[np.rint(ref[:-1]).astype(int) % (len(clip_times) - 1)]  # (n, 2, 2)
    return np.where(on[..., None], step, 0.0)


def _ramp(on: np.ndarray, half: int) -> np.ndarray:
    """(L,) a boolean run of frames (not looping) eased: the mean over 2 half + 1 frames of it, where
    frames outside count as the nearest end's; 0 where `on` is off and no neighbour is on."""
    if half < 1:
        return on.astype(float)
    padded = np.concatenate([np.repeat(on[:1], half), on, np.repeat(on[-1:], half)]).astype(float)
    return np.convolve(padded, np.ones(2 * half + 1) / (2 * half + 1), mode="valid")


def touch_or_near(touch: np.ndarray, release: int) -> np.ndarray:
    """(F,) 1 where a looping contact mask is on or within `release` frames after it, else 0."""
    near = touch.copy()
    for r in range(1, release + 1):
        near |= np.roll(touch, r)
    return near.astype(float)


def lift_feet(points: np.ndarray, legs: list[Leg], floor: float, rate: float, *, contact: np.ndarray) -> np.ndarray:
    """New (F, P, 3) points of a looping clip at `rate` Hz in which no foot point (heel, ankle, toes
    and the points below the ankle) goes below `floor` (cm). A foot standing on the floor (contact
    (F, 2, 2), the walker's timing), or within NEAR_FLOOR_S of standing, that would sink lifts the
    whole body by the shortfall, so no straight knee is bent (a knee near straight turns fast under
    the least change of the leg's length); a foot in the air that would scrape the floor is raised
    with leg IK (:func:`limb_ik`; its knee is bent then, far from the straight knee's fast turn). Each lift comes and
    goes at LIFT_CM_S at most; frames where no foot is below and no lift is coming or going are unchanged."""
    n = len(points)
    gap = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :])
    gap = np.minimum(gap, n - gap)
    cone = lambda short: np.max(short[None, :] - LIFT_CM_S / rate * gap, axis=1).clip(0.0) if short.any() else short
    low = lambda p, leg: np.concatenate([foot_points(p, leg), p[:, [leg.ankle, *leg.foot]]], axis=1)[..., 1].min(axis=1)
    # a foot about to land or just leaving has its knee near straight: it lifts the body too
    near = max(1, int(round(NEAR_FLOOR_S * rate)))
    stands = np.stack([touch_or_near(contact[:, k].any(axis=1), near).astype(bool)
                       | touch_or_near(contact[::-1, k].any(axis=1), near)[::-1].astype(bool)
                       for k in range(len(legs))],
                      axis=1)
    short = np.max([np.where(stands[:, k], np.maximum(floor - low(points, leg), 0.0), 0.0)
                    for k, leg in enumerate(legs)], axis=0)
    out = points.copy()
    out[..., 1] += cone(short)[:, None]
    for k, leg in enumerate(legs):
        lift = cone(np.where(~stands[:, k], np.maximum(floor - low(out, leg), 0.0), 0.0))
        if lift.any():
            out = _lift_in_air(out, leg, lift)
    return out


def limb_ik(top: np.ndarray, middle: np.ndarray, end: np.ndarray, target: np.ndarray, *, upper: float,
            lower: float, bend: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Middle joint (F, 3) and the end it reaches (F, 3) of a two-bone limb (top, middle, end: (F, 3)
    each; a hip, knee and ankle) aimed at `target` (F, 3) with bone lengths `upper` and `lower` (cm).

    The end reaches the target where the limb is long enough, else it points at it with the limb
    straight. The middle joint bends in the plane of the top-target line and its side: the side the
    limb bent to (its middle joint's offset from the top-end line) where that is the way `bend` (F, 3)
    points (forward, for a knee), turning smoothly towards `bend` itself as the limb straightens or
    bends the other way, so a straight limb bends the way it should and never snaps round; the
    limb never bends the other way.
    """
    aim = target - top
    dist = np.linalg.norm(aim, axis=1, keepdims=True)
    b = aim / np.maximum(dist, 1e-9)
    perp = lambda v: v - np.sum(v * b, axis=1, keepdims=True) * b
    off = perp(middle - top)
    fwd = perp(bend)
    fwd_unit = fwd / np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-9)
    off_size = np.linalg.norm(off, axis=1, keepdims=True)
    # the limb's own side counts in full once it lies within about 75 degrees of `bend`, not at all
    # past 90; a centimetre of `bend` keeps a straight limb's side defined
    agree = np.clip(np.sum(off * fwd_unit, axis=1, keepdims=True) / np.maximum(off_size, 1e-9) / 0.25, 0.0, 1.0)
    side = agree * off + 1.0 * fwd_unit
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-9)
    reach = np.clip(dist, abs(upper - lower) + 1e-6, upper + lower - 1e-6)
    cos_a = np.clip((upper ** 2 + reach ** 2 - lower ** 2) / (2 * upper * reach), -1.0, 1.0)
    new_middle = top + upper * (cos_a * b + np.sqrt(1.0 - cos_a ** 2) * side)
    return new_middle, top + reach * b


def _lift_in_air(points: np.ndarray, leg: Leg, lift: np.ndarray) -> np.ndarray:
    """The points with a leg's ankle (and the foot rigidly with it) raised by `lift` (F,) cm, the
    knee re-solved by :func:`limb_ik` bending forward (+Z: the figure faces it); for a foot in the
    air, whose knee is bent well away from straight."""
    out = points.copy()
    moved = np.flatnonzero(lift > 1e-9)
    hip, knee, ankle = (points[moved, j] for j in (leg.hip, leg.knee, leg.ankle))
    upper = float(np.linalg.norm(points[:, leg.knee] - points[:, leg.hip], axis=1).mean())
    lower = float(np.linalg.norm(points[:, leg.ankle] - points[:, leg.knee], axis=1).mean())
    forward = np.tile([0.0, 0.0, 1.0], (len(moved), 1))
    new_knee, new_ankle = limb_ik(hip, knee, ankle, ankle + lift[moved, None] * [0.0, 1.0, 0.0], upper=upper,
                                  lower=lower, bend=forward)
    out[moved, leg.knee] = new_knee
    out[moved, leg.ankle] = new_ankle
    for p in leg.foot:
        out[moved, p] = points[moved, p] + new_ankle - ankle
    return out


# the floor a walk stands on: this percentile of its feet's heights while they stand (cm)
STANCE_FLOOR_PERCENTILE = 5.0


def contact_at(contact: np.ndarray, times: np.ndarray, seconds: np.ndarray) -> np.ndarray:
    """(k, 2, 2) a walk's contact (feet x heel, toes) at `seconds` (k,) into it, looping past its
    end. contact: (R, 2, 2) on the reference timeline; times: (R,) seconds into the walk of each
    reference frame (its registration curve)."""
    period = times[-1] - times[0]
    t = np.mod(np.asarray(seconds, dtype=float), period)
    ref = np.interp(t, times - times[0], np.arange(len(times)))
    return contact[np.rint(ref).astype(int) % (len(times) - 1)]


def stance_floor(points: np.ndarray, legs: Sequence[Leg], contact: np.ndarray | None = None) -> float:
    """The height (cm) a walk's feet stand at: the STANCE_FLOOR_PERCENTILE-th percentile of its
    heels' and toes' heights over the frames they touch the floor. points: (F, P, 3); contact:
    (F, 2, 2) legs x heel, toes (the walk's contact timing; None: each point touches while within
    CONTACT_TOLERANCE_CM of its own lowest); with no contact at all, of the feet's lowest points."""
    feet = [foot_points(points, leg) for leg in legs]
    heights = np.stack([f[..., 1] for f in feet], axis=1)  # (F, 2, 2)
    if contact is None:
        contact = np.stack([touching(f, CONTACT_TOLERANCE_CM) for f in feet], axis=1)
    on = heights[contact[:len(heights)]]
    return float(np.percentile(on if on.size else heights.min(axis=(1, 2)), STANCE_FLOOR_PERCENTILE))


def on_stance_feet(motion, contact: np.ndarray, feet: list[tuple[int, int]]):
    """The walk (a Motion) raised or lowered so that its feet stand at height 0 while they touch
    the floor (:func:`stance_floor`; contact: (F, 2, 2) legs x heel, toes; feet: the (ankle, toes)
    joints of the left and right leg), whatever sample the walk was made in. Returns (motion, the
    height it was moved down by, cm)."""
    pose = Pose.from_motion(motion)
    floor = stance_floor(pose.positions(), [Leg(ankle, ankle, ankle, toes) for ankle, toes in feet], contact)
    trans = pose.translations.copy()
    trans[:, 0, 1] -= floor
    return pose.replace(translations=trans).to_motion(), floor
