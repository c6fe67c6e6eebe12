"""The recorded walkers' range, and whether each synthesised stimulus lies within a person's.

The range is measured on the original clips of a set (the recorded walks as the participant sees
them alone) with :mod:`stimuli.measures` and :mod:`stimuli.body`; the rules below are this package's,
and none is what the synthesis limits or the clean-up enforce (the clean-up keeps arm points off the
spine line and holds feet by the walker's contact timing; these judge capsules and the feet's own
gait events). A synthesised stimulus is beyond a person when

- a knee or an elbow is extended more than EXTENSION_DEG past the most extended recorded one, or a
  knee flexed more than EXTENSION_DEG past the most flexed, or a forearm folded farther than any
  recorded (the elbow's largest flexion, FOLD_TOLERANCE_DEG for the files' precision);
- a knee or an elbow opens or closes faster, or a bone turns faster, than the fastest recorded (of
  that bone), by more than SPEED_MARGIN (the measuring margin: the synthesis keeps speeds between
  the frames of its reference timeline and the sample's as registered, these are measured between
  display frames of the figures; the verdict names every stimulus that uses the margin);
- its gait cycle lies outside the recorded range by more than half a display frame per cycle;
- a stance slides farther than the farthest-sliding recorded stance;
- an arm segment (upper arm, forearm, hand) comes nearer the torso or pelvis, a forearm nearer the
  trunk's axis, or one leg segment nearer the other leg's, than in any recorded walker's clip (capsules,
  :mod:`stimuli.body`; or than in the walker's own, where that comes nearer) by more than CLEARANCE_TOLERANCE_CM;
- a point is more than BELOW_FLOOR_CM below the floor (or below the walker's own lowest point,
  where its recording walks lower);
- its feet do not alternate (a cycle without exactly one strike of each foot).

Beside these rules, :mod:`stimuli.plausibility` names stimuli whose poses lie farther from every
other recorded walker's than any recorded walker's do: unlike anyone in the sample, which a
caricature may well be; the verdict names them apart and they never refuse a set.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .body import ARM_SEGMENTS, AXIS_SEGMENTS, LEG_SEGMENTS, Clearances
from .measures import ClipMeasures
from .quality import Quality

EXTENSION_DEG = 5.0
# the files are float32 and resampled to the display rate: a walker's own fold reads this much apart
FOLD_TOLERANCE_DEG = 0.5
SPEED_MARGIN = 0.05
# the fastest recorded walker's own m = 0 (its recording) reads this much faster through float32 points
SPEED_SAME = 1e-4
BELOW_FLOOR_CM = 0.5
# a walker's own stance (m = 0 is the recording) read back through the clip's angles and float32
# points: this much apart from the recording's (cm; 4e-5 seen)
SLIDE_TOLERANCE_CM = 0.01
CLEARANCE_TOLERANCE_CM = 0.5
# the median stance slide of a level may be this many times the recorded walkers' median
SLIDE_MEDIAN_FACTOR = 1.2
# the walk shown alone must lie this near the take as recorded (cm, 95th percentile, body frame)
TAKEN_P95_CM = 3.0
# a stimulus keeping less than this share of the exaggeration its level asks for is named
KEPT_LEAST = 0.75
# a stimulus whose achieved level falls this far (m) short of its nominal one is named, and a target
# whose adjacent levels achieve levels this near each other (m)
SHORT_M = 0.5
SAME_M = 0.1
_PAIRS = ARM_SEGMENTS + LEG_SEGMENTS + AXIS_SEGMENTS
_PAIR_WORDS = {"upper_arm": "an upper arm", "forearm": "a forearm", "hand": "a hand", "thigh": "a thigh",
               "shank": "a shank", "foot": "a foot",
               "forearm_axis": "a forearm"}
_PAIR_OF = {"upper_arm": "the torso", "forearm": "the torso", "hand": "the torso", "thigh": "the other thigh",
            "shank": "the other shank", "foot": "the other foot",
            "forearm_axis": "the trunk's axis (pelvis to neck)"}


def apart(a: float, b: float, digits: int = 1) -> tuple[str, str]:
    """Two numbers printed with the fewest decimals (at least `digits`) at which they read apart."""
    for d in range(digits, 7):
        sa, sb = f"{a:.{d}f}", f"{b:.{d}f}"
        if sa != sb:
            return sa, sb
    return f"{a:.6g}", f"{b:.6g}"


@dataclass(frozen=True)
class Population:
    """The recorded walkers' range over their original clips: (lowest, highest) of each measure;
    knee and elbow angle speeds and bone speeds (per figure point) the fastest recorded (degrees per
    second); stance_slide_median_cm / stance_slide_max_cm the median walker's median and the largest
    slide of any recorded stance (cm); clearance_cm per judged pair (:mod:`stimuli.body`) the least
    recorded (cm; None where no clip has that segment)."""

    walkers: int
    knee_deg: tuple[float, float]
    elbow_deg: tuple[float, float]
    knee_speed_deg_s: float
    elbow_speed_deg_s: float
    bone_speed_deg_s: tuple[float, ...]
    cycle_s: tuple[float, float]
    cadence_steps_min: tuple[float, float]
    belt_speed_cm_s: tuple[float, float]
    stride_cm: tuple[float, float]
    stance_slide_median_cm: float
    stance_slide_max_cm: float
    clearance_cm: dict

    @classmethod
    def of(cls, measures: Sequence[ClipMeasures], speeds: Sequence[np.ndarray],
           clearances: Sequence[Clearances]) -> "Population":
        span = lambda lo, hi=None: (round(float(np.nanmin([getattr(m, lo) for m in measures])), 4),
                                    round(float(np.nanmax([getattr(m, hi or lo) for m in measures])), 4))
        top = lambda k: round(float(np.nanmax([getattr(m, k) for m in measures])), 4)
        least = {}
        for k in _PAIRS:
            v = [getattr(c, k) for c in clearances if np.isfinite(getattr(c, k))]
            least[k] = round(float(min(v)), 4) if v else None
        return cls(len(measures), span("knee_min_deg", "knee_max_deg"), span("elbow_min_deg", "elbow_max_deg"),
                   top("knee_speed_max_deg_s"), top("elbow_speed_max_deg_s"),
                   tuple(round(float(v), 4) for v in np.max(np.stack(speeds), axis=0)), span("cycle_s"),
                   span("cadence_steps_min"), span("belt_speed_cm_s"), span("stride_cm"),
                   round(float(np.nanmedian([m.stance_slide_cm for m in measures])), 4), top("stance_slide_max_cm"),
                   least)

    @classmethod
    def from_dict(cls, d: dict) -> "Population":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def speed_ratio(self, speeds: np.ndarray) -> float:
        """The largest ratio of a clip's bone speeds (P,) to the fastest recorded of each bone."""
        pop = np.asarray(self.bone_speed_deg_s)
        ok = pop > 1e-6
        return float(np.max(speeds[ok] / pop[ok])) if ok.any() else 0.0


def beyond(m: ClipMeasures, speeds: np.ndarray, quality: Quality, clear: Clearances, *, own_quality: Quality,
           own_clear: Clearances, pop: Population, rate: float) -> dict[str, str]:
    """Why a synthesised stimulus lies beyond a person, by measure ({} when it does not). m, speeds,
    quality, clear: the stimulus as shipped; own_*: its walker's original clip; rate: the display rate."""
    why = {}
    (k_lo, k_hi), (e_lo, e_hi) = pop.knee_deg, pop.elbow_deg
    if m.knee_min_deg < k_lo - EXTENSION_DEG:
        a, b = apart(m.knee_min_deg, k_lo)
        why["knee extension"] = f"a knee extended to {a} deg (recorded: {b} at most)"
    if m.knee_max_deg > k_hi + EXTENSION_DEG:
        a, b = apart(m.knee_max_deg, k_hi)
        why["knee flexion"] = f"a knee flexed to {a} deg (recorded: {b} at most)"
    if m.elbow_min_deg < e_lo - EXTENSION_DEG:
        a, b = apart(m.elbow_min_deg, e_lo)
        why["elbow extension"] = f"an elbow extended to {a} deg (recorded: {b} at most)"
    if m.elbow_max_deg > e_hi + FOLD_TOLERANCE_DEG:
        a, b = apart(m.elbow_max_deg, e_hi)
        why["forearm folded"] = f"a forearm folded to {a} deg (recorded: {b} at most)"
    for what, got, most in (("knee speed", m.knee_speed_max_deg_s, pop.knee_speed_deg_s),
                            ("elbow speed", m.elbow_speed_max_deg_s, pop.elbow_speed_deg_s)):
        if got > (1 + SPEED_MARGIN) * most:
            a, b = apart(got, most, 0)
            why[what] = (f"{'a knee' if what == 'knee speed' else 'an elbow'} turning at {a} deg/s "
                         f"(recorded: {b} at most)")
    ratio = pop.speed_ratio(speeds)
    if ratio > 1 + SPEED_MARGIN:
        why["bone speed"] = f"a bone turning {ratio:.3f} times as fast as the fastest recorded"
    (c_lo, c_hi), slack = pop.cycle_s, 0.5 / rate
    if not (c_lo - slack <= m.cycle_s <= c_hi + slack):
        a, b = apart(m.cycle_s, c_lo if m.cycle_s < c_lo else c_hi, 3)
        why["cycle"] = f"a gait cycle of {a} s (recorded: {c_lo:.3f}-{c_hi:.3f})"
    if m.stance_slide_max_cm > pop.stance_slide_max_cm + SLIDE_TOLERANCE_CM:
        a, b = apart(m.stance_slide_max_cm, pop.stance_slide_max_cm, 2)
        why["stance slide"] = f"a foot sliding {a} cm in one stance (recorded: {b} at most)"
    for k in _PAIRS:
        got, recorded = getattr(clear, k), pop.clearance_cm.get(k)
        if recorded is None or not np.isfinite(got):
            continue
        least = min(recorded, getattr(own_clear, k))
        if got < least - CLEARANCE_TOLERANCE_CM:
            a, b = apart(got, least)
            why[f"{k} clearance"] = (f"{_PAIR_WORDS[k]} nearer {_PAIR_OF[k]} than any recorded walker's (clearance "
                                     f"{a} cm, recorded: {b} at least)")
    floor = min(0.0, own_quality.lowest_cm) - BELOW_FLOOR_CM
    if quality.lowest_cm < floor:
        why["floor"] = f"a point {-quality.lowest_cm:.1f} cm below the floor"
    if not m.alternates:
        why["alternation"] = "feet that do not alternate"
    return why


def verdict(stimuli: list[dict]) -> dict:
    """The set's verdict from its manifest entries: how many synthesised stimuli lie beyond a person,
    how many by each measure, and which (with the reasons); those the judges made again
    (:mod:`stimuli.remake`), by judge; and named apart: the stimuli unlike every recorded walker
    (:mod:`stimuli.plausibility`), those keeping less than KEPT_LEAST of the exaggeration their level
    asks for, those whose achieved m falls more than SHORT_M short of the nominal m, the targets whose
    adjacent levels achieve levels within SAME_M of each other, and the walkers whose walk shown
    alone lies farther than TAKEN_P95_CM from the take as recorded (a loop that could not close near
    its seam); and one line."""
    synthesised = [e for e in stimuli if e["m"] is not None]
    bad = [e for e in synthesised if e.get("beyond")]
    unlike = [e["id"] for e in synthesised if e.get("unlike")]
    short = [e["id"] for e in synthesised if (e.get("achieved") or {}).get("kept") is not None
             and e["m"] != 0.0 and e["achieved"]["kept"] < KEPT_LEAST]
    unclosed = [e["walker"] for e in stimuli if e["m"] is None and (e.get("taken") or {}).get("p95_cm",
                                                                                              0.0) > TAKEN_P95_CM]
    margin = [e["id"] for e in synthesised if e.get("in_margin") and not e.get("beyond")]
    remade = [e for e in synthesised if e.get("remade")]
    remade_by = Counter(k for e in remade for k in e["remade"]["by"])
    falls, same = _level_shortfalls(synthesised)
    by = Counter(k for e in bad for k in e.get("beyond_by", []))
    if not bad:
        line = (f"all {len(synthesised)} synthesised stimuli within a person's range (the recorded walkers', measured "
                "from the figures)")
    else:
        counts = ", ".join(f"{k} {n}" for k, n in by.most_common())
        line = f"{len(bad)} of {len(synthesised)} synthesised stimuli beyond a person's range ({counts})"
    if remade:
        line += (f"; {len(remade)} made again with less of their walker's deviation to get there (first found beyond "
                 "by: " + ", ".join(f"{k} {n}" for k, n in remade_by.most_common()) + ")")
    if falls:
        line += f"; {len(falls)} achieving a level more than {SHORT_M:g} short of their nominal m"
    if same:
        line += f"; {len(same)} targets with adjacent levels achieving the same m (within {SAME_M:g})"
    if unlike:
        line += (f"; {len(unlike)} unlike every recorded walker (poses farther from the others' than any recorded "
                 "walker's)")
    if short:
        line += f"; {len(short)} keeping less than {KEPT_LEAST:.0%} of the exaggeration their level asks for"
    if unclosed:
        line += (f"; {len(unclosed)} walkers not shown as recorded (their loop closes only {TAKEN_P95_CM:g} cm or "
                 "more away)")
    if margin:
        line += f"; {len(margin)} faster than the fastest recorded within the {100 * SPEED_MARGIN:g} % measuring margin"
    return {"synthesised": len(synthesised), "beyond": len(bad), "by_measure": dict(by.most_common()), "line": line,
            "stimuli": {e["id"]: e["beyond"] for e in bad}, "unlike": unlike, "short": short, "unclosed": unclosed,
            "margin": margin, "remade": {e["id"]: e["remade"]["by"] for e in remade},
            "remade_by": dict(remade_by.most_common()), "falls_short": falls, "same_levels": same}


def _level_shortfalls(synthesised: list[dict]) -> tuple[list[str], dict[str, list[list[float]]]]:
    """The stimuli whose achieved m falls more than SHORT_M short of their nominal m (towards the
    walker: an m > 0 below it, an m < 0 above it), and per target the pairs of adjacent nominal
    levels whose achieved levels lie within SAME_M of each other."""
    got = [(e["id"], e["walker"], e["m"], e["achieved"]["m"]) for e in synthesised
           if (e.get("achieved") or {}).get("m") is not None]
    falls = [i for i, _, m, a in got if (m > 0 and a < m - SHORT_M) or (m < 0 and a > m + SHORT_M)]
    same: dict[str, list[list[float]]] = {}
    for walker in sorted({w for _, w, _, _ in got}):
        levels = sorted((m, a) for _, w, m, a in got if w == walker)
        pairs = [[m0, m1] for (m0, a0), (m1, a1) in zip(levels, levels[1:]) if abs(a1 - a0) < SAME_M]
        if pairs:
            same[walker] = pairs
    return falls, same


def in_margin(m: ClipMeasures, speeds: np.ndarray, pop: Population) -> bool:
    """Whether a stimulus turns a knee, an elbow or a bone faster than the fastest recorded, by no
    more than SPEED_MARGIN (beyond it, :func:`beyond` names it)."""
    top = 1.0 + SPEED_SAME
    return (m.knee_speed_max_deg_s > top * pop.knee_speed_deg_s or m.elbow_speed_max_deg_s > top * pop.elbow_speed_deg_s
            or pop.speed_ratio(speeds) > top)


def refusal(judged: dict) -> str:
    """Every stimulus beyond a person, one per line, after the counts by measure."""
    lines = [judged["line"]] + [f"  {sid}: {'; '.join(why)}" for sid, why in judged["stimuli"].items()]
    return "\n".join(lines)


def markdown(stimuli: list[dict], pop: Population) -> list[str]:
    """The quality.md section on a person's range: the recorded walkers' range, then per level the
    synthesised stimuli's (as shipped) and what the clean-up changed."""
    rng = lambda lo, hi, f=".1f": f"{lo:{f}} to {hi:{f}}"
    lines = ["", "## A person's range", "",
             f"Measured from the figures' points ({pop.walkers} recorded walkers' original clips; stimuli as shipped), "
             "by rules neither the synthesis nor the clean-up enforces (stimuli/measures.py, stimuli/body.py, "
             "stimuli/population.py): knee and elbow flexion (degrees, negative past straight), the fastest knee and "
             "elbow angle speed and the fastest bone against the fastest recorded of that bone, gait cycle (s), the "
             "foot's slide per stance (cm, median and largest; gait events from the feet), the least "
             "clearance of an arm "
             "to the torso and of one leg to the other (capsules, cm), and what the clean-up moved. Beyond a person: a "
             f"knee or elbow more than {EXTENSION_DEG:g} deg past the recorded extremes (a forearm past the "
             f"most folded), "
             f"a speed more than {100 * SPEED_MARGIN:g} % past the fastest recorded (the measuring margin), a cycle "
             "outside the recorded range, a stance sliding more than any recorded, a limb nearer the body than any "
             "recorded walker's, a point under the floor, feet that do not alternate. A level's median "
             "slide should lie "
             f"within {SLIDE_MEDIAN_FACTOR:g} times the recorded median.", "",
             "| stimuli | n | beyond a person | knee deg | elbow deg | knee / elbow speed deg/s | bone speed / fastest "
             "recorded | cycle s | slide per stance cm: median (max) | arm clearance cm | leg clearance cm | clean-up "
             "moved cm max | clean-up knee / elbow deg max |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    arm_least = min((pop.clearance_cm[k] for k in ARM_SEGMENTS if pop.clearance_cm.get(k) is not None), default=None)
    leg_least = min((pop.clearance_cm[k] for k in LEG_SEGMENTS if pop.clearance_cm.get(k) is not None), default=None)
    fmt = lambda v: "n/a" if v is None else f"{v:.1f}"
    lines.append(f"| recorded walkers | {pop.walkers} | | {rng(*pop.knee_deg)} | {rng(*pop.elbow_deg)} | "
                 f"{pop.knee_speed_deg_s:.0f} / {pop.elbow_speed_deg_s:.0f} | 1 | {rng(*pop.cycle_s, '.3f')} | "
                 f"{pop.stance_slide_median_cm:.2f} ({pop.stance_slide_max_cm:.2f}) | {fmt(arm_least)} | "
                 f"{fmt(leg_least)} | | |")
    levels = sorted({e["m"] for e in stimuli if e["m"] is not None})
    for m in levels:
        es = [e for e in stimuli if e["m"] == m]
        ms = lambda k: np.array([e["measures"][k] for e in es], dtype=float)
        cl = lambda ks: min(min(e["clearance"][k] for k in ks if e["clearance"].get(k) is not None) for e in es)
        clean = [e["cleanup"] for e in es if e.get("cleanup")]
        moved = f"{max(c['points_max_cm'] for c in clean):.2f}" if clean else "none"
        angles = (f"{max(c['knee_max_deg'] for c in clean):.1f} / {max(c['elbow_max_deg'] for c in clean):.1f}"
                  if clean else "none")
        lines.append(f"| m = {m:+g} | {len(es)} | {sum(bool(e.get('beyond')) for e in es)} | "
                     f"{rng(ms('knee_min_deg').min(), ms('knee_max_deg').max())} | "
                     f"{rng(ms('elbow_min_deg').min(), ms('elbow_max_deg').max())} | "
                     f"{np.nanmax(ms('knee_speed_max_deg_s')):.0f} / {np.nanmax(ms('elbow_speed_max_deg_s')):.0f} | "
                     f"{max(e['speed_ratio'] for e in es):.3f} | "
                     f"{rng(np.nanmin(ms('cycle_s')), np.nanmax(ms('cycle_s')), '.3f')} | "
                     f"{np.nanmedian(ms('stance_slide_cm')):.2f} ({np.nanmax(ms('stance_slide_max_cm')):.2f}) | "
                     f"{cl(ARM_SEGMENTS):.1f} | {cl(LEG_SEGMENTS):.1f} | {moved} | {angles} |")
    return lines
