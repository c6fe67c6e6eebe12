"""Walks a person could do (issue 17), on the 175 real takes with every walker a target, m = -4..4:
1575 synthesised stimuli, judged from their points by the set's independent measures
(stimuli/measures.py, stimuli/population.py), with the issue's numbers as the assertions."""
import csv

import numpy as np
import pytest

from stimuli.population import CYCLE_FACTORS, EXTENSION_DEG, SPEED_FACTOR


@pytest.fixture(scope="module")
def entries(every_walker_set):
    stimuli = every_walker_set.manifest["stimuli"]
    return {(e["walker"], e["m"]): e for e in stimuli}


def _synthesised(entries):
    return [e for (w, m), e in entries.items() if m is not None]


def test_every_stimulus_lies_within_a_person(every_walker_set, entries):
    man = every_walker_set.manifest
    pop = man["population"]
    synthesised = _synthesised(entries)
    assert len(synthesised) == 175 * 9
    print(man["verdict"]["line"])
    assert man["verdict"]["beyond"] == 0
    (k_lo, k_hi), (e_lo, e_hi), (c_lo, c_hi) = pop["knee_deg"], pop["elbow_deg"], pop["cycle_s"]
    m = lambda key: np.array([e["measures"][key] for e in synthesised])
    print(f"knees {m('knee_min_deg').min():.1f} to {m('knee_max_deg').max():.1f} (recorded {k_lo:.1f} to {k_hi:.1f}); "
          f"elbows {m('elbow_min_deg').min():.1f} to {m('elbow_max_deg').max():.1f} (recorded {e_lo:.1f} to {e_hi:.1f}); "
          f"bones at most {max(e['speed_ratio'] for e in synthesised):.2f} times the fastest recorded; cycles "
          f"{m('cycle_s').min():.2f}-{m('cycle_s').max():.2f} s (recorded {c_lo:.2f}-{c_hi:.2f})")
    # no knee or elbow extended more than 5 degrees past the most extended recorded walker
    assert m("knee_min_deg").min() >= k_lo - EXTENSION_DEG
    assert m("elbow_min_deg").min() >= e_lo - EXTENSION_DEG
    # no forearm folded past the recorded maximum
    assert m("elbow_max_deg").max() <= e_hi
    # joint angular speeds within 1.5 times the recorded maximum
    assert max(e["speed_ratio"] for e in synthesised) <= SPEED_FACTOR
    # cycle durations within [0.8, 1.25] of the recorded range
    assert CYCLE_FACTORS[0] * c_lo <= m("cycle_s").min() and m("cycle_s").max() <= CYCLE_FACTORS[1] * c_hi
    # every cycle alternating feet
    assert m("alternates").all()
    for e in synthesised:
        own = entries[(e["walker"], None)]["quality"]
        # feet not under the floor (or not lower than the walker's own recording), hands out of the torso
        assert e["quality"]["lowest_cm"] >= min(0.0, own["lowest_cm"]) - 0.5, e["id"]
        assert e["quality"]["hand_torso_cm"] >= min(10.0, own["hand_torso_cm"]) - 0.1, e["id"]


def test_every_output_reads_back_and_keeps_the_exaggeration(every_walker_set):
    rows = list(csv.DictReader(open(every_walker_set.path / "fidelity.csv")))
    past = [r for r in rows if float(r["m"]) > 0]
    # every synthesised walk (but the mean walk, which has no direction) went back through scores()
    assert all(r["scale"] != "" for r in rows if float(r["m"]) != -4.0)
    kept = np.array([float(r["survival_scores"]) for r in past])
    free = np.array([float(r["survival_scores"]) for r in past if r["limits_bind"] == "False"])
    points = np.array([float(r["survival_positions"]) for r in past])
    by_m = {m: np.median([float(r["survival_scores"]) for r in past if float(r["m"]) == m]) for m in (1.0, 2.0, 3.0, 4.0)}
    print(f"kept of the intended exaggeration: scores median {np.median(kept):.3f} (per level "
          f"{ {m: round(v, 3) for m, v in by_m.items()} }), points median {np.median(points):.3f}; where no limit binds "
          f"({len(free)} of {len(past)}) at least {free.min():.3f}")
    assert free.size and free.min() > 0.9
    assert np.median(kept) > 0.9


def test_the_recorded_walk_is_shown_as_recorded(every_walker_set, entries):
    """The walk shown alone and m = 0 are the recording: never cleaned, and m = 0 within the
    pipeline's own error (angles within 2 degrees at the 95th percentile and never more than 10,
    points within 1 cm at the 95th percentile)."""
    for (walker, m), e in entries.items():
        if m is None or m == 0.0:
            assert "cleanup" not in e
    rows = [r for r in csv.DictReader(open(every_walker_set.path / "fidelity.csv")) if float(r["m"]) == 0.0]
    p95 = np.array([float(r["recorded_angle_p95_deg"]) for r in rows])
    worst = np.array([float(r["recorded_angle_max_deg"]) for r in rows])
    points = np.array([float(r["recorded_points_p95_cm"]) for r in rows])
    print(f"m = 0 against the recording: angles p95 {p95.max():.2f} deg (max {worst.max():.2f}), points p95 "
          f"{points.max():.2f} cm")
    assert len(rows) == 175
    assert p95.max() <= 2.0 and worst.max() <= 10.0 and points.max() <= 1.0


def test_the_clean_up_never_straightens_or_flips_a_knee_and_plants_feet_as_the_walker_does(entries):
    """Judged by the flat foot's slide in mid-stance (gait events from the feet), not by the clean-up's
    height rule: its target is the walker's own recorded foot, so the clean-up brings each stimulus's
    slide towards the walker's, and lowers it where exaggeration raised it most (m = 4)."""
    gap_before, gap_after, at4, changed = [], [], [], []
    for e in _synthesised(entries):
        if "cleanup" not in e:
            continue
        own = entries[(e["walker"], None)]["measures"]
        # never past the walker's own extension, nor past what the synthesis made
        assert e["measures"]["knee_min_deg"] >= min(own["knee_min_deg"], e["measures_before_fix"]["knee_min_deg"]) - 0.5
        before, after = e["measures_before_fix"]["stance_slide_cm"], e["measures"]["stance_slide_cm"]
        gap_before.append(abs(before - own["stance_slide_cm"]))
        gap_after.append(abs(after - own["stance_slide_cm"]))
        if e["m"] == 4.0:
            at4.append((before, after))
        changed.append(e["cleanup"]["knee_max_deg"])
    at4 = np.array(at4)
    print(f"mid-stance slide against the walker's own: {np.median(gap_before):.2f} -> {np.median(gap_after):.2f} cm "
          f"(median); at m = 4 {np.median(at4[:, 0]):.2f} -> {np.median(at4[:, 1]):.2f} cm per stance; knees changed "
          f"by at most {max(changed):.1f} deg (feet lifted off the floor; the follow swings legs whole)")
    assert np.median(gap_after) < np.median(gap_before)
    assert np.median(at4[:, 1]) < np.median(at4[:, 0])
