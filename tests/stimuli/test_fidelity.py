"""Every stimulus set carries its fidelity report; on the real takes the paper protocol meets issue 9's numbers."""
import csv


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


def test_originals_and_m0_are_never_cleaned_and_cleaned_arms_stay_out_of_the_body(demo_set):
    """Judged by the capsule body (stimuli/body.py), against the recorded walkers' own clearances."""
    pop = demo_set.manifest["population"]["clearance_cm"]
    originals = {e["walker"]: e for e in demo_set.manifest["stimuli"] if e["m"] is None}
    for e in demo_set.manifest["stimuli"]:
        if e["m"] is None or e["m"] == 0.0:
            assert "cleanup" not in e and "quality_before_fix" not in e, e["id"]
            continue
        for k in ("upper_arm", "forearm"):
            least = min(pop[k], originals[e["walker"]]["clearance"][k])
            assert e["clearance"][k] >= least - 0.5, (e["id"], k)


def test_the_paper_protocol_on_the_real_takes_is_faithful(targets_set):
    s = targets_set.manifest["fidelity"]
    print({k: round(v, 4) if isinstance(v, float) else v for k, v in s.items()})
    assert s["scale_error_median"] < 0.05
    assert s["cosine_median"] > 0.98
    assert s["mean_walk_scale_max"] < 0.05
    assert s["m0_walkers"] == 175
    assert s["m0_duration_error_max"] < 0.01
    assert s["m0_joint_distance_cm_max"] < 1.0
    assert s["m0_skate_excess_cm_median"] <= 0.5
    stimuli = targets_set.manifest["stimuli"]
    moved = [e["cleanup"]["points_max_cm"] for e in stimuli if e["m"] == 4.0]
    assert min(moved) > 0  # there was something to correct
    assert targets_set.manifest["verdict"]["beyond"] == 0
