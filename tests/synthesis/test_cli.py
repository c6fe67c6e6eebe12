import json
import os
import re

import pytest

from synthesis import read_bvh, write_bvh
from synthesis.exaggerate_cli import main


def test_exaggerate_writes_bvh_and_summary(tmp_path, capsys):
    assert main(["--walkers", "demo_03", "--m", "-4", "0", "4", "--out", str(tmp_path)]) == 0
    files = sorted(p.name for p in tmp_path.glob("*.bvh"))
    assert files == ["demo_03_m+0.bvh", "demo_03_m+4.bvh", "demo_03_m-4.bvh"]
    assert read_bvh(tmp_path / "demo_03_m+4.bvh").n_frames > 30
    summary = json.loads((tmp_path / "space.json").read_text())
    assert len(summary["walks"]) == 26 and summary["stride_fit"]["r2"] > 0
    assert "wrote 3 BVH files" in capsys.readouterr().out


def test_unknown_walker_is_an_error(tmp_path, capsys):
    assert main(["--walkers", "nobody", "--out", str(tmp_path)]) == 2
    assert "no walk named nobody" in capsys.readouterr().err


def test_folder_of_bvh(real_data, tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    for p in sorted(real_data.glob("*normal_00*.bvh"))[:6]:
        (src / p.name).write_bytes(p.read_bytes())
    assert main(["--motions", str(src), "--m", "2", "--out", str(tmp_path / "out")]) == 0
    assert len(list((tmp_path / "out").glob("*.bvh"))) == 6


def _with_frame_time(path, frame_time):
    text = path.read_text()
    start = text.index("Frame Time:")
    end = text.index("\n", start)
    path.write_text(text[:start] + f"Frame Time: {frame_time}" + text[end:])


def test_a_take_with_a_wrong_frame_time_is_skipped_and_named_not_fitted(tmp_path, capsys):
    from synthesis import demo_walkers, write_bvh
    src = tmp_path / "in"
    src.mkdir()
    for m in demo_walkers(n=8, seed=3):
        write_bvh(m, src / f"{m.name}.bvh")
    ft = float(read_bvh(src / "demo_00.bvh").fps) ** -1
    _with_frame_time(src / "demo_01.bvh", ft * 1000)  # milliseconds
    _with_frame_time(src / "demo_02.bvh", 1000)  # a frame count
    _with_frame_time(src / "demo_03.bvh", ft * 2.6)  # a plausible rate, but 2.6 times the others' cycle
    assert main(["--motions", str(src), "--m", "0", "4", "--out", str(tmp_path / "out")]) == 0
    summary = json.loads((tmp_path / "out" / "space.json").read_text())
    skipped = dict(summary["skipped"])
    assert sorted(skipped) == ["demo_01", "demo_02", "demo_03"]
    assert "Frame Time" in skipped["demo_01"] and "milliseconds" in skipped["demo_01"]
    assert "Frame Time" in skipped["demo_02"]
    assert "times the sample's median" in skipped["demo_03"]
    # one line per skipped take, naming it and why: no Python warning with a path and source line
    err = capsys.readouterr().err
    assert sorted(line.split(":")[1].split()[-1] for line in err.splitlines() if line.startswith("warning: skipped")) \
        == ["demo_01", "demo_02", "demo_03"]
    assert "UserWarning" not in err and ".py:" not in err
    assert 0 < summary["stride_fit"]["slope_s_per_cm"] < 0.05  # the fit is the five good takes'
    for f in (tmp_path / "out").glob("*.bvh"):
        assert 20 < read_bvh(f).n_frames < 200
    assert main(["--motions", str(src), "--walkers", "demo_02", "--out", str(tmp_path / "o2")]) == 2
    assert "not a motion capture rate" in capsys.readouterr().err


def test_a_take_whose_unit_fits_no_persons_height_is_skipped_with_its_height_and_the_unit_given_reads_it(tmp_path,
                                                                                                       capsys):
    """the faults row (docs/faults.md) "a unit that fits no person's height": toddlers captured in metres are
    0.8 file units tall, a person (0.9-2.2 m) in none of the units; the take is named with that
    height, and `--unit m` reads them."""
    from synthesis import demo_walkers, write_bvh
    from tests.synthesis.test_figure import scaled
    mixed, children = tmp_path / "mixed", tmp_path / "children"
    mixed.mkdir()
    children.mkdir()
    for m in demo_walkers(n=6, seed=3):
        write_bvh(m, mixed / f"{m.name}.bvh")
        write_bvh(scaled(m, 0.0047), children / f"{m.name}.bvh")
    (mixed / "demo_01.bvh").write_bytes((children / "demo_01.bvh").read_bytes())
    assert main(["--motions", str(mixed), "--m", "0", "--out", str(tmp_path / "out")]) == 0
    skipped = dict(json.loads((tmp_path / "out" / "space.json").read_text())["skipped"])
    assert list(skipped) == ["demo_01"]
    assert re.search(r"the walker is 0\.[78]\d* file units tall", skipped["demo_01"]) and "--unit" in skipped["demo_01"]
    assert "demo_01" in capsys.readouterr().err
    assert main(["--motions", str(children), "--m", "0", "--out", str(tmp_path / "kids")]) == 2
    assert main(["--motions", str(children), "--m", "0", "--unit", "m", "--out", str(tmp_path / "kids")]) == 0
    assert len(list((tmp_path / "kids").glob("*.bvh"))) == 6


def test_every_unreadable_file_of_a_folder_is_named(tmp_path, capsys):
    from synthesis import demo_walkers, write_bvh
    for m in demo_walkers(n=4, seed=3):
        write_bvh(m, tmp_path / f"{m.name}.bvh")
    (tmp_path / "demo_01.bvh").write_text("HIERARCHY\nROOT x\n")
    (tmp_path / "demo_03.bvh").write_text("nothing")
    assert main(["--motions", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "2 of 4 BVH files cannot be read" in err and "demo_01.bvh" in err and "demo_03.bvh" in err


def test_an_unwritable_output_folder_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["--walkers", "demo_03", "--m", "0", "--out", str(tmp_path / "file" / "out")]) == 2
    assert "cannot write to" in capsys.readouterr().err


def test_a_full_disk_leaves_no_truncated_bvh(tmp_path, capsys, monkeypatch):
    import errno

    import synthesis.bvh
    real_fsync, calls = os.fsync, []

    def fsync(fd):  # the disk fills up while the second file is written
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)
    monkeypatch.setattr(synthesis.bvh.os, "fsync", fsync)
    assert main(["--walkers", "demo_03", "--m", "0", "4", "--out", str(tmp_path)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo_03_m+0.bvh"]  # whole; no temporary left
    assert read_bvh(tmp_path / "demo_03_m+0.bvh").n_frames > 30


def test_feet_whose_names_do_not_say_so_are_found_or_named_with_feet(tmp_path, capsys):
    from synthesis import demo_walkers, write_bvh
    src = tmp_path / "in"
    src.mkdir()
    for m in demo_walkers(n=6, seed=3):
        write_bvh(m, src / f"{m.name}.bvh")
        f = src / f"{m.name}.bvh"
        f.write_text(f.read_text().replace("JOINT Foot_L", "JOINT Sole_A").replace("JOINT Foot_R", "JOINT Sole_B"))
    assert main(["--motions", str(src), "--m", "0", "--out", str(tmp_path / "out")]) == 0  # by structure
    captures = json.loads((tmp_path / "out" / "space.json").read_text())["captures"]
    assert {c["joints"]["Foot_L"] for c in captures.values()} == {"Sole_A"}
    assert main(["--motions", str(src), "--m", "0", "--feet", "Sole_A", "Nope", "--out", str(tmp_path / "out")]) == 2
    assert "the joint map gives Foot_R = 'Nope', which is not a joint" in capsys.readouterr().err
    assert main(["--motions", str(src), "--m", "0", "--feet", "Sole_A", "Sole_B", "--out", str(tmp_path / "out")]) == 0
    assert len(list((tmp_path / "out").glob("*.bvh"))) == 6


@pytest.mark.parametrize("m", ["30", "1e300", "-5", "nan"])
def test_a_level_outside_the_range_is_refused_before_anything_is_written(tmp_path, capsys, m):
    out = tmp_path / "out"
    assert main(["--walkers", "demo_03", "--m", "0", m, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--m must be numbers from -4 to 12" in err and "Traceback" not in err
    assert not out.exists()


def test_takes_of_another_skeleton_unit_and_axis_with_a_joint_map(real_data, tmp_path, capsys):
    from tests.synthesis.test_figure import MOTIONBUILDER, renamed, scaled, z_up
    src = tmp_path / "in"
    src.mkdir()
    for p in sorted(real_data.glob("*.bvh"))[:6]:
        take = z_up(scaled(renamed(read_bvh(p), dict(MOTIONBUILDER, Head="Skull")), 0.01))
        write_bvh(take, src / p.name)
    out = tmp_path / "out"
    (tmp_path / "map.toml").write_text('[joints]\nHead = "Cranium"\n')
    assert main(["--motions", str(src), "--m", "0", "--out", str(out), "--joint-map", str(tmp_path / "map.toml")]) == 2
    assert "the joint map names 'Cranium', a joint of none of the 6 takes" in capsys.readouterr().err
    (tmp_path / "map.toml").write_text('[joints]\nHead = "Skull"\n')
    assert main(["--motions", str(src), "--m", "0", "--out", str(out), "--joint-map", str(tmp_path / "map.toml")]) == 0
    said = capsys.readouterr().out
    assert "takes: 6 takes; unit m; up Z; 6 with other joint names; 6 with joints folded into the figure" in said
    summary = json.loads((out / "space.json").read_text())
    first = summary["captures"][sorted(summary["captures"])[0]]
    assert first["unit"] == "m" and first["up"] == "z" and first["joints"]["Head"] == "Skull"
    assert first["folded"] == ["Reference"]
    written = read_bvh(sorted(out.glob("*.bvh"))[0])
    assert written.skeleton.names[:5] == ("Hips", "Spine", "Chest", "Neck", "Head")


def test_a_labs_take_against_the_shared_sample_in_one_command(real_data, tmp_path, capsys, monkeypatch):
    """One take of a lab's own rig (other names, other joint frames) exaggerated against the shared
    sample: --dataset and --motions together, the folder's takes written, the sample's not."""
    from tests.synthesis.test_figure import MIXAMO, on_a_ramp, renamed, reoriented
    lab = tmp_path / "lab"
    lab.mkdir()
    shared = sorted(real_data.glob("*.bvh"))
    take = renamed(reoriented(on_a_ramp(read_bvh(shared[7]), 13.0), seed=5), MIXAMO)  # on a walkway that rises
    write_bvh(take, lab / "lab_walk.bvh")
    monkeypatch.setattr("synthesis.datasets.fetch", lambda name: real_data)  # the downloader's folder, here already
    out = tmp_path / "out"
    assert main(["--dataset", "bandai-namco", "--motions", str(lab), "--m", "0", "2", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.glob("*.bvh")) == ["lab_walk_m+0.bvh", "lab_walk_m+2.bvh"]
    summary = json.loads((out / "space.json").read_text())
    assert len(summary["walks"]) == 1 + len(shared)
    assert re.search(r"floors levelled: lab_walk rose 1\.\d cm per m\n", capsys.readouterr().out)
    assert summary["floor_rise_cm_per_m"]["lab_walk"] > 1.0
    # the written walk stands on the floor whatever the sample: its lowest foot point where it is
    # in a sample of the lab's own takes (issue 28: -1..+3 cm alone, -7..-3 cm pooled)
    write_bvh(renamed(reoriented(read_bvh(shared[40]), seed=5), MIXAMO), lab / "lab_walk_2.bvh")
    alone = tmp_path / "alone"
    assert main(["--motions", str(lab), "--m", "0", "--out", str(alone)]) == 0

    def lowest(path):
        walk = read_bvh(path)
        feet = [walk.skeleton.index(f"{part}_{s}") for part in ("Foot", "Toes") for s in "LR"]
        return float(walk.positions()[:, feet, 1].min())
    pooled, own = lowest(out / "lab_walk_m+0.bvh"), lowest(alone / "lab_walk_m+0.bvh")
    assert abs(pooled - own) < 1.0 and -4.0 < pooled < 2.0, (pooled, own)
    (lab / "lab_walk_2.bvh").unlink()
    write_bvh(take, lab / f"{sorted(real_data.glob('*.bvh'))[3].stem}.bvh")  # a lab file named as a shared take
    assert main(["--dataset", "bandai-namco", "--motions", str(lab), "--m", "0", "--out", str(out)]) == 2
    assert "also the name of a take in bandai-namco" in capsys.readouterr().err
