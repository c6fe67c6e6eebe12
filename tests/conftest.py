import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

REAL_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-walks"
CMU_DATA = REAL_DATA.parent / "cmu-walks"


def real_files() -> list[Path]:
    return sorted(REAL_DATA.glob("*.bvh"))


def held_out(names) -> set[str]:
    """The third of the shared takes held out of every threshold and tuning choice (issue 26): every
    third in sorted order (index 2, 5, 8, ...), so every style is in both parts. Constants were chosen
    on the others; tests and benchmarks report the two apart."""
    return {n for i, n in enumerate(sorted(names)) if i % 3 == 2}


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


@pytest.fixture(scope="session")
def xserver():
    """An X display for window tests: $DISPLAY if it answers, else an Xvfb started here (1920x1080)."""
    if os.environ.get("DISPLAY") and shutil.which("xdpyinfo") and subprocess.run(
            ["xdpyinfo"], capture_output=True).returncode == 0:
        yield os.environ["DISPLAY"]
        return
    if not shutil.which("Xvfb"):
        pytest.skip("no X display and no Xvfb to start one (apt-get install xvfb)")
    for number in range(90, 110):
        if not Path(f"/tmp/.X11-unix/X{number}").exists() and not Path(f"/tmp/.X{number}-lock").exists():
            break
    proc = subprocess.Popen(["Xvfb", f":{number}", "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(100):
        if Path(f"/tmp/.X11-unix/X{number}").exists():
            break
        time.sleep(0.05)
    old = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{number}"
    yield f":{number}"
    proc.terminate()
    proc.wait()
    if old is None:
        os.environ.pop("DISPLAY", None)
    else:
        os.environ["DISPLAY"] = old
