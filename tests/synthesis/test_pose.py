"""Quaternion helpers and the motion's rotations against scipy's."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import Pose, demo_walkers
from synthesis.pose import compose, cross, inverse, rotate, tangent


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


def _numpy_product(a, b):
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def test_the_compiled_products_give_the_numpy_formulas_bits_broadcast():
    # the compiled kernels replaced these array formulas: a set built before and after is the same
    # file for file only where every bit is
    rng = np.random.default_rng(11)
    above, q = rng.normal(size=(30, 4, 1, 4)), rng.normal(size=(30, 4, 17, 4))
    v = rng.normal(size=(30, 4, 17, 3))
    assert np.array_equal(compose(above, q), _numpy_product(np.broadcast_to(above, q.shape), q))
    assert np.array_equal(cross(q[..., :3], v), np.cross(q[..., :3], v))
    uv = np.cross(above[..., :3], v)
    want = v + 2.0 * (above[..., 3:] * uv + np.cross(above[..., :3], uv))
    assert np.array_equal(rotate(above, v), want)
    assert compose([0, 0, 0, 1], [0, 0, 0, 1]).tolist() == [0.0, 0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="4 components on their last axis, got shape \\(5, 3\\)"):
        compose(np.zeros((5, 3)), np.zeros((5, 4)))
    with pytest.raises(ValueError, match="vectors must have 3"):
        rotate(np.zeros(4), np.zeros(4))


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
