"""One character for everyone (paper 3.1): put every walk on one canonical skeleton."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .pose import Pose
from .skeleton import Skeleton

_STATIC = 1e-6  # file units; a translation that moves less than this is a fixed bone


def body_root(pose: Pose) -> int:
    """Index of the joint that carries the body's translation.

    That is the root in most files; some (the Bandai-Namco set among them) keep a still dummy
    root and move the Hips. It is the first joint, in file order, whose local translation changes
    over time, or the root when none does. It must have all three position channels.
    """
    moving = np.flatnonzero(np.ptp(pose.translations, axis=0).max(axis=1) > _STATIC)
    j = int(moving[0]) if moving.size else 0
    chans = pose.skeleton.channels[j]
    if not all(c in chans for c in ("Xposition", "Yposition", "Zposition")):
        raise ValueError(f"{pose.name or 'motion'}: joint {pose.skeleton.names[j]!r} carries the body's "
                         "translation but lacks one of Xposition/Yposition/Zposition")
    return j


def canonical_skeleton(poses: Sequence[Pose]) -> Skeleton:
    """The mean skeleton of walks that share one topology.

    Each joint's offset is its mean local translation (OFFSET, or the mean of its position
    channels) averaged over walks; End Site offsets likewise. The channel layout is the first
    walk's. Raises ValueError naming the first walk whose joints differ from the first's.
    """
    if not poses:
        raise ValueError("no walks given")
    first = poses[0].skeleton
    for p in poses[1:]:
        sk = p.skeleton
        if not sk.same_topology(first) or not np.array_equal(sk.end_sites, first.end_sites):
            raise ValueError(f"{p.name or 'a walk'}: its joints {sk.names} or End Sites differ from "
                             f"those of {poses[0].name or 'the first walk'} ({first.names})")
    offsets = np.mean([p.translations.mean(axis=0) for p in poses], axis=0)
    ends = np.mean([p.skeleton.end_offsets for p in poses], axis=0)
    return first.replace(offsets=offsets, end_offsets=ends)


def leg_length(skeleton: Skeleton, offsets: np.ndarray, root: int, foot: int) -> float:
    """Length of the bone chain from the body root down to the foot, file units."""
    return float(sum(np.linalg.norm(offsets[j]) for j in skeleton.chain(root, foot)))


def fold_above_root(pose: Pose, root: int) -> Pose:
    """The walk with the joints above its body root (a still dummy root, a reference node) made
    neutral: no rotation, their own offsets, and whatever they placed and turned the body by moved
    into the body root's own rotation and translation. The body moves exactly as before; a take
    whose dummy root is turned or moved scores as the same take without it."""
    parent = int(pose.skeleton.parents[root])
    if parent < 0:
        return pose
    glob_r, glob_p = pose.global_transforms()
    rot = pose.rotations.copy()
    above = [j for j in range(pose.skeleton.n_joints) if j != root and root in _below(pose.skeleton, j)]
    rot[:, above] = [0.0, 0.0, 0.0, 1.0]
    neutral = pose.replace(rotations=rot)
    _, base = neutral.global_transforms()
    trans = pose.translations.copy()
    trans[:, root] = glob_p[:, root] - base[:, parent]
    rot[:, root] = Rotation.from_matrix(glob_r[:, root]).as_quat()
    return pose.replace(rotations=rot, translations=trans)


def _below(skeleton: Skeleton, j: int) -> set[int]:
    """Joints below joint j (parents before children, BVH order)."""
    out = {j}
    for k in range(j + 1, skeleton.n_joints):
        if int(skeleton.parents[k]) in out:
            out.add(k)
    return out - {j}


def retarget(pose: Pose, canonical: Skeleton, root: int, foot: int) -> Pose:
    """The walk on the canonical skeleton, joint rotations unchanged but above the body root.

    Every joint but the body root takes the canonical offset; the body root's translation is
    scaled by canonical / own leg length, so feet stay on the floor and strides keep their
    proportion to the leg. Joints above the body root are folded into it (:func:`fold_above_root`).
    """
    if not pose.skeleton.same_topology(canonical):
        raise ValueError(f"{pose.name or 'walk'}: its joints do not match the canonical skeleton")
    own = pose.translations
    scale = leg_length(canonical, canonical.offsets, root, foot) / leg_length(canonical, own.mean(axis=0), root, foot)
    trans = np.broadcast_to(canonical.offsets, own.shape).copy()
    folded = fold_above_root(pose, root)
    trans[:, root] = folded.translations[:, root] * scale
    return folded.replace(skeleton=canonical, translations=trans)
