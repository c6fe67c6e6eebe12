"""One task, two runners: the same input schedule through run_session (offscreen) and through the
exported page (headless Chromium through Playwright, and headless Firefox ESR through WebDriver BiDi,
real input events in both), and the rows compared field by field.

The schedule holds every rule a participant can meet: a click outside the figures, a wrong click, the
right one, a timeout, feedback after each, and Escape then N in every phase (fixation, target, blank,
search, feedback, pause) and on the text screens, and at the end Escape then Y in a pause."""
import functools
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from core.trial_schema import session_paths
from experiment.online.driver import PageRun, run_browser_session
from experiment.online.export import export
from experiment.online.ingest import main as import_main
from stimuli import build_set, load_protocol

from ..conftest import ROOT
from .test_online import _browser, _jspsych, _rows

SPEED = 2.0
SIZE = (1280, 800)
OWN_MS = 200  # the page's own error a loaded machine may give a click (ms), less than the clicks' spacing
PROTOCOL = """
[study]
name = "conformance"

[stimuli]
levels = [0, 2, 4]
targets = 1
display_rate = 60
dataset = "demo"
seed = 0

[trial]
fixation_s = 1.0
target_s = 1.0
blank_s = 1.0
search_timeout_s = 5.0
feedback_s = 2.0
iti_s = 0.7
response = "until_correct"
feedback = true

[design]
repetitions = 1
practice_trials = 2
break_every = 1

[display]
layout = "grid"
columns = 3

[monitor]
viewing_distance_cm = 57.0
screen_width_cm = 53.0
"""


def esc(on, trial=None, after=0.2, answer="n"):
    first = {"on": on, "after_s": after, "key": "escape"} | ({"trial": trial} if trial else {})
    return [first, {"on": "confirm", "after_s": 0.2, "key": answer}]


def click(what, after, trial=None):
    return {"on": "search", "after_s": after, "click": what} | ({"trial": trial} if trial else {})


SCHEDULE = (
    esc("screen:instructions") + [{"on": "confirm", "after_s": 0.6, "key": "space"}]
    # trial 1: interrupted in its fixation; then outside, between two boxes, wrong, right; Escape-N in
    # its feedback
    # (clicks 0.5 s of protocol time apart, so that each recorded click is matched to the one sent; every
    # phase and timeout long enough that a key or click the driver sends late on a loaded machine still
    # falls in the phase it is meant for. A screenshot holds the driver 130-290 ms, and more under load:
    # with a 3 s search and 1 s feedback, CI's run sent the right click past the timeout. With 5 s and 2 s,
    # each runs as planned when every screenshot is held 0.9 s more; the old lengths failed at 0.6 s)
    + esc("fixation", 1, 0.3) + [click("outside", 0.2, 1), click("between", 0.7, 1), click("other", 1.2),
                                 {"on": "search", "after_s": 1.6, "shot": "wrong"}, click("target", 2.1)]
    + [{"on": "feedback", "trial": 1, "after_s": 0.1, "shot": "right"}] + esc("feedback", 1)
    # trial 2: interrupted in its target and (shown again) in its blank; then a timeout; Escape-N in the pause
    + esc("target", 2, 0.3) + esc("blank", 2, 0.15)
    + [{"on": "feedback", "trial": 2, "after_s": 0.1, "shot": "reveal"}] + esc("pause", 2)
    + esc("screen:practice_done") + [{"on": "confirm", "after_s": 0.6, "key": "space"}]
    # trial 3: interrupted in its search after a wrong click; shown again: wrong, then right
    + [click("other", 0.2, 3)] + esc("search", 3, 0.5) + [click("other", 0.4, 3), click("target", 0.9, 3)]
    + [{"on": "screen:break", "after_s": 0.3, "key": "space"}]
    # trial 4: right at once; Escape then Y in its pause: the session ends, trial 4 kept, trial 5 not run
    + [click("target", 0.5, 4)] + esc("pause", 4, answer="y")
)
TIMES = ("rt",)
PLANNED = ("trial", "block", "practice", "target", "m", "distractors", "positions", "target_position")
SAME = PLANNED + ("correct", "n_clicks", "timed_out", "interruptions", "speed", "simulated")


def _page(browser: str, tmp, out):
    # the lab's pixels per cm (1280 px over the protocol's 53 cm): the same layout in both runners
    return run_browser_session(out, "01", PageRun(speed=SPEED, size=SIZE, px_per_cm=SIZE[0] / 53.0, timeout_s=300,
                               schedule=SCHEDULE, browser=browser, shots=tmp / f"shots-{browser}",
                               collect="document.getElementById('gait-end').innerText"))


@pytest.fixture(scope="module")
def lab(tmp_path_factory, demo_walks):
    """The protocol's set, the export, and run_session's session with the schedule, started in the
    background, and Firefox's page session in a thread: each sleeps through its holds, so Chromium's
    session runs beside them. Returns (folder, a function that waits for the lab's session and
    returns its CompletedProcess, the export, {browser: the Future of its page session})."""
    _jspsych()
    tmp = tmp_path_factory.mktemp("conformance")
    (tmp / "conformance.toml").write_text(PROTOCOL)
    protocol = load_protocol(tmp / "conformance.toml")
    stim, _ = build_set(protocol, demo_walks, tmp / "set", progress=False)
    (tmp / "schedule.json").write_text(json.dumps(SCHEDULE))
    proc = subprocess.Popen([sys.executable, "-m", "experiment.run_session_cli", "--subject", "01", "--protocol",
                             str(tmp / "conformance.toml"), "--stimuli", str(tmp / "set"),
                             "--results", str(tmp / "lab"),
                             "--offscreen", "--size", "1280x800", "--replay", str(tmp / "schedule.json"),
                             "--screenshots", str(tmp / "shots-lab"), "--speed", str(SPEED)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    @functools.cache
    def finished() -> subprocess.CompletedProcess:
        out, err = proc.communicate(timeout=300)
        return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    out = export(protocol, stim, tmp / "export", ["01"], sessions=["1"], testing=True)
    pool = ThreadPoolExecutor(1)
    pages = {}
    try:
        _browser("firefox")
        pages["firefox"] = pool.submit(_page, "firefox", tmp, out)
    except pytest.skip.Exception:
        pass  # its test skips, saying why
    try:
        yield tmp, finished, out, pages
    finally:
        proc.kill()  # gone already, unless a test failed before waiting for it
        proc.communicate()
        pool.shutdown()


@pytest.fixture(scope="module", params=["chromium", "firefox"])
def conformance(request, lab):
    tmp, finished, out, pages = lab
    _browser(request.param)
    run = pages[request.param].result() if request.param in pages else _page(request.param, tmp, out)
    assert run.state == "finished", run.error
    # Escape then Y stopped it: the end screen says so, not "complete" (issue 29)
    assert run.collected.startswith("The session was stopped.") and "complete" not in run.collected, run.collected
    (tmp / f"{request.param}.jsonl").write_text(run.records)
    online = tmp / f"online-{request.param}"
    assert import_main([str(tmp / f"{request.param}.jsonl"), "--export", str(out), "--results", str(online)]) == 0
    return tmp, finished(), online, request.param, run.clicks


def test_the_lab_and_the_page_record_the_same_session_from_the_same_input(conformance):
    tmp, lab, online, browser, sent = conformance
    assert lab.returncode == 1, lab.stderr  # Escape then Y: aborted
    assert "aborted" in lab.stdout and "continue it with: run_session --subject 01" in lab.stdout
    lab_rows = _rows(session_paths(tmp / "lab", "01", "1")[0])
    page_rows = _rows(session_paths(online, "01", "1")[0])
    assert [r["trial"] for r in lab_rows] == [r["trial"] for r in page_rows] == ["1", "2", "3", "4"]
    late_ms = [round(c["sent"] - c["due"]) for c in sent]  # each click's lateness, for a failure's message
    for a, b in zip(lab_rows, page_rows):
        assert {k: a[k] for k in SAME} == {k: b[k] for k in SAME}, (a["trial"], late_ms)
        lab_clicks, page_clicks = json.loads(a["clicks"]), json.loads(b["clicks"])
        assert [p for _, p in lab_clicks] == [p for _, p in page_clicks]
        # the page's clicks are real input events: the driver sends each when the page's clock says it is
        # due, and a busy page makes it late. The page's own error is its recorded time against when the
        # click was sent; less the driver's lateness, its times are the lab's (protocol time). How small
        # that error is, is the timing benchmark's to measure (BENCHMARKS.md: a few ms, tails to ~60 ms
        # in Firefox on a loaded machine); here it shows that the time recorded is the click's own, within
        # OWN_MS: in a full run beside other tests a page recorded a click 121 ms after it was sent (the clicks
        # are 250 ms apart)
        for (ta, _), (tb, _) in zip(lab_clicks, page_clicks):
            event = 1000 * float(b["onset_time"]) + 1000 * tb / SPEED
            click = max((c for c in sent if c["sent"] <= event + 2), key=lambda c: c["sent"])  # the last sent before
            own = event - click["sent"]  # ms; Firefox gives whole ms
            assert -2 <= own <= OWN_MS, (a["trial"], own)
            late = (click["sent"] - click["due"]) / 1000 * SPEED
            assert tb - late == pytest.approx(ta, abs=OWN_MS / 1000 * SPEED), a["trial"]
        if a["rt"] != "n/a":
            assert float(b["rt"]) == pytest.approx(page_clicks[-1][0], abs=1e-6)
            assert float(a["rt"]) == pytest.approx(lab_clicks[-1][0], abs=1e-6)
    one, two, three, four = lab_rows
    # what the schedule did, as both runners recorded it
    # outside the grid, and between two boxes (issue 29: that space belonged to a figure): no position
    assert [p for _, p in json.loads(one["clicks"])[:2]] == [None, None]
    assert one["n_clicks"] == "4" and one["correct"] == "0"
    assert one["interruptions"] == "1" and two["interruptions"] == "2" and three["interruptions"] == "1"
    assert two["timed_out"] == "1" and two["rt"] == "n/a" and two["n_clicks"] == "0"
    # the interrupted showing's click is not in the row: the showing answered has two
    assert three["n_clicks"] == "2" and four["interruptions"] == "0" and four["correct"] == "1"
    lab_meta = json.loads(session_paths(tmp / "lab", "01", "1")[1].read_text())
    page_meta = json.loads(session_paths(online, "01", "1")[1].read_text())
    assert lab_meta["Status"] == "aborted" and lab_meta["TrialsFinished"] == 4
    assert page_meta["TrialsFinished"] == 4 and page_meta["Status"] in ("aborted", "incomplete")
    # the page asked for full screen at the first SPACE (a real key press, as a participant's): Chromium
    # gives it, headless Firefox refuses it and the session goes on in its window (issue 29)
    full = [r["Display"]["FullScreen"] for r in page_meta["Runs"]]
    if browser == "chromium":
        assert [c["On"] for f in full for c in f["Changes"]] == [True] and not any(f["Refused"] for f in full), full
    else:
        assert any(f["Refused"] for f in full) and not any(c["On"] for f in full for c in f["Changes"]), full


def _marked(png, kind, protocol) -> list[int]:
    """How many pixels of the mark colour of `kind` each position's box holds in a screenshot."""
    from PIL import Image

    from experiment.layout import make_layout
    from experiment.look import LOOK
    layout = make_layout(protocol.display, protocol.monitor, protocol.figures, SIZE, screen_width_px=SIZE[0])
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    colour = np.array(LOOK["colours"][kind]) * 255
    near = (np.abs(img - colour) < 40).all(axis=-1)
    counts = []
    for cx, cy in layout.centres:
        w, h = layout.cell
        counts.append(int(near[int(cy - h / 2):int(cy + h / 2), int(cx - w / 2):int(cx + w / 2)].sum()))
    return counts


def test_feedback_marks_the_click_just_made_and_a_timeout_shows_the_target(conformance):
    tmp, _, online, browser, _ = conformance
    rows = _rows(session_paths(online, "01", "1")[0])
    one, two = rows[0], rows[1]
    wrong_at = json.loads(one["clicks"])[2][1]  # the wrong click on a figure, trial 1
    for runner in ("lab", browser):
        shots = tmp / f"shots-{runner}"
        cases = {"wrong": ("wrong", wrong_at), "right": ("right", int(one["target_position"])),
                 "reveal": ("reveal", int(two["target_position"]))}
        for shot, (kind, where) in cases.items():
            counts = _marked(shots / f"{shot}.png", kind, load_protocol(tmp / "conformance.toml"))
            # the mark's outline (4 px round the box) and its word are there, and only there (issue 29:
            # a top-row box's word was drawn in the box below)
            assert counts[where] > 500, (runner, shot, counts)
            assert sum(counts) - counts[where] <= 2, (runner, shot, counts)
