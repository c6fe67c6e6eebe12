"""Quaternion helpers and the motion's rotations against scipy's."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import Pose, demo_walkers
from synthesis.pose import compose, inverse, rotate, tangent


def test_the_quaternion_helpers_are_scipys():
    rng = np.random.default_rng(3)
    a, b = Rotation.random(500, random_state=rng), Rotation.random(500, random_state=rng)
    np.testing.assert_allclose(compose(a.as_quat(), b.as_quat()), (a * b).as_quat(), atol=1e-15)
    np.testing.assert_allclose(compose(inverse(a.as_quat()), b.as_quat()), (a.inv() * b).as_quat(), atol=1e-15)
    # broadcast: one rotation per joint against (frames, joints)
    per_joint = Rotation.random(7, random_state=rng).as_quat()
    frames = Rotation.random(35, random_state=rng).as_quat().reshape(5, 7, 4)
    want = (Rotation.from_quat(np.broadcast_to(per_joint, frames.shape).reshape(-1, 4))
            * Rotation.from_quat(frames.reshape(-1, 4))).as_quat().reshape(5, 7, 4)
    np.testing.assert_allclose(compose(per_joint, frames), want, atol=1e-15)
    v = rng.normal(size=(500, 3))
    np.testing.assert_allclose(rotate(a.as_quat(), v), a.apply(v), atol=1e-12)
    got = tangent(per_joint, frames).reshape(-1, 3)
    mean = Rotation.from_quat(np.broadcast_to(per_joint, frames.shape).reshape(-1, 4))
    np.testing.assert_allclose(got, (mean.inv() * Rotation.from_quat(frames.reshape(-1, 4))).as_rotvec(degrees=True),
                               atol=1e-9)


def test_a_motions_rotations_are_converted_once_and_handed_out_as_copies():
    motion = demo_walkers()[0]
    first = motion.rotations()
    first[:] = 0.0  # a caller's own array: the motion's stay as they are
    again = Pose.from_motion(motion).rotations
    np.testing.assert_allclose(np.linalg.norm(again, axis=-1), 1.0, atol=1e-12)
    sk = motion.skeleton
    for seq, (joints, cols) in sk.rotation_layout.items():
        want = Rotation.from_euler(seq, motion.channels[:, cols].reshape(-1, len(seq)), degrees=True).as_quat()
        np.testing.assert_allclose(again[:, joints].reshape(-1, 4), want, atol=1e-15)


@pytest.mark.parametrize("seq", ["XYZ", "ZXY", "YZX", "XZY", "ZYX", "YXZ", "XYX", "ZXZ", "xyz", "zxy", "zyx", "xzx"])
def test_euler_quaternions_are_scipys_to_the_last_bit(seq):
    from synthesis.motion import euler_quaternions
    angles = np.random.default_rng(len(seq) + ord(seq[0])).uniform(-400, 400, (50, 7, 3))
    want = Rotation.from_euler(seq, angles.reshape(-1, 3), degrees=True).as_quat().reshape(50, 7, 4)
    np.testing.assert_array_equal(euler_quaternions(seq, angles), want)
