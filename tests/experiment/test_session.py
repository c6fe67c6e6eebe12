"""run_session end to end under an X server (Xvfb in CI): autopilot, screenshots, xdotool, kill and resume."""
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from core.trial_schema import NAMES
from experiment.layout import make_layout
from experiment.records import finished_trials
from stimuli import load_protocol

from ..conftest import FAST, ROOT, killed_after


def run_session(*args, env=None, **kw):
    cmd = [sys.executable, "-m", "experiment.run_session_cli", *map(str, args)]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env, **kw)


def read_tsv(path):
    lines = path.read_text().splitlines()
    header = lines[0].split("\t")
    return [dict(zip(header, line.split("\t"))) for line in lines[1:]]


# the windowed autopilot's clicks go through the X server, so a loaded machine can make one late: at
# --speed 50 a search still waits 0.6 s for it
WINDOWED = 50


@pytest.fixture(scope="module")
def windowed_demo(xserver, demo_set, tmp_path_factory):
    """The demo protocol's whole session, windowed, answered by the autopilot through the X server,
    with a screenshot of every search display: (its results folder, its shots, the run). Run once;
    the tests read it."""
    results = tmp_path_factory.mktemp("windowed")
    shots = results / "shots"
    res = run_session("--subject", "07", "--protocol", ROOT / "protocols" / "demo.toml", "--stimuli", demo_set.path,
                      "--results", results, "--windowed", "--autopilot", "--speed", WINDOWED, "--screenshots", shots)
    return results, shots, res


def test_full_demo_session_in_autopilot(windowed_demo, demo_set):
    tmp_path, shots, res = windowed_demo
    assert res.returncode == 0, res.stderr
    tsv = tmp_path / "sub-07" / "ses-1" / "beh" / "sub-07_ses-1_task-gaitsearch_beh.tsv"
    rows = read_tsv(tsv)
    assert len(rows) == 2 + 3 * 9 * 2  # the demo: 2 practice, 3 targets x 9 levels x 2 repetitions
    assert list(rows[0]) == list(NAMES)
    for r in rows:
        positions = json.loads(r["positions"])
        clicks = json.loads(r["clicks"])
        assert len(positions) == 6 and positions[int(r["target_position"])] == r["target"]
        assert float(r["rt"]) > 0 and r["correct"] in ("0", "1") and int(r["n_clicks"]) == len(clicks) >= 1
        assert clicks[-1][1] == int(r["target_position"]) and clicks[-1][0] == pytest.approx(float(r["rt"]), abs=1e-5)
        assert r["click_clock"] in ("x-server", "poll") and r["simulated"] == "1"
    # the X server's timestamps; a press its listener thread has not seen within Inputs.WAIT (a
    # loaded machine) falls back to the poll time, and the row says so
    assert sum(r["click_clock"] == "x-server" for r in rows) >= 0.8 * len(rows)
    assert sum(r["practice"] == "1" for r in rows) == 2
    meta = json.loads(tsv.with_suffix(".json").read_text())
    for key in ("Software", "ProtocolSHA256", "StimulusManifestSHA256", "Seed", "StartTime", "EndTime"):
        assert meta[key] is not None, key
    # the column descriptions sit at the dataset root, where BIDS inheritance hands them to every session
    columns = json.loads((tmp_path / "task-gaitsearch_beh.json").read_text())
    assert all("Description" in columns[c] for c in NAMES) and columns["rt"]["Units"] == "s"
    assert meta["Status"] == "completed" and meta["Speed"] == WINDOWED
    disp = meta["Runs"][0]["Display"]
    assert disp["Resolution"] == [1280, 720] and disp["MeasuredRefreshHz"] > 0 and "GLRenderer" in disp
    assert meta["StimulusManifestSHA256"] == demo_set.manifest_sha256()
    assert len(list(shots.glob("*.png"))) == len(rows)


def test_search_display_shows_six_figures_in_six_boxes(windowed_demo):
    from PIL import Image
    _, shots, res = windowed_demo
    assert res.returncode == 0, res.stderr
    protocol = load_protocol(ROOT / "protocols" / "demo.toml")
    layout = make_layout(protocol.display, protocol.monitor, 6, (1280, 720), screen_width_px=1920)
    img = np.asarray(Image.open(sorted(shots.glob("*.png"))[0]).convert("L")).astype(int)
    figure = img > 240  # white figure pixels; boxes are mid grey, the background grey
    counted = np.zeros_like(figure)
    for (cx, cy) in layout.centres:
        x0, x1 = int(cx - layout.cell[0] / 2) + 4, int(cx + layout.cell[0] / 2) - 4
        y0, y1 = int(cy - layout.cell[1] / 2) + 4, int(cy + layout.cell[1] / 2) - 4
        inside = figure[y0:y1, x0:x1]
        assert inside.sum() > 500  # a figure in every box
        counted[y0:y1, x0:x1] = True
        box = img[int(cy - layout.cell[1] / 2) + 1, x0:x1]
        assert np.median(box) > img[5, 5] + 10  # the box outline is drawn, brighter than the background
    assert figure[~counted].sum() == 0  # nothing outside the boxes


@pytest.mark.skipif(shutil.which("xdotool") is None, reason="xdotool not installed (apt-get install xdotool)")
def test_clicks_injected_with_xdotool_select_the_intended_figure(xserver, small, tmp_path):
    proto_path, stim = small
    proc = subprocess.Popen([sys.executable, "-m", "experiment.run_session_cli", "--subject", "09", "--protocol",
                             proto_path,
                             "--stimuli", stim.path, "--results", tmp_path, "--windowed", "--speed", "10"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    tsv = tmp_path / "sub-09" / "ses-1" / "beh" / "sub-09_ses-1_task-gaitsearch_beh.tsv"
    sidecar = tsv.with_suffix(".json")
    protocol = load_protocol(proto_path)
    layout = make_layout(protocol.display, protocol.monitor, 6, (1280, 720), screen_width_px=1920)
    deadline = time.time() + 120
    while not sidecar.exists() and time.time() < deadline:
        time.sleep(0.05)
    plan = json.loads(sidecar.read_text())["Design"]["Trials"]
    wrong_of = {t["trial"]: (t["target_position"] + 1) % 6 for t in plan}

    def xdo(*a):
        subprocess.run(["xdotool", *map(str, a)], check=True, env={**os.environ})

    while proc.poll() is None and time.time() < deadline:
        done = len(finished_trials(tsv)) if tsv.exists() else 0
        if done == len(plan):
            xdo("key", "space")
            time.sleep(0.05)
            continue
        spec = plan[done]
        for pos in (wrong_of[spec["trial"]], spec["target_position"]):
            x, y = layout.centres[pos]
            xdo("mousemove", int(x), int(y), "click", "1")
            time.sleep(0.03)
        xdo("key", "space")
        time.sleep(0.03)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    rows = read_tsv(tsv)
    assert len(rows) == len(plan)
    intended = {t["trial"]: {wrong_of[t["trial"]], t["target_position"]} for t in plan}
    for r in rows:
        k = int(r["trial"])
        clicks = json.loads(r["clicks"])
        assert clicks[-1][1] == int(r["target_position"])  # the click on the target ended the trial
        # every click landed where the test clicked, for this trial or (a click in flight when the
        # previous trial ended) the one before
        assert all(pos in intended[k] | intended.get(k - 1, set()) for _, pos in clicks)
        if clicks[0][1] != int(r["target_position"]):
            assert r["correct"] == "0"


def test_killed_session_resumes_without_loss_or_duplicates(xserver, small, tmp_path):
    proto_path, stim = small
    args = ["--subject", "11", "--protocol", proto_path, "--stimuli", stim.path, "--results", tmp_path,
            "--windowed", "--autopilot", "--speed", "6"]
    tsv = tmp_path / "sub-11" / "ses-1" / "beh" / "sub-11_ses-1_task-gaitsearch_beh.tsv"
    killed_after([sys.executable, "-m", "experiment.run_session_cli", *args], tsv, 2)
    before = read_tsv(tsv)
    total = len(json.loads(tsv.with_suffix(".json").read_text())["Design"]["Trials"])
    assert 2 <= len(before) < total
    refused = run_session(*args)
    assert refused.returncode == 2 and "--resume" in refused.stderr
    assert read_tsv(tsv) == before  # nothing overwritten
    resumed = run_session(*args[:-1], FAST, "--resume")  # the rest of it at the speed of tests that need no kill
    assert resumed.returncode == 0, resumed.stderr
    rows = read_tsv(tsv)
    assert rows[:len(before)] == before
    assert [int(r["trial"]) for r in rows] == list(range(1, total + 1))
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Status"] == "completed" and len(meta["Runs"]) == 2


def test_bad_subject_label_is_refused(tmp_path):
    res = run_session("--subject", "03-x", "--results", tmp_path)
    assert res.returncode == 2 and "letters and digits" in res.stderr


SLOW = 8  # the windowed sessions below are changed by xdotool while they run: a trial takes about 1 s


def _windowed_autopilot(small, tmp_path, subject: str, rows: int):
    """run_session windowed with the autopilot at --speed SLOW, started; returns it and its table's
    path once `rows` trials are recorded."""
    proto_path, stim = small
    tsv = tmp_path / f"sub-{subject}" / "ses-1" / "beh" / f"sub-{subject}_ses-1_task-gaitsearch_beh.tsv"
    proc = subprocess.Popen([sys.executable, "-m", "experiment.run_session_cli", "--subject", subject, "--protocol",
                             proto_path,
                             "--stimuli", stim.path, "--results", tmp_path, "--windowed", "--autopilot",
                             "--speed", str(SLOW)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and (not tsv.exists() or len(finished_trials(tsv)) < rows):
        time.sleep(0.02)
    return proc, tsv


@pytest.mark.skipif(shutil.which("xdotool") is None, reason="xdotool not installed (apt-get install xdotool)")
def test_escape_then_y_ends_the_session_cleanly(xserver, small, tmp_path):
    proc, tsv = _windowed_autopilot(small, tmp_path, "12", rows=1)
    subprocess.run(["xdotool", "key", "Escape"], check=True)
    time.sleep(0.5)
    subprocess.run(["xdotool", "key", "y"], check=True)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    assert "aborted" in out
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Status"] == "aborted" and meta["TrialsFinished"] == len(finished_trials(tsv)) >= 1


@pytest.mark.skipif(shutil.which("xdotool") is None, reason="xdotool not installed (apt-get install xdotool)")
def test_a_window_resized_in_a_trial_pauses_it_and_shows_it_again(xserver, small, tmp_path):
    """Issue 29 (3), the lab: the window made smaller (xdotool, as a window manager or a mode switch
    would) during a trial pauses it until it is back at its size; before its commit the trial is
    shown again and its row says so; the change is in the sidecar's Runs."""
    proc, tsv = _windowed_autopilot(small, tmp_path, "14", rows=2)
    # trial 2 answered: its feedback and pause, then trial 3's fixation (no screen between them)
    tr = load_protocol(small[0]).trial
    time.sleep((tr.feedback_s * tr.feedback + tr.iti_s + 0.5 * tr.fixation_s) / SLOW)
    size = lambda w, h: subprocess.run(["xdotool", "search", "--name", "gait search", "windowsize", str(w), str(h)],
                                       check=True)
    size(640, 360)
    time.sleep(0.5)
    size(1280, 720)
    out, err = proc.communicate(timeout=90)
    assert proc.returncode == 0, err
    rows = {int(r["trial"]): r for r in read_tsv(tsv)}
    changes = json.loads(tsv.with_suffix(".json").read_text())["Runs"][0]["DisplayChanges"]
    assert len(changes) == 1 and changes[0]["Kinds"] == ["resize"], changes
    k = changes[0]["Trial"]
    before_commit = changes[0]["Phase"] in ("fixation", "target", "blank", "search")
    print("the window changed in trial", k, "at its", changes[0]["Phase"])
    assert rows[k]["disturbances"] == ('["resize"]' if before_commit else "[]")
    assert rows[k]["interruptions"] == ("1" if before_commit else "0")
    assert all(r["disturbances"] == "[]" and r["interruptions"] == "0" for t, r in rows.items() if t != k)


def test_figures_that_do_not_fit_are_refused_and_a_refused_force_keeps_the_session(small, tmp_path):
    proto_path, stim = small
    res = run_session("--subject", "31", "--protocol", proto_path, "--stimuli", stim.path, "--results", tmp_path,
                      "--offscreen", "--autopilot", "--speed", FAST)
    assert res.returncode == 0, res.stderr
    tsv = tmp_path / "sub-31" / "ses-1" / "beh" / "sub-31_ses-1_task-gaitsearch_beh.tsv"
    before = tsv.read_bytes(), tsv.with_suffix(".json").read_bytes()
    assert json.loads(before[1])["Runs"][0]["Display"]["FigureScale"] == 1.0
    assert {r["frame_timing"] for r in read_tsv(tsv)} == {"clock"}  # offscreen: no vsync to count frames by
    huge = tmp_path / "huge.toml"
    huge.write_text(proto_path.read_text().replace('layout = "grid"', 'layout = "grid"\ncell_width_deg = 60'))
    res = run_session("--subject", "31", "--protocol", huge, "--stimuli", stim.path, "--results", tmp_path,
                      "--offscreen", "--autopilot", "--speed", FAST, "--force")
    assert res.returncode == 2 and "does not fit the 1280x720 window" in res.stderr and "--allow-shrink" in res.stderr
    assert (tsv.read_bytes(), tsv.with_suffix(".json").read_bytes()) == before  # still where --resume looks
    assert not list(tsv.parent.glob("*.bak-*"))
    res = run_session("--subject", "31", "--protocol", huge, "--stimuli", stim.path, "--results", tmp_path,
                      "--offscreen", "--autopilot", "--speed", FAST, "--force", "--allow-shrink")
    assert res.returncode == 0, res.stderr
    scale = json.loads(tsv.with_suffix(".json").read_text())["Runs"][0]["Display"]["FigureScale"]
    assert 0.1 < scale < 0.5 and len(list(tsv.parent.glob("*.bak-*"))) == 2
