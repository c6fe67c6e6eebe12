from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def real_paper_set(real_data, real_space, shared_dir):
    """The paper protocol on the 175 real takes (its 8 targets), built once per run on the run's
    one fit of them (tests/conftest.py: real_space)."""
    from stimuli import build_set, load_protocol, walks_from_folder
    stim, _ = build_set(load_protocol(ROOT / "protocols" / "paper.toml"), walks_from_folder(real_data),
                        shared_dir / "sets" / "real-paper", progress=False, space=real_space)
    return stim


@pytest.fixture(scope="session")
def targets_set(real_data, real_space, shared_dir):
    """The paper protocol on the 175 real takes (all in the sample) with 20 targets: every
    eighteenth take of the held-out third and every eighteenth of the rest (tests/conftest.py:
    held_out), 20 x 9 levels;
    the set is built whatever its verdict (extremes = "flag") so that the tests judge each stimulus.
    (Every take a target: benchmarks/bench_person.py.)"""
    from stimuli import build_set, load_protocol, walks_from_folder
    walks = walks_from_folder(real_data)
    names = sorted(m.name for m in walks.motions)
    targets = [n for i, n in enumerate(names) if i % 18 in (0, 2)]
    protocol = load_protocol(ROOT / "protocols" / "paper.toml")
    protocol = protocol.model_copy(update={"stimuli": protocol.stimuli.model_copy(update={"extremes": "flag"})})
    stim, _ = build_set(protocol, walks, shared_dir / "sets" / "real-targets", targets=targets, progress=False,
                        space=real_space)
    return stim
