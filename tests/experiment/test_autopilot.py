"""--autopilot is a model observer at the controls: the recorded answers are the observer's."""
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from experiment.design import TrialSpec
from observers import ModelParticipant, ObserverParams
from stimuli import load_protocol

from ..conftest import FAST, ROOT

OBSERVERS = ("template", "norm")


@pytest.fixture(scope="module")
def sessions(demo_set, tmp_path_factory):
    """{observer: (results folder, stdout, stderr, exit code)}: one run_session --autopilot session
    of the demo for each model observer, started at once (each sleeps through its holds)."""
    runs = {}
    for observer in OBSERVERS:
        results = tmp_path_factory.mktemp(observer)
        cmd = [sys.executable, "-m", "experiment.run_session_cli", "--subject", "11", "--protocol",
               str(ROOT / "protocols" / "demo.toml"), "--stimuli", str(demo_set.path), "--results", str(results),
               "--offscreen", "--autopilot", "--observer", observer, "--speed", str(float(FAST))]
        runs[observer] = results, subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                   text=True)
    return {observer: (results, *proc.communicate(timeout=300), proc.returncode)
            for observer, (results, proc) in runs.items()}


@pytest.mark.parametrize("observer", OBSERVERS)
def test_the_recorded_clicks_are_the_model_observers(sessions, demo_set, observer):
    speed = float(FAST)
    tmp_path, stdout, stderr, code = sessions[observer]
    assert code == 0, stderr
    assert f"answered by the {observer} model observer" in stdout
    tsv = tmp_path / "sub-11" / "ses-1" / "beh" / "sub-11_ses-1_task-gaitsearch_beh.tsv"
    meta = json.loads(tsv.with_suffix(".json").read_text())
    assert meta["Observer"]["observer"] == observer
    # replay the observer with the recorded parameters and seed, one search display at a time
    participant = ModelParticipant.create(demo_set, load_protocol(ROOT / "protocols" / "demo.toml"),
                                          ObserverParams(**meta["Observer"]))
    rng = np.random.default_rng(meta["ObserverSeed"])
    rows = pd.read_csv(tsv, sep="\t")
    specs = [TrialSpec.from_dict(t) for t in meta["Design"]["Trials"]]
    assert len(rows) == len(specs)
    for spec, (_, row) in zip(specs, rows.iterrows()):
        want = participant.answer([spec], rng)
        clicks = json.loads(row["clicks"])
        assert [c[1] for c in clicks] == [int(x) for x in want["order"][0, :want["n_clicks"][0]]]
        # stored in the protocol's time: the measured interval times --speed, in every row
        assert row["speed"] == speed and row["rt"] == pytest.approx(float(want["rt"][0]), abs=1e-4)
        assert clicks[-1][0] == pytest.approx(float(want["rt"][0]), abs=1e-4)
        assert bool(row["correct"]) == bool(want["correct"][0]) and row["click_clock"] == "scheduled"
