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
                              str(results), "--offscreen", "--autopilot", "--speed", "5"],
                             cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    assert main([str(results), "--bootstrap", "300"]) == 0
    report = json.loads((results / "derivatives" / "analysis" / "report.json").read_text())
    assert report["sessions"] == 2 and report["simulated_sessions"] == 2
    assert report["levels"]["tested"] == [-4.0, -2.0, 0.0, 2.0, 4.0] and report["levels"]["missing"] == []
    assert report["quartic"]["degree"] == 4
    assert report["cleaning"]["main_trials"] == 2 * 15 and not report["input"]["skipped"]
    assert (results / "derivatives" / "analysis" / "fig7_rt_by_level.png").exists()
    # RTs back in real time: the autopilot answers in about 0.7 s + 0.05 (m - 0.82)^2 + 0.3 s
    assert all(0.6 < p["mean_rt"] < 2.5 for p in report["per_level"])
    assert any("--speed 5" in n for n in report["input"]["notes"])
