"""run_session --autopilot records sessions; analyze reads them unchanged."""
import json
import subprocess
import sys

from analysis.analyze_cli import main

from ..conftest import FAST, ROOT


def test_analyze_sessions_recorded_by_run_session(demo_set, tmp_path):
    results = tmp_path / "results"
    runs = [subprocess.Popen([sys.executable, "-m", "experiment.run_session_cli", "--subject", subject, "--protocol",
                              str(ROOT / "protocols" / "demo.toml"), "--stimuli", str(demo_set.path), "--results",
                              str(results), "--offscreen", "--autopilot", "--speed", str(FAST)],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for subject in ("01", "02")]  # two sessions at once, as two lab machines would write one folder
    for run in runs:
        _, err = run.communicate(timeout=300)
        assert run.returncode == 0, err
    assert main([str(results), "--bootstrap", "300"]) == 0
    report = json.loads((results / "derivatives" / "analysis" / "report.json").read_text())
    assert report["sessions"] == 2 and report["simulated_sessions"] == 2
    # every planned level is fitted or left out by the stated rule (too few correct trials), with its count
    levels = report["levels"]
    dropped = {d["m"]: d for d in levels["dropped"]}
    assert sorted(levels["tested"] + list(dropped)) == [float(m) for m in range(-4, 5)] and levels["missing"] == []
    assert all(d["correct_trials"] < 3 for d in dropped.values()) and len(levels["tested"]) >= 6
    assert report["quartic"]["degree"] == 4
    assert report["cleaning"]["main_trials"] == 2 * 54 and not report["input"]["skipped"]
    assert (results / "derivatives" / "analysis" / "fig7_rt_by_level.png").exists()
    # RTs back in real time: at least the observer's non-decision time (0.45 s) plus its decision
    # times; left at --speed FAST they would be 1/FAST of that
    rts = [p["mean_rt"] for p in report["per_level"] if p["n_correct"] and p["mean_rt"] is not None]
    assert rts and all(0.45 < rt < 10 for rt in rts)
    assert all(p["mean_rt"] is None for p in report["per_level"] if not p["n_correct"])
    assert any(f"--speed {FAST}" in n for n in report["input"]["notes"])
