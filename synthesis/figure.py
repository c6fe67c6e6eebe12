"""The stick figure every walk is put on, whatever skeleton, unit and up axis its file has.

The figure has 21 joints: the pelvis (``Hips``, the root), ``Spine``, ``Chest``, ``Neck``,
``Head``, and per side (``_L``, ``_R``) the clavicle ``Shoulder``, ``UpperArm`` (at the shoulder
joint), ``LowerArm`` (elbow), ``Hand`` (wrist), ``UpperLeg`` (hip joint), ``LowerLeg`` (knee),
``Foot`` (ankle) and ``Toes``, with End Sites at the head, hands and toes. These names are the
*roles* a joint map gives a capture skeleton's joints (:mod:`synthesis.joint_map`).

:func:`to_figure` turns a walk on any skeleton into a walk on the figure:

- lengths in centimetres: the file's unit is the one of mm, cm, m, inches or CMU's unit
  (1/0.45 inch) that makes the walker 0.9-2.2 m tall (a child of four to an adult) from the lowest
  foot point to the top of the head, unless given; where two units give a person (35-39 file units:
  a child under 1 m in inches or an adult over 2 m in CMU's unit) the take is refused naming both,
  never read as either;
- +Y up: the axis from the feet to the head is turned onto +Y (a Z-up file is turned to Y-up);
- joints the figure does not draw (fingers, twist bones, extra spine segments, dummy roots, zero-
  length hip or collar joints) are folded into the figure joint above them, and a figure joint the
  capture lacks (a neck, a clavicle, a spine joint, toes from an ankle's End Site) is placed on the
  line between its neighbours;
- every figure joint's rotation comes from where the figure's joints are, never from the file's
  joint frames: the pelvis's and the chest's frames are the least-squares turn of the template's
  bones onto theirs, every other joint's frame has its bone as one axis and, across it, a twist
  reference the figure shows (a leg's and an arm's the normal of the plane it bends in, hip-knee-
  ankle and shoulder-elbow-wrist, with the pelvis's or chest's left-right axis taking over as the
  limb straightens), each turned from the same frame in the template's rest pose below (a standing
  figure, +X to its left, +Z forward, arms hanging, where every rotation is the identity). So the
  same movement gives the same pose whatever the rig's names, rest pose or joint orients, and a
  knee's or elbow's rotation is its hinge.
"""
from __future__ import annotations

import functools
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .figure_frames import in_joint_frames, world_frames
from .joint_map import (
    END_JOINTS,
    FIGURE_NAMES,
    FIGURE_PARENTS,
    CaptureError,
    JointMapError,
    body_left,
    map_joints,
    side_votes,
    windows_text,
)
from .pose import Pose
from .retarget import STUB_CM
from .skeleton import Skeleton
from .units import UNITS, UP_AXES, walker_unit

_ROT = ("Zrotation", "Xrotation", "Yrotation")
# rest offsets (cm) of a 1.7 m figure, arms hanging, +X to the figure's left, +Z forward; their
# directions are the figure's rest pose
TEMPLATE = np.array([
    [0, 0, 0], [0, 10, -1], [0, 15, 0], [0, 21, 0], [0, 9, 1],
    [4, 17, 0], [13, 0, 0], [0, -28, 0], [0, -25, 0],
    [-4, 17, 0], [-13, 0, 0], [0, -28, 0], [0, -25, 0],
    [9, -6, 0], [0, -43, 0], [0, -42, 0], [0, -7, 13],
    [-9, -6, 0], [0, -43, 0], [0, -42, 0], [0, -7, 13]], dtype=float)
TEMPLATE_ENDS = np.array([[0, 14, 1], [0, -17, 0], [0, -17, 0], [0, 0, 6], [0, 0, 6]], dtype=float)
# where a missing joint goes on the line from its figure parent to its figure child (the template's share)
_FILL_AT = {"Spine": 0.4, "Neck": 0.7, "Shoulder_L": 0.55, "Shoulder_R": 0.55, "Toes_L": 0.7, "Toes_R": 0.7}



def figure_skeleton(offsets: np.ndarray | None = None, end_offsets: np.ndarray | None = None) -> Skeleton:
    """The figure's skeleton with the given (21, 3) offsets and (5, 3) End Site offsets in cm
    (the template's when None). The root has position and ZXY rotation channels, the rest ZXY."""
    channels = tuple(("Xposition", "Yposition", "Zposition") + _ROT if j == 0 else _ROT
                     for j in range(len(FIGURE_NAMES)))
    return Skeleton(FIGURE_NAMES, np.array(FIGURE_PARENTS), TEMPLATE if offsets is None else offsets, channels,
                    np.array(END_JOINTS), TEMPLATE_ENDS if end_offsets is None else end_offsets)


@dataclass(frozen=True)
class Capture:
    """What :func:`to_figure` found about a take's file.

    unit: its length unit (a key of UNITS); detected: whether the unit and up axis were detected
    (False: given); up: its up axis ('y', 'z', ...); height_cm: the walker's height, lowest foot
    point to the top of the head, median over frames; joints: figure role -> the capture joint it
    was given (None where the figure joint was filled in); folded: the capture joints folded into
    the figure joints above them.
    """

    unit: str
    up: str
    height_cm: float
    joints: dict[str, str | None]
    folded: tuple[str, ...] = ()
    detected: bool = True

    @property
    def filled(self) -> tuple[str, ...]:
        return tuple(r for r, j in self.joints.items() if j is None)

    def as_dict(self) -> dict:
        return {"unit": self.unit, "up": self.up, "height_cm": round(self.height_cm, 1),
                "joints": dict(self.joints), "filled": list(self.filled), "folded": list(self.folded)}

    def summary(self) -> str:
        renamed = sum(1 for r, j in self.joints.items() if j is not None and j != r)
        parts = [f"unit {self.unit}", f"{self.up.upper()} up", f"{self.height_cm:.0f} cm tall"]
        if renamed:
            parts.append(f"{renamed} joints renamed")
        if self.folded:
            parts.append(f"{len(self.folded)} folded")
        if self.filled:
            parts.append("filled in: " + ", ".join(self.filled))
        return ", ".join(parts)


def capture_line(captures) -> str:
    """One line on what was found about a sample's files: units, up axes and joint maps, with how
    many takes each, and any joints filled in."""
    captures = list(captures)
    if not captures:
        return "no takes"
    count = lambda key: ", ".join(f"{v} ({n})" if len(set(map(key, captures))) > 1 else str(v)
                                  for v, n in sorted(Counter(map(key, captures)).items()))
    parts = [f"{len(captures)} takes", f"unit {count(lambda c: c.unit)}", f"up {count(lambda c: c.up.upper())}"]
    renamed = sum(any(j is not None and j != r for r, j in c.joints.items()) for c in captures)
    if renamed:
        parts.append(f"{renamed} with other joint names")
    folded = sum(bool(c.folded) for c in captures)
    if folded:
        parts.append(f"{folded} with joints folded into the figure")
    filled = Counter(r for c in captures for r in c.filled)
    if filled:
        parts.append("filled in: " + ", ".join(f"{r} ({n})" for r, n in sorted(filled.items())))
    return "; ".join(parts)


def to_figure(pose: Pose, joint_map: Mapping[str, str | None] | None = None, unit: str = "auto",
              up: str = "auto") -> tuple[Pose, Capture]:
    """The walk on the figure, in cm with +Y up, and what was found about its file.

    joint_map: figure role -> capture joint name for joints the names do not give (None for a
    joint the skeleton lacks); unit: 'auto' or a key of UNITS; up: 'auto' or one of UP_AXES.
    Raises CaptureError: a JointMapError naming the roles that could not be placed, or one naming
    a unit or up axis that cannot be told.
    """
    sk = pose.skeleton
    glob_r, glob_p = pose.global_transforms()
    roles = map_joints(sk, joint_map, pose.name, glob_p, fps=pose.fps)
    rest = _rest_positions(sk, pose.translations.mean(axis=0))
    leaves = {f: roles[FIGURE_NAMES[f]] if roles[FIGURE_NAMES[f]] is not None else roles[FIGURE_NAMES[f - 1]]
              for f in END_JOINTS}
    tips = {f: _tip(pose, glob_r, glob_p, rest, joint=j) for f, j in leaves.items()}
    up_axis, turn = _up_axis(pose.name, glob_p, roles, up)
    scale_unit, height = walker_unit(pose.name, glob_p @ turn.T, {f: None if t is None else t[0] @ turn.T
                                                            for f, t in tips.items()}, roles, unit=unit)
    s = UNITS[scale_unit]
    glob_p = s * glob_p @ turn.T
    tips = {f: None if t is None else (s * t[0] @ turn.T, s * t[1] @ turn.T) for f, t in tips.items()}

    point, end_point = _figure_points(glob_p, roles, tips, pose.n_frames)
    _check_sides(pose.name, point, pose.fps, capture_names={r: None if roles[r] is None else sk.names[roles[r]]
                                                  for r in ("UpperLeg_L", "UpperLeg_R", "UpperArm_L", "UpperArm_R")})
    figure = _figure_pose(pose, point, end_point, tips, height=height)
    mapped = {j for j in roles.values() if j is not None}
    capture = Capture(scale_unit, up_axis, height,
                      {r: None if roles[r] is None else sk.names[roles[r]] for r in FIGURE_NAMES},
                      tuple(sk.names[j] for j in range(sk.n_joints) if j not in mapped), unit == up == "auto")
    return figure, capture


def _figure_points(glob_p: np.ndarray, roles: dict, tips: dict, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(F, 21, 3) each figure joint's position (cm, +Y up), from the capture's joint or filled in
    along its bone, and (F, ends, 3) each end joint's End Site (NaN where the take has none)."""
    n = len(FIGURE_NAMES)
    point = np.zeros((frames, n, 3))  # each figure joint, from the capture
    for f, role in enumerate(FIGURE_NAMES):
        if roles[role] is not None:
            point[:, f] = glob_p[:, roles[role]]
    end_point = np.full((frames, len(END_JOINTS), 3), np.nan)
    for e, f in enumerate(END_JOINTS):
        if tips[f] is not None:
            end_point[:, e] = tips[f][0]
    for f, role in enumerate(FIGURE_NAMES):
        if roles[role] is not None:
            continue
        p, lam = FIGURE_PARENTS[f], _FILL_AT[role]
        if f in END_JOINTS:  # toes on the line from the ankle to its End Site
            e = END_JOINTS.index(f)
            child = end_point[:, e]
        else:
            child = point[:, f + 1]
        point[:, f] = point[:, p] + lam * (child - point[:, p])

    return point, end_point


def _figure_pose(pose: Pose, point: np.ndarray, end_point: np.ndarray, tips: dict, *, height: float) -> Pose:
    """The figure's pose (its skeleton's bones the median over frames) that puts its joints at `point`."""
    n, frames = len(FIGURE_NAMES), pose.n_frames
    local_r, bones, ends = in_joint_frames(_frames(point, end_point), point, end_point)
    offsets, end_offsets = np.zeros((n, 3)), np.zeros((len(END_JOINTS), 3))
    # a bone in its joint's frame: the median over frames (a folded joint may bend)
    offsets[1:] = np.median(bones[:, 1:], axis=0)
    for e, f in enumerate(END_JOINTS):
        # no End Site: the template's, for the walker's height
        local = TEMPLATE_ENDS[e] * height / 170.0 if tips[f] is None else np.median(ends[:, e], axis=0)
        # a stub of an End Site is none (synthesis.retarget.STUB_CM)
        end_offsets[e] = local if np.linalg.norm(local) >= STUB_CM else 0.0
    trans = np.broadcast_to(offsets, (frames, n, 3)).copy()
    trans[:, 0] = point[:, 0]
    # products of orthonormal frames: scipy's check of each for orthogonality cost 20 times the conversion
    quat = Rotation.from_matrix(local_r.reshape(-1, 3, 3), assume_valid=True).as_quat().reshape(frames, n, 4)
    figure = Pose(figure_skeleton(offsets, end_offsets), quat, trans, pose.fps, pose.name)
    return figure


# each single-bone joint's twist about its bone comes from a direction the figure itself shows: a
# limb's from the plane it bends in (hip-knee-ankle, shoulder-elbow-wrist), the pelvis's or chest's
# left-right axis taking over as the limb straightens: the two count alike at a bend whose sine is this
_PLANE_WEIGHT = np.sin(np.radians(15.0))


def _check_sides(name: str, point: np.ndarray, fps: float, capture_names: dict) -> None:
    """Refuse a mapping whose left is not the walker's left (:func:`side_votes`, window by window:
    forward is where the knees bend), or whose legs and arms disagree on it, naming the joints and
    the windows."""
    at = {r: point[:, FIGURE_NAMES.index(r)] for r in FIGURE_NAMES}
    left = body_left(at["Chest"] - at["Hips"], [(at[f"UpperLeg_{s}"], at[f"LowerLeg_{s}"], at[f"Foot_{s}"])
                                                for s in "LR"])
    label = name or "walk"
    for what, role in (("legs", "UpperLeg"), ("arms", "UpperArm")):
        votes, bounds = side_votes(at[f"{role}_L"], at[f"{role}_R"], left, fps)
        if not (votes < 0).any():
            continue
        joints = f"{capture_names[role + '_L']} and {capture_names[role + '_R']}"
        where = (f"right at {windows_text(votes, bounds, -1, fps)} and on its left at "
                 f"{windows_text(votes, bounds, 1, fps)}" if (votes > 0).any() else "right over the whole take")
        why = " (the legs and the arms disagree on which side is left)" if what == "arms" and (votes < 0).all() else ""
        raise JointMapError(f"{label}: of the {what}' joints {joints}, the one named left lies on the "
                            f"walker's {where}, "
                            f"forward being where its knees bend{why}; correct the sides in a joint map "
                            "(docs/motion-capture.md)")


def _frames(point: np.ndarray, end_point: np.ndarray) -> np.ndarray:
    """(F, 21, 3, 3) every figure joint's rotation in the world, from where its joints are alone
    (point (F, 21, 3), end_point (F, 5, 3), NaN where a capture has no End Site), not from the
    file's joint frames: the same movement gives the same rotations whatever the rig, its rest pose
    and joint orients. Each is the turn from the joint's frame in the template's rest pose
    (:data:`TEMPLATE`, where every rotation is the identity) to its frame now
    (:func:`_joint_frames`); a joint whose bone has no end to go by turns with its parent."""
    return _joint_frames(point, end_point, rest=_rest_frames())


def _joint_frames(point: np.ndarray, end_point: np.ndarray, *, rest: np.ndarray) -> np.ndarray:
    """(F, 21, 3, 3) each joint's orthonormal frame from positions (F, 21, 3) and End Sites (F, 5, 3),
    turned from its frame in the rest pose `rest` (21, 3, 3): the pelvis's and the chest's the
    least-squares turn of the template's bones onto theirs; every other joint's columns its twist
    reference made square to its bone, the bone, their cross product. A limb's twist reference is the
    unit normal of the plane it bends in, never against the side its knee or elbow bends about (the
    normal keeps only its part across it), blended into that side as the limb straightens with weight
    s^2 / (s^2 + w^2) for the normal (s the sine of the bend, w :data:`_PLANE_WEIGHT`), so a bent
    limb's two bones share the normal and its middle joint turns about it alone; the clavicles' is the
    chest's up, the spine's the body's left between pelvis and chest, the neck's and head's the
    chest's left (compiled: :mod:`synthesis.figure_frames`)."""
    hips = best_rotation(TEMPLATE[None, [1, 13, 17]], point[:, [1, 13, 17]] - point[:, :1])
    chest = best_rotation(TEMPLATE[None, [3, 5, 9]], point[:, [3, 5, 9]] - point[:, 2:3])
    return world_frames(point, end_point, hips, chest, rest=rest, plane_weight=_PLANE_WEIGHT)


@functools.cache
def _rest_frames() -> np.ndarray:
    """(21, 3, 3) every joint's frame in the template's rest pose (:func:`_joint_frames`)."""
    rest = np.zeros((len(FIGURE_NAMES), 3))
    for f in range(1, len(FIGURE_NAMES)):
        rest[f] = rest[FIGURE_PARENTS[f]] + TEMPLATE[f]
    frames = _joint_frames(rest[None], (rest[list(END_JOINTS)] + TEMPLATE_ENDS)[None],
                           rest=np.broadcast_to(np.eye(3), (len(FIGURE_NAMES), 3, 3)))[0]
    frames.setflags(write=False)
    return frames


def typical_rotations(poses: list[Pose], filled: list[tuple[str, ...]]) -> np.ndarray:
    """(21, 4) each figure joint's mean local rotation (chordal mean over every frame) in the walks
    whose capture has it (not filled in); the identity where none has it."""
    out = np.tile([0.0, 0.0, 0.0, 1.0], (len(FIGURE_NAMES), 1))
    for f, role in enumerate(FIGURE_NAMES):
        quats = [p.rotations[:, f] for p, gaps in zip(poses, filled) if role not in gaps]
        if quats:
            out[f] = Rotation.from_quat(np.concatenate(quats)).mean().as_quat()
    return out


def fill_joints(pose: Pose, roles: tuple[str, ...], rotations: np.ndarray) -> Pose:
    """The walk with figure joints `roles` (ones its capture lacks) bent as `rotations` ((21, 4)
    local, e.g. :func:`typical_rotations`) say: a missing neck bends as the sample's necks do.
    Their children keep their world rotations."""
    rot = pose.rotations.copy()
    for role in roles:
        f = FIGURE_NAMES.index(role)
        turn = Rotation.from_quat(rotations[f]).inv() * Rotation.from_quat(rot[:, f])
        rot[:, f] = rotations[f]
        for c in (c for c in range(len(FIGURE_NAMES)) if FIGURE_PARENTS[c] == f):
            rot[:, c] = (turn * Rotation.from_quat(rot[:, c])).as_quat()
    return pose.replace(rotations=rot)


def best_rotation(a: np.ndarray, b: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The rotation R that best turns vectors a onto b (R a ~ b), per frame where they have one.

    a, b: (C, 3) or (F, C, 3); weights: (C,) or None (all 1). Directions only count: with one
    vector (or all collinear) the shortest arc; with two or more, Kabsch's least squares on the
    unit vectors. Zero-length vectors are left out; with none left, the identity. Returns (3, 3)
    or (F, 3, 3).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    single = a.ndim == 2
    if single:
        a, b = a[None], b[None]
    frames = max(len(a), len(b))
    a, b = np.broadcast_to(a, (frames,) + a.shape[1:]), np.broadcast_to(b, (frames,) + b.shape[1:])
    w = np.ones(a.shape[1]) if weights is None else np.asarray(weights, dtype=float)
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    use = (na.min(axis=0) > 1e-9) & (nb.min(axis=0) > 1e-9) & (w > 0) if a.shape[1] else np.zeros(0, bool)
    out = np.broadcast_to(np.eye(3), (frames, 3, 3)).copy()
    if use.any():
        ua, ub = a[:, use] / na[:, use, None], b[:, use] / nb[:, use, None]
        w = w[use] / w[use].sum()
        spread = np.linalg.svd(ua[0] - ua[0].mean(axis=0), compute_uv=False) if len(ua[0]) > 1 else np.zeros(1)
        if len(ua[0]) > 1 and spread[1] > 1e-6:
            u, _, vt = np.linalg.svd((ua * w[:, None]).transpose(0, 2, 1) @ ub)
            v = vt.transpose(0, 2, 1).copy()
            v[:, :, 2] *= np.sign(np.linalg.det(u) * np.linalg.det(vt))[:, None]  # a turn, never a mirror
            out = v @ u.transpose(0, 2, 1)
        else:
            out = _arc(ua[:, 0], ub[:, 0])
    return out[0] if single else out


def _arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(F, 3, 3) shortest-arc rotations turning unit vectors a (F, 3) onto b (F, 3)."""
    axis = np.cross(a, b)
    cos = np.sum(a * b, axis=-1)
    opposite = cos < -1 + 1e-9
    if opposite.any():  # half a turn about any axis square to a
        other = np.where(np.abs(a[opposite, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        axis[opposite] = np.cross(a[opposite], other)
    quat = np.concatenate([axis, (1 + np.maximum(cos, -1))[:, None]], axis=1)
    quat[opposite, 3] = 0.0
    return Rotation.from_quat(quat / np.linalg.norm(quat, axis=1, keepdims=True)).as_matrix()


def _rest_positions(sk: Skeleton, offsets: np.ndarray) -> np.ndarray:
    """(J, 3) joint positions with every rotation zero, from (J, 3) local translations."""
    out = np.zeros((sk.n_joints, 3))
    for j in range(sk.n_joints):
        out[j] = offsets[j] + (out[sk.parents[j]] if sk.parents[j] >= 0 else 0.0)
    return out


def _tip(pose: Pose, glob_r: np.ndarray, glob_p: np.ndarray, rest: np.ndarray,
         *, joint: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(F, 3) positions and (3,) rest position of the End Site below `joint` farthest from it at
    rest (a fingertip rather than a thumb, the head's top), or None when there is none."""
    sk = pose.skeleton
    below = [e for e, j in enumerate(sk.end_sites) if sk.is_below(j, joint, inclusive=True)]
    if not below:
        return None
    ends_rest = np.array([rest[sk.end_sites[e]] + sk.end_offsets[e] for e in below])
    e = below[int(np.argmax(np.linalg.norm(ends_rest - rest[joint], axis=1)))]
    j = int(sk.end_sites[e])
    return glob_p[:, j] + glob_r[:, j] @ sk.end_offsets[e], rest[j] + sk.end_offsets[e]


def _up_axis(name: str, positions: np.ndarray, roles: dict, up: str) -> tuple[str, np.ndarray]:
    """The file's up axis ('y', '-z', ...) and the (3, 3) rotation that turns it onto +Y."""
    if up == "auto":
        head = positions[:, roles["Head"]]
        feet = positions[:, [roles["Foot_L"], roles["Foot_R"]]].mean(axis=1)
        rise = np.median(head - feet, axis=0)
        axis = int(np.argmax(np.abs(rise)))
        up = ("-" if rise[axis] < 0 else "") + "xyz"[axis]
    if up not in UP_AXES:
        raise CaptureError(f"{name or 'walk'}: the up axis must be one of {', '.join(UP_AXES)}, got {up!r}")
    vec = np.zeros(3)
    vec["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    return up, _arc(vec[None], np.array([[0.0, 1.0, 0.0]]))[0].round(12)


