import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from stimuli import BuildError, StimulusSetError, build_set, load, load_protocol, walks_from_folder
from stimuli.build_cli import main

from .conftest import ROOT


def test_demo_set_contents(demo_set, demo_protocol):
    man = demo_set.manifest
    levels = demo_protocol.stimuli.levels
    assert len(demo_set.targets) == 3 and len(demo_set.walkers) == 26
    assert len(man["stimuli"]) == 26 + 26 + 3 * (len(levels) - 1)
    for t in demo_set.targets:
        for m in levels:
            assert demo_set.positions(t, m).shape[1:] == (len(man["skeleton"]["points"]), 3)
    for key in ("software", "protocol", "inputs", "space", "stride_fit", "display_rate", "skeleton"):
        assert key in man
    assert man["protocol"]["sha256"] == demo_protocol.sha256
    assert len(man["inputs"]) == 26 and all(len(i["sha256"]) == 64 for i in man["inputs"])
    assert 0 < man["stride_fit"]["r2"] <= 1
    entry = demo_set.entry(demo_set.targets[0], 4.0)
    for key in ("walker", "m", "frames", "duration_s", "stride_cm", "sha256", "quality"):
        assert key in entry
    assert set(entry["quality"]) >= {"foot_skate_cm", "lowest_cm", "hand_torso_cm", "loop_jump_cm"}
    for name in ("fig1_pc_plane.png", "fig2_stride_duration.png", "fig4_exaggeration.png"):
        assert (demo_set.path / "figures" / name).stat().st_size > 5000
    assert "| m = +4 |" in (demo_set.path / "quality.md").read_text()
    # the verdict first, in words, as the manifest gives it
    assert (demo_set.path / "quality.md").read_text().splitlines()[2] == f"**Verdict: {man['verdict']['line']}.** " \
        "The independent measures against the recorded walkers' range are in \"A person's range\" below; the " \
        "faithfulness of every stimulus to its walker in \"Fidelity to the walker\"."
    assert (demo_set.path / "quality.csv").read_text().count("\n") == len(man["stimuli"]) + 1


def test_stimuli_are_loops_at_the_display_rate(demo_set):
    rate = demo_set.display_rate
    for s in demo_set.manifest["stimuli"][:20]:
        pts = demo_set.positions(s["walker"], s["m"])
        assert len(pts) == s["frames"] and s["duration_s"] == pytest.approx(len(pts) / rate)
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=-1).mean(axis=1)
        wrap = np.linalg.norm(pts[0] - pts[-1], axis=-1).mean()
        assert wrap < 2 * np.median(steps)  # the loop's seam is no bigger than an ordinary frame step


def test_deterministic_and_up_to_date(tmp_path, demo_walks, small):
    proto, built = small  # m = 0 and 4, built once per run by another process or this one
    protocol = load_protocol(proto)
    again, status = build_set(protocol, demo_walks, tmp_path / "again", progress=False)
    assert status == "built"
    first = {s["file"]: s["sha256"] for s in built.manifest["stimuli"]}
    second = {s["file"]: s["sha256"] for s in again.manifest["stimuli"]}
    assert first == second
    assert (tmp_path / "again" / next(iter(first))).read_bytes() == (built.path / next(iter(first))).read_bytes()
    mtime = (tmp_path / "again" / "manifest.json").stat().st_mtime_ns
    _, status = build_set(protocol, demo_walks, tmp_path / "again", progress=False)
    assert status == "up to date"
    assert (tmp_path / "again" / "manifest.json").stat().st_mtime_ns == mtime


def test_a_set_built_on_a_given_space_is_the_one_its_own_fit_gives(tmp_path, demo_walks, small):
    """Sets of one sample may share one fit (build_set(space=...)): the same stimuli, byte for byte; a
    space fitted with other settings or on other walks is refused, naming what differs."""
    from synthesis import GaitSpace
    proto, built = small
    protocol = load_protocol(proto)
    space = GaitSpace(pose=protocol.stimuli.pose, timing=protocol.stimuli.timing).fit(demo_walks.motions)
    given, status = build_set(protocol, demo_walks, tmp_path / "given", progress=False, space=space)
    assert status == "built"
    assert {s["file"]: s["sha256"] for s in given.manifest["stimuli"]} == \
        {s["file"]: s["sha256"] for s in built.manifest["stimuli"]}
    with pytest.raises(BuildError, match=r"other settings .*timing = 'stride' \(the protocol's: 'registration'\)"):
        build_set(protocol, demo_walks, tmp_path / "other", progress=False,
                  space=GaitSpace(timing="stride").fit(demo_walks.motions))
    with pytest.raises(BuildError, match=r"other walks than .*: 0 of these not in it, 1 in it not among these"):
        build_set(protocol, dataclasses.replace(demo_walks, reader=demo_walks.motions[:-1]), tmp_path / "fewer",
                  progress=False, space=space)
    with pytest.raises(BuildError, match="not fitted"):
        build_set(protocol, demo_walks, tmp_path / "unfitted", progress=False, space=GaitSpace())
    assert not any((tmp_path / n).exists() for n in ("other", "fewer", "unfitted"))


def test_other_inputs_need_force(tmp_path, demo_walks, small):
    import shutil
    proto, built = small
    protocol, out = load_protocol(proto), tmp_path / "s"
    shutil.copytree(built.path, out)  # a set of this protocol, as a build leaves it
    assert build_set(protocol, demo_walks, out, progress=False)[1] == "up to date"
    # the run's sections are not the set's: another language, timing or platform finds it up to date
    # (issue 29: a copy changing only the language was "built from other inputs"); [stimuli] does not
    text = proto.read_text()
    for i, (section, key) in enumerate((("display", 'language = "ja"'), ("trial", "iti_s = 1.5"),
                                        ("online", 'platform = "prolific"\ncompleted_code = "C1"'))):
        other = tmp_path / f"other{i}.toml"
        other.write_text(re.sub(rf"(?m)^{key.split()[0]} = .*\n", "", text).replace(f"[{section}]\n",
                                                                                    f"[{section}]\n{key}\n")
                         if f"[{section}]" in text else text + f"\n[{section}]\n{key}\n")
        changed = load_protocol(other)
        assert changed.content() != protocol.content() and changed.stimuli == protocol.stimuli
        assert build_set(changed, demo_walks, out, progress=False)[1] == "up to date"
    reseeded = tmp_path / "reseeded.toml"
    reseeded.write_text(re.sub(r"(?m)^seed = .*$", "seed = 99", text))
    with pytest.raises(BuildError, match="--force"):
        build_set(load_protocol(reseeded), demo_walks, out, progress=False)
    with pytest.raises(BuildError, match="--force"):
        build_set(protocol, demo_walks, out, targets=["demo_00", "demo_01"], progress=False)
    stim, status = build_set(protocol, demo_walks, out, targets=["demo_00", "demo_01"], force=True, progress=False)
    assert status == "built" and stim.targets == ["demo_00", "demo_01"]


def test_loader_refuses_a_tampered_file(tmp_path, demo_set):
    import shutil
    copy = tmp_path / "copy"
    shutil.copytree(demo_set.path, copy)
    victim = copy / demo_set.manifest["stimuli"][5]["file"]
    data = bytearray(victim.read_bytes())
    data[-1] ^= 1
    victim.write_bytes(bytes(data))
    with pytest.raises(StimulusSetError, match="modified") as info:
        load(copy)
    assert victim.name in str(info.value)
    victim.unlink()
    with pytest.raises(StimulusSetError, match="missing"):
        load(copy)
    with pytest.raises(StimulusSetError, match="not a stimulus set"):
        load(tmp_path)


def _edited_copy(tmp_path, demo_set, edit, reseal):
    import shutil

    from stimuli.store import seal_of
    copy = tmp_path / f"copy-{len(list(tmp_path.iterdir()))}"
    shutil.copytree(demo_set.path, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    edit(manifest)
    if reseal:  # as someone who knows the format would: then the schema must catch it
        manifest["seal"] = seal_of(manifest)
    (copy / "manifest.json").write_text(json.dumps(manifest))
    return copy


def test_an_edited_manifest_is_refused(tmp_path, demo_set):
    double = _edited_copy(tmp_path, demo_set, lambda m: m.update(display_rate=120), reseal=False)
    with pytest.raises(StimulusSetError, match="changed since the set was built.*display_rate"):
        load(double)

    def escape(m):
        m["stimuli"][0]["file"] = "../../../../etc/hostname"
    with pytest.raises(StimulusSetError, match=r"stimuli\.0\.file: String should match pattern"):
        load(_edited_copy(tmp_path, demo_set, escape, reseal=True))
    with pytest.raises(StimulusSetError, match="walkers: Field required"):
        load(_edited_copy(tmp_path, demo_set, lambda m: m.pop("walkers"), reseal=True))
    with pytest.raises(StimulusSetError, match="display_rate: Input should be greater than 0"):
        load(_edited_copy(tmp_path, demo_set, lambda m: m.update(display_rate=-60), reseal=True))
    with pytest.raises(StimulusSetError, match="not valid JSON|format"):
        (double / "manifest.json").write_text("[1, 2]")
        load(double)


def _build_command(tmp_path, out):
    """build_stimuli for the demo's 26 walkers and one target (60 files to write, 8 syntheses before
    them) into `out`."""
    proto = tmp_path / "one-target.toml"
    proto.write_text((ROOT / "protocols" / "demo.toml").read_text().replace("targets = 3", "targets = 1"))
    return [sys.executable, "-m", "stimuli.build_cli", "--protocol", str(proto), "--out", str(out), "--quiet"]


def test_concurrent_builds_of_one_set_take_turns(tmp_path):
    out = tmp_path / "set"
    cmd = _build_command(tmp_path, out)
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    results = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [r[1] for r in results]
    firsts = sorted(r[0].split(":")[0] for r in results)
    assert firsts == ["built", "up to date"]
    assert any("waiting for another build" in r[1] for r in results)
    load(out)
    assert not list(tmp_path.glob(".set.partial-*"))


def test_an_interrupted_build_leaves_no_set(tmp_path, small):
    out = tmp_path / "killed"
    proc = subprocess.Popen(_build_command(tmp_path, out), cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    partial = None
    while time.time() < deadline and proc.poll() is None:
        found = list(tmp_path.glob(".killed.partial-*/walks/*.npy"))
        if len(found) >= 10:
            partial = found[0].parents[1]
            break
        time.sleep(0.01)
    assert partial is not None, "the build never started writing"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    # the next build (a small protocol's, to be quick) cleans the leftover and completes
    assert main(["--protocol", str(small[0]), "--out", str(out), "--quiet"]) == 0
    assert not partial.exists()
    load(out)


def test_the_clean_up_keeps_leg_bones(tmp_path, small, demo_walks):
    stim, _ = build_set(load_protocol(small[0]), demo_walks, tmp_path / "fixed", fix_feet=True, progress=False)
    entries = [s for s in stim.manifest["stimuli"] if s["m"] == 4.0]
    assert all(e["cleanup"]["points_max_cm"] > 0 for e in entries)  # something was cleaned
    pts = stim.positions(entries[0]["walker"], 4.0)
    parents = stim.parents
    knee = stim.manifest["skeleton"]["feet"][0][0]
    thigh = np.linalg.norm(pts[:, parents[knee]] - pts[:, parents[parents[knee]]], axis=1)
    shank = np.linalg.norm(pts[:, knee] - pts[:, parents[knee]], axis=1)
    assert np.ptp(thigh) < 0.05 and np.ptp(shank) < 0.05


def test_real_set_from_the_shared_takes(targets_set):
    stim = targets_set
    # the protocol's 8 and two eighteenths of the takes (tests/stimuli/conftest.py), some of them the same
    assert len(stim.walkers) >= 0.95 * 175 and 20 + 8 >= len(stim.targets) >= 20
    assert len(stim.manifest["stimuli"]) == 2 * len(stim.walkers) + len(stim.targets) * 8
    assert stim.manifest["inputs"][0]["source"].endswith(".bvh")
    pts = stim.positions(stim.targets[0], 4.0)
    assert np.isfinite(pts).all() and pts.dtype == np.float32


def test_cli_and_preview(tmp_path, demo_set, capsys):
    assert main(["--protocol", str(tmp_path / "none.toml")]) == 2
    assert "cannot read protocol" in capsys.readouterr().err
    gif = tmp_path / "p.gif"
    assert main(["preview", "--stimuli", str(demo_set.path), "--walker", demo_set.targets[0], "--m", "4",
                 "--out", str(gif)]) == 0
    from PIL import Image
    with Image.open(gif) as im:
        assert im.n_frames > 20
        shown = 0
        for k in range(im.n_frames):
            im.seek(k)
            shown += im.info["duration"]
    # issue 44: at the clip's own speed (two loops; a GIF counts in centiseconds)
    clip_s = demo_set.entry(demo_set.targets[0], 4.0)["duration_s"]
    assert abs(shown / 1000 / 2 - clip_s) < 0.05 * clip_s, (shown, clip_s)
    assert main(["preview", "--stimuli", str(demo_set.path), "--walker", "nobody"]) == 2


def test_a_stricter_judge_makes_stimuli_again_and_refuses_only_walkers_beyond_it(tmp_path, small, demo_walks,
                                                                                monkeypatch):
    """A stricter knee rule (flexion past 60 degrees) finds stimuli beyond a person: they are made again
    with less of their walker's deviation until the rule passes, and only a walker whose own walk
    (m = 0) breaks it stays beyond: "flag" builds the set and names those, "refuse" builds none and
    lists every one, by measure, naming no file."""
    import stimuli.clips as clips
    original = clips.beyond

    def strict(measures, *rest, **named):
        why = original(measures, *rest, **named)
        if measures.knee_max_deg > 60:
            why["knee flexion"] = f"a knee flexed to {measures.knee_max_deg:.1f} deg (recorded: 60.0 at most)"
        return why
    monkeypatch.setattr(clips, "beyond", strict)
    demo_protocol = load_protocol(small[0])  # m = 0 and 4: quick
    flagged, _ = build_set(demo_protocol, demo_walks, tmp_path / "flag", progress=False)
    judged = flagged.manifest["verdict"]
    synthesised = [e for e in flagged.manifest["stimuli"] if e["m"] is not None]
    remade = [e for e in synthesised if e.get("remade")]
    assert remade and judged["remade_by"]["knee flexion"] == len(remade)
    for e in remade:
        assert "knee flexion" in e["remade"]["by"] and e["m"] == 4.0
        # made again within the rule, or its walker's own walk is past it too
        assert (e["measures"]["knee_max_deg"] <= 60) != (e["remade"]["how"] == "walker"), e["remade"]
    flexed = [e for e in synthesised if e["measures"]["knee_max_deg"] > 60]
    assert all(e["m"] == 0.0 or e["remade"]["how"] == "walker" for e in flexed)
    assert judged["beyond"] == len(flexed) and judged.get("by_measure", {}).get("knee flexion", 0) == len(flexed)
    assert "## Made again by the judges" in (flagged.path / "quality.md").read_text()
    if not flexed:
        pytest.fail("no demo walker's own knee flexes past 60 degrees: the refusal is not tested")
    refusing = demo_protocol.model_copy(
        update={"stimuli": demo_protocol.stimuli.model_copy(update={"extremes": "refuse"})})
    with pytest.raises(BuildError) as err:
        build_set(refusing, demo_walks, tmp_path / "refuse", progress=False)
    text = str(err.value)
    assert 'extremes = "refuse"' in text and f"(knee flexion {judged['beyond']})" in text
    for sid in judged["stimuli"]:  # every one, not the first three
        assert f"  {sid}: a knee flexed to" in text
    assert "quality.md" not in text and "fidelity.csv" not in text  # no file of a set that was not written
    assert not (tmp_path / "refuse").exists()


def test_the_manifest_says_what_was_found_in_each_take(demo_set, demo_protocol):
    inputs = demo_set.manifest["inputs"]
    assert len(inputs) == demo_protocol.stimuli.demo_walkers
    for i in inputs:
        c = i["capture"]
        assert (c["unit"], c["up"], c["filled"], c["folded"]) == ("cm", "y", [], [])
        assert c["joints"]["Foot_L"] == "Foot_L" and 150 < c["height_cm"] < 200
    assert demo_set.manifest["capture"] == f"{len(inputs)} takes; unit cm; up Y"


def test_a_set_from_takes_of_another_skeleton_and_unit(tmp_path, small):
    from stimuli import walks_from_folder
    from synthesis import demo_walkers, write_bvh
    from tests.synthesis.test_figure import MIXAMO, renamed, scaled
    src = tmp_path / "takes"
    src.mkdir()
    for m in demo_walkers(n=10, seed=4):
        write_bvh(scaled(renamed(m, MIXAMO), 0.01), src / f"{m.name}.bvh")
    stim, _ = build_set(load_protocol(small[0]), walks_from_folder(src), tmp_path / "set", progress=False)
    capture = stim.manifest["inputs"][0]["capture"]
    assert capture["unit"] == "m" and capture["joints"]["UpperLeg_L"] == "mixamorig:LeftUpLeg"
    assert stim.manifest["capture"] == "10 takes; unit m; up Y; 10 with other joint names"
    assert stim.manifest["skeleton"]["units"] == "cm" and len(stim.walkers) == 10


def test_a_capture_floor_is_no_part_of_the_walk(tmp_path, real_data, small):
    """Issue 28 (item 6): a lab's take whose capture puts the floor 8 cm below its origin, pooled with
    shared takes, gives the clips the same take gives captured on the floor, at every level and for
    every other walker too (before: 8 cm above the others at m = 0, 13 cm at m = 4); judged by
    where the points are, not by the stance rule the build applies."""
    from synthesis import Pose, read_bvh, write_bvh
    files = sorted(real_data.glob("*.bvh"))
    sets = {}
    for raise_cm in (0.0, 8.0):
        src = tmp_path / f"takes_{raise_cm:g}"
        src.mkdir()
        for p in files[::17][:10]:
            os.link(p, src / p.name)
        pose = Pose.from_motion(read_bvh(files[8]))
        trans = pose.translations.copy()
        trans[:, pose.skeleton.index("Hips"), 1] += raise_cm
        write_bvh(pose.replace(translations=trans).to_motion(), src / "lab_walk.bvh")
        sets[raise_cm], _ = build_set(load_protocol(small[0]), walks_from_folder(src), tmp_path / f"set_{raise_cm:g}",
                                      targets=["lab_walk", files[0].stem], progress=False)
    flat, raised = sets[0.0], sets[8.0]
    assert raised.manifest["skeleton"]["floor_cm"] == flat.manifest["skeleton"]["floor_cm"] == 0.0
    entries = [(e["walker"], e["m"]) for e in flat.manifest["stimuli"]]
    assert ("lab_walk", 4.0) in entries and len(entries) == 11 * 2 + 2
    for walker, m in entries:
        a, b = flat.positions(walker, m), raised.positions(walker, m)
        assert a.shape == b.shape
        assert np.abs(b[..., 1] - a[..., 1]).max() < 0.5, (walker, m)
