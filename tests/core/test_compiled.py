"""numba's gufuncs are made one process at a time (core/compiled.py): a process waits while another
holds the kernel's lock, then makes it from numba's cache."""
import subprocess
import sys
import time

from filelock import FileLock

from core.compiled import lock_path
from stimuli.body import _segments_apart


def test_a_gufunc_is_not_made_while_another_process_makes_it():
    probe = ("import numpy as np; from stimuli.body import segment_distance; print(segment_distance("
             "np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 2.0, 0]), np.array([1.0, 2, 0])))")
    with FileLock(lock_path(_segments_apart)):
        maker = subprocess.Popen([sys.executable, "-c", probe], stdout=subprocess.PIPE, text=True)
        time.sleep(3.0)  # far longer than the probe takes once it may go on
        assert maker.poll() is None  # still waiting on the lock
    out, _ = maker.communicate(timeout=120)
    assert maker.returncode == 0 and float(out) == 2.0
