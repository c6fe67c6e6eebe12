"""The recorded walkers' range, and whether each synthesised stimulus lies within a person's.

The range is measured on the original clips of a set (the recorded walks as the participant sees
them alone) with :mod:`stimuli.measures`, the rules below are this package's, and neither is what
the synthesis limits or the clean-up enforce: a stimulus beyond them is named in the set's verdict.

A synthesised stimulus is beyond a person when
- a knee or an elbow is extended more than EXTENSION_DEG past the most extended recorded one, or a
  knee flexed more than EXTENSION_DEG past the most flexed;
- a forearm is folded farther than any recorded (the elbow's largest flexion);
- a bone turns faster than SPEED_FACTOR times the fastest that bone turned in any recording;
- its gait cycle lies outside CYCLE_FACTORS times the recorded range;
- a point is more than BELOW_FLOOR_CM below the floor (or below the walker's own lowest point,
  where its recording walks lower);
- a hand comes nearer the spine line than the torso radius (or than the walker's own hand does in
  its recording, where that comes nearer);
- its feet do not alternate (a cycle without exactly one strike of each foot).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .measures import ClipMeasures
from .quality import TORSO_RADIUS_CM, Quality

EXTENSION_DEG = 5.0
SPEED_FACTOR = 1.5
CYCLE_FACTORS = (0.8, 1.25)
BELOW_FLOOR_CM = 0.5


@dataclass(frozen=True)
class Population:
    """The recorded walkers' range: (lowest, highest) of each measure over their original clips, and
    bone_speed_deg_s: per figure point, the fastest its bone turned (degrees per second)."""

    walkers: int
    knee_deg: tuple[float, float]
    elbow_deg: tuple[float, float]
    bone_speed_deg_s: tuple[float, ...]
    cycle_s: tuple[float, float]
    cadence_steps_min: tuple[float, float]
    belt_speed_cm_s: tuple[float, float]
    stride_cm: tuple[float, float]
    stance_slide_cm: tuple[float, float]

    @classmethod
    def of(cls, measures: Sequence[ClipMeasures], speeds: Sequence[np.ndarray]) -> "Population":
        span = lambda lo, hi=None: (round(float(np.nanmin([getattr(m, lo) for m in measures])), 4),
                                    round(float(np.nanmax([getattr(m, hi or lo) for m in measures])), 4))
        return cls(len(measures), span("knee_min_deg", "knee_max_deg"), span("elbow_min_deg", "elbow_max_deg"),
                   tuple(round(float(v), 4) for v in np.max(np.stack(speeds), axis=0)), span("cycle_s"),
                   span("cadence_steps_min"), span("belt_speed_cm_s"), span("stride_cm"), span("stance_slide_cm"))

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def speed_ratio(self, speeds: np.ndarray) -> float:
        """The largest ratio of a clip's bone speeds (P,) to the fastest recorded of each bone."""
        pop = np.asarray(self.bone_speed_deg_s)
        ok = pop > 1e-6
        return float(np.max(speeds[ok] / pop[ok])) if ok.any() else 0.0


def beyond(m: ClipMeasures, speeds: np.ndarray, quality: Quality, own: Quality, pop: Population) -> list[str]:
    """Why a synthesised stimulus lies beyond a person (empty: it does not). m, speeds, quality: the
    stimulus as shipped; own: its walker's original clip."""
    why = []
    (k_lo, k_hi), (e_lo, e_hi) = pop.knee_deg, pop.elbow_deg
    if m.knee_min_deg < k_lo - EXTENSION_DEG:
        why.append(f"a knee extended to {m.knee_min_deg:.1f} deg (recorded: {k_lo:.1f} at most)")
    if m.knee_max_deg > k_hi + EXTENSION_DEG:
        why.append(f"a knee flexed to {m.knee_max_deg:.1f} deg (recorded: {k_hi:.1f} at most)")
    if m.elbow_min_deg < e_lo - EXTENSION_DEG:
        why.append(f"an elbow extended to {m.elbow_min_deg:.1f} deg (recorded: {e_lo:.1f} at most)")
    if m.elbow_max_deg > e_hi:
        why.append(f"a forearm folded to {m.elbow_max_deg:.1f} deg (recorded: {e_hi:.1f} at most)")
    ratio = pop.speed_ratio(speeds)
    if ratio > SPEED_FACTOR:
        why.append(f"a bone turning {ratio:.2f} times as fast as the fastest recorded")
    (c_lo, c_hi) = pop.cycle_s
    if not (CYCLE_FACTORS[0] * c_lo <= m.cycle_s <= CYCLE_FACTORS[1] * c_hi):
        why.append(f"a gait cycle of {m.cycle_s:.2f} s (recorded: {c_lo:.2f}-{c_hi:.2f})")
    floor = min(0.0, own.lowest_cm) - BELOW_FLOOR_CM
    if quality.lowest_cm < floor:
        why.append(f"a point {-quality.lowest_cm:.1f} cm below the floor")
    radius = min(TORSO_RADIUS_CM, own.hand_torso_cm)
    if quality.hand_torso_cm < radius - 0.1:
        why.append(f"a hand {quality.hand_torso_cm:.1f} cm from the spine line (inside the torso)")
    if not m.alternates:
        why.append("feet that do not alternate")
    return why


def verdict(stimuli: list[dict]) -> dict:
    """The set's verdict from its manifest entries: how many synthesised stimuli lie beyond a person,
    which (with the reasons), and one line saying so."""
    synthesised = [e for e in stimuli if e["m"] is not None]
    bad = [e for e in synthesised if e.get("beyond")]
    if not bad:
        line = f"all {len(synthesised)} synthesised stimuli within a person's range (the recorded walkers', measured from the figures)"
    else:
        shown = "; ".join(f"{e['id']}: {', '.join(e['beyond'])}" for e in bad[:3])
        line = (f"{len(bad)} of {len(synthesised)} synthesised stimuli beyond a person's range: {shown}"
                + (f"; and {len(bad) - 3} more" if len(bad) > 3 else "") + " (quality.md, fidelity.csv)")
    return {"synthesised": len(synthesised), "beyond": len(bad), "line": line,
            "stimuli": {e["id"]: e["beyond"] for e in bad}}


def markdown(stimuli: list[dict], pop: Population) -> list[str]:
    """The quality.md section on a person's range: the recorded walkers' range, then per level the
    synthesised stimuli's (as shipped) and what the clean-up changed."""
    rng = lambda lo, hi, f=".1f": f"{lo:{f}} to {hi:{f}}"
    lines = ["", "## A person's range", "",
             f"Measured from the figures' points ({pop.walkers} recorded walkers' original clips; stimuli as shipped), "
             "by rules neither the synthesis nor the clean-up enforces (stimuli/measures.py, stimuli/population.py): "
             "knee and elbow flexion (degrees, negative past straight), the fastest bone against the fastest recorded "
             "of that bone, gait cycle (s), cadence (steps/min), belt speed (cm/s), the flat foot's slide in mid-stance "
             "(cm per stance, gait events from the feet), and what the clean-up moved (points cm, angles degrees). "
             f"Beyond a person: a knee or elbow more than {EXTENSION_DEG:g} deg past the recorded extremes (a forearm "
             f"past the most folded), a bone over {SPEED_FACTOR:g} times the fastest, a cycle outside "
             f"{CYCLE_FACTORS[0]:g}-{CYCLE_FACTORS[1]:g} times the recorded range, a point under the floor, a hand in the "
             "torso, feet that do not alternate.", "",
             "| stimuli | n | beyond a person | knee deg | elbow deg | bone speed / fastest recorded | cycle s | "
             "cadence steps/min | belt speed cm/s | mid-stance slide cm median (max) | clean-up moved cm max | "
             "clean-up knee / elbow deg max |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines.append(f"| recorded walkers | {pop.walkers} | | {rng(*pop.knee_deg)} | {rng(*pop.elbow_deg)} | 1 | "
                 f"{rng(*pop.cycle_s, '.2f')} | {rng(*pop.cadence_steps_min, '.0f')} | {rng(*pop.belt_speed_cm_s, '.0f')} | "
                 f"{rng(*pop.stance_slide_cm, '.2f')} (range) | | |")
    levels = sorted({e["m"] for e in stimuli if e["m"] is not None})
    for m in levels:
        es = [e for e in stimuli if e["m"] == m]
        ms = lambda k: np.array([e["measures"][k] for e in es], dtype=float)
        clean = [e["cleanup"] for e in es if e.get("cleanup")]
        moved = f"{max(c['points_max_cm'] for c in clean):.2f}" if clean else "none"
        angles = f"{max(c['knee_max_deg'] for c in clean):.1f} / {max(c['elbow_max_deg'] for c in clean):.1f}" if clean \
            else "none"
        slide = ms("stance_slide_cm")
        lines.append(f"| m = {m:+g} | {len(es)} | {sum(bool(e.get('beyond')) for e in es)} | "
                     f"{rng(ms('knee_min_deg').min(), ms('knee_max_deg').max())} | "
                     f"{rng(ms('elbow_min_deg').min(), ms('elbow_max_deg').max())} | "
                     f"{max(e['speed_ratio'] for e in es):.2f} | {rng(np.nanmin(ms('cycle_s')), np.nanmax(ms('cycle_s')), '.2f')} | "
                     f"{rng(np.nanmin(ms('cadence_steps_min')), np.nanmax(ms('cadence_steps_min')), '.0f')} | "
                     f"{rng(np.nanmin(ms('belt_speed_cm_s')), np.nanmax(ms('belt_speed_cm_s')), '.0f')} | "
                     f"{np.nanmedian(slide):.2f} ({np.nanmax(slide):.2f}) | {moved} | {angles} |")
    return lines
