from pathlib import Path

import pytest

REAL_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-walks"


def real_files() -> list[Path]:
    return sorted(REAL_DATA.glob("*.bvh"))


@pytest.fixture(scope="session")
def real_data() -> Path:
    if not real_files():
        pytest.skip(f"real data set not found at {REAL_DATA}")
    return REAL_DATA


@pytest.fixture(scope="session")
def real_motions(real_data):
    from synthesis import read_bvh
    return [read_bvh(p) for p in real_files()]


@pytest.fixture(scope="session")
def real_space(real_motions):
    from synthesis import GaitSpace
    return GaitSpace().fit(real_motions)


@pytest.fixture(scope="session")
def demo():
    from synthesis import demo_walkers
    return demo_walkers()


@pytest.fixture(scope="session")
def demo_space(demo):
    from synthesis import GaitSpace
    return GaitSpace().fit(demo)
