"""Fault injection across the commands: read-only and full file systems, SIGKILL at random moments.

After each fault the data that was on disk is intact, the command says what happened in one line
(no traceback), and the next run resumes or says exactly why not. (Cross-package, so here rather
than under one package's folder; the faults themselves are in tests/faults.py.)
"""
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import pytest

from analysis.analyze_cli import main as analyze_main
from experiment.records import finished_trials
from experiment.run_session_cli import main as session_main
from simulation.simulate_cli import main as simulate_main
from stimuli.build_cli import main as build_main

from .conftest import FAST, ROOT, SMALL
from .faults import FullDisk, read_only


def _session(proto, stim, results, *extra, speed: float = FAST):
    return ["--subject", "01", "--protocol", str(proto), "--stimuli", str(stim.path), "--results", str(results),
            "--offscreen", "--autopilot", "--speed", f"{speed:g}", *extra]


def _tsv(results, subject="01"):
    return results / f"sub-{subject}" / "ses-1" / "beh" / f"sub-{subject}_ses-1_task-gaitsearch_beh.tsv"


def _no_traceback(err: str) -> None:
    assert "Traceback" not in err and err.strip().startswith("error:"), err


def test_run_session_into_a_read_only_results_folder(small, tmp_path, monkeypatch, capsys):
    proto, stim = small
    results = tmp_path / "results"
    results.mkdir()
    read_only(monkeypatch, results)
    assert session_main(_session(proto, stim, results)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "Read-only file system" in err and str(results) in err


def test_a_full_disk_mid_session_keeps_every_finished_trial_and_resume_completes(small, tmp_path, monkeypatch, capsys):
    proto, stim = small
    results = tmp_path / "results"
    tsv = _tsv(results)
    header = len("\t".join(__import__("core.trial_schema", fromlist=["NAMES"]).NAMES)) + 1
    disk = FullDisk(monkeypatch, results, budget=header + 2 * 300 + 120)  # rows are ~250-330 bytes
    code = session_main(_session(proto, stim, results))
    out, err = capsys.readouterr()
    assert code == 1 and "No space left on device" in err and "--resume" in err and "Traceback" not in err
    done = finished_trials(tsv)
    assert 1 <= len(done) <= 3 and tsv.read_bytes().endswith(b"\n")  # whole rows only, the cut one removed
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Status"] == "aborted" and meta["TrialsFinished"] == len(done)
    before = tsv.read_bytes()
    disk.free()
    assert session_main(_session(proto, stim, results, "--resume")) == 0
    assert tsv.read_bytes().startswith(before)  # nothing recorded was changed
    assert finished_trials(tsv) == list(range(1, len(meta["Design"]["Trials"]) + 1))


def test_a_full_disk_at_the_session_start_names_the_table_and_leaves_nothing_that_says_it_ran(small, tmp_path,
                                                                                                monkeypatch, capsys):
    """Issue 30 (6): the table's header cannot be written: the message names the table, and no sidecar
    saying running, no table, no participants.tsv row stay behind; with space, the session runs."""
    proto, stim = small
    results = tmp_path / "results"
    tsv = _tsv(results)
    disk = FullDisk(monkeypatch, results, budget=0)  # the table is the first file written with os.write
    assert session_main(_session(proto, stim, results)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert f"cannot write {tsv}" in err and "No space left on device" in err and "nothing was run" in err
    assert not tsv.exists() and not tsv.with_suffix(".json").exists() and not (results / "sub-01").exists()
    participants = results / "participants.tsv"
    assert not participants.exists() or "sub-01" not in participants.read_text()
    disk.free()
    assert session_main(_session(proto, stim, results)) == 0  # nothing in the way: not "exists, pass --resume"
    assert "sub-01" in participants.read_text()


def test_a_session_whose_last_write_fails_exits_non_zero_and_resume_puts_its_sidecar_right(small, tmp_path,
                                                                                          monkeypatch, capsys):
    """Issue 30 (6): every trial recorded, the sidecar's last write fails (a full disk): exit 1 and
    the sidecar named; --resume then writes its end (completed) and changes nothing else; a second
    --resume changes nothing."""
    import errno

    import experiment.run_session_cli as cli
    proto, stim = small
    results = tmp_path / "results"
    tsv = _tsv(results)
    real, calls = cli.write_json, []

    def full_at_the_end(path, data):
        calls.append(path)
        if len(calls) > 1 and data.get("Status") != "running":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(path, data)
    with monkeypatch.context() as mp:
        mp.setattr(cli, "write_json", full_at_the_end)
        assert session_main(_session(proto, stim, results)) == 1
    out, err = capsys.readouterr()
    assert "the sidecar could not be updated" in err and str(tsv.with_suffix(".json")) in err and "Traceback" not in err
    assert "its sidecar still says running" in out
    meta = json.loads(tsv.with_suffix(".json").read_text())
    rows = tsv.read_bytes()
    assert meta["Status"] == "running" and len(finished_trials(tsv)) == len(meta["Design"]["Trials"])
    assert session_main(_session(proto, stim, results, "--resume")) == 0
    assert "now says completed" in capsys.readouterr().out
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Status"] == "completed" and meta["TrialsFinished"] == len(meta["Design"]["Trials"])
    assert meta["Runs"][-1]["Status"] == "completed" and len(meta["Runs"]) == 1 and tsv.read_bytes() == rows
    before = tsv.with_suffix(".json").read_bytes()
    assert session_main(_session(proto, stim, results, "--resume")) == 2
    assert "nothing was changed" in capsys.readouterr().err and tsv.with_suffix(".json").read_bytes() == before


def test_build_stimuli_into_a_read_only_folder_changes_nothing(small, tmp_path, monkeypatch, capsys):
    proto, _ = small
    out = tmp_path / "sets" / "x"
    out.parent.mkdir()
    read_only(monkeypatch, out.parent)
    assert build_main(["--protocol", str(proto), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "Read-only file system" in err and not out.exists()


def test_simulate_on_a_read_only_or_full_disk(small, tmp_path, monkeypatch, capsys):
    proto, stim = small
    args = ["--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "3", "--out"]
    with monkeypatch.context() as mp:
        read_only(mp, tmp_path / "ro")
        assert simulate_main(args + [str(tmp_path / "ro")]) == 2
        _no_traceback(capsys.readouterr().err)
    with monkeypatch.context() as mp:
        FullDisk(mp, tmp_path / "full", budget=1500)
        assert simulate_main(args + [str(tmp_path / "full")]) == 2
        err = capsys.readouterr().err
        _no_traceback(err)
        assert "No space left on device" in err
    for tsv in (tmp_path / "full").rglob("*.tsv"):
        assert tsv.read_bytes().endswith(b"\n")  # no row cut short


def test_analyze_with_an_unwritable_report_folder_stops_before_computing(tmp_path, monkeypatch, capsys):
    from .analysis.sessions import LEVELS, curve, write_session
    for subject in ("01", "02"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    read_only(monkeypatch, tmp_path / "derivatives")
    import analysis.stats

    def never(*args, **kwargs):
        raise AssertionError("the resamples were drawn before the report folder was found unwritable")
    monkeypatch.setattr(analysis.stats, "resample", never)
    assert analyze_main([str(tmp_path), "--bootstrap", "5000"]) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "cannot write the report" in err and "--out" in err


def _dead_pid() -> int:
    """The process ID of a process that has exited (as a killed run's)."""
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True).stdout)


def test_a_killed_runs_leftovers_are_cleared_by_the_next_run_and_a_living_ones_kept(tmp_path, capsys):
    """Issue 30 (6): what a killed analyze left beside its report (a half-written report folder) is
    removed by the next analyze; a running process's is left alone; a folder swapped out just before
    a kill comes back where the folder is missing (core.atomic.clear_leftovers)."""
    from core.atomic import clear_leftovers

    from .analysis.sessions import LEVELS, curve, write_session
    for subject in ("01", "02"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    assert analyze_main([str(tmp_path), "--bootstrap", "200"]) == 0
    capsys.readouterr()
    report = next(p for p in (tmp_path / "derivatives").iterdir() if p.is_dir() and not p.name.startswith("."))
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])  # another analyze, running
    try:
        dead = report.parent / f".{report.name}.partial-{_dead_pid()}"
        living = report.parent / f".{report.name}.partial-{other.pid}"
        for folder in (dead, living):
            folder.mkdir()
            (folder / "report.md").write_text("half a report")
        assert analyze_main([str(tmp_path), "--bootstrap", "200"]) == 0
        assert not dead.exists() and living.exists()
    finally:
        other.kill()
        other.wait()
    # killed between swapping the old folder out and the new one in: the old one comes back, whole
    old = tmp_path / f".{report.name}-copy.old-{_dead_pid()}"
    report.rename(old)
    assert clear_leftovers(tmp_path / f"{report.name}-copy") == [] and (tmp_path / f"{report.name}-copy").is_dir()
    assert not old.exists()


def _kill_at_random(cmd, rng, until, deadline_s=120):
    """Start `cmd`, SIGKILL it at a random moment once until() is true; returns whether it was killed."""
    proc = subprocess.Popen([sys.executable, "-m", *cmd], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + deadline_s
    while time.time() < deadline and proc.poll() is None and not until():
        time.sleep(0.005)
    time.sleep(rng.uniform(0, 0.3))
    killed = proc.poll() is None
    if killed:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return killed


@pytest.mark.parametrize("round_", range(3))
def test_sigkill_of_a_session_at_random_moments_then_resume(small, tmp_path, round_):
    proto, stim = small
    rng = random.Random(round_)
    tsv = _tsv(tmp_path)
    cmd = ["experiment.run_session_cli", *_session(proto, stim, tmp_path,
                                                   speed=20)]  # slow enough that a kill comes mid-session
    _kill_at_random(cmd, rng, lambda: tsv.exists() and len(finished_trials(tsv)) >= rng.randint(0, 3))
    before = tsv.read_bytes() if tsv.exists() else b""
    resumed = subprocess.run([sys.executable, "-m", *cmd, "--resume"], cwd=ROOT, capture_output=True, text=True,
                             timeout=300)
    if not tsv.exists():  # killed before the session's files existed: there is nothing to resume, and it says so
        assert resumed.returncode == 2 and "there is no session" in resumed.stderr
        return
    assert resumed.returncode == 0, resumed.stderr
    whole = before[: before.rfind(b"\n") + 1]
    assert tsv.read_bytes().startswith(whole)
    plan = json.loads(tsv.with_suffix(".json").read_text())["Design"]["Trials"]
    assert finished_trials(tsv) == list(range(1, len(plan) + 1))


@pytest.mark.parametrize("round_", range(2))
def test_sigkill_of_simulate_then_rerun(small, tmp_path, round_):
    proto, stim = small
    rng = random.Random(10 + round_)
    out = tmp_path / "sim"
    cmd = ["simulation.simulate_cli", "--stimuli", str(stim.path), "--protocol", str(proto), "--subjects", "40",
           "--out", str(out)]
    _kill_at_random(cmd, rng, lambda: len(list(out.glob("sub-*/ses-1/beh/*.tsv"))) >= rng.randint(1, 5))
    from analysis.load import load_results
    loaded = load_results(out)
    for path in loaded.files:  # every session on disk is whole: a session is written at once, table and sidecar
        meta = json.loads(open(path[:-4] + ".json").read())
        assert len(finished_trials(path)) == len(meta["Design"]["Trials"]) and meta["Status"] == "completed"
    assert not loaded.skipped
    again = subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "pass --force" in again.stderr
    again = subprocess.run([sys.executable, "-m", *cmd, "--force"], cwd=ROOT, capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0, again.stderr
    assert len(load_results(out).files) == 40


def test_sigkill_of_analyze_leaves_the_records_and_the_next_run_works(tmp_path):
    from .analysis.sessions import LEVELS, curve, write_session
    for subject in ("01", "02", "03"):
        write_session(tmp_path, subject, [[curve(m)] * 3 for m in LEVELS])
    records = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    report = tmp_path / "derivatives" / "analysis"
    rng = random.Random(5)
    _kill_at_random(["analysis.analyze_cli", str(tmp_path), "--bootstrap", "3000"], rng,
                    lambda: report.exists(), deadline_s=60)
    assert all(p.read_bytes() == data for p, data in records.items())
    done = subprocess.run([sys.executable, "-m", "analysis.analyze_cli", str(tmp_path), "--bootstrap", "200"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads((report / "report.json").read_text())["sessions"] == 3


def test_a_read_only_folder_of_sets_is_read_when_its_set_is_up_to_date(small, demo_walks, tmp_path, monkeypatch,
                                                                        capsys):
    """run_session without --stimuli builds the protocol's set, or finds it up to date: in a read-only
    stimulus-sets/ (a shared lab drive) it reads the set without taking the build's lock."""
    from stimuli import default_set_path, load_protocol
    monkeypatch.chdir(tmp_path)
    proto = tmp_path / "small.toml"
    proto.write_text(SMALL)
    # the run's build of this protocol's set, put where run_session looks for it (a build is
    # deterministic: the copy is what a build here would write)
    shutil.copytree(small[1].path, default_set_path(load_protocol(proto), demo_walks.label))
    read_only(monkeypatch, tmp_path / "stimulus-sets")
    assert session_main(["--subject", "01", "--protocol", str(proto), "--results", str(tmp_path / "r"), "--offscreen",
                         "--autopilot", "--speed", f"{FAST:g}"]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_run_session_refuses_another_studys_results_folder(small, tmp_path, capsys):
    proto, stim = small
    results = tmp_path / "r"
    results.mkdir()
    (results / "dataset_description.json").write_text(json.dumps({"Name": "another-study", "BIDSVersion": "1.10.0"}))
    assert session_main(_session(proto, stim, results)) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "is the dataset of the study 'another-study'" in err
    assert [p.name for p in results.iterdir()] == ["dataset_description.json"]  # not even a lock file
    # simulate too (import_online: tests/experiment/test_online.py)
    assert simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1",
                          "--out", str(results)]) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "is the dataset of the study 'another-study'" in err
    assert [p.name for p in results.iterdir()] == ["dataset_description.json"]


def test_every_command_refuses_a_broken_stimulus_set_in_one_line(small, tmp_path, capsys):
    """One base error type: a set whose manifest was edited is refused by each command that loads
    it, with one line and no traceback (export_online once printed one)."""
    import shutil

    from experiment.online.export import main as export_main
    proto, stim = small
    broken = tmp_path / "broken"
    shutil.copytree(stim.path, broken)
    manifest = json.loads((broken / "manifest.json").read_text())
    manifest["display_rate"] = 30
    (broken / "manifest.json").write_text(json.dumps(manifest))
    runs = {
        "run_session": lambda: session_main(["--subject", "01", "--protocol", str(proto), "--stimuli", str(broken),
                                             "--results", str(tmp_path / "r"), "--offscreen", "--autopilot"]),
        "export_online": lambda: export_main(["--protocol", str(proto), "--stimuli", str(broken),
                                              "--out", str(tmp_path / "export")]),
        "simulate": lambda: simulate_main(["--protocol", str(proto), "--stimuli", str(broken), "--subjects", "2",
                                           "--out", str(tmp_path / "sim")]),
    }
    for name, command in runs.items():
        assert command() == 2, name
        err = capsys.readouterr().err
        _no_traceback(err)
        assert len(err.strip().splitlines()) == 1 and str(broken) in err, (name, err)


def test_every_packages_errors_are_the_one_base_error_type():
    import analysis.load
    import analysis.report
    import analysis.study
    import core.trial_schema
    import experiment.display
    import experiment.online.bidi
    import experiment.online.export
    import experiment.online.ingest
    import experiment.online.result_files
    import experiment.record_errors
    import experiment.records
    import experiment.script
    import experiment.text
    import stimuli.build
    import stimuli.protocol
    import stimuli.store
    import synthesis.bvh
    import synthesis.datasets
    import synthesis.gait_events
    import synthesis.joint_map
    import synthesis.preparation
    from core.commands import CommandError
    modules = [experiment.record_errors, experiment.online.result_files, synthesis.preparation, analysis.load,
               analysis.report, analysis.study, experiment.display, experiment.online.bidi,
               experiment.online.export, experiment.online.ingest, experiment.records, core.trial_schema,
               experiment.script, experiment.text, stimuli.build, stimuli.protocol, stimuli.store, synthesis.bvh,
               synthesis.datasets, synthesis.gait_events, synthesis.joint_map]
    errors = [v for m in modules for k, v in vars(m).items()
              if isinstance(v, type) and issubclass(v, Exception) and k.endswith("Error")
              and v.__module__ == m.__name__]
    assert len(errors) >= 20 and all(issubclass(e, CommandError) for e in errors), \
        [e.__name__ for e in errors if not issubclass(e, CommandError)]


def test_a_start_the_display_refuses_leaves_no_records(small, tmp_path):
    """A window too small for the protocol's sizes (on the 1920 px virtual screen), or no display at
    all, is refused in one line before any record is made: no folder, no participants.tsv row."""
    proto, stim = small
    results = tmp_path / "r"
    args = _session(proto, stim, results, "--size", "200x150")
    args[args.index("--offscreen")] = "--windowed"
    bare = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    res = subprocess.run([sys.executable, "-m", "experiment.run_session_cli", *args], cwd=ROOT, capture_output=True,
                         text=True,
                         timeout=120, env=bare)
    assert res.returncode == 2, res.stderr
    _no_traceback(res.stderr)
    assert res.stderr.count("\n") == 1 and "DISPLAY" in res.stderr and "nothing was recorded" in res.stderr
    assert not results.exists()
    if not os.environ.get("DISPLAY"):
        pytest.skip("the window part needs an X display (.ci/run starts Xvfb)")
    # its own process: a GLX window after this process's EGL contexts is not something Mesa survives
    res = subprocess.run([sys.executable, "-m", "experiment.run_session_cli", *args], cwd=ROOT, capture_output=True,
                         text=True,
                         timeout=120)
    assert res.returncode == 2, res.stderr
    err = res.stderr
    _no_traceback(err)
    assert "does not fit the 200x150 window" in err and "nothing was recorded" in err and not results.exists()


@pytest.mark.parametrize("command, extra, word", [
    ("run_session", ["--speed", "1e308"], "--speed must be a number from 0.1 to 1000"),
    ("run_session", ["--speed", "nan"], "--speed must be"),
    ("run_session", ["--size", "abc"], "--size"),
    ("simulate", ["--seed", "-1"], "--seed must be a whole number"),
])
def test_an_option_out_of_its_bounds_is_refused_in_one_line_before_anything_is_written(small, tmp_path, capsys,
                                                                                      command, extra, word):
    proto, stim = small
    results = tmp_path / "r"
    if command == "run_session":
        code = session_main(_session(proto, stim, results) + extra)
    else:
        code = simulate_main(["--protocol", str(proto), "--stimuli", str(stim.path), "--subjects", "1",
                              "--out", str(results), *extra])
    err = capsys.readouterr().err
    assert code == 2 and word in err and len(err.strip().splitlines()) == 1, err
    _no_traceback(err)
    assert not results.exists()


def test_resume_of_a_completed_session_changes_nothing(small, tmp_path, capsys):
    proto, stim = small
    results = tmp_path / "r"
    assert session_main(_session(proto, stim, results)) == 0
    tsv = _tsv(results)
    before = {p: p.read_bytes() for p in tsv.parent.iterdir()}
    assert session_main(_session(proto, stim, results, "--resume")) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "nothing to resume and nothing was changed" in err
    assert {p: p.read_bytes() for p in tsv.parent.iterdir()} == before


def test_a_protocol_whose_stimuli_differ_from_the_sets_is_refused_naming_the_keys(small, tmp_path, capsys):
    """A protocol edited after build_stimuli (issue 30): its [stimuli] keys must be the set's, or the
    sidecar records settings the stimuli were not built from; the run's own sections may change."""
    from experiment.online.export import main as export_main
    proto, stim = small
    edited = tmp_path / "edited.toml"
    edited.write_text(proto.read_text().replace("targets = 2", "targets = 3"))
    results = tmp_path / "r"
    runs = {
        "run_session": lambda: session_main(_session(edited, stim, results)),
        "simulate": lambda: simulate_main(["--protocol", str(edited), "--stimuli", str(stim.path), "--subjects", "1",
                                           "--out", str(results)]),
        "export_online": lambda: export_main(["--protocol", str(edited), "--stimuli", str(stim.path),
                                              "--out", str(tmp_path / "export")]),
    }
    for name, command in runs.items():
        assert command() == 2, name
        err = capsys.readouterr().err
        _no_traceback(err)
        assert "targets = 3 (the set: 2)" in err and len(err.strip().splitlines()) == 1, (name, err)
    assert not results.exists() and not (tmp_path / "export").exists()
    # the run's own settings are the run's: another language, other timing
    other = tmp_path / "other.toml"
    text = proto.read_text().replace("[display]", '[display]\nlanguage = "ja"', 1)
    other.write_text(text.replace("iti_s = 0.7", "iti_s = 0.2"))
    assert session_main(_session(other, stim, results)) == 0


def test_resume_of_an_empty_session_table_says_it_is_empty(small, tmp_path, capsys):
    proto, stim = small
    results = tmp_path / "r"
    assert session_main(_session(proto, stim, results)) == 0
    _tsv(results).write_bytes(b"")  # a disk that lost the file's blocks
    assert session_main(_session(proto, stim, results, "--resume")) == 2
    err = capsys.readouterr().err
    _no_traceback(err)
    assert "is empty (0 rows, no header)" in err and "--force" in err and "columns" not in err
