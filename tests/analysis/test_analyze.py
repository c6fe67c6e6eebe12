import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from analysis import AnalysisError, analyze, load_results, write_report
from analysis.analyze_cli import main

from .sessions import LEVELS, M0, curve, write_session


def test_exact_quartic_gives_the_paper_minimum(tmp_path):
    for s in ("01", "02", "03"):
        write_session(tmp_path, s, [[curve(m)] * 4 for m in LEVELS])
    r = analyze(tmp_path, n_boot=200).as_dict()
    q = r["quartic"]
    assert q["degree"] == 4 and not q["best_on_boundary"]
    assert q["best_m"] == pytest.approx(0.8219, abs=1e-4)
    assert q["best_m"] == pytest.approx(M0, abs=1e-5)  # RTs are written to the microsecond
    mins = [c for c in q["critical_points"] if c["kind"] == "minimum"]
    assert len(mins) == 1 and mins[0]["m"] == pytest.approx(M0, abs=1e-5)
    assert r["bootstrap"]["ci_low"] - 1e-5 <= M0 <= r["bootstrap"]["ci_high"] + 1e-5  # no noise: a point


def noisy(results, rng, n_subjects=8, reps=6, noise=0.15, subject_sd=0.1):
    for s in range(n_subjects):
        offset = rng.normal(0, subject_sd)
        write_session(results, f"{s:02d}", [curve(m) + offset + rng.normal(0, noise, reps) for m in LEVELS])


def test_the_confidence_set_covers_the_true_minimum_in_most_repetitions(tmp_path):
    """End to end through the files analyze reads (the coverage itself is measured in STATISTICS.md)."""
    covered = 0
    for rep in range(50):
        folder = tmp_path / f"r{rep}"
        noisy(folder, np.random.default_rng(rep))
        b = analyze(folder, n_boot=20, seed=rep).as_dict()["bootstrap"]  # the set is no bootstrap's: the band only
        covered += b["ci_low"] <= M0 <= b["ci_high"]
        shutil.rmtree(folder)
    print(f"the lowest point's confidence set covered the true minimum m = {M0} in {covered} of 50 repetitions")
    assert covered >= 42  # 84 %; measured 45 of 50 (92 of 100; the percentile interval of issue 20: 85 of 100)


def test_malformed_empty_and_partial_files_are_reported_and_skipped(tmp_path):
    good = write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS])
    empty = write_session(tmp_path, "02", [[1.0]] * 9)
    empty.write_text("")
    partial = write_session(tmp_path, "03", [[curve(m)] * 3 for m in LEVELS])
    partial.write_bytes(partial.read_bytes()[:-30])  # killed while writing the last row
    badcol = write_session(tmp_path, "04", [[curve(m)] * 3 for m in LEVELS])
    badcol.write_text(badcol.read_text().replace("\tcorrect\t", "\tright\t"))
    badval = write_session(tmp_path, "05", [[curve(m)] * 3 for m in LEVELS])
    lines = badval.read_text().split("\n")
    lines[3] = lines[3].replace("\t1.2", "\tabc", 1) if "\t1.2" in lines[3] else lines[3].replace("\t0\t", "\tx\t", 1)
    badval.write_text("\n".join(lines))
    loaded = load_results(tmp_path)
    assert loaded.files == [str(good), str(partial)]
    reasons = {f.split("/")[-1]: why for f, why in loaded.skipped}
    assert "empty" in reasons[empty.name]
    assert "missing columns correct" in reasons[badcol.name]
    assert "line 4" in reasons[badval.name]
    # a row cut short by a crash: that trial is left out, as --resume does, and the rest is read
    assert (loaded.trials["subject"] == "03").sum() == 1 + 9 * 3 - 1
    assert any(partial.name in n and "cut short" in n for n in loaded.notes)
    r = analyze(tmp_path, n_boot=100).as_dict()
    assert len(r["input"]["skipped"]) == 3 and r["subjects"] == ["01", "03"]


def test_copies_of_sessions_are_named_and_not_pooled(tmp_path):
    for subject in ("01", "02", "03"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    backup = tmp_path / "sub-03-backup"
    shutil.copytree(tmp_path / "sub-03", backup)  # a backup copy of one subject's folder
    nested = tmp_path / "old" / "sub-01"
    shutil.copytree(tmp_path / "sub-01", nested)  # another dataset's copy, one level down
    renamed = tmp_path / "sub-13" / "ses-1" / "beh"
    renamed.mkdir(parents=True)  # the same session under another label
    for f in (tmp_path / "sub-02" / "ses-1" / "beh").iterdir():
        (renamed / f.name.replace("sub-02", "sub-13")).write_bytes(f.read_bytes())
    loaded = load_results(tmp_path)
    assert sorted({Path(f).parts[-4] for f in loaded.files}) == ["sub-01", "sub-03"]
    reasons = dict(loaded.skipped)
    assert all("not at sub-<label>/ses-<label>/beh/" in reasons[str(p)] for p in
               list(backup.rglob("*.tsv")) + list(nested.rglob("*.tsv")))
    copies = [f for f, why in loaded.skipped if "one is a copy" in why]
    assert len(copies) == 2 and all("sub-02" in reasons[f] and "sub-13" in reasons[f] for f in copies)
    assert analyze(tmp_path, n_boot=50).as_dict()["sessions"] == 2


def test_sessions_of_different_protocols_are_refused_with_their_files(tmp_path, capsys):
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS], study=("a" * 64, "c" * 64))
    write_session(tmp_path, "02", [[curve(m)] * 3 for m in LEVELS], study=("a" * 64, "c" * 64))
    write_session(tmp_path, "03", [[curve(m)] * 3 for m in LEVELS], study=("b" * 64, "c" * 64))
    with pytest.raises(AnalysisError,
                       match=r"2 different protocols.*aaaaaaaaaaaa.*sub-01.*sub-02.*bbbbbbbbbbbb.*sub-03"):
        analyze(tmp_path, n_boot=50)
    assert main([str(tmp_path)]) == 2 and "cannot be pooled" in capsys.readouterr().err


def test_a_session_without_its_sidecar_is_read_with_a_note(tmp_path):
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS])
    tsv = write_session(tmp_path, "02", [[curve(m)] * 3 for m in LEVELS])
    tsv.with_suffix(".json").unlink()
    notes = analyze(tmp_path, n_boot=50).as_dict()["input"]["notes"]
    assert any(tsv.name in n and "no JSON sidecar" in n for n in notes)


def test_one_subject_and_missing_levels(tmp_path):
    present = [m for m in LEVELS if m not in (3.0, 4.0)]
    rng = np.random.default_rng(3)
    write_session(tmp_path, "01", [curve(m) + rng.normal(0, 0.05, 10) for m in present], levels=present,
                  planned_levels=LEVELS)
    r = analyze(tmp_path, n_boot=300).as_dict()
    assert r["levels"]["missing"] == [3.0, 4.0]
    assert "one subject" in r["bootstrap"]["method"]
    assert not r["mixed_model"]["fitted"]
    assert r["quartic"]["tested_range"] == (-4.0, 2.0)
    assert abs(r["quartic"]["best_m"] - M0) < 0.5


def test_few_levels_lower_the_degree_and_say_so(tmp_path):
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in (-4.0, 0.0, 4.0)], levels=[-4.0, 0.0, 4.0])
    write_session(tmp_path, "02", [[curve(m) + 0.1] * 3 for m in (-4.0, 0.0, 4.0)], levels=[-4.0, 0.0, 4.0])
    r = analyze(tmp_path, n_boot=100).as_dict()
    assert r["quartic"]["degree"] == 2 and "only 3 levels" in r["quartic"]["note"]


def test_human_and_simulated_sessions_are_kept_apart(tmp_path):
    # the simulated session's curve bottoms out at m = -2, the human one's at M0
    write_session(tmp_path, "01", [[curve(m + 2.8219)] * 3 for m in LEVELS], simulated=True)
    write_session(tmp_path, "02", [[curve(m)] * 3 for m in LEVELS])
    r = analyze(tmp_path, n_boot=100).as_dict()
    assert r["data"] == "human" and r["sessions"] == 1 and r["simulated_sessions"] == 0
    assert r["sessions_found"] == 2 and r["simulated_sessions_found"] == 1
    assert r["quartic"]["best_m"] == pytest.approx(M0, abs=1e-4)
    assert any("1 simulated sessions left out" in n for n in r["input"]["notes"])
    both = analyze(tmp_path, n_boot=100, include_simulated=True).as_dict()
    assert both["data"] == "human and simulated" and both["sessions"] == 2 and both["simulated_sessions"] == 1
    assert abs(both["quartic"]["best_m"] - M0) > 0.3


def test_an_all_simulated_folder_is_labelled_simulated(tmp_path, capsys):
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS], simulated=True)
    write_session(tmp_path, "02", [[curve(m)] * 3 for m in LEVELS], simulated=True)
    assert main([str(tmp_path), "--bootstrap", "100", "--format", "md,json"]) == 0
    assert capsys.readouterr().out.startswith("SIMULATED DATA")
    report = (tmp_path / "derivatives" / "analysis" / "report.md").read_text()
    assert report.splitlines()[0].startswith("**SIMULATED DATA")


def test_a_saturated_quartic_is_not_presented_as_a_result(tmp_path, capsys):
    five = [-4.0, -2.0, 0.0, 2.0, 4.0]
    rng = np.random.default_rng(3)
    for s in ("01", "02", "03"):
        write_session(tmp_path, s, [list(curve(m) + rng.normal(0, 0.05, 3)) for m in five], levels=five)
    r = analyze(tmp_path, n_boot=100).as_dict()
    q = r["quartic"]
    assert q["degree"] == 4 and q["saturated"] and "interpolates the means; no test possible" in q["note"]
    assert r["bootstrap"] is None and not r["mixed_model"]["fitted"]
    comparison = {c["degree"]: c for c in r["model_comparison"]}
    assert comparison[4]["saturated"] and comparison[4]["aic"] is None
    assert r["best_degree_by_aic"] in (2, 3)
    assert main([str(tmp_path), "--bootstrap", "100", "--format", "md,json,png"]) == 0
    assert "no answer" in capsys.readouterr().out
    report = (tmp_path / "derivatives" / "analysis" / "report.md").read_text()
    assert "No answer" in report and "saturated, not ranked" in report and "**m = " not in report


def test_outliers_and_exclusions(tmp_path):
    rng = np.random.default_rng(2)
    rts = [list(curve(m) * np.exp(rng.normal(0, 0.03, 5))) for m in LEVELS]
    rts[4][0] = 25.0  # a lapse
    write_session(tmp_path, "01", rts)
    write_session(tmp_path, "02", [list(curve(m) * np.exp(rng.normal(0, 0.03, 5))) for m in LEVELS])
    r = analyze(tmp_path, n_boot=100).as_dict()
    assert 1 <= r["cleaning"]["counts"]["outliers"] <= 2  # the lapse, and at most one noise draw
    kept = [row for row in r["summary_table"] if row["subject"] == "01" and row["m"] == 0.0][0]
    assert kept["mean_rt_correct"] < 2.0  # the 25 s lapse is not in the mean
    assert abs(r["quartic"]["best_m"] - M0) < 0.2
    r2 = analyze(tmp_path, exclude=["sub-02"], n_boot=100).as_dict()
    assert r2["subjects"] == ["01"]
    r3 = analyze(tmp_path, rule="none", rt_max=100, n_boot=100).as_dict()
    assert r3["cleaning"]["counts"]["outliers"] == 0


def test_report_files_and_their_numbers_agree(tmp_path):
    noisy(tmp_path / "res", np.random.default_rng(1))
    out = tmp_path / "report"
    assert main([str(tmp_path / "res"), "--out", str(out), "--bootstrap", "300"]) == 0
    for name in ("report.md", "report.json", "summary.csv", "fig7_rt_by_level.png", "fig7_rt_by_level.pdf",
                 "accuracy_by_level.png", "accuracy_by_level.pdf"):
        assert (out / name).stat().st_size > 200, name
    r = json.loads((out / "report.json").read_text())
    md = (out / "report.md").read_text()
    # digits to what the set supports: the same numbers, rounded to them
    digits = r["answer"]["digits"]
    best = re.search(r"\*\*m = (-?[\d.]+)\*\*", md).group(1)
    assert best == f"{r['quartic']['best_m']:.{digits}f}"
    lo, hi = re.search(r"confidence set of the lowest point \[(-?[\d.]+), (-?[\d.]+)\]", md).groups()
    assert (lo, hi) == (f"{r['bootstrap']['ci_low']:.{digits}f}", f"{r['bootstrap']['ci_high']:.{digits}f}")
    assert r["answer"]["best_m"] == r["quartic"]["best_m"] and r["effect"]["evidence"]
    rows = re.findall(r"^\| (-?\d\.\d) \| ([\d.]+) \| ([\d.]+) \|", md, flags=re.M)
    assert len(rows) == 9
    for (m, mean, se), p in zip(rows, r["per_level"]):
        assert float(m) == p["m"] and float(mean) == pytest.approx(p["mean_rt"], abs=5e-5)
        assert float(se) == pytest.approx(p["se"], abs=5e-5)
    mixed = float(re.search(r"random intercept per subject \(MixedLM\): lowest at m = (-?[\d.]+)", md).group(1))
    assert mixed == pytest.approx(r["mixed_model"]["best_m"], abs=5e-5)
    assert [c["degree"] for c in r["model_comparison"]] == [2, 3, 4]
    import pandas as pd
    table = pd.read_csv(out / "summary.csv")
    assert len(table) == 8 * 9 and {"subject", "m", "mean_rt_correct", "accuracy"} <= set(table.columns)


def test_cli_errors(tmp_path, capsys):
    assert main([str(tmp_path / "none")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main([str(tmp_path)]) == 2
    assert "no usable session files" in capsys.readouterr().err
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS])
    assert main([str(tmp_path), "--format", "docx"]) == 2


def test_the_result_is_typed_and_report_json_is_its_dict(tmp_path):
    from analysis import AnalysisResult
    from analysis.result import LevelMean
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS])
    r = analyze(tmp_path, n_boot=50)
    assert isinstance(r, AnalysisResult) and all(isinstance(lv, LevelMean) for lv in r.per_level)
    assert r.quartic.best_m == pytest.approx(M0, abs=1e-4) and r.data == "human" and r.levels.missing == []
    write_report(r, tmp_path / "out", ["json"])
    assert json.loads((tmp_path / "out" / "report.json").read_text()) == json.loads(json.dumps(r.as_dict(),
                                                                                               default=float))


def test_folders_of_the_earlier_layout_are_still_read(tmp_path):
    """No beh/ folder, subject and session columns, a --speed 10 session's RTs unscaled in the file."""
    old_columns = ["subject", "session", "trial", "block", "practice", "target", "m", "distractors", "positions",
                   "target_position", "rt", "correct", "n_clicks", "clicks", "onset_time", "dropped_frames",
                   "max_frame_interval_ms", "timed_out", "click_clock", "simulated"]
    for subject in ("01", "02"):
        folder = tmp_path / f"sub-{subject}" / "ses-1"
        folder.mkdir(parents=True)
        lines = ["\t".join(old_columns)]
        trial = 0
        for m in LEVELS:
            for _ in range(3):
                trial += 1
                rt = curve(m) / 10  # run at --speed 10
                lines.append("\t".join([subject, "1", str(trial), "1", "0", "w1", f"{m:.6f}", "[]", "[]", "0",
                                        f"{rt:.6f}", "1", "1", f"[[{rt:.6f},0]]", "1.0", "0", "16.7", "0", "x-server",
                                        "0"]))
        (folder / f"sub-{subject}_ses-1_task-gaitsearch_beh.tsv").write_text("\n".join(lines) + "\n")
        (folder / f"sub-{subject}_ses-1_task-gaitsearch_beh.json").write_text(json.dumps(
            {"Speed": 10, "Status": "completed", "Design": {"Trials": [{}] * trial},
             "ProtocolSettings": {"stimuli": {"levels": LEVELS}}}))
    r = analyze(tmp_path, n_boot=50).as_dict()
    assert r["subjects"] == ["01", "02"] and r["sessions"] == 2
    assert any("earlier record layout" in n for n in r["input"]["notes"])
    assert any("RTs multiplied by 10" in n for n in r["input"]["notes"])
    assert r["quartic"]["best_m"] == pytest.approx(M0, abs=1e-3)
    assert r["per_level"][4]["mean_rt"] == pytest.approx(curve(0.0), abs=1e-4)


@pytest.mark.parametrize("extra,word", [(["--bootstrap", "0"], "--bootstrap"), (["--outlier-k", "nan"], "--outlier-k"),
                                        (["--rt-max", "inf"], "--rt-max")])
def test_analyze_refuses_settings_that_cannot_work(tmp_path, capsys, extra, word):
    write_session(tmp_path, "01", [[curve(m)] * 3 for m in LEVELS])
    assert main([str(tmp_path), *extra]) == 2
    assert word in capsys.readouterr().err and not (tmp_path / "derivatives").exists()


def test_where_each_session_was_recorded_comes_from_its_sidecar(tmp_path):
    from analysis.load import origin
    assert origin({"Online": {"ExportId": "x"}, "Runs": [{}]}) == "online"
    assert origin({"Runs": [{"Display": {"Mode": "fullscreen"}}]}) == "lab"
    assert origin({"Simulated": True}) == "simulate" and origin({"simulated": True}) == "simulate"
    assert origin({"Simulated": False}) == origin(None) == "unknown"  # a person's, but not where
    for subject in ("01", "02"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    r = analyze(tmp_path, n_boot=50).as_dict()
    assert r["input"]["origins"] == {"unknown": 2}
    assert any("2 unknown (the sidecar does not say)" in n for n in r["input"]["notes"])


def test_one_huge_integer_skips_its_file_not_the_analysis(tmp_path, capsys):
    for subject in ("01", "02"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    bad = write_session(tmp_path, "03", [[curve(m)] * 3 for m in LEVELS])
    lines = bad.read_text().split("\n")
    k = lines[0].split("\t").index("dropped_frames")
    row = lines[5].split("\t")
    row[k] = "99999999999999999999"
    lines[5] = "\t".join(row)
    bad.write_text("\n".join(lines))
    loaded = load_results(tmp_path)
    assert len(loaded.files) == 2
    assert any("line 6: column dropped_frames must be a whole number" in why for f, why in loaded.skipped)
    assert main([str(tmp_path), "--bootstrap", "50"]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_a_table_of_the_earlier_layout_without_timed_out_is_read(tmp_path):
    cols = ["subject", "session", "trial", "block", "practice", "target", "m", "distractors", "positions",
            "target_position", "rt", "correct", "n_clicks", "clicks", "onset_time", "dropped_frames"]
    folder = tmp_path / "sub-01" / "ses-1"
    folder.mkdir(parents=True)
    lines = ["\t".join(cols)] + ["\t".join(["01", "1", str(t + 1), "1", "0", "w1", f"{m:.6f}", "[]", "[]", "0",
                                            "n/a" if t == 0 else f"{curve(m):.6f}", "1", "1", "[]", "1.0", "0"])
                                 for t, m in enumerate(LEVELS * 2)]
    (folder / "sub-01_ses-1_task-gaitsearch_beh.tsv").write_text("\n".join(lines) + "\n")
    loaded = load_results(tmp_path)
    assert len(loaded.files) == 1 and not loaded.skipped
    assert loaded.trials["timed_out"].tolist()[:2] == [True, False]


def test_the_report_folder_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch, capsys):
    import errno
    for subject in ("01", "02", "03"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    assert main([str(tmp_path), "--bootstrap", "50"]) == 0
    report = tmp_path / "derivatives" / "analysis"
    before = {p.name: p.read_bytes() for p in report.iterdir()}
    import analysis.plots as figures

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(figures, "plot_accuracy", full)
    write_session(tmp_path, "04", [[curve(m)] * 3 for m in LEVELS])
    capsys.readouterr()
    assert main([str(tmp_path), "--bootstrap", "50"]) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and "(None)" not in err and "as it was" in err
    assert {p.name: p.read_bytes() for p in report.iterdir()} == before  # the old report, all of it
    assert not list(report.parent.glob(".analysis.partial-*"))
    (report / "my-notes.txt").write_text("mine")
    monkeypatch.undo()
    assert main([str(tmp_path), "--bootstrap", "50"]) == 2
    assert "holds files analyze did not write (my-notes.txt)" in capsys.readouterr().err


def test_a_fit_against_the_level_each_stimulus_achieved(tmp_path, capsys):
    """Stimuli past the walker held back by the limits (each achieved 80 % of its level past m = 0):
    RT follows the achieved level, so --level achieved finds the minimum where the curve has it and
    the nominal fit finds it stretched; rows that do not say what they achieved are named."""
    held = lambda m: m if m <= 0 else 0.8 * m
    for s in ("01", "02", "03"):
        write_session(tmp_path, s, [[curve(held(m))] * 4 for m in LEVELS], achieved=held)
    nominal = analyze(tmp_path, n_boot=200).as_dict()
    got = analyze(tmp_path, n_boot=200, level="achieved").as_dict()
    assert got["levels"]["tested"] == pytest.approx([held(m) for m in LEVELS], abs=1e-4)
    assert got["quartic"]["best_m"] == pytest.approx(M0, abs=1e-3)
    assert nominal["quartic"]["best_m"] == pytest.approx(M0 / 0.8, abs=0.05)
    assert any("achieved" in n for n in got["input"]["notes"])
    # every planned level had trials: none is missing on either scale
    assert got["levels"]["missing"] == [] and nominal["levels"]["missing"] == []
    assert (nominal["levels"]["scale"], got["levels"]["scale"]) == ("nominal", "achieved")
    table = {a["nominal"]: a for a in nominal["levels"]["achieved"]}
    assert table[4.0]["median"] == pytest.approx(3.2) and table[-2.0]["median"] == pytest.approx(-2.0)
    # the nominal fit's best m read on the achieved scale: where the achieved fit has it
    assert nominal["answer"]["other_scale"]["best_m"] == pytest.approx(got["quartic"]["best_m"], abs=0.05)
    assert main([str(tmp_path), "--level", "achieved", "--bootstrap", "50"]) == 0
    report = (tmp_path / "derivatives" / "analysis" / "report.md").read_text()
    assert "Levels are **achieved** m" in report and "| m (achieved) |" in report
    assert "Missing levels" not in report and "| nominal m | achieved m: median | range | targets |" in report
    assert main([str(tmp_path), "--bootstrap", "50"]) == 0
    report = (tmp_path / "derivatives" / "analysis" / "report.md").read_text()
    assert "Levels are **nominal** m" in report and "| m (nominal) |" in report and "(nominal m)" in report
    write_session(tmp_path, "04", [[curve(m)] * 4 for m in LEVELS])  # an earlier session: no achieved_m
    with pytest.raises(AnalysisError, match=r"sub-04/ses-1 do not say what their stimuli achieved"):
        analyze(tmp_path, n_boot=50, level="achieved")


@pytest.mark.parametrize("version", ["0.1.0", "0.2.0", "0.4.0"])
def test_tables_of_every_earlier_schema_version_are_read(tmp_path, version):
    """A table written before a column existed lacks it (frame_timing came with 0.2.0, interruptions
    with 0.4.0, achieved_m with 0.5.0): it is read with that column as n/a, never a traceback."""
    from core.trial_schema import COLUMNS
    later = [c.name for c in COLUMNS if c.added and tuple(map(int, c.added.split("."))) > tuple(map(int,
        version.split(".")))]
    for s in ("01", "02", "03"):
        tsv = write_session(tmp_path, s, [[curve(m)] * 4 for m in LEVELS])
        lines = tsv.read_text().splitlines()
        head = lines[0].split("\t")
        keep = [i for i, h in enumerate(head) if h not in later]
        tsv.write_text("\n".join("\t".join(row.split("\t")[i] for i in keep) for row in lines) + "\n")
    r = analyze(tmp_path, n_boot=100).as_dict()
    assert r["quartic"]["best_m"] == pytest.approx(M0, abs=1e-4)
    assert any(f"written before column {', '.join(later)}" in n for n in r["input"]["notes"])


def test_every_count_in_the_report_is_the_rows(tmp_path):
    """Two subjects, nine levels, known counts: at m = -4 one correct, one wrong and one timed out per
    subject (left out: too few correct trials), at m = 2 none correct (left out), elsewhere four
    correct and one wrong. Every count in report.json, report.md, summary.csv and the per-level table
    is the rows'."""
    import csv as csvmod
    plan = {m: (["c", "w", "t"] if m == -4 else ["w", "w", "w"] if m == 2 else ["c", "c", "c", "c", "w"])
            for m in LEVELS}
    for s in ("01", "02"):
        rts = [[curve(m) if k != "t" else float("nan") for k in plan[m]] for m in LEVELS]
        write_session(tmp_path, s, rts, correct=lambda m, j: plan[m][j] == "c")
    out = tmp_path / "report"
    assert main([str(tmp_path), "--out", str(out), "--bootstrap", "50"]) == 0
    r = json.loads((out / "report.json").read_text())
    per = {p["m"]: p for p in r["per_level"]}
    assert sorted(per) == LEVELS  # every level with trials, fitted or not
    for m, kinds in plan.items():
        p = per[m]
        assert (p["n_main"], p["n_correct"], p["n_wrong"], p["n_timed_out"]) == \
            (2 * len(kinds), 2 * kinds.count("c"), 2 * kinds.count("w"), 2 * kinds.count("t"))
        assert p["fitted"] == (m not in (-4.0, 2.0))
    assert {d["m"] for d in r["levels"]["dropped"]} == {-4.0, 2.0} and r["levels"]["missing"] == []
    assert {d["m"]: d["correct_trials"] for d in r["levels"]["dropped"]} == {-4.0: 2, 2.0: 0}
    correct = sum(2 * k.count("c") for k in plan.values())
    cl = r["cleaning"]
    assert cl["main_trials"] == sum(2 * len(k) for k in plan.values())
    assert cl["counts"]["no_rt"] == 2 and cl["correct_rt_trials"] == correct
    assert cl["fitted_correct_rt_trials"] == correct - 2
    rows = list(csvmod.DictReader(open(out / "summary.csv")))
    for row in rows:
        kinds = plan[float(row["m"])]
        assert int(row["n_trials"]) == len(kinds) and int(row["n_correct_rt"]) == kinds.count("c")
        assert (row["mean_rt_correct"] != "") == ("c" in kinds)
    md = (out / "report.md").read_text()
    assert f"of which correct: {correct} ({correct - 2} on the fitted levels)" in md
    assert "Level m = -4.0 left out of the fit" in md and "Level m = 2.0 left out of the fit" in md
    assert "| 2.0 | n/a | n/a | 0 | 0 |" in md and "0 / 6 / 0 | no (left out, above) |" in md
