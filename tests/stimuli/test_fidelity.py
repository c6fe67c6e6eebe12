"""Every stimulus set carries its fidelity report; on the real takes the paper protocol meets issue 9's numbers."""
import csv

import numpy as np

from synthesis.clearance import Arm, clear_torso, spine_distance


def test_the_demo_set_has_a_fidelity_report(demo_set, demo_protocol):
    rows = list(csv.DictReader(open(demo_set.path / "fidelity.csv")))
    targets, levels = demo_set.targets, demo_protocol.stimuli.levels
    walkers = [w["name"] for w in demo_set.manifest["walkers"]]
    by_key = {(r["walker"], float(r["m"])): r for r in rows}
    assert len(by_key) == len(rows) == len(targets) * (len(levels) - 1) + len(walkers)
    for t in targets:
        for m in levels:
            r = by_key[(t, m)]
            assert r["scale"] != ""
            assert (r["cosine"] == "") == (m == -4.0)
    for w in walkers:
        assert float(by_key[(w, 0.0)]["joint_distance_cm"]) < 1.0
    assert "## Fidelity to the walker" in (demo_set.path / "quality.md").read_text()
    summary = demo_set.manifest["fidelity"]
    assert summary["m0_duration_error_max"] < 0.01 and summary["m0_walkers"] == len(walkers)


def test_cleaned_demo_stimuli_keep_hands_out_and_originals_and_m0_are_never_cleaned(demo_set):
    by_walker = {e["walker"]: e for e in demo_set.manifest["stimuli"] if e["m"] is None}
    for e in demo_set.manifest["stimuli"]:
        if e["m"] is None or e["m"] == 0.0:
            assert "cleanup" not in e and "quality_before_fix" not in e, e["id"]
            continue
        own = by_walker[e["walker"]]["quality"]["hand_torso_cm"]
        assert e["quality"]["hand_torso_cm"] >= min(10.0, own) - 0.1, e["id"]


def test_clear_torso_pushes_hands_out_and_keeps_bones():
    n = 40
    t = np.arange(n) / n
    root = np.zeros((n, 3))
    neck = np.tile([0.0, 50.0, 0.0], (n, 1))
    shoulder = np.tile([18.0, 45.0, 0.0], (n, 1))
    # a rigid arm (28 and 25 cm) whose forearm swings in across the body, the hand 5.7 cm from the spine at mid-loop
    elbow = shoulder + 28 * np.array([0.0, -np.cos(0.3), np.sin(0.3)])
    swing = 1.9 * np.sin(np.pi * t) ** 2
    hand = elbow + 25 * np.stack([-np.sin(swing), np.zeros(n), np.cos(swing)], axis=1)
    tip = hand + [0, -8.0, 0]
    points = np.stack([root, neck, shoulder, elbow, hand, tip], axis=1)
    out = clear_torso(points, [Arm(2, 3, 4, (5,))], root=0, neck=1, radius=10.0)
    before, _ = spine_distance(points[:, 4], root, neck)
    after, _ = spine_distance(out[:, 4], root, neck)
    assert before.min() < 6 and after.min() >= 10.0
    upper = np.linalg.norm(out[:, 3] - out[:, 2], axis=1)
    lower = np.linalg.norm(out[:, 4] - out[:, 3], axis=1)
    moved = np.any(out != points, axis=(1, 2))
    assert np.allclose(upper[moved], np.linalg.norm(points[:, 3] - points[:, 2], axis=1).mean(), atol=1e-6)
    assert np.allclose(lower[moved], np.linalg.norm(points[:, 4] - points[:, 3], axis=1).mean(), atol=1e-6)
    np.testing.assert_allclose(out[:, 5] - out[:, 4], points[:, 5] - points[:, 4], atol=1e-9)  # the tip rides along
    assert (~moved).sum() > 10 and np.array_equal(out[~moved], points[~moved])


def test_the_paper_protocol_on_the_real_takes_is_faithful(real_paper_set):
    s = real_paper_set.manifest["fidelity"]
    print({k: round(v, 4) if isinstance(v, float) else v for k, v in s.items()})
    assert s["scale_error_median"] < 0.05
    assert s["cosine_median"] > 0.98
    assert s["mean_walk_scale_max"] < 0.05
    assert s["m0_walkers"] == 175
    assert s["m0_duration_error_max"] < 0.01
    assert s["m0_joint_distance_cm_max"] < 1.0
    assert s["m0_skate_excess_cm_median"] <= 0.5
    stimuli = real_paper_set.manifest["stimuli"]
    before = [e["quality_before_fix"]["hand_in_torso_frames"] for e in stimuli if e["m"] == 4.0]
    assert sum(before) > 0  # there was something to correct
    assert real_paper_set.manifest["verdict"]["beyond"] == 0
