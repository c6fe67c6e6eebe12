"""How faithful each stimulus is to its walker, and what it is as a walk.

For each target and level: the synthesised walk is put back through the gait space, and its scores
compared with the walker's: the scale ratio |alpha(stimulus)| / ((1 + m/4) |alpha(walker)|) should be
1 and the cosine between the two 1 (at m = -4, the mean walk, only the scale: it should be 0); their
product is how much of the intended scaling survives in the scores: what the stimulus achieved. At
m = 0 the stimulus should be the recorded loop the participant first sees: the same duration, the
same within-cycle timing (the mean joint distance after both loops are resampled to the same 100
phases), the same knee and elbow angles and points, and no more foot skating.

Each row also carries the stimulus's measures as a walk (:mod:`stimuli.measures`), what the clean-up
changed, whether a limit of the synthesis bound, and why it lies beyond a person, if it does
(:mod:`stimuli.population`).
"""
from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from synthesis import GaitCycleError, GaitSpace, Motion, PreparedWalk
from synthesis.levels import level_scale

from .measures import ClipMeasures, Limb


@dataclass(frozen=True)
class Fidelity:
    """One stimulus against its walker. scale: |alpha(stimulus)| / |alpha(walker)|; scale_ratio:
    scale / (1 + m/4); cosine: of the two score vectors (both None at m = -4, and None where the
    stimulus was not re-projected); survival_scores: scale_ratio x cosine (for targets; the share
    of the asked-for exaggeration the scores hold, what the manifest's ``achieved.kept`` says); limits_bind: whether a
    limit of the synthesis changed the walk. The walk as shipped: the :class:`stimuli.measures.ClipMeasures` fields,
    speed_ratio (its fastest bone against the fastest recorded of that bone), cleanup_* (what the clean-up changed:
    points cm, knee and elbow degrees, largest), beyond ('; '-joined reasons it lies beyond a person,
    '' when it does not). At m = 0 only: duration_error (stimulus / recorded - 1), joint_distance_cm
    (phase-normalised mean joint distance to the recorded loop, cm, both as synthesised, before the
    clean-up), skate_cm and skate_recorded_cm (mean foot skating per contact of the stimulus and of
    the recorded loop as shipped, cm), recorded_angle_p95_deg / recorded_angle_max_deg and
    recorded_points_p95_cm (the shipped clip against the recorded loop, phase by phase: knee and
    elbow angles, points), seam_cm (how far apart the take's poses at the cut's ends were: what
    closing the loop took), floor_rise_cm_per_m (how far the take's floor rose per metre walked,
    levelled out: :func:`synthesis.inplace.level_floor`), original_taken_* and taken_* (the walk shown alone and the m
    = 0 clip against the take as recorded, before its loop was closed: body frame, 95th percentile and largest
    point distance, cm, :func:`as_taken`). Every row: achieved_share (how much of the walker's
    deviation from the mean walk the shipped clip holds; 1 + m/4 is asked, :func:`stimuli.build.achieved`)
    and achieved_m (the level that is: 4 (share - 1)), plausibility_cm (its farthest frame from every
    other recorded walker's, :mod:`stimuli.plausibility`)."""

    walker: str
    m: float
    scale: float | None = None
    scale_ratio: float | None = None
    cosine: float | None = None
    survival_scores: float | None = None
    limits_bind: bool | None = None
    knee_min_deg: float | None = None
    knee_max_deg: float | None = None
    elbow_min_deg: float | None = None
    elbow_max_deg: float | None = None
    knee_speed_max_deg_s: float | None = None
    elbow_speed_max_deg_s: float | None = None
    bone_speed_max_deg_s: float | None = None
    speed_ratio: float | None = None
    cycle_s: float | None = None
    cadence_steps_min: float | None = None
    stride_cm: float | None = None
    belt_speed_cm_s: float | None = None
    stance_slide_cm: float | None = None
    stance_slide_max_cm: float | None = None
    alternates: bool | None = None
    cleanup_points_p95_cm: float | None = None
    cleanup_points_max_cm: float | None = None
    cleanup_knee_max_deg: float | None = None
    cleanup_elbow_max_deg: float | None = None
    beyond: str = ""
    duration_error: float | None = None
    joint_distance_cm: float | None = None
    skate_cm: float | None = None
    skate_recorded_cm: float | None = None
    recorded_angle_p95_deg: float | None = None
    recorded_angle_max_deg: float | None = None
    recorded_points_p95_cm: float | None = None
    seam_cm: float | None = None
    floor_rise_cm_per_m: float | None = None
    original_taken_p95_cm: float | None = None
    original_taken_max_cm: float | None = None
    taken_p95_cm: float | None = None
    taken_max_cm: float | None = None
    achieved_share: float | None = None
    achieved_m: float | None = None
    plausibility_cm: float | None = None

    @classmethod
    def of(cls, walker: str, m: float, measures: ClipMeasures, speed_ratio: float, *, beyond: list[str],
           limits_bind: bool, cleanup: dict | None = None, **rest) -> "Fidelity":
        """A row from a stimulus's measures, clean-up changes ({points_p95_cm, points_max_cm,
        knee_max_deg, elbow_max_deg}) and the other fields by name."""
        if rest.get("scale_ratio") is not None and rest.get("cosine") is not None:
            rest["survival_scores"] = rest["scale_ratio"] * rest["cosine"]
        clean = {f"cleanup_{k}": v for k, v in (cleanup or {}).items()}
        return cls(walker, m, limits_bind=limits_bind, speed_ratio=speed_ratio, beyond="; ".join(beyond),
                   **vars(measures), **clean, **rest)


def reprojection(space: GaitSpace, walk: PreparedWalk, motion: Motion, m: float,
                 *, own: np.ndarray | None = None) -> dict:
    """scale, scale_ratio, cosine and share of a synthesised walk put back through the space ({} when
    the space cannot take it back: no usable gait cycles, far outside the sample). share: how much
    of the walker's deviation the walk's scores hold, alpha(walk) . alpha(own) / |alpha(own)|^2
    (1 + m/4 is what level m asks for), against `own` (K,) (the walker's m = 0 walk put back
    through the space, so that m = 0 is 1 whatever the pipeline's own error; None: the walker's
    scores)."""
    mine = space.scores(walk)
    try:
        back = space.scores(motion)
    except GaitCycleError:
        return {}
    ref = mine if own is None else own
    scale = float(np.linalg.norm(back) / max(np.linalg.norm(mine), 1e-12))
    share = float(ref @ back / max(float(ref @ ref), 1e-24))
    expected = level_scale(m)
    if abs(expected) < 1e-9:
        return {"scale": scale, "share": share}
    cosine = float(mine @ back / max(np.linalg.norm(mine) * np.linalg.norm(back), 1e-12))
    return {"scale": scale, "scale_ratio": scale / expected, "cosine": cosine, "share": share}


def resample_loop(x: np.ndarray, phases: int = 100) -> np.ndarray:
    """A loop (F, P, 3) at `phases` evenly spaced phases (frame F - 1 is followed by frame 0)."""
    f = np.arange(phases) * len(x) / phases
    lo = np.floor(f).astype(int)
    w = (f - lo)[:, None, None]
    return x[lo % len(x)] * (1 - w) + x[(lo + 1) % len(x)] * w


def phase_distance(a: np.ndarray, b: np.ndarray, phases: int = 100) -> float:
    """Mean point distance (cm) of two loops (F, P, 3) and (G, P, 3), each resampled to the same
    `phases` phases."""
    return float(np.linalg.norm(resample_loop(a, phases) - resample_loop(b, phases), axis=-1).mean())


def limb_difference(a: np.ndarray, b: np.ndarray, limb: Limb) -> np.ndarray:
    """(F,) degrees between a limb's far bone in two clips (F, P, 3) once their near bones are
    aligned (the least rotation): how differently the joint is bent, in size and in plane, frame by
    frame. Unlike the difference of two signed flexions it does not jump where a joint passes
    straight."""
    def unit(x):
        return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-9)
    ua, la = unit(a[:, limb.joint] - a[:, limb.top]), unit(a[:, limb.end] - a[:, limb.joint])
    ub, lb = unit(b[:, limb.joint] - b[:, limb.top]), unit(b[:, limb.end] - b[:, limb.joint])
    axis = np.cross(ub, ua)
    angle = np.arctan2(np.linalg.norm(axis, axis=1), np.sum(ub * ua, axis=1))
    turned = Rotation.from_rotvec(unit(axis) * angle[:, None]).apply(lb)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(turned, la), axis=1), np.sum(turned * la, axis=1)))


def limbs(parts) -> list[Limb]:
    """The knees' and then the elbows' limbs of a figure (a :class:`stimuli.quality.FigurePoints`)."""
    return [Limb(g.hip, g.knee, g.ankle) for g in parts.legs] + [Limb(r.shoulder, r.elbow, r.hand) for r in parts.arms]


def as_recorded(points: np.ndarray, recorded: np.ndarray, parts) -> dict:
    """A shipped clip against its walker's recorded loop, phase by phase (100 phases): knee and
    elbow angles (degrees; 95th percentile and largest difference, :func:`limb_difference`) and
    points (cm, 95th percentile)."""
    a, b = resample_loop(points), resample_loop(recorded)
    diffs = np.concatenate([limb_difference(a, b, limb) for limb in limbs(parts)])
    return {"recorded_angle_p95_deg": float(np.percentile(diffs, 95)), "recorded_angle_max_deg": float(diffs.max()),
            "recorded_points_p95_cm": float(np.percentile(np.linalg.norm(a - b, axis=-1), 95))}


def as_taken(points: np.ndarray, taken: np.ndarray, root: int) -> dict:
    """A shipped clip (F, P, 3) against its walker's cut as recorded (G, P, 3: the take's two cycles
    before the loop was closed), in the body frame (each point less the body root, frame by frame)
    and phase by phase (100 phases): the 95th percentile and the largest point distance (cm)."""
    a, b = resample_loop(points), resample_loop(taken)
    d = np.linalg.norm((a - a[:, root:root + 1]) - (b - b[:, root:root + 1]), axis=-1)
    return {"p95_cm": round(float(np.percentile(d, 95)), 4), "max_cm": round(float(d.max()), 4)}


def write_fidelity(folder: Path, rows: list[Fidelity]) -> None:
    names = [f.name for f in fields(Fidelity)]
    with open(folder / "fidelity.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for r in rows:
            writer.writerow(["" if v is None else (round(v, 6) if isinstance(v, float) else v)
                             for v in asdict(r).values()])


def _values(rows: list[Fidelity], key: str) -> np.ndarray:
    return np.array([getattr(r, key) for r in rows if getattr(r, key) is not None], dtype=float)


def summary(rows: list[Fidelity]) -> dict:
    """The headline numbers: medians and worst cases over the stimuli that have each figure."""
    ratio = np.abs(_values([r for r in rows if r.m not in (0.0, -4.0)], "scale_ratio") - 1)
    cos = _values([r for r in rows if r.m not in (0.0, -4.0)], "cosine")
    mean_walk = _values([r for r in rows if r.m == -4.0], "scale")
    m0 = [r for r in rows if r.m == 0.0]
    dur = np.abs(_values(m0, "duration_error"))
    dist = _values(m0, "joint_distance_cm")
    excess = _values(m0, "skate_cm") - _values(m0, "skate_recorded_cm")
    q = lambda x, f: float(f(x)) if x.size else None
    past = [r for r in rows if r.m > 0]
    free = [r for r in past if not r.limits_bind]
    angle_p95, angle_max = _values(m0, "recorded_angle_p95_deg"), _values(m0, "recorded_angle_max_deg")
    return {"survival_scores_median": q(_values(past, "survival_scores"), np.median),
            "survival_scores_where_no_limit_binds_min": q(_values(free, "survival_scores"), np.min),
            "stimuli_past_the_walker": len(past), "limits_bind": sum(bool(r.limits_bind) for r in past),
            "m0_angle_p95_deg_max": q(angle_p95, np.max), "m0_angle_max_deg": q(angle_max, np.max),
            "m0_points_p95_cm_max": q(_values(m0, "recorded_points_p95_cm"), np.max),
            "scale_error_median": q(ratio, np.median), "scale_error_max": q(ratio, np.max),
            "cosine_median": q(cos, np.median), "cosine_min": q(cos, np.min),
            "mean_walk_scale_max": q(mean_walk, np.max),
            "m0_walkers": len(m0), "m0_duration_error_max": q(dur, np.max),
            "m0_joint_distance_cm_median": q(dist, np.median), "m0_joint_distance_cm_max": q(dist, np.max),
            "m0_skate_excess_cm_median": q(excess, np.median), "m0_skate_excess_cm_max": q(excess, np.max)}


def markdown(rows: list[Fidelity]) -> list[str]:
    """The fidelity section of quality.md: per level, medians and worst cases."""
    lines = ["", "## Fidelity to the walker", "",
             "Re-projected: each target's stimulus put back through the gait space; scale ratio "
             "|alpha(stimulus)| / ((1 + m/4) |alpha(walker)|), 1 is exact; cosine of the two score vectors; "
             "at m = -4 the mean walk's scale (0 is exact). Kept: how much of the intended (1 + m/4) scaling of "
             "the walker's deviation survives in the scores (scale ratio x cosine: the achieved level over the "
             "asked, each stimulus's manifest entry ``achieved``), and in how many stimuli a limit of the synthesis "
             "bound. At m = 0, against the recorded loop: duration error, phase-normalised mean joint distance, knee "
             "and elbow angles (95th percentile, degrees), foot skating (stimulus - recorded). Per stimulus: "
             "fidelity.csv.", "",
             "| m | n | scale ratio median (range) | cosine median (min) | kept: scores median (min) | "
             "limits bound | m = 0: duration error max | joint distance cm median (max) "
             "| angles deg p95 (max) | skating excess cm median (max) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    span = lambda x, f=".3f": f"{np.median(x):{f}} ({x.min():{f}})" if x.size else ""
    for m in sorted({r.m for r in rows}):
        group = [r for r in rows if r.m == m]
        ratio = _values(group, "scale_ratio") if m != -4.0 else _values(group, "scale")
        cos = _values(group, "cosine")
        cells = [f"{m:+g}", str(len(group)),
                 f"{np.median(ratio):.3f} ({ratio.min():.3f}-{ratio.max():.3f})" + (" (scale)" if m == -4.0 else "")
                 if ratio.size else "",
                 f"{np.median(cos):.4f} ({cos.min():.4f})" if cos.size else "",
                 span(_values(group, "survival_scores")), str(sum(bool(r.limits_bind) for r in group))]
        if m == 0.0:
            dur, dist = np.abs(_values(group, "duration_error")), _values(group, "joint_distance_cm")
            ex = _values(group, "skate_cm") - _values(group, "skate_recorded_cm")
            p95, worst = _values(group, "recorded_angle_p95_deg"), _values(group, "recorded_angle_max_deg")
            cells += [f"{dur.max():.2%}", f"{np.median(dist):.3f} ({dist.max():.3f})",
                      f"{p95.max():.2f} ({worst.max():.2f})", f"{np.median(ex):+.2f} ({ex.max():+.2f})"]
        else:
            cells += ["", "", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
