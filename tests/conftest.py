import collections
import fcntl
import os
import pickle
import shutil
import subprocess
import time
from pathlib import Path

import pytest

# One BLAS thread in each process of a run, workers and the commands the tests start: on two cores a
# second OpenBLAS thread gains no time (a paper build: 23 s either way) but spins for a third more
# CPU, on the core the other worker computes on. Set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]

# --speed for the sessions of tests that check what a session records, not when. run_session: every
# hold a frame or two, so a session takes about its frames (the demo's 56 trials at two repetitions; at
# one, 29: 5 s against 14 s at --speed 20); its model observer's clicks are due at times it stamps itself,
# so no load makes one late. The page: a click is sent by the driver, so a search's timeout (30 s / 25)
# stays long enough for a loaded machine's late click. Timing tests choose their own speed.
FAST = 100


def killed_after(cmd: list, tsv: Path, rows: int, *, wait_s: float = 120) -> None:
    """Run `cmd` (a session) and SIGKILL it once its table `tsv` holds `rows` finished trials."""
    import signal

    from experiment.records import finished_trials
    proc = subprocess.Popen([str(c) for c in cmd], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + wait_s
    while time.time() < deadline and (not tsv.exists() or len(finished_trials(tsv)) < rows):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
FAST_PAGE = 25

REAL_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-walks"
CMU_DATA = REAL_DATA.parent / "cmu-walks"


def real_files() -> list[Path]:
    return sorted(REAL_DATA.glob("*.bvh"))


def held_out(names) -> set[str]:
    """The third of the shared takes held out of every threshold and tuning choice (issue 26): every
    third in sorted order (index 2, 5, 8, ...), so every style is in both parts. Constants were chosen
    on the others; tests and benchmarks report the two apart."""
    return {n for i, n in enumerate(sorted(names)) if i % 3 == 2}


def pytest_xdist_auto_num_workers(config):
    """`-n auto` (pyproject's addopts): one worker more than this machine's cores. A third of the suite
    waits on real time (browser pages, windows, sessions at a --speed), and the extra worker computes
    while another waits (two cores: 230 s against 270 s, the same CPU; BENCHMARKS.md). Where
    PYTEST_XDIST_AUTO_NUM_WORKERS is set, it decides."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return cores + 1


@pytest.fixture(scope="session")
def shared_dir(tmp_path_factory) -> Path:
    """A folder every worker of this run shares (pytest-xdist's workers; without it, the run's own
    folder): what one worker makes there, the others read instead of making it again."""
    base = tmp_path_factory.getbasetemp()
    path = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared"
    path.mkdir(exist_ok=True)
    return path


def shared(folder: Path, name: str, make):
    """make() once per run, whichever worker asks first (the others wait on a lock, then unpickle it)."""
    path = folder / f"{name}.pickle"
    with open(folder / f".{name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return pickle.loads(path.read_bytes())
        value = make()
        part = folder / f".{name}.part"
        part.write_bytes(pickle.dumps(value))
        os.replace(part, path)
        return value


@pytest.fixture(scope="session", autouse=True)
def cache_of_this_run(shared_dir):
    """What the commands keep (takes on the figure, spaces, sets: core.cache) goes to a folder of this
    run, shared by its workers, never the user cache folder; set before any command starts, so the
    ones the tests start as processes keep theirs there too."""
    old = os.environ.get("GAIT_EXAGGERATION_CACHE")
    os.environ["GAIT_EXAGGERATION_CACHE"] = str(shared_dir / "cache")
    yield
    if old is None:
        os.environ.pop("GAIT_EXAGGERATION_CACHE", None)
    else:
        os.environ["GAIT_EXAGGERATION_CACHE"] = old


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
def real_space(real_motions, shared_dir):
    from synthesis import GaitSpace
    return shared(shared_dir, "real_space", lambda: GaitSpace().fit(real_motions))


@pytest.fixture(scope="session")
def demo():
    from synthesis import demo_walkers
    return demo_walkers()


@pytest.fixture(scope="session")
def demo_space(demo, shared_dir):
    from synthesis import GaitSpace
    return shared(shared_dir, "demo_space", lambda: GaitSpace().fit(demo))


@pytest.fixture(scope="session")
def demo_protocol():
    from stimuli import load_protocol
    return load_protocol(ROOT / "protocols" / "demo.toml")


@pytest.fixture(scope="session")
def demo_walks(demo_protocol):
    from stimuli import walks_from_dataset
    return walks_from_dataset("demo", demo_protocol)


@pytest.fixture(scope="session")
def demo_set(shared_dir, demo_protocol, demo_walks):
    """The demo protocol's set, built once per run (a second worker waits on the build's lock and
    finds it up to date); tests only read it."""
    from stimuli import build_set
    stim, status = build_set(demo_protocol, demo_walks, shared_dir / "sets" / "demo", progress=False)
    assert status in ("built", "up to date")
    return stim


SMALL = (ROOT / "protocols" / "demo.toml").read_text().replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]",
                                                               "levels = [0, 4]") \
    .replace("targets = 3", "targets = 2").replace("practice_trials = 2", "practice_trials = 1") \
    .replace("repetitions = 2", "repetitions = 1")


@pytest.fixture(scope="session")
def small(shared_dir, demo_walks):
    """The demo protocol cut to m = 0 and 4, two targets and one practice trial, and its set:
    (protocol path, set), built once per run; tests only read them."""
    from stimuli import build_set, load_protocol
    folder = shared_dir / "small"
    folder.mkdir(exist_ok=True)
    proto = folder / "small.toml"
    part = folder / f".small.toml.{os.getpid()}"
    part.write_text(SMALL)
    os.replace(part, proto)  # whole, whichever worker writes it
    stim, _ = build_set(load_protocol(proto), demo_walks, folder / "set", progress=False)
    return proto, stim


def one_target(rate: int = 60) -> str:
    """The demo protocol cut to m = 0 and 4 and one target, at `rate` Hz (the online tests' sessions)."""
    return (ROOT / "protocols" / "demo.toml").read_text() \
        .replace("levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", "levels = [0, 4]") \
        .replace("display_rate = 60", f"display_rate = {rate}").replace("targets = 3", "targets = 1") \
        .replace("repetitions = 2", "repetitions = 1")


@pytest.fixture(scope="session")
def one_target_set(shared_dir, demo_walks):
    """set_at(rate, folder) -> a copy in `folder` of :func:`one_target`'s set at `rate` Hz, built once per
    run whichever worker asks first (build_set's lock); each test gets its own copy to change."""
    from stimuli import build_set, load, load_protocol

    def set_at(rate: int, folder: Path):
        made = shared_dir / f"one-target-{rate}"
        made.mkdir(exist_ok=True)
        proto = made / "protocol.toml"
        part = made / f".protocol.toml.{os.getpid()}"
        part.write_text(one_target(rate))
        os.replace(part, proto)
        stim, _ = build_set(load_protocol(proto), demo_walks, made / "set", progress=False)
        shutil.copytree(stim.path, folder)
        return load(folder)
    return set_at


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


# The quick tier (`pytest -m quick`, under a minute on two cores): every package's own logic on the
# built-in walkers and small files, no fitted real-data space, window or browser, and no set built but
# the demo's (once). The whole suite stays what CI runs.
QUICK_MODULES = {
    "synthesis/test_bvh.py", "synthesis/test_bvh_fuzz.py", "synthesis/test_dtw.py", "synthesis/test_registration.py",
    "synthesis/test_known_answers.py", "synthesis/test_gait_events.py", "synthesis/test_contacts.py",
    "synthesis/test_clearance.py", "synthesis/test_demo.py", "synthesis/test_units.py", "synthesis/test_pose.py",
    "stimuli/test_protocol.py",
    "stimuli/test_view.py", "stimuli/test_body.py", "experiment/test_design_records.py", "experiment/test_text.py",
    "experiment/test_inputs.py", "observers/test_participant.py", "test_faults_table.py",
}
QUICK_TESTS = {
    "analysis/test_uncertainty.py::test_the_repeated_measures_anova_is_the_textbook_one",
    "analysis/test_uncertainty.py::test_the_report_gives_what_a_reviewer_asks_for",
    "simulation/test_simulate.py::test_parameter_file",
    "synthesis/test_space.py::test_scores_of_a_walk_outside_the_sample",
    "analysis/test_analyze.py::test_exact_quartic_gives_the_paper_minimum",
    "analysis/test_analyze.py::test_cli_errors",
}


# Handed to the workers first, longest first (each over 20 s of a run on two cores; BENCHMARKS.md, "Test
# suite"), the rest after them by their number of tests (addopts: --no-loadscope-reorder). xdist's own
# order is by number of tests only: it handed a 4-test module of 42 s out last, and the run ended 14 s
# after the other workers.
LONG_MODULES = [
    "experiment/test_online.py", "stimuli/test_build.py", "synthesis/test_figure.py", "test_faults.py",
    "experiment/test_conformance.py", "analysis/test_analyze.py", "experiment/test_session.py",
    "stimuli/test_person.py", "synthesis/test_limits.py", "synthesis/test_cli.py",
    "experiment/test_recruiting.py", "synthesis/test_real_data.py", "stimuli/test_remake.py",
    "stimuli/test_outside_pooled.py",
]


def pytest_collection_modifyitems(config, items):
    named = QUICK_MODULES | {t.split("::")[0] for t in QUICK_TESTS} | set(LONG_MODULES)
    gone = sorted(n for n in named if not (ROOT / "tests" / n).is_file())
    if gone:  # a renamed module would leave the tier without saying so
        raise pytest.UsageError(f"tests/conftest.py: the quick tier or the long modules name modules that are not "
                                f"there: {', '.join(gone)}")
    paths = {item.nodeid: Path(item.path).relative_to(ROOT / "tests").as_posix() for item in items}
    count = collections.Counter(paths.values())
    for item in items:
        path = paths[item.nodeid]
        if path in QUICK_MODULES or f"{path}::{item.originalname}" in QUICK_TESTS:
            item.add_marker(pytest.mark.quick)
    rank = {m: i for i, m in enumerate(LONG_MODULES)}
    order = {path: (rank.get(path, len(rank)), -n, path) for path, n in count.items()}
    items.sort(key=lambda item: order[paths[item.nodeid]])  # stable: each module's own order kept
