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
