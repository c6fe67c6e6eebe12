"""Pose vectors: one walk on the reference timeline as one flat vector (paper eq. 1).

Per frame the vector holds, for every joint, its local rotation as three numbers, then the body
root's local translation (file units, cm). Two codings of the rotation:

- ``tangent`` (default): the rotation vector of mean^-1 * q, i.e. the rotation in the tangent
  space at that joint's mean rotation, in degrees (axis times angle). Linear maths on it cannot
  wrap around the way Euler angles do, and it has no gimbal lock near the mean.
- ``euler``: the paper's coding, the joint's Euler angles in degrees in its own channel order
  (ZXY when a joint lacks three rotation channels), unwrapped over time and across walks.

A vector of F frames is laid out frame by frame: F * (3 J + 3) numbers.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .pose import Pose, compose, tangent
from .skeleton import Skeleton

POSE_KINDS = ("tangent", "euler")


class PoseCoder:
    """Encode aligned walks (all with the same frame count) as vectors and back.

    fit(poses) learns per-joint mean rotations (tangent) or the angle branch (euler).
    """

    def __init__(self, kind: str = "tangent"):
        if kind not in POSE_KINDS:
            raise ValueError(f"pose must be one of {POSE_KINDS}, got {kind!r}")
        self.kind = kind

    def fit(self, poses: Sequence[Pose], skeleton: Skeleton, root: int) -> "PoseCoder":
        self.skeleton_ = skeleton
        self.root_ = root
        self.n_frames_ = poses[0].n_frames
        quat = np.concatenate([p.rotations for p in poses])  # (sum F, J, 4)
        n_joints = skeleton.n_joints
        if self.kind == "tangent":
            self.mean_rotations_ = np.stack([Rotation.from_quat(quat[:, j]).mean().as_quat() for j in range(n_joints)])
        else:
            self.sequences_ = []
            for j, chans in enumerate(skeleton.channels):
                seq = "".join(c[0] for c in chans if c.endswith("rotation"))
                self.sequences_.append(seq if len(seq) == 3 else "ZXY")
            self.centres_ = None  # the first walk's branch is the one every other walk is put on
            self.centres_ = self._euler(poses[0]).mean(axis=0)
        return self

    @property
    def frame_dims(self) -> int:
        return 3 * self.skeleton_.n_joints + 3

    def _euler(self, pose: Pose) -> np.ndarray:
        """(F, J, 3) Euler angles in degrees, unwrapped over time and near the fitted centres."""
        out = np.empty(pose.rotations.shape[:2] + (3,))
        for j, seq in enumerate(self.sequences_):
            out[:, j] = Rotation.from_quat(pose.rotations[:, j]).as_euler(seq, degrees=True)
        out = np.unwrap(out, period=360.0, axis=0)
        if self.centres_ is not None:
            out -= 360.0 * np.round((out.mean(axis=0) - self.centres_) / 360.0)
        return out

    def encode(self, pose: Pose) -> np.ndarray:
        """(n_frames * frame_dims,) vector of an aligned walk."""
        if pose.n_frames != self.n_frames_:
            raise ValueError(f"{pose.name or 'walk'} has {pose.n_frames} frames; the coder expects {self.n_frames_}")
        if self.kind == "tangent":
            rot = tangent(self.mean_rotations_, pose.rotations).reshape(pose.n_frames, -1)
        else:
            rot = self._euler(pose).reshape(pose.n_frames, -1)
        return np.concatenate([rot, pose.translations[:, self.root_]], axis=1).reshape(-1)

    def decode(self, vector: np.ndarray, fps: float, name: str = "") -> Pose:
        """The walk (Pose on the canonical skeleton) that a vector codes."""
        sk = self.skeleton_
        frames = np.asarray(vector, dtype=float).reshape(self.n_frames_, self.frame_dims)
        rot = frames[:, :-3].reshape(self.n_frames_, sk.n_joints, 3)
        if self.kind == "tangent":
            turn = Rotation.from_rotvec(rot.reshape(-1, 3), degrees=True).as_quat()
            quat = compose(self.mean_rotations_, turn.reshape(self.n_frames_, sk.n_joints, 4))
        else:
            quat = np.empty((self.n_frames_, sk.n_joints, 4))
            for j, seq in enumerate(self.sequences_):
                quat[:, j] = Rotation.from_euler(seq, rot[:, j], degrees=True).as_quat()
        trans = np.broadcast_to(sk.offsets, (self.n_frames_, sk.n_joints, 3)).copy()
        trans[:, self.root_] = frames[:, -3:]
        return Pose(sk, quat.reshape(self.n_frames_, sk.n_joints, 4), trans, fps, name)
