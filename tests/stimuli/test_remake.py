"""The judges drive the synthesis (stimuli/remake.py): a stimulus found beyond a person is made again
with less of its walker's deviation, in the joints and frames that break the rule first.

On the built-in walkers a judge made stricter than the recorded range stands in for a walker
nobody tuned to; on outside takes (Bandai-Namco's dataset-1, other performers: skipped, with the
path, where absent) the paper protocol with extremes = "refuse" builds, and its stimuli are checked
by geometry of this file's own (sagittal knee angles, the arm's distance from the body's midline plane),
not by the judges that drove them."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from stimuli.clips import ClipMaker
from stimuli.population import FOLD_TOLERANCE_DEG
from stimuli.remake import Remaker, frame_weights

ROOT = Path(__file__).resolve().parents[2]
DATASET_1 = ROOT.parent / "shared" / "data" / "bandai-namco-dataset-1"


@pytest.fixture(scope="module")
def maker(demo_space):
    return ClipMaker.of(demo_space, 60.0, fix_feet=True, fix_arms=True)


def test_no_hold_is_the_level_and_a_whole_hold_is_the_walker(demo_space, maker):
    w = demo_space.walks_[3]
    level = maker.make(w, 3.0)
    free = maker.make(w, 3.0, np.ones(demo_space.skeleton_.n_joints))
    assert np.allclose(level.raw, free.raw, atol=1e-6)
    held = maker.make(w, 3.0, np.zeros(demo_space.skeleton_.n_joints))
    walker = maker.make(w, 0.0)
    # the pose is the walker's, on the level's timing: alike phase by phase
    from stimuli.fidelity import phase_distance
    assert phase_distance(held.raw, walker.raw) < 0.5 * phase_distance(level.raw, walker.raw)


def _walker_apart(demo_space, maker, measure: str, level: float):
    """A demo walker whose clip at `level` and recording read `measure` apart (the widest), and both values."""
    got = []
    for w in demo_space.walks_[:10]:
        judged = Remaker(maker).clip(w, level)
        assert judged[2] is None and not judged[1].why  # the demo walkers' levels are within their own range
        got.append((getattr(maker.recorded[w.name].measures, measure) - getattr(judged[1].measures, measure), w,
                    judged))
    apart, w, judged = max(got, key=lambda g: abs(g[0]) if measure == "cycle_s" else -g[0])
    return w, judged, getattr(judged[1].measures, measure), getattr(maker.recorded[w.name].measures, measure)


def test_a_stricter_fold_rule_holds_back_the_arms_in_their_frames(demo_space, maker):
    w, plain, folded, own = _walker_apart(demo_space, maker, "elbow_max_deg", 4.0)
    assert folded - own > 2.0
    # a range whose most folded forearm lies between this clip's and its walker's own (by the rule's
    # tolerance): the clip's forearms break the rule, the walker's do not
    pop = dataclasses.replace(maker.population,
                              elbow_deg=(maker.population.elbow_deg[0], 0.5 * (folded + own) - FOLD_TOLERANCE_DEG))
    strict = dataclasses.replace(maker, population=pop)
    clip, judged, remade = Remaker(strict).clip(w, 4.0)
    assert not judged.why
    assert list(remade.by) == ["forearm folded"]
    assert remade.how in ("joints in frames", "joints")
    assert set(remade.joints) <= {"UpperArm_L", "LowerArm_L", "UpperArm_R", "LowerArm_R"}
    assert remade.share < 1.0 and remade.level == 4.0
    # the legs kept all of the level: the hold is on the arms alone
    legs = [maker.figure.names.index(n) for n in ("LowerLeg_L", "LowerLeg_R", "Foot_L", "Foot_R")]
    assert np.allclose(clip.raw[:, legs], plain[0].raw[:, legs], atol=0.05)


def test_the_hold_covers_the_broken_frames_and_eases_out(demo_space, maker):
    w = demo_space.walks_[2]
    clip = maker.make(w, 2.0)
    frames = np.zeros(len(clip.points), dtype=bool)
    frames[len(frames) // 2] = True
    weights = frame_weights(clip, frames)
    at = clip.syn.times[-1] / 2
    near = np.abs(clip.syn.times - at)
    assert np.all(weights[near <= 0.1] == 1.0)
    assert np.all(weights[near >= 0.2] == 0.0)
    between = (near > 0.11) & (near < 0.19)
    assert between.any() and np.all((weights[between] > 0) & (weights[between] < 1))


def test_a_timing_break_goes_to_a_lower_level(demo_space, maker):
    w, _, cycle, own = _walker_apart(demo_space, maker, "cycle_s", 4.0)
    assert abs(own - cycle) > 0.04
    pop = maker.population
    lo, hi = pop.cycle_s
    # a range that ends halfway between this +4's cycle and its walker's own
    narrowed = (lo, 0.5 * (cycle + own)) if cycle > own else (0.5 * (cycle + own), hi)
    strict = dataclasses.replace(maker, population=dataclasses.replace(pop, cycle_s=narrowed))
    clip, judged, remade = Remaker(strict).clip(w, 4.0)
    assert not judged.why
    assert remade.how in ("level", "walker") and 0.0 <= remade.level < 4.0 and remade.joints == []


# --- outside takes: other performers of the shared sample's rig -------------------------------------------


def _outside(folder: Path) -> list[Path]:
    files = sorted(folder.glob("*.bvh"))
    if not files:
        pytest.skip(f"outside takes not found at {folder}")
    return files


def held_out_styles(files: list[Path]) -> set[str]:
    """The held-out third of dataset-1: every third style in sorted order, both of its takes."""
    styles = sorted({f.stem.rsplit("_", 1)[0] for f in files})
    return {s for i, s in enumerate(styles) if i % 3 == 2}


@pytest.fixture(scope="module")
def outside_sets(tmp_path_factory):
    """The paper protocol (extremes = "refuse") on dataset-1's 30 takes, every take a target, and on
    its held-out third alone (10 takes: a lab sample of its own)."""
    from stimuli import build_set, load_protocol, walks_from_folder
    files = _outside(DATASET_1)
    protocol = load_protocol(ROOT / "protocols" / "paper.toml")
    assert protocol.stimuli.extremes == "refuse"
    held = held_out_styles(files)
    base = tmp_path_factory.mktemp("outside")
    lab = base / "held-out"
    lab.mkdir()
    for f in files:
        if f.stem.rsplit("_", 1)[0] in held:
            (lab / f.name).symlink_to(f)
    out = {}
    for name, folder in (("all", DATASET_1), ("held-out", lab)):
        walks = walks_from_folder(folder)
        targets = sorted(m.name for m in walks.motions)[: len(walks.motions) - protocol.trial.distractors]
        out[name], _ = build_set(protocol, walks, base / f"set-{name}", targets=targets, progress=False)
    return out


def _knee_sagittal(pts: np.ndarray, hip: int, knee: int, ankle: int, lateral: np.ndarray) -> np.ndarray:
    """(F,) degrees the shank turns back from the thigh in the plane across the pelvis's left-right
    axis (positive: flexed; negative: past straight)."""
    def flat(v):
        return v - np.sum(v * lateral, axis=1, keepdims=True) * lateral
    thigh, shank = flat(pts[:, knee] - pts[:, hip]), flat(pts[:, ankle] - pts[:, knee])
    turn = np.sum(np.cross(thigh, shank) * lateral, axis=1)
    return np.degrees(np.arctan2(turn, np.sum(thigh * shank, axis=1)))


def _geometry(stim, pts: np.ndarray) -> tuple[float, float]:
    """The most extended knee (deg, sagittal) and the least distance (cm) of an elbow or wrist below
    the chest from the body's midline plane (through the hips' midpoint, across their axis)."""
    names = stim.manifest["skeleton"]["points"]
    ix = names.index
    lateral = pts[:, ix("UpperLeg_L")] - pts[:, ix("UpperLeg_R")]
    lateral /= np.linalg.norm(lateral, axis=1, keepdims=True)
    knees = min(_knee_sagittal(pts, ix(f"UpperLeg_{s}"), ix(f"LowerLeg_{s}"), ix(f"Foot_{s}"), lateral).min()
                for s in "LR")
    centre = 0.5 * (pts[:, ix("UpperLeg_L")] + pts[:, ix("UpperLeg_R")])
    chest = pts[:, ix("Chest"), 1]
    aside = [np.inf]  # arms held up the whole loop (a musical walk): none below the chest
    for j in ("LowerArm", "Hand"):
        for s in "LR":
            p = pts[:, ix(f"{j}_{s}")]
            low = p[:, 1] < chest
            if low.any():
                aside.append(np.abs(np.sum((p - centre) * lateral, axis=1))[low].min())
    return float(knees), float(min(aside))


@pytest.mark.parametrize("name", ["all", "held-out"])
def test_the_paper_protocol_builds_on_outside_takes_with_every_stimulus_within(outside_sets, name):
    stim = outside_sets[name]
    man = stim.manifest
    assert man["verdict"]["beyond"] == 0
    synthesised = [e for e in man["stimuli"] if e["m"] is not None]
    assert synthesised and all(not e["beyond"] for e in synthesised)
    # each stimulus the judges made again names its judge, and says what it kept
    for e in synthesised:
        r = e.get("remade")
        if r:
            assert r["by"] and r["how"] in ("joints in frames", "joints", "level", "walker")
            assert e["id"] in man["verdict"]["remade"]
    assert (stim.path / "quality.md").read_text().count("## Made again by the judges") == 1


@pytest.mark.parametrize("name", ["all", "held-out"])
def test_outside_stimuli_by_this_tests_own_geometry(outside_sets, name):
    """Knees no more past straight, and elbows and wrists below the chest no nearer the body's
    midline, than the recorded walkers' (a margin for a measure that is not the judges': 5 deg, 2 cm)."""
    stim = outside_sets[name]
    recorded = [_geometry(stim, stim.positions(w, None)) for w in stim.walkers]
    knee_least, arm_least = min(k for k, _ in recorded), min(a for _, a in recorded)
    worst = []
    for e in stim.manifest["stimuli"]:
        if e["m"] is None:
            continue
        knee, arm = _geometry(stim, stim.positions(e["walker"], e["m"]))
        if knee < knee_least - 5.0 or arm < arm_least - 2.0:
            worst.append((e["id"], round(knee, 1), round(arm, 1)))
    assert not worst, (knee_least, arm_least, worst)


def test_outside_m0_bends_are_the_recordings(outside_sets):
    """m = 0 is the recording: each knee's sagittal bend within 1 deg of its recording's, phase by phase."""
    from stimuli.fidelity import resample_loop
    stim = outside_sets["all"]
    names = stim.manifest["skeleton"]["points"]
    ix = names.index
    for w in stim.walkers:
        a, b = resample_loop(stim.positions(w, 0.0).astype(float)), resample_loop(stim.positions(w, None).astype(float))
        for s in "LR":
            bends = []
            for pts in (a, b):
                lateral = pts[:, ix("UpperLeg_L")] - pts[:, ix("UpperLeg_R")]
                lateral /= np.linalg.norm(lateral, axis=1, keepdims=True)
                bends.append(_knee_sagittal(pts, ix(f"UpperLeg_{s}"), ix(f"LowerLeg_{s}"), ix(f"Foot_{s}"), lateral))
            assert np.abs(bends[0] - bends[1]).max() < 1.0, (w, s)
