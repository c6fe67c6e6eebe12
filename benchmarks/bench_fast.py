"""The loop a lab iterates on, ours against another version: the space fitted, the paper set built
from an empty cache, built again from the same inputs, the adaptive grid built, and the commands'
start.

Run: python benchmarks/bench_fast.py [--rounds 5] [--reference DIR]
  (real takes from ../shared/data; DIR: a checkout of another version, e.g. `git worktree add ../ref <rev>`).
Each round, every step in a fresh process, the versions taking turns step by step:
- fit: the 175 takes read and the space fitted (GaitSpace; ours on every core, its workers started
  before the takes are read, as the commands do), wall seconds;
- build: `build_stimuli --protocol protocols/paper.toml --motions DIR` into a new folder with an
  empty cache folder (GAIT_EXAGGERATION_CACHE), the whole command's wall seconds;
- rebuild: the same command again into another folder (ours reads the cache the build filled);
- grid: the paper protocol with its targets at 33 levels, -4..4 in 0.25 steps, built from an empty cache;
- demo: the demo protocol built from an empty cache (ours on one worker by default, and with
  --jobs 2 to show why);
- start: `--help` of build_stimuli, exaggerate, analyze and run_session, each a fresh process.
Before the rounds each version builds the demo set once (on one worker), so that numba's kernels are
compiled and kept before anything is timed. Each build prints the digest of its stimulus files (the
manifest apart, which names the code), so the table says whether both versions and every way of
building made the same set.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GRID = [round(-4 + 0.25 * k, 2) for k in range(33)]

FIT = r"""
import json, time, warnings, sys
warnings.simplefilter("ignore")
t0 = time.perf_counter()
from pathlib import Path
from synthesis import GaitSpace, read_bvh
ours = "n_jobs" in GaitSpace().get_params()
if ours:
    from core.jobs import warm_up
    warm_up(-1, "synthesis.space")
motions = [read_bvh(p) for p in sorted(Path(sys.argv[1]).glob("*.bvh"))]
space = GaitSpace(**({"n_jobs": -1} if ours else {})).fit(motions)
print(json.dumps({"fit_s": time.perf_counter() - t0, "walks": len(space.walks_)}))
"""


def command(checkout: Path, module: str, *args: str, cache: Path | None = None) -> float:
    """Wall seconds of `python -m module args` on the checkout's packages."""
    env = dict(os.environ, PYTHONPATH=str(checkout), OPENBLAS_NUM_THREADS="1")
    if cache is not None:
        env["GAIT_EXAGGERATION_CACHE"] = str(cache)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", module, *args], cwd=checkout, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - t


def one_round(checkout: Path, work: Path, data: Path, grid_protocol: Path) -> dict:
    from common import fresh_round, set_digest
    r = {"fit_s": fresh_round(checkout, FIT, str(data))["fit_s"]}
    build = ["--protocol", "protocols/paper.toml", "--motions", str(data), "--quiet"]
    r["build_s"] = command(checkout, "stimuli.build_cli", *build, "--out", str(work / "a"), cache=work / "cache")
    r["rebuild_s"] = command(checkout, "stimuli.build_cli", *build, "--out", str(work / "b"), cache=work / "cache")
    grid = ["--protocol", str(grid_protocol), "--motions", str(data), "--quiet", "--out", str(work / "grid")]
    r["grid_s"] = command(checkout, "stimuli.build_cli", *grid, cache=work / "cache-grid")
    demo = ["--protocol", "protocols/demo.toml", "--dataset", "demo", "--quiet"]
    r["demo_s"] = command(checkout, "stimuli.build_cli", *demo, "--out", str(work / "demo"), cache=work / "cache-demo")
    if (checkout / "core" / "jobs.py").exists():
        r["demo_2_jobs_s"] = command(checkout, "stimuli.build_cli", *demo, "--jobs", "2", "--out", str(work / "demo2"),
                                     cache=work / "cache-demo2")
    for cli in ("stimuli.build_cli", "synthesis.exaggerate_cli", "analysis.analyze_cli", "experiment.run_session_cli"):
        r[f"start {cli.split('.')[1].removesuffix('_cli')}_s"] = command(checkout, cli, "--help")
    r["digests"] = {k: set_digest(work / k) for k in ("a", "b", "grid", "demo") + (("demo2",) if "demo_2_jobs_s" in r
                                                                                 else ())}
    return r


LABELS = {"fit_s": "read + fit, 175 takes", "build_s": "paper set, empty cache",
          "rebuild_s": "paper set again, same inputs",
          "grid_s": "paper targets at 33 levels, empty cache", "demo_s": "demo set, empty cache (default workers)",
          "demo_2_jobs_s": "demo set on 2 workers (--jobs 2)", "start build_s": "build_stimuli --help",
          "start exaggerate_s": "exaggerate --help", "start analyze_s": "analyze --help",
          "start run_session_s": "run_session --help"}


def main() -> None:
    from common import REAL_DATA, checkouts, emit, med, real_files, spread, table
    real_files()
    args, versions = checkouts(__doc__.splitlines()[0], ROOT)
    results: dict[str, list[dict]] = {name: [] for name in versions}
    base = Path(tempfile.mkdtemp(prefix="bench-fast-"))
    grid_protocol = base / "paper-grid.toml"
    grid_protocol.write_text((ROOT / "protocols" / "paper.toml").read_text().replace(
        "levels = [-4, -3, -2, -1, 0, 1, 2, 3, 4]", f"levels = {json.dumps(GRID)}"))
    for name, checkout in versions.items():  # numba compiles each version's kernels once, into its own cache
        one = ["--jobs", "1"] if (checkout / "core" / "jobs.py").exists() else []  # c4ce589: one worker, no --jobs
        command(checkout, "stimuli.build_cli", "--protocol", "protocols/demo.toml", "--dataset", "demo", "--quiet",
                *one, "--out", str(base / f"warm-{name}"), cache=base / f"warm-cache-{name}")
    try:
        for k in range(args.rounds):
            for name, checkout in versions.items():
                work = base / f"{name}-{k}"
                work.mkdir()
                r = one_round(checkout, work, REAL_DATA, grid_protocol)
                results[name].append(r)
                shutil.rmtree(work)
                print(f"round {k + 1} {name:9s}: " + ", ".join(f"{key} {v:.2f}" for key, v in r.items()
                                                              if key != "digests") + f"; {r['digests']}", flush=True)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    rows = []
    for key, label in LABELS.items():
        if key not in results["ours"][0]:
            continue
        row = [label, spread([r[key] for r in results["ours"]], 2)]
        if args.reference:
            ref = [r[key] for r in results["reference"] if key in r]
            row += [spread(ref, 2), f"{med([r[key] for r in results['ours']]) / med(ref):.2f}"] if ref else ["", ""]
        rows.append(row)
    header = ["step (wall s)", "ours"] + (["reference", "ratio of medians ours / reference"] if args.reference else [])
    digests = {name: sorted({json.dumps(r["digests"], sort_keys=True) for r in rs}) for name, rs in results.items()}
    text = (f"`python benchmarks/bench_fast.py --rounds {args.rounds}" + (" --reference DIR" if args.reference else "")
            + f"`: {args.rounds} rounds, each step a fresh process, the versions taking turns; median (range) of wall "
            "seconds.\n\n" + table(header, rows) + "\n\nStimulus digests (the files but the manifest), every round: "
            + "; ".join(f"{name} {', '.join(d)}" for name, d in digests.items()) + ".")
    emit("fast_builds", text)


if __name__ == "__main__":
    main()
