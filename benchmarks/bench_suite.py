"""The test suite's time, this version against another, each on a clean clone (issue 48: "no slower").

Run: python benchmarks/bench_suite.py --reference DIR [--rounds 5]
  (DIR: a checkout of the version compared with; its commit is cloned, as this checkout's HEAD is, by
  benchmarks/bench_suite.sh, beside ../shared so that the real-data tests run.)
The versions take turns, one round each at a time, so that a machine slowing down slows both. Prints one
Markdown section (`suite`): each version's tests passed, pytest's wall time and the CPU of every process,
median over rounds (range), and the ratio of medians.
"""
from __future__ import annotations

import argparse
import re
import statistics
import subprocess
from pathlib import Path

from common import emit, spread, table

HERE = Path(__file__).resolve().parent
LINE = re.compile(r"round \d+: (?P<wall>[\d.]+) s, CPU (?P<cpu>[\d.]+) s, rc=(?P<rc>\d+) (?P<summary>.*)")


def one_round(commit: str, label: str) -> dict:
    out = subprocess.run(["bash", str(HERE / "bench_suite.sh"), commit, label, "1"], capture_output=True, text=True)
    found = LINE.search(out.stdout)
    if not found:
        raise SystemExit(f"bench_suite.sh {commit} {label} said no round:\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
    passed = re.search(r"(\d+) passed", found["summary"])
    return {"wall": float(found["wall"]), "cpu": float(found["cpu"]), "rc": int(found["rc"]),
            "passed": int(passed.group(1)) if passed else 0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    commits = {"ours": subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                                      text=True, check=True).stdout.strip(),
               "reference": subprocess.run(["git", "-C", str(args.reference), "rev-parse", "--short", "HEAD"],
                                           capture_output=True, text=True, check=True).stdout.strip()}
    runs = {name: [] for name in commits}
    for k in range(args.rounds):
        for name, commit in commits.items():
            runs[name].append(one_round(commit, f"{name}-{commit}"))
            print(f"round {k + 1} {name}: {runs[name][-1]}", flush=True)
    rows = []
    for what in ("wall", "cpu"):
        med = {name: statistics.median(r[what] for r in runs[name]) for name in runs}
        rows.append([f"suite {what} s", spread([r[what] for r in runs["ours"]], digits=1),
                     spread([r[what] for r in runs["reference"]], digits=1), f"{med['ours'] / med['reference']:.2f}"])
    passed = {name: sorted({r["passed"] for r in runs[name]}) for name in runs}
    failed = {name: sum(r["rc"] != 0 for r in runs[name]) for name in runs}
    emit("suite", f"`python benchmarks/bench_suite.py --reference DIR --rounds {args.rounds}`: the README's test "
                  f"command on a clean clone of each version (`benchmarks/bench_suite.sh`), ours {commits['ours']} and "
                  f"the reference {commits['reference']}, taking turns; pytest's wall time and the CPU of every "
                  f"process, median over {args.rounds} rounds (range). Tests passed: ours {passed['ours']}, the "
                  f"reference {passed['reference']}; rounds that failed: ours {failed['ours']}, the reference "
                  f"{failed['reference']}.\n\n"
                  + table(["", "ours", "reference", "ratio of medians ours / reference"], rows))


if __name__ == "__main__":
    main()
