"""start_session: the one place that decides new, resume and force."""
import json

import pytest

from core.trial_schema import trial_row
from experiment.record_errors import RecordError
from experiment.records import StartMode, TrialLog, start_session
from stimuli import load_protocol

from ..conftest import ROOT


def _one_trial(start):
    start.begin()
    log = TrialLog(start.tsv)
    log.append(trial_row(start.trials[0], rt=1.0, correct=True, clicks=[[1.0, 0]], onset_time=0.0, speed=1.0,
                         dropped_frames=0, max_frame_interval_ms=16.7, timed_out=False, click_clock="poll",
                         frame_timing="clock", simulated=False))
    log.close()
    start.sidecar.write_text(json.dumps(start.meta))
    start.close()


def test_new_resume_force(demo_set, demo_protocol, tmp_path):
    first = start_session(tmp_path, demo_protocol, demo_set, "05", session="1")
    assert first.done == set() and first.tsv.parent.name == "beh"
    _one_trial(first)
    with pytest.raises(RecordError, match="pass --resume"):
        start_session(tmp_path, demo_protocol, demo_set, "05", session="1")
    again = start_session(tmp_path, demo_protocol, demo_set, "05", session="1", mode=StartMode(resume=True))
    assert again.done == {1} and [t.trial for t in again.trials] == [t.trial for t in first.trials]
    again.close()
    fresh = start_session(tmp_path, demo_protocol, demo_set, "05", session="1", mode=StartMode(force=True))
    assert fresh.done == set() and not list(first.tsv.parent.glob("*.bak-*"))  # nothing moved until it starts
    fresh.begin()
    assert len(list(first.tsv.parent.glob("*.bak-*"))) == 2 and not first.tsv.exists()


def test_resume_with_a_broken_sidecar_says_so_and_keeps_the_trials(demo_set, demo_protocol, tmp_path):
    start = start_session(tmp_path, demo_protocol, demo_set, "06", session="1")
    _one_trial(start)
    start.sidecar.write_text("{not json")
    with pytest.raises(RecordError, match="missing or unreadable.*the trials recorded so far are in the TSV"):
        start_session(tmp_path, demo_protocol, demo_set, "06", session="1", mode=StartMode(resume=True))
    start.sidecar.unlink()
    with pytest.raises(RecordError, match="missing or unreadable"):
        start_session(tmp_path, demo_protocol, demo_set, "06", session="1", mode=StartMode(resume=True))
    assert start.tsv.read_text().count("\n") == 2


def test_a_refused_force_moves_nothing(demo_set, demo_protocol, tmp_path):
    start = start_session(tmp_path, demo_protocol, demo_set, "07", session="1")
    _one_trial(start)
    more = tmp_path / "more.toml"
    more.write_text((ROOT / "protocols" / "demo.toml").read_text().replace(
        "levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", "levels = [-4, 0, 4, 8]"))
    with pytest.raises(RecordError, match="no stimuli at m"):
        start_session(tmp_path, load_protocol(more), demo_set, "07", session="1", mode=StartMode(force=True))
    assert start.tsv.exists() and not list(start.tsv.parent.glob("*.bak-*"))
