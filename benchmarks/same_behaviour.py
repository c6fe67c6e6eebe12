"""Does this version behave as another one does? The check a redesign answers to (issue 48).

Run: python benchmarks/same_behaviour.py --reference DIR [--motions FOLDER]
  (DIR: a checkout of another version, e.g. made with `git worktree add ../ref <rev>`; FOLDER: the
  175 shared takes, ../shared/data/bandai-namco-walks by default).
Each version runs through its own commands (the console scripts its pyproject.toml names), in fresh
processes:
  1. build_stimuli on the demo protocol and on the paper protocol with the real takes: the digest of
     every stimulus file (the manifest apart, which names the code's version);
  2. run_session with --autopilot --offscreen on the demo set it built, subject 01: every column of
     every trial row but those read off the clock (rt, clicks, onset_time, the frame counts);
  3. analyze on one study of 8 sessions written once, by this version's test generator: every file of
     the report, byte for byte, with the lines that give the date or the software's version masked.
Prints one Markdown section (`same_behaviour`) saying, for each, same or not, and exits 1 when not.
Where two sets differ it says by how much: the largest difference of any joint position in its loops (cm) and
of any number in quality.csv, relative to its size (a change of arithmetic moves the last digits, a
change of behaviour more).
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

from common import set_digest  # benchmarks/, the folder of the script

ROOT = Path(__file__).resolve().parents[1]
CLOCK = {"rt", "clicks", "onset_time", "dropped_frames", "max_frame_interval_ms", "click_clock"}
# a report line that names when it was made or by which version of the code: the only lines allowed to differ
STAMP = re.compile(rb"(20\d\d-\d\d-\d\d[T ][\d:.+-]+|/CreationDate \(D:[^)]*\)|code SHA-256 [0-9a-f]{64}"
                   rb"|\"(Version|CodeSHA256|GitCommit)\"\s*:\s*\"[^\"]*\")")


def command(checkout: Path, name: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the console script `name` of `checkout` as its pyproject.toml defines it."""
    scripts = tomllib.loads((checkout / "pyproject.toml").read_text())["project"]["scripts"]
    module, func = scripts[name].split(":")
    code = f"import sys; from {module} import {func}; sys.exit({func}(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd or checkout, capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(checkout), OPENBLAS_NUM_THREADS="1"))


def rows(results: Path) -> list[dict]:
    tsv = next(results.rglob("*_beh.tsv"))
    with tsv.open(newline="") as f:
        return [{k: v for k, v in r.items() if k not in CLOCK} for r in csv.DictReader(f, delimiter="\t")]


def report(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(STAMP.sub(b"<stamp>", p.read_bytes())).hexdigest()[:16]
            for p in sorted(folder.rglob("*")) if p.is_file()}


def run_version(checkout: Path, work: Path, motions: Path) -> dict:
    work.mkdir(parents=True)
    out: dict = {}
    for name, extra in (("demo", []), ("paper", ["--motions", str(motions)])):
        protocol = checkout / "protocols" / f"{name}.toml"
        done = command(checkout, "build_stimuli", "--protocol", str(protocol), *extra, "--out", str(work / name),
                       "--quiet")
        out[f"{name} set"] = set_digest(work / name) if done.returncode == 0 else f"failed: {done.stderr[-300:]}"
    done = command(checkout, "run_session", "--subject", "01", "--protocol", str(checkout / "protocols" / "demo.toml"),
                   "--stimuli", str(work / "demo"), "--results", str(work / "results"), "--offscreen", "--autopilot",
                   "--speed", "20")
    out["autopilot session"] = rows(work / "results") if done.returncode == 0 else f"failed: {done.stderr[-300:]}"
    return out


def set_difference(a: Path, b: Path) -> str:
    """How far set `b` lies from set `a`: the walk files and quality.csv's numbers compared."""
    import numpy as np
    walks = sorted(p.name for p in (a / "walks").glob("*.npy"))
    if walks != sorted(p.name for p in (b / "walks").glob("*.npy")):
        return "not the same stimuli"
    worst = max(float(np.abs(np.load(a / "walks" / n) - np.load(b / "walks" / n)).max()) for n in walks)
    with (a / "quality.csv").open(newline="") as fa, (b / "quality.csv").open(newline="") as fb:
        pairs = [(x, y) for ra, rb in zip(csv.DictReader(fa), csv.DictReader(fb)) for x, y in zip(ra.values(),
                                                                                                     rb.values())]
    rel, other = 0.0, 0
    for x, y in pairs:
        try:
            fx, fy = float(x), float(y)
        except ValueError:
            other += x != y
            continue
        rel = max(rel, abs(fx - fy) / max(abs(fx), abs(fy), 1e-9))
    return (f"joint positions at most {worst:.2g} cm apart; quality.csv numbers at most {100 * rel:.2g} % apart"
            + (f", {other} words differ" if other else ""))


def rows_difference(a: list[dict], b: list[dict]) -> str:
    """Which columns of two sessions' rows differ, in how many rows, and by how much where numeric."""
    if len(a) != len(b):
        return f"{len(b)} rows against {len(a)}"
    said = []
    for column in a[0]:
        pairs = [(x.get(column), y.get(column)) for x, y in zip(a, b) if x.get(column) != y.get(column)]
        if not pairs:
            continue
        try:
            most = max(abs(float(x) - float(y)) for x, y in pairs)
            said.append(f"{column} in {len(pairs)} rows (at most {most:.2g} apart)")
        except (TypeError, ValueError):
            said.append(f"{column} in {len(pairs)} rows")
    new = [c for c in b[0] if c not in a[0]]
    if new:
        said.append(f"columns only in ours: {', '.join(new)}")
    return "; ".join(said) or "the same values"


def analyze_report(checkout: Path, study: Path, out: Path) -> dict | str:
    """Each version analyses the same folder (the report names it), into its own `out`."""
    done = command(checkout, "analyze", str(study), "--out", str(out), "--bootstrap", "400")
    return report(out) if done.returncode == 0 else f"failed: {done.stderr[-300:]}"


def _commit(checkout: Path) -> str:
    """The checkout's commit, and whether its working tree holds changes beside it."""
    head = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(checkout), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return (head.stdout.strip() or "not a git checkout") + (" with uncommitted changes" if dirty else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, required=True)
    ap.add_argument("--motions", type=Path, default=ROOT.parent / "shared" / "data" / "bandai-namco-walks")
    args = ap.parse_args()
    if not any(args.motions.glob("*.bvh")):
        sys.exit(f"the real takes are not at {args.motions}: give --motions")
    work = Path(tempfile.mkdtemp(prefix="same-behaviour-"))
    study = work / "study"
    subprocess.run([sys.executable, "-c", "import sys, numpy as np; from pathlib import Path; "
                    "from tests.analysis.test_analyze import noisy; noisy(Path(sys.argv[1]), np.random.default_rng(0))",
                    str(study)], cwd=ROOT, check=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    versions = {"ours": ROOT, "reference": args.reference.resolve()}
    found = {name: run_version(path, work / name, args.motions) for name, path in versions.items()}
    for name, path in versions.items():
        found[name]["analyze report"] = analyze_report(path, study, work / name / "report")
    lines = ["<!-- begin: same_behaviour -->",
             "`python benchmarks/same_behaviour.py --reference DIR`: each version's own commands in fresh processes; "
             "the stimulus sets' digests (every file but the manifest, which names the code's version), the trial "
             "rows of one seeded autopilot session (the columns read off the clock apart) and analyze's report on "
             f"one study, byte for byte with the date and the code's version masked. Ours: {_commit(ROOT)}; the "
             f"reference: {_commit(args.reference)}.", "",
             "| what | same | ours | reference |", "|---|---|---|---|"]
    same_all = True
    for what in found["ours"]:
        a, b = found["ours"][what], found["reference"][what]
        same = a == b and not str(a).startswith("failed")
        same_all &= same
        def show(v):
            return v if isinstance(v, str) else f"{len(v)} {'rows' if isinstance(v, list) else 'files'}"
        lines.append(f"| {what} | {'yes' if same else 'NO'} | {show(a)} | {show(b)} |")
        if not same and what.endswith(" set") and not str(a).startswith("failed") and not str(b).startswith("failed"):
            name = what.removesuffix(" set")
            lines.append(f"|  how far | | {set_difference(work / 'reference' / name, work / 'ours' / name)} | |")
        if not same and isinstance(a, list) and isinstance(b, list):
            lines.append(f"|  how far | | {rows_difference(b, a)} | |")
        if not same and isinstance(a, dict) and isinstance(b, dict):
            lines += [f"|  differs: {k} | | {a.get(k)} | {b.get(k)} |" for k in sorted(set(a) | set(b))
                      if a.get(k) != b.get(k)]
    lines.append("<!-- end: same_behaviour -->")
    print("\n".join(lines))
    shutil.rmtree(work, ignore_errors=True)
    return 0 if same_all else 1


if __name__ == "__main__":
    sys.exit(main())
