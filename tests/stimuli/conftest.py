from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def targets_set(real_data, real_space, shared_dir):
    """The paper protocol on the 175 real takes (all in the sample), built once per run on the run's
    one fit of them (tests/conftest.py: real_space), m = -4..4 for 27-28 targets: the 8 the protocol
    itself picks and every eighteenth take of the held-out third and every eighteenth of the rest
    (tests/conftest.py: held_out). Built whatever its verdict (extremes = "flag", where the protocol
    says "refuse") so that the tests judge each stimulus and say which fails; they assert that none
    is beyond a person, which is what "refuse" asks. (Every take a target: benchmarks/bench_person.py.)"""
    from stimuli import build_set, load_protocol, walks_from_folder
    from stimuli.targets import choose_targets
    walks = walks_from_folder(real_data)
    names = sorted(m.name for m in walks.motions)
    protocol = load_protocol(ROOT / "protocols" / "paper.toml")
    targets = sorted(set(choose_targets(protocol, real_space)[0]) | {n for i, n in enumerate(names) if i % 18 in (0,
                                                                                                                  2)})
    protocol = protocol.model_copy(update={"stimuli": protocol.stimuli.model_copy(update={"extremes": "flag"})})
    stim, _ = build_set(protocol, walks, shared_dir / "sets" / "real-targets", targets=targets, progress=False,
                        space=real_space)
    return stim
