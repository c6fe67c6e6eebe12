"""The adaptive design run by run_session and simulate (issue 47): the protocol's keys, the planned
trials, each level chosen from the rows before it (live, resumed and simulated alike), and the
commands that do not take it yet saying so."""
import json
import os
import subprocess
import sys
from collections import Counter

import pytest

from experiment.adaptive import choose
from experiment.design import adaptive_settings, session_design
from experiment.records import recorded_levels
from stimuli import ProtocolError, load_protocol

from ..conftest import ROOT, killed_after

LEVELS = "[-4, -3, -2, -1.5, -1, -0.5, 0, 0.5, 1, 1.5, 2, 3, 4]"
ADAPTIVE = (ROOT / "protocols" / "demo.toml").read_text() \
    .replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", f"levels = {LEVELS}").replace("targets = 3", "targets = 2") \
    .replace("repetitions = 2\n", 'kind = "adaptive"\ntrials = 24\n') \
    .replace("practice_trials = 2", "practice_trials = 1")


@pytest.fixture(scope="module")
def adaptive_set(shared_dir, demo_walks):
    """The demo walkers at 13 levels, two targets, an adaptive design of 24 main trials: (protocol path, set)."""
    from stimuli import build_set
    folder = shared_dir / "adaptive"
    folder.mkdir(exist_ok=True)
    proto = folder / "adaptive.toml"
    part = folder / f".adaptive.toml.{os.getpid()}"
    part.write_text(ADAPTIVE)
    os.replace(part, proto)
    stim, _ = build_set(load_protocol(proto), demo_walks, folder / "set", progress=False)
    return proto, stim


def _tsv(results, subject):
    return results / f"sub-{subject}" / "ses-1" / "beh" / f"sub-{subject}_ses-1_task-gaitsearch_beh.tsv"


def _rows(tsv):
    lines = tsv.read_text().splitlines()
    return [dict(zip(lines[0].split("\t"), line.split("\t"))) for line in lines[1:]]


def _chosen_as_recorded(tsv, protocol):
    """Each main trial's level and rule chosen again from the rows before it and the sidecar's seed."""
    meta = json.loads(tsv.with_suffix(".json").read_text())
    settings, seed = adaptive_settings(protocol), meta["Design"]["Adaptive"]["Seed"]
    history = recorded_levels(tsv)
    main = [r for r in _rows(tsv) if r["practice"] == "0"]
    assert len(main) == len(history)
    for k, row in enumerate(main):
        again = choose(history[:k], seed, settings)
        assert (again.m, again.rule) == (float(row["m"]), row["level_rule"]), k
        assert f"{again.lowest_median:.6f}" == row["lowest_median"], k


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
    tsv = _tsv(tmp_path, "01")
    rows = _rows(tsv)
    main = [r for r in rows if r["practice"] == "0"]
    assert [r["level_rule"] for r in rows if r["practice"] == "1"] == ["n/a"]
    assert sorted(float(r["m"]) for r in main[:9]) == sorted(protocol.design.fixed_levels)
    assert {r["level_rule"] for r in main[:9]} == {"burn_in"} and "adaptive" in {r["level_rule"] for r in main}
    achieved = {(e["walker"], float(e["m"])): e["achieved"]["m"] for e in stim.manifest["stimuli"] if e.get("m")
                is not None}
    assert all(float(r["achieved_m"]) == pytest.approx(achieved[(r["target"], float(r["m"]))], abs=1e-6) for r in main)
    _chosen_as_recorded(tsv, protocol)
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Design"]["Kind"] == "adaptive" and meta["Design"]["Adaptive"]["Version"] == 1
    assert meta["Design"]["Adaptive"]["Settings"]["levels"] == sorted(float(m) for m in protocol.stimuli.levels)
    refused = subprocess.run([sys.executable, "-m", "analysis.analyze_cli", str(tmp_path)], cwd=ROOT,
                             capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "1 sessions ran the adaptive design (sub-01/ses-1)" in refused.stderr


def test_a_killed_session_resumed_chooses_as_it_would_have(adaptive_set, tmp_path):
    proto, stim = adaptive_set
    args = [sys.executable, "-m", "experiment.run_session_cli", "--subject", "02", "--protocol", str(proto),
            "--stimuli", str(stim.path), "--results", str(tmp_path), "--offscreen", "--autopilot"]
    tsv = _tsv(tmp_path, "02")
    killed_after(args + ["--speed", "4"], tsv, 13, wait_s=180)
    before = _rows(tsv)
    assert 13 <= len(before) < 25
    resumed = subprocess.run(args + ["--speed", "50", "--resume"], cwd=ROOT, capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    rows = _rows(tsv)
    assert rows[:len(before)] == before and len(rows) == 25
    _chosen_as_recorded(tsv, load_protocol(proto))


def test_simulate_chooses_as_run_session_does(adaptive_set, tmp_path):
    from simulation.simulate_cli import main
    proto, stim = adaptive_set
    assert main(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "2", "--out", str(tmp_path)]) == 0
    for subject in ("sim01", "sim02"):
        _chosen_as_recorded(_tsv(tmp_path, subject), load_protocol(proto))
    assert main(["power", "--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "2", "--reps", "2",
                 "--out", str(tmp_path / "power")]) == 2


def test_export_online_says_the_page_does_not_run_it_yet(adaptive_set, tmp_path, capsys):
    from experiment.online.export import main
    proto, stim = adaptive_set
    assert main(["--protocol", str(proto), "--stimuli", str(stim.path), "--out", str(tmp_path / "export"),
                 "--subjects", "01"]) == 2
    assert "the adaptive design runs in the lab (run_session)" in capsys.readouterr().err
