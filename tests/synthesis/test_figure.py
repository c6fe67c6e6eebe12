"""Walks from other skeletons, units, up axes and frame rates on the one figure (issue 21).

The real takes are rewritten here into other conventions, the way another capture tool would
write the same walk; each must score as the original take does."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import GaitCycleError, Motion, Pose, read_bvh, write_bvh
from synthesis.figure import best_rotation, to_figure
from synthesis.joint_map import FIGURE_NAMES, JointMapError, by_structure, map_joints, read_joint_map
from synthesis.skeleton import Skeleton
from tests.conftest import CMU_DATA
from tests.synthesis.test_limits import smooth_at

MOTIONBUILDER = {"joint_Root": "Reference", "Chest": "Spine1", "Shoulder_L": "LeftShoulder", "UpperArm_L": "LeftArm",
                 "LowerArm_L": "LeftForeArm", "Hand_L": "LeftHand", "UpperLeg_L": "LeftUpLeg", "LowerLeg_L": "LeftLeg",
                 "Foot_L": "LeftFoot", "Toes_L": "LeftToeBase"}
MOTIONBUILDER.update({k.replace("_L", "_R"): v.replace("Left", "Right") for k, v in MOTIONBUILDER.items() if "_L" in k})
MIXAMO = {k: f"mixamorig:{v}" for k, v in MOTIONBUILDER.items()}
MOTIVE = {"joint_Root": "Skeleton_Root", "Hips": "Skeleton_Hip", "Spine": "Skeleton_Ab", "Chest": "Skeleton_Chest",
          "Neck": "Skeleton_Neck", "Head": "Skeleton_Head"}
for side in "LR":
    MOTIVE.update({f"{a}_{side}": f"Skeleton_{side}{b}" for a, b in (
        ("Shoulder", "Shoulder"), ("UpperArm", "UArm"), ("LowerArm", "FArm"), ("Hand", "Hand"),
        ("UpperLeg", "Thigh"), ("LowerLeg", "Shin"), ("Foot", "Foot"), ("Toes", "Toe"))})
UNREAL = {"Hips": "pelvis", "Spine": "spine_01", "Chest": "spine_02", "Neck": "neck_01", "Head": "head"}
for side in "LR":
    UNREAL.update({f"{a}_{side}": f"{b}_{side.lower()}" for a, b in (
        ("Shoulder", "clavicle"), ("UpperArm", "upperarm"), ("LowerArm", "lowerarm"), ("Hand", "hand"),
        ("UpperLeg", "thigh"), ("LowerLeg", "calf"), ("Foot", "foot"), ("Toes", "ball"))})
CMU_CGSPEED = {"lowerback": "LowerBack", "Chest": "Spine", "Chest2": "Spine1", "lowerneck": "Neck", "Neck": "Neck1"}
for side, word in (("L", "Left"), ("R", "Right")):
    CMU_CGSPEED.update({f"{word}{a}": f"{word}{b}" for a, b in (
        ("Hip", "UpLeg"), ("Knee", "Leg"), ("Ankle", "Foot"), ("Toe", "ToeBase"), ("Collar", "Shoulder"),
        ("Shoulder", "Arm"), ("Elbow", "ForeArm"), ("Wrist", "Hand"))})
    CMU_CGSPEED.update({f"{side.lower()}hand": f"{word}FingerBase", f"{side}Fingers": f"{word}HandIndex1"})
XSENS = {"Hips": "Hips", "Spine": "Chest", "Chest": "Chest2"}
for side, word in (("L", "Left"), ("R", "Right")):
    XSENS.update({f"{a}_{side}": f"{word}{b}" for a, b in (
        ("Shoulder", "Collar"), ("UpperArm", "Shoulder"), ("LowerArm", "Elbow"), ("Hand", "Wrist"),
        ("UpperLeg", "Hip"), ("LowerLeg", "Knee"), ("Foot", "Ankle"), ("Toes", "Toe"))})


def renamed(motion: Motion, names: dict) -> Motion:
    sk = motion.skeleton
    return Motion(sk.replace(names=tuple(names.get(n, n) for n in sk.names)), motion.channels, motion.fps, motion.name)


def scaled(motion: Motion, factor: float) -> Motion:
    """Every length multiplied by factor (metres: 0.01, millimetres: 10)."""
    sk = motion.skeleton
    ch = motion.channels.copy()
    _, _, cols = sk.position_layout
    ch[:, cols] *= factor
    return Motion(sk.replace(offsets=sk.offsets * factor, end_offsets=sk.end_offsets * factor), ch, motion.fps,
                  motion.name)


def z_up(motion: Motion) -> Motion:
    """The same walk written Z up, forward -Y (Blender's and 3ds Max's habit)."""
    turn = Rotation.from_rotvec([np.pi / 2, 0, 0])  # +Y -> +Z
    pose = Pose.from_motion(motion)
    n, j = pose.rotations.shape[:2]
    rot = (turn * Rotation.from_quat(pose.rotations.reshape(-1, 4)) * turn.inv()).as_quat().reshape(n, j, 4)
    trans = turn.apply(pose.translations.reshape(-1, 3)).reshape(n, j, 3)
    sk = motion.skeleton.replace(offsets=turn.apply(motion.skeleton.offsets),
                                 end_offsets=turn.apply(motion.skeleton.end_offsets))
    return Motion.from_pose(sk, rot, trans, motion.fps, name=motion.name)


def resampled(motion: Motion, fps: float) -> Motion:
    """The same walk captured at another rate (cubic splines through its quaternions and translations)."""
    return smooth_at(Pose.from_motion(motion), fps).to_motion()


def turned(motion: Motion, degrees: float) -> Motion:
    """The whole take placed at another heading (its root turned about the vertical at the origin)."""
    pose = Pose.from_motion(motion)
    turn = Rotation.from_rotvec([0, np.radians(degrees), 0])
    rot, trans = pose.rotations.copy(), pose.translations.copy()
    rot[:, 0] = (turn * Rotation.from_quat(rot[:, 0])).as_quat()
    trans[:, 0] = turn.apply(trans[:, 0])
    return pose.replace(rotations=rot, translations=trans).to_motion()


def _rebuilt(motion: Motion, names, parents, offsets, channels, end_sites, end_offsets, rotations, translations):
    sk = Skeleton(tuple(names), np.array(parents), np.array(offsets), tuple(channels), np.array(end_sites),
                  np.array(end_offsets))
    return Motion.from_pose(sk, np.asarray(rotations), np.asarray(translations), motion.fps, name=motion.name)


def extra_spine(motion: Motion) -> Motion:
    """A joint 'Spine1' between Spine and Chest, halfway, that does not turn: the same walk."""
    pose, sk = Pose.from_motion(motion), motion.skeleton
    spine, chest = sk.index("Spine"), sk.index("Chest")
    order = list(range(chest)) + [None] + list(range(chest, sk.n_joints))
    new_index = {old: i for i, old in enumerate(order) if old is not None}
    names = [sk.names[o] if o is not None else "Spine1" for o in order]
    parents = [-1 if o is not None and sk.parents[o] < 0 else
               (new_index[spine] if o is None else (chest if o == chest else new_index[int(sk.parents[o])]))
               for o in order]
    half = pose.translations[:, chest] / 2
    trans = np.stack([pose.translations[:, o] if o is not None else half for o in order], axis=1)
    trans[:, new_index[chest]] = half
    ident = np.zeros((pose.n_frames, 4))
    ident[:, 3] = 1
    rot = np.stack([pose.rotations[:, o] if o is not None else ident for o in order], axis=1)
    offs = [sk.offsets[o] if o is not None else sk.offsets[chest] / 2 for o in order]
    offs[new_index[chest]] = sk.offsets[chest] / 2
    chans = [sk.channels[o] if o is not None else sk.channels[chest] for o in order]
    ends = [new_index[int(e)] for e in sk.end_sites]
    return _rebuilt(motion, names, parents, offs, chans, ends, sk.end_offsets, rot, trans)


def no_neck(motion: Motion) -> Motion:
    """The Neck joint taken out: the head hangs from the chest, keeping its world rotation and its
    bone (its position moves by what the neck's own turn did)."""
    pose, sk = Pose.from_motion(motion), motion.skeleton
    neck, head = sk.index("Neck"), sk.index("Head")
    keep = [j for j in range(sk.n_joints) if j != neck]
    new_index = {old: i for i, old in enumerate(keep)}
    parents = [-1 if sk.parents[j] < 0 else new_index[int(sk.parents[neck] if j == head else sk.parents[j])]
               for j in keep]
    rot = pose.rotations.copy()
    rot[:, head] = (Rotation.from_quat(rot[:, neck]) * Rotation.from_quat(rot[:, head])).as_quat()
    trans = pose.translations.copy()
    trans[:, head] = trans[:, neck] + trans[:, head]
    offs = sk.offsets.copy()
    offs[head] = offs[neck] + offs[head]
    return _rebuilt(motion, [sk.names[j] for j in keep], parents, offs[keep], [sk.channels[j] for j in keep],
                    [new_index[int(e)] for e in sk.end_sites], sk.end_offsets, rot[:, keep], trans[:, keep])


def reoriented(motion: Motion, seed: int = 0) -> Motion:
    """The same walk on a rig whose every joint carries another frame (a constant turn C_j: other
    joint orients, another rest pose): world frames W_j C_j, so local rotations C_p^T R_j C_j and bones
    C_p^T o_j, every point where it was."""
    pose, sk = Pose.from_motion(motion), motion.skeleton
    turn = Rotation.random(sk.n_joints, random_state=seed).as_matrix()
    of_parent = np.stack([np.eye(3) if p < 0 else turn[p] for p in sk.parents])  # (J, 3, 3)
    frames = pose.n_frames
    rot = Rotation.from_quat(pose.rotations.reshape(-1, 4)).as_matrix().reshape(frames, sk.n_joints, 3, 3)
    rot = np.einsum("jba,fjbc,jcd->fjad", of_parent, rot, turn)
    trans = pose.translations.copy()
    trans[:, 1:] = np.einsum("fja,jab->fjb", pose.translations[:, 1:], of_parent[1:])
    offs = np.einsum("ja,jab->jb", sk.offsets, of_parent)
    ends = np.einsum("ea,eab->eb", sk.end_offsets, turn[sk.end_sites])
    return _rebuilt(motion, sk.names, sk.parents, offs, sk.channels, sk.end_sites, ends,
                    Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(frames, -1, 4), trans)


def with_head_top(motion: Motion, name: str = "HeadTop_End") -> Motion:
    """The head's End Site made a joint of its own (Mixamo's HeadTop_End), ending in a stub."""
    pose, sk = Pose.from_motion(motion), motion.skeleton
    head = sk.index("Head")
    e = int(np.flatnonzero(sk.end_sites == head)[0])
    top = np.broadcast_to(sk.end_offsets[e], (pose.n_frames, 1, 3))
    ident = np.broadcast_to([0.0, 0.0, 0.0, 1.0], (pose.n_frames, 1, 4))
    ends, end_offsets = sk.end_sites.copy(), sk.end_offsets.copy()
    ends[e], end_offsets[e] = sk.n_joints, 0.0
    return _rebuilt(motion, sk.names + (name,), list(sk.parents) + [head], np.vstack([sk.offsets, top[0]]),
                    sk.channels + (("Zrotation", "Xrotation", "Yrotation"),), ends, end_offsets,
                    np.concatenate([pose.rotations, ident], axis=1), np.concatenate([pose.translations, top], axis=1))


def cosine(a, b):
    return float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))


REWRITES = {
    "MotionBuilder names": lambda m: renamed(m, MOTIONBUILDER),
    "Mixamo names": lambda m: renamed(m, MIXAMO),
    "Motive names": lambda m: renamed(m, MOTIVE),
    "Unreal names": lambda m: renamed(m, UNREAL),
    "Xsens names": lambda m: renamed(m, XSENS),
    "an extra spine joint": extra_spine,
    "metres": lambda m: scaled(m, 0.01),
    "millimetres": lambda m: scaled(m, 10.0),
    "inches": lambda m: scaled(m, 1 / 2.54),
    "Z up": z_up,
    "120 fps": lambda m: resampled(m, 120.0),
    "a constant turn": lambda m: turned(m, 37.0),
    "other joint frames": reoriented,
    "all at once": lambda m: resampled(z_up(turned(scaled(renamed(reoriented(extra_spine(m)), MOTIONBUILDER), 0.01),
                                                   -120.0)), 120.0),
}


@pytest.mark.parametrize("what", list(REWRITES))
def test_a_take_rewritten_in_another_convention_scores_as_the_original(real_space, real_motions, what):
    cos, norm = [], []
    for m in real_motions[::35]:
        a = real_space.scores(m)
        b = real_space.scores(REWRITES[what](m))
        cos.append(cosine(a, b))
        norm.append(abs(np.linalg.norm(b) / np.linalg.norm(a) - 1))
    print(f"{what}: cosine min {min(cos):.6f}, norm off by at most {100 * max(norm):.3f} %")
    assert min(cos) > 0.999
    assert max(norm) < 0.01


def test_a_take_without_a_neck_loses_only_the_neck(real_space, real_motions):
    """A skeleton with no neck cannot hold how a walker's neck bends: the figure's neck bends as
    the sample's typically do. The take then scores as the original with its neck held so, and
    close to the original itself (the neck's share of a walker's deviation is what is lost)."""
    from synthesis.figure import fill_joints
    same, whole = [], []
    for m in real_motions[::35]:
        b = real_space.scores(no_neck(m))
        held = fill_joints(to_figure(Pose.from_motion(m))[0], ("Neck",), real_space.fill_rotations_)
        same.append(cosine(real_space.scores(held), b))
        whole.append(cosine(real_space.scores(m), b))
        assert real_space.capture(no_neck(m))[1].filled == ("Neck",)
    print(f"no neck: cosine to the original with its neck held {min(same):.6f}, to the original {min(whole):.4f}")
    assert min(same) > 0.999
    assert min(whole) > 0.95


def test_the_same_walk_at_24_and_240_fps_scores_as_at_30(real_space, real_motions):
    """Within cosine 0.999 of the 30 fps take, or within what sampling it half a frame later gives
    where that is more (1 - cosine, x 1.25)."""
    for m in real_motions[::35]:
        a = real_space.scores(m)
        smooth = Pose.from_motion(resampled(m, 60.0))
        half = cosine(a, real_space.scores(smooth.replace(rotations=smooth.rotations[1::2],
                                                          translations=smooth.translations[1::2], fps=30.0)))
        for fps in (24.0, 240.0):
            off = 1 - cosine(a, real_space.scores(resampled(m, fps)))
            print(f"{m.name} at {fps:g} fps: 1 - cosine {off:.2e} (half a frame: {1 - half:.2e})")
            assert off <= max(1e-3, 1.25 * (1 - half))


@pytest.mark.parametrize("what,unit,up", [("metres", "m", "y"), ("millimetres", "mm", "y"), ("inches", "in", "y"),
                                          ("Z up", "cm", "z")])
def test_the_unit_and_up_axis_are_found_and_said(real_motions, what, unit, up):
    take = REWRITES[what](real_motions[0])
    _, capture = to_figure(Pose.from_motion(take))
    assert (capture.unit, capture.up) == (unit, up)
    assert 110 <= capture.height_cm <= 220
    given, said = to_figure(Pose.from_motion(take), unit="cm", up="y")
    assert not said.detected and said.unit == "cm"


def test_the_figure_puts_every_mapped_joint_where_the_capture_did(real_motions):
    for m in (real_motions[0], extra_spine(real_motions[1])):
        pose = Pose.from_motion(m)
        figure, capture = to_figure(pose)
        src = pose.positions()
        for f, role in enumerate(FIGURE_NAMES):
            j = pose.skeleton.index(capture.joints[role])
            np.testing.assert_allclose(figure.positions()[:, f], src[:, j], atol=1e-6)
    assert capture.folded == ("joint_Root", "Spine1")


def test_a_missing_neck_is_filled_in_and_said(real_motions):
    figure, capture = to_figure(Pose.from_motion(no_neck(real_motions[0])))
    assert capture.joints["Neck"] is None and capture.filled == ("Neck",)
    p = figure.positions()
    chest, neck, head = (FIGURE_NAMES.index(n) for n in ("Chest", "Neck", "Head"))
    # on the line from the chest to the head
    along = np.cross(p[:, neck] - p[:, chest], p[:, head] - p[:, chest])
    assert np.abs(along).max() < 1e-6


def test_the_cmu_takes_are_read_mapped_and_refused_by_name(real_space):
    if not CMU_DATA.is_dir():
        pytest.skip(f"the CMU takes are not at {CMU_DATA}")
    for path in sorted(CMU_DATA.glob("*.bvh")):
        take = read_bvh(path)
        figure, capture = to_figure(Pose.from_motion(take))
        assert capture.unit == "cmu" and capture.up == "y"
        assert (capture.joints["UpperLeg_L"], capture.joints["LowerLeg_L"], capture.joints["Foot_L"]) == \
            ("LeftHip", "LeftKnee", "LeftAnkle")
        assert (capture.joints["Shoulder_R"], capture.joints["UpperArm_R"], capture.joints["Hand_R"]) == \
            ("RightCollar", "RightShoulder", "RightWrist")
        assert {"LFingers", "RThumb", "LHipJoint"} <= set(capture.folded)
        leg = np.linalg.norm(figure.skeleton.offsets[[14, 15]], axis=1).sum()
        assert 60 < leg < 100  # thigh + shin in cm: CMU's unit was found
        # the other CMU conversion's names (cgspeed's: LeftUpLeg, LowerBack, Spine1, Neck1, LeftArm, ...)
        other = renamed(take, CMU_CGSPEED)
        again, said = to_figure(Pose.from_motion(other))
        assert said.joints == {r: CMU_CGSPEED.get(j, j) for r, j in capture.joints.items()}
        np.testing.assert_allclose(again.positions(), figure.positions(), atol=1e-9)
        # start, walk, stop: not two steady cycles, said with the take's name; 131_01's one whole cycle
        # (two left heel strikes, one right between) is that cycle played twice
        if take.name == "131_01":
            walk = real_space.prepare(take)
            assert walk.once and walk.duration < 2.5
            continue
        with pytest.raises(GaitCycleError, match=take.name):
            real_space.prepare(take)


def test_joints_whose_names_say_nothing_are_found_by_structure(real_motions):
    for m in (real_motions[0], renamed(real_motions[1], MOTIONBUILDER)):
        names = {n: f"bone{i}" for i, n in enumerate(m.skeleton.names)}
        figure, capture = to_figure(Pose.from_motion(renamed(m, names)))
        own, _ = to_figure(Pose.from_motion(m))
        assert [capture.joints[r] for r in FIGURE_NAMES] == [names[own_j] for own_j in
                                                              (_.joints[r] for r in FIGURE_NAMES)]
        np.testing.assert_allclose(figure.positions(), own.positions(), atol=1e-6)


def test_an_unmappable_skeleton_names_the_joints_it_could_not_place():
    chain = Skeleton(("a", "b", "c", "d"), np.array([-1, 0, 1, 2]), np.array([[0, 90, 0], [0, 10, 0], [0, 10, 0],
                                                                                [0, 10, 0]], float),
                     (("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),)
                     + (("Zrotation", "Xrotation", "Yrotation"),) * 3)
    take = Motion(chain, np.zeros((10, 15)), 30.0, "snake")
    with pytest.raises(JointMapError, match="snake: cannot tell which joints are the figure's Hips, Chest, Head, "
                                            "UpperArm_L, LowerArm_L, Hand_L, .* from the names a, b, c, d"):
        to_figure(Pose.from_motion(take))
    # the faults row (docs/faults.md): in a sample the take is skipped and named with that reason, the others fitted
    from synthesis import GaitSpace, demo_walkers
    with pytest.warns(UserWarning, match="skipped snake: cannot tell which joints"):  # the command prints it
        space = GaitSpace(on_error="skip").fit(demo_walkers(n=4, seed=3) + [take])
    assert [n for n, _ in space.skipped_] == ["snake"] and "cannot tell which joints" in space.skipped_[0][1]
    assert len(space.names_) == 4


def test_a_labs_joint_map_places_what_names_cannot(tmp_path, real_motions):
    sk = real_motions[0].skeleton
    names = {n: f"bone{i}" for i, n in enumerate(sk.names) if n.startswith(("UpperLeg", "LowerLeg"))}
    take = renamed(real_motions[0], names)
    path = tmp_path / "map.toml"
    path.write_text("[joints]\n" + "".join(f'{role} = "{new}"\n' for role, new in names.items()))
    figure, capture = to_figure(Pose.from_motion(take), read_joint_map(path))
    np.testing.assert_allclose(figure.positions(), to_figure(Pose.from_motion(real_motions[0]))[0].positions(),
                               atol=1e-6)
    path.write_text('[joints]\nKnee_L = "bone3"\n')
    with pytest.raises(JointMapError, match="'Knee_L' is not a role"):
        read_joint_map(path)
    path.write_text('[joints]\nHead = "-"\n')
    with pytest.raises(JointMapError, match="Head cannot be missing"):
        read_joint_map(path)
    with pytest.raises(JointMapError, match="'nope', which is not a joint of it .it has 'bone"):
        map_joints(take.skeleton, dict(names, Head="nope"), "take")  # the lab's rig, with a typo
    # a map is for the rig that has its joints: a shared take, with none of them, goes by its names,
    # so a lab's takes and the shared sample pool; a map whose joints no take has is a mistake
    assert map_joints(sk, names, "shared take") == map_joints(sk, None, "shared take")
    from synthesis import GaitSpace
    from synthesis.space import check_params
    pooled = GaitSpace(joint_map=names)
    pooled.fit([take] + real_motions[1:40:4])
    assert pooled.captures_[take.name].joints["UpperLeg_L"] == names["UpperLeg_L"]
    with pytest.raises(JointMapError, match="names 'Skull', a joint of none of the 10 takes"):
        GaitSpace(joint_map={"Head": "Skull"}).fit(real_motions[1:40:4])
    # README's own example: a role the rig has no joint for, through the map file and the estimator alike
    path.write_text('[joints]\nNeck = "-"\n')
    assert read_joint_map(path) == {"Neck": None}
    check_params(GaitSpace(joint_map=read_joint_map(path)))
    check_params(GaitSpace(joint_map={"Neck": "-"}))


def test_best_rotation_finds_a_known_turn():
    rng = np.random.default_rng(0)
    r = Rotation.random(random_state=1).as_matrix()
    a = rng.normal(size=(3, 3))
    np.testing.assert_allclose(best_rotation(a, a @ r.T), r, atol=1e-9)
    one = best_rotation(a[:1], a[:1] @ r.T)
    np.testing.assert_allclose(one @ a[0], r @ a[0], atol=1e-9)  # the shortest arc turns the one vector
    np.testing.assert_allclose(best_rotation(np.zeros((1, 3)), a[:1]), np.eye(3))


def test_the_figure_is_written_and_read_back_as_itself(tmp_path, real_motions):
    figure, _ = to_figure(Pose.from_motion(real_motions[2]))
    write_bvh(figure.to_motion(), tmp_path / "f.bvh")
    again, capture = to_figure(Pose.from_motion(read_bvh(tmp_path / "f.bvh")))
    assert capture.joints == {r: r for r in FIGURE_NAMES} and capture.folded == ()
    np.testing.assert_allclose(again.positions(), figure.positions(), atol=1e-3)
    np.testing.assert_allclose(again.skeleton.offsets, figure.skeleton.offsets, atol=1e-4)


def on_a_curve(motion: Motion, degrees_per_s) -> Motion:
    """The take walked along a curve: its heading turned by the integral of degrees_per_s(t) and
    its floor travel bent with it (a circle for a constant rate, a figure of eight for a sine)."""
    pose = Pose.from_motion(motion)
    root = pose.skeleton.index("Hips")
    t = np.arange(pose.n_frames) / pose.fps
    yaw = np.radians(np.concatenate([[0.0], np.cumsum(degrees_per_s(t[1:]) / pose.fps)]))
    rot, trans = pose.rotations.copy(), pose.translations.copy()
    rot[:, root] = (Rotation.from_rotvec(np.outer(yaw, [0, 1, 0])) * Rotation.from_quat(rot[:, root])).as_quat()
    steps = np.diff(pose.translations[:, root], axis=0)
    steps[:, 1] = 0
    steps = Rotation.from_rotvec(np.outer((yaw[1:] + yaw[:-1]) / 2, [0, 1, 0])).apply(steps)
    trans[1:, root, [0, 2]] = trans[0, root, [0, 2]] + np.cumsum(steps, axis=0)[:, [0, 2]]
    return pose.replace(rotations=rot, translations=trans).to_motion()


def on_a_ramp(motion: Motion, rise_cm: float) -> Motion:
    """The take on a walkway that rises rise_cm over it, steadily with the distance walked."""
    pose = Pose.from_motion(motion)
    root = pose.skeleton.index("Hips")
    trans = pose.translations.copy()
    walked = np.linalg.norm(trans[:, root, [0, 2]] - trans[0, root, [0, 2]], axis=1)
    trans[:, root, 1] += rise_cm * walked / walked.max()
    return pose.replace(translations=trans).to_motion()


def test_a_floor_that_rises_over_the_take_is_levelled_and_said(real_space, real_motions):
    """A walkway rising 13 cm over the take (issue 28: its output floated): the floor's rise is found
    and taken out, so the cut is the flat take's but for one height; a flat take is left alone."""
    for m in real_motions[5::60]:
        flat, ramp = real_space.prepare(m), real_space.prepare(on_a_ramp(m, 13.0))
        walked = np.ptp(Pose.from_motion(m).translations[:, m.skeleton.index("Hips"), 2])
        assert abs(flat.floor_rise) < 0.2
        assert ramp.floor_rise - flat.floor_rise == pytest.approx(1300.0 / walked, rel=0.05), m.name
        height = ramp.cut.positions()[..., 1] - flat.cut.positions()[..., 1]
        assert np.ptp(height) < 0.2, (m.name, np.ptp(height))  # 3-4 cm over the cut before


@pytest.mark.parametrize("path,rate", [("circle", lambda t: 35.0 + 0 * t),
                                       ("figure of eight", lambda t: 55.0 * np.sin(2 * np.pi * t / 7.0))])
def test_a_walk_on_a_curve_is_straightened(real_space, real_motions, path, rate):
    cos, turns = [], []
    for m in real_motions[::35]:
        curved = real_space.prepare(on_a_curve(m, rate))
        cos.append(cosine(real_space.scores(m), real_space.scores(curved)))
        turns.append(curved.turn)
    print(f"{path}: cosine to the straight take min {min(cos):.5f}; turn taken out {np.round(turns, 1)} degrees/cycle")
    assert min(cos) > 0.99
    assert max(turns) > 10


def test_the_cut_is_the_straightest_steady_part_wherever_it_is(real_space, real_motions):
    """Issue 28 (item 5): a take that turns hard in its middle (150 degrees/s at the peak, a
    Gaussian of 0.6 s) and walks straight before and after is cut where it walks straight (before:
    the usable pair nearest the middle, turning 60-92 degrees per cycle); judged by the turn the
    take was given over the seconds cut, not by the heading the code measures."""
    true_turns = []
    for m in [m for m in real_motions[::7] if m.n_frames / m.fps > 8.5][:5]:  # long enough to walk straight
        mid = m.n_frames / m.fps / 2
        bump = lambda t: 150.0 * np.exp(-0.5 * ((t - mid) / 0.6) ** 2)
        walk = real_space.prepare(on_a_curve(m, bump))
        t = np.linspace(walk.events.start, walk.events.end, 400) / m.fps
        true_turns.append(float(np.sum(bump(t)) * (t[1] - t[0])) / 2)
    print("turn over the cut, degrees per cycle:", np.round(true_turns, 1))
    assert max(true_turns) < 30  # the straightest pair's, and at most TURN_TIE_DEG more to stay nearer the middle


def test_a_turn_too_tight_to_straighten_is_refused_with_how_much_it_turns(real_space, real_motions):
    take = on_a_curve(real_motions[0], lambda t: 160.0 + 0 * t)
    with pytest.raises(GaitCycleError, match=rf"{take.name}: turns \d+ degrees per gait cycle"):
        real_space.prepare(take)


def test_a_sample_of_takes_at_30_120_and_24_fps_gives_the_walks_a_30_fps_sample_does(real_motions):
    """The same 15 walkers, a third at 120 fps and a third at 24: their m = 0 and m = 4 walks against
    those of the all-30 fps sample, beside what sampling every take half a frame later gives."""
    from synthesis import GaitSpace
    from tests.synthesis.test_limits import phase_distance
    takes = real_motions[::12]
    later = [Pose.from_motion(resampled(m, 60.0)) for m in takes]
    later = [p.replace(rotations=p.rotations[1::2], translations=p.translations[1::2], fps=30.0) for p in later]
    mixed = [resampled(m, (30.0, 120.0, 24.0)[i % 3]) if i % 3 else m for i, m in enumerate(takes)]
    base, mix, half = (GaitSpace().fit(s) for s in (takes, mixed, later))
    assert mix.fps_ == pytest.approx(30.0, rel=1e-3)
    for m in (0.0, 4.0):
        d = lambda other: np.array([phase_distance(base.exaggerate(a, m).positions(), other.exaggerate(b,
                                                                                                       m).positions())
                                    for a, b in zip(base.walks_, other.walks_)])
        got, shifted = d(mix), d(half)
        print(f"m = {m:g}: mixed rates {np.median(got):.3f} cm median ({got.max():.3f} max), half a frame later "
              f"{np.median(shifted):.3f} ({shifted.max():.3f})")
        assert np.median(got) <= 1.25 * np.median(shifted)
        assert got.max() <= 1.5 * shifted.max()


def test_takes_of_different_skeletons_share_one_space(real_motions):
    from synthesis import GaitSpace
    takes = real_motions[::20]
    rewrites = [REWRITES[w] for w in ("MotionBuilder names", "Xsens names", "metres", "Z up", "an extra spine joint")]
    mixed = [rewrites[i % len(rewrites)](m) if i % 2 else m for i, m in enumerate(takes)]
    one, other = GaitSpace().fit(takes), GaitSpace().fit(mixed)
    keep = one.explained_variance_ > 1e-9 * one.explained_variance_[0]  # the last of n walks has none
    np.testing.assert_allclose(other.explained_variance_[keep], one.explained_variance_[keep], rtol=1e-4)
    np.testing.assert_allclose(np.abs(other.scores_[:, keep]), np.abs(one.scores_[:, keep]),
                               atol=1e-3 * np.abs(one.scores_).max())
    assert {c.unit for c in other.captures_.values()} == {"cm", "m"}
    assert {c.up for c in other.captures_.values()} == {"y", "z"}


def test_a_lab_take_with_everything_different_at_once(real_space, real_motions):
    """MotionBuilder names, no neck, metres, 120 fps, walked along a figure of eight: what a small
    capture volume and another library give."""
    cos = []
    for m in real_motions[::35]:
        take = resampled(scaled(renamed(no_neck(on_a_curve(m, lambda t: 50.0 * np.sin(2 * np.pi * t / 6.0))),
                                        MOTIONBUILDER), 0.01), 120.0)
        walk = real_space.prepare(take)
        assert real_space.capture(take)[1].filled == ("Neck",)
        cos.append(cosine(real_space.scores(m), real_space.scores(walk)))
    print(f"everything at once: cosine to the original min {min(cos):.4f}")
    assert min(cos) > 0.95


def test_a_rig_with_other_joint_frames_gives_the_same_figure(real_motions):
    """The figure's rotations come from where the joints are, not from the file's joint frames: a
    rig with other joint orients and another rest pose gives the same rotations (0330971: up to 177
    degrees apart, a 180-degree twist about a thigh)."""
    for m in real_motions[::60]:
        a, _ = to_figure(Pose.from_motion(m))
        b, _ = to_figure(Pose.from_motion(reoriented(m, seed=3)))
        turn = Rotation.from_quat(a.rotations.reshape(-1, 4)).inv() * Rotation.from_quat(b.rotations.reshape(-1, 4))
        assert np.degrees(turn.magnitude().max()) < 1e-6
        np.testing.assert_allclose(a.skeleton.offsets, b.skeleton.offsets, atol=1e-9)


def _flexion(points: np.ndarray, top: int, joint: int, end: int, across: np.ndarray) -> np.ndarray:
    """(F,) signed degrees a limb bends at `joint`, positive about `across` (F, 3)."""
    u, f = points[:, joint] - points[:, top], points[:, end] - points[:, joint]
    side = np.sum(np.cross(u, f) * across, axis=1) / np.linalg.norm(across, axis=1)
    return np.degrees(np.arctan2(side, np.sum(u * f, axis=1)))


def least_flexion(points: np.ndarray) -> tuple[float, float]:
    """The least knee and elbow flexion (degrees; negative: bent the wrong way) of a figure's walk
    (points (F, 21, 3)), knees bending back and elbows forward about the hips' left-right axis."""
    ix = {n: FIGURE_NAMES.index(n) for n in FIGURE_NAMES}
    left = points[:, ix["UpperLeg_L"]] - points[:, ix["UpperLeg_R"]]
    knee = min(_flexion(points, ix[f"UpperLeg_{s}"], ix[f"LowerLeg_{s}"], ix[f"Foot_{s}"], left).min() for s in "LR")
    elbow = min(_flexion(points, ix[f"UpperArm_{s}"], ix[f"LowerArm_{s}"], ix[f"Hand_{s}"], -left).min() for s in "LR")
    return float(knee), float(elbow)


def test_a_labs_rig_pooled_with_the_shared_sample_bends_as_it_does_alone(real_motions):
    """A lab's takes on its own rig (other names, other joint frames) pooled with the shared sample:
    each is the same pose vector as its take on the shared rig, and at every level its knees bend
    back and its elbows forward as at m = 0 (0330971: pooled, a right knee bent backwards by
    60-78 degrees at m = +2 in 10 of 11 lab takes)."""
    from synthesis import GaitSpace
    originals = real_motions[1::35]
    lab = [renamed(reoriented(m, seed=11), MIXAMO) for m in originals]
    pooled = GaitSpace().fit([m for i, m in enumerate(real_motions) if i % 35 != 1][::4] + lab)
    for take, original in zip(lab, originals):
        np.testing.assert_allclose(pooled.vector(take), pooled.vector(original), atol=1e-6)
    alone = GaitSpace().fit(lab)
    for space in (pooled, alone):
        for take in lab:
            for m in (0.0, 1.0, 2.0, 3.0, 4.0):
                knee, elbow = least_flexion(space.exaggerate(take, m).positions())
                # at most straight, within 2 degrees (seen: knee 0.3, elbow -1.3, where the walker's
                # arm is straight at m = 0 already); 0330971 pooled: knees -84, elbows -178
                assert knee > -2.0 and elbow > -2.0, (take.name, m, knee, elbow)
    # m = 0 pooled and alone within 2 degrees at every phase, every joint (issue 28: up to 4.9 at an
    # ankle, where each sample's reference timeline had resampled a fast turn its own way); both are
    # the take's own cut
    for take in lab:
        at = {}
        for name, space in (("pooled", pooled), ("alone", alone)):
            pose = Pose.from_motion(space.exaggerate(take, 0.0))
            cut = space.prepare(take).cut
            assert pose.n_frames == cut.n_frames
            turn = Rotation.from_quat(pose.rotations.reshape(-1, 4)).inv() * Rotation.from_quat(
                cut.rotations.reshape(-1, 4))
            assert np.degrees(turn.magnitude().max()) < 0.01, (take.name, name)
            at[name] = pose.sample(np.linspace(0, pose.n_frames - 1, 61)).rotations
        turn = Rotation.from_quat(at["pooled"].reshape(-1, 4)).inv() * Rotation.from_quat(at["alone"].reshape(-1, 4))
        assert np.degrees(turn.magnitude().max()) < 2.0, take.name


def test_a_joint_marking_the_top_of_the_head_is_not_the_head(real_motions):
    """Mixamo ends the head in a joint HeadTop_End: the head is the joint above it, by names and by
    structure alike (issue 28: the Head role went to HeadTop_End)."""
    own, _ = to_figure(Pose.from_motion(real_motions[0]))
    for take in (with_head_top(renamed(real_motions[0], MIXAMO), "mixamorig:HeadTop_End"),
                 renamed(with_head_top(real_motions[0]), {n: f"bone{i}" for i, n in  # by structure
                                                          enumerate(real_motions[0].skeleton.names)})):
        figure, capture = to_figure(Pose.from_motion(take))
        head = take.skeleton.names.index(capture.joints["Head"])
        assert take.skeleton.children(head), capture.joints["Head"]
        np.testing.assert_allclose(figure.positions(end_sites=True), own.positions(end_sites=True), atol=1e-6)


def test_a_mapping_whose_legs_and_arms_disagree_on_the_side_is_refused(real_motions):
    """Arms named for the other side than the legs (a rig exported mirrored in part, a wrong map):
    never a figure with its left hip on the right shoulder's side (issue 28: accepted, both knees
    bent backwards)."""
    sk = real_motions[0].skeleton
    swap = {n: n.replace("_L", "_X").replace("_R", "_L").replace("_X", "_R") for n in sk.names
            if n.startswith(("Shoulder", "UpperArm", "LowerArm", "Hand"))}
    with pytest.raises(JointMapError, match="the legs and the arms disagree on which side is left"):
        to_figure(Pose.from_motion(renamed(real_motions[0], swap)))


def no_toes(motion: Motion) -> Motion:
    """The toe joints taken out: each ankle ends in an End Site where its toes were (a 15-joint rig's
    habit), the walk otherwise the same."""
    pose, sk = Pose.from_motion(motion), motion.skeleton
    toes = [sk.index("Toes_L"), sk.index("Toes_R")]
    keep = [j for j in range(sk.n_joints) if j not in toes]
    new_index = {old: i for i, old in enumerate(keep)}
    ends = [(new_index[int(e)], o) for e, o in zip(sk.end_sites, sk.end_offsets) if int(e) not in toes]
    ends += [(new_index[int(sk.parents[t])], sk.offsets[t]) for t in toes]
    return _rebuilt(motion, [sk.names[j] for j in keep], [-1 if sk.parents[j] < 0 else new_index[int(sk.parents[j])]
                                                          for j in keep],
                    sk.offsets[keep], [sk.channels[j] for j in keep], [e for e, _ in ends], [o for _, o in ends],
                    pose.rotations[:, keep], pose.translations[:, keep])


def nameless(motion: Motion) -> Motion:
    return renamed(motion, {n: f"bone{i}" for i, n in enumerate(motion.skeleton.names)})


def test_sides_by_structure_hold_on_a_curve_without_toes_or_neck(real_motions):
    """A rig whose names say nothing, with no toes or neck, walked along a figure of eight: every
    joint where its names would put it (issue 28: forward came from the legs' last bones, the shanks
    without toes, and the median pose over a turning take, so the sides flipped or the walk was
    refused as travelling backwards)."""
    for m in real_motions[::25]:
        take = no_neck(no_toes(on_a_curve(m, lambda t: 90.0 * np.sin(2 * np.pi * t / 4.0))))
        _, named = to_figure(Pose.from_motion(take))
        _, found = to_figure(Pose.from_motion(nameless(take)))
        index = {n: f"bone{i}" for i, n in enumerate(take.skeleton.names)}
        assert found.joints == {r: None if j is None else index[j] for r, j in named.joints.items()}, take.name


def test_a_rig_named_mirrored_is_refused_and_a_side_swap_mid_take_is_named(real_motions):
    """Left named right throughout (a rig exported mirrored) is refused; so is a take whose joints,
    told by structure, change sides half-way (a capture's labels swapped mid-take), naming when."""
    m = real_motions[3]
    mirrored = {n: n.replace("_L", "_X").replace("_R", "_L").replace("_X", "_R") for n in m.skeleton.names}
    with pytest.raises(JointMapError, match=r"of the legs' joints UpperLeg_L and UpperLeg_R, the one named left "
                                            r"lies on the walker's right over the whole take"):
        to_figure(Pose.from_motion(renamed(m, mirrored)))
    take = nameless(m)
    _, points = Pose.from_motion(take).global_transforms()
    half = len(points) // 2
    pelvis = points[half:, take.skeleton.index("bone1")]
    across = np.cross(points[half:, take.skeleton.index("bone5")] - pelvis, [0.0, 0.0, 1.0])  # up x travel
    across /= np.linalg.norm(across, axis=-1, keepdims=True)
    rel = points[half:] - pelvis[:, None]
    points[half:] -= 2 * np.sum(rel * across[:, None], axis=-1, keepdims=True) * across[:, None]  # mirrored
    with pytest.raises(JointMapError, match=rf"{m.name}: left and right cannot be told by structure: the leg ending "
                                            r"in bone\d+ is on the left at .* s and on the right at .* s"):
        by_structure(take.skeleton, points, take.fps, m.name)
    assert by_structure(take.skeleton, points[:half], take.fps, m.name)  # the first half alone is a body


def test_the_compiled_joint_frames_are_turns_along_each_bone_and_follow_the_parent_without_one():
    # synthesis.figure_frames: checked by what a frame must be, not by the arithmetic that makes it
    from synthesis.figure import _joint_frames
    from synthesis.joint_map import END_JOINTS, FIGURE_PARENTS

    rng = np.random.default_rng(4)
    point = rng.normal(size=(40, 21, 3)) * 20
    ends = point[:, list(END_JOINTS)] + rng.normal(size=(40, 5, 3)) * 5
    ends[:, 1] = np.nan  # the left hand has no End Site: it turns with its forearm
    frames = _joint_frames(point, ends, rest=np.broadcast_to(np.eye(3), (21, 3, 3)))
    np.testing.assert_allclose(frames.transpose(0, 1, 3, 2) @ frames, np.broadcast_to(np.eye(3), frames.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(frames), 1.0, atol=1e-12)
    hand, forearm = FIGURE_NAMES.index("Hand_L"), FIGURE_NAMES.index("LowerArm_L")
    np.testing.assert_array_equal(frames[:, hand], frames[:, forearm])
    children = {p: c for c, p in enumerate(FIGURE_PARENTS) if c and p not in (0, 2)}  # single-bone joints
    for j, child in children.items():
        bone = point[:, child] - point[:, j]
        np.testing.assert_allclose(frames[:, j, :, 1], bone / np.linalg.norm(bone, axis=1, keepdims=True),
                                   atol=1e-12)
    toes = FIGURE_NAMES.index("Toes_R")
    bone = ends[:, 4] - point[:, toes]
    np.testing.assert_allclose(frames[:, toes, :, 1], bone / np.linalg.norm(bone, axis=1, keepdims=True), atol=1e-12)
