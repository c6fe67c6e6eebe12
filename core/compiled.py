"""numba's generalised ufuncs, compiled or read from numba's cache one process at a time.

A gufunc is cached as two files, its kernel's and its wrapper's, that must come from one
compilation: two processes compiling the same gufunc at once (a build's first run on a fresh checkout,
its workers starting together) can leave one file from each, and every later call segfaults
(numba issue #10128). Each gufunc is made under a file lock, so the first process compiles it and
writes both files while the others wait, then read them.
"""
from __future__ import annotations

import hashlib
import inspect
import tempfile
from collections.abc import Callable
from pathlib import Path


def gufunc(kernel: Callable, signatures: list[str], layout: str) -> Callable:
    """numba's ``guvectorize(signatures, layout, nopython=True, cache=True)(kernel)``, made under a
    lock that every process of this machine making the same kernel shares (a file in the temporary
    folder named by the kernel's file and name)."""
    from filelock import FileLock
    from numba import guvectorize

    with FileLock(lock_path(kernel)):
        return guvectorize(signatures, layout, nopython=True, cache=True)(kernel)


def lock_path(kernel: Callable) -> Path:
    """The lock file of a kernel: in the temporary folder, named by the kernel's file and name."""
    name = hashlib.sha256(f"{inspect.getsourcefile(kernel)}:{kernel.__qualname__}".encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"gait-exaggeration-numba-{name}.lock"
