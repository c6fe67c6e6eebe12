"""The clean-up's limb rules (synthesis/clearance.py): an arm swinging across the body is turned out
at the shoulder whole, a leg in the air out at the hip; shapes kept, turns no faster than TURN_DEG_S.
Judged here by the capsule body (stimuli/body.py), not by the rule the clean-up enforces."""
import numpy as np

from stimuli.body import BodyPoints, clearance_curves
from synthesis.clearance import TURN_DEG_S, Arm, _cone, _needed, arm_distances, clear_arms, clear_legs, leg_distances
from synthesis.contacts import Leg

NAMES = ["Hips", "Spine", "Chest", "Neck", "UpperArm_L", "LowerArm_L", "Hand_L", "UpperArm_R", "LowerArm_R",
         "Hand_R", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"]
BASE = np.array([[0, 95, 0], [0, 110, 0], [0, 125, 0], [0, 145, 0],
                 [18, 140, 0], [20, 112, 0], [20, 88, 5], [-18, 140, 0], [-20, 112, 0], [-20, 88, 5],
                 [9, 90, 0], [10, 48, 0], [10, 8, 0], [10, 0, 14], [-9, 90, 0], [-10, 48, 0], [-10, 8, 0],
                 [-10, 0, 14]], dtype=float)
SPINE, HIPS = [0, 1, 2, 3], (10, 14)
ARMS = [Arm(4, 5, 6), Arm(7, 8, 9)]
LEGS = [Leg(10, 11, 12, 13, (13,)), Leg(14, 15, 16, 17, (17,))]


def _elbow_angle(p, arm):
    u, v = p[:, arm.elbow] - p[:, arm.shoulder], p[:, arm.hand] - p[:, arm.elbow]
    return np.degrees(np.arccos(np.sum(u * v, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)))


def test_an_arm_swung_across_the_belly_is_turned_out_whole():
    n, rate = 360, 60.0
    t = np.arange(n) / n
    pts = np.repeat(BASE[None], n, axis=0)
    # the left forearm swings in front of the body and across it at mid-loop
    swing = 1.6 * np.sin(np.pi * t) ** 16
    pts[:, 6] = pts[:, 5] + 25 * np.stack([-np.sin(swing), -np.cos(swing) * 0.6, np.cos(swing) * 0.8], axis=1)
    # a little nearer than either arm comes at the loop's start
    least = np.min([arm_distances(pts[:30], a, SPINE, HIPS).min(axis=0) for a in ARMS], axis=0) - 1.0
    out = clear_arms(pts, ARMS, SPINE, HIPS, least=least, rate=rate)
    body = BodyPoints.of(NAMES)
    before = clearance_curves(pts, body, 170.0)["forearm"]
    after = clearance_curves(out, body, 170.0)["forearm"]
    # through the belly before; after, no nearer than the clean-up's allowance (a centimetre nearer than
    # the loop's start) lets it come, by the capsules' measure too
    assert before.min() < before[:30].min() - 5 and after.min() >= before[:30].min() - 1.5
    assert np.all(arm_distances(out, ARMS[0], SPINE, HIPS) >= least - 1e-6)
    np.testing.assert_allclose(_elbow_angle(out, ARMS[0]), _elbow_angle(pts, ARMS[0]), atol=1e-6)  # its shape
    np.testing.assert_allclose(np.linalg.norm(out[:, 5] - out[:, 4], axis=1), np.linalg.norm(pts[:, 5] - pts[:, 4],
                                                                                             axis=1))
    # the swing forward and back kept: the forearm's forward reach unchanged where nothing needed a turn
    moved = np.any(out != pts, axis=(1, 2))
    assert (~moved).sum() > 10 and np.array_equal(out[~moved], pts[~moved])
    assert np.array_equal(out[:, 7:10], pts[:, 7:10])  # the other arm untouched
    # the turn comes and goes no faster than TURN_DEG_S
    side = lambda p: np.degrees(np.arctan2(p[:, 5, 0] - p[:, 4, 0], -(p[:, 5, 1] - p[:, 4, 1])))
    assert np.abs(np.diff(side(out) - side(pts))).max() <= TURN_DEG_S / rate + 1e-6


def test_a_leg_in_the_air_is_turned_out_and_a_planted_one_kept():
    n, rate = 120, 60.0
    pts = np.repeat(BASE[None], n, axis=0)
    airborne = np.zeros((n, 2), dtype=bool)
    airborne[40:80, 0] = True  # the left leg swings through, crossing towards the right one
    cross = np.where(airborne[:, 0], 16 * np.sin(np.pi * (np.arange(n) - 40) / 40).clip(0), 0.0)
    pts[:, 11:14, 0] -= cross[:, None] * np.array([0.6, 1.0, 1.0])[None]
    least = np.full((7, 7), 12.0)
    out = clear_legs(pts, LEGS, least, airborne, rate=rate)
    d = leg_distances(out, LEGS)
    assert leg_distances(pts, LEGS)[airborne[:, 0]].min() < 12.0 <= d[airborne[:, 0]].min() + 1e-6
    assert np.array_equal(out[:, 14:], pts[:, 14:])  # the standing leg is not moved
    stance = ~airborne[:, 0]
    # before and after the swing the left foot stands where it stood: no turn held there
    assert np.allclose(out[stance][:, 12], pts[stance][:, 12])
    side = lambda p: np.degrees(np.arctan2(p[:, 11, 0] - p[:, 10, 0], -(p[:, 11, 1] - p[:, 10, 1])))
    assert np.abs(np.diff(side(out) - side(pts))).max() <= TURN_DEG_S / rate + 1e-6  # the turn, apart from the swing


def test_the_cone_is_the_least_curve_above_the_need_with_a_bounded_slope():
    need = np.zeros(50)
    need[10], need[30] = 5.0, 2.0
    c = _cone(need, 1.0)
    assert np.all(c >= need) and np.abs(np.diff(np.concatenate([c, c[:1]]))).max() <= 1.0 + 1e-12
    assert c[10] == 5.0 and c[14] == 1.0 and c[16] == 0.0 and c[30] == 2.0 and c[0] == 0.0


def test_the_angle_grid_a_chunk_at_a_time_gives_the_first_clear_angle_of_the_whole_grid():
    """The search stops at the first chunk with a clear angle; its answer is the whole grid's first
    clear angle (0 to 60 degrees by 0.5), 60 where none is, also where distances fall and rise again."""
    rng = np.random.default_rng(3)
    base, grow = rng.uniform(0.0, 10.0, (60, 5)), rng.uniform(-0.05, 0.4, (60, 5))
    base[:4] += 10.0  # clear unturned

    def dist_at(frames, angles):  # (k, A, 5) cm: a wave on a trend, so clear angles come and go
        return base[frames][:, None] + grow[frames][:, None] * angles[None, :, None] \
            + 1.5 * np.sin(np.radians(9.0 * angles))[None, :, None]
    least = np.full(5, 8.0)
    grid = np.arange(0.0, 60.25, 0.5)
    ok = np.all(dist_at(np.arange(60), grid) >= least, axis=2)
    whole = np.where(ok.any(axis=1), grid[np.argmax(ok, axis=1)], 60.0)
    found = _needed(dist_at, 60, least)
    np.testing.assert_array_equal(found, whole)
    assert (whole == 0).any() and (whole == 60).any() and (whole > 8).any()  # past the first chunk too
