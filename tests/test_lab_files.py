"""Files the project did not write are kept (issue 30): participants.tsv as spreadsheets save it, a
lab's own files beside the session tables, a results folder given as another command's --out, the
same take under two names. (Cross-package, as tests/test_faults.py.)"""
import hashlib
import json

import pytest

from experiment.records import write_session
from experiment.run_session_cli import main as session_main
from simulation.simulate_cli import main as simulate_main
from stimuli.build_cli import main as build_main

from .test_faults import _no_traceback, _session, _tsv

# a lab's participants.tsv as Excel's "CSV UTF-8" and Notepad save it: a byte-order mark, CRLF line
# ends, a quoted cell holding a tab-free comma and quotes, and columns of the lab's own
LAB = ('\ufeffparticipant_id\tage\tsex\tnotes\r\n'
       'sub-01\t23\tF\t"wears glasses, ""left"" handed"\r\n'
       'sub-02\t31\t\tn/a\r\n')  # sex left empty: it stays empty


def _cells(path):
    """participants.tsv as rows of cells, quotes and all (the BOM dropped)."""
    return [line.split("\t") for line in path.read_bytes().decode("utf-8-sig").split("\r\n") if line]


def _digest(folder):
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and ".locks" not in p.parts}


def test_a_spreadsheets_participants_tsv_keeps_every_cell_bom_and_line_end(small, tmp_path, capsys):
    proto, stim = small
    results = tmp_path / "results"
    results.mkdir()
    (results / "participants.tsv").write_bytes(LAB.encode())
    before = _cells(results / "participants.tsv")
    assert session_main(_session(proto, stim, results, "--subject", "03")) == 0
    assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1",
                          "--out", str(results)]) == 0
    data = (results / "participants.tsv").read_bytes()
    assert data.startswith("\ufeff".encode()) and data.count(b"\r\n") == data.count(b"\n")
    after = _cells(results / "participants.tsv")
    assert after[0] == before[0] + ["simulated"]
    # every cell the lab wrote is there as it wrote it; the new column is n/a for its rows
    assert [row[:4] for row in after[1:3]] == before[1:] and [row[4] for row in after[1:3]] == ["n/a", "n/a"]
    assert after[3][0] == "sub-03" and after[4][0] == "sub-sim01" and after[4][4] == "1"


@pytest.mark.parametrize("content, says", [
    ("participant_id\tage\nsub-01\t23\nsub-02\tJos\xe9\n".encode("latin-1"), "line 3: not UTF-8"),
    (b"participant_id\tage\nsub-01\t23\textra\n", "line 2: 3 cells under a header of 2"),
])
def test_a_participants_tsv_that_cannot_be_kept_as_it_is_is_refused_and_nothing_changes(small, tmp_path, capsys,
                                                                                        content, says):
    proto, stim = small
    results = tmp_path / "results"
    results.mkdir()
    (results / "participants.tsv").write_bytes(content)
    assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1",
                          "--out", str(results)]) == 2
    assert session_main(_session(proto, stim, results)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert says in err and "participants.tsv" in err
    assert (results / "participants.tsv").read_bytes() == content
    assert sorted(p.name for p in results.iterdir() if p.name != ".locks") == ["participants.tsv"]  # no sub- folder


def test_a_labs_files_beside_the_session_tables_survive_simulate_and_import(small, tmp_path):
    """simulate --force and import_online write a session whole (experiment.records.write_session);
    the questionnaire the lab put in the same beh/ folder, and a whole folder of its own, stay."""
    proto, stim = small
    results = tmp_path / "results"
    assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "2",
                          "--out", str(results)]) == 0
    beh = results / "sub-sim01" / "ses-1" / "beh"
    (beh / "sub-sim01_ses-1_task-questionnaire_beh.tsv").write_text("item\tscore\nq1\t4\n")
    (beh / "sub-sim01_ses-1_task-questionnaire_beh.json").write_text('{"score": {"Description": "1-5"}}')
    (beh / "eye").mkdir()
    (beh / "eye" / "calibration.txt").write_text("ok")
    stale = results / "sub-sim02" / "ses-1" / "beh" / "sub-sim02_ses-1_task-questionnaire_beh.tsv"
    stale.write_text("item\tscore\nq1\t2\n")
    lab = {k: v for k, v in _digest(results).items() if "questionnaire" in k or "eye" in k}
    table = (beh / "sub-sim01_ses-1_task-gaitsearch_beh.tsv").read_text()
    # a rerun with one subject: sub-sim01 rewritten, sub-sim02's session removed, the lab's files kept
    assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1", "--seed", "5",
                          "--out", str(results), "--force"]) == 0
    now = _digest(results)
    assert {k: now.get(k) for k in lab} == lab
    assert (beh / "sub-sim01_ses-1_task-gaitsearch_beh.tsv").read_text() != table
    assert not list((results / "sub-sim02").rglob("*gaitsearch*")) and stale.exists()
    # import_online's path: the same whole-session write
    meta = json.loads((beh / "sub-sim01_ses-1_task-gaitsearch_beh.json").read_text())
    rows = []
    write_session(results, "sim01", "1", rows, meta=meta)
    assert {k: _digest(results).get(k) for k in lab} == lab
    assert (beh / "sub-sim01_ses-1_task-gaitsearch_beh.tsv").read_text().count("\n") == 1


def test_no_command_replaces_a_results_folder_given_as_its_out_even_with_force(small, tmp_path, capsys):
    from experiment.online.export import main as export_main
    proto, stim = small
    results = tmp_path / "results"
    assert session_main(_session(proto, stim, results)) == 0
    before = _digest(results)
    runs = {
        "build_stimuli": lambda: build_main(["--protocol", str(proto), "--out", str(results), "--force", "--quiet"]),
        "export_online": lambda: export_main(["--protocol", str(proto), "--stimuli", str(stim.path),
                                              "--out", str(results), "--force"]),
    }
    for name, command in runs.items():
        assert command() == 2, name
        err = capsys.readouterr().err
        _no_traceback(err)
        assert "nothing is replaced, with or without --force" in err and "sub-01/" in err, (name, err)
    assert _digest(results) == before


def test_a_person_labelled_like_the_simulated_prefix_does_not_block_simulate(small, tmp_path):
    proto, stim = small
    results = tmp_path / "results"
    assert session_main(_session(proto, stim, results, "--subject", "simon")) == 0
    for extra in ([], ["--force"]):
        assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1",
                              "--out", str(results), *extra]) == 0
    assert (results / "sub-simon" / "ses-1" / "beh" / "sub-simon_ses-1_task-gaitsearch_beh.tsv").exists()


def test_a_results_folder_is_never_a_set_or_an_export_and_their_force_keeps_a_session(small, tmp_path, capsys):
    """Issue 45: a session recorded inside an export folder was deleted by the next export --force.
    run_session, simulate and import's --results refuse a stimulus set or an export; a session that
    got into one anyway (an earlier version wrote it) stops their --force, naming it."""
    from experiment.online.export import main as export_main
    proto, stim = small
    export = tmp_path / "online"
    assert export_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--out", str(export)]) == 0
    for folder, kind in ((export, "an online study's export"), (stim.path, "a stimulus set")):
        before = _digest(folder)
        assert session_main(_session(proto, stim, folder)) == 2
        err = capsys.readouterr().err
        _no_traceback(err)
        assert kind in err and "not a results folder" in err, err
        assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1",
                              "--out", str(folder)]) == 2
        assert kind in capsys.readouterr().err
        assert _digest(folder) == before
    # a session written there by hand (or by an earlier version): export --force refuses, naming it
    beh = export / "sub-07" / "ses-1" / "beh"
    beh.mkdir(parents=True)
    (beh / "sub-07_ses-1_task-gaitsearch_beh.tsv").write_text("trial\trt\n1\t1.2\n")
    before = _digest(export)
    assert export_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--out", str(export), "--force"]) == 2
    err = capsys.readouterr().err
    assert "a participant's session: sub-07/ses-1/beh/sub-07_ses-1_task-gaitsearch_beh.tsv" in err, err
    assert _digest(export) == before


def test_a_results_description_that_is_not_json_is_refused_by_line(small, tmp_path, capsys):
    proto, stim = small
    results = tmp_path / "results"
    results.mkdir()
    (results / "dataset_description.json").write_text('{\n  "Name": "paper",\n  "BIDSVersion": 1.8\n  "x": 1\n}\n')
    before = _digest(results)
    assert session_main(_session(proto, stim, results)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "dataset_description.json:4: not valid JSON" in err, err
    assert _digest(results) == before and not (results / "sub-01").exists()


@pytest.mark.parametrize("existing, given", [("01", "1"), ("003", "3"), ("Ab", "ab")])
def test_a_label_alike_an_existing_participants_is_refused_before_anything_is_built(small, tmp_path, capsys,
                                                                                    existing, given):
    proto, stim = small
    results = tmp_path / "results"
    assert session_main(_session(proto, stim, results, "--subject", existing)) == 0
    before = _digest(results)
    assert session_main(_session(proto, stim, results, "--subject", given)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert f"looks like the existing participant sub-{existing}" in err and "--alike-label" in err, err
    assert _digest(results) == before
    assert session_main(_session(proto, stim, results, "--subject", given, "--alike-label")) == 0
    assert (results / f"sub-{given}").is_dir()


def test_resume_with_no_session_is_answered_before_the_set_is_built(small, tmp_path, capsys):
    proto, _ = small
    results = tmp_path / "results"
    missing_set = tmp_path / "never-built"
    assert session_main(["--subject", "05", "--protocol", str(proto), "--stimuli", str(missing_set),
                         "--results", str(results), "--offscreen", "--autopilot", "--resume"]) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "nothing to resume: there is no session 1 of sub-05" in err, err
    assert not missing_set.exists() and not results.exists()


def _recorded(small, tmp_path):
    """A whole session of the small protocol: (protocol, set, results folder, its table, the table's lines)."""
    proto, stim = small
    results = tmp_path / "results"
    assert session_main(_session(proto, stim, results)) == 0
    tsv = _tsv(results)
    return proto, stim, results, tsv, tsv.read_text().split("\n")


def test_a_row_deleted_by_hand_stops_resume_naming_the_trial(small, tmp_path, capsys):
    proto, stim, results, tsv, lines = _recorded(small, tmp_path)
    tsv.write_text("\n".join(lines[:2] + lines[3:]))  # trial 2's row taken out
    before = _digest(results)
    assert session_main(_session(proto, stim, results, "--resume")) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "trial 2 missing" in err and "--force" in err, err
    assert _digest(results) == before


def test_a_session_table_that_is_a_link_out_of_the_folder_is_never_written_through(small, tmp_path, capsys):
    proto, stim, results, tsv, lines = _recorded(small, tmp_path)
    outside = tmp_path / "elsewhere.tsv"
    outside.write_text("\n".join(lines[:4]) + "\n")
    tsv.unlink()
    tsv.symlink_to(outside)
    before = outside.read_bytes()
    assert session_main(_session(proto, stim, results, "--resume")) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "is a symbolic link" in err and str(outside) in err, err
    assert outside.read_bytes() == before


def test_a_design_too_long_to_run_is_refused_naming_its_trials_and_hours(small, tmp_path, capsys, monkeypatch):
    """The refusal past experiment.design.LONGEST_SESSION_H (3 h), tried with the limit lowered to 0.1 h
    (a set holds the protocol's levels and targets, so only repetitions can grow here: 201 trials)."""
    import experiment.design as design
    from experiment.online.export import main as export_main
    proto, stim = small
    text = proto.read_text()
    reps = next(line for line in text.splitlines() if line.startswith("repetitions"))
    long = tmp_path / "long.toml"
    long.write_text(text.replace(reps, "repetitions = 50"))
    monkeypatch.setattr(design, "LONGEST_SESSION_H", 0.1)
    results = tmp_path / "results"
    assert session_main(_session(long, stim, results)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "gives 201 trials a session, about 0.4 hours" in err and "--long-session" in err, err
    assert not (results / "sub-01").exists()
    assert export_main(["--protocol", str(long), "--stimuli", str(stim.path), "--out", str(tmp_path / "e")]) == 2
    assert "--long-session" in capsys.readouterr().err and not (tmp_path / "e").exists()
    assert export_main(["--protocol", str(long), "--stimuli", str(stim.path), "--out", str(tmp_path / "e"),
                        "--long-session"]) == 0


def test_an_os_error_in_the_session_loop_is_reported_as_what_it_was(small, tmp_path, capsys, monkeypatch):
    """Not "cannot write <table>" for an error the display's sleep raised (issue 45)."""
    import errno

    import experiment.session as session
    proto, stim = small

    def broken(self, *args, **kwargs):
        raise OSError(errno.EINTR, "Interrupted system call")
    monkeypatch.setattr(session.Session, "run", broken)
    assert session_main(_session(proto, stim, tmp_path / "results")) == 1
    err = capsys.readouterr().err
    assert "the system said Interrupted system call" in err and "cannot write" not in err, err


def test_a_resume_after_the_clock_went_backwards_says_so_and_records_it(small, tmp_path, capsys):
    proto, stim, results, tsv, lines = _recorded(small, tmp_path)
    tsv.write_text("\n".join(lines[:3]) + "\n")  # the first two trials done
    sidecar = tsv.with_suffix(".json")
    meta = json.loads(sidecar.read_text())
    meta["Runs"][-1]["End"] = "2999-01-01T00:00:00+00:00"  # an earlier run, on a clock set later than now
    meta["Status"] = "aborted"
    sidecar.write_text(json.dumps(meta))
    assert session_main(_session(proto, stim, results, "--resume")) == 0
    err = capsys.readouterr().err
    assert "earlier than this session's earlier run at 2999-01-01" in err, err
    assert "ClockBackwards" in json.loads(sidecar.read_text())["Runs"][-1]


def test_a_session_on_a_software_renderer_warns_and_its_sidecar_keeps_it(small, tmp_path, capsys):
    """Issue 44: this machine's EGL is Mesa's llvmpipe, a software renderer."""
    proto, stim = small
    results = tmp_path / "results"
    assert session_main(_session(proto, stim, results)) == 0
    said = capsys.readouterr().out
    run = json.loads(_tsv(results).with_suffix(".json").read_text())["Runs"][-1]
    renderer = run["Display"]["GLRenderer"]
    if "llvmpipe" not in renderer.lower():
        pytest.skip(f"this machine renders on {renderer}, not a software renderer")
    assert "warning: a software renderer" in said and any("software renderer" in w for w in run["Display"]["Warnings"])
