import json
import os

import numpy as np
import pandas as pd
import pytest

from analysis import analyze
from analysis.load import read_session
from core.trial_schema import NAMES
from observers import ObserverParams, load_params
from simulation.sessions import Simulator, write_sessions
from simulation.simulate_cli import main
from stimuli import load_protocol

from ..conftest import ROOT


@pytest.fixture(scope="module")
def demo_protocol_m():
    return load_protocol(ROOT / "protocols" / "demo.toml")


def accuracy_at(sim, level, subjects=6, seed=0):
    hits = []
    for k in range(subjects):
        _, specs = sim.trials(f"acc{k}")
        specs = [s for s in specs if s.m == level]
        hits.append(sim.answer(specs, np.random.default_rng(seed + k))["correct"])
    return float(np.mean(np.concatenate(hits)))


def test_sessions_have_run_sessions_format_and_analyze_reads_them(demo_set, demo_protocol_m, tmp_path):
    sim = Simulator.create(demo_set, demo_protocol_m, ObserverParams())
    files = write_sessions(sim, 4, seed=1, out=tmp_path)
    assert len(files) == 4
    for f in files:
        df, note = read_session(f)  # the validation analyze applies to recorded sessions
        assert note is None and len(df) == 2 + 3 * 9 * 2  # the demo: 2 practice, 3 targets x 9 levels x 2
        assert f.read_text().splitlines()[0].split("\t") == list(NAMES)
        assert df["simulated"].all()
        meta = json.loads(f.with_suffix(".json").read_text())
        # key renamed: BIDS column "simulated" is inherited
        assert meta["Simulated"] is True and meta["Observer"]["observer"] == "template"
        assert meta["StimulusManifestSHA256"] == demo_set.manifest_sha256()
        clicks = [json.loads(c) for c in df["clicks"]]
        assert all(c[-1][1] == tp for c, tp in zip(clicks, df["target_position"]))
    r = analyze(tmp_path, n_boot=100).as_dict()
    assert r["simulated_sessions"] == 4 and r["quartic"]["degree"] == 4


def test_zero_memory_noise_template_observer_is_always_right_at_m0(demo_set, demo_protocol_m):
    sim = Simulator.create(demo_set, demo_protocol_m, ObserverParams(memory_noise=0.0, duration_noise_s=0.0))
    assert accuracy_at(sim, 0.0, subjects=10) == 1.0


def test_accuracy_falls_as_memory_noise_grows(demo_set, demo_protocol_m):
    acc = []
    for noise in (0.0, 0.1, 0.3):
        sim = Simulator.create(demo_set, demo_protocol_m, ObserverParams(memory_noise=noise))
        acc.append(np.mean([accuracy_at(sim, m, subjects=8) for m in (-2.0, 0.0, 2.0)]))
    print(f"template observer accuracy at memory noise 0, 0.1, 0.3: {np.round(acc, 3).tolist()}")
    assert acc[0] > acc[1] > acc[2]


def test_norm_observer_accuracy_falls_with_noise_too(demo_set, demo_protocol_m):
    acc = []
    for noise in (0.0, 0.1, 0.3):
        sim = Simulator.create(demo_set, demo_protocol_m, ObserverParams(observer="norm", memory_noise=noise))
        acc.append(np.mean([accuracy_at(sim, m, subjects=8) for m in (0.0, 2.0)]))
    print(f"norm observer accuracy at memory noise 0, 0.1, 0.3: {np.round(acc, 3).tolist()}")
    assert acc[0] > acc[1] > acc[2]


def test_same_seed_same_files(demo_set, tmp_path):
    args = ["--stimuli", str(demo_set.path), "--protocol", str(ROOT / "protocols" / "demo.toml"),
            "--subjects", "3", "--seed", "5"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    for f in sorted((tmp_path / "a").rglob("*.tsv")):
        twin = tmp_path / "b" / f.relative_to(tmp_path / "a")
        assert f.read_bytes() == twin.read_bytes()
    assert main(args + ["--out", str(tmp_path / "a")]) == 2  # no overwrite without --force
    assert main(args[:-1] + ["6", "--out", str(tmp_path / "c")]) == 0
    a = (tmp_path / "a" / "sub-sim01" / "ses-1" / "beh" / "sub-sim01_ses-1_task-gaitsearch_beh.tsv").read_text()
    c = (tmp_path / "c" / "sub-sim01" / "ses-1" / "beh" / "sub-sim01_ses-1_task-gaitsearch_beh.tsv").read_text()
    assert a != c


def test_parameter_file(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('observer = "norm"\nmemory_noise = 0.05\n')
    assert load_params(good).observer == "norm" and load_params(good, "template").observer == "template"
    bad = tmp_path / "bad.toml"
    bad.write_text("memory_nois = 0.05\n")
    with pytest.raises(ValueError, match="memory_nois"):
        load_params(bad)


def test_power_table(demo_set, tmp_path):
    out = tmp_path / "power"
    args = ["power", "--stimuli", str(demo_set.path), "--protocol", str(ROOT / "protocols" / "demo.toml"),
            "--subjects", "3,6", "--reps", "6", "--bootstrap", "100", "--out", str(out)]
    assert main(args) == 0
    table = pd.read_csv(out / "power.csv")
    assert list(table["subjects"]) == [3, 6] and (table["reps"] == 6).all()
    # power is a count of the 6 studies; the estimates vary between studies, inside the tested range,
    # and the template observer (best at the walker as recorded) puts them near m = 0
    assert np.allclose(table["power_ci_excludes_0"] * 6, np.round(table["power_ci_excludes_0"] * 6))
    assert (table["best_m_sd"] > 0).all()
    q25, q75 = table["best_m_q25"], table["best_m_q75"]
    assert ((-4 <= q25) & (q25 <= q75) & (q75 <= 4)).all()
    assert abs(table["best_m_mean"].iloc[-1]) < 2
    assert (out / "power.png").stat().st_size > 5000 and "| 6 | 6 | 0 |" in (out / "power.md").read_text()
    # on one worker (the first ran on every core): the same table, each study on its own random stream
    assert main(args[:-1] + [str(tmp_path / "again"), "--jobs", "1"]) == 0
    assert (tmp_path / "again" / "power.csv").read_text() == (out / "power.csv").read_text()


def test_power_refuses_levels_that_make_the_quartic_saturated(demo_set, tmp_path, capsys):
    five = tmp_path / "five.toml"
    five.write_text((ROOT / "protocols" / "demo.toml").read_text().replace(
        "levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", "levels = [-4, -2, 0, 2, 4]"))
    args = ["power", "--stimuli", str(demo_set.path), "--protocol", str(five), "--subjects", "3", "--reps", "2",
            "--bootstrap", "50", "--out", str(tmp_path / "power")]
    assert main(args) == 2
    assert "interpolates the means" in capsys.readouterr().err
    assert not (tmp_path / "power" / "power.csv").exists()


@pytest.mark.parametrize("extra,word", [(["--subjects", "0"], "at least 1"), (["--subjects", "-3"], "at least 1")])
def test_simulate_refuses_no_subjects(demo_set, tmp_path, capsys, extra, word):
    assert main(["--stimuli", str(demo_set.path), "--protocol", str(ROOT / "protocols" / "demo.toml"),
                 "--out", str(tmp_path / "x"), *extra]) == 2
    assert word in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_an_interrupted_simulate_leaves_whole_sessions_only(demo_set, tmp_path, monkeypatch):
    import simulation.sessions as sessions
    from experiment.records import TrialLog
    out = tmp_path / "sim"
    real_append, count = TrialLog.append, [0]

    def append(self, row):
        count[0] += 1
        if count[0] == 70:  # the second subject's 14th trial (56 per subject)
            raise KeyboardInterrupt
        real_append(self, row)
    monkeypatch.setattr(TrialLog, "append", append)
    sim = sessions.Simulator.create(demo_set, load_protocol(ROOT / "protocols" / "demo.toml"), load_params(None))
    with pytest.raises(KeyboardInterrupt):
        sessions.write_sessions(sim, 3, 0, out)
    monkeypatch.undo()
    # the session being written when it stopped is not there at all: no table without its sidecar, no
    # "running" sidecar, no participant; the one before it is whole
    assert not (out / "sub-sim02" / "ses-1" / "beh").exists() and not list(out.rglob(".beh.partial-*"))
    assert "sub-sim02" not in (out / "participants.tsv").read_text()
    from analysis.load import load_results
    loaded = load_results(out)
    assert [os.path.basename(f) for f in loaded.files] == ["sub-sim01_ses-1_task-gaitsearch_beh.tsv"]
    assert not loaded.skipped and not any("incomplete" in n for n in loaded.notes)


def test_force_with_fewer_subjects_leaves_no_stale_sessions(demo_set, tmp_path, capsys):
    args = ["--stimuli", str(demo_set.path), "--protocol", str(ROOT / "protocols" / "demo.toml"), "--out",
            str(tmp_path)]
    assert main(args + ["--subjects", "3"]) == 0
    assert main(args + ["--subjects", "2", "--observer", "norm"]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert main(args + ["--subjects", "2", "--observer", "norm", "--force"]) == 0
    assert sorted(p.name for p in tmp_path.glob("sub-*")) == ["sub-sim01", "sub-sim02"]
    assert "sub-sim03" not in (tmp_path / "participants.tsv").read_text()
    human = tmp_path / "sub-sim05" / "ses-1" / "beh"  # a person's session under a label like the simulated ones
    human.mkdir(parents=True)
    (human / "sub-sim05_ses-1_task-gaitsearch_beh.json").write_text(json.dumps({"Simulated": False}))
    assert main(args + ["--subjects", "1", "--force"]) == 2
    assert "is a person's session" in capsys.readouterr().err and human.exists()
    assert (tmp_path / "sub-sim02").exists()  # refused before anything was deleted
