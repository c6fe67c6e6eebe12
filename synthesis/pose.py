"""`Pose`: the working form of a walk inside the pipeline (quaternions, not Euler angles)."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from .kinematics import end_site_positions, forward_kinematics, products
from .motion import Motion
from .skeleton import Skeleton


@dataclass(frozen=True, eq=False)
class Pose:
    """Local joint rotations and translations over frames.

    rotations: (F, J, 4) unit quaternions, scalar last; translations: (F, J, 3) file units (cm).
    Converting to and from :class:`Motion` goes through Euler angles only at the file boundary.
    """

    skeleton: Skeleton
    rotations: np.ndarray
    translations: np.ndarray
    fps: float
    name: str = ""

    @classmethod
    def from_motion(cls, motion: Motion) -> "Pose":
        return cls(motion.skeleton, motion.rotations(), motion.translations(), motion.fps, motion.name)

    def to_motion(self) -> Motion:
        return Motion.from_pose(self.skeleton, self.rotations, self.translations, self.fps, name=self.name)

    @property
    def n_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def duration(self) -> float:
        return (self.n_frames - 1) / self.fps

    def replace(self, **changes) -> "Pose":
        return replace(self, **changes)

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotation matrices (F, J, 3, 3) and positions (F, J, 3)."""
        mats = Rotation.from_quat(self.rotations.reshape(-1, 4)).as_matrix().reshape(self.rotations.shape[:2] + (3, 3))
        return forward_kinematics(self.skeleton.parents, mats, self.translations)

    def positions(self, end_sites: bool = False) -> np.ndarray:
        """(F, J, 3) global joint positions (End Sites appended with end_sites=True)."""
        glob_r, glob_p = self.global_transforms()
        if not end_sites or len(self.skeleton.end_sites) == 0:
            return glob_p
        ends = end_site_positions(glob_r, glob_p, self.skeleton.end_sites, self.skeleton.end_offsets)
        return np.concatenate([glob_p, ends], axis=1)

    def sample(self, frames: np.ndarray, fps: float | None = None) -> "Pose":
        """The pose at fractional frame indices in [0, F - 1]: rotations slerped, translations linear."""
        frames = np.asarray(frames, dtype=float)
        if frames.ndim != 1 or frames.size == 0:
            raise ValueError("frames must be a non-empty 1-D array")
        if frames.min() < -1e-9 or frames.max() > self.n_frames - 1 + 1e-9:
            raise ValueError(f"frames must lie in [0, {self.n_frames - 1}], got [{frames.min()}, {frames.max()}]")
        frames = np.clip(frames, 0, self.n_frames - 1)
        if self.n_frames == 1:
            lo, w = np.zeros(len(frames), int), np.zeros(len(frames))
            hi = lo
        else:
            lo = np.minimum(np.floor(frames).astype(int), self.n_frames - 2)
            w = frames - lo
            hi = lo + 1
        rot = slerp(self.rotations[lo], self.rotations[hi], w[:, None])
        trans = self.translations[lo] * (1 - w[:, None, None]) + self.translations[hi] * w[:, None, None]
        return self.replace(rotations=rot, translations=trans, fps=self.fps if fps is None else fps)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternion products a b (..., 4), scalar last, broadcast: b turned by a, as scipy's
    ``Rotation.from_quat(a) * Rotation.from_quat(b)`` gives it (to 1e-15, tested). Compiled
    (:func:`synthesis.kinematics.products`): scipy 1.17's Rotation.__mul__ takes 1.5 ms for
    2,000 rotations, and a walk's pose vector, its limits and its seam compose thousands of times in a build."""
    return products()[0](_last(a, 4, "quaternions"), _last(b, 4, "quaternions"))


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors v (..., 3) turned by unit quaternions q (..., 4), scalar last, broadcast (scipy's
    ``Rotation.from_quat(q).apply(v)``): v + 2 w (q x v) + 2 q x (q x v)."""
    return products()[2](_last(q, 4, "quaternions"), _last(v, 3, "vectors"))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3), broadcast (numpy's cross, without its overhead in a hot loop)."""
    return products()[1](_last(a, 3, "vectors"), _last(b, 3, "vectors"))


def _last(x: np.ndarray, size: int, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != size:
        raise ValueError(f"{what} must have {size} components on their last axis, got shape {x.shape}")
    return x


def inverse(q: np.ndarray) -> np.ndarray:
    """The inverses of unit quaternions (..., 4), scalar last (their conjugates)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def tangent(means: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(..., J, 3) rotation vectors (degrees) of quaternions (..., J, 4) at per-joint means (J, 4):
    each rotation relative to its joint's mean (the pose vector's and the range's coordinates)."""
    local = compose(inverse(means), quat)
    return Rotation.from_quat(local.reshape(-1, 4)).as_rotvec(degrees=True).reshape(quat.shape[:-1] + (3,))


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of quaternions (..., 4) with weights broadcastable to (...)."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where((dot < 0)[..., None], -q1, q1)  # shortest arc
    theta = np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-9
    safe = np.where(small, 1.0, sin_t)
    a = np.where(small, 1 - w, np.sin((1 - w) * theta) / safe)
    b = np.where(small, w, np.sin(w * theta) / safe)
    out = a[..., None] * q0 + b[..., None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
