"""Each command starts at once: importing its module loads none of the heavy libraries it does not
need before its arguments are read (a rule on what is imported, not a timing: BENCHMARKS.md times it)."""
import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.quick

HEAVY = ("pandas", "statsmodels", "matplotlib", "scipy.signal", "scipy.stats", "scipy.spatial", "numba",
         "moderngl", "glfw", "joblib", "pooch")
COMMANDS = ("stimuli.build_cli", "analysis.analyze_cli", "synthesis.exaggerate_cli", "experiment.run_session_cli",
            "simulation.simulate_cli", "experiment.online.export", "experiment.online.ingest")


@pytest.mark.parametrize("module", COMMANDS)
def test_a_commands_module_loads_no_heavy_library_before_its_arguments_are_read(module):
    probe = (f"import sys, json; import {module}; "
             f"print(json.dumps(sorted(m for m in {list(HEAVY)!r} if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []


def test_the_probe_sees_a_heavy_import():
    out = subprocess.run([sys.executable, "-c", "import sys, stimuli.making; print('numba' in sys.modules)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_reading_takes_loads_neither_scipys_rotations_nor_numba_until_a_walk_is_posed(tmp_path):
    # a rebuild from the cache digests the takes' files and a take is parsed before it is posed:
    # scipy.spatial and the compiled kernels load on the first pose, not before
    (tmp_path / "a.bvh").write_text("\n".join([
        "HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0", "  CHANNELS 6 Xposition Yposition Zposition Zrotation "
        "Xrotation Yrotation", "  End Site", "  {", "    OFFSET 0 10 0", "  }", "}", "MOTION", "Frames: 2",
        "Frame Time: 0.04", "0 0 0 0 0 0", "1 0 0 10 0 0"]) + "\n")
    probe = ("import sys, json; from stimuli.sample import walks_from_folder; import synthesis; "
             f"walks = walks_from_folder({str(tmp_path)!r}); m = synthesis.read_bvh({str(tmp_path / 'a.bvh')!r}); "
             "before = sorted(k for k in ('scipy.spatial', 'numba') if k in sys.modules); m.positions(); "
             "print(json.dumps([before, sorted(k for k in ('scipy.spatial', 'numba') if k in sys.modules)]))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == [[], ["numba"]]
