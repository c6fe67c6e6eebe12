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
from core.atomic import new_folder
from core.commands import CommandError
from synthesis import GaitSpace, Motion
from synthesis.bvh import bvh_text
from synthesis.contacts import CONTACT_TOLERANCE_CM, STANCE_FLOOR_PERCENTILE
from synthesis.figure import capture_line
from synthesis.levels import level_of_scale, level_scale
from synthesis.timing import stride_length

from .clips import ClipMaker, changes, taken_points
from .fidelity import Fidelity, as_recorded, as_taken, phase_distance, write_fidelity
from .fidelity import markdown as fidelity_markdown
from .fidelity import summary as fidelity_summary
from .measures import ClipMeasures, measure_clip
from .plausibility import Plausibility
from .population import (
    BELOW_FLOOR_CM,
    CLEARANCE_TOLERANCE_CM,
    EXTENSION_DEG,
    SLIDE_MEDIAN_FACTOR,
    SPEED_MARGIN,
    Population,
    in_margin,
    refusal,
    verdict,
)
from .population import markdown as population_markdown
from .protocol import Protocol, protocol_hash
from .quality import TORSO_RADIUS_CM, Quality, measure
from .remake import Remaker
from .remake import markdown as remake_markdown
from .store import FORMAT, StimulusSet, foreign_folder, load, seal_of, sha256_file, stimulus_file
from .targets import AchievedLevels, choose_targets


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
    ds = synthesis.datasets.DATASETS[name]
    print(f"sample walks: the {name} data set ({ds.licence}; {ds.citation}), in {folder}", file=sys.stderr)
    walks = walks_from_folder(folder)
    return SampleWalks(walks.motions, walks.inputs, name)


def default_set_path(protocol: Protocol, label: str | None = None) -> Path:
    """Where build_stimuli puts a protocol's set when no --out is given."""
    return Path("stimulus-sets") / f"{protocol.study.name}-{label or protocol.stimuli.dataset}"


def code_fingerprint() -> str:
    """SHA-256 over the source of the packages a set is computed by, so that a code change
    (not only a version bump) makes an existing set out of date."""
    h = hashlib.sha256()
    for pkg in (Path(synthesis.__file__).parent, Path(__file__).parent):
        for f in sorted(pkg.glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _input_key(protocol: Protocol, walks: SampleWalks, targets, fix_feet: bool, *, fix_arms: bool) -> str:
    # a set is made from the protocol's [stimuli] alone: the run's sections (timing, display, its text
    # and language, the online platform) never make it stale
    stimuli = hashlib.sha256(json.dumps(protocol.stimuli.model_dump(), sort_keys=True).encode()).hexdigest()
    blob = {"format": FORMAT, "version": synthesis.__version__, "code": code_fingerprint(),
            "stimuli": stimuli, "inputs": [(i["name"], i["sha256"]) for i in walks.inputs],
            "targets": targets, "fix_feet": fix_feet, "fix_arms": fix_arms}
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()


def build_set(protocol: Protocol, walks: SampleWalks, out: str | Path, targets: list[str] | None = None,
              *, fix_feet: bool | None = None, fix_arms: bool | None = None, force: bool = False,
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
    key = _input_key(protocol, walks, targets, fix, fix_arms=arms)
    if _manifest_key(out) == key:  # up to date: read it, with no lock (the folder may be read-only)
        return load(out), "up to date"
    if space is not None:
        _check_space(space, protocol, walks)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _build_lock(out):
        return _build_locked(protocol, walks, out, key, targets=targets, fix=fix, arms=arms, force=force,
                             progress=progress, space=space)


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


def _build_locked(protocol, walks, out: Path, key: str, *, targets, fix: bool, arms: bool, force: bool,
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
        _write_set(tmp, _compute_set(protocol, walks, key, targets, fix_feet=fix, fix_arms=arms, progress=progress,
                                     space=space))
    return load(out), "built"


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


def _entry(walker: str, m: float | None, rel: str, pts: np.ndarray, *, rate: float, stride: float, quality: Quality,
           measures: ClipMeasures, speed_ratio: float, **extra) -> dict:
    """A stimulus's manifest entry."""
    return {"id": Path(rel).stem, "walker": walker, "kind": "original" if m is None else "synthesised", "m": m,
            "file": rel, "frames": int(len(pts)), "duration_s": round(len(pts) / rate, 6),
            "stride_cm": round(float(stride), 4), "quality": quality.as_dict(),
            "measures": measures.as_dict(), "speed_ratio": round(speed_ratio, 4), **extra}


@dataclass
class _Making:
    """What making every walker's stimuli shares in one build."""

    space: GaitSpace
    maker: ClipMaker
    remaker: Remaker
    judge: Plausibility
    levels_read: AchievedLevels
    targets: list[str]
    levels: list[float]

    def recorded(self, w) -> tuple[dict, np.ndarray, dict]:
        """The walk the participant first sees alone: the recording, never cleaned. (entry, points, taken)"""
        maker, parts = self.maker, self.maker.figure.parts
        own = maker.recorded[w.name]
        taken = taken_points(w.raw, maker.rate, maker.figure.keep)
        entry = _entry(w.name, None, stimulus_file(w.name, None), own.points, rate=maker.rate, stride=w.stride,
                       quality=own.quality, measures=own.measures,
                       speed_ratio=maker.population.speed_ratio(own.speeds), clearance=own.clearance.as_dict(),
                       taken=as_taken(own.points, taken, parts.root), seam_cm=round(w.seam_cm, 4))
        return entry, own.points, taken

    def level(self, w, m: float, made, taken) -> tuple[dict, Fidelity]:
        """One stimulus of walker `w` at level `m` (the remaker's clip, judgement and remake): its
        manifest entry and its fidelity row."""
        clip, judged, remade = made
        maker, space = self.maker, self.space
        figure, parts, rate = maker.figure, maker.figure.parts, maker.rate
        own = maker.recorded[w.name]
        syn, raw, pts = clip.syn, clip.raw, clip.points
        stride = stride_length(syn.motion.positions(), space.root_, space.feet_, syn.motion.fps)
        extra = {}
        if pts is not raw:
            extra = {"quality_before_fix": measure(raw, parts, rate, maker.floor, loop_jump=clip.jump).as_dict(),
                     "cleanup": changes(raw, pts, parts),
                     "measures_before_fix": measure_clip(raw, parts, figure.parents, rate)[0].as_dict()}
        if remade is not None:
            extra["remade"] = remade.as_dict()
        why = judged.why
        far = float(self.judge.distances(pts, parts.root, rate, w.name).max())
        # the level it achieved: its scores against the walker's (a distractor's m = 0 is the walker)
        target = w.name in self.targets
        rep = {} if not target else self.levels_read.read(w, m, None if remade is None else syn.motion)
        share = rep.get("share", 1.0 if m == 0.0 else None)
        level = None if share is None else {"share": round(share, 6), "m": round(level_of_scale(share), 6),
                                            "kept": None if m == -4.0 else round(share / level_scale(m), 6)}
        limits = {"binds": syn.binds, "joints": syn.limited.changed, "duration_factor": round(syn.duration_factor, 6),
                  "timing_share": round(syn.timing_share, 6)}
        speed_ratio = maker.population.speed_ratio(judged.speeds)
        entry = _entry(w.name, m, stimulus_file(w.name, m), pts, rate=rate, stride=stride, quality=judged.quality,
                       measures=judged.measures, speed_ratio=speed_ratio, limits=limits, beyond=list(why.values()),
                       beyond_by=list(why), achieved=level, clearance=judged.clearance.as_dict(),
                       plausibility_cm=round(far, 4), unlike=far > self.judge.limit_cm,
                       in_margin=in_margin(judged.measures, judged.speeds, maker.population), **extra)
        row = {"measures": judged.measures, "speed_ratio": speed_ratio, "beyond": list(why.values()),
               "limits_bind": syn.binds, "cleanup": extra.get("cleanup"), "plausibility_cm": far,
               "achieved_share": share, "achieved_m": None if share is None else level_of_scale(share)}
        if target:
            row.update({k: v for k, v in rep.items() if k != "share"})
        if m == 0.0:
            shown = as_taken(own.points, taken, parts.root)
            row.update(duration_error=len(pts) / len(own.points) - 1,
                       joint_distance_cm=phase_distance(raw, own.points),
                       skate_cm=judged.quality.foot_skate_cm, skate_recorded_cm=own.quality.foot_skate_cm,
                       seam_cm=w.seam_cm, floor_rise_cm_per_m=round(w.floor_rise, 4),
                       original_taken_p95_cm=shown["p95_cm"], original_taken_max_cm=shown["max_cm"],
                       **{f"taken_{k}": v for k, v in as_taken(pts, taken, parts.root).items()},
                       **as_recorded(pts, own.points, parts))
        return entry, Fidelity.of(w.name, m, **row)


def _compute_set(protocol: Protocol, walks: SampleWalks, key: str, targets_override, *, fix_feet: bool, fix_arms: bool,
                 progress: bool, space: GaitSpace | None) -> ComputedSet:
    spec = protocol.stimuli
    if len(walks.motions) < protocol.figures:
        raise BuildError(f"{len(walks.motions)} sample walks cannot fill {protocol.figures} figures")
    if space is None:
        space = GaitSpace(**_space_settings(protocol)).fit(walks.motions)
    maker = ClipMaker.of(space, float(spec.display_rate), fix_feet=fix_feet, fix_arms=fix_arms)
    levels_read = AchievedLevels(space, maker.synthesis)
    targets, passed_over = choose_targets(protocol, space, targets_override, levels_read=levels_read)
    originals = {n: (r.points, r.quality.loop_jump_cm) for n, r in maker.recorded.items()}
    judge = Plausibility.fit({n: r.points for n, r in maker.recorded.items()}, maker.figure.parts.root, maker.rate)
    making = _Making(space, maker, Remaker(maker), judge, levels_read, targets, list(spec.levels))
    arrays, stimuli, fidelity = {}, [], []
    for w in tqdm(space.walks_, desc="stimuli", unit="walker", disable=not progress):
        entry, points, taken = making.recorded(w)
        arrays[entry["file"]] = points.astype(np.float32)
        stimuli.append(entry)
        levels = making.levels if w.name in targets else [0.0]
        clips = {m: making.remaker.clip(w, m) for m in levels}
        for m, made in clips.items():
            entry, row = making.level(w, m, made, taken)
            arrays[entry["file"]] = made[0].points.astype(np.float32)
            stimuli.append(entry)
            fidelity.append(row)
    judged = verdict(stimuli)
    if passed_over:
        judged["line"] += (f"; {len(passed_over)} walkers passed over as targets, their levels not distinct "
                           "(quality.md)")
    if spec.extremes == "refuse" and judged["beyond"]:
        raise BuildError("the protocol's stimuli.extremes = \"refuse\" builds no set with a stimulus beyond a person "
                         "(\"flag\" builds it and says so); " + refusal(judged))
    manifest = _manifest(protocol, walks, key, making, fix_feet=fix_feet, fix_arms=fix_arms, stimuli=stimuli,
                         fidelity=fidelity, judged=judged, passed_over=passed_over)
    return ComputedSet(manifest, arrays, stimuli, fidelity, space, targets, originals, maker.figure.parents)


def _manifest(protocol: Protocol, walks: SampleWalks, key: str, making: _Making, *, fix_feet: bool, fix_arms: bool,
              stimuli: list[dict], fidelity: list, judged: dict, passed_over) -> dict:
    """The set's manifest (the schema in stimuli/store.py), its seal added when it is written."""
    spec, space, maker, judge, targets = protocol.stimuli, making.space, making.maker, making.judge, making.targets
    figure, parts, rate, floor, names = maker.figure, maker.figure.parts, maker.rate, maker.floor, space.names_
    fit = space.stride_fit_
    return {
        "format": FORMAT,
        "software": {"name": "gait-exaggeration", "version": synthesis.__version__, "code_sha256": code_fingerprint()},
        "key": key,
        "protocol": {"path": protocol.path, "sha256": protocol.sha256, "settings_sha256": protocol_hash(protocol),
                     "settings": protocol.content()},
        "inputs": [dict(i, capture=space.captures_[i["name"]].as_dict() if i["name"] in space.captures_ else None)
                   for i in walks.inputs],
        "capture": capture_line(space.captures_.values()) + _once_line(space),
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
                       "figure_height_cm": round(maker.height, 4),
                       "arm_least_cm": [round(float(v), 4) for v in maker.arm_least],
                       "leg_least_cm": np.round(maker.leg_least, 4).tolist()},
        "skeleton": {"points": figure.names, "parents": figure.parents, "units": "cm", "up": "+Y", "facing": "+Z",
                     "floor_cm": round(floor, 4), "root": parts.root, "neck": parts.neck,
                     "feet": [[leg.ankle, leg.toes] for leg in parts.legs], "hands": list(parts.hands)},
        "space": {"walkers": len(names), "reference": names[space.reference_], "components": len(space.components_),
                  "explained_variance_ratio": [round(float(v), 8) for v in space.explained_variance_ratio_],
                  "pose": spec.pose, "timing": spec.timing, "skipped": space.skipped_},
        "stride_fit": {"slope_s_per_cm": fit.slope, "intercept_s": fit.intercept, "r2": fit.r2, "n": fit.n},
        "fidelity": fidelity_summary(fidelity),
        "population": maker.population.as_dict(),
        "plausibility": judge.as_dict(),
        "verdict": judged,
        "targets_passed_over": passed_over,
        "walkers": [{"name": w.name, "target": w.name in targets, "pc1": round(float(space.scores_[i, 0]), 6),
                     "pc2": round(float(space.scores_[i, 1]), 6) if space.scores_.shape[1] > 1 else 0.0,
                     "duration_s": round(w.duration, 6), "stride_cm": round(w.stride, 4), "one_cycle_twice": w.once}
                    for i, w in enumerate(space.walks_)],
        "stimuli": stimuli,
    }


def _once_line(space: GaitSpace) -> str:
    once = [w.name for w in space.walks_ if w.once]
    return f"; {len(once)} short passes of one whole cycle, each played twice: {', '.join(once)}" if once else ""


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
                   more_lines=remake_markdown(built.stimuli,
                                   built.manifest["targets_passed_over"]) + population_markdown(built.stimuli, pop)
                   + fidelity_markdown(built.fidelity))
    write_fidelity(folder, built.fidelity)
    from .plots import write_figures
    write_figures(folder / "figures", built.space, built.targets, built.originals, arrays=built.arrays,
                  parents=built.parents,
                  levels=built.manifest["protocol"]["settings"]["stimuli"]["levels"])
    built.manifest["seal"] = seal_of(built.manifest)
    (folder / "manifest.json").write_text(json.dumps(built.manifest, indent=1))


def _write_quality(folder: Path, table: list[dict], fix: bool, verdict: str, *, more_lines: list[str]) -> None:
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
             "foot skating per contact (cm, overground frame, contact by height), the lowest point over "
             "the floor (cm), "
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
