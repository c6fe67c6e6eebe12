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
from synthesis.clearance import Arm, arm_distances, clear_arms, clear_legs, leg_distances
from synthesis.contacts import (CONTACT_TOLERANCE_CM, STANCE_FLOOR_PERCENTILE, Leg, contact_at, lift_feet, plant_feet,
                                stance_floor, walker_slide)
from synthesis.figure import capture_line
from synthesis.timing import stride_length

from .body import BodyPoints, Clearances, clearances, figure_height
from .fidelity import Fidelity, as_recorded, as_taken, limb_difference, limbs, markdown as fidelity_markdown
from .fidelity import phase_distance, reprojection, resample_loop
from .fidelity import summary as fidelity_summary, write_fidelity
from .measures import ClipMeasures, measure_clip
from .plausibility import Plausibility
from .population import (BELOW_FLOOR_CM, CLEARANCE_TOLERANCE_CM, EXTENSION_DEG, SLIDE_MEDIAN_FACTOR, SPEED_MARGIN,
                         Population, beyond, in_margin, refusal, verdict)
from .population import markdown as population_markdown
from .protocol import Protocol, protocol_hash
from .quality import TORSO_RADIUS_CM, FigurePoints, Quality, measure
from .store import FORMAT, StimulusSet, foreign_folder, load, new_folder, seal_of, sha256_file, stimulus_file
from synthesis.commands import CommandError

# the clean-up keeps arms this much (cm) farther from the spine than the recorded walkers come
CLEAR_MARGIN_CM = 0.5


class BuildError(CommandError, RuntimeError):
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
    inputs = [{"name": p.stem, "sha256": sha256_file(p), "source": str(p)} for p in synthesis.bvh_files(folder)]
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

    Every joint of the figure (:mod:`synthesis.figure`: its root is the body root, its joints have
    the figure's names) and its End Sites but zero-length ones; a joint's point is its index.
    """
    sk = space.skeleton_
    keep = list(range(sk.n_joints))
    names = list(sk.names)
    parents = [int(p) for p in sk.parents]
    for e, (par, off) in enumerate(zip(sk.end_sites, sk.end_offsets)):
        if np.linalg.norm(off) > 1e-6:
            keep.append(sk.n_joints + e)
            names.append(f"{sk.names[par]}_end")
            parents.append(int(par))
    below = lambda j: tuple(i for i, p in enumerate(keep) if i != j and sk.is_below(_joint_of(sk, p), j, inclusive=True))
    legs = tuple(Leg(sk.index(f"UpperLeg_{s}"), sk.index(f"LowerLeg_{s}"), sk.index(f"Foot_{s}"),
                     sk.index(f"Toes_{s}"), below(sk.index(f"Foot_{s}"))) for s in "LR")
    arms = tuple(Arm(sk.index(f"UpperArm_{s}"), sk.index(f"LowerArm_{s}"), sk.index(f"Hand_{s}"),
                     below(sk.index(f"Hand_{s}"))) for s in "LR")
    hands = (sk.index("Hand_L"), sk.index("Hand_R"))
    spine = (space.root_, sk.index("Spine"), sk.index("Chest"), sk.index("Neck"))
    return np.array(keep), names, parents, FigurePoints(space.root_, sk.index("Neck"), hands, legs, arms, spine)


def _standing(pts: np.ndarray, jump: float, parts: FigurePoints, contact: np.ndarray,
              times: np.ndarray) -> tuple[np.ndarray, float]:
    """A looping clip (N, P, 3) and its jump (as :func:`_loop` gives them) raised or lowered so that
    its feet stand at height 0 while they touch the floor (:func:`synthesis.contacts.stance_floor`):
    a capture's own floor height, or the sample's mean height a walk was made from, is no part of
    how it walks. contact: (R, 2, 2) its contact timing on the reference timeline; times: (R,)
    seconds into the clip of each reference frame."""
    n = len(pts)
    floor = stance_floor(pts, parts.legs, contact_at(contact, times, np.arange(n) / n * times[-1]))
    return pts - np.array([0.0, floor, 0.0]), jump


def _joint_of(sk, point: int) -> int:
    """The joint an FK point is (joints, then End Sites by their parent joint)."""
    return point if point < sk.n_joints else int(sk.end_sites[point - sk.n_joints])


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
    # a set is made from the protocol's [stimuli] alone: the run's sections (timing, display, its text
    # and language, the online platform) never make it stale
    stimuli = hashlib.sha256(json.dumps(protocol.stimuli.model_dump(), sort_keys=True).encode()).hexdigest()
    blob = {"format": FORMAT, "version": synthesis.__version__, "code": code_fingerprint(),
            "stimuli": stimuli, "inputs": [(i["name"], i["sha256"]) for i in walks.inputs],
            "targets": targets, "fix_feet": fix_feet, "fix_arms": fix_arms}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def build_set(protocol: Protocol, walks: SampleWalks, out: str | Path, targets: list[str] | None = None,
              fix_feet: bool | None = None, fix_arms: bool | None = None, force: bool = False,
              progress: bool = True, space: GaitSpace | None = None) -> tuple[StimulusSet, str]:
    """Build (or find up to date) the stimulus set of a protocol; returns (set, 'built' | 'up to date').

    The set is written to a temporary folder beside `out` and renamed into place only when
    complete. An existing set built from the same inputs is left alone; one built from other
    inputs is replaced only with force=True. Builds of one `out` run one at a time (a lock file
    beside it), so concurrent builds neither clash nor delete each other's temporary folder.

    space: a GaitSpace already fitted on these walks with the protocol's space settings, so that
    several sets of one sample share one fit (checked: its parameters against the protocol's, its
    walkers against the walks; a BuildError names what differs); None fits one.
    """
    out = Path(out)
    fix = protocol.stimuli.fix_feet if fix_feet is None else fix_feet
    arms = protocol.stimuli.fix_arms if fix_arms is None else fix_arms
    key = _input_key(protocol, walks, targets, fix, arms)
    if _manifest_key(out) == key:  # up to date: read it, with no lock (the folder may be read-only)
        return load(out), "up to date"
    if space is not None:
        _check_space(space, protocol, walks)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _build_lock(out):
        return _build_locked(protocol, walks, out, key, targets, fix, arms, force, progress, space)


def _space_settings(protocol: Protocol) -> dict:
    """The GaitSpace parameters a protocol's [stimuli] asks for."""
    spec = protocol.stimuli
    return dict(n_components=spec.components, pose=spec.pose, timing=spec.timing, on_error="skip",
                feet=tuple(spec.feet) if spec.feet else None, joint_map=spec.joint_map, unit=spec.unit, up=spec.up)


def _check_space(space: GaitSpace, protocol: Protocol, walks: SampleWalks) -> None:
    if not hasattr(space, "names_"):
        raise BuildError("the space given to build the set from is not fitted")
    params, default = space.get_params(), GaitSpace().get_params()
    # a space that would have stopped at a take it cannot use and did not is one that skipped none
    want = {**default, **_space_settings(protocol)}
    if not space.skipped_:
        want["on_error"] = params["on_error"]
    differ = [f"{k} = {params[k]!r} (the protocol's: {want[k]!r})" for k in want if params[k] != want[k]]
    if differ:
        raise BuildError(f"the space given was fitted with other settings than {protocol.path}'s [stimuli]: "
                         + "; ".join(differ))
    fitted = set(space.names_) | {name for name, _ in space.skipped_}
    names = {m.name for m in walks.motions}
    if fitted != names:
        raise BuildError(f"the space given was fitted on other walks than {walks.label}'s: "
                         f"{len(names - fitted)} of these not in it, {len(fitted - names)} in it not among these")


def _manifest_key(out: Path) -> str | None:
    try:
        return json.loads((out / "manifest.json").read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None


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
                  progress: bool, space: GaitSpace | None) -> tuple[StimulusSet, str]:
    foreign = foreign_folder(out, "manifest.json", "gait-stimuli/")
    if foreign:  # a results folder, a lab's files: never replaced, --force or not
        raise BuildError(f"{out} is not a stimulus set (it holds {', '.join(foreign)}); nothing is replaced, "
                         "with or without --force: choose another --out")
    if (out / "manifest.json").exists():
        if _manifest_key(out) == key:
            return load(out), "up to date"
        if not force:
            raise BuildError(f"{out} holds a stimulus set built from other inputs or settings; "
                             "pass --force to replace it, or choose another --out")
    for stale in out.parent.glob(f".{out.name}.partial-*"):  # a killed build's (the lock says none is running)
        shutil.rmtree(stale, ignore_errors=True)
    with new_folder(out) as tmp:
        _write_set(tmp, _compute_set(protocol, walks, key, targets, fix, arms, progress, space))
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


@dataclass(frozen=True)
class Walker:
    """What the clean-up and the verdict take from a walker's original clip (the recording, (F, P, 3)
    points): its quality (lowest point, belt speed, ...) and measures, its bones' speeds (P,), its
    capsule clearances (the verdict's, :mod:`stimuli.body`), and the least distance of each arm point
    from the trunk (8,) and between the legs' points (7, 7) (the clean-up's, :mod:`synthesis.clearance`)."""

    points: np.ndarray
    quality: Quality
    measures: ClipMeasures
    speeds: np.ndarray
    clearance: Clearances
    arm_least: np.ndarray
    leg_least: np.ndarray

    @classmethod
    def of(cls, pts: np.ndarray, jump: float, parts: FigurePoints, body: BodyPoints, parents: list[int], rate: float,
           floor: float, height: float) -> "Walker":
        quality = measure(pts, parts, rate, floor, jump)
        measures, speeds = measure_clip(pts, parts, parents, rate)
        hips = (parts.legs[0].hip, parts.legs[1].hip)
        arms = np.min([arm_distances(pts, arm, list(parts.spine), hips).min(axis=0) for arm in parts.arms], axis=0)
        return cls(pts, quality, measures, speeds, clearances(pts, body, height), arms,
                   leg_distances(pts, parts.legs).min(axis=0))


def _clean(pts: np.ndarray, parts: FigurePoints, rate: float, contact: np.ndarray, slide: np.ndarray, m: float,
           own: Walker, arm_least: np.ndarray, leg_least: np.ndarray, floor: float, fix_feet: bool,
           fix_arms: bool) -> np.ndarray:
    """The clean-up of one synthesised clip. contact: (F, 2, 2) its feet's contact timing (the walker's,
    exaggerated with the level); slide: (F, 2, 2, 2) how the walker's own feet move over the floor at
    each frame's phase (:func:`synthesis.contacts.walker_slide`). Feet move over the floor while they
    touch as the walker's own do, in proportion between the mean walk (standing still) and the
    walker (m = 0, as recorded) and fading again past it (half at m = 4; the recording's slide is no
    part of the walker to exaggerate) (:func:`synthesis.contacts.plant_feet`),
    a leg in the air is turned out where it would pass through the other, no foot goes below the floor
    (or the walker's own lowest point), and an arm is turned out at the shoulder where it would come
    nearer the spine line than the recorded walkers' arms (or the walker's own) do. arm_least (5,),
    leg_least (7, 7): the recorded walkers' least distances; between the mean walk (m = -4) and the
    walker (m = 0) the walker's own allowances count in proportion, so the mean walk is cleaned alike
    for every walker."""
    share = float(np.clip(1.0 + m / 4.0, 0.0, 1.0))
    blend = lambda pop, mine: pop + share * (np.minimum(pop, mine) - pop)
    if fix_feet:
        # the walker's own slide is no part of its individuality: it fades away from m = 0 both ways
        fades = 1.0 + m / 4.0 if m <= 0 else 1.0 / (1.0 + m / 4.0)
        pts, _ = plant_feet(pts, list(parts.legs), parts.root, contact, rate, max(fades, 0.0) * slide)
        pts = clear_legs(pts, parts.legs, blend(leg_least, own.leg_least), ~contact.any(axis=2), rate)
        pts = lift_feet(pts, list(parts.legs), floor + share * min(0.0, own.quality.lowest_cm), rate, contact)
    if fix_arms:
        hips = (parts.legs[0].hip, parts.legs[1].hip)
        pts = clear_arms(pts, list(parts.arms), list(parts.spine), hips, blend(arm_least, own.arm_least) + CLEAR_MARGIN_CM,
                         rate)
    return pts


def _changes(before: np.ndarray, after: np.ndarray, parts: FigurePoints) -> dict:
    """What the clean-up changed: points moved (cm, 95th percentile and largest) and knee and elbow
    angles (degrees, largest, :func:`stimuli.fidelity.limb_difference`)."""
    moved = np.linalg.norm(after - before, axis=-1)
    knees, elbows = [[float(limb_difference(after, before, limb).max()) for limb in group]
                     for group in (limbs(parts)[:2], limbs(parts)[2:])]
    return {"points_p95_cm": round(float(np.percentile(moved, 95)), 4), "points_max_cm": round(float(moved.max()), 4),
            "knee_max_deg": round(max(knees), 3), "elbow_max_deg": round(max(elbows), 3)}


def _taken(pose: Pose, rate: float, keep: np.ndarray) -> np.ndarray:
    """(N, P, 3) a walker's cut as recorded (before its loop was closed) at the phases its shown clip
    is sampled at (:func:`_loop`)."""
    n = max(2, int(round(pose.duration * rate)))
    return pose.sample(np.arange(n) * (pose.n_frames - 1) / n).positions(end_sites=True)[:, keep]


def _entry(walker: str, m: float | None, rel: str, pts: np.ndarray, rate: float, stride: float, quality: Quality,
           measures: ClipMeasures, speed_ratio: float, **extra) -> dict:
    """A stimulus's manifest entry."""
    return {"id": Path(rel).stem, "walker": walker, "kind": "original" if m is None else "synthesised", "m": m,
            "file": rel, "frames": int(len(pts)), "duration_s": round(len(pts) / rate, 6),
            "stride_cm": round(float(stride), 4), "quality": quality.as_dict(),
            "measures": measures.as_dict(), "speed_ratio": round(speed_ratio, 4), **extra}


def _compute_set(protocol: Protocol, walks: SampleWalks, key: str, targets_override, fix_feet: bool, fix_arms: bool,
                 progress: bool, space: GaitSpace | None) -> ComputedSet:
    spec = protocol.stimuli
    if len(walks.motions) < protocol.figures:
        raise BuildError(f"{len(walks.motions)} sample walks cannot fill {protocol.figures} figures")
    if space is None:
        space = GaitSpace(**_space_settings(protocol)).fit(walks.motions)
    names = space.names_
    targets = _choose_targets(protocol, names, targets_override)
    keep, point_names, parents, parts = _figure_points(space)
    rate = float(spec.display_rate)
    fix = fix_feet or fix_arms
    contacts = {w.name: space.contact_pattern(w) for w in space.walks_}
    originals = {w.name: _standing(*_loop(w.cut, rate, keep), parts, contacts[w.name], w.times)
                 for w in space.walks_}
    floor = 0.0  # every clip stands on its own stance feet, whatever sample or capture it came from
    body = BodyPoints.of(point_names)
    height = float(np.median([figure_height(c) for c, _ in originals.values()]))
    recorded = {n: Walker.of(pts, jump, parts, body, parents, rate, floor, height) for n, (pts, jump) in originals.items()}
    population = Population.of([r.measures for r in recorded.values()], [r.speeds for r in recorded.values()],
                               [r.clearance for r in recorded.values()])
    arm_least = np.min([r.arm_least for r in recorded.values()], axis=0)
    leg_least = np.min([r.leg_least for r in recorded.values()], axis=0)
    judge = Plausibility.fit({n: r.points for n, r in recorded.items()}, parts.root, rate)
    arrays, stimuli, fidelity = {}, [], []
    bar = tqdm(space.walks_, desc="stimuli", unit="walker", disable=not progress)
    for w in bar:
        own = recorded[w.name]
        rel = stimulus_file(w.name, None)
        arrays[rel] = own.points.astype(np.float32)
        taken = _taken(w.raw, rate, keep)
        # the walk the participant first sees alone is the recording: never cleaned
        stimuli.append(_entry(w.name, None, rel, own.points, rate, w.stride, own.quality, own.measures,
                              population.speed_ratio(own.speeds), clearance=own.clearance.as_dict(),
                              taken=as_taken(own.points, taken, parts.root), seam_cm=round(w.seam_cm, 4)))

        own_contact = contacts[w.name]

        def ship(m: float) -> tuple:
            syn = space.synthesise(w, m)
            raw, jump = _standing(*_loop(Pose.from_motion(syn.motion), rate, keep), parts, syn.contact, syn.times)
            # m = 0 is the walker as recorded (within a few millimetres): nothing to clean
            if not (fix and m != 0.0):
                return syn, raw, raw, jump
            contact = syn.contact_at(np.arange(len(raw)) / len(raw) * syn.times[-1])
            slide = walker_slide(own.points, w.times, own_contact, syn.times, len(raw), list(parts.legs))
            return syn, raw, _clean(raw, parts, rate, contact, slide, m, own, arm_least, leg_least, floor, fix_feet,
                                    fix_arms), jump
        levels = spec.levels if w.name in targets else [0.0]
        clips = {m: ship(m) for m in levels}
        own_back = space.scores(clips[0.0][0].motion) if w.name in targets else None
        for m, (syn, raw, pts, jump) in clips.items():
            motion = syn.motion
            stride = stride_length(motion.positions(), space.root_, space.feet_, motion.fps)
            before = measure(raw, parts, rate, floor, jump)
            extra = {}
            if pts is not raw:
                extra = {"quality_before_fix": before.as_dict(), "cleanup": _changes(raw, pts, parts),
                         "measures_before_fix": measure_clip(raw, parts, parents, rate)[0].as_dict()}
            quality = measure(pts, parts, rate, floor, jump) if extra else before
            measures, speeds = measure_clip(pts, parts, parents, rate)
            clear = clearances(pts, body, height)
            rel = stimulus_file(w.name, m)
            arrays[rel] = pts.astype(np.float32)
            why = beyond(measures, speeds, quality, clear, own.quality, own.clearance, population, rate)
            far = float(judge.distances(pts, parts.root, rate, w.name).max())
            # the level it achieved: its scores against the walker's (a distractor's m = 0 is the walker)
            rep = reprojection(space, w, motion, m, own_back) if w.name in targets else {}
            share = rep.get("share", 1.0 if m == 0.0 else None)
            level = None if share is None else {"share": round(share, 6), "m": round(4.0 * (share - 1.0), 6),
                                                "kept": None if m == -4.0 else round(share / (1.0 + m / 4.0), 6)}
            limits = {"binds": syn.binds, "joints": syn.limited.changed, "duration_factor": round(syn.duration_factor, 6),
                      "timing_share": round(syn.timing_share, 6)}
            stimuli.append(_entry(w.name, m, rel, pts, rate, stride, quality, measures, population.speed_ratio(speeds),
                                  limits=limits, beyond=list(why.values()), beyond_by=list(why), achieved=level,
                                  clearance=clear.as_dict(), plausibility_cm=round(far, 4), unlike=far > judge.limit_cm,
                                  in_margin=in_margin(measures, speeds, population),
                                  **extra))
            row = {"measures": measures, "speed_ratio": population.speed_ratio(speeds), "beyond": list(why.values()),
                   "limits_bind": syn.binds, "cleanup": extra.get("cleanup"), "plausibility_cm": far,
                   "achieved_share": share, "achieved_m": None if share is None else 4.0 * (share - 1.0)}
            if w.name in targets:
                row.update({k: v for k, v in rep.items() if k != "share"})
            if m == 0.0:
                shown = as_taken(own.points, taken, parts.root)
                row.update(duration_error=len(pts) / len(own.points) - 1,
                           joint_distance_cm=phase_distance(raw, own.points),
                           skate_cm=quality.foot_skate_cm, skate_recorded_cm=own.quality.foot_skate_cm,
                           seam_cm=w.seam_cm, floor_rise_cm_per_m=round(w.floor_rise, 4), original_taken_p95_cm=shown["p95_cm"], original_taken_max_cm=shown["max_cm"],
                           **{f"taken_{k}": v for k, v in as_taken(pts, taken, parts.root).items()},
                           **as_recorded(pts, own.points, parts))
            fidelity.append(Fidelity.of(w.name, m, **row))
    judged = verdict(stimuli)
    if spec.extremes == "refuse" and judged["beyond"]:
        raise BuildError("the protocol's stimuli.extremes = \"refuse\" builds no set with a stimulus beyond a person "
                         "(\"flag\" builds it and says so); " + refusal(judged))
    fit = space.stride_fit_
    manifest = {
        "format": FORMAT,
        "software": {"name": "gait-exaggeration", "version": synthesis.__version__, "code_sha256": code_fingerprint()},
        "key": key,
        "protocol": {"path": protocol.path, "sha256": protocol.sha256, "settings_sha256": protocol_hash(protocol),
                     "settings": protocol.content()},
        "inputs": [dict(i, capture=space.captures_[i["name"]].as_dict() if i["name"] in space.captures_ else None)
                   for i in walks.inputs],
        "capture": capture_line(space.captures_.values()),
        "dataset": walks.label,
        "display_rate": rate,
        "fix_feet": fix_feet,
        "fix_arms": fix_arms,
        "thresholds": {"torso_radius_cm": TORSO_RADIUS_CM, "contact_tolerance_cm": CONTACT_TOLERANCE_CM,
                       "below_floor_cm": BELOW_FLOOR_CM,
                       "floor": f"every clip's own stance feet: the {STANCE_FLOOR_PERCENTILE:g}th percentile of its "
                                "heels' and toes' heights while they touch",
                       "extension_deg": EXTENSION_DEG, "speed_margin": SPEED_MARGIN,
                       "clearance_tolerance_cm": CLEARANCE_TOLERANCE_CM, "slide_median_factor": SLIDE_MEDIAN_FACTOR,
                       "figure_height_cm": round(height, 4),
                       "arm_least_cm": [round(float(v), 4) for v in arm_least],
                       "leg_least_cm": np.round(leg_least, 4).tolist()},
        "skeleton": {"points": point_names, "parents": parents, "units": "cm", "up": "+Y", "facing": "+Z",
                     "floor_cm": round(floor, 4), "root": parts.root, "neck": parts.neck,
                     "feet": [[leg.ankle, leg.toes] for leg in parts.legs], "hands": list(parts.hands)},
        "space": {"walkers": len(names), "reference": names[space.reference_], "components": len(space.components_),
                  "explained_variance_ratio": [round(float(v), 8) for v in space.explained_variance_ratio_],
                  "pose": spec.pose, "timing": spec.timing, "skipped": space.skipped_},
        "stride_fit": {"slope_s_per_cm": fit.slope, "intercept_s": fit.intercept, "r2": fit.r2, "n": fit.n},
        "fidelity": fidelity_summary(fidelity),
        "population": population.as_dict(),
        "plausibility": judge.as_dict(),
        "verdict": judged,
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
    pop = Population.from_dict(built.manifest["population"])
    _write_quality(folder, built.stimuli, fix, built.manifest["verdict"]["line"],
                   population_markdown(built.stimuli, pop) + fidelity_markdown(built.fidelity))
    write_fidelity(folder, built.fidelity)
    from .figures import write_figures
    write_figures(folder / "figures", built.space, built.targets, built.originals, built.arrays, built.parents,
                  built.manifest["protocol"]["settings"]["stimuli"]["levels"])
    built.manifest["seal"] = seal_of(built.manifest)
    (folder / "manifest.json").write_text(json.dumps(built.manifest, indent=1))


def _write_quality(folder: Path, table: list[dict], fix: bool, verdict: str, more_lines: list[str]) -> None:
    fields = list(table[0]["quality"])
    measured = list(table[0]["measures"])
    with open(folder / "quality.csv", "w", newline="") as f:
        writer = csv.writer(f)
        head = ["id", "walker", "kind", "m", "frames", "duration_s", "stride_cm"] + fields
        if fix:
            head += [f"{k}_before_fix" for k in fields]
        head += [f"measured_{k}" for k in measured] + ["speed_ratio", "beyond"]
        writer.writerow(head)
        for e in table:
            row = [e["id"], e["walker"], e["kind"], "" if e["m"] is None else e["m"], e["frames"], e["duration_s"],
                   e["stride_cm"]] + [e["quality"][k] for k in fields]
            if fix:
                before = e.get("quality_before_fix", e["quality"])  # originals and m = 0 are never cleaned
                row += [before[k] for k in fields]
            row += [e["measures"][k] for k in measured] + [e["speed_ratio"], "; ".join(e.get("beyond", []))]
            writer.writerow(row)
    groups: dict[str, list[dict]] = {}
    for e in table:
        groups.setdefault("original" if e["m"] is None else f"m = {e['m']:+g}", []).append(e)
    lines = ["# Stimulus quality", "", f"**Verdict: {verdict}.** The independent measures against the recorded "
             "walkers' range are in \"A person's range\" below; the faithfulness of every stimulus to its walker in "
             "\"Fidelity to the walker\".", "",
             "Per group, by the clean-up's own rules (so not a check of it; the independent measures follow): mean "
             "foot skating per contact (cm, overground frame, contact by height), the lowest point over the floor (cm), "
             "frames with a point below the floor, frames with a hand inside the torso radius, loop jump closed (cm). "
             "The original clips (the recorded walks) and m = 0 (the walker) are never cleaned."
             + (" Clean-up applied to the other levels: before -> after." if fix else ""), "",
             "| stimuli | n | foot skate cm | lowest cm | frames below floor | hand-in-torso frames | loop jump cm |",
             "|---|---|---|---|---|---|---|"]
    for g, es in groups.items():
        q = [e["quality"] for e in es]
        skate = f"{np.mean([x['foot_skate_cm'] for x in q]):.2f}"
        if all("quality_before_fix" in e for e in es):
            skate = f"{np.mean([e['quality_before_fix']['foot_skate_cm'] for e in es]):.2f} -> {skate}"
        lines.append(f"| {g} | {len(es)} | {skate} | {min(x['lowest_cm'] for x in q):.2f} | "
                     f"{sum(x['below_floor_frames'] for x in q)} | {sum(x['hand_in_torso_frames'] for x in q)} | "
                     f"{np.mean([x['loop_jump_cm'] for x in q]):.2f} |")
    (folder / "quality.md").write_text("\n".join(lines + [""] + more_lines) + "\n")
