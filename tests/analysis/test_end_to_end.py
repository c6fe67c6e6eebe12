"""run_session --autopilot records sessions; analyze reads them unchanged."""
import json
import subprocess
import sys

from analysis.cli import main

from ..conftest import ROOT


def test_analyze_sessions_recorded_by_run_session(demo_set, tmp_path):
    results = tmp_path / "results"
    for subject in ("01", "02"):
        res = subprocess.run([sys.executable, "-m", "experiment.cli", "--subject", subject, "--protocol",
                              str(ROOT / "protocols" / "demo.toml"), "--stimuli", str(demo_set.path), "--results",
                              str(results), "--offscreen", "--autopilot", "--speed", "20"],
                             cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    # the autopilot's RTs are divided by --speed too, so the absolute lower bound is off
    assert main([str(results), "--rt-min", "0", "--bootstrap", "300"]) == 0
    report = json.loads((results / "derivatives" / "analysis" / "report.json").read_text())
    assert report["sessions"] == 2 and report["simulated_sessions"] == 2
    assert report["levels"]["tested"] == [-4.0, -2.0, 0.0, 2.0, 4.0] and report["levels"]["missing"] == []
    assert report["quartic"]["degree"] == 4
    assert report["cleaning"]["main_trials"] == 2 * 15 and not report["input"]["skipped"]
    assert (results / "derivatives" / "analysis" / "fig7_rt_by_level.png").exists()
