"""The study online with a recruiting platform (issue 29): the platform's IDs recorded, a planned
label for each arriving participant under JATOS (two at once), the way back with a completion code."""
import hashlib
import json
import threading
import time
import zipfile
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from core.trial_schema import session_paths
from experiment.online.driver import PageRun, _observer, _PlaywrightPage, chromium_browser, run_browser_session
from experiment.online.export import export
from experiment.online.ingest import main as import_main
from observers import load_params
from stimuli import load_protocol
from stimuli.protocol import ProtocolError

from ..conftest import FAST_PAGE, ROOT, one_target
from .test_online import _browser, _jspsych, _rechained, _rows

PROLIFIC = '\n[online]\nplatform = "prolific"\ncompleted_code = "C1A2B3"\naborted_code = "STOP42"\n' \
           'screened_out_code = "SCRN7"\n'

# JATOS's batch session as jatos.js offers it: kept by the server (JatosStub below), each page holding
# a copy fetched before onLoad's callback runs, versioned as JATOS versions it: a write made from an
# outdated copy is refused (and the page's copy brought up to date, as JATOS's push would). A write
# waits until `stubTogether` pages have read the session, so that participants arriving together all
# read before any writes, however loaded the machine. Served without JatosStub (a plain static
# host), the batch session starts empty and stays in the page.
JATOS_BATCH_STUB = """(function () {
  const q = Object.fromEntries(new URLSearchParams(location.hash.slice(1)));
  let copy = { version: 0, data: {} }, served = true;
  const loaded = fetch("stub-batch?worker=" + q.stubWorker).then((r) => r.ok ? r.json() : (served = false, copy))
    .then((s) => { copy = s; });
  window.jatos = {
    urlQueryParameters: q, workerId: Number(q.stubWorker), studyResultId: 100 + Number(q.stubWorker), batchId: 1,
    calls: [], ended: null,
    onLoad(f) { window.addEventListener("load", () => loaded.then(f)); },
    appendResultData(text) {  // kept by the stub server too, as JATOS keeps a study result's data
      this.calls.push(text);
      return served ? fetch("stub-data?result=" + this.studyResultId, { method: "POST", body: text }).then(() => {})
        : Promise.resolve();
    },
    endStudy(ok, message) { this.ended = message; },
    endStudyAndRedirect(url, ok, message) { this.ended = message; this.redirected = url; },
    batchSession: {
      get(name) { return copy.data[name]; },
      async add(path, value) {
        if (!served) return;
        const r = await fetch("stub-batch", { method: "POST", body: JSON.stringify(
          { path: path, value: value, version: copy.version, together: Number(q.stubTogether || 1) }) });
        copy = await r.json();
        if (r.status === 409) throw new Error("batch session version conflict");
      },
    },
  };
})();
"""


class JatosStub(ThreadingHTTPServer):
    """The export's files on 127.0.0.1, and JATOS's batch session for the pages: GET stub-batch counts
    the page as a reader; POST applies {path, value} when its version is the session's (else 409 and
    a conflict counted), once `together` pages have read; POST stub-data?result=ID appends to that
    study result's data. Its state is Python's, so that every page
    sees every write at once (localStorage across renderer processes follows late)."""

    def __init__(self, folder: Path):
        stub = self

        class Handler(SimpleHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                if not self.path.startswith("/stub-batch"):
                    return super().do_GET()
                with stub.changed:
                    stub.readers += 1
                    stub.changed.notify_all()
                    self._json(200, stub.session)

            def do_POST(self):
                sent = self.rfile.read(int(self.headers["Content-Length"]))
                if self.path.startswith("/stub-data"):
                    with stub.changed:
                        result = int(self.path.split("=")[-1])
                        stub.data[result] = stub.data.get(result, "") + sent.decode()
                    return self._json(200, {})
                ask = json.loads(sent)
                with stub.changed:
                    stub.changed.wait_for(lambda: stub.readers >= ask["together"], timeout=60)
                    if ask["version"] != stub.session["version"]:
                        stub.conflicts += 1
                        return self._json(409, stub.session)
                    at, parts = stub.session["data"], ask["path"].split("/")[1:]
                    for part in parts[:-1]:
                        at = at[part]
                    at[parts[-1]] = ask["value"]
                    stub.session["version"] += 1
                    self._json(200, stub.session)

            def _json(self, status, body):
                data = json.dumps(body).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        super().__init__(("127.0.0.1", 0), partial(Handler, directory=str(folder)))
        self.session, self.readers, self.conflicts = {"version": 0, "data": {}}, 0, 0
        self.data: dict[int, str] = {}  # study result id -> the data appended to it (JATOS's data.txt)
        self.changed = threading.Condition()

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/"

    def __enter__(self):
        threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True).start()
        return self

    def __exit__(self, *exc):
        self.shutdown()
        self.server_close()


def _export(tmp_path, one_target_set, online: str, subjects=("01",), rate=60, jatos=False, observer=True):
    proto = tmp_path / "recruit.toml"
    proto.write_text(one_target(rate) + online)
    stim = one_target_set(rate, tmp_path / "set")
    return export(load_protocol(proto), stim, tmp_path / "export", list(subjects), sessions=["1"],
                  observer=load_params(None, "template") if observer else None, jatos=jatos)


@pytest.mark.parametrize("text,said", [
    ('platform = "prolific"', "needs completed_code"),
    ('platform = "sona"\ncompletion_url = "https://x.sona-systems.com/webstudy_credit.aspx?experiment_id=1"',
     r"needs completion_url: .* with \{id\}"),
    ('completion_url = "javascript:alert(1)"', "a web address"),
    ('platform = "mturk"\ncompleted_code = "has space"', "online.completed_code"),
])
def test_a_platform_setting_that_cannot_send_anyone_back_is_refused_by_key(tmp_path, text, said):
    proto = tmp_path / "p.toml"
    proto.write_text((ROOT / "protocols" / "demo.toml").read_text() + f"\n[online]\n{text}\n")
    with pytest.raises(ProtocolError, match=said):
        load_protocol(proto)


def test_participants_arriving_at_once_under_jatos_each_get_a_planned_label_of_their_own(tmp_path, one_target_set):
    """Two participants open the platform's link at once (one JATOS link, no subject in it): each
    is given a planned label no other holds, through the batch session's versioned claims; one who
    comes back gets theirs again; when every label is held the next is told, in the study's words."""
    _jspsych()
    _browser()
    out = _export(tmp_path, one_target_set, PROLIFIC, subjects=("01", "02", "03"))
    (out / "jatos.js").write_text(JATOS_BATCH_STUB)
    strings = json.loads((out / "study.json").read_text())["task"]["strings"]

    def link(base, pid, worker, together=1):
        return (f"{base}index.html?pxPerCm=37.8#PROLIFIC_PID={pid}&STUDY_ID=st1&SESSION_ID=se{worker}"
                f"&stubWorker={worker}&stubTogether={together}")

    def labelled(pages, deadline_s=60):
        """Each page's label once it has one (None where the page refused)."""
        end = time.time() + deadline_s
        while time.time() < end:
            got = [p.evaluate("() => window.gait && (gait.state === 'refused' ? 'refused' : gait.subject)")
                   for p in pages]
            if all(got):
                return [None if g == "refused" else g for g in got]
            time.sleep(0.05)
        raise AssertionError(f"pages got no label: {got}")

    def start_record(page, deadline_s=60):
        page.bring_to_front()  # a tab in the background gets no animation frames to measure the display by
        end = time.time() + deadline_s
        while page.evaluate("() => gait.state") != "running":
            assert time.time() < end, page.evaluate("() => gait.state")
            time.sleep(0.05)
        first = page.evaluate("() => gait.records()").splitlines()[0]
        return json.loads(json.loads(first)["body"])

    with JatosStub(out) as jatos:
        base = jatos.base
        context = chromium_browser().new_context(viewport={"width": 1280, "height": 800})
        try:
            pages = [context.new_page() for _ in range(2)]
            for k, page in enumerate(pages):  # both navigations under way together
                page.goto(link(base, f"pid{k}", k + 1, together=2), wait_until="commit")
            labels = labelled(pages)
            assert sorted(labels) == ["01", "02"], labels
            # the two read the claims before either wrote: one claim was refused and looked again
            assert jatos.conflicts >= 1
            for k, page in enumerate(pages):
                start = start_record(page)
                assert start["recruitment"] == {"platform": "prolific",
                                                "ids": {"PROLIFIC_PID": f"pid{k}", "STUDY_ID": "st1",
                                                        "SESSION_ID": f"se{k + 1}"}}
                assert start["label_from"] == "batch session" and start["subject"] == labels[k]
                assert start["jatos_ids"] == {"worker_id": k + 1, "study_result_id": 101 + k, "batch_id": 1}
            back, third, fourth = (context.new_page() for _ in range(3))
            back.goto(link(base, "pid0", 7), wait_until="commit")  # the first participant, again
            third.goto(link(base, "pid2", 3), wait_until="commit")
            assert labelled([back, third]) == [labels[0], "03"]
            fourth.goto(link(base, "pid3", 4), wait_until="commit")
            assert labelled([fourth]) == [None]
            assert fourth.evaluate("() => document.body.innerText").strip() == strings["study_full"]
            assert "every planned subject label of session 1 is held" in fourth.evaluate("() => gait.error")
        finally:
            context.close()


def test_a_participant_who_comes_back_under_jatos_continues_their_own_session(tmp_path, one_target_set, capsys):
    """Issue 29 (1): a participant who leaves after two trials and opens the platform's link again
    (a new JATOS worker and study result, another browser) gets their label back and goes on after
    their last finished trial in the same chain; JATOS's archive of both study results imports as one
    session of two runs, and either result alone is refused or incomplete, never a second session.
    Another participant with a link naming that label is refused; a participant who comes back after
    the end sees the end screen and records nothing."""
    _jspsych()
    _browser()
    out = _export(tmp_path, one_target_set, PROLIFIC, subjects=("01", "02"))
    (out / "jatos.js").write_text(JATOS_BATCH_STUB)
    strings = json.loads((out / "study.json").read_text())["task"]["strings"]

    def link(base, pid, worker, subject=""):
        return (f"{base}index.html?pxPerCm=37.8&autopilot=external&speed={FAST_PAGE}"
                + (f"&subject={subject}" if subject else "")
                + f"#PROLIFIC_PID={pid}&STUDY_ID=st1&SESSION_ID=se{worker}&stubWorker={worker}")

    def visit(browser, url, stop_after_records=None):
        """A browser of its own (nothing in storage), the page run until it finishes, is refused or
        holds that many records; returns (state, what JATOS received, the page's text)."""
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        try:
            page = context.new_page()
            page.goto(url)
            state = _observer(_PlaywrightPage(page), [], time.time() + 120, None, stop_after_records=stop_after_records)
            return state, page.evaluate("() => document.body.innerText")
        finally:
            context.close()  # the participant leaves: what JATOS took stays in its study result

    with JatosStub(out) as jatos:
        browser = chromium_browser()
        visit(browser, link(jatos.base, "pidA", 1), stop_after_records=3)  # start and 2 trials, then gone
        state, _ = visit(browser, link(jatos.base, "pidA", 2))
        assert state["state"] == "finished", state
        state, text = visit(browser, link(jatos.base, "pidB", 3, subject="01"))
        assert state["state"] == "refused" and "begun by another participant" in state["error"], (state, text)
        assert text.strip() == strings["link_incomplete"]
        state, text = visit(browser, link(jatos.base, "pidA", 4))
        assert state["state"] == "finished" and "C1A2B3" in text
        time.sleep(0.5)  # time for a record the last visit must not send to reach JATOS, were it sent
        first, second = jatos.data[101], jatos.data[102]
        assert set(jatos.data) == {101, 102}  # the refused and the finished participant recorded nothing
    # one chain: the return follows the last line the batch session heard of (the participant may have
    # left between JATOS taking a record and the batch session's write: then a line before the last)
    fork = json.loads(second.splitlines()[0])["prev"]
    hashes = [json.loads(line)["hash"] for line in first.splitlines()]
    assert fork in hashes and len(hashes) - hashes.index(fork) <= 2
    kept = first.splitlines()[:hashes.index(fork) + 1]
    bodies = [json.loads(json.loads(line)["body"]) for line in kept + second.splitlines()]
    assert [b["type"] for b in bodies[:3]] == ["start", "trial", "trial"] and bodies[len(kept)]["type"] == "resume"
    assert [b["row"]["trial"] for b in bodies if b["type"] == "trial"] == [1, 2, 3, 4] and bodies[-1]["type"] == "end"
    # the participant left after JATOS took trial 3 and before the batch session heard of it: the
    # return ran trial 3 again, and the first result's trial 3 is kept aside, not in the table
    row3 = next(b["row"] for b in bodies if b["type"] == "trial" and b["row"]["trial"] == 3)
    body = json.dumps({"type": "trial", "row": row3, "frame_intervals_ms": []})
    extra = json.dumps({"body": body, "prev": fork, "hash": hashlib.sha256((fork + body).encode()).hexdigest()})
    hidden = json.dumps({"type": "display", "trial": 4, "kinds": ["hidden"], "visibility": "hidden", "at": 1.0})
    left = json.dumps({"body": hidden, "prev": json.loads(extra)["hash"],
                       "hash": hashlib.sha256((json.loads(extra)["hash"] + hidden).encode()).hexdigest()})
    for name, first_text in (("jatos", first), ("stale", "\n".join(kept + [extra]) + "\n"),
                             ("left", "\n".join(kept + [extra, left]) + "\n")):
        archive = tmp_path / f"{name}.zip"
        with zipfile.ZipFile(archive, "w") as z:
            z.writestr("study_result_101/comp-result_1/data.txt", first_text)
            z.writestr("study_result_102/comp-result_2/data.txt", second)
        results = tmp_path / f"results-{name}"
        assert import_main([str(archive), "--export", str(out), "--results", str(results)]) == 0
        tsv, sidecar = session_paths(results, "01", "1")
        meta = json.loads(sidecar.read_text())
        assert meta["Status"] == "completed" and meta["TrialsFinished"] == 4 and len(meta["Runs"]) == 2
        assert [r["FirstTrial"] for r in meta["Runs"]] == [1, 3]
        received = meta["Online"]["Received"]
        assert received["StudyResultId"] == 101 and [c["StudyResultId"] for c in received["Continued"]] == [102]
        assert float(_rows(tsv)[2]["rt"]) == pytest.approx(row3["rt"], abs=1e-6)
        superseded = meta["Online"].get("Superseded", [])
        after = [json.loads(json.loads(line)["body"])["type"] for line in first_text.splitlines()[len(kept):]]
        assert [x["Trial"] for x in superseded] == [3] * after.count("trial"), (after, superseded)
        assert all(x["From"].endswith("study_result_101/comp-result_1/data.txt:1") for x in superseded)
        # a display record after the fork (the tab hidden as the participant left, under load) stays
        # with the first run: it happened
        assert len(meta["Runs"][0]["DisplayChanges"]) == sum(json.loads(json.loads(line)["body"])["type"] == "display"
                                                             for line in first_text.splitlines()), meta["Runs"]
    alone = tmp_path / "second.zip"
    with zipfile.ZipFile(alone, "w") as z:
        z.writestr("study_result_102/comp-result_2/data.txt", second)
    assert import_main([str(alone), "--export", str(out), "--results", str(tmp_path / "results")]) == 2
    assert "continues a session whose earlier records are not in this import" in capsys.readouterr().err
    assert not (tmp_path / "results" / "sub-01").exists()


def test_the_end_screen_sends_a_participant_back_with_the_code_for_how_it_ended(tmp_path, one_target_set, capsys):
    """Completed: Prolific's completion URL with the study's completed code, shown and (the records
    sent) followed; the platform's IDs in the session's sidecar. Screened out by the display: its
    own code. A model observer's session never leaves the page (it is nobody's submission)."""
    _jspsych()
    _browser()
    out = _export(tmp_path, one_target_set, PROLIFIC, jatos=True)
    (out / "jatos.js").write_text(JATOS_BATCH_STUB)
    ids = {"PROLIFIC_PID": "5f0a1b2c3d4e5f6a7b8c9d0e", "STUDY_ID": "st9", "SESSION_ID": "se9"}
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=120, query=ids,
                              collect="{back: gait.sentBack, code: document.getElementById('gait-code').textContent, "
                                      "ended: jatos.ended, redirected: jatos.redirected || null}"))
    assert run.state == "finished", run.error
    assert run.collected["back"] == {"how": "completed", "code": "C1A2B3",
                                     "url": "https://app.prolific.com/submissions/complete?cc=C1A2B3"}
    assert "C1A2B3" in run.collected["code"]
    # simulated: JATOS's study ends as it did, and nobody is sent to Prolific
    assert run.collected["redirected"] is None and run.collected["ended"] == "completed"
    data = tmp_path / "result.jsonl"
    data.write_text(run.records)
    assert import_main([str(data), "--export", str(out), "--results", str(tmp_path / "results")]) == 0
    sidecar = json.loads(session_paths(tmp_path / "results", "01", "1")[1].read_text())
    assert sidecar["Online"]["Recruitment"] == {"platform": "prolific", "ids": ids}
    assert sidecar["Online"]["LabelFrom"] == "link"
    # the label is that participant's: a session of sub-01 recorded for another Prolific ID is refused
    other = tmp_path / "other.jsonl"
    other.write_text(_rechained(run.records.splitlines(), lambda k, p: dict(
        p, recruitment={"platform": "prolific", "ids": dict(ids, PROLIFIC_PID="0000aaaa")}) if k == 0 else None))
    assert import_main([str(other), "--export", str(out), "--results", str(tmp_path / "results")]) == 2
    assert "sub-01 is already another participant's" in capsys.readouterr().err

    # a link without the participant's ID: the study's own words, the detail for the experimenter
    strings = json.loads((out / "study.json").read_text())["task"]["strings"]
    run = run_browser_session(out, "", PageRun(timeout_s=60, collect="document.body.innerText"))
    assert run.state == "refused" and "the link has no PROLIFIC_PID" in run.error
    assert run.collected.strip() == strings["link_incomplete"]

    # an export changed after it was made: the participant reads the study's words, not the SHA-256's
    clips = out / "clips.bin"
    data = bytearray(clips.read_bytes())
    data[0] ^= 1
    clips.write_bytes(bytes(data))
    run = run_browser_session(out, "01", PageRun(timeout_s=60, query=ids, collect="document.body.innerText"))
    assert run.state == "refused" and "does not match its SHA-256" in run.error
    assert run.collected.strip() == strings["broken"]

    (tmp_path / "slow").mkdir()
    slow = _export(tmp_path / "slow", one_target_set, PROLIFIC, rate=200)
    # on a static host one platform link cannot give each participant their own label
    run = run_browser_session(slow, "", PageRun(timeout_s=60, query=ids))
    assert run.state == "refused" and "on a static host" in run.error
    run = run_browser_session(slow, "01", PageRun(timeout_s=60, query=ids,
                              collect="{back: gait.sentBack, code: document.getElementById('gait-code').textContent}"))
    assert run.state == "refused" and "Hz needed" in run.error
    assert run.collected["back"] == {"how": "screened_out", "code": "SCRN7",
                                     "url": "https://app.prolific.com/submissions/complete?cc=SCRN7"}
    # issue 44: labelled as what it is, never as a completion code
    assert run.collected["code"].split("\n")[0] == strings["code_screened_out"].replace("{code}", "SCRN7")


@pytest.mark.parametrize("browser", ["chromium", "firefox"])
def test_a_participants_link_cannot_script_or_speed_up_the_session(tmp_path, one_target_set, capsys, browser):
    """?autopilot= and ?speed= only in an export made for testing, whose every session is simulated:
    on a participant's export the page refuses them (in both browsers), and a session from a testing
    export that says it is a person's is refused on import (issue 29: ?speed=2 halved every hold of
    a person's session)."""
    _jspsych()
    _browser(browser)
    out = _export(tmp_path, one_target_set, "", observer=False)
    study = json.loads((out / "study.json").read_text())
    assert study["testing"] is False
    for query in ({}, {"autopilot": "replay"}):
        run = run_browser_session(out, "01", PageRun(timeout_s=60, query=query, browser=browser))
        assert run.state == "refused" and "only in an export made for testing" in run.error, run.error
    if browser == "firefox":  # what follows is the import's, the same whichever browser recorded it
        return
    (tmp_path / "t").mkdir()
    testing = _export(tmp_path / "t", one_target_set, "")
    study = json.loads((testing / "study.json").read_text())
    assert study["testing"] is True
    body = json.dumps({"type": "start", "export_id": study["export_id"], "subject": "01", "session": "1",
                       "speed": 1, "simulated": False})
    line = json.dumps({"body": body, "prev": "", "hash": hashlib.sha256(body.encode()).hexdigest()})
    forged = tmp_path / "forged.jsonl"
    forged.write_text(line + "\n")
    assert import_main([str(forged), "--export", str(testing), "--results", str(tmp_path / "results")]) != 0
    assert "from an export made for testing" in capsys.readouterr().err
    assert not (tmp_path / "results" / "sub-01").exists()


@pytest.mark.parametrize("online", [PROLIFIC, ""])
def test_the_try_it_link_binds_this_machine_and_carries_the_platforms_test_ids(tmp_path, one_target_set, online,
                                                                              capsys):
    """Issue 44: export_online's "try it" line serves on 127.0.0.1 only and opens a link the page takes:
    on a Prolific export, with test values of every ID the page asks the link for (its own pattern)."""
    import re
    from urllib.parse import parse_qs, urlparse

    from experiment.online.export import main as export_main
    from stimuli.protocol import PLATFORM_IDS
    proto = tmp_path / "recruit.toml"
    proto.write_text(one_target(60) + online)
    stim = one_target_set(60, tmp_path / "set")
    assert export_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--out", str(tmp_path / "e"),
                        "--subjects", "01"]) == 0
    line = next(t for t in capsys.readouterr().out.splitlines() if t.startswith("try it:"))
    assert "--bind 127.0.0.1" in line
    query = parse_qs(urlparse(line.split(" then open ")[1]).query)
    pattern = re.search(r"const PLATFORM_ID = /(.+)/;", (ROOT / "experiment/online/web/experiment.js").read_text())[1]
    wanted = PLATFORM_IDS.get(load_protocol(proto).online.platform, ())
    assert query["subject"] == ["01"] and set(query) == {"subject", *wanted}
    for name in wanted:
        assert re.fullmatch(pattern, query[name][0]), (name, query[name])
