"""`Motion`: a skeleton plus per-frame channel values, with forward kinematics."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .skeleton import Skeleton

# scipy's rotations and the compiled kinematics are imported where a walk is first posed: a command
# that only lists or digests takes (a rebuild from the cache) never loads them (0.45 s)


@dataclass(frozen=True, eq=False)
class Motion:
    """An animation exactly as a BVH file holds it.

    skeleton: the hierarchy and channel layout.
    channels: (frames, skeleton.n_channels) values in file order; positions in file units (cm for
        the bundled data), rotations in degrees, Euler angles intrinsic in each joint's own order.
    fps: frames per second (1 / Frame Time).
    name: a label (file stem for files read from disk).
    """

    skeleton: Skeleton
    channels: np.ndarray
    fps: float
    name: str = ""

    def __post_init__(self) -> None:
        ch = np.asarray(self.channels, dtype=float)
        if ch.ndim != 2 or ch.shape[1] != self.skeleton.n_channels:
            raise ValueError(f"channels must have shape (frames, {self.skeleton.n_channels}), got {ch.shape}")
        if not np.all(np.isfinite(ch)):
            raise ValueError("channels must be finite")
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        ch.setflags(write=False)
        object.__setattr__(self, "channels", ch)

    # ------------------------------------------------------------------ basic facts
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.skeleton.names

    @property
    def n_frames(self) -> int:
        return self.channels.shape[0]

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.n_frames - 1) / self.fps

    # ------------------------------------------------------------------ local pose
    @cached_property
    def _local_matrices(self) -> np.ndarray:
        sk = self.skeleton
        mats = np.broadcast_to(np.eye(3), (self.n_frames, sk.n_joints, 3, 3)).copy()
        for seq, (joints, cols) in sk.rotation_layout.items():
            mats[:, joints] = euler_matrices(seq, self.channels[:, cols])
        return mats

    @cached_property
    def _rotations(self) -> np.ndarray:
        sk = self.skeleton
        quat = np.zeros((self.n_frames, sk.n_joints, 4))
        quat[..., 3] = 1.0
        for seq, (joints, cols) in sk.rotation_layout.items():
            angles = self.channels[:, cols].reshape(self.n_frames, len(joints), len(seq))
            quat[:, joints] = euler_quaternions(seq, angles)
        quat.setflags(write=False)
        return quat

    def rotations(self) -> np.ndarray:
        """(frames, joints, 4) local rotations as unit quaternions, scalar last (scipy's order).
        Converted once per motion (the channels cannot change): a take is posed again for every
        space, level and check it goes through."""
        return self._rotations.copy()

    def translations(self) -> np.ndarray:
        """(frames, joints, 3) local joint translations: OFFSET with position channels replacing components."""
        sk = self.skeleton
        t = np.broadcast_to(sk.offsets, (self.n_frames, sk.n_joints, 3)).copy()
        joints, axes, cols = sk.position_layout
        t[:, joints, axes] = self.channels[:, cols]
        return t

    # ------------------------------------------------------------------ forward kinematics
    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotation matrices (frames, joints, 3, 3) and positions (frames, joints, 3)."""
        from .kinematics import forward_kinematics
        return forward_kinematics(self.skeleton.parents, self._local_matrices, self.translations())

    def positions(self, end_sites: bool = False) -> np.ndarray:
        """(frames, joints, 3) global joint positions in file units.

        With end_sites=True the End Sites follow the joints: (frames, joints + end sites, 3).
        """
        glob_r, glob_p = self.global_transforms()
        if not end_sites or len(self.skeleton.end_sites) == 0:
            return glob_p
        from .kinematics import end_site_positions
        ends = end_site_positions(glob_r, glob_p, self.skeleton.end_sites, self.skeleton.end_offsets)
        return np.concatenate([glob_p, ends], axis=1)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_pose(cls, skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray, fps: float,
                  *, name: str = "") -> "Motion":
        """Build a motion from local rotations (frames, joints, 4 quaternions xyzw) and local
        translations (frames, joints, 3, file units); only components that have channels are stored.

        Euler angles are unwrapped over time so that curves in an animation editor stay continuous.
        """
        from scipy.spatial.transform import Rotation
        rotations = np.asarray(rotations, dtype=float)
        translations = np.asarray(translations, dtype=float)
        n = rotations.shape[0]
        ch = np.zeros((n, skeleton.n_channels))
        for seq, (joints, cols) in skeleton.rotation_layout.items():
            if len(seq) != 3:
                raise ValueError(f"joints {[skeleton.names[j] for j in joints]} have rotation channels {seq!r}; "
                                 "a general rotation needs three")
            r = Rotation.from_quat(rotations[:, joints].reshape(-1, 4))
            angles = r.as_euler(seq, degrees=True).reshape(n, len(joints), 3)
            ch[:, cols] = np.unwrap(angles, period=360.0, axis=0)
        joints, axes, cols = skeleton.position_layout
        ch[:, cols] = translations[:, joints, axes]
        return cls(skeleton, ch, fps, name)


_AXIS = {"X": 0, "Y": 1, "Z": 2}


def euler_quaternions(seq: str, angles: np.ndarray) -> np.ndarray:
    """Unit quaternions (scalar last) of Euler angles in degrees, (..., len(seq)) -> (..., 4): upper
    case intrinsic, lower case extrinsic, as ``Rotation.from_euler(seq, angles, degrees=True).as_quat()``
    to the last bit (tested), which takes 1.4 us a rotation (7 ms a take) against this one's 0.3."""
    half = np.radians(angles) / 2.0
    c, s = np.cos(half), np.sin(half)
    out = None
    for k, axis in enumerate(seq):
        q = np.zeros(angles.shape[:-1] + (4,))
        q[..., _AXIS[axis.upper()]] = s[..., k]
        q[..., 3] = c[..., k]
        # intrinsic: each turn about the axes as already turned (on the right)
        out = q if out is None else _quat_product(out, q) if axis.isupper() else _quat_product(q, out)
    return out


def _quat_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # synthesis.pose.compose is the same product (pose is above this module); this one sums in
    # scipy's order, so a take's rotations are scipy's bit for bit and its stimuli unchanged
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + bw * ax + ay * bz - az * by, aw * by + bw * ay + az * bx - ax * bz,
                     aw * bz + bw * az + ax * by - ay * bx, aw * bw - (ax * bx + ay * by + az * bz)], axis=-1)


def euler_matrices(seq: str, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices of intrinsic Euler angles in degrees, (..., len(seq)) -> (..., 3, 3).

    Same result as ``Rotation.from_euler(seq.upper(), angles, degrees=True).as_matrix()``
    (tested), several times faster for the many small batches BVH files hold.
    """
    rad = np.radians(angles)
    c, s = np.cos(rad), np.sin(rad)
    out = None
    for k, axis in enumerate(seq.upper()):
        a = _AXIS[axis]
        b, d = (a + 1) % 3, (a + 2) % 3
        m = np.zeros(angles.shape[:-1] + (3, 3))
        m[..., a, a] = 1.0
        m[..., b, b] = c[..., k]
        m[..., d, d] = c[..., k]
        m[..., b, d] = -s[..., k]
        m[..., d, b] = s[..., k]
        out = m if out is None else out @ m
    return out
