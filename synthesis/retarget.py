"""One character for everyone (paper 3.1): put every walk on one canonical skeleton."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .pose import Pose
from .skeleton import Skeleton

# an End Site shorter than this (cm) is no tip: a figure draws none
STUB_CM = 1.0


def canonical_skeleton(poses: Sequence[Pose]) -> Skeleton:
    """The mean skeleton of walks that share one topology.

    Each joint's offset is its mean local translation (OFFSET, or the mean of its position
    channels) averaged over walks. An End Site is the mean of the walks that have it (STUB_CM or
    longer) where at least half of them do, and none (zero length) otherwise: a tip most walks lack
    would be a stub every figure carries. The channel layout is the first walk's. Raises ValueError naming the first
    walk whose joints differ from the first's.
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
    each = np.stack([p.skeleton.end_offsets for p in poses])  # (walks, E, 3)
    has = np.linalg.norm(each, axis=-1) >= STUB_CM
    ends = np.where((has.mean(axis=0) >= 0.5)[:, None],
                    np.sum(each * has[..., None], axis=0) / np.maximum(has.sum(axis=0), 1)[:, None], 0.0)
    return first.replace(offsets=offsets, end_offsets=ends)


def leg_length(skeleton: Skeleton, offsets: np.ndarray, root: int, foot: int) -> float:
    """Length of the bone chain from the body root down to the foot, file units."""
    return float(sum(np.linalg.norm(offsets[j]) for j in skeleton.chain(root, foot)))


def retarget(pose: Pose, canonical: Skeleton, root: int, foot: int) -> Pose:
    """The walk on the canonical skeleton (both the figure's, :mod:`synthesis.figure`), joint
    rotations unchanged.

    Every joint but the body root takes the canonical offset; the body root's translation is
    scaled by canonical / own leg length, so feet stay on the floor and strides keep their
    proportion to the leg.
    """
    if not pose.skeleton.same_topology(canonical):
        raise ValueError(f"{pose.name or 'walk'}: its joints do not match the canonical skeleton")
    own = pose.translations
    scale = leg_length(canonical, canonical.offsets, root, foot) / leg_length(canonical, own.mean(axis=0), root, foot)
    trans = np.broadcast_to(canonical.offsets, own.shape).copy()
    trans[:, root] = own[:, root] * scale
    return pose.replace(skeleton=canonical, translations=trans)
