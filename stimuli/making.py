"""Computing a stimulus set: the space fitted, every walker's stimuli synthesised, cleaned up and
judged (on several workers where asked, :func:`core.jobs.map_jobs`), and the set's files written.
:mod:`stimuli.build` decides whether a set must be computed and puts it in place."""
from __future__ import annotations

import copy
import csv
import hashlib
import io
import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from core.jobs import effective_jobs, map_jobs, warm_up
from core.provenance import VERSION
from synthesis import GaitSpace
from synthesis.contacts import CONTACT_TOLERANCE_CM, STANCE_FLOOR_PERCENTILE
from synthesis.figure import capture_line
from synthesis.levels import level_of_scale, level_scale
from synthesis.timing import stride_length

from .build_errors import BuildError
from .clips import ClipMaker, changes, taken_points
from .fidelity import Fidelity, as_recorded, as_taken, phase_distance, write_fidelity
from .fidelity import markdown as fidelity_markdown
from .fidelity import summary as fidelity_summary
from .kept_sets import code_fingerprint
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
from .protocol import Protocol, protocol_hash, space_settings
from .quality import TORSO_RADIUS_CM, Quality, measure
from .remake import Remaker
from .remake import markdown as remake_markdown
from .sample import SampleWalks
from .store import FORMAT, seal_of, stimulus_file
from .targets import AchievedLevels, choose_targets, levels_met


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


def compute_set(protocol: Protocol, walks: SampleWalks, key: str, targets_override, *, fix_feet: bool, fix_arms: bool,
                 progress: bool, space: GaitSpace | None, how: tuple) -> ComputedSet:
    spec = protocol.stimuli
    if len(walks.inputs) < protocol.figures:
        raise BuildError(f"{len(walks.inputs)} sample walks cannot fill {protocol.figures} figures")
    n_jobs, cache = how
    warm_up(n_jobs, __name__)  # the workers start while the takes are read
    if space is None:
        space = GaitSpace(**space_settings(protocol), n_jobs=n_jobs, cache=cache).fit(walks.motions)
    maker = ClipMaker.of(space, float(spec.display_rate), fix_feet=fix_feet, fix_arms=fix_arms, n_jobs=n_jobs)
    # what the jobs are sent holds the space without its sample walks (40 of a paper set's 58 MB): each
    # job is given the walks it works on
    maker = replace(maker, space=_without_walks(space))
    levels_read = AchievedLevels(maker.space, maker.synthesis)
    met = lambda walks, levels: _levels_met(walks, levels, levels_read, maker, n_jobs=n_jobs)
    targets, passed_over = choose_targets(protocol, space, targets_override, levels_read=levels_read, met=met,
                                          ahead=effective_jobs(n_jobs))
    originals = {n: (r.points, r.quality.loop_jump_cm) for n, r in maker.recorded.items()}
    judge = Plausibility.fit({n: r.points for n, r in maker.recorded.items()}, maker.figure.parts.root, maker.rate)
    making = _Making(maker.space, maker, Remaker(maker), judge, levels_read, targets, list(spec.levels))
    arrays, stimuli, fidelity = {}, [], []
    with tqdm(total=len(space.walks_), desc="stimuli", unit="walker", disable=not progress) as bar:
        walks_made = map_jobs(_walker_stimuli, space.walks_, making, n_jobs=n_jobs, done=bar.update,
                              cost=lambda w: 1 + len(making.levels) * (w.name in targets))
    for made, rows in walks_made:
        for entry, points in made:
            arrays[entry["file"]] = points
            stimuli.append(entry)
        fidelity.extend(rows)
    judged = verdict(stimuli)
    if passed_over:
        judged["line"] += (f"; {len(passed_over)} walkers passed over as targets, their levels not distinct "
                           "(quality.md)")
    if spec.extremes == "refuse" and judged["beyond"]:
        raise BuildError("the protocol's stimuli.extremes = \"refuse\" builds no set with a stimulus beyond a person "
                         "(\"flag\" builds it and says so); " + refusal(judged))
    making.space = space  # the manifest names every sample walk
    manifest = _manifest(protocol, walks, key, making, fix_feet=fix_feet, fix_arms=fix_arms, stimuli=stimuli,
                         fidelity=fidelity, judged=judged, passed_over=passed_over)
    return ComputedSet(manifest, arrays, stimuli, fidelity, space, targets, originals, maker.figure.parents)


def _without_walks(space: GaitSpace) -> GaitSpace:
    slim = copy.copy(space)
    slim.walks_ = []
    return slim


def _levels_met(walks: list, levels: list[float], reader: AchievedLevels, maker: ClipMaker, *,
                n_jobs: int | None) -> list[str]:
    """:func:`stimuli.targets.levels_met` of each walk, in parallel, what each read kept for its stimuli."""
    done = map_jobs(_candidate, walks, reader, maker, levels, n_jobs=n_jobs)
    for why, read, made in done:
        reader.keep(read)
        maker.keep(made)
    return [why for why, _, _ in done]


def _candidate(walk, reader: AchievedLevels, maker: ClipMaker, levels: list[float]) -> tuple[str, dict, dict]:
    why = levels_met(reader, walk, levels)
    return why, reader.kept(walk.name), maker.kept(walk.name)


def _walker_stimuli(w, making: _Making) -> tuple[list[tuple[dict, np.ndarray]], list[Fidelity]]:
    """One walker's stimuli, [(manifest entry, (N, P, 3) float32 points)], the recording first, and
    its fidelity rows: its levels if it is a target, else m = 0 alone."""
    entry, points, taken = making.recorded(w)
    made, rows = [(entry, points.astype(np.float32))], []
    for m in making.levels if w.name in making.targets else [0.0]:
        clip = making.remaker.clip(w, m)
        entry, row = making.level(w, m, clip, taken)
        made.append((entry, clip[0].points.astype(np.float32)))
        rows.append(row)
    return made, rows


def _manifest(protocol: Protocol, walks: SampleWalks, key: str, making: _Making, *, fix_feet: bool, fix_arms: bool,
              stimuli: list[dict], fidelity: list, judged: dict, passed_over) -> dict:
    """The set's manifest (the schema in stimuli/store.py), its seal added when it is written."""
    spec, space, maker, judge, targets = protocol.stimuli, making.space, making.maker, making.judge, making.targets
    figure, parts, rate, floor, names = maker.figure, maker.figure.parts, maker.rate, maker.floor, space.names_
    fit = space.stride_fit_
    return {
        "format": FORMAT,
        "software": {"name": "gait-exaggeration", "version": VERSION, "code_sha256": code_fingerprint()},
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


def write_set(folder: Path, built: ComputedSet) -> None:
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
