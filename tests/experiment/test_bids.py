"""A results folder is a BIDS dataset that the official validator and pybids accept."""
import json
import shutil
import subprocess
import sys

import pytest

from core.trial_schema import NAMES, markdown_table

from ..conftest import FAST, ROOT

# warnings only the lab can clear: authors, licence, institution, the task's ontology entries; and
# HEDVersion, recommended "if HED tags are used" (none are)
LAB_ONLY = {("JSON_KEY_RECOMMENDED", "License"), ("JSON_KEY_RECOMMENDED", "HEDVersion"), ("NO_AUTHORS", "Authors"),
            ("TOO_FEW_AUTHORS", None), ("SIDECAR_KEY_RECOMMENDED", "CogAtlasID"),
            ("SIDECAR_KEY_RECOMMENDED", "CogPOID"), ("SIDECAR_KEY_RECOMMENDED", "InstitutionAddress"),
            ("SIDECAR_KEY_RECOMMENDED", "InstitutionName"), ("SIDECAR_KEY_RECOMMENDED", "InstitutionalDepartmentName")}


@pytest.fixture(scope="module")
def results(demo_set, tmp_path_factory):
    """One run_session --offscreen --autopilot session and two simulated ones in one folder."""
    out = tmp_path_factory.mktemp("bids") / "results"
    protocol = str(ROOT / "protocols" / "demo.toml")
    res = subprocess.run([sys.executable, "-m", "experiment.run_session_cli", "--subject", "01", "--protocol",
                          protocol, "--stimuli",
                          str(demo_set.path), "--results", str(out), "--offscreen", "--autopilot", "--speed",
                          str(FAST)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    res = subprocess.run([sys.executable, "-m", "simulation.simulate_cli", "--stimuli", str(demo_set.path),
                          "--protocol", protocol,
                          "--subjects", "2", "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    return out


def validate(folder):
    validator = shutil.which("bids-validator-deno") or str(ROOT / ".venv" / "bin" / "bids-validator-deno")
    res = subprocess.run([validator, str(folder), "--format", "json"], capture_output=True, text=True, timeout=300)
    report = json.loads(res.stdout)
    return report, [(i["severity"], i["code"], i.get("subCode"), i.get("location")) for i in report["issues"]["issues"]]


def test_the_official_validator_finds_no_error_and_only_lab_warnings(results):
    report, issues = validate(results)
    errors = [i for i in issues if i[0] == "error"]
    assert errors == []
    unexpected = [i for i in issues if i[0] == "warning" and (i[1], i[2]) not in LAB_ONLY]
    assert unexpected == []
    assert report["summary"]["dataTypes"] == ["beh"]
    assert sorted(report["summary"]["subjects"]) == ["01", "sim01", "sim02"]


def test_pybids_finds_every_session_with_its_entities_and_keeps_labels(results):
    bids = pytest.importorskip("bids", reason="pybids is a test dependency (pip install -e '.[test]')")
    layout = bids.BIDSLayout(results, validate=True)
    files = layout.get(suffix="beh", extension=".tsv")
    entities = sorted((f.entities["subject"], f.entities["session"], f.entities["task"]) for f in files)
    assert entities == [("01", "1", "gaitsearch"), ("sim01", "1", "gaitsearch"), ("sim02", "1", "gaitsearch")]
    assert layout.get_datatypes() == ["beh"]
    table = layout.to_df()
    assert "01" in set(table["subject"].dropna()) and all(isinstance(s, str) for s in table["subject"].dropna())
    df = files[0].get_df()
    assert list(df.columns) == list(NAMES)  # no subject or session column to clash with the entities


def test_dataset_files_participants_and_the_derivative(results):
    description = json.loads((results / "dataset_description.json").read_text())
    assert description["Name"] == "demo" and description["DatasetType"] == "raw"
    assert "code SHA-256" in description["GeneratedBy"][0]["Description"]
    assert (results / "README").read_text().strip()
    lines = (results / "participants.tsv").read_text().splitlines()
    assert lines == ["participant_id\tsimulated", "sub-01\t1", "sub-sim01\t1", "sub-sim02\t1"]
    columns = json.loads((results / "task-gaitsearch_beh.json").read_text())
    assert set(NAMES) <= set(columns) and columns["max_frame_interval_ms"]["Units"] == "ms"
    assert set(columns["click_clock"]["Levels"]) == {"x-server", "receipt", "poll", "scheduled", "browser-event",
                                                     "simulated"}
    from analysis.analyze_cli import main
    assert main([str(results), "--bootstrap", "50", "--format", "json"]) == 0
    derivative = json.loads((results / "derivatives" / "analysis" / "dataset_description.json").read_text())
    assert derivative["DatasetType"] == "derivative" and derivative["GeneratedBy"][0]["Name"].endswith("analyze")


def test_the_docs_document_every_column_from_the_schema():
    assert markdown_table() in (ROOT / "docs" / "results-folder.md").read_text()
