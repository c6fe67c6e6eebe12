"""The paper's set on a pooled folder of several labs' takes (issue 49, item 4): shared takes beside
other performers (Bandai-Namco dataset 1's held-out third, when present), a 19-joint 100 Hz lab rig
without clavicles, children of 1.05-1.3 m written in inches (given their unit by name), and gaits of
patients made from shared takes (a stiff knee, a flat-footed shuffle). With extremes = "refuse" it
builds, every stimulus within a person, and m = 0 bends each lab-rig take's knees and elbows as its
own joints do (this file's geometry, tests/synthesis/test_lab_rigs.py)."""
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import Motion, Pose, write_bvh
from tests.synthesis.test_lab_rigs import NO_CLAVICLE, _bends, lab_19
from tests.synthesis.test_units import child

ROOT = Path(__file__).resolve().parents[2]
DATASET_1 = ROOT.parent / "shared" / "data" / "bandai-namco-dataset-1"


def _named(motion: Motion, name: str) -> Motion:
    return Motion(motion.skeleton, motion.channels, motion.fps, name)


def stiff_knee(motion: Motion, keep: float = 0.35) -> Motion:
    """A stiff right knee (a stroke patient's gait): its rotation kept to `keep` of its turn."""
    pose = Pose.from_motion(motion)
    knee = motion.skeleton.index("LowerLeg_R")
    rot = pose.rotations.copy()
    rot[:, knee] = Rotation.from_rotvec(keep * Rotation.from_quat(rot[:, knee]).as_rotvec()).as_quat()
    return pose.replace(rotations=rot).to_motion()


def flat_feet(motion: Motion) -> Motion:
    """Feet that land flat and shuffle: each ankle and toe joint held at its mean turn."""
    pose = Pose.from_motion(motion)
    rot = pose.rotations.copy()
    for name in ("Foot_L", "Foot_R", "Toes_L", "Toes_R"):
        j = motion.skeleton.index(name)
        rot[:, j] = Rotation.from_quat(rot[:, j]).mean().as_quat()
    return pose.replace(rotations=rot).to_motion()


@pytest.fixture(scope="module")
def pooled(real_motions, tmp_path_factory):
    """The folder, the set, and which takes are whose."""
    from stimuli import build_set, load_protocol, walks_from_folder
    folder = tmp_path_factory.mktemp("pooled")
    shared = real_motions[::7][:24]
    rest = [m for i, m in enumerate(real_motions) if i % 7]
    groups = {"shared": [m.name for m in shared[:2]]}
    for m in shared:
        write_bvh(m, folder / f"{m.name}.bvh")
    lab = [_named(lab_19(m), f"lab_{k:02d}") for k, m in enumerate(rest[3::29][:6])]
    children = [child(m, h, "in", f"child_{k:02d}") for k, (m, h) in
                enumerate(zip(rest[5::31][:4], (105.0, 112.0, 121.0, 130.0)))]
    patients = [_named(stiff_knee(rest[9]), "patient_stiff_knee"), _named(flat_feet(rest[40]), "patient_flat_feet")]
    for m in lab + children + patients:
        write_bvh(m, folder / f"{m.name}.bvh")
    groups.update(lab=[m.name for m in lab[:2]], children=[m.name for m in children[:2]],
                  patients=[m.name for m in patients])
    outside = sorted(DATASET_1.glob("*.bvh"))[2::3][:8]  # dataset 1: other performers, a third of it
    for f in outside:
        (folder / f.name).symlink_to(f)
    if outside:
        groups["dataset-1"] = [f.stem for f in outside[:2]]
    protocol = load_protocol(ROOT / "protocols" / "paper.toml")
    protocol = protocol.model_copy(update={"stimuli": protocol.stimuli.model_copy(update={"unit": {"child_*": "in"}})})
    assert protocol.stimuli.extremes == "refuse"
    targets = sorted(n for names in groups.values() for n in names)
    stim, _ = build_set(protocol, walks_from_folder(folder), folder.parent / "set", targets=targets, progress=False)
    return folder, stim, groups, lab


def test_the_paper_protocol_builds_on_a_pooled_folder_of_labs(pooled):
    folder, stim, groups, _ = pooled
    man = stim.manifest
    assert man["space"]["skipped"] == [], man["space"]["skipped"]
    assert man["verdict"]["beyond"] == 0 and all(not e.get("beyond") for e in man["stimuli"])
    read = {i["name"]: i["capture"] for i in man["inputs"]}
    for name in groups["children"]:
        assert read[name]["unit"] == "in" and 104 < read[name]["height_cm"] < 131
    for name in groups["lab"]:
        assert read[name]["joints"]["UpperArm_L"] == "LeftShoulder" and read[name]["joints"]["Shoulder_L"] is None
    for names in groups.values():
        for name in names:
            levels = [e for e in man["stimuli"] if e["walker"] == name and e["m"] is not None]
            assert len(levels) == len(man["protocol"]["settings"]["stimuli"]["levels"]), name


def test_pooled_m0_bends_as_each_lab_take(pooled):
    """The set's m = 0 of each lab-rig target against its take's own joints: within 1 deg away from the
    loop's seam, never bent the other way at it (the figure points are the set's, float32)."""
    from stimuli.fidelity import resample_loop
    from synthesis import read_bvh
    folder, stim, groups, _ = pooled
    names = stim.manifest["skeleton"]["points"]
    figure_ix = {n: names.index(n) for n in NO_CLAVICLE}
    for name in groups["lab"]:
        take = read_bvh(folder / f"{name}.bvh")
        shown = stim.positions(name, 0.0).astype(float)
        original = stim.positions(name, None).astype(float)
        got, recorded = (_bends(resample_loop(p), figure_ix) for p in (shown, original))
        assert np.abs(got - recorded).max() < 1.0, name  # m = 0 is the walk shown alone
        take_ix = {r: take.skeleton.names.index(j) for r, j in NO_CLAVICLE.items()}
        own = _bends(Pose.from_motion(take).positions(), take_ix)
        lo, hi = own.min(axis=1, keepdims=True), own.max(axis=1, keepdims=True)
        assert np.all((got >= lo - 1.0) & (got <= hi + 1.0)), (name, got.min(axis=1), lo.ravel())
