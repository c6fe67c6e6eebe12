"""How faithful each stimulus is to its walker.

For each target and level: the synthesised walk is put back through the gait space, and its scores
compared with the walker's: the scale ratio |alpha(stimulus)| / ((1 + m/4) |alpha(walker)|) should be
1 and the cosine between the two 1 (at m = -4, the mean walk, only the scale: it should be 0). At
m = 0 the stimulus should be the recorded loop the participant first sees: the same duration, the
same within-cycle timing (the mean joint distance after both loops are resampled to the same 100
phases) and no more foot skating.
"""
from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from synthesis import GaitCycleError, GaitSpace, Motion, PreparedWalk


@dataclass(frozen=True)
class Fidelity:
    """One stimulus against its walker. scale: |alpha(stimulus)| / |alpha(walker)|; scale_ratio:
    scale / (1 + m/4); cosine: of the two score vectors (both None at m = -4, and None where the
    stimulus was not re-projected). At m = 0 only: duration_error (stimulus / recorded - 1),
    joint_distance_cm (phase-normalised mean joint distance to the recorded loop, cm, both as
    synthesised, before the clean-up), skate_cm and skate_recorded_cm (mean foot skating per
    contact of the stimulus and of the recorded loop as shipped, cm)."""

    walker: str
    m: float
    scale: float | None = None
    scale_ratio: float | None = None
    cosine: float | None = None
    duration_error: float | None = None
    joint_distance_cm: float | None = None
    skate_cm: float | None = None
    skate_recorded_cm: float | None = None


def reprojection(space: GaitSpace, walk: PreparedWalk, motion: Motion, m: float) -> dict:
    """scale, scale_ratio and cosine of a synthesised walk put back through the space ({} when the
    space cannot take it back: no usable gait cycles, far outside the sample)."""
    own = space.scores(walk)
    try:
        back = space.scores(motion)
    except GaitCycleError:
        return {}
    scale = float(np.linalg.norm(back) / max(np.linalg.norm(own), 1e-12))
    expected = 1.0 + m / 4.0
    if abs(expected) < 1e-9:
        return {"scale": scale}
    cosine = float(own @ back / max(np.linalg.norm(own) * np.linalg.norm(back), 1e-12))
    return {"scale": scale, "scale_ratio": scale / expected, "cosine": cosine}


def phase_distance(a: np.ndarray, b: np.ndarray, phases: int = 100) -> float:
    """Mean point distance (cm) of two loops (F, P, 3) and (G, P, 3), each resampled to the same
    `phases` phases (frame F - 1 is followed by frame 0)."""
    def resample(x):
        f = np.arange(phases) * len(x) / phases
        lo = np.floor(f).astype(int)
        w = (f - lo)[:, None, None]
        return x[lo % len(x)] * (1 - w) + x[(lo + 1) % len(x)] * w
    return float(np.linalg.norm(resample(a) - resample(b), axis=-1).mean())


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
    return {"scale_error_median": q(ratio, np.median), "scale_error_max": q(ratio, np.max),
            "cosine_median": q(cos, np.median), "cosine_min": q(cos, np.min),
            "mean_walk_scale_max": q(mean_walk, np.max),
            "m0_walkers": len(m0), "m0_duration_error_max": q(dur, np.max),
            "m0_joint_distance_cm_median": q(dist, np.median), "m0_joint_distance_cm_max": q(dist, np.max),
            "m0_skate_excess_cm_median": q(excess, np.median), "m0_skate_excess_cm_max": q(excess, np.max)}


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def summary_line(s: dict) -> str:
    """One line for build_stimuli's output."""
    return (f"fidelity: re-projected scale off by {_fmt(s['scale_error_median'], '.1%')} median "
            f"(worst {_fmt(s['scale_error_max'], '.1%')}), cosine {_fmt(s['cosine_median'], '.3f')} median "
            f"(worst {_fmt(s['cosine_min'], '.3f')}), mean walk at {_fmt(s['mean_walk_scale_max'], '.1%')} of the "
            f"walker; m = 0 vs the recorded loop ({s['m0_walkers']} walkers): duration off by at most "
            f"{_fmt(s['m0_duration_error_max'], '.2%')}, joint distance {_fmt(s['m0_joint_distance_cm_median'], '.2f')} cm "
            f"median (worst {_fmt(s['m0_joint_distance_cm_max'], '.2f')}), skating "
            f"{_fmt(s['m0_skate_excess_cm_median'], '+.2f')} cm median")


def markdown(rows: list[Fidelity]) -> list[str]:
    """The fidelity section of quality.md: per level, medians and worst cases."""
    lines = ["", "## Fidelity to the walker", "",
             "Re-projected: each target's stimulus put back through the gait space; scale ratio "
             "|alpha(stimulus)| / ((1 + m/4) |alpha(walker)|), 1 is exact; cosine of the two score vectors; "
             "at m = -4 the mean walk's scale (0 is exact). At m = 0, against the recorded loop: duration error, "
             "phase-normalised mean joint distance, foot skating (stimulus - recorded). Per stimulus: fidelity.csv.", "",
             "| m | n | scale ratio median (range) | cosine median (min) | m = 0: duration error max | "
             "joint distance cm median (max) | skating excess cm median (max) |",
             "|---|---|---|---|---|---|---|"]
    for m in sorted({r.m for r in rows}):
        group = [r for r in rows if r.m == m]
        ratio = _values(group, "scale_ratio") if m != -4.0 else _values(group, "scale")
        cos = _values(group, "cosine")
        cells = [f"{m:+g}", str(len(group)),
                 f"{np.median(ratio):.3f} ({ratio.min():.3f}-{ratio.max():.3f})" + (" (scale)" if m == -4.0 else "")
                 if ratio.size else "",
                 f"{np.median(cos):.4f} ({cos.min():.4f})" if cos.size else ""]
        if m == 0.0:
            dur, dist = np.abs(_values(group, "duration_error")), _values(group, "joint_distance_cm")
            ex = _values(group, "skate_cm") - _values(group, "skate_recorded_cm")
            cells += [f"{dur.max():.2%}", f"{np.median(dist):.3f} ({dist.max():.3f})",
                      f"{np.median(ex):+.2f} ({ex.max():+.2f})"]
        else:
            cells += ["", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
