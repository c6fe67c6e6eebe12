"""Known answers for the gait measures: stride length, foot skating, belt speed and walking in place,
on motions built so that the right number is known before the code runs."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis.contacts import belt_speed, foot_skate
from synthesis.inplace import walk_in_place
from synthesis.timing import stride_length

FPS = 60.0


def _feet_in_place(amplitude: float, period_s: float, cycles: int = 2) -> np.ndarray:
    """(F, 3, 3) positions of a root and two feet walking in place facing +Z: each foot swings
    z = +-amplitude sin(2 pi t / T) about the root, so each foot is `2 amplitude` ahead of the
    other at its heel strike (its most forward point) and a stride is 4 amplitude."""
    n = int(round(cycles * period_s * FPS))
    t = np.arange(n + 1) / FPS
    z = amplitude * np.sin(2 * np.pi * t / period_s)
    pos = np.zeros((n + 1, 3, 3))
    pos[:, 0] = [0.0, 90.0, 0.0]
    pos[:, 1, 0], pos[:, 1, 2] = 10.0, z
    pos[:, 2, 0], pos[:, 2, 2] = -10.0, -z
    return pos


@pytest.mark.parametrize("amplitude,period", [(30.0, 1.1), (18.0, 0.9), (40.0, 1.4)])
def test_stride_length_of_a_sinusoidal_walk_in_place_is_four_amplitudes(amplitude, period):
    pos = _feet_in_place(amplitude, period)
    assert stride_length(pos, 0, (1, 2), FPS) == pytest.approx(4 * amplitude, rel=2e-3)


def _treadmill_foot(speed: float, slide_x: float, frames: int = 120) -> np.ndarray:
    """(F, 1, 3) one foot on a belt at `speed` cm/s: on the floor for the first half of the loop,
    moving back with the belt (and sideways by `slide_x` cm over the contact), lifted 10 cm in the
    second half and carried forward again."""
    half = frames // 2
    foot = np.zeros((frames, 1, 3))
    contact = np.arange(half)
    foot[:half, 0, 2] = 30.0 - speed * contact / FPS
    foot[:half, 0, 0] = slide_x * contact / (half - 1)
    back = np.linspace(foot[half - 1, 0, 2], 30.0, frames - half + 2)[1:-1]
    foot[half:, 0, 2] = back
    foot[half:, 0, 0] = np.linspace(slide_x, 0.0, frames - half + 2)[1:-1]
    foot[half:, 0, 1] = 10.0
    return foot


@pytest.mark.parametrize("speed", [60.0, 110.0])
def test_a_foot_that_moves_with_the_belt_does_not_skate_and_the_belt_speed_is_found(speed):
    foot = _treadmill_foot(speed, 0.0)
    assert belt_speed([foot], FPS) == pytest.approx(speed, rel=1e-9)
    mean, worst = foot_skate(foot, speed, FPS)
    assert mean == pytest.approx(0.0, abs=1e-9) and worst == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("slide", [0.5, 3.0, 8.0])
def test_a_sideways_slide_during_contact_is_the_skating(slide):
    foot = _treadmill_foot(80.0, slide)
    mean, worst = foot_skate(foot, 80.0, FPS)
    assert mean == pytest.approx(slide, rel=1e-9) and worst == pytest.approx(slide, rel=1e-9)
    # the same slide measured at a wrong belt speed is more
    assert foot_skate(foot, 100.0, FPS)[0] > slide


def test_walking_in_place_takes_out_exactly_the_travel_and_heading(demo_space, demo):
    """A walker's cut, turned to 37 degrees and moved 3 m away, walks in place exactly as it does
    unturned; the travel is gone (first and last frames meet) and the floor track is centred."""
    s = demo_space
    walk = s.walks_[0]
    cut = walk.cut
    turned = Rotation.from_euler("y", 37, degrees=True)
    root = s.root_
    assert cut.skeleton.parents[root] == -1  # the body root's rotation and translation are global
    rotations, translations = cut.rotations.copy(), cut.translations.copy()
    rotations[:, root] = (turned * Rotation.from_quat(cut.rotations[:, root])).as_quat()
    translations[:, root] = turned.apply(cut.translations[:, root]) + np.array([300.0, 0.0, -120.0])
    moved = cut.replace(rotations=rotations, translations=translations)
    a = walk_in_place(cut, root, s.sides_).positions()
    b = walk_in_place(moved, root, s.sides_).positions()
    np.testing.assert_allclose(b, a, atol=1e-6)
    track = a[:, root][:, [0, 2]]
    np.testing.assert_allclose(track.mean(axis=0), 0.0, atol=1e-9)
    assert np.linalg.norm(a[-1] - a[0], axis=-1).max() < 1e-6
