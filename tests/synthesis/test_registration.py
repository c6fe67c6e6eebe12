import numpy as np
from scipy.spatial.transform import Rotation

from synthesis.registration import frame_distances, register, warp_from_path


def test_distance_ignores_rotation_about_vertical_and_floor_shift():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(30, 8, 3))
    turn = Rotation.from_rotvec([0, 0.7, 0])
    b = turn.apply(a.reshape(-1, 3)).reshape(a.shape) + [5.0, 0.0, -3.0]
    d = frame_distances(a, b, window=2)
    assert np.allclose(np.diag(d), 0, atol=1e-9)
    assert d[0, 15] > 0.1
    # a vertical shift is not aligned away
    lifted = a + [0, 2.0, 0]
    assert np.allclose(np.diag(frame_distances(a, lifted, 1)), 4.0)


def test_distance_matches_direct_procrustes():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(5, 4, 3)), rng.normal(size=(6, 4, 3))
    d = frame_distances(a, b, window=0)
    best = np.inf
    p, q = a[2], b[3]
    for theta in np.linspace(-np.pi, np.pi, 20001):
        r = Rotation.from_rotvec([0, theta, 0]).apply(q)
        shift = (p - r).mean(0) * [1, 0, 1]
        best = min(best, np.mean(np.sum((p - r - shift) ** 2, 1)))
    assert abs(d[2, 3] - best) < 1e-6


def test_warp_is_strictly_increasing_and_spans_the_sample():
    path = np.array([[0, 0], [1, 0], [2, 0], [3, 1], [3, 2], [3, 3], [4, 4], [5, 5]])
    w = warp_from_path(path, 6, 6)
    assert w[0] == 0 and w[-1] == 5
    assert np.all(np.diff(w) > 0)


def test_register_recovers_a_known_time_warp():
    t = np.linspace(0, 1, 80)
    ref = np.stack([np.sin(2 * np.pi * t), np.cos(4 * np.pi * t), t], axis=-1)[:, None, :] * [10, 10, 1]
    warped_t = np.linspace(0, 1, 95) ** 1.3
    sample = np.stack([np.sin(2 * np.pi * warped_t), np.cos(4 * np.pi * warped_t), warped_t], axis=-1)[:, None,
                                                                                                       :] * [10, 10, 1]
    w = register(ref, sample, window=0)
    truth = np.interp(t, warped_t, np.arange(95))
    assert np.all(np.diff(w) > 0)
    assert np.abs(w - truth)[5:-5].mean() < 1.5
