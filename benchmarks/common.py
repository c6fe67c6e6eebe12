"""Shared helpers for the benchmark scripts (timing, data location)."""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

REAL_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-walks"


def real_files() -> list[Path]:
    files = sorted(REAL_DATA.glob("*.bvh"))
    if not files:
        sys.exit(f"real data not found at {REAL_DATA}")
    return files


def timed(fn, repeat: int = 20, warmup: int = 2) -> float:
    """Median wall time of fn() in milliseconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)
