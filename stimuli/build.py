"""Build a stimulus set: fit the gait space, synthesise every stimulus, check it, write it safely."""
from __future__ import annotations

import contextlib
import csv
import fcntl
import hashlib
import io
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

import synthesis
from synthesis import GaitSpace, Motion, Pose
from synthesis.bvh import bvh_text
from synthesis.clearance import Arm, clear_torso
from synthesis.contacts import Leg, pin_feet
from synthesis.timing import stride_length

from .fidelity import Fidelity, markdown as fidelity_markdown, phase_distance, reprojection, write_fidelity
from .fidelity import summary as fidelity_summary
from .protocol import Protocol, protocol_hash
from .quality import TORSO_RADIUS_CM, FigurePoints, measure
from .store import FORMAT, StimulusSet, load, new_folder, seal_of, sha256_file, stimulus_file


class BuildError(RuntimeError):
    """A set cannot be built as asked (the message says why and what to do)."""


@dataclass(frozen=True)
class SampleWalks:
    """The sample walks and where they came from: inputs are [{name, sha256, source}]."""

    motions: list[Motion]
    inputs: list[dict]
    label: str


def walks_from_folder(folder: str | Path) -> SampleWalks:
    folder = Path(folder)
    motions = synthesis.read_bvh_folder(folder)
    inputs = [{"name": p.stem, "sha256": sha256_file(p), "source": str(p)} for p in sorted(folder.glob("*.bvh"))]
    return SampleWalks(motions, inputs, folder.name)


def walks_from_dataset(name: str, protocol: Protocol) -> SampleWalks:
    if name == "demo":
        n, seed = protocol.stimuli.demo_walkers, protocol.stimuli.seed
        motions = synthesis.demo_walkers(n=n, seed=seed)
        inputs = [{"name": m.name, "sha256": hashlib.sha256(bvh_text(m).encode()).hexdigest(),
                   "source": f"synthesis.demo_walkers(n={n}, seed={seed}) (synthetic)"} for m in motions]
        return SampleWalks(motions, inputs, "demo")
    folder = synthesis.datasets.fetch(name)
    walks = walks_from_folder(folder)
    return SampleWalks(walks.motions, walks.inputs, name)


def default_set_path(protocol: Protocol, label: str | None = None) -> Path:
    """Where build_stimuli puts a protocol's set when no --out is given."""
    return Path("stimulus-sets") / f"{protocol.study.name}-{label or protocol.stimuli.dataset}"


def _figure_points(space: GaitSpace) -> tuple[np.ndarray, list[str], list[int], FigurePoints]:
    """Which of the FK points (joints then End Sites) a figure shows, their parents, and roles.

    Strict ancestors of the body root (a still dummy root) and zero-length End Sites are left out.
    """
    sk, root = space.skeleton_, space.root_
    ancestors = set()
    j = int(sk.parents[root])
    while j >= 0:
        ancestors.add(j)
        j = int(sk.parents[j])
    keep = [j for j in range(sk.n_joints) if j not in ancestors]
    names = [sk.names[j] for j in keep]
    point_of = {j: i for i, j in enumerate(keep)}
    parents = [point_of.get(int(sk.parents[j]), -1) for j in keep]
    end_of = {}
    for e, (par, off) in enumerate(zip(sk.end_sites, sk.end_offsets)):
        if np.linalg.norm(off) > 1e-6 and int(par) in point_of:
            end_of[e] = len(names)
            keep.append(sk.n_joints + e)
            names.append(f"{sk.names[par]}_end")
            parents.append(point_of[int(par)])
    hands = tuple(point_of[h] for h in sk.find_pair({"hand", "wrist"}, {"finger", "thumb"}))
    neck_joint = next((j for j in range(sk.n_joints) if "neck" in synthesis.skeleton.name_words(sk.names[j])), None)
    if neck_joint is None:
        raise BuildError(f"no joint named like 'neck' among {sk.names}; the torso check needs one")
    legs = []
    for f in space.feet_:
        knee = int(sk.parents[f])
        hip = int(sk.parents[knee])
        below = [i for i, p in enumerate(keep) if i != point_of[f] and _descends(sk, p, f)]
        toes = [c for c in sk.children(f) if c in point_of]
        if not toes:
            raise BuildError(f"foot joint {sk.names[f]} has no toe joint below it; the foot checks need one")
        legs.append(Leg(point_of[hip], point_of[knee], point_of[f], point_of[toes[0]], tuple(below)))
    arms = []
    for h in hands:
        elbow = parents[h]
        shoulder = parents[elbow] if elbow >= 0 else -1
        if shoulder < 0:
            raise BuildError(f"hand point {names[h]} has no elbow and shoulder above it; the torso check needs them")
        below = tuple(i for i, p in enumerate(keep) if i != h and _descends(sk, p, keep[h]))
        arms.append(Arm(shoulder, elbow, h, below))
    parts = FigurePoints(point_of[root], point_of[neck_joint], hands, tuple(legs), tuple(arms))
    return np.array(keep), names, parents, parts


def _descends(sk, point: int, joint: int) -> bool:
    j = point if point < sk.n_joints else int(sk.end_sites[point - sk.n_joints])
    while j >= 0:
        if j == joint:
            return True
        j = int(sk.parents[j])
    return False


def _loop(pose: Pose, rate: float, keep: np.ndarray) -> tuple[np.ndarray, float]:
    """A looping clip of figure points at `rate` Hz from a pose whose last frame repeats its first
    phase; returns (N, P, 3) float64 and the jump (cm) closed by spreading it over the loop."""
    n = max(2, int(round(pose.duration * rate)))
    frames = np.arange(n + 1) * (pose.n_frames - 1) / n
    pts = pose.sample(frames).positions(end_sites=True)[:, keep]
    residual = pts[-1] - pts[0]
    jump = float(np.linalg.norm(residual, axis=-1).mean())
    closed = pts[:-1] - (np.arange(n) / n)[:, None, None] * residual
    return closed, jump


def code_fingerprint() -> str:
    """SHA-256 over the source of the packages a set is computed by, so that a code change
    (not only a version bump) makes an existing set out of date."""
    h = hashlib.sha256()
    for pkg in (Path(synthesis.__file__).parent, Path(__file__).parent):
        for f in sorted(pkg.glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _input_key(protocol: Protocol, walks: SampleWalks, targets, fix_feet: bool, fix_arms: bool) -> str:
    blob = {"format": FORMAT, "version": synthesis.__version__, "code": code_fingerprint(),
            "protocol": protocol_hash(protocol), "inputs": [(i["name"], i["sha256"]) for i in walks.inputs],
            "targets": targets, "fix_feet": fix_feet, "fix_arms": fix_arms}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def build_set(protocol: Protocol, walks: SampleWalks, out: str | Path, targets: list[str] | None = None,
              fix_feet: bool | None = None, fix_arms: bool | None = None, force: bool = False,
              progress: bool = True) -> tuple[StimulusSet, str]:
    """Build (or find up to date) the stimulus set of a protocol; returns (set, 'built' | 'up to date').

    The set is written to a temporary folder beside `out` and renamed into place only when
    complete. An existing set built from the same inputs is left alone; one built from other
    inputs is replaced only with force=True. Builds of one `out` run one at a time (a lock file
    beside it), so concurrent builds neither clash nor delete each other's temporary folder.
    """
    out = Path(out)
    fix = protocol.stimuli.fix_feet if fix_feet is None else fix_feet
    arms = protocol.stimuli.fix_arms if fix_arms is None else fix_arms
    key = _input_key(protocol, walks, targets, fix, arms)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _build_lock(out):
        return _build_locked(protocol, walks, out, key, targets, fix, arms, force, progress)


@contextlib.contextmanager
def _build_lock(out: Path):
    """One build of `out` at a time: a second waits (and then usually finds the set up to date).
    The lock is released by the system when a build is killed."""
    with open(out.parent / f".{out.name}.lock", "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            print(f"waiting for another build of {out} to finish", file=sys.stderr)
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _build_locked(protocol, walks, out: Path, key: str, targets, fix: bool, arms: bool, force: bool,
                  progress: bool) -> tuple[StimulusSet, str]:
    if (out / "manifest.json").exists():
        try:
            old = json.loads((out / "manifest.json").read_text())
        except (OSError, json.JSONDecodeError):
            old = {}
        if old.get("key") == key:
            return load(out), "up to date"
        if not force:
            raise BuildError(f"{out} holds a stimulus set built from other inputs or settings; "
                             "pass --force to replace it, or choose another --out")
    elif out.exists() and any(out.iterdir()) and not force:
        raise BuildError(f"{out} exists and is not a stimulus set; pass --force to replace it")
    for stale in out.parent.glob(f".{out.name}.partial-*"):  # a killed build's (the lock says none is running)
        shutil.rmtree(stale, ignore_errors=True)
    with new_folder(out) as tmp:
        _write_set(tmp, _compute_set(protocol, walks, key, targets, fix, arms, progress))
    return load(out), "built"


def _choose_targets(protocol: Protocol, names: list[str], targets: list[str] | None) -> list[str]:
    wanted = targets if targets is not None else protocol.stimuli.targets
    if isinstance(wanted, int):
        if wanted > len(names) - protocol.trial.distractors:
            raise BuildError(f"stimuli.targets = {wanted} leaves fewer than trial.distractors = "
                             f"{protocol.trial.distractors} other walkers among {len(names)}")
        rng = np.random.default_rng(protocol.stimuli.seed)
        return sorted(rng.choice(names, size=wanted, replace=False).tolist())
    missing = [t for t in wanted if t not in names]
    if missing:
        raise BuildError(f"targets not among the sample walks: {', '.join(missing)}")
    return list(wanted)


@dataclass
class ComputedSet:
    """Everything a stimulus set holds, computed before anything is written.

    arrays: relative file -> (N, P, 3) float32 points; stimuli: the manifest's stimulus entries;
    fidelity: one row per target and level and per walker at m = 0.
    """

    manifest: dict
    arrays: dict[str, np.ndarray]
    stimuli: list[dict]
    fidelity: list[Fidelity]
    space: GaitSpace
    targets: list[str]
    originals: dict
    parents: list[int]


def _clean(pts: np.ndarray, parts: FigurePoints, rate: float, speed: float, fix_feet: bool,
           fix_arms: bool) -> np.ndarray:
    if fix_feet:
        pts = pin_feet(pts, list(parts.legs), speed, rate)
    if fix_arms:
        pts = clear_torso(pts, list(parts.arms), parts.root, parts.neck, TORSO_RADIUS_CM)
    return pts


def _compute_set(protocol: Protocol, walks: SampleWalks, key: str, targets_override, fix_feet: bool, fix_arms: bool,
                 progress: bool) -> ComputedSet:
    spec = protocol.stimuli
    if len(walks.motions) < protocol.figures:
        raise BuildError(f"{len(walks.motions)} sample walks cannot fill {protocol.figures} figures")
    space = GaitSpace(n_components=spec.components, pose=spec.pose, timing=spec.timing, on_error="skip",
                      feet=tuple(spec.feet) if spec.feet else None).fit(walks.motions)
    names = space.names_
    targets = _choose_targets(protocol, names, targets_override)
    keep, point_names, parents, parts = _figure_points(space)
    rate = float(spec.display_rate)
    fix = fix_feet or fix_arms
    originals = {w.name: _loop(w.cut, rate, keep) for w in space.walks_}
    # the floor: the 10th percentile of the lowest point over all recorded walks' frames
    floor = float(np.percentile(np.concatenate([c[..., 1].min(axis=1) for c, _ in originals.values()]), 10))
    arrays, stimuli, fidelity = {}, [], []
    bar = tqdm(space.walks_, desc="stimuli", unit="walker", disable=not progress)
    for w in bar:
        levels = spec.levels if w.name in targets else [0.0]
        jobs = [(None, originals[w.name], w.stride, None)]
        for m in levels:
            motion = space.exaggerate(w, m)
            stride = stride_length(motion.positions(), space.root_, space.feet_, motion.fps)
            jobs.append((m, _loop(Pose.from_motion(motion), rate, keep), stride, motion))
        shipped, back = {}, {}
        for m, (pts, jump), stride, motion in jobs:
            before = measure(pts, parts, rate, floor, jump)
            raw = pts
            extra = {}
            if fix:
                pts = _clean(pts, parts, rate, before.belt_speed_cm_s, fix_feet, fix_arms)
                extra["quality_before_fix"] = before.as_dict()
            quality = measure(pts, parts, rate, floor, jump) if fix else before
            rel = stimulus_file(w.name, m)
            arrays[rel] = pts.astype(np.float32)
            shipped[m] = (raw, arrays[rel], quality)
            stimuli.append({"id": Path(rel).stem, "walker": w.name, "kind": "original" if m is None else "synthesised",
                            "m": m, "file": rel, "frames": int(len(pts)), "duration_s": round(len(pts) / rate, 6),
                            "stride_cm": round(float(stride), 4), "quality": quality.as_dict(), **extra})
            if m is not None and w.name in targets:
                back[m] = reprojection(space, w, motion, m)
        at_m0 = {}
        if 0.0 in shipped:
            # timing and pose as synthesised (the clean-up's own changes are in quality.csv); skating as shipped
            (raw_rec, recorded, rec_quality), (raw_stim, stim, quality) = shipped[None], shipped[0.0]
            at_m0 = {"duration_error": len(stim) / len(recorded) - 1, "joint_distance_cm": phase_distance(raw_stim, raw_rec),
                     "skate_cm": quality.foot_skate_cm, "skate_recorded_cm": rec_quality.foot_skate_cm}
        fidelity += [Fidelity(w.name, m, **back.get(m, {}), **(at_m0 if m == 0.0 else {})) for m in levels]
    fit = space.stride_fit_
    manifest = {
        "format": FORMAT,
        "software": {"name": "gait-exaggeration", "version": synthesis.__version__, "code_sha256": code_fingerprint()},
        "key": key,
        "protocol": {"path": protocol.path, "sha256": protocol.sha256, "settings_sha256": protocol_hash(protocol),
                     "settings": protocol.content()},
        "inputs": walks.inputs,
        "dataset": walks.label,
        "display_rate": rate,
        "fix_feet": fix_feet,
        "fix_arms": fix_arms,
        "thresholds": {"torso_radius_cm": TORSO_RADIUS_CM, "contact_tolerance_cm": 1.0, "below_floor_cm": 0.5,
                       "floor": "10th percentile of the recorded walks' lowest point"},
        "skeleton": {"points": point_names, "parents": parents, "units": "cm", "up": "+Y", "facing": "+Z",
                     "floor_cm": round(floor, 4), "root": parts.root, "neck": parts.neck,
                     "feet": [[leg.ankle, leg.toes] for leg in parts.legs], "hands": list(parts.hands)},
        "space": {"walkers": len(names), "reference": names[space.reference_], "components": len(space.components_),
                  "explained_variance_ratio": [round(float(v), 8) for v in space.explained_variance_ratio_],
                  "pose": spec.pose, "timing": spec.timing, "skipped": space.skipped_},
        "stride_fit": {"slope_s_per_cm": fit.slope, "intercept_s": fit.intercept, "r2": fit.r2, "n": fit.n},
        "fidelity": fidelity_summary(fidelity),
        "walkers": [{"name": w.name, "target": w.name in targets, "pc1": round(float(space.scores_[i, 0]), 6),
                     "pc2": round(float(space.scores_[i, 1]), 6) if space.scores_.shape[1] > 1 else 0.0,
                     "duration_s": round(w.duration, 6), "stride_cm": round(w.stride, 4)}
                    for i, w in enumerate(space.walks_)],
        "stimuli": stimuli,
    }
    return ComputedSet(manifest, arrays, stimuli, fidelity, space, targets, originals, parents)


def _write_set(folder: Path, built: ComputedSet) -> None:
    """Write a computed set into `folder` (a fresh temporary folder)."""
    (folder / "walks").mkdir()
    for entry in built.stimuli:
        buf = io.BytesIO()
        np.save(buf, built.arrays[entry["file"]], allow_pickle=False)
        (folder / entry["file"]).write_bytes(buf.getvalue())
        entry["sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    fix = built.manifest["fix_feet"] or built.manifest["fix_arms"]
    _write_quality(folder, built.stimuli, fix, fidelity_markdown(built.fidelity))
    write_fidelity(folder, built.fidelity)
    from .figures import write_figures
    write_figures(folder / "figures", built.space, built.targets, built.originals, built.arrays, built.parents,
                  built.manifest["protocol"]["settings"]["stimuli"]["levels"])
    built.manifest["seal"] = seal_of(built.manifest)
    (folder / "manifest.json").write_text(json.dumps(built.manifest, indent=1))


def _write_quality(folder: Path, table: list[dict], fix: bool, fidelity_lines: list[str]) -> None:
    fields = list(table[0]["quality"])
    with open(folder / "quality.csv", "w", newline="") as f:
        writer = csv.writer(f)
        head = ["id", "walker", "kind", "m", "frames", "duration_s", "stride_cm"] + fields
        if fix:
            head += [f"{k}_before_fix" for k in fields]
        writer.writerow(head)
        for e in table:
            row = [e["id"], e["walker"], e["kind"], "" if e["m"] is None else e["m"], e["frames"], e["duration_s"],
                   e["stride_cm"]] + [e["quality"][k] for k in fields]
            if fix:
                row += [e["quality_before_fix"][k] for k in fields]
            writer.writerow(row)
    groups: dict[str, list[dict]] = {}
    for e in table:
        groups.setdefault("original" if e["m"] is None else f"m = {e['m']:+g}", []).append(e)
    lines = ["# Stimulus quality", "",
             "Per group: mean foot skating per contact (cm, overground frame), the lowest point over the floor (cm), "
             "frames with a point below the floor, frames with a hand inside the torso radius, loop jump closed (cm)."
             + (" Foot clean-up applied: before -> after." if fix else ""), "",
             "| stimuli | n | foot skate cm | lowest cm | frames below floor | hand-in-torso frames | loop jump cm |",
             "|---|---|---|---|---|---|---|"]
    for g, es in groups.items():
        q = [e["quality"] for e in es]
        skate = f"{np.mean([x['foot_skate_cm'] for x in q]):.2f}"
        if fix:
            skate = f"{np.mean([e['quality_before_fix']['foot_skate_cm'] for e in es]):.2f} -> {skate}"
        lines.append(f"| {g} | {len(es)} | {skate} | {min(x['lowest_cm'] for x in q):.2f} | "
                     f"{sum(x['below_floor_frames'] for x in q)} | {sum(x['hand_in_torso_frames'] for x in q)} | "
                     f"{np.mean([x['loop_jump_cm'] for x in q]):.2f} |")
    (folder / "quality.md").write_text("\n".join(lines + fidelity_lines) + "\n")
