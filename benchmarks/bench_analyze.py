"""analyze on a study of 8 sessions, ours against another version.

Run: python benchmarks/bench_analyze.py [--rounds 5] [--reference DIR]
  (DIR: a checkout of another version of this project, e.g. made with `git worktree add ../ref <rev>`).
Each round, in a fresh Python process: 8 subjects x 9 levels x 6 trials written in run_session's
format from a quartic with its minimum at m = 0.821898 (SD 0.15 s, subject offsets SD 0.1 s; the
tests' generator, tests/analysis), then `analyze` on them 10 times (200 resamples each, seeds 0-9);
the round's figure is the median of the 10. With --reference the versions alternate round by round.
"""
from __future__ import annotations

import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ROUND = r"""
import json, statistics, tempfile, time, warnings
warnings.simplefilter("ignore")
from pathlib import Path
import numpy as np
from analysis import analyze
from tests.analysis.test_analyze import noisy
folder = Path(tempfile.mkdtemp()) / "study"
noisy(folder, np.random.default_rng(0))
analyze(folder, n_boot=20, seed=0)  # imports and first calls, before timing
times = []
for seed in range(10):
    t = time.perf_counter()
    r = analyze(folder, n_boot=200, seed=seed).as_dict()
    times.append(time.perf_counter() - t)
print(json.dumps({"analyze_s": statistics.median(times), "best_m": r["quartic"]["best_m"]}))
"""


def main() -> None:
    from common import checkouts, emit, fresh_round, spread, table
    args, versions = checkouts(__doc__.splitlines()[0], ROOT)
    results: dict[str, list[float]] = {name: [] for name in versions}
    for k in range(args.rounds):
        for name, checkout in versions.items():
            r = fresh_round(checkout, ROUND, OPENBLAS_NUM_THREADS="1")
            results[name].append(r["analyze_s"])
            print(f"round {k + 1} {name:9s}: analyze {1e3 * r['analyze_s']:.0f} ms (best m {r['best_m']:.4f})")
    row = ["analyze, 8 sessions, 200 resamples"] + [spread(results[n]) for n in versions]
    if args.reference:
        row.append(f"{statistics.median(results['ours']) / statistics.median(results['reference']):.2f}")
    header = ["step", "ours s"] + (["reference s", "ratio of medians ours / reference"] if args.reference else [])
    emit("analyze", f"`python benchmarks/bench_analyze.py --rounds {args.rounds}"
         + (" --reference DIR" if args.reference else "") + f"`: {args.rounds} rounds, each in a fresh process"
         + (", the versions alternating" if args.reference else "") + "; median over rounds (range).\n\n"
         + table(header, [row]))


if __name__ == "__main__":
    main()
