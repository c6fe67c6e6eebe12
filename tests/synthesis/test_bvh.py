import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis import BVHError, Motion, read_bvh, write_bvh
from synthesis.bvh import parse_bvh

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


def chain_bvh(order_root="ZXY", order_child="XYZ", child_pos=False, frames=((1, 2, 3, 10, 20, 30, 40, 50, 60),)):
    rot = lambda o: " ".join(f"{a}rotation" for a in o)
    positions = 'Xposition Yposition Zposition ' if child_pos else ''
    child_channels = f"CHANNELS {6 if child_pos else 3} {positions}{rot(order_child)}"
    lines = [
        "HIERARCHY", "ROOT mixamorig:Hips", "{", "  OFFSET 100 200 300",
        f"  CHANNELS 6 Xposition Yposition Zposition {rot(order_root)}",
        "  JOINT left-leg.001", "  {", "    OFFSET 0 -10 0", f"    {child_channels}",
        "    End Site", "    {", "      OFFSET 0 0 5", "    }", "  }", "}",
        "MOTION", f"Frames: {len(frames)}", "Frame Time: 0.04",
    ] + [" ".join(str(v) for v in f) for f in frames]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("order", ORDERS)
def test_each_euler_order_is_intrinsic_in_the_file_order(order):
    frame = (0, 0, 0, 10, 20, 30, 25, -35, 45)
    m = parse_bvh(chain_bvh(order, order, frames=(frame,)))
    expected_root = Rotation.from_euler(order, [10, 20, 30], degrees=True)
    expected_child = Rotation.from_euler(order, [25, -35, 45], degrees=True)
    quat = m.rotations()[0]
    assert Rotation.from_quat(quat[0]).approx_equal(expected_root, atol=1e-10)
    assert Rotation.from_quat(quat[1]).approx_equal(expected_child, atol=1e-10)
    pos = m.positions(end_sites=True)[0]
    child = expected_root.apply([0, -10, 0])
    end = child + (expected_root * expected_child).apply([0, 0, 5])
    np.testing.assert_allclose(pos[1], child, atol=1e-9)
    np.testing.assert_allclose(pos[2], end, atol=1e-9)


def test_each_joint_keeps_its_own_order():
    m = parse_bvh(chain_bvh("ZXY", "YZX"))
    assert m.skeleton.channels[0][3:] == ("Zrotation", "Xrotation", "Yrotation")
    assert m.skeleton.channels[1] == ("Yrotation", "Zrotation", "Xrotation")
    child = Rotation.from_quat(m.rotations()[0, 1])
    # values 40 50 60 belong to Y, Z, X in that order
    assert child.approx_equal(Rotation.from_euler("YZX", [40, 50, 60], degrees=True), atol=1e-10)


def test_root_position_replaces_root_offset():
    m = parse_bvh(chain_bvh(frames=((1, 2, 3, 0, 0, 0, 0, 0, 0),)))
    np.testing.assert_allclose(m.positions()[0, 0], [1, 2, 3])


def test_position_channels_on_a_child_replace_its_offset():
    m = parse_bvh(chain_bvh(child_pos=True, frames=((0, 0, 0, 0, 0, 0, 7, 8, 9, 0, 0, 0),)))
    np.testing.assert_allclose(m.positions()[0, 1], [7, 8, 9])


def test_end_site_offsets_and_names_with_punctuation_are_kept(tmp_path):
    m = parse_bvh(chain_bvh())
    assert m.joint_names == ("mixamorig:Hips", "left-leg.001")
    np.testing.assert_allclose(m.skeleton.end_offsets, [[0, 0, 5]])
    write_bvh(m, tmp_path / "a.bvh")
    again = read_bvh(tmp_path / "a.bvh")
    assert again.joint_names == m.joint_names
    np.testing.assert_allclose(again.skeleton.end_offsets, [[0, 0, 5]])


def test_crlf_tabs_and_scientific_notation():
    text = chain_bvh(frames=(("1e1", "2.5E-1", "-3e+0", 0, 0, 0, 0, 0, 0),)).replace("  ", "\t").replace("\n", "\r\n")
    m = parse_bvh(text.encode())
    np.testing.assert_allclose(m.channels[0, :3], [10, 0.25, -3])
    assert m.fps == pytest.approx(25)


def test_partial_channel_sets():
    text = chain_bvh().replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 1 Zrotation")
    text = text.replace("1 2 3 10 20 30 40 50 60", "1 2 3 10 20 30 90")
    m = parse_bvh(text)
    assert m.skeleton.channels[1] == ("Zrotation",)
    assert Rotation.from_quat(m.rotations()[0, 1]).approx_equal(Rotation.from_euler("Z", 90, degrees=True))


def test_round_trip_keeps_channels(tmp_path):
    rng = np.random.default_rng(1)
    frames = np.column_stack([rng.normal(0, 100, (20, 3)), rng.uniform(-180, 180, (20, 6))])
    m = parse_bvh(chain_bvh("YXZ", "ZYX", frames=[tuple(f) for f in frames]))
    write_bvh(m, tmp_path / "rt.bvh")
    again = read_bvh(tmp_path / "rt.bvh")
    assert again.skeleton.channels == m.skeleton.channels
    np.testing.assert_allclose(again.channels, m.channels, atol=1e-6)
    np.testing.assert_allclose(again.positions(end_sites=True), m.positions(end_sites=True), atol=1e-5)


def test_round_trip_of_a_real_take(real_data, tmp_path):
    path = sorted(real_data.glob("*.bvh"))[0]
    m = read_bvh(path)
    write_bvh(m, tmp_path / "real.bvh")
    again = read_bvh(tmp_path / "real.bvh")
    assert np.max(np.abs(again.channels - m.channels)) <= 1e-6
    assert again.fps == pytest.approx(m.fps, rel=1e-9)


def test_from_pose_round_trips_rotations():
    m = parse_bvh(chain_bvh("XZY", "ZXY", frames=((0, 0, 0, 170, 80, -170, 10, 20, 30),)))
    back = Motion.from_pose(m.skeleton, m.rotations(), m.translations(), m.fps)
    np.testing.assert_allclose(back.positions(end_sites=True), m.positions(end_sites=True), atol=1e-9)


GOOD = chain_bvh(frames=((1, 2, 3, 10, 20, 30, 40, 50, 60), (1, 2, 3, 10, 20, 30, 40, 50, 60)))

MALFORMED = {
    "truncated motion block": (GOOD.rsplit("\n", 2)[0] + "\n", 19, "truncated"),
    "wrong count on a frame": (GOOD.replace("40 50 60\n1 2 3", "40 50\n1 2 3", 1), 19, "expected 9 values"),
    "non-numeric value": (GOOD.replace("40 50 60", "40 abc 60", 1), 19, "expected a number, got 'abc'"),
    "nan value": (GOOD.replace("40 50 60", "40 nan 60", 1), 19, "finite"),
    "inf value": (GOOD.replace("40 50 60", "40 50 inf", 1), 19, "finite"),
    "zero frames": (GOOD.replace("Frames: 2", "Frames: 0").split("Frame Time: 0.04")[0] + "Frame Time: 0.04\n", 17,
                    "zero frames"),
    "brace mismatch": (GOOD.replace("    }\n  }\n}", "    }\n  }", 1), 15, "is a '}' missing?"),
    "second root": (GOOD.replace("MOTION", "ROOT Other\n{\n OFFSET 0 0 0\n}\nMOTION"), 16, "more than one ROOT"),
    "unknown keyword": (GOOD.replace("    End Site", "    Bogus Site"), 10, "unknown keyword 'Bogus'"),
    "bad channel name": (GOOD.replace("Xrotation Yrotation Zrotation", "Xrotation Wrotation Zrotation"), 9,
                         "Wrotation"),
    "no motion section": (GOOD.split("MOTION")[0], None, "MOTION"),
    "bad offset": (GOOD.replace("OFFSET 0 -10 0", "OFFSET 0 x 0"), 8, "expected a number for OFFSET"),
    "bad frame time": (GOOD.replace("Frame Time: 0.04", "Frame Time: -1"), 18, "positive Frame Time"),
    "too many frames": (GOOD + "1 2 3 10 20 30 40 50 60\n", 21, "found more"),
    "a frame count that is a digit to Python only": (GOOD.replace("Frames: 2", "Frames: \u00b2"), 17,
                                                     "whole number of frames"),
    # the count of lines and of values right, each line's wrong: numpy's reader must not take them
    "a value moved to the next line": (GOOD.replace("40 50 60\n1 2 3", "40 50\n60 1 2 3", 1), 19, "expected 9 values"),
    "a blank line among the frames": (GOOD.replace("Frames: 2", "Frames: 3").replace("60\n1 2 3", "60\n\n1 2 3", 1)
                                      + "1 2 3 4 5 6 7 8 9\n", 22, "expected 3 frame lines as 'Frames:' says"),
    "a value no capture holds": (GOOD.replace("40 50 60", "40 5e7 60", 1), 19, "no motion capture value"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_files_name_file_and_line(case, tmp_path):
    text, line, words = MALFORMED[case]
    path = tmp_path / "broken walk.bvh"
    path.write_text(text)
    with pytest.raises(BVHError) as info:
        read_bvh(path)
    message = str(info.value)
    assert str(path) in message
    assert words in message
    if line is not None:
        assert info.value.line == line, message
        assert f":{line}:" in message


def test_missing_file_is_a_bvh_error(tmp_path):
    with pytest.raises(BVHError, match="cannot read"):
        read_bvh(tmp_path / "nope.bvh")


def test_forward_kinematics_matches_a_per_frame_reference(real_data):
    m = read_bvh(sorted(real_data.glob("*.bvh"))[3])
    pos = m.positions()
    quat, trans = m.rotations(), m.translations()
    for f in (0, m.n_frames // 2, m.n_frames - 1):
        glob_r = [None] * len(m.joint_names)
        for j, p in enumerate(m.skeleton.parents):
            r = Rotation.from_quat(quat[f, j])
            if p < 0:
                glob_r[j], expect = r, trans[f, j]
            else:
                glob_r[j] = glob_r[p] * r
                expect = pos[f, p] + glob_r[p].apply(trans[f, j])
            np.testing.assert_allclose(pos[f, j], expect, atol=1e-8)


def test_a_folder_of_takes_as_labs_name_them(tmp_path):
    """Upper-case extensions are takes; a control character in a name, one name twice, or a value no
    capture holds is refused naming the file (issue 30)."""
    from synthesis import bvh_files, read_bvh_folder
    (tmp_path / "a.bvh").write_text(chain_bvh())
    (tmp_path / "B.BVH").write_text(chain_bvh())
    (tmp_path / ".a.bvh.tmp").write_text("half")
    assert [m.name for m in read_bvh_folder(tmp_path)] == ["B", "a"]
    (tmp_path / "a.Bvh").write_text(chain_bvh())
    with pytest.raises(BVHError, match="two files for one take name: a.Bvh, a.bvh"):
        bvh_files(tmp_path)
    (tmp_path / "a.Bvh").unlink()
    (tmp_path / "walker\t2.bvh").write_text(chain_bvh())
    with pytest.raises(BVHError, match=r"control character: 'walker\\t2.bvh'"):
        bvh_files(tmp_path)
    (tmp_path / "walker\t2.bvh").unlink()
    (tmp_path / "c.bvh").write_text(chain_bvh(frames=((1, 2, 3, 10, 20, 30, 40, 1e300, 60),)))
    with pytest.raises(BVHError, match=r"c.bvh:19: a value of 1e\+300 \(channel 8\) is no motion capture value"):
        read_bvh_folder(tmp_path)


def test_numpys_reading_of_the_frames_is_the_line_by_line_one(monkeypatch):
    """The frame lines read by numpy's C reader give the values Python's float gives them, to the bit,
    whatever their notation."""
    import synthesis.bvh as bvh
    rng = np.random.default_rng(3)
    values = rng.normal(scale=50.0, size=(40, 9))
    styles = [lambda v: f"{v:.6f}", lambda v: f"{v:.17g}", lambda v: f"{v:+.4e}", lambda v: f"{round(v)}"]
    frames = [[styles[(i + c) % 4](v) for c, v in enumerate(row)] for i, row in enumerate(values)]
    text = chain_bvh(frames=frames).replace("\n1", "\n\t1", 3)  # tabs between values too
    fast = parse_bvh(text).channels
    monkeypatch.setattr(bvh, "_well_formed_values", lambda *a: None)
    np.testing.assert_array_equal(fast, parse_bvh(text).channels)


def test_compiled_forward_kinematics_matches_a_per_frame_reference():
    from synthesis.kinematics import forward_kinematics
    rng = np.random.default_rng(5)
    parents = np.array([-1, 0, 1, 2, 1, 4, 0, 6, 7])
    rot = Rotation.random(30 * len(parents), random_state=4)
    trans = rng.normal(scale=20.0, size=(30, len(parents), 3))
    glob_r, glob_p = forward_kinematics(parents, rot.as_matrix().reshape(30, len(parents), 3, 3), trans)
    local = [[rot[f * len(parents) + j] for j in range(len(parents))] for f in range(30)]
    for f in (0, 17, 29):
        world = [None] * len(parents)
        for j, p in enumerate(parents):
            world[j] = local[f][j] if p < 0 else world[p] * local[f][j]
            at = trans[f, j] if p < 0 else glob_p[f, p] + world[p].apply(trans[f, j])
            np.testing.assert_allclose(glob_r[f, j], world[j].as_matrix(), atol=1e-12)
            np.testing.assert_allclose(glob_p[f, j], at, atol=1e-10)
