"""Session tables edited by hand (issue 45): blank lines are left out and named, never a lost session;
an error past a blank line names the file's own line."""
import pytest

from analysis import analyze
from analysis.load import SessionFileError, read_session

from .sessions import LEVELS, curve, write_session


def _tables(tmp_path):
    return [write_session(tmp_path, s, [[curve(m)] * 3 for m in LEVELS]) for s in ("01", "02")]


def test_blank_lines_in_a_session_table_are_left_out_and_named(tmp_path):
    first, second = _tables(tmp_path)
    lines = first.read_text().split("\n")
    first.write_text("\n".join(lines[:5] + [""] + lines[5:]) + "\n")  # one inside, one trailing
    rows, note = read_session(first)
    assert len(rows) == len(lines) - 2 and "blank lines 6, " in note
    got = analyze(tmp_path, n_boot=50).as_dict()
    assert got["sessions"] == 2 and not got["input"]["skipped"]
    assert any("blank lines" in n for n in got["input"]["notes"])


def test_an_error_past_a_blank_line_names_the_files_line(tmp_path):
    first, _ = _tables(tmp_path)
    lines = first.read_text().rstrip("\n").split("\n")
    header = lines[0].split("\t")
    row = lines[7].split("\t")
    row[header.index("correct")] = "maybe"
    lines[7] = "\t".join(row)
    first.write_text("\n".join(lines[:3] + [""] + lines[3:]) + "\n")
    with pytest.raises(SessionFileError, match="line 9"):
        read_session(first)


def test_a_level_not_in_the_design_is_named(tmp_path):
    first, _ = _tables(tmp_path)
    lines = first.read_text().rstrip("\n").split("\n")
    header = lines[0].split("\t")
    row = lines[6].split("\t")
    trial = row[header.index("trial")]
    row[header.index("m")] = "0.5"
    lines[6] = "\t".join(row)
    first.write_text("\n".join(lines) + "\n")
    notes = analyze(tmp_path, n_boot=50).as_dict()["input"]["notes"]
    said = [n for n in notes if "not in the protocol's design" in n]
    assert said and f"m = 0.5: sub-01/ses-1 trial {trial}" in said[0]


@pytest.mark.parametrize("column, value, says", [
    ("correct", "0", "correct is False but the first click on a figure was on the target"),
    ("rt", "n/a", "rt is None but timed_out is False"),
])
def test_a_row_that_contradicts_itself_is_named_by_line(tmp_path, column, value, says):
    first, _ = _tables(tmp_path)
    lines = first.read_text().rstrip("\n").split("\n")
    header = lines[0].split("\t")
    row = lines[4].split("\t")
    row[header.index(column)] = value
    lines[4] = "\t".join(row)
    first.write_text("\n".join(lines) + "\n")
    with pytest.raises(SessionFileError, match=f"line 5: {says}"):
        read_session(first)
    got = analyze(tmp_path, n_boot=50).as_dict()
    assert got["sessions"] == 1 and any("line 5" in s["reason"] for s in got["input"]["skipped"])


def test_a_sidecar_that_is_not_json_is_named_by_line(tmp_path):
    first, _ = _tables(tmp_path)
    first.with_suffix(".json").write_text('{\n  "Status": "completed",\n  "Design" {}\n}\n')
    _, note = read_session(first)
    assert f"{first.with_suffix('.json').name}:3:" in note, note


def test_practice_trials_alone_are_called_so(tmp_path):
    """Issue 44: a session stopped during its practice is no fit, and the error says why."""
    from analysis import AnalysisError
    write_session(tmp_path, "01", [], levels=LEVELS[:1], practice=3)
    with pytest.raises(AnalysisError, match=r"only practice trials \(3\)"):
        analyze(tmp_path, n_boot=50)


def test_a_session_at_chance_is_named_with_its_binomial_test_and_kept(tmp_path):
    """Issue 44: the report's data-quality section per session; a session whose first clicks find the
    target no more often than chance (1/6) is named near the top, and fitted unless excluded."""
    write_session(tmp_path, "01", [[curve(m)] * 6 for m in LEVELS])
    write_session(tmp_path, "02", [[curve(m)] * 6 for m in LEVELS], correct=lambda m, j: j == 0)  # 1 in 6
    got = analyze(tmp_path, n_boot=50).as_dict()
    quality = {q["subject"]: q for q in got["session_quality"]}
    assert not quality["01"]["at_chance"] and quality["01"]["p_above_chance"] < 1e-6
    assert quality["02"]["at_chance"] and quality["02"]["accuracy"] == pytest.approx(1 / 6, abs=1e-3)
    assert quality["02"]["chance"] == pytest.approx(1 / 6, abs=1e-3) and got["sessions"] == 2
    from analysis.report import markdown
    from analysis.study import analyze as again
    report = markdown(again(tmp_path, n_boot=50))
    assert "Sessions at chance" in report and "sub-02/ses-1 (0.17" in report
    assert "## Data quality per session" in report and "sub-02/ses-1 **at chance**" in report
