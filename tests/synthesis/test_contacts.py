"""The feet's clean-up (synthesis/contacts.py) and the contact timing it takes (GaitSpace.contact_pattern),
on the built-in walkers: judged by the feet's own gait events and the flat foot's slide in mid-stance
(stimuli/measures.py), not by the contact timing the clean-up holds."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stimuli.clips import Figure, loop_points
from stimuli.measures import measure_clip
from synthesis import Pose
from synthesis.contacts import plant_feet


@pytest.fixture(scope="module")
def parts(demo_space):
    f = Figure.of(demo_space)
    return f.keep, f.names, f.parents, f.parts


def _knee_angles(p, legs):
    out = []
    for leg in legs:
        u, v = p[:, leg.knee] - p[:, leg.hip], p[:, leg.ankle] - p[:, leg.knee]
        out.append(np.degrees(np.arccos(np.clip(np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v,
            axis=1), -1, 1))))
    return np.stack(out, axis=1)


def test_each_foot_stands_from_its_heel_strike_to_its_toe_off(demo_space):
    for w in demo_space.walks_[:8]:
        c = demo_space.contact_pattern(w)  # (n_ref, 2, 2)
        stands = c.any(axis=2)[:-1].mean(axis=0)
        assert np.all((stands > 0.5) & (stands < 0.75)), (w.name, stands)  # walking: 55-70 % of the cycle
        assert np.all(c[..., 0].mean(axis=0) > 0.2) and np.all(c[..., 1].mean(axis=0) > 0.2)  # heel and toes both


def _walker_at_m0(demo_space, keep, k: int, rate: float):
    """Walker k's m = 0 clip as figure points looped at `rate`, and its contacts per frame."""
    syn = demo_space.synthesise(demo_space.walks_[k], 0.0)
    pts, _ = loop_points(Pose.from_motion(syn.motion), rate, keep)
    n = len(pts)
    return pts, syn.contact_at(np.arange(n) / n * syn.times[-1])


def test_a_sliding_stance_foot_is_planted_and_no_knee_changes(demo_space, parts):
    keep, names, parents, fig = parts
    rate = 60.0
    pts, contact = _walker_at_m0(demo_space, keep, 0, rate)
    n = len(pts)
    # slide each stance foot: swing the leg about the hip by a few degrees that change during its stance
    slid = pts.copy()
    for k, leg in enumerate(fig.legs):
        on = contact[:, k].any(axis=1).astype(float)
        angle = np.radians(6.0) * on * np.sin(2 * np.pi * 3 * np.arange(n) / n)
        turn = Rotation.from_rotvec(angle[:, None] * [1.0, 0.0, 0.0])
        for p in (leg.knee, leg.ankle, *leg.foot):
            slid[:, p] = pts[:, leg.hip] + turn.apply(pts[:, p] - pts[:, leg.hip])
    before = measure_clip(slid, fig, parents, rate)[0]
    planted, belt = plant_feet(slid, list(fig.legs), fig.root, contact, rate=rate)
    after = measure_clip(planted, fig, parents, rate)[0]
    recorded = measure_clip(pts, fig, parents, rate)[0]
    print(f"slide per stance: recorded {recorded.stance_slide_max_cm:.2f}, slid {before.stance_slide_max_cm:.2f}, "
          f"planted {after.stance_slide_max_cm:.2f} cm")
    assert before.stance_slide_max_cm > recorded.stance_slide_max_cm + 5.0
    assert after.stance_slide_max_cm <= recorded.stance_slide_max_cm + 0.5
    np.testing.assert_allclose(_knee_angles(planted, fig.legs), _knee_angles(slid, fig.legs), atol=1e-6)
    assert belt[0] == 0.0 and belt[1] > 0  # a belt along +Z only: the walk goes straight ahead


def test_feet_that_already_stand_are_left_standing(demo_space, parts):
    keep, names, parents, fig = parts
    rate = 60.0
    pts, contact = _walker_at_m0(demo_space, keep, 1, rate)
    planted, _ = plant_feet(pts, list(fig.legs), fig.root, contact, rate=rate)
    rel = lambda p: p - p[:, fig.root:fig.root + 1]
    # the body's shape is kept exactly up to the legs' small holds; the walker's own feet barely move
    assert np.abs(rel(planted) - rel(pts))[:, list(fig.spine)].max() < 1e-9
    assert measure_clip(planted, fig, parents, rate)[0].stance_slide_max_cm <= \
        measure_clip(pts, fig, parents, rate)[0].stance_slide_max_cm + 0.5
