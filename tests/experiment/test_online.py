"""The study online: export the demo set, run whole sessions in headless Chromium (Debian's, driven
by Playwright) with real mouse clicks at the figures, import the results, and check them against
run_session's own session for the same subject."""
import hashlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile

import pytest

from core.trial_schema import session_paths
from experiment.design import session_design
from experiment.online.browsers import find_chromium, find_firefox
from experiment.online.driver import PageRun, run_browser_session
from experiment.online.export import export, subject_labels
from experiment.online.ingest import main as import_main
from experiment.records import finished_trials
from observers import load_params
from stimuli import load_protocol

from ..conftest import FAST, FAST_PAGE, ROOT, one_target
from .test_bids import LAB_ONLY, validate

PLANNED = ("trial", "block", "practice", "target", "m", "distractors", "positions", "target_position")


def _jspsych():
    from experiment.online.export import JSPSYCH
    if not (JSPSYCH / "dist").is_dir():
        pytest.skip(f"jsPsych is not installed at {JSPSYCH} (npm ci --prefix experiment/online/web; the README's "
                    "test command and .ci/run do it)")


def _browser(kind: str = "chromium"):
    if kind == "firefox":
        if find_firefox() is None:
            pytest.skip("no Firefox (apt-get install firefox-esr; .ci/run installs it)")
        if importlib.util.find_spec("websockets") is None:
            pytest.skip("websockets is not installed (pip install -e '.[test]')")
        return
    if find_chromium() is None:
        pytest.skip("no Chromium (apt-get install chromium; .ci/run installs it)")
    if importlib.util.find_spec("playwright") is None:
        pytest.skip("playwright is not installed (pip install -e '.[test]')")


def _rows(tsv):
    lines = tsv.read_text().splitlines()
    header = lines[0].split("\t")
    return [dict(zip(header, line.split("\t"))) for line in lines[1:]]


@pytest.fixture(scope="module")
def exported(tmp_path_factory, demo_set, demo_protocol):
    _jspsych()
    out = tmp_path_factory.mktemp("online") / "export"
    export(demo_protocol, demo_set, out, ["07", "08", "09"], sessions=["1"], observer=load_params(None, "template"))
    return out


@pytest.fixture(scope="module")
def browser_run(exported, tmp_path_factory):
    _browser()
    run = run_browser_session(exported, "07", PageRun(speed=FAST_PAGE, timeout_s=300,
                              collect="performance.getEntriesByType('resource').map((e) => new URL(e.name).pathname)"))
    assert run.state == "finished", run.error
    path = tmp_path_factory.mktemp("download") / "gait-sub-07_ses-1.jsonl"
    path.write_text(run.records)
    return run, path


def test_a_whole_browser_session_is_run_sessions_session(exported, browser_run, demo_set, tmp_path):
    run, records = browser_run
    # run_session's own session for subject 07, answered by the same observer from the same seed, and
    # one of subject 08 for a folder of lab and online sessions: started now, checked below
    lab, mixed = tmp_path / "lab", tmp_path / "mixed"
    labs = {subject: subprocess.Popen([sys.executable, "-m", "experiment.run_session_cli", "--subject", subject,
                                       "--protocol",
                                       str(ROOT / "protocols" / "demo.toml"), "--stimuli", str(demo_set.path),
                                       "--results", str(folder), "--offscreen", "--autopilot", "--speed", str(FAST)],
                                      cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for subject, folder in (("07", lab), ("08", mixed))}
    online = tmp_path / "online"
    assert import_main([str(records), "--export", str(exported), "--results", str(online)]) == 0
    tsv, sidecar = session_paths(online, "07", "1")
    meta = json.loads(sidecar.read_text())
    _, planned = session_design(load_protocol(ROOT / "protocols" / "demo.toml"), demo_set, "07", "1")
    assert finished_trials(tsv) == [t.trial for t in planned] == list(range(1, 57))  # 2 practice + 54
    assert meta["Status"] == "completed" and meta["Simulated"] is True and meta["Online"]["ExportId"]
    _, issues = validate(online)  # the official BIDS validator: what run_session's folders get
    assert [i for i in issues if i[0] == "error" or (i[1], i[2]) not in LAB_ONLY] == []
    err = labs["07"].communicate(timeout=300)[1]
    assert labs["07"].returncode == 0, err
    lab_tsv, lab_sidecar = session_paths(lab, "07", "1")
    assert json.loads(lab_sidecar.read_text())["Design"] == meta["Design"]
    assert json.loads(lab_sidecar.read_text())["ProtocolSettingsSHA256"] == meta["ProtocolSettingsSHA256"]
    browser_rows, lab_rows = _rows(tsv), _rows(lab_tsv)
    plans = json.loads((exported / "autopilot.json").read_text())["sessions"]["07/1"]["trials"]
    clicks = iter(run.clicks)
    for b, r in zip(browser_rows, lab_rows):
        assert {k: b[k] for k in PLANNED} == {k: r[k] for k in PLANNED}
        # the figures clicked are the ones the observer chose, in its order: in the browser and in the lab
        chosen = plans[b["trial"]]["order"]
        assert [p for _, p in json.loads(b["clicks"])] == chosen == [p for _, p in json.loads(r["clicks"])]
        assert b["click_clock"] == "browser-event" and b["frame_timing"] == "raf" and b["simulated"] == "1"
        # stored in the protocol's time (measured x FAST_PAGE): the RT is the answering click's time, and
        # the driver sent each click when the page's clock said it was due, the planned time after
        # the recorded onset (a busy page makes a click late, CI saw 129 ms: the error below is the page's own)
        sent = [next(clicks) for _ in chosen]
        assert float(b["rt"]) == pytest.approx(json.loads(b["clicks"])[-1][0], abs=1e-5)
        for c, t in zip(sent, plans[b["trial"]]["times"]):
            assert c["due"] == pytest.approx(1000 * float(b["onset_time"]) + 1000 / FAST_PAGE * t, abs=0.01)
    assert [c["pos"] for c in run.clicks] == [p for b in browser_rows for p in plans[b["trial"]]["order"]]
    # each recorded click time (the event's timestamp) against when the driver sent it: the page's own
    # error. How small it is, is the timing benchmark's to measure on a quiet machine (BENCHMARKS.md: a few
    # ms, tails to ~45 ms; this test beside other browsers once saw 117 ms). Here no time precedes its click
    # (a due time or a frame's would), and none lies a second after it (another clock, or another click's)
    events = [1000 * float(b["onset_time"]) + 1000 / FAST_PAGE * t
              for b in browser_rows for t, _ in json.loads(b["clicks"])]
    errors = [e - c["sent"] for e, c in zip(events, run.clicks)]
    assert len(errors) == len(run.clicks) and -1 <= min(errors) and max(errors) < 1000, errors
    # analyze: the online folder, then lab and online together, each said to be what it is
    for folder in (online,):
        done = subprocess.run([sys.executable, "-m", "analysis.analyze_cli", str(folder), "--bootstrap", "100"],
                              cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert "1 online (import_online)" in done.stdout
    err = labs["08"].communicate(timeout=300)[1]
    assert labs["08"].returncode == 0, err
    assert import_main([str(records), "--export", str(exported), "--results", str(mixed)]) == 0
    done = subprocess.run([sys.executable, "-m", "analysis.analyze_cli", str(mixed), "--bootstrap", "100"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads((mixed / "derivatives" / "analysis" / "report.json").read_text())
    assert report["sessions"] == 2 and report["input"]["origins"] == {"lab": 1, "online": 1}


def test_tampered_cut_and_repeated_results(exported, browser_run, tmp_path, capsys):
    _, records = browser_run
    lines = records.read_text().splitlines()
    results = tmp_path / "results"

    def attempt(name, text):
        f = tmp_path / name
        f.write_text(text)
        code = import_main([str(f), "--export", str(exported), "--results", str(results)])
        return code, capsys.readouterr()

    body = json.loads(lines[3])
    edited = dict(body, body=re.sub(r'"rt":[0-9.]+', '"rt":0.5', body["body"]))  # a faster RT, typed in
    assert edited["body"] != body["body"]
    code, out = attempt("edited.jsonl", "\n".join(lines[:3] + [json.dumps(edited)] + lines[4:]) + "\n")
    assert code == 2 and "edited.jsonl:4: the line was changed after the page wrote it" in out.err
    code, out = attempt("gap.jsonl", "\n".join(lines[:3] + lines[4:]) + "\n")
    assert code == 2 and "gap.jsonl:4" in out.err and "chain is broken" in out.err
    code, out = attempt("garbage.jsonl", "hello\n")
    assert code == 2 and "garbage.jsonl:1: not a result line" in out.err
    code, out = attempt("deep.jsonl", "[" * 3000 + "]" * 3000 + "\n")  # once a RecursionError traceback
    assert code == 2 and "deep.jsonl:1: not a result line" in out.err and "Traceback" not in out.err
    # a raw U+2028 inside a string is no line end (str.splitlines once cut the line there)
    first = json.loads(lines[0])
    payload = dict(json.loads(first["body"]), note="a\u2028b")
    text = json.dumps(payload, ensure_ascii=False)
    first = dict(first, body=text, hash=hashlib.sha256((first["prev"] + text).encode()).hexdigest())
    code, out = attempt("separator.jsonl", json.dumps(first, ensure_ascii=False) + "\n" + "\n".join(lines[1:]) + "\n")
    assert code == 2 and "separator.jsonl:2:" in out.err and "chain is broken" in out.err, out.err
    assert not results.exists()  # nothing written for a refused file
    # a participant who closed the tab after 10 trials: kept, and marked
    code, out = attempt("cut.jsonl", "\n".join(lines[:11]) + "\n")
    assert code == 0 and "imported (incomplete)" in out.out
    tsv, sidecar = session_paths(results, "07", "1")
    # issue 44: whose session, how many trials, its status and where it went
    assert "-> sub-07 ses-1, 10 of " in out.out and f"incomplete, in {tsv}" in out.out, out.out
    meta = json.loads(sidecar.read_text())
    assert meta["Status"] == "incomplete" and meta["TrialsFinished"] == 10 == len(finished_trials(tsv))
    before = tsv.read_bytes()
    code, out = attempt("again.jsonl", "\n".join(lines[:11]) + "\n")
    assert code == 0 and "unchanged" in out.out
    # the whole session later (issue 30: refused): it completes the import, the trials already there kept
    code, out = attempt("whole.jsonl", records.read_text())
    assert code == 0 and "imported" in out.out, out.err
    after = tsv.read_bytes()
    assert after.startswith(before) and len(after) > len(before)
    meta = json.loads(sidecar.read_text())
    assert meta["TrialsFinished"] == len(finished_trials(tsv)) > 10 and "whole.jsonl" in meta["Online"]["ResultFile"]
    # and is never replaced by a part of itself
    code, out = attempt("part.jsonl", "\n".join(lines[:11]) + "\n")
    assert code == 2 and "never overwritten" in out.err and tsv.read_bytes() == after
    # another export's results
    other = tmp_path / "other"
    shutil.copytree(exported, other)
    study = json.loads((other / "study.json").read_text())
    study["export_id"] = "0" * 64
    (other / "study.json").write_text(json.dumps(study))
    code = import_main([str(records), "--export", str(other), "--results", str(tmp_path / "r2")])
    assert code == 2 and "recorded with another export" in capsys.readouterr().err


def test_a_file_cut_mid_line_keeps_its_whole_lines_and_a_session_twice_imports_once(exported, browser_run, tmp_path,
                                                                                    capsys):
    _, records = browser_run
    text = records.read_text()
    lines = text.splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"
    cut.write_text("".join(lines[:16]) + lines[16][:40])  # a download stopped inside line 17
    results = tmp_path / "results"
    assert import_main([str(cut), "--export", str(exported), "--results", str(results)]) == 0
    out = capsys.readouterr().out
    assert "imported (incomplete; the file was cut off in" in out and "cut.jsonl:17" in out
    tsv, sidecar = session_paths(results, "07", "1")
    meta = json.loads(sidecar.read_text())
    assert finished_trials(tsv) == list(range(1, 16)) and meta["Status"] == "incomplete"
    assert meta["Online"]["CutOffAt"].endswith("cut.jsonl:17")
    # a line cut inside the file, not at its end, is still refused
    inner = tmp_path / "inner.jsonl"
    inner.write_text("".join(lines[:5]) + lines[5][:40] + "\n" + "".join(lines[6:]))
    assert import_main([str(inner), "--export", str(exported), "--results", str(tmp_path / "r2")]) == 2
    assert "inner.jsonl:6: not a result line" in capsys.readouterr().err
    # an archive holding the same session twice (the same text in two members) imports it once
    archive = tmp_path / "twice.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("copy/data.txt", text)
        z.writestr("copy again/data.txt", text)
    assert import_main([str(archive), "--export", str(exported), "--results", str(tmp_path / "r3")]) == 0
    assert capsys.readouterr().out.count("imported:") == 1
    assert finished_trials(session_paths(tmp_path / "r3", "07", "1")[0]) == list(range(1, 57))
    # two different sessions of one subject: that subject is refused, the archive's others imported
    # (issue 30: every subject in it was refused)
    eight = _as_subject(lines, exported, "08")
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("a/data.txt", text)
        z.writestr("b/data.txt", "".join(lines[:11]))
        z.writestr("c/data.txt", eight)
    assert import_main([str(other), "--export", str(exported), "--results", str(tmp_path / "r4")]) == 2
    out, err = capsys.readouterr()
    assert err.count("another session of 07/1 is in this import") == 2 and "2 refused" in err, err
    assert out.count("imported:") == 1 and "c/data.txt" in out
    assert not session_paths(tmp_path / "r4", "07", "1")[0].exists()
    assert finished_trials(session_paths(tmp_path / "r4", "08", "1")[0]) == list(range(1, 57))
    # a study result with an empty data.txt (a participant who opened the link and left) beside a
    # session: the session is imported, the empty file named (issue 30: every subject refused)
    empty = tmp_path / "empty.zip"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("one/data.txt", text)
        z.writestr("study_result_2/comp-result_1/data.txt", "")
    code = import_main([str(empty), "--export", str(exported), "--results", str(tmp_path / "r5")])
    said, err = capsys.readouterr()
    assert code == 0, err
    assert said.count("imported:") == 1, said
    assert f"empty (no records): {empty}:study_result_2/comp-result_1/data.txt\n" in said, said
    assert finished_trials(session_paths(tmp_path / "r5", "07", "1")[0]) == list(range(1, 57))


def test_the_export_plans_run_sessions_trial_lists(exported, demo_set, demo_protocol):
    designs = json.loads((exported / "designs.json").read_text())
    for subject in ("07", "08", "09"):
        seed, trials = session_design(demo_protocol, demo_set, subject, "1")
        assert designs["sessions"][f"{subject}/1"] == [t.as_dict()
                                                       for t in trials] and designs["seeds"][f"{subject}/1"] == seed
    study = json.loads((exported / "study.json").read_text())
    for name in ("designs", "clips", "autopilot"):
        entry = study["files"][name]
        assert hashlib.sha256((exported / entry["name"]).read_bytes()).hexdigest() == entry["sha256"]
    # each participant's own trial list, sealed: the same list
    own = study["files"]["sessions"]
    assert sorted(own) == ["07/1", "08/1", "09/1"]
    for key, f in own.items():
        data = (exported / f["name"]).read_bytes()
        listed = json.loads(data)
        assert hashlib.sha256(data).hexdigest() == f["sha256"]
        assert [{k: v for k, v in t.items() if k != "clips"} for t in listed] == designs["sessions"][key]
        # and each trial names clips of the index: the target alone, and at each position who is shown
        for t in listed:
            assert t["clips"]["alone"] in study["clips"] and all(c in study["clips"] for c in t["clips"]["search"])
            assert [c.split("|")[0] for c in t["clips"]["search"]] == t["positions"]
    assert subject_labels("01-03,7") == ["01", "02", "03", "7"]


def test_the_first_screen_gives_the_studys_length(exported, demo_set, demo_protocol):
    import re
    study = json.loads((exported / "study.json").read_text())
    n = len(session_design(demo_protocol, demo_set, "07", "1")[1])
    t = demo_protocol.trial
    # at least the holds of every trial, read from the protocol here, not from the export's rule
    least = n * (t.fixation_s + t.target_s + t.blank_s + t.iti_s) / 60
    first = re.search(r'<p id="gait-loading"[^>]*>([^<]*)</p>', (exported / "index.html").read_text()).group(1)
    said = re.fullmatch(r"This study takes about (\d+) minutes: (\d+) short trials of finding a walker\.\n\n"
                        r"Loading the experiment: 0 %", first)
    assert said, first
    assert int(said.group(2)) == n and least <= int(said.group(1)) <= 2 * least + 1
    assert "{percent}" in study["task"]["strings"]["loading"]  # the page goes on counting the download


def test_a_participant_downloads_only_their_own_trial_list(exported, browser_run):
    run, _ = browser_run
    study = json.loads((exported / "study.json").read_text())
    fetched = {p.lstrip("/") for p in run.collected}
    assert study["files"]["sessions"]["07/1"]["name"] in fetched
    assert not fetched & {"designs.json", study["files"]["sessions"]["08/1"]["name"],
                          study["files"]["sessions"]["09/1"]["name"]}


JATOS_STUB = """// what the page uses of jatos.js, recording each call (JATOS itself serves the real one)
window.jatos = {urlQueryParameters: {}, calls: [], ended: null, workerId: 7, studyResultId: 31,
  onLoad(f) { window.addEventListener("load", f); },
  appendResultData(text) { this.calls.push(text); return Promise.resolve(); },
  endStudy(ok, message) { this.ended = message; },
  batchSession: {data: {}, get(name) { return this.data[name]; },
    add(path, value) { const parts = path.split("/").slice(1); let at = this.data;
      for (const p of parts.slice(0, -1)) at = at[p];
      at[parts[parts.length - 1]] = JSON.parse(JSON.stringify(value)); return Promise.resolve(); }}};
"""


def _small(tmp_path, one_target_set, rate=60, jatos=False):
    proto = tmp_path / "small.toml"
    proto.write_text(one_target(rate))
    stim = one_target_set(rate, tmp_path / "set")
    return export(load_protocol(proto), stim, tmp_path / "export", ["01"], sessions=["1"], observer=load_params(None,
        "template"),
                  jatos=jatos)


@pytest.mark.parametrize("name", ["my study", "public"])
def test_a_jatos_export_named_as_jatos_would_refuse_is_refused(tmp_path, small, capsys, name):
    """the faults row (docs/faults.md): `export_online --jatos --out "my study"` or `--out .../public`: refused with
    the rule the name breaks, before anything is written."""
    from experiment.online.export import main as export_main
    proto, stim = small
    out = tmp_path / name
    assert export_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--out", str(out), "--subjects", "01",
                        "--jatos"]) == 2
    err = capsys.readouterr().err
    assert f"--out '{name}': with --jatos the folder's name becomes the JATOS study folder" in err
    assert "Traceback" not in err
    assert not out.exists() and not out.with_name(name + ".jzip").exists()


def test_under_jatos_each_record_is_submitted_as_it_is_made(tmp_path, one_target_set, capsys):
    _jspsych()
    _browser()
    out = _small(tmp_path, one_target_set, jatos=True)
    archive = out.with_name("export.jzip")
    with zipfile.ZipFile(archive) as z:
        names = z.namelist()
        study = json.loads(z.read("export.jas"))["data"]
    assert "export/index.html" in names and "export/clips.bin" in names
    assert study["dirName"] == "export" and study["componentList"][0]["htmlFilePath"] == "index.html"
    (out / "jatos.js").write_text(JATOS_STUB)
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=120,
                              collect="{calls: jatos.calls, ended: jatos.ended}"))
    assert run.state == "finished", run.error
    lines = run.records.splitlines()
    assert len(lines) == 1 + 4 + 1  # start, 2 practice and 2 main trials, end
    # one appendResultData per record, each its line, in the order the page wrote them
    assert run.collected["calls"] == [line + "\n" for line in lines] and run.collected["ended"] == "completed"
    # a JATOS results archive of that study run imports like the page's own file, checked against the
    # study result JATOS filed it under and the worker its metadata.json names
    jrzip = tmp_path / "results.jrzip"
    meta = {"apiVersion": "1.0.0", "data": [{"id": 3, "studyResults": [{"id": 31, "workerId": 7}, {"id": 32,
                                                                                                   "workerId": 8}]}]}
    with zipfile.ZipFile(jrzip, "w") as z:
        z.writestr("metadata.json", json.dumps(meta))
        z.writestr("study_result_31/comp-result_40/data.txt", run.records)
    assert import_main([str(jrzip), "--export", str(out), "--results", str(tmp_path / "results")]) == 0
    assert finished_trials(session_paths(tmp_path / "results", "01", "1")[0]) == [1, 2, 3, 4]
    received = json.loads(session_paths(tmp_path / "results", "01", "1")[1].read_text())["Online"]["Received"]
    assert received == {"From": "JATOS", "StudyResultId": 31, "WorkerId": 7,
                        "Checked": "the study result's folder and metadata.json's worker"}
    # the same records filed under another study result, or under a result of another worker, are not
    # what JATOS received for it: refused, nothing written
    for folder, said, worker in (("study_result_32", "recorded for study result 31", 8), ("study_result_31",
                                                                                          "worker 9", 9)):
        moved = tmp_path / f"{folder}-{worker}.jrzip"
        meta["data"][0]["studyResults"] = [{"id": int(folder.rsplit("_", 1)[1]), "workerId": worker}]
        with zipfile.ZipFile(moved, "w") as z:
            z.writestr("metadata.json", json.dumps(meta))
            z.writestr(f"{folder}/comp-result_40/data.txt", run.records)
        assert import_main([str(moved), "--export", str(out), "--results", str(tmp_path / "moved")]) == 2
        assert said in capsys.readouterr().err
        assert not (tmp_path / "moved" / "sub-01").exists()
    # the page's own file (downloaded by the participant) is checked by its chain and export only, and says so
    loose = _write(tmp_path / "loose.jsonl", run.records)
    assert import_main([str(loose), "--export", str(out), "--results", str(tmp_path / "loose")]) == 0
    assert json.loads(session_paths(tmp_path / "loose", "01",
                                    "1")[1].read_text())["Online"]["Received"]["From"] == "file"


def test_when_jatos_does_not_take_a_record_the_page_offers_the_whole_file(tmp_path, one_target_set):
    _jspsych()
    _browser()
    out = _small(tmp_path, one_target_set)
    (out / "jatos.js").write_text(JATOS_STUB.replace(
        "appendResultData(text) { this.calls.push(text); return Promise.resolve(); }",
        "appendResultData(text) { this.calls.push(text); return this.calls.length === 3 ? "
        "Promise.reject(new Error('offline')) : Promise.resolve(); }"))
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=120,
                              collect="{ended: jatos.ended, link: !!document.getElementById('gait-download')}"))
    assert run.state == "finished" and run.collected == {"ended": None, "link": True}
    assert len(run.records.splitlines()) == 6  # every record is still in the file offered


def test_a_display_slower_than_the_stimuli_is_refused(tmp_path, one_target_set):
    _jspsych()
    _browser()
    out = _small(tmp_path, one_target_set, rate=200)
    run = run_browser_session(out, "01", PageRun(timeout_s=60))
    assert run.state == "refused" and "refreshes too slowly" in run.error and "200 Hz needed" in run.error
    # and a tampered export is refused before anything is shown
    clips = (out / "clips.bin").read_bytes()
    (out / "clips.bin").write_bytes(bytes([clips[0] ^ 1]) + clips[1:])
    run = run_browser_session(out, "01", PageRun(timeout_s=60))
    assert run.state == "refused" and "clips.bin does not match its SHA-256" in run.error
    # and so is a changed page script (Subresource Integrity): nothing of it runs
    (out / "clips.bin").write_bytes(clips)
    (out / "gait-search.js").write_text((out / "gait-search.js").read_text().replace("GoOn", "G0On"))
    run = run_browser_session(out, "01", PageRun(timeout_s=60))
    assert run.state == "refused" and "gait-search.js" in run.error and "does not match its seal" in run.error


def test_a_reload_on_a_static_host_goes_on_after_the_last_finished_trial(tmp_path, one_target_set):
    _jspsych()
    _browser()
    out = _small(tmp_path, one_target_set)
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=120, reload_after_clicks=2))
    assert run.state == "finished", run.error
    kinds = [json.loads(json.loads(line)["body"])["type"] for line in run.records.splitlines()]
    assert kinds[0] == "start" and kinds.count("resume") == 1 and kinds[-1] == "end" and kinds.count("trial") == 4
    assert import_main([str(_write(tmp_path / "r.jsonl", run.records)), "--export", str(out),
                        "--results", str(tmp_path / "results")]) == 0
    tsv, sidecar = session_paths(tmp_path / "results", "01", "1")
    meta = json.loads(sidecar.read_text())
    assert finished_trials(tsv) == [1, 2, 3, 4] and meta["Status"] == "completed"
    assert [r["Status"] for r in meta["Runs"]] == ["resumed", "completed"]
    # every run says where it began and ended (issue 29: the page's runs had neither): the second run
    # began after the trials finished before the reload (two clicks: none, one or two of them), and
    # each run's onset times are its own page load's clock
    records = [json.loads(json.loads(line)["body"]) for line in run.records.splitlines()]
    resume = next(r for r in records if r["type"] == "resume")
    before = [r["row"]["trial"] for r in records[:records.index(resume)] if r["type"] == "trial"]
    assert [r["FirstTrial"] for r in meta["Runs"]] == [1, max(before, default=0) + 1]
    assert meta["Runs"][0]["End"] == resume["started"] and meta["Runs"][1]["End"] == records[-1]["ended"]


def test_a_trial_a_reload_ended_inside_is_shown_again_and_its_row_says_so(tmp_path, one_target_set):
    """A reload while trial 3's search waits for its click: after it the trial is shown again from
    its start, and its row counts the showing the reload ended (issue 29: interruptions 0)."""
    _jspsych()
    _browser()
    out = _small(tmp_path, one_target_set)
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=120, reload_in_search=3))
    assert run.state == "finished", run.error
    rows = {r["row"]["trial"]: r["row"] for r in (json.loads(json.loads(line)["body"]) for line in
                                                  run.records.splitlines()) if r["type"] == "trial"}
    assert sorted(rows) == [1, 2, 3, 4]
    assert [rows[k]["interruptions"] for k in (1, 2, 3, 4)] == [0, 0, 1, 0]


@pytest.mark.parametrize("browser, how", [("chromium", "resize"), ("chromium", "hidden"), ("firefox", "zoom"),
                                          ("chromium", "fullscreen")])
def test_a_display_changed_in_a_trial_pauses_it_and_shows_it_again(tmp_path, one_target_set, browser, how):
    """Issue 29 (3): the window made smaller, zoomed or hidden while trial 2's search waits: the page
    pauses until the display is as calibrated again, shows the trial again from its start, and its
    row says what disturbed it; the change is recorded and reaches the sidecar's Runs."""
    _jspsych()
    _browser(browser)
    out = _small(tmp_path, one_target_set)
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=120, browser=browser,
                              disturb_in_search=(2, how)))
    assert run.state == "finished", run.error
    records = [json.loads(json.loads(line)["body"]) for line in run.records.splitlines()]
    rows = {r["row"]["trial"]: r["row"] for r in records if r["type"] == "trial"}
    assert sorted(rows) == [1, 2, 3, 4]
    assert rows[2]["disturbances"] == [how] and rows[2]["interruptions"] == 1
    assert all(rows[k]["disturbances"] == [] and rows[k]["interruptions"] == 0 for k in (1, 3, 4))
    assert [(r["trial"], r["kinds"]) for r in records if r["type"] == "display"] == [(2, [how])]
    assert import_main([str(_write(tmp_path / "r.jsonl", run.records)), "--export", str(out),
                        "--results", str(tmp_path / "results")]) == 0
    tsv, sidecar = session_paths(tmp_path / "results", "01", "1")
    changes = json.loads(sidecar.read_text())["Runs"][0]["DisplayChanges"]
    assert [(c["Trial"], c["Kinds"]) for c in changes] == [(2, [how])]
    assert _rows(tsv)[1]["disturbances"] == json.dumps([how], separators=(",", ":"))
    full = json.loads(sidecar.read_text())["Runs"][0]["Display"]["FullScreen"]
    if how == "fullscreen":  # begun in it, left, asked for again by the participant's SPACE
        assert (full["AtStart"], full["Refused"], [c["On"] for c in full["Changes"]]) == (True, False, [False, True])
    else:
        assert (full["AtStart"], full["Changes"]) == (False, [])


def _write(path, text):
    path.write_text(text)
    return path


def _rechained(lines: list[str], edit) -> str:
    """The result lines with edit(k, payload) applied to each payload (it returns the new payload or
    None to keep it), the hash chain rebuilt: what a participant editing a file with care would make."""
    out, prev = [], ""
    for k, line in enumerate(lines):
        payload = json.loads(json.loads(line)["body"])
        payload = edit(k, payload) or payload
        body = json.dumps(payload)
        digest = hashlib.sha256((prev + body).encode()).hexdigest()
        out.append(json.dumps({"body": body, "prev": prev, "hash": digest}))
        prev = digest
    return "\n".join(out) + "\n"


def _as_subject(lines: list[str], exported, subject: str) -> str:
    """The result lines made into another planned subject's session: each row that subject's planned
    trial, answered with one click on its target at the recorded RT (none where it timed out)."""
    plan = {t["trial"]: t for t in json.loads((exported / "designs.json").read_text())["sessions"][f"{subject}/1"]}

    def edit(k, payload):
        if payload["type"] != "trial":
            return {**payload, "subject": subject} if "subject" in payload else None
        row, want = dict(payload["row"]), plan[payload["row"]["trial"]]
        row.update({f: want[f] for f in PLANNED})
        answered = row["rt"] is not None
        row.update(clicks=[[row["rt"], want["target_position"]]] if answered else [], n_clicks=int(answered),
                   correct=answered)
        return {**payload, "row": row}
    return _rechained(lines, edit)


def test_import_checks_every_value_as_analyze_reads_it_and_each_row_against_itself(exported, browser_run, tmp_path,
                                                                                    capsys):
    _, records = browser_run
    lines = records.read_text().splitlines()
    trial_at = next(k for k, line in enumerate(lines) if json.loads(json.loads(line)["body"]).get("type") == "trial")

    def row_edit(**changes):
        def edit(k, p):
            if k == trial_at:
                p["row"].update(changes)
                return p
        return edit

    wrong_first = dict(json.loads(json.loads(lines[trial_at])["body"])["row"])
    other = (wrong_first["target_position"] + 1) % 6
    cases = {
        "bogus-clock": (row_edit(click_clock="bogus"), "column click_clock must be one of"),
        "nan-interval": (row_edit(max_frame_interval_ms=float("nan")),
                         "column max_frame_interval_ms must be a finite number"),
        "text-bool": (row_edit(correct="false"), "column correct must be true or false"),
        "list-trial": (row_edit(trial=[1]), "column trial must be a whole number"),
        "huge": (row_edit(dropped_frames=10 ** 30), "column dropped_frames must be a whole number"),
        "rt-off": (row_edit(rt=wrong_first["rt"] + 5.0), "is not the time of the last click"),
        "correct-after-wrong": (row_edit(clicks=[[0.2, other]] + wrong_first["clicks"],
                                         n_clicks=len(wrong_first["clicks"]) + 1,
                                         correct=True), "the first click on a figure was not on the target"),
        "simulated-no": (lambda k, p: dict(p, simulated="no") if p.get("type") == "start" else None,
                         "simulated must be true or false"),
        # issue 30: a start and rows that disagree on who answered, a person at speed FAST_PAGE, a click before
        # the onset, rows out of order, a record after the end
        "person-at-speed": (lambda k, p: dict(p, simulated=False) if p.get("type") == "start" else None,
                            f"a person's session recorded at speed {FAST_PAGE}"),
        "start-says-person": (lambda k, p: dict(p, simulated=False, speed=1) if p.get("type") == "start" else None,
                              "says simulated = True but the session's start says a person"),
        "early-click": (row_edit(clicks=[[-7.0, other]] + wrong_first["clicks"],
                                 n_clicks=len(wrong_first["clicks"]) + 1,
                                 correct=False), "a click at -7.0 s, before the search display's onset"),
        "out-of-order": (lambda k, p: json.loads(json.loads(lines[trial_at + 1 - (k - trial_at)])["body"])
                         if k in (trial_at, trial_at + 1) else None, "comes after trial"),
        "end-in-middle": (lambda k, p: {"type": "end", "status": "completed", "trials_finished": 1}
                          if k == trial_at + 1 else None, "record after the session's end record"),
    }
    results = tmp_path / "results"
    for name, (edit, message) in cases.items():
        f = tmp_path / f"{name}.jsonl"
        f.write_text(_rechained(lines, edit))
        code = import_main([str(f), "--export", str(exported), "--results", str(results)])
        err = capsys.readouterr().err
        assert code == 2 and message in err and f"{name}.jsonl" in err and "Traceback" not in err, (name, err)
        if name.startswith(("rt-off", "correct-after", "early-click", "text-bool")):  # a row's fault: that row's line
            assert f"{name}.jsonl:{trial_at + 1}:" in err, (name, err)
    f = tmp_path / "prev.jsonl"
    outer = json.loads(lines[1])
    f.write_text("\n".join(lines[:1] + [json.dumps(dict(outer, prev=5))] + lines[2:]) + "\n")
    assert import_main([str(f), "--export", str(exported), "--results", str(results)]) == 2
    assert "prev.jsonl:2: not a result line" in capsys.readouterr().err
    assert not results.exists()


def test_an_interrupted_import_completes_when_run_again(exported, browser_run, tmp_path, capsys):
    """An import of an earlier version killed between the table and the sidecar: the rerun finishes it."""
    _, records = browser_run
    results = tmp_path / "results"
    assert import_main([str(records), "--export", str(exported), "--results", str(results)]) == 0
    tsv, sidecar = session_paths(results, "07", "1")
    whole = tsv.read_text()
    for table in (whole, "".join(whole.splitlines(keepends=True)[:10])):  # the table whole, or cut after 9 trials
        sidecar.unlink()
        tsv.write_text(table)
        capsys.readouterr()
        assert import_main([str(records), "--export", str(exported), "--results", str(results)]) == 0
        assert "imported" in capsys.readouterr().out
        assert tsv.read_text() == whole and json.loads(sidecar.read_text())["Status"] == "completed"
    assert import_main([str(records), "--export", str(exported), "--results", str(results)]) == 0
    assert "unchanged" in capsys.readouterr().out


def test_an_import_into_another_studys_results_folder_is_refused(exported, browser_run, tmp_path, capsys):
    """the faults row (docs/faults.md) "a results folder of another study", for import_online."""
    _, records = browser_run
    results = tmp_path / "results"
    results.mkdir()
    description = json.dumps({"Name": "another-study", "BIDSVersion": "1.10.0"})
    (results / "dataset_description.json").write_text(description)
    assert import_main([str(records), "--export", str(exported), "--results", str(results)]) == 2
    err = capsys.readouterr().err
    assert "is the dataset of the study 'another-study'" in err and "Traceback" not in err
    assert [p.name for p in results.iterdir()] == ["dataset_description.json"]
    assert (results / "dataset_description.json").read_text() == description


def test_an_archive_larger_than_a_session_is_refused_without_inflating_it(exported, tmp_path, capsys):
    import resource
    bomb = tmp_path / "results.jrzip"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("study_result_1/comp-result_1/data.txt", b"0" * (80 * 2 ** 20))
    assert bomb.stat().st_size < 2 ** 20
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    assert import_main([str(bomb), "--export", str(exported), "--results", str(tmp_path / "r")]) == 2
    assert "larger than 64 MB uncompressed" in capsys.readouterr().err
    assert time.perf_counter() - start < 10
    # kB: not the 80 MB text and its copies
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024


def test_an_export_and_its_archive_change_together_or_not_at_all(tmp_path, one_target_set, monkeypatch, capsys):
    import errno

    import experiment.online.export as ex
    _jspsych()
    out = _small(tmp_path, one_target_set, jatos=True)
    archive = out.with_name("export.jzip")
    study_id = json.loads((out / "study.json").read_text())["export_id"]

    def in_archive():
        with zipfile.ZipFile(archive) as z:
            return json.loads(z.read("export/study.json"))["export_id"]
    assert in_archive() == study_id
    protocol = load_protocol(tmp_path / "small.toml")
    from stimuli import load
    stim = load(tmp_path / "set")

    def broken(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(out))
    monkeypatch.setattr(ex, "jatos_archive", broken)
    with pytest.raises(OSError):
        export(protocol, stim, out, ["01", "02"], sessions=["1"], force=True, jatos=True)
    assert json.loads((out / "study.json").read_text())["export_id"] == study_id == in_archive()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".export")]
    monkeypatch.undo()

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "sendfile", full)
    monkeypatch.setattr(shutil, "_USE_CP_SENDFILE", True, raising=False)
    code = ex.main(["--protocol", str(tmp_path / "small.toml"), "--stimuli", str(tmp_path / "set"), "--out", str(out),
                    "--force"])
    err = capsys.readouterr().err
    assert code == 2 and "No space left on device" in err and "node_modules" not in err and ".export.partial-" in err
