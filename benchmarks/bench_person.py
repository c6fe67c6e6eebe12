"""Stimuli a viewer takes for the walker (issue 26): the paper protocol with every take a target,
measured level by level against the recorded walkers' range, for the takes every threshold was
tuned on and for the third held out of every tuning choice (tests/conftest.py: held_out).

Run: python benchmarks/bench_person.py [--set DIR] [--motions DIR] [--reference DIR] [--rounds 5]
  --set: an already built set (else it is built into a temporary folder with every take a target,
  once, and timed); --motions: the takes (default ../shared/data/bandai-namco-walks); --reference: a
  checkout of another version: the paper protocol's own build (its 8 targets) is timed for ours and
  for it, `--rounds` rounds alternating, each in a fresh process.
Prints Markdown tables: per level and group, the measures of stimuli/population.py, stimuli/body.py and
stimuli/plausibility.py against the recorded walkers' range, the achieved exaggeration, the mean walk's
spread across walkers, and the walk shown alone against the take as recorded.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.common import REAL_DATA  # noqa: E402

BUILD = r"""
import sys, time, warnings
warnings.simplefilter("ignore")
from stimuli import build_set, load_protocol, walks_from_folder
walks = walks_from_folder(sys.argv[1])
p = load_protocol(sys.argv[3])
p = p.model_copy(update={"stimuli": p.stimuli.model_copy(update={"extremes": "flag"})})
every = sys.argv[4] == "every"
t = time.perf_counter()
build_set(p, walks, sys.argv[2], targets=[m.name for m in walks.motions] if every else None, progress=False, force=True)
print(time.perf_counter() - t)
"""


def held_out(names: list[str]) -> set[str]:
    """The third of the takes held out of every tuning choice: every third in sorted order."""
    return {n for i, n in enumerate(sorted(names)) if i % 3 == 2}


def build(checkout: Path, motions: Path, out: Path, every: bool) -> float:
    """Seconds the paper protocol's build took in a fresh process of `checkout` (the tool's own
    timer), with every take a target or the protocol's own targets; `out` removed first, so the
    set is built, not found up to date."""
    shutil.rmtree(out, ignore_errors=True)
    res = subprocess.run([sys.executable, "-c", BUILD, str(motions), str(out),
                          str(checkout / "protocols" / "paper.toml"),
                          "every" if every else "own"], cwd=checkout,
                         env={"PYTHONPATH": str(checkout), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
                         check=True)
    return float(res.stdout.strip().splitlines()[-1])


def spread(values: list[float]) -> str:
    return f"{statistics.median(values):.1f} s ({min(values):.1f}-{max(values):.1f})"


def tables(path: Path) -> None:
    from stimuli.store import load
    s = load(path, verify=False)
    man = s.manifest
    pop, stimuli = man["population"], man["stimuli"]
    names = [w["name"] for w in man["walkers"]]
    out = held_out(names)
    group = lambda w: "held out" if w in out else "tuned on"
    originals = {e["walker"]: e for e in stimuli if e["m"] is None}
    print(f"## {path} ({len(names)} walkers, {sum(w in out for w in names)} held out)\n")
    print(f"verdict: {man['verdict']['line']}\n")
    clear = pop["clearance_cm"]
    arm_rec = min(v for k, v in clear.items() if k in ("upper_arm", "forearm", "hand") and v is not None)
    leg_rec = min(v for k, v in clear.items() if k in ("thigh", "shank", "foot") and v is not None)
    print("| level | group | n | beyond a person | arm clearance cm min (beyond) | leg clearance cm min (beyond) | "
          "slide per stance cm: median, max (beyond) | cycle s min-max (beyond) | knee / elbow speed deg/s max "
          "(beyond) | bone speed / fastest recorded max (beyond) | unlike every recorded walker | achieved / asked: "
          "median (min) | below 0.75 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    print(f"| recorded | all | {pop['walkers']} | | {arm_rec:.1f} | {leg_rec:.1f} | "
          f"{pop['stance_slide_median_cm']:.2f}, "
          f"{pop['stance_slide_max_cm']:.2f} | {pop['cycle_s'][0]:.3f}-{pop['cycle_s'][1]:.3f} | "
          f"{pop['knee_speed_deg_s']:.0f} / {pop['elbow_speed_deg_s']:.0f} | 1 | | | |")
    for m in sorted({e["m"] for e in stimuli if e["m"] is not None}):
        for g in ("tuned on", "held out"):
            es = [e for e in stimuli if e["m"] == m and group(e["walker"]) == g]
            if not es:
                continue
            by = lambda key: sum(key in e.get("beyond_by", []) for e in es)
            arm = min(min(v for k, v in e["clearance"].items() if k in ("upper_arm", "forearm", "hand")
                          and v is not None)
                      for e in es)
            leg = min(min(v for k, v in e["clearance"].items() if k in ("thigh", "shank", "foot") and v is not None)
                      for e in es)
            slides = [e["measures"]["stance_slide_cm"] for e in es]
            worst = max(e["measures"]["stance_slide_max_cm"] for e in es)
            cyc = [e["measures"]["cycle_s"] for e in es]
            kept = [e["achieved"]["kept"] for e in es if (e.get("achieved") or {}).get("kept") is not None]
            kept_txt = f"{np.median(kept):.3f} ({min(kept):.3f})" if kept and m != 0.0 else ""
            print(f"| {m:+g} | {g} | {len(es)} | {sum(bool(e.get('beyond')) for e in es)} | {arm:.1f} "
                  f"({sum(by(k + ' clearance') for k in ('upper_arm', 'forearm', 'hand'))}) | {leg:.1f} "
                  f"({sum(by(k + ' clearance') for k in ('thigh', 'shank', 'foot'))}) | {np.median(slides):.2f}, "
                  f"{worst:.2f} ({by('stance slide')}) | {min(cyc):.3f}-{max(cyc):.3f} ({by('cycle')}) | "
                  f"{max(e['measures']['knee_speed_max_deg_s'] for e in es):.0f} / "
                  f"{max(e['measures']['elbow_speed_max_deg_s'] for e in es):.0f} "
                  f"({by('knee speed') + by('elbow speed')}) | "
                  f"{max(e['speed_ratio'] for e in es):.3f} ({by('bone speed')}) | "
                  f"{sum(bool(e.get('unlike')) for e in es)} | "
                  f"{kept_txt} | {sum(k < 0.75 for k in kept) if kept and m != 0.0 else ''} |")
    # the recording shown as recorded
    print("\n| group | walkers | shown alone vs the take as recorded, cm p95: median (max) | max: median (max) | "
          "m = 0 vs the take, p95: median (max) | what closing took (seam gap) cm: median (max) |")
    print("|---|---|---|---|---|---|")
    import csv
    rows = {r["walker"]: r for r in csv.DictReader(open(path / "fidelity.csv")) if float(r["m"]) == 0.0}
    for g in ("tuned on", "held out"):
        ws = [w for w in names if group(w) == g]
        p95 = [originals[w]["taken"]["p95_cm"] for w in ws]
        mx = [originals[w]["taken"]["max_cm"] for w in ws]
        m0 = [float(rows[w]["taken_p95_cm"]) for w in ws]
        seam = [originals[w]["seam_cm"] for w in ws]
        print(f"| {g} | {len(ws)} | {np.median(p95):.2f} ({max(p95):.2f}) | {np.median(mx):.2f} ({max(mx):.2f}) | "
              f"{np.median(m0):.2f} ({max(m0):.2f}) | {np.median(seam):.2f} ({max(seam):.2f}) |")
    # one mean walk
    mean = [s.positions(w, -4.0) for w in s.targets if -4.0 in s.levels]
    if len(mean) > 1:
        a = np.stack(mean).astype(float)
        rms = np.sqrt(np.mean(np.sum((a - a[0]) ** 2, axis=-1), axis=(1, 2)))
        print(f"\nthe mean walk (m = -4) across {len(mean)} walkers: RMS distance to the first walker's "
              f"{np.median(rms):.4f} cm median, {rms.max():.4f} cm at most")
    print(f"\nplausibility: {man['plausibility']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--set", type=Path)
    ap.add_argument("--motions", type=Path, default=REAL_DATA)
    ap.add_argument("--reference", type=Path)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-person-"))
    if args.reference:
        ours, ref = [], []
        for k in range(args.rounds):
            ours.append(build(ROOT, args.motions, tmp / "ours", every=False))
            ref.append(build(args.reference, args.motions, tmp / "ref", every=False))
            print(f"round {k + 1}: ours {ours[-1]:.1f} s, reference {ref[-1]:.1f} s", flush=True)
        print(f"\nthe paper protocol's own build (8 targets): ours {spread(ours)}, reference {spread(ref)}, ratio of "
              f"medians {statistics.median(ours) / statistics.median(ref):.2f}\n")
    if args.set is None:
        args.set = tmp / "every"
        print(f"build with every take a target (one round): {build(ROOT, args.motions, args.set, every=True):.1f} s\n")
    tables(args.set)


if __name__ == "__main__":
    main()
