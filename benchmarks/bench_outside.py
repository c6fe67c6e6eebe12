"""Any lab's walkers: the paper protocol on takes of performers nobody tuned to (issue 49).

Run: python benchmarks/bench_outside.py [--rounds 5] [--reference DIR]
  Sources: Bandai-Namco's dataset 1 (30 walk takes of other performers in the shared sample's rig,
  CC BY-NC 4.0) in ../shared/data/bandai-namco-dataset-1 (the BVH files of
  github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset, dataset-1/data/dataset-1_walk_*),
  all 30 and, apart, its held-out third (every third style in sorted order, both takes: 10 takes, a
  lab sample of its own); and the 175 shared takes (the protocol's 8 targets).
  DIR: a checkout of another version (`git worktree add ../ref <rev>`), timed alongside.

Each round, in a fresh process per version: each source's set built with the paper protocol, every
take a target that leaves five distractors (25 of 30, 5 of 10; the shared sample: the protocol's 8)
on a space fitted beforehand (not timed), CPU seconds of the build. Both versions build with
extremes = "flag" so that a version which refuses still gives a time. From our last round's sets:
takes read, the stimuli beyond a person (ours: none, or the build is refused under "refuse"), the
stimuli made again and by which judge, the achieved m per nominal m, and m = 0 against the
recording (knee and elbow angles, largest difference over walkers, fidelity.csv).
"""
from __future__ import annotations

import csv
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATASET_1 = ROOT.parent / "shared" / "data" / "bandai-namco-dataset-1"

ROUND = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
from pathlib import Path
from stimuli import build_set, load_protocol, walks_from_folder
from synthesis import GaitSpace

out, sources = Path(sys.argv[1]), json.loads(sys.argv[2])
paper = load_protocol(Path("protocols/paper.toml"))
paper = paper.model_copy(update={"stimuli": paper.stimuli.model_copy(update={"extremes": "flag"})})
times = {}
for name, (folder, all_targets) in sources.items():
    walks = walks_from_folder(Path(folder))
    space = GaitSpace(on_error="skip").fit(walks.motions)
    names = sorted(space.names_)
    targets = names[: len(names) - paper.trial.distractors] if all_targets else None
    t = time.process_time()
    build_set(paper, walks, out / name, targets=targets, progress=False, space=space)
    times[name] = time.process_time() - t
print(json.dumps(times))
"""


def _held_out_folder(base: Path) -> Path:
    files = sorted(DATASET_1.glob("*.bvh"))
    styles = sorted({f.stem.rsplit("_", 1)[0] for f in files})
    held = {s for i, s in enumerate(styles) if i % 3 == 2}
    lab = base / "dataset-1-held-out"
    lab.mkdir(parents=True, exist_ok=True)
    for f in files:
        if f.stem.rsplit("_", 1)[0] in held and not (lab / f.name).exists():
            (lab / f.name).symlink_to(f)
    return lab


def _summary(folder: Path) -> dict:
    """What one of our sets holds: takes read, beyond, made again by judge, achieved per nominal, m = 0."""
    man = json.loads((folder / "manifest.json").read_text())
    synth = [e for e in man["stimuli"] if e["m"] is not None]
    got: dict[float, list[float]] = {}
    for e in synth:
        if (e.get("achieved") or {}).get("m") is not None:
            got.setdefault(e["m"], []).append(e["achieved"]["m"])
    with open(folder / "fidelity.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    m0 = [r for r in rows if r["m"] and float(r["m"]) == 0.0]
    angle = max(float(r["recorded_angle_max_deg"]) for r in m0)
    stages: dict[str, int] = {}
    for e in synth:
        if e.get("remade"):
            stages[e["remade"]["how"]] = stages.get(e["remade"]["how"], 0) + 1
    return {"read": man["space"]["walkers"], "skipped": len(man["space"]["skipped"]), "stimuli": len(synth),
            "beyond": man["verdict"]["beyond"], "remade": len(man["verdict"]["remade"]),
            "remade_by": man["verdict"]["remade_by"], "stages": stages,
            "falls_short": len(man["verdict"]["falls_short"]), "same_levels": len(man["verdict"]["same_levels"]),
            "achieved": {m: got[m] for m in sorted(got)}, "m0_angle_deg": angle}


def main() -> None:
    from common import REAL_DATA, checkouts, emit, fresh_round, real_files, spread, table
    real_files()
    if not list(DATASET_1.glob("*.bvh")):
        sys.exit(f"outside takes not found at {DATASET_1}")
    args, versions = checkouts(__doc__.splitlines()[0], ROOT)
    base = Path(tempfile.mkdtemp())
    sources = {"dataset-1 (30 takes)": (str(DATASET_1), True),
               "dataset-1 held-out third (10 takes)": (str(_held_out_folder(base)), True),
               "shared sample (175 takes)": (str(REAL_DATA), False)}
    times = {v: {s: [] for s in sources} for v in versions}
    for k in range(args.rounds):
        for name, checkout in versions.items():
            # a folder per round: a set already there would be up to date, not built
            r = fresh_round(checkout, ROUND, str(base / name / f"round-{k}"), json.dumps(sources),
                            OPENBLAS_NUM_THREADS="1")
            for s in sources:
                times[name][s].append(r[s])
            print(f"round {k + 1} {name:9s}: " + ", ".join(f"{s} {r[s]:.1f} s" for s in sources), flush=True)
    head = ["build, CPU s", "ours"] + (["reference", "ratio of medians ours / reference"] if args.reference else [])
    rows = []
    for s in sources:
        row = [s, spread(times["ours"][s], 1)]
        if args.reference:
            row += [spread(times["reference"][s], 1),
                    f"{statistics.median(times['ours'][s]) / statistics.median(times['reference'][s]):.2f}"]
        rows.append(row)
    found = {s: _summary(base / "ours" / f"round-{args.rounds - 1}" / s) for s in sources}
    what = [[s, f"{f['read']} ({f['skipped']} skipped)", f"{f['beyond']} of {f['stimuli']}",
             f"{f['remade']}: " + (", ".join(f"{k} {n}" for k, n in f["remade_by"].items()) or "none"),
             ", ".join(f"{k} {n}" for k, n in f["stages"].items()) or "none",
             f"{f['falls_short']} / {f['same_levels']}", f"{f['m0_angle_deg']:.2f}"] for s, f in found.items()]
    levels = sorted({m for f in found.values() for m in f["achieved"]})
    achieved = [[s] + [(lambda a: f"{statistics.median(a):+.2f} ({min(a):+.2f} to {max(a):+.2f})")(f["achieved"][m])
                       if m in f["achieved"] else "" for m in levels] for s, f in found.items()]
    emit("outside", f"`python benchmarks/bench_outside.py --rounds {args.rounds}"
         + (" --reference DIR" if args.reference else "") + f"`: {args.rounds} rounds, each version in a fresh "
         "process, the versions alternating; CPU seconds of each build (the space fitted beforehand), median over "
         "rounds (range).\n\n" + table(head, rows)
         + "\n\nOur sets (the last round's):\n\n"
         + table(["source", "takes read", "beyond a person", "made again (first found beyond by)", "by stage",
                  "short by > 0.5 m / targets with two levels alike", "m = 0 vs recording: knee, elbow deg max"], what)
         + "\n\nAchieved m per nominal m (median over targets, range):\n\n"
         + table(["source"] + [f"m = {m:+g}" for m in levels], achieved))


if __name__ == "__main__":
    main()
