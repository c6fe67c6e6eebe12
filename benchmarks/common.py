"""Shared helpers for the benchmark scripts: data location, alternating rounds, Markdown tables.

Every comparison runs ours and the reference in the same process, alternating within each round;
a round's figure for one function is its median over `inner` calls; the report gives the median and
range over rounds, and a headline ratio is the ratio of medians.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REAL_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bandai-namco-walks"


def real_files() -> list[Path]:
    files = sorted(REAL_DATA.glob("*.bvh"))
    if not files:
        sys.exit(f"real data not found at {REAL_DATA}")
    return files


def checkouts(description: str, root: Path) -> tuple[argparse.Namespace, dict[str, Path]]:
    """The command line of a benchmark that times another version alongside ours: (args with rounds
    and reference, {"ours": root, "reference": the other checkout, when given})."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--reference", type=Path, help="a checkout of another version to time alongside")
    args = ap.parse_args()
    return args, {"ours": root} | ({"reference": args.reference.resolve()} if args.reference else {})


def fresh_round(checkout: Path, code: str, *argv: str, **env: str) -> dict:
    """Run `code` in a fresh Python process on `checkout`'s packages (its folder first on the path,
    `env` added to the environment), with `argv`; the JSON object its last line prints."""
    out = subprocess.run([sys.executable, "-c", code, *argv], env=dict(os.environ, PYTHONPATH=str(checkout), **env),
                         cwd=checkout, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def alternate(fns: dict[str, Callable[[], object]], rounds: int = 7, inner: int = 20,
              warmup: int = 2) -> dict[str, list[float]]:
    """{name: [per-round median ms]}: in each round every function is timed `inner` times, the
    functions taking turns call by call, so drifts of the machine hit them alike."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    out: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(rounds):
        times: dict[str, list[float]] = {name: [] for name in fns}
        for _ in range(inner):
            for name, fn in fns.items():
                t = time.perf_counter()
                fn()
                times[name].append((time.perf_counter() - t) * 1e3)
        for name in fns:
            out[name].append(statistics.median(times[name]))
    return out


def med(values: list[float]) -> float:
    return statistics.median(values)


def spread(values: list[float], digits: int = 3) -> str:
    """'median (min-max)' of per-round figures."""
    return f"{med(values):.{digits}f} ({min(values):.{digits}f}-{max(values):.{digits}f})"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def emit(name: str, markdown: str) -> None:
    """Print a section for benchmarks/run_all to put into BENCHMARKS.md."""
    print(f"<!-- begin: {name} -->\n{markdown.strip()}\n<!-- end: {name} -->")


def set_digest(folder: Path) -> str:
    """A stimulus set's files but its manifest (which names the code's version), in 16 hex digits."""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != "manifest.json":
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]
