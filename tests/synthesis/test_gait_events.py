import numpy as np
import pytest

from synthesis import GaitCycleError, Pose, demo_walkers
from synthesis.demo import demo_skeleton
from synthesis.gait_events import find_feet, heel_strikes, steady_pairs
from synthesis.inplace import body_sides, face_forward


@pytest.mark.parametrize("left,right", [("Foot_L", "Foot_R"), ("LeftFoot", "RightFoot"), ("l_ankle", "r_ankle"),
                                        ("mixamorig:LeftFoot", "mixamorig:RightFoot"), ("LFoot", "RFoot")])
def test_find_feet_by_name(left, right):
    sk = demo_skeleton()
    names = list(sk.names)
    names[names.index("Foot_L")], names[names.index("Foot_R")] = left, right
    assert find_feet(sk.replace(names=tuple(names))) == (names.index(left), names.index(right))


def test_find_feet_refuses_ambiguous_names():
    sk = demo_skeleton()
    names = [n.replace("Foot", "Part") for n in sk.names]
    with pytest.raises(ValueError, match="feet="):
        find_feet(sk.replace(names=tuple(names)))


def test_heel_strikes_of_a_demo_walk_fall_at_phase_zero():
    walk = demo_walkers(1, seed=3)[0]
    pose, _ = face_forward(Pose.from_motion(walk), 0, body_sides(walk.skeleton, find_feet(walk.skeleton)))
    ev = heel_strikes(pose.positions(), 0, find_feet(walk.skeleton), walk.fps)
    from synthesis.demo import _Walker
    cycle = _Walker(np.random.default_rng(3)).cycle * walk.fps  # frames per cycle
    steady = ev.left[(ev.left > cycle) & (ev.left < walk.n_frames - cycle)]
    assert len(steady) >= 3
    # the model's heel strike is phase 0; the kinematic estimate lies within a few frames of it
    offset = (steady / cycle) % 1.0
    offset = np.minimum(offset, 1 - offset) * cycle
    assert offset.max() < 3.0
    # right strikes half a cycle after left ones
    gap = np.array([ev.right[ev.right > s][0] - s for s in steady])
    assert np.allclose(gap / cycle, 0.5, atol=0.06)


def test_steady_cycles_avoid_start_and_stop():
    walk = demo_walkers(1, seed=1, cycles=7)[0]
    pose, _ = face_forward(Pose.from_motion(walk), 0, body_sides(walk.skeleton, find_feet(walk.skeleton)))
    cut = steady_pairs(pose.positions(), 0, find_feet(walk.skeleton), walk.fps, name=walk.name)[0]
    from synthesis.demo import _Walker
    cycle = _Walker(np.random.default_rng(1)).cycle * walk.fps
    assert cut.start > cycle * 0.9 and cut.end < walk.n_frames - 1 - cycle * 0.9
    assert cut.start < cut.right[0] < cut.middle < cut.right[1] < cut.end


def test_a_take_without_two_steady_cycles_is_named():
    walk = demo_walkers(1, seed=2, cycles=2.5)[0]
    pose, _ = face_forward(Pose.from_motion(walk), 0, body_sides(walk.skeleton, find_feet(walk.skeleton)))
    with pytest.raises(GaitCycleError, match="demo_00"):
        steady_pairs(pose.positions(), 0, find_feet(walk.skeleton), walk.fps, name=walk.name)
