"""Walking in place: face +Z and take out the mean forward progression (the paper's treadmill).

The vertical axis is +Y (the BVH convention); the floor is the X-Z plane. Which way a walk faces
comes from the body itself, the lines through its left and right hips and shoulders averaged over
the clip, never from its travel: a treadmill take or an in-place loop has no travel to go by, and
an overground take's travel line may be a few degrees off the way the walker faces.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation

from .pose import Pose, compose
from .skeleton import Skeleton


def travel_fit(position: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through the floor-plane (x, z) track of a point.

    position: (F, 3). Returns velocity (2,) in units per second and intercept (2,) at t = 0.
    """
    t = np.arange(len(position)) / fps
    design = np.column_stack([t, np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(design, position[:, [0, 2]], rcond=None)
    return coef[0], coef[1]


def move_body(pose: Pose, root: int, yaw: float, shift: np.ndarray) -> Pose:
    """Turn the whole body by `yaw` radians about +Y, then move it by shift (F, 3) globally.
    The body root is the skeleton's root (the figure's Hips)."""
    turn = Rotation.from_rotvec([0.0, yaw, 0.0])
    rot = pose.rotations.copy()
    rot[:, root] = compose(turn.as_quat(), pose.rotations[:, root])
    trans = pose.translations.copy()
    trans[:, root] = turn.apply(pose.translations[:, root]) + shift
    return pose.replace(rotations=rot, translations=trans)


def body_sides(skeleton: Skeleton, feet: tuple[int, int]) -> tuple[tuple[int, int], ...]:
    """(left, right) joint pairs across the body: the hips (the feet's grandparents) and, where
    hands are found by name, the shoulders (the hands' grandparents)."""
    up2 = lambda j: int(skeleton.parents[int(skeleton.parents[j])])
    pairs = [(up2(feet[0]), up2(feet[1]))]
    try:
        hands = skeleton.find_pair({"hand", "wrist"}, {"finger", "thumb", "index", "middle", "ring", "pinky"})
        pairs.append((up2(hands[0]), up2(hands[1])))
    except ValueError:
        pass
    if any(min(p) < 0 or p[0] == p[1] for p in pairs):
        raise ValueError(f"cannot find hip joints two levels above the feet {[skeleton.names[f] for f in feet]}")
    return tuple(pairs)


def tile_loop(pose: Pose, root: int, repeats: int) -> Pose:
    """A looping clip (last frame = first phase) played `repeats` times: repeats * (F - 1) + 1 frames.

    The body root's floor travel over one loop (zero for a loop in place) is carried on, so an
    overground loop keeps walking.
    """
    n = pose.n_frames - 1
    idx = np.concatenate([np.tile(np.arange(n), repeats), [0]])
    trans = pose.translations[idx].copy()
    lap = pose.translations[n, root] - pose.translations[0, root]
    lap[1] = 0.0
    trans[:, root] += (np.arange(len(idx)) // n)[:, None] * lap
    return pose.replace(rotations=pose.rotations[idx], translations=trans)


# the share of a clip either side of its seam over which close_seam closes it
SEAM_SHARE = 0.06


def seam_weights(n: int, share: float = SEAM_SHARE) -> np.ndarray:
    """(n,) how much of the end-to-start difference each frame of a clip of n frames takes: 0.5 at
    the seam (first and last frame), falling smoothly (smoothstep) to 0 `share` of the clip away on
    either side, 0 elsewhere; signed + at the end (towards the start), - at the start."""
    k = max(1, int(round(share * (n - 1))))
    u = np.clip(np.arange(n) / k, 0.0, 1.0)
    start = 0.5 * (1 - u * u * (3 - 2 * u))
    v = np.clip((n - 1 - np.arange(n)) / k, 0.0, 1.0)
    end = 0.5 * (1 - v * v * (3 - 2 * v))
    return end - start


def close_seam(pose: Pose, root: int, share: float = SEAM_SHARE) -> Pose:
    """Make a clip cut at equal phases loop exactly: its last frame becomes its first.

    The two ends of a cut from one heel strike to the next but one differ a little (two different
    cycles). The difference (each joint's end-to-start rotation, the body root's translation) is
    split at the seam, half taken by the frames before it and half by the frames after, fading out
    `share` of the clip away (:func:`seam_weights`): the rest of the clip is the recording as it
    was, and no recorded movement is blended away.
    """
    w = seam_weights(pose.n_frames, share)
    first, last = Rotation.from_quat(pose.rotations[0]), Rotation.from_quat(pose.rotations[-1])
    residual = (first * last.inv()).as_rotvec()  # (J, 3)
    n, j = pose.rotations.shape[:2]
    turn = Rotation.from_rotvec((w[:, None, None] * residual[None]).reshape(-1, 3)).as_quat().reshape(n, j, 4)
    rot = compose(turn, pose.rotations)
    rot[-1] = rot[0]
    trans = pose.translations.copy()
    trans[:, root] += w[:, None] * (trans[0, root] - trans[-1, root])
    trans[-1, root] = trans[0, root]
    return pose.replace(rotations=rot, translations=trans)


def body_heading(positions: np.ndarray, sides: Sequence[tuple[int, int]]) -> np.ndarray:
    """Unit floor-plane (x, z) direction the body faces, averaged over the clip.

    positions: (F, J, 3) global joint positions, +Y up. sides: (left, right) joint pairs whose
    line runs across the body (hips, shoulders). The lateral axis is the mean left-minus-right
    vector over frames and pairs; over whole gait cycles the pelvis and shoulder rotations cancel.
    Forward is lateral x up, so that a figure whose left is +X faces +Z.
    """
    pairs = np.asarray(sides, dtype=int).reshape(-1, 2)
    lateral = (positions[:, pairs[:, 0]] - positions[:, pairs[:, 1]]).mean(axis=(0, 1))
    forward = np.array([-lateral[2], lateral[0]])
    size = np.linalg.norm(forward)
    if size < 1e-9:
        raise ValueError("the left and right joints coincide: the body has no facing direction")
    return forward / size


# a take whose heading, followed over a second, turns less than this (degrees) walks straight and
# is left as it is (the 175 real takes drift by 6.8 median, 18.7 at most); a take that turns more
# than TURN_LIMIT per gait cycle pivots more than it walks
STRAIGHT_DEG = 25.0
TURN_LIMIT_DEG = 90.0


def heading_track(positions: np.ndarray, sides: Sequence[tuple[int, int]], fps: float) -> np.ndarray:
    """(F,) the way the body faces at each frame, radians about +Y from +Z, unwrapped and averaged
    over one second (about a gait cycle, over which the pelvis's and shoulders' swing cancels)."""
    pairs = np.asarray(sides, dtype=int).reshape(-1, 2)
    lateral = (positions[:, pairs[:, 0]] - positions[:, pairs[:, 1]]).mean(axis=1)
    angle = np.unwrap(np.arctan2(-lateral[:, 2], lateral[:, 0]))
    return uniform_filter1d(angle, size=max(1, int(round(fps)) | 1), mode="nearest")


def straighten(pose: Pose, root: int, yaw: np.ndarray) -> Pose:
    """The walk with the turn `yaw` (F,) radians about +Y taken out frame by frame: the body turned
    back by it about the body root, and the floor travel rebuilt from the turned-back steps, so a
    walk along a curve becomes the same walk along a line. The body root is the skeleton's root."""
    back = Rotation.from_rotvec(np.outer(-yaw, [0.0, 1.0, 0.0]))
    rot, trans = pose.rotations.copy(), pose.translations.copy()
    rot[:, root] = (back * Rotation.from_quat(rot[:, root])).as_quat()
    steps = np.diff(pose.translations[:, root], axis=0)
    steps[:, 1] = 0.0
    mid_yaw = (yaw[1:] + yaw[:-1]) / 2
    steps = Rotation.from_rotvec(np.outer(-mid_yaw, [0.0, 1.0, 0.0])).apply(steps)
    track = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    mid = len(track) // 2
    trans[:, root, [0, 2]] = track[:, [0, 2]] - track[mid, [0, 2]] + pose.translations[mid, root, [0, 2]]
    return pose.replace(rotations=rot, translations=trans)


def subtree(parents: np.ndarray, root: int) -> np.ndarray:
    """(J,) True for the root and every joint below it (parents before children, BVH order)."""
    inside = np.zeros(len(parents), dtype=bool)
    inside[root] = True
    for j in range(root + 1, len(parents)):
        inside[j] = parents[j] >= 0 and inside[parents[j]]
    return inside


def face_forward(pose: Pose, root: int, sides: Sequence[tuple[int, int]]) -> tuple[Pose, np.ndarray]:
    """Rotate the walk about the vertical so the body faces +Z (see :func:`body_heading`).

    Returns the turned walk and its (F, J, 3) global joint positions, turned from the input's
    rather than computed again by forward kinematics.
    """
    positions = pose.positions()
    forward = body_heading(positions, sides)
    yaw = float(-np.arctan2(forward[0], forward[1]))
    turned = Rotation.from_rotvec([0.0, yaw, 0.0]).apply(positions.reshape(-1, 3)).reshape(positions.shape)
    return move_body(pose, root, yaw, np.zeros((pose.n_frames, 3))), turned


# a take's floor is levelled from this much travel on (cm): a treadmill or an in-place take has none
# to go by
LEVEL_FROM_CM = 100.0


def level_floor(pose: Pose, positions: np.ndarray, root: int, feet: Sequence[int]) -> tuple[Pose, np.ndarray, float]:
    """The take on a level floor: the lowest of its feet's joints at each frame (feet: ankle and toe
    joints), fitted by a line against how far the body root has come along +Z, is taken out of the
    body's height, which keeps the body upright as a walker on a ramp is (a walkway that rises over
    the take). positions: (F, J, 3), facing +Z. Returns the levelled pose and positions, and how far
    the floor rose, cm per metre of travel (0, nothing changed, where the take travels less than
    LEVEL_FROM_CM)."""
    z = positions[:, root, 2]
    if np.ptp(z) < LEVEL_FROM_CM:
        return pose, positions, 0.0
    slope = float(np.polyfit(z, positions[:, list(feet), 1].min(axis=1), 1)[0])
    drop = slope * (z - np.median(z))
    trans = pose.translations.copy()
    trans[:, root, 1] -= drop
    level = positions.copy()
    level[..., 1] -= drop[:, None]
    return pose.replace(translations=trans), level, 100.0 * slope


def walk_in_place(pose: Pose, root: int, sides: Sequence[tuple[int, int]]) -> Pose:
    """Face +Z and take out the steady travel of a walk cut at equal gait phases.

    The travel is the chord from the body root's first to its last floor position: for a cut
    that starts and ends at the same phase (heel strike to heel strike) this removes exactly the
    progression and keeps the periodic sway, so the first and last frames meet and the clip
    loops. Vertical bob stays; the mean floor position becomes the origin. The heading comes from
    the body over the cut (:func:`body_heading`).
    """
    faced, positions = face_forward(pose, root, sides)
    track = positions[:, root]
    t = np.arange(faced.n_frames) / (faced.n_frames - 1)
    shift = np.zeros((faced.n_frames, 3))
    shift[:, [0, 2]] = -(track[0, [0, 2]] + t[:, None] * (track[-1, [0, 2]] - track[0, [0, 2]]))
    shift[:, [0, 2]] -= (track[:, [0, 2]] + shift[:, [0, 2]]).mean(axis=0)
    return move_body(faced, root, 0.0, shift)
