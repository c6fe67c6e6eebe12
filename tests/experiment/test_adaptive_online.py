"""The adaptive design on the online page (issue 47): the page chooses each level as the lab's
chooser would, after a reload and after a return under JATOS alike; import_online chooses every level
again and refuses one the lab would not have chosen; the page's download stays within its budget."""
import json
import time
import zipfile

import pytest

from experiment.online.driver import PageRun, _observer, _PlaywrightPage, chromium_browser, run_browser_session
from experiment.online.export import export
from experiment.online.ingest import main as import_main
from observers import load_params
from stimuli import load_protocol

from ..conftest import FAST_PAGE
from .conftest import chosen_as_recorded, session_tsv, table_rows
from .test_online import _browser, _jspsych, _rechained
from .test_recruiting import JATOS_BATCH_STUB, PROLIFIC, JatosStub


@pytest.fixture(scope="module")
def page_session(adaptive_set, tmp_path_factory):
    """An export of the adaptive set with the model observer's answers, subject 01's session run in
    headless Chromium with a reload after its fifth click: (export, its records)."""
    _jspsych()
    _browser()
    proto, stim = adaptive_set
    out = tmp_path_factory.mktemp("adaptive-online") / "export"
    export(load_protocol(proto), stim, out, ["01"], sessions=["1"], observer=load_params(None, "template"))
    run = run_browser_session(out, "01", PageRun(speed=FAST_PAGE, timeout_s=300, reload_after_clicks=5))
    assert run.state == "finished", run.error
    return out, run.records


def test_the_page_chooses_each_level_as_the_lab_would(adaptive_set, page_session, tmp_path):
    proto, stim = adaptive_set
    out, records = page_session
    study = json.loads((out / "study.json").read_text())
    levels = study["adaptive"]["settings"]["levels"]
    assert levels == sorted(float(m) for m in load_protocol(proto).stimuli.levels)
    for target in stim.targets:  # a clip at every candidate level, each in the clip index
        assert len(study["adaptive"]["target_clips"][target]) == len(levels)
        assert all(name in study["clips"] for name in study["adaptive"]["target_clips"][target])
    (tmp_path / "r.jsonl").write_text(records)
    assert import_main([str(tmp_path / "r.jsonl"), "--export", str(out), "--results", str(tmp_path / "res")]) == 0
    tsv = session_tsv(tmp_path / "res", "01")
    chosen_as_recorded(tsv, load_protocol(proto))  # the lab's chooser, from the rows as imported
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Design"]["Kind"] == "adaptive" and [r["Status"] for r in meta["Runs"]] == ["resumed", "completed"]
    achieved = {(e["walker"], float(e["m"])): e["achieved"]["m"] for e in stim.manifest["stimuli"] if e.get("m")
                is not None}
    main = [r for r in table_rows(tsv) if r["practice"] == "0"]
    assert {r["level_rule"] for r in main} >= {"burn_in", "adaptive"}
    assert all(float(r["achieved_m"]) == pytest.approx(achieved[(r["target"], float(r["m"]))], abs=1e-6) for r in main)


def test_import_refuses_a_level_the_lab_would_not_have_chosen(page_session, tmp_path, capsys):
    out, records = page_session
    lines = records.splitlines()
    bodies = [json.loads(json.loads(line)["body"]) for line in lines]
    trials = [k for k, b in enumerate(bodies) if b["type"] == "trial" and b["row"].get("level_rule") == "adaptive"]

    def edit(k, payload):  # the first adaptive trial shown at another candidate level
        if k == trials[0]:
            row = dict(payload["row"], m=4.0 if payload["row"]["m"] != 4.0 else -4.0)
            return {**payload, "row": row}
        return None
    (tmp_path / "r.jsonl").write_text(_rechained(lines, edit))
    assert import_main([str(tmp_path / "r.jsonl"), "--export", str(out), "--results", str(tmp_path / "res")]) == 2
    assert "where the lab's chooser (experiment/adaptive.py) chooses" in capsys.readouterr().err
    assert not (tmp_path / "res" / "sub-01").exists()


def test_an_export_over_the_pages_download_budget_is_refused(adaptive_set, tmp_path, monkeypatch, capsys):
    from experiment.online import export as exporting
    from experiment.online.export import main
    proto, stim = adaptive_set
    monkeypatch.setattr(exporting, "DOWNLOAD_BUDGET_BYTES", 100_000)
    assert main(["--protocol", str(proto), "--stimuli", str(stim.path), "--out", str(tmp_path / "export"),
                 "--subjects", "01"]) == 2
    assert "over its budget of 0.1 MB" in capsys.readouterr().err and not (tmp_path / "export").exists()


def test_a_participant_returning_under_jatos_goes_on_choosing_from_their_history(adaptive_set, tmp_path):
    """A participant leaves after a few main trials and comes back through the platform's link (a
    new study result, a fresh browser): the page goes on from the batch session's progress, its
    history included, and every level of the joined session is the lab chooser's."""
    _jspsych()
    _browser()
    proto, stim = adaptive_set
    online = tmp_path / "online.toml"
    online.write_text(proto.read_text() + PROLIFIC)
    out = export(load_protocol(online), stim, tmp_path / "export", ["01"], sessions=["1"],
                 observer=load_params(None, "template"))
    (out / "jatos.js").write_text(JATOS_BATCH_STUB)

    def visit(browser, base, worker, stop_after_records=None):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        try:
            page = context.new_page()
            page.goto(f"{base}index.html?pxPerCm=37.8&autopilot=external&speed={FAST_PAGE}"
                      f"#PROLIFIC_PID=pidA&STUDY_ID=st1&SESSION_ID=se{worker}&stubWorker={worker}")
            return _observer(_PlaywrightPage(page), [], time.time() + 240, None, stop_after_records=stop_after_records)
        finally:
            context.close()

    with JatosStub(out) as jatos:
        browser = chromium_browser()
        visit(browser, jatos.base, 1, stop_after_records=14)  # the start, the practice trial, 12 main trials
        state = visit(browser, jatos.base, 2)
        assert state["state"] == "finished", state
        data = dict(jatos.data)
    archive = tmp_path / "jatos.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for k, (result, text) in enumerate(sorted(data.items()), start=1):
            z.writestr(f"study_result_{result}/comp-result_{k}/data.txt", text)
    assert import_main([str(archive), "--export", str(out), "--results", str(tmp_path / "res")]) == 0
    tsv = session_tsv(tmp_path / "res", "01")
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Status"] == "completed" and len(meta["Runs"]) == 2 and meta["Runs"][1]["FirstTrial"] > 9
    chosen_as_recorded(tsv, load_protocol(online))
