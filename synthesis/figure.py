"""The stick figure every walk is put on, whatever skeleton, unit and up axis its file has.

The figure has 21 joints: the pelvis (``Hips``, the root), ``Spine``, ``Chest``, ``Neck``,
``Head``, and per side (``_L``, ``_R``) the clavicle ``Shoulder``, ``UpperArm`` (at the shoulder
joint), ``LowerArm`` (elbow), ``Hand`` (wrist), ``UpperLeg`` (hip joint), ``LowerLeg`` (knee),
``Foot`` (ankle) and ``Toes``, with End Sites at the head, hands and toes. These names are the
*roles* a joint map gives a capture skeleton's joints (:mod:`synthesis.joint_map`).

:func:`to_figure` turns a walk on any skeleton into a walk on the figure:

- lengths in centimetres: the file's unit is the one of mm, cm, m, inches or CMU's unit
  (1/0.45 inch) that makes the walker 1.1-2.2 m tall from the lowest foot point to the top of the
  head (the ranges do not overlap), unless given;
- +Y up: the axis from the feet to the head is turned onto +Y (a Z-up file is turned to Y-up);
- joints the figure does not draw (fingers, twist bones, extra spine segments, dummy roots, zero-
  length hip or collar joints) are folded into the figure joint above them: each figure joint
  keeps the world rotation of its capture joint, swung so that its bones point where the capture's
  do, so every mapped joint lies where the capture put it;
- each figure joint's frame is the capture joint's frame turned so that its bone lies along the
  figure's rest direction (the template below: a standing figure, +X to its left, +Z forward,
  arms hanging), so that walks of skeletons with other rest poses and joint orients share one
  space. A figure joint the capture lacks (a neck, a clavicle, a spine joint, toes from an
  ankle's End Site) is placed on the line between its neighbours and turns with its parent.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .joint_map import FIGURE_NAMES, FIGURE_PARENTS, CaptureError, map_joints
from .pose import Pose
from .retarget import STUB_CM
from .skeleton import Skeleton

_ROT = ("Zrotation", "Xrotation", "Yrotation")
# rest offsets (cm) of a 1.7 m figure, arms hanging, +X to the figure's left, +Z forward; their
# directions are the figure's rest pose
TEMPLATE = np.array([
    [0, 0, 0], [0, 10, -1], [0, 15, 0], [0, 21, 0], [0, 9, 1],
    [4, 17, 0], [13, 0, 0], [0, -28, 0], [0, -25, 0],
    [-4, 17, 0], [-13, 0, 0], [0, -28, 0], [0, -25, 0],
    [9, -6, 0], [0, -43, 0], [0, -42, 0], [0, -7, 13],
    [-9, -6, 0], [0, -43, 0], [0, -42, 0], [0, -7, 13]], dtype=float)
END_JOINTS = (4, 8, 12, 16, 20)  # Head, Hand_L, Hand_R, Toes_L, Toes_R
TEMPLATE_ENDS = np.array([[0, 14, 1], [0, -17, 0], [0, -17, 0], [0, 0, 6], [0, 0, 6]], dtype=float)
# where a missing joint goes on the line from its figure parent to its figure child (the template's share)
_FILL_AT = {"Spine": 0.4, "Neck": 0.7, "Shoulder_L": 0.55, "Shoulder_R": 0.55, "Toes_L": 0.7, "Toes_R": 0.7}

UNITS = {"mm": 0.1, "cm": 1.0, "m": 100.0, "in": 2.54, "cmu": 2.54 / 0.45}  # cm per file unit
HEIGHT_CM = (110.0, 220.0)  # lowest foot point to top of head, walking
UP_AXES = ("x", "y", "z", "-x", "-y", "-z")


def figure_skeleton(offsets: np.ndarray | None = None, end_offsets: np.ndarray | None = None) -> Skeleton:
    """The figure's skeleton with the given (21, 3) offsets and (5, 3) End Site offsets in cm
    (the template's when None). The root has position and ZXY rotation channels, the rest ZXY."""
    channels = tuple(("Xposition", "Yposition", "Zposition") + _ROT if j == 0 else _ROT for j in range(len(FIGURE_NAMES)))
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
    roles = map_joints(sk, joint_map, pose.name, glob_p)
    rest = _rest_positions(sk, pose.translations.mean(axis=0))
    leaves = {f: roles[FIGURE_NAMES[f]] if roles[FIGURE_NAMES[f]] is not None else roles[FIGURE_NAMES[f - 1]]
              for f in END_JOINTS}
    tips = {f: _tip(pose, glob_r, glob_p, rest, j) for f, j in leaves.items()}
    up_axis, turn = _up_axis(pose.name, glob_p, roles, up)
    scale_unit, height = _unit(pose.name, glob_p @ turn.T, {f: None if t is None else t[0] @ turn.T
                                                            for f, t in tips.items()}, roles, unit)
    s = UNITS[scale_unit]
    glob_r = turn @ glob_r @ turn.T
    glob_p = s * glob_p @ turn.T
    rest = s * rest @ turn.T
    tips = {f: None if t is None else (s * t[0] @ turn.T, s * t[1] @ turn.T) for f, t in tips.items()}

    n, frames = len(FIGURE_NAMES), pose.n_frames
    point, rest_point = np.zeros((frames, n, 3)), np.zeros((n, 3))  # each figure joint, from the capture
    frame_of = np.full(n, -1)  # the capture joint whose rotation a figure joint starts from
    for f, role in enumerate(FIGURE_NAMES):
        if roles[role] is not None:
            point[:, f], rest_point[f], frame_of[f] = glob_p[:, roles[role]], rest[roles[role]], roles[role]
    end_point, end_rest = np.full((frames, len(END_JOINTS), 3), np.nan), np.zeros((len(END_JOINTS), 3))
    for e, f in enumerate(END_JOINTS):
        if tips[f] is not None:
            end_point[:, e], end_rest[e] = tips[f]
    for f, role in enumerate(FIGURE_NAMES):
        if roles[role] is not None:
            continue
        p, lam = FIGURE_PARENTS[f], _FILL_AT[role]
        if f in END_JOINTS:  # toes on the line from the ankle to its End Site
            e = END_JOINTS.index(f)
            child, child_rest = end_point[:, e], end_rest[e]
        else:
            child, child_rest = point[:, f + 1], rest_point[f + 1]
        point[:, f] = point[:, p] + lam * (child - point[:, p])
        rest_point[f] = rest_point[p] + lam * (child_rest - rest_point[p])
    for e, f in enumerate(END_JOINTS):
        if tips[f] is None:  # no End Site: the template's, for the walker's height
            end_rest[e] = rest_point[f] + TEMPLATE_ENDS[e] * height / 170.0

    world = np.empty((frames, n, 3, 3))
    align = np.empty((n, 3, 3))  # figure rest frame -> capture joint frame
    offsets, end_offsets = np.zeros((n, 3)), np.zeros((len(END_JOINTS), 3))
    for f in range(n):
        kids = [c for c in range(n) if FIGURE_PARENTS[c] == f]
        own = [rest_point[c] - rest_point[f] for c in kids]
        now = [point[:, c] - point[:, f] for c in kids]
        tmpl = [TEMPLATE[c] for c in kids]
        if f in END_JOINTS:
            e = END_JOINTS.index(f)
            own.append(end_rest[e] - rest_point[f])
            now.append(end_point[:, e] - point[:, f])
            tmpl.append(TEMPLATE_ENDS[e])
        own = np.array(own)
        if frame_of[f] < 0:  # filled in: turns with its parent
            align[f], world[:, f] = align[FIGURE_PARENTS[f]], world[:, FIGURE_PARENTS[f]]
        else:
            align[f] = best_rotation(np.array(tmpl), own)
            g = glob_r[:, frame_of[f]]
            predicted = np.einsum("fij,cj->fci", g, own)
            actual = np.stack(now, axis=1)
            seen = np.isfinite(actual).all(axis=(0, 2))
            if np.abs(predicted[:, seen] - actual[:, seen]).max(initial=0.0) < 1e-6:  # no folded joint bends
                world[:, f] = g @ align[f]
            else:
                swing = best_rotation(predicted[:, seen], actual[:, seen], np.linalg.norm(own[seen], axis=1))
                world[:, f] = swing @ g @ align[f]
        local = own @ align[f]  # align^T own: the bones in the figure joint's own frame
        offsets[kids] = local[:len(kids)]
        if f in END_JOINTS:
            # a stub of an End Site is none (synthesis.retarget.STUB_CM)
            end_offsets[END_JOINTS.index(f)] = local[-1] if np.linalg.norm(local[-1]) >= STUB_CM else 0.0
    parents = np.array(FIGURE_PARENTS)
    local_r = world.copy()
    local_r[:, 1:] = np.einsum("fkji,fkjl->fkil", world[:, parents[1:]], world[:, 1:])
    trans = np.broadcast_to(offsets, (frames, n, 3)).copy()
    trans[:, 0] = point[:, 0]
    quat = Rotation.from_matrix(local_r.reshape(-1, 3, 3)).as_quat().reshape(frames, n, 4)
    figure = Pose(figure_skeleton(offsets, end_offsets), quat, trans, pose.fps, pose.name)
    mapped = {j for j in roles.values() if j is not None}
    capture = Capture(scale_unit, up_axis, height,
                      {r: None if roles[r] is None else sk.names[roles[r]] for r in FIGURE_NAMES},
                      tuple(sk.names[j] for j in range(sk.n_joints) if j not in mapped), unit == up == "auto")
    return figure, capture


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
            h = np.einsum("c,fci,fcj->fij", w, ua, ub)
            u, _, vt = np.linalg.svd(h)
            d = np.sign(np.linalg.det(np.einsum("fji,fkj->fik", vt, u)))
            fix = np.broadcast_to(np.eye(3), (frames, 3, 3)).copy()
            fix[:, 2, 2] = d
            out = np.einsum("fji,fjk,flk->fil", vt, fix, u)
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
         joint: int) -> tuple[np.ndarray, np.ndarray] | None:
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


def _unit(name: str, positions: np.ndarray, tips: dict, roles: dict, unit: str) -> tuple[str, float]:
    """The file's length unit and the walker's height (cm), lowest foot point to the top of the
    head (the head's End Site where it has one), median over frames; positions already +Y up."""
    head = [positions[:, roles["Head"], 1]] + ([tips[4][:, 1]] if tips.get(4) is not None else [])
    feet = [positions[:, roles[r], 1] for r in ("Foot_L", "Foot_R", "Toes_L", "Toes_R") if roles[r] is not None]
    feet += [tips[f][:, 1] for f in (16, 20) if tips.get(f) is not None]
    height = float(np.median(np.max(head, axis=0) - np.min(feet, axis=0)))
    if unit == "auto":
        fits = [u for u, cm in UNITS.items() if HEIGHT_CM[0] <= height * cm <= HEIGHT_CM[1]]
        if not fits:
            raise CaptureError(f"{name or 'walk'}: the walker is {height:.4g} file units tall (lowest foot point to the "
                             f"top of the head), which is a person's {HEIGHT_CM[0] / 100:g}-{HEIGHT_CM[1] / 100:g} m in "
                             f"none of the units {', '.join(UNITS)}; give the unit (exaggerate --unit, the "
                             "protocol's unit)")
        unit = fits[0]
    if unit not in UNITS:
        raise CaptureError(f"{name or 'walk'}: the unit must be one of {', '.join(UNITS)}, got {unit!r}")
    return unit, height * UNITS[unit]
