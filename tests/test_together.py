"""Two things at once, interruptions and a lab's own edits (issue 18): every command started really
at once behind a barrier, every signal sent for real. (Cross-package, beside test_faults.py.)"""
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiment.participants import add_participant, participants
from experiment.records import finished_trials
from simulation.simulate_cli import main as simulate_main

from .conftest import ROOT
from .test_faults import _session, _tsv

BARRIER = """
import os, runpy, sys, time
go = sys.argv[1]
open(f"{go}.ready-{os.getpid()}", "w").close()
while not os.path.exists(go):
    time.sleep(0.0005)
sys.argv = sys.argv[2:]
if sys.argv[0].endswith(".py"):
    runpy.run_path(sys.argv[0], run_name="__main__")
else:
    runpy.run_module(sys.argv[0], run_name="__main__")
"""


def together(tmp_path, *commands):
    """Start `python -m <module> args` (or `python <script.py> args`) for each command, all waiting on
    one file, and create it once every one says it waits: the processes begin within a millisecond of
    each other. Returns their (returncode, stdout, stderr)."""
    go = tmp_path / f"go-{time.time_ns()}"
    procs = [subprocess.Popen([sys.executable, "-c", BARRIER, str(go), *cmd], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for cmd in commands]
    _wait_for(lambda: len(list(tmp_path.glob(f"{go.name}.ready-*"))) == len(procs))
    go.write_text("")
    return [(p.wait(timeout=600), p.stdout.read(), p.stderr.read()) for p in procs]


def test_two_sessions_of_one_subject_started_at_once(small, tmp_path):
    proto, stim = small
    results = tmp_path / "r"
    cmd = ["experiment.run_session_cli", *_session(proto, stim, results)]
    outcomes = together(tmp_path, cmd, cmd)
    codes = sorted(c for c, _, _ in outcomes)
    refused = [err for c, _, err in outcomes if c == 2]
    assert codes == [0, 2], outcomes
    assert "is being written by process" in refused[0] and "Traceback" not in refused[0]
    tsv = _tsv(results)
    plan = json.loads(tsv.with_suffix(".json").read_text())["Design"]["Trials"]
    assert finished_trials(tsv) == list(range(1, len(plan) + 1))  # every trial once


def test_two_resumes_of_one_session_started_at_once(small, tmp_path):
    proto, stim = small
    results = tmp_path / "r"
    cmd = ["experiment.run_session_cli", *_session(proto, stim, results, speed=8)]  # slow enough to stop mid-session
    first = subprocess.Popen([sys.executable, "-m", *cmd], cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    tsv = _tsv(results)
    _wait_for(lambda: tsv.exists() and len(finished_trials(tsv)) >= 2)
    first.send_signal(signal.SIGINT)
    first.wait(timeout=60)
    plan = json.loads(tsv.with_suffix(".json").read_text())["Design"]["Trials"]
    assert first.returncode == 130 and len(finished_trials(tsv)) < len(plan)  # stopped, so there is something to resume
    resume = ["experiment.run_session_cli", *_session(proto, stim, results, "--resume")]
    outcomes = together(tmp_path, resume, resume)
    assert sorted(c for c, _, _ in outcomes) == [0, 2], outcomes
    assert finished_trials(tsv) == list(range(1, len(plan) + 1))  # every trial once


ADD_MANY = """
import sys
from experiment.records import add_participant
for k in range(100):
    add_participant(sys.argv[1], f"{sys.argv[2]}{k:03d}", False)
"""


def test_participants_added_by_two_processes_at_once_keep_every_row_and_column(tmp_path):
    results = tmp_path / "r"
    results.mkdir()
    (results / "participants.tsv").write_text("participant_id\tage\tsex\thandedness\nsub-05\t23\tF\tR\n")
    (results / "participants.json").write_text(json.dumps({"age": {"Description": "age", "Units": "year"}}))
    script = tmp_path / "add.py"
    script.write_text(ADD_MANY)
    outcomes = together(tmp_path, *([str(script), str(results), who] for who in ("a", "b")))
    assert [c for c, _, _ in outcomes] == [0, 0], outcomes
    rows = participants(results)
    assert len(rows) == 201  # sub-05 and 2 x 100
    text = (results / "participants.tsv").read_text()
    assert text.splitlines()[0] == "participant_id\tage\tsex\thandedness\tsimulated"
    assert "sub-05\t23\tF\tR\t" in text
    described = json.loads((results / "participants.json").read_text())
    assert described["age"]["Units"] == "year" and "simulated" in described
    assert not list(results.glob(".participants.tsv.tmp*"))


def test_a_labs_participant_columns_survive_every_writer(small, tmp_path):
    proto, stim = small
    results = tmp_path / "r"
    results.mkdir()
    (results / "participants.tsv").write_text("participant_id\tage\tsex\thandedness\nsub-05\t23\tF\tR\n")
    from experiment.run_session_cli import main as session_main
    assert session_main(_session(proto, stim, results)) == 0
    assert simulate_main(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "2",
                          "--out", str(results)]) == 0
    lines = (results / "participants.tsv").read_text().splitlines()
    assert lines[0] == "participant_id\tage\tsex\thandedness\tsimulated"
    assert lines[1] == "sub-05\t23\tF\tR\tn/a"
    assert {line.split("\t")[0] for line in lines[1:]} == {"sub-05", "sub-01", "sub-sim01", "sub-sim02"}


def _person(results: Path, stim, proto, label="sim01"):
    """A person's session under a label like the simulated ones (as import_online would write it)."""
    from experiment.run_session_cli import main as session_main
    args = _session(proto, stim, results)
    args[args.index("--subject") + 1] = label
    assert session_main(args) == 0
    tsv = _tsv(results, label)
    meta = json.loads(tsv.with_suffix(".json").read_text())
    meta["Simulated"] = False
    tsv.with_suffix(".json").write_text(json.dumps(meta))
    _say_simulated(tsv, "0")
    add_participant(results, label, False)
    return tsv


def _say_simulated(tsv: Path, value: str) -> None:
    """Every row's `simulated` cell set to value, as a hand edit would."""
    lines = tsv.read_text().split("\n")
    k = lines[0].split("\t").index("simulated")
    rows = [line.split("\t") for line in lines[1:-1]]
    tsv.write_text("\n".join([lines[0]] + ["\t".join(r[:k] + [value] + r[k + 1:]) for r in rows]) + "\n")


def test_simulate_force_never_touches_a_persons_session(small, tmp_path, capsys):
    proto, stim = small
    results = tmp_path / "r"
    tsv = _person(results, stim, proto)
    before = {p: p.read_bytes() for p in tsv.parent.iterdir()}
    rc = simulate_main(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "2", "--out", str(results),
                        "--force"])
    err = capsys.readouterr().err
    assert rc == 2 and "is a person's session" in err
    assert {p: p.read_bytes() for p in tsv.parent.iterdir()} == before
    assert participants(results)["sub-sim01"] == "0"
    # records that disagree (the sidecar says a person, the table a model observer) are refused too
    _say_simulated(tsv, "1")
    assert simulate_main(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "1", "--out",
                          str(results), "--force"]) == 2
    assert "do not agree" in capsys.readouterr().err and tsv.exists()


def test_two_simulate_force_runs_into_one_folder_at_once(small, tmp_path):
    proto, stim = small
    out = tmp_path / "sim"
    cmd = ["simulation.simulate_cli", "--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "20",
           "--out", str(out),
           "--force"]
    outcomes = together(tmp_path, cmd + ["--seed", "1"], cmd + ["--seed", "2"])
    assert [c for c, _, _ in outcomes] == [0, 0], outcomes
    from analysis.load import load_results
    loaded = load_results(out)
    assert len(loaded.files) == 20 and not loaded.skipped
    seeds = {json.loads(Path(f).with_suffix(".json").read_text())["ObserverSeed"] for f in loaded.files}
    assert len(seeds) == 1  # all from the run that went second, none left over from the first


def test_analyze_names_a_sidecar_whose_table_is_gone(small, tmp_path):
    proto, stim = small
    out = tmp_path / "sim"
    assert simulate_main(["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "3", "--out",
                          str(out)]) == 0
    _tsv(out, "sim02").unlink()
    from analysis.load import load_results
    loaded = load_results(out)
    assert len(loaded.files) == 2
    assert any("sub-sim02" in f and "without its trial table" in why for f, why in loaded.skipped)


def _wait_for(pred, timeout=60):
    end = time.time() + timeout
    while time.time() < end and not pred():
        time.sleep(0.01)
    assert pred()


@pytest.mark.parametrize("sig,word", [(signal.SIGINT, "interrupted (Ctrl-C)"), (signal.SIGTERM,
                                                                                "terminated (SIGTERM)")])
def test_a_session_stopped_by_a_signal_says_so_in_one_line_and_is_marked_aborted(small, tmp_path, sig, word):
    proto, stim = small
    results = tmp_path / "r"
    cmd = [sys.executable, "-m", "experiment.run_session_cli", *_session(proto, stim, results,
                                                                         speed=6)]  # signalled mid-session
    # started as a script's background job is: with SIGINT ignored, which Python would keep
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    tsv = _tsv(results)
    _wait_for(lambda: tsv.exists() and len(finished_trials(tsv)) >= 1)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    err = proc.stderr.read()
    assert "Traceback" not in err and word in err, err
    assert proc.returncode == (130 if sig == signal.SIGINT else 143)
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Status"] == "aborted" and meta["EndTime"] and meta["Runs"][-1]["Status"].startswith("aborted")
    assert "--resume" in err
    assert not list(results.rglob(".*.tmp-*"))


def test_exaggerate_stopped_by_sigterm_leaves_no_temporary_files(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "synthesis.exaggerate_cli", "--m", "-4", "-2", "0", "2", "4", "8",
                             "12",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: out.exists() and len(list(out.glob("*.bvh"))) >= 3)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    err = proc.stderr.read()
    assert proc.returncode == 143 and "terminated (SIGTERM)" in err and "Traceback" not in err, err
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    from synthesis import read_bvh
    for p in out.glob("*.bvh"):
        read_bvh(p)  # each one whole
