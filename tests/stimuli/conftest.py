from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def real_paper_set(real_data, tmp_path_factory):
    """The paper protocol on the 175 real takes (its 8 targets)."""
    from stimuli import build_set, load_protocol, walks_from_folder
    stim, _ = build_set(load_protocol(ROOT / "protocols" / "paper.toml"), walks_from_folder(real_data),
                        tmp_path_factory.mktemp("real") / "paper", progress=False)
    return stim


@pytest.fixture(scope="session")
def every_walker_set(real_data, tmp_path_factory):
    """The paper protocol on the 175 real takes with every walker a target: 175 x 9 levels."""
    from stimuli import build_set, load_protocol, walks_from_folder
    walks = walks_from_folder(real_data)
    stim, _ = build_set(load_protocol(ROOT / "protocols" / "paper.toml"), walks,
                        tmp_path_factory.mktemp("real") / "every", targets=[m.name for m in walks.motions],
                        progress=False)
    return stim
