"""Escape then N in the pause after a trial carries on; it does not run (and record) the trial again."""
import json

from experiment import autopilot, run_session_cli
from experiment.records import finished_trials

from ..conftest import ROOT, SMALL


def test_escape_then_n_in_the_pause_after_a_trial_records_it_once(small, tmp_path, monkeypatch):
    protocol = tmp_path / "pause.toml"
    protocol.write_text(SMALL.replace("iti_s = 0.7", "iti_s = 30").replace("feedback = true", "feedback = false"))
    assert "iti_s = 30" in protocol.read_text() and "feedback = false" in protocol.read_text()
    original = autopilot.Autopilot.search
    pressed = []

    def search(self, spec, layout, onset):
        original(self, spec, layout, onset)
        if spec.trial == 1 and not pressed:  # once: Escape, then N, 0.1 and 0.2 s into the 1 s pause after trial 1
            clicked = max(at for at, kind, _ in self.queue if kind == "click")
            self.queue += [(clicked + 0.1, "key", ("escape",)), (clicked + 0.2, "key", ("n",))]
            pressed.append(spec.trial)

    monkeypatch.setattr(autopilot.Autopilot, "search", search)
    args = ["--subject", "13", "--protocol", str(protocol), "--stimuli", str(small[1].path), "--results", str(tmp_path),
            "--offscreen", "--autopilot", "--speed", "30"]  # each pause 1 s, the longest a protocol may ask at 30
    assert run_session_cli.main(args) == 0
    tsv = tmp_path / "sub-13" / "ses-1" / "beh" / "sub-13_ses-1_task-gaitsearch_beh.tsv"
    trials = finished_trials(tsv)
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert trials == list(range(1, len(meta["Design"]["Trials"]) + 1))  # each trial once, in order
    assert meta["Status"] == "completed"


def test_a_trial_a_run_ended_inside_is_shown_again_and_its_row_says_so(demo_set, tmp_path):
    """Escape then Y in a trial's search, then --resume: the trial is shown again from its start and
    its row counts the showing the first run ended (issue 29: interruptions 0, as if never seen)."""
    protocol = tmp_path / "again.toml"
    protocol.write_text((ROOT / "protocols" / "demo.toml").read_text()
                        .replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", "levels = [0, 4]")
                        .replace("practice_trials = 2", "practice_trials = 1"))
    schedule = tmp_path / "schedule.json"
    schedule.write_text(json.dumps([
        {"on": "screen:instructions", "after_s": 0.2, "key": "space"},
        {"on": "search", "trial": 1, "after_s": 0.3, "click": "target"},
        {"on": "screen:practice_done", "after_s": 0.2, "key": "space"},
        {"on": "search", "trial": 2, "after_s": 0.3, "key": "escape"}, {"on": "confirm", "after_s": 0.2, "key": "y"}]))
    common = ["--subject", "21", "--protocol", str(protocol), "--stimuli", str(demo_set.path), "--results",
              str(tmp_path), "--offscreen", "--speed", "20"]
    assert run_session_cli.main(common + ["--replay", str(schedule)]) == 1  # aborted
    tsv = tmp_path / "sub-21" / "ses-1" / "beh" / "sub-21_ses-1_task-gaitsearch_beh.tsv"
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert finished_trials(tsv) == [1] and meta["Runs"][0]["InProgressTrial"] == 2
    schedule.write_text(json.dumps([{"on": "screen:resumed", "after_s": 0.2, "key": "space"}]
                                   + [{"on": "search", "trial": k, "after_s": 0.3, "click": "target"}
                                      for k in range(2, 40)]))
    assert run_session_cli.main(common + ["--replay", str(schedule), "--resume"]) == 0
    rows = [dict(zip(lines[0].split("\t"), line.split("\t"))) for lines in [tsv.read_text().splitlines()]
            for line in lines[1:]]
    by_trial = {int(r["trial"]): r for r in rows}
    assert by_trial[2]["interruptions"] == "1" and by_trial[3]["interruptions"] == "0", by_trial[2]
