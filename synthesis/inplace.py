"""Walking in place: face +Z and take out the mean forward progression (the paper's treadmill).

The vertical axis is +Y (the BVH convention); the floor is the X-Z plane.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .pose import Pose


def travel_fit(position: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through the floor-plane (x, z) track of a point.

    position: (F, 3). Returns velocity (2,) in units per second and intercept (2,) at t = 0.
    """
    t = np.arange(len(position)) / fps
    design = np.column_stack([t, np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(design, position[:, [0, 2]], rcond=None)
    return coef[0], coef[1]


def _parent_frame(pose: Pose, root: int) -> tuple[Rotation, np.ndarray]:
    """Global rotation and position of the body root's parent (still by definition of body root)."""
    parent = int(pose.skeleton.parents[root])
    if parent < 0:
        return Rotation.identity(), np.zeros(3)
    glob_r, glob_p = pose.replace(rotations=pose.rotations[:1], translations=pose.translations[:1]).global_transforms()
    return Rotation.from_matrix(glob_r[0, parent]), glob_p[0, parent]


def move_body(pose: Pose, root: int, yaw: float, shift: np.ndarray) -> Pose:
    """Turn the whole body by `yaw` radians about +Y, then move it by shift (F, 3) globally."""
    a_rot, a_pos = _parent_frame(pose, root)
    turn = Rotation.from_rotvec([0.0, yaw, 0.0])
    local = Rotation.from_quat(pose.rotations[:, root])
    rot = pose.rotations.copy()
    rot[:, root] = (a_rot.inv() * turn * a_rot * local).as_quat()
    glob = a_pos + a_rot.apply(pose.translations[:, root])
    trans = pose.translations.copy()
    trans[:, root] = a_rot.inv().apply(turn.apply(glob) + shift - a_pos)
    return pose.replace(rotations=rot, translations=trans)


def body_track(pose: Pose, root: int) -> np.ndarray:
    """(F, 3) global position of the body root."""
    a_rot, a_pos = _parent_frame(pose, root)
    return a_pos + a_rot.apply(pose.translations[:, root])


def face_forward(pose: Pose, root: int, velocity: np.ndarray | None = None) -> Pose:
    """Rotate the walk about the vertical so it heads along +Z.

    velocity: floor-plane (x, z) direction of travel; default: the least-squares line through
    the body root's floor track.
    """
    if velocity is None:
        velocity, _ = travel_fit(body_track(pose, root), pose.fps)
    return move_body(pose, root, -np.arctan2(velocity[0], velocity[1]), np.zeros((pose.n_frames, 3)))


def walk_in_place(pose: Pose, root: int) -> Pose:
    """Face +Z and take out the steady travel of a walk cut at equal gait phases.

    The travel is the chord from the body root's first to its last floor position: for a cut
    that starts and ends at the same phase (heel strike to heel strike) this removes exactly the
    progression and keeps the periodic sway, so the first and last frames meet and the clip
    loops. Vertical bob stays; the mean floor position becomes the origin.
    """
    track = body_track(pose, root)
    chord = (track[-1] - track[0])[[0, 2]]
    faced = face_forward(pose, root, chord)
    track = body_track(faced, root)
    t = np.arange(faced.n_frames) / (faced.n_frames - 1)
    shift = np.zeros((faced.n_frames, 3))
    shift[:, [0, 2]] = -(track[0, [0, 2]] + t[:, None] * (track[-1, [0, 2]] - track[0, [0, 2]]))
    shift[:, [0, 2]] -= (track[:, [0, 2]] + shift[:, [0, 2]]).mean(axis=0)
    return move_body(faced, root, 0.0, shift)
