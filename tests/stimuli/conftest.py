from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def demo_protocol():
    from stimuli import load_protocol
    return load_protocol(ROOT / "protocols" / "demo.toml")


@pytest.fixture(scope="session")
def demo_walks(demo_protocol):
    from stimuli import walks_from_dataset
    return walks_from_dataset("demo", demo_protocol)


@pytest.fixture(scope="session")
def demo_set(tmp_path_factory, demo_protocol, demo_walks):
    from stimuli import build_set
    out = tmp_path_factory.mktemp("sets") / "demo"
    stim, status = build_set(demo_protocol, demo_walks, out, progress=False)
    assert status == "built"
    return stim
