"""The adaptive design's test set and the checks of its records, for its lab and page tests."""
import json
import os

import pytest

from experiment.adaptive import choose
from experiment.design import adaptive_settings
from experiment.records import recorded_levels
from stimuli import load_protocol

from ..conftest import ROOT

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


def session_tsv(results, subject):
    return results / f"sub-{subject}" / "ses-1" / "beh" / f"sub-{subject}_ses-1_task-gaitsearch_beh.tsv"


def table_rows(tsv):
    lines = tsv.read_text().splitlines()
    return [dict(zip(lines[0].split("\t"), line.split("\t"))) for line in lines[1:]]


def chosen_as_recorded(tsv, protocol):
    """Each main trial's level and rule chosen again from the rows before it and the sidecar's seed."""
    meta = json.loads(tsv.with_suffix(".json").read_text())
    settings, seed = adaptive_settings(protocol), meta["Design"]["Adaptive"]["Seed"]
    history = recorded_levels(tsv)
    main = [r for r in table_rows(tsv) if r["practice"] == "0"]
    assert len(main) == len(history)
    for k, row in enumerate(main):
        again = choose(history[:k], seed, settings)
        assert (again.m, again.rule) == (float(row["m"]), row["level_rule"]), k
        assert f"{again.lowest_median:.6f}" == row["lowest_median"], k
