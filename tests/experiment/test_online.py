"""The study online: export the demo set, run whole sessions in headless Chromium (Debian's, driven
by Playwright) with real mouse clicks at the figures, import the results, and check them against
run_session's own session for the same subject."""
import hashlib
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

from experiment.design import session_design
from experiment.online.driver import find_chromium, run_browser_session
from experiment.online.export import export, jatos_archive, subject_labels
from experiment.online.ingest import main as import_main
from experiment.records import finished_trials, session_paths
from observers import load_params
from stimuli import build_set, load_protocol

from ..conftest import ROOT
from .test_bids import LAB_ONLY, validate

PLANNED = ("trial", "block", "practice", "target", "m", "distractors", "positions", "target_position")


def _jspsych():
    from experiment.online.export import JSPSYCH
    if not (JSPSYCH / "dist").is_dir():
        pytest.skip(f"jsPsych is not installed at {JSPSYCH} (npm ci --prefix experiment/online/web; the README's "
                    "test command and .ci/run do it)")


def _browser():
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
    export(demo_protocol, demo_set, out, ["07", "08", "09"], ["1"], load_params(None, "template"))
    return out


@pytest.fixture(scope="module")
def browser_run(exported, tmp_path_factory):
    _browser()
    run = run_browser_session(exported, "07", speed=10, timeout_s=300)
    assert run.state == "finished", run.error
    path = tmp_path_factory.mktemp("download") / "gait-sub-07_ses-1.jsonl"
    path.write_text(run.records)
    return run, path


def test_a_whole_browser_session_is_run_sessions_session(exported, browser_run, demo_set, tmp_path):
    run, records = browser_run
    online = tmp_path / "online"
    assert import_main([str(records), "--export", str(exported), "--results", str(online)]) == 0
    tsv, sidecar = session_paths(online, "07", "1")
    meta = json.loads(sidecar.read_text())
    _, planned = session_design(load_protocol(ROOT / "protocols" / "demo.toml"), demo_set, "07", "1")
    assert finished_trials(tsv) == [t.trial for t in planned] == list(range(1, 30))
    assert meta["Status"] == "completed" and meta["Simulated"] is True and meta["Online"]["ExportId"]
    _, issues = validate(online)  # the official BIDS validator: what run_session's folders get
    assert [i for i in issues if i[0] == "error" or (i[1], i[2]) not in LAB_ONLY] == []
    # run_session's own session for subject 07, answered by the same observer from the same seed
    lab = tmp_path / "lab"
    res = subprocess.run([sys.executable, "-m", "experiment.cli", "--subject", "07", "--protocol",
                          str(ROOT / "protocols" / "demo.toml"), "--stimuli", str(demo_set.path), "--results", str(lab),
                          "--offscreen", "--autopilot", "--speed", "20"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    lab_tsv, lab_sidecar = session_paths(lab, "07", "1")
    assert json.loads(lab_sidecar.read_text())["Design"] == meta["Design"]
    assert json.loads(lab_sidecar.read_text())["ProtocolSettingsSHA256"] == meta["ProtocolSettingsSHA256"]
    browser_rows, lab_rows = _rows(tsv), _rows(lab_tsv)
    plans = json.loads((exported / "autopilot.json").read_text())["sessions"]["07/1"]["trials"]
    for b, r in zip(browser_rows, lab_rows):
        assert {k: b[k] for k in PLANNED} == {k: r[k] for k in PLANNED}
        # the figures clicked are the ones the observer chose, in its order: in the browser and in the lab
        chosen = plans[b["trial"]]["order"]
        assert [p for _, p in json.loads(b["clicks"])] == chosen == [p for _, p in json.loads(r["clicks"])]
        assert b["click_clock"] == "browser-event" and b["frame_timing"] == "raf" and b["simulated"] == "1"
        # stored in the protocol's time (measured x 10): within 25 ms of the planned moment, measured
        assert float(b["rt"]) == pytest.approx(plans[b["trial"]]["times"][-1], abs=10 * 0.025)
    assert [c["pos"] for c in run.clicks] == [p for b in browser_rows for p in plans[b["trial"]]["order"]]
    # analyze: the online folder, then lab and online together, each said to be what it is
    for folder in (online,):
        done = subprocess.run([sys.executable, "-m", "analysis.cli", str(folder), "--bootstrap", "100"], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert "1 online (import_online)" in done.stdout
    shutil.rmtree(lab / "sub-07")  # the same subject cannot be in one dataset twice
    res = subprocess.run([sys.executable, "-m", "experiment.cli", "--subject", "08", "--protocol",
                          str(ROOT / "protocols" / "demo.toml"), "--stimuli", str(demo_set.path), "--results", str(lab),
                          "--offscreen", "--autopilot", "--speed", "20"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert import_main([str(records), "--export", str(exported), "--results", str(lab)]) == 0
    done = subprocess.run([sys.executable, "-m", "analysis.cli", str(lab), "--bootstrap", "100"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads((lab / "derivatives" / "analysis" / "report.json").read_text())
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
    assert not results.exists()  # nothing written for a refused file
    # a participant who closed the tab after 10 trials: kept, and marked
    code, out = attempt("cut.jsonl", "\n".join(lines[:11]) + "\n")
    assert code == 0 and "imported (incomplete)" in out.out
    tsv, sidecar = session_paths(results, "07", "1")
    meta = json.loads(sidecar.read_text())
    assert meta["Status"] == "incomplete" and meta["TrialsFinished"] == 10 == len(finished_trials(tsv))
    before = tsv.read_bytes()
    # the whole session later: refused, the import already made is not changed
    code, out = attempt("whole.jsonl", records.read_text())
    assert code == 2 and "never overwritten" in out.err and tsv.read_bytes() == before
    code, out = attempt("again.jsonl", "\n".join(lines[:11]) + "\n")
    assert code == 0 and "unchanged" in out.out
    # another export's results
    other = tmp_path / "other"
    shutil.copytree(exported, other)
    study = json.loads((other / "study.json").read_text())
    study["export_id"] = "0" * 64
    (other / "study.json").write_text(json.dumps(study))
    code = import_main([str(records), "--export", str(other), "--results", str(tmp_path / "r2")])
    assert code == 2 and "recorded with another export" in capsys.readouterr().err


def test_the_export_plans_run_sessions_trial_lists(exported, demo_set, demo_protocol):
    designs = json.loads((exported / "designs.json").read_text())
    for subject in ("07", "08", "09"):
        seed, trials = session_design(demo_protocol, demo_set, subject, "1")
        assert designs["sessions"][f"{subject}/1"] == [t.as_dict() for t in trials] and designs["seeds"][f"{subject}/1"] == seed
    study = json.loads((exported / "study.json").read_text())
    for name in ("designs", "clips", "autopilot"):
        assert hashlib.sha256((exported / study["files"][name]["name"]).read_bytes()).hexdigest() == study["files"][name]["sha256"]
    assert subject_labels("01-03,7") == ["01", "02", "03", "7"]


JATOS_STUB = """// what the page uses of jatos.js, recording each call (JATOS itself serves the real one)
window.jatos = {urlQueryParameters: {}, calls: [], ended: null,
  onLoad(f) { window.addEventListener("load", f); },
  appendResultData(text) { this.calls.push(text); return Promise.resolve(); },
  endStudy(ok, message) { this.ended = message; }};
"""


def _small(tmp_path, demo_walks, rate=60):
    proto = tmp_path / "small.toml"
    proto.write_text((ROOT / "protocols" / "demo.toml").read_text()
                     .replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", "levels = [0, 4]")
                     .replace("display_rate = 60", f"display_rate = {rate}")
                     .replace("targets = 3", "targets = 1"))
    protocol = load_protocol(proto)
    stim, _ = build_set(protocol, demo_walks, tmp_path / "set", progress=False)
    return export(protocol, stim, tmp_path / "export", ["01"], ["1"], load_params(None, "template"))


def test_under_jatos_each_record_is_submitted_as_it_is_made(tmp_path, demo_walks):
    _jspsych()
    _browser()
    out = _small(tmp_path, demo_walks)
    archive = jatos_archive(out, "small")
    with zipfile.ZipFile(archive) as z:
        names = z.namelist()
        study = json.loads(z.read("export.jas"))["data"]
    assert "export/index.html" in names and "export/clips.bin" in names
    assert study["dirName"] == "export" and study["componentList"][0]["htmlFilePath"] == "index.html"
    (out / "jatos.js").write_text(JATOS_STUB)
    run = run_browser_session(out, "01", speed=10, timeout_s=120, collect="{calls: jatos.calls, ended: jatos.ended}")
    assert run.state == "finished", run.error
    lines = run.records.splitlines()
    assert len(lines) == 1 + 4 + 1  # start, 2 practice and 2 main trials, end
    # one appendResultData per record, each its line, in the order the page wrote them
    assert run.collected["calls"] == [line + "\n" for line in lines] and run.collected["ended"] == "completed"
    # a JATOS results archive of that study run imports like the page's own file
    jrzip = tmp_path / "results.jrzip"
    with zipfile.ZipFile(jrzip, "w") as z:
        z.writestr("study_result_1/comp-result_1/data.txt", run.records)
    assert import_main([str(jrzip), "--export", str(out), "--results", str(tmp_path / "results")]) == 0
    assert finished_trials(session_paths(tmp_path / "results", "01", "1")[0]) == [1, 2, 3, 4]


def test_when_jatos_does_not_take_a_record_the_page_offers_the_whole_file(tmp_path, demo_walks):
    _jspsych()
    _browser()
    out = _small(tmp_path, demo_walks)
    (out / "jatos.js").write_text(JATOS_STUB.replace(
        "appendResultData(text) { this.calls.push(text); return Promise.resolve(); }",
        "appendResultData(text) { this.calls.push(text); return this.calls.length === 3 ? "
        "Promise.reject(new Error('offline')) : Promise.resolve(); }"))
    run = run_browser_session(out, "01", speed=10, timeout_s=120,
                              collect="{ended: jatos.ended, link: !!document.getElementById('gait-download')}")
    assert run.state == "finished" and run.collected == {"ended": None, "link": True}
    assert len(run.records.splitlines()) == 6  # every record is still in the file offered


def test_a_display_slower_than_the_stimuli_is_refused(tmp_path, demo_walks):
    _jspsych()
    _browser()
    out = _small(tmp_path, demo_walks, rate=200)
    run = run_browser_session(out, "01", timeout_s=60)
    assert run.state == "refused" and "refreshes too slowly" in run.error and "200 Hz needed" in run.error
    # and a tampered export is refused before anything is shown
    (out / "clips.bin").write_bytes(b"\0" + (out / "clips.bin").read_bytes()[1:])
    run = run_browser_session(out, "01", timeout_s=60)
    assert run.state == "refused" and "clips.bin does not match its SHA-256" in run.error


def test_a_reload_on_a_static_host_goes_on_after_the_last_finished_trial(tmp_path, demo_walks):
    _jspsych()
    _browser()
    out = _small(tmp_path, demo_walks)
    run = run_browser_session(out, "01", speed=10, timeout_s=120, reload_after_clicks=2)
    assert run.state == "finished", run.error
    kinds = [json.loads(json.loads(line)["body"])["type"] for line in run.records.splitlines()]
    assert kinds[0] == "start" and kinds.count("resume") == 1 and kinds[-1] == "end" and kinds.count("trial") == 4
    assert import_main([str(_write(tmp_path / "r.jsonl", run.records)), "--export", str(out),
                        "--results", str(tmp_path / "results")]) == 0
    tsv, sidecar = session_paths(tmp_path / "results", "01", "1")
    meta = json.loads(sidecar.read_text())
    assert finished_trials(tsv) == [1, 2, 3, 4] and meta["Status"] == "completed"
    assert [r["Status"] for r in meta["Runs"]] == ["resumed", "completed"]


def _write(path, text):
    path.write_text(text)
    return path
