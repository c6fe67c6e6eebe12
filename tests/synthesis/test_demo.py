import numpy as np
from scipy.spatial.transform import Rotation

from synthesis import demo_walkers, read_bvh, write_bvh


def test_deterministic_for_a_seed():
    a, b = demo_walkers(3, seed=4), demo_walkers(3, seed=4)
    assert all(np.array_equal(x.channels, y.channels) for x, y in zip(a, b))
    c = demo_walkers(3, seed=5)
    assert not np.allclose(a[0].channels[:50], c[0].channels[:50])


def test_plausible_kinematics():
    walks = demo_walkers(10)
    for w in walks:
        pos = w.positions(end_sites=True)
        assert abs(pos[..., 1].min()) < 1e-6  # lowest point on the floor
        travel = np.linalg.norm((pos[-1, 0] - pos[0, 0])[[0, 2]])
        speed = travel / w.duration
        assert 70 < speed < 170  # cm/s over the take, start and stop included
        knee = w.skeleton.index("LowerLeg_L")
        angle = np.degrees(Rotation.from_quat(w.rotations()[:, knee]).magnitude())
        assert 50 < angle.max() < 80  # peak swing knee flexion
        top = len(w.joint_names) + list(w.skeleton.end_sites).index(w.skeleton.index("Head"))
        assert 150 < pos[:, top, 1].max() < 190  # top of the head: standing height, cm
    starts = np.array([w.positions()[0, 0, [0, 2]] for w in walks])
    assert np.ptp(starts, axis=0).min() > 10  # walkers start at different places


def test_bvh_export_of_a_demo_walk(tmp_path):
    w = demo_walkers(1)[0]
    write_bvh(w, tmp_path / "d.bvh")
    again = read_bvh(tmp_path / "d.bvh")
    np.testing.assert_allclose(again.positions(), w.positions(), atol=1e-4)
