"""The adaptive design run by run_session and simulate (issue 47): the protocol's keys, the planned
trials, each level chosen from the rows before it (live, resumed and simulated alike), analyze on
adaptive and mixed folders, and simulate power through analyze's fit of them."""
import json
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest

from experiment.design import session_design
from stimuli import ProtocolError, load_protocol

from ..analysis.sessions import LEVELS as PAPER_LEVELS
from ..analysis.sessions import curve, write_session
from ..conftest import ROOT, killed_after
from .conftest import chosen_as_recorded, session_tsv, table_rows


@pytest.mark.parametrize("text, words", [
    ('[design]\ntrials = 40\n', "design.trials is a setting of the adaptive design"),
    ('[design]\nkind = "adaptive"\nrepetitions = 2\n', "design.repetitions is the fixed design's"),
    ('[design]\nkind = "adaptive"\nfixed_levels = [-4, 0, 2.5]\n', "design.fixed_levels [2.5] are not among"),
    ('[design]\nkind = "sometimes"\n', "design.kind"),
])
def test_the_protocol_keys_of_each_design(tmp_path, text, words):
    base = '[study]\nname = "x"\n[stimuli]\nlevels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]\n'
    (tmp_path / "p.toml").write_text(base + text)
    with pytest.raises(ProtocolError, match="p.toml") as info:
        load_protocol(tmp_path / "p.toml")
    assert words in str(info.value)


def test_planned_trials_leave_the_levels_to_the_session(adaptive_set):
    proto, stim = adaptive_set
    protocol = load_protocol(proto)
    seed, trials = session_design(protocol, stim, "01", "1")
    main = [t for t in trials if not t.practice]
    assert len(main) == 24 and all(t.m is None and t.achieved_m is None for t in main)
    counts = Counter(t.target for t in main)
    assert set(counts) == set(stim.targets) and max(counts.values()) - min(counts.values()) <= 1
    assert all(t.m in protocol.design.fixed_levels for t in trials if t.practice)
    assert session_design(protocol, stim, "01", "1") == (seed, trials)


def test_run_session_chooses_each_level_from_the_rows_before_it(adaptive_set, tmp_path):
    proto, stim = adaptive_set
    protocol = load_protocol(proto)
    done = subprocess.run([sys.executable, "-m", "experiment.run_session_cli", "--subject", "01", "--protocol", proto,
                           "--stimuli", stim.path, "--results", tmp_path, "--offscreen", "--autopilot", "--speed",
                           "50"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    tsv = session_tsv(tmp_path, "01")
    rows = table_rows(tsv)
    main = [r for r in rows if r["practice"] == "0"]
    assert [r["level_rule"] for r in rows if r["practice"] == "1"] == ["n/a"]
    assert sorted(float(r["m"]) for r in main[:9]) == sorted(protocol.design.fixed_levels)
    assert {r["level_rule"] for r in main[:9]} == {"burn_in"} and "adaptive" in {r["level_rule"] for r in main}
    achieved = {(e["walker"], float(e["m"])): e["achieved"]["m"] for e in stim.manifest["stimuli"] if e.get("m")
                is not None}
    assert all(float(r["achieved_m"]) == pytest.approx(achieved[(r["target"], float(r["m"]))], abs=1e-6) for r in main)
    chosen_as_recorded(tsv, protocol)
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Design"]["Kind"] == "adaptive" and meta["Design"]["Adaptive"]["Version"] == 1
    assert meta["Design"]["Adaptive"]["Settings"]["levels"] == sorted(float(m) for m in protocol.stimuli.levels)
    analysed = subprocess.run([sys.executable, "-m", "analysis.analyze_cli", str(tmp_path), "--out",
                               str(tmp_path / "report")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert analysed.returncode == 0, analysed.stderr
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert report["method"] == "subject curves" and report["per_subject"][0]["subject"] == "01"
    assert "not directly comparable with the paper's m = 0.821898" in (tmp_path / "report" / "report.md").read_text()


def test_a_killed_session_resumed_chooses_as_it_would_have(adaptive_set, tmp_path):
    proto, stim = adaptive_set
    args = [sys.executable, "-m", "experiment.run_session_cli", "--subject", "02", "--protocol", str(proto),
            "--stimuli", str(stim.path), "--results", str(tmp_path), "--offscreen", "--autopilot"]
    tsv = session_tsv(tmp_path, "02")
    killed_after(args + ["--speed", "4"], tsv, 13, wait_s=180)
    before = table_rows(tsv)
    assert 13 <= len(before) < 25
    resumed = subprocess.run(args + ["--speed", "50", "--resume"], cwd=ROOT, capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    rows = table_rows(tsv)
    assert rows[:len(before)] == before and len(rows) == 25
    chosen_as_recorded(tsv, load_protocol(proto))


def test_simulate_chooses_as_run_session_does(adaptive_set, tmp_path):
    from analysis import analyze
    from simulation.simulate_cli import main
    proto, stim = adaptive_set
    assert main(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "2", "--out", str(tmp_path)]) == 0
    for subject in ("sim01", "sim02"):
        chosen_as_recorded(session_tsv(tmp_path, subject), load_protocol(proto))
    for subject in ("f01", "f02"):  # two sessions of the fixed design beside them
        write_session(tmp_path, subject, [curve(m) + 0.05 * np.arange(4) for m in PAPER_LEVELS], simulated=True)
    mixed = analyze(tmp_path, include_simulated=True, n_boot=100)
    assert mixed.method == "subject curves" and mixed.sessions == 4
    assert "2 sessions of the adaptive design and 2 of the fixed design" in " ".join(mixed.input.notes)
    # power through analyze's own fit of adaptive sessions (the subjects' own curves)
    assert main(["power", "--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "6", "--reps", "2",
                 "--truth-subjects", "6", "--bootstrap", "50", "--jobs", "1", "--out", str(tmp_path / "power")]) == 0
    power = (tmp_path / "power" / "power.csv").read_text().splitlines()
    assert power[0].startswith("subjects,reps,studies_without_a_test") and power[1].startswith("6,2,")
