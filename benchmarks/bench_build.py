"""Building stimulus sets, ours against another version: the demo protocol, and the paper protocol
on the 175 shared takes.

Run: python benchmarks/bench_build.py [--rounds 5] [--reference DIR]
  (real takes from ../shared/data; DIR: a checkout of another version of this project, e.g. made
  with `git worktree add ../ref <rev>`).
Each round, in a fresh Python process: the demo set (26 built-in walkers, 3 targets, m = -4..4, feet
cleaned up), then the paper protocol's set for its own 8 targets on a space fitted beforehand (not
timed; the fit is bench_pipeline's), CPU seconds of each build. With --reference the versions
alternate round by round. Each build also prints a digest of its stimulus files (the manifest
apart, which names the code), so the table says whether the two versions built the same stimuli.
"""
from __future__ import annotations

import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ROUND = r"""
import hashlib, json, sys, tempfile, time, warnings
warnings.simplefilter("ignore")
from pathlib import Path
from stimuli import build_set, load_protocol, walks_from_dataset, walks_from_folder
from synthesis import GaitSpace

def digest(folder):
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != "manifest.json":
            h.update(p.relative_to(folder).as_posix().encode()); h.update(p.read_bytes())
    return h.hexdigest()[:16]

out = Path(tempfile.mkdtemp())
demo = load_protocol(Path("protocols/demo.toml"))
walks = walks_from_dataset("demo", demo)
t = time.process_time()
build_set(demo, walks, out / "demo", progress=False)
demo_s = time.process_time() - t
paper = load_protocol(Path("protocols/paper.toml"))
real = walks_from_folder(Path(sys.argv[1]))
space = GaitSpace().fit(real.motions)
t = time.process_time()
build_set(paper, real, out / "paper", progress=False, space=space)
paper_s = time.process_time() - t
print(json.dumps({"demo_s": demo_s, "paper_s": paper_s, "demo": digest(out / "demo"), "paper": digest(out / "paper")}))
"""


def main() -> None:
    from common import REAL_DATA, checkouts, emit, fresh_round, real_files, spread, table
    real_files()  # exits naming the folder when the takes are not there
    args, versions = checkouts(__doc__.splitlines()[0], ROOT)
    results: dict[str, dict[str, list[float]]] = {name: {"demo_s": [], "paper_s": []} for name in versions}
    digests: dict[str, set[tuple[str, str]]] = {name: set() for name in versions}
    for k in range(args.rounds):
        for name, checkout in versions.items():
            r = fresh_round(checkout, ROUND, str(REAL_DATA), OPENBLAS_NUM_THREADS="1")
            for step in ("demo_s", "paper_s"):
                results[name][step].append(r[step])
            digests[name].add((r["demo"], r["paper"]))
            print(f"round {k + 1} {name:9s}: demo {r['demo_s']:.2f} s, paper {r['paper_s']:.2f} s CPU "
                  f"(stimuli {r['demo']} {r['paper']})")
    rows = []
    for step, what in (("demo_s", "the demo set (26 walkers, 3 targets, m = -4..4)"),
                       ("paper_s", "the paper set on the 175 takes (8 targets, a given space)")):
        row = [what] + [spread(results[n][step], 2) for n in versions]
        if args.reference:
            ratio = statistics.median(results['ours'][step]) / statistics.median(results['reference'][step])
            row.append(f"{ratio:.2f}")
        rows.append(row)
    header = ["build, CPU s", "ours"] + (["reference", "ratio of medians ours / reference"] if args.reference else [])
    same = "" if not args.reference else (
        "\n\nThe two versions built the same stimulus files, byte for byte (the manifest apart, which names the code)."
        if digests["ours"] == digests["reference"] and len(digests["ours"]) == 1 else
        f"\n\nThe stimulus files differ between the versions: ours {sorted(digests['ours'])}, "
        f"the reference {sorted(digests['reference'])}.")
    emit("build", f"`python benchmarks/bench_build.py --rounds {args.rounds}"
         + (" --reference DIR" if args.reference else "") + f"`: {args.rounds} rounds, each in a fresh process"
         + (", the versions alternating" if args.reference else "") + "; CPU seconds, median over rounds (range)."
         + same + "\n\n" + table(header, rows))


if __name__ == "__main__":
    main()
