"""Stimuli the judges find beyond a person, made again with less of their walker's extra deviation.

The judges (:func:`stimuli.population.beyond`) drive the synthesis: a clip any of them finds
beyond a person is synthesised again with the joints that break the rule held back towards the
walker's own pose (:meth:`synthesis.GaitSpace.synthesise`'s ``hold``), until every judge passes:

1. ``"joints in frames"``: the joints a judge blames (:func:`blamed_joints`), only in the frames
   where its rule breaks (widened by WIDEN_S each side and eased back in over EASE_S);
2. ``"joints"``: those joints over the whole loop;
3. ``"level"``: the walker's whole extra deviation, a lower level m' between the walker and m;
4. ``"walker"``: m = 0, the recording itself.

At each stage the share kept is the largest of SEARCH_STEPS halvings that passes, so no more is
held back than the rule needs. Each new judgement may blame more joints; they join the held ones.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from synthesis import PreparedWalk

from .clips import Clip, ClipMaker, Judgement, joint_of
from .measures import Limb, body_axes, bone_turns, flexion
from .population import EXTENSION_DEG, FOLD_TOLERANCE_DEG, SPEED_MARGIN

# the frames a rule breaks in are widened by this much (s) each side, and the hold eased back out over as much again
WIDEN_S = 0.1
EASE_S = 0.1
SEARCH_STEPS = 4
# the measures a hold on joints cannot mend (the gait's timing): straight to a lower level
TIMING_MEASURES = ("cycle", "alternation")


@dataclass
class Remade:
    """How a stimulus was made again: by, the judges that first found it beyond (measure -> why);
    how, the stage that passed ("joints in frames", "joints", "level", "walker"); joints, the
    figure joints held back; share, the share of the way from the walker to the level those joints
    kept (1 for a lower level); level, the m it was synthesised at; tries, clips made and judged."""

    by: dict[str, str]
    how: str
    joints: list[str] = field(default_factory=list)
    share: float = 1.0
    level: float = 0.0
    tries: int = 0

    def as_dict(self) -> dict:
        return {"by": list(self.by), "why": list(self.by.values()), "how": self.how, "joints": self.joints,
                "share": round(self.share, 4), "level": round(self.level, 4), "tries": self.tries}


def blamed_joints(maker: ClipMaker, measure: str, judgement: Judgement, points: np.ndarray) -> set[int]:
    """The figure joints whose rotations a failing measure depends on (joint indices of the space):
    for a knee's or an elbow's bend, its own and its parent's (on the sides that break the rule);
    for a bone's speed, the two joints above it; for an arm's clearance, the arms'; otherwise the legs'."""
    parts, sk = maker.figure.parts, maker.space.skeleton_
    if measure in ("knee extension", "knee flexion", "knee speed"):
        sides = _broken_sides(maker, measure, points)
        return {j for k, leg in enumerate(parts.legs) if k in sides for j in (leg.hip, leg.knee)}
    if measure in ("elbow extension", "forearm folded", "elbow speed"):
        sides = _broken_sides(maker, measure, points)
        return {j for k, arm in enumerate(parts.arms) if k in sides for j in (arm.shoulder, arm.elbow)}
    if measure == "bone speed":
        out = set()
        for p in _fast_points(maker, judgement.speeds):  # a bone's direction turns with the two joints above it
            j = joint_of(sk, maker.figure.parents[p])
            out |= {j, int(sk.parents[j])} if sk.parents[j] >= 0 else {j}
        return out
    if measure.split(" ")[0] in ("upper_arm", "forearm", "hand", "forearm_axis"):
        arms = {j for arm in parts.arms for j in (arm.shoulder, arm.elbow, arm.hand)}
        return arms | {int(sk.parents[arm.shoulder]) for arm in parts.arms}  # and the clavicles
    if measure in TIMING_MEASURES:
        return set()
    return {j for leg in parts.legs for j in (leg.hip, leg.knee, leg.ankle, leg.toes)}  # clearances, slide, floor


def _broken_sides(maker: ClipMaker, measure: str, points: np.ndarray) -> set[int]:
    """The sides (0 left, 1 right) whose limb breaks a bend rule; both for a speed rule."""
    bad = _bends_broken(maker, measure, points)
    return {0, 1} if bad is None or not bad.any() else {int(k) for k in np.flatnonzero(bad.any(axis=1))}


def _bends_broken(maker: ClipMaker, measure: str, points: np.ndarray) -> np.ndarray | None:
    """(2, F) where the left and right limb break a bend rule; None for another measure."""
    parts, pop = maker.figure.parts, maker.population
    lateral, forward = body_axes(points, parts)
    if measure in ("knee extension", "knee flexion"):
        bends = np.stack([flexion(points, Limb(leg.hip, leg.knee, leg.ankle), -lateral) for leg in parts.legs])
        return bends < pop.knee_deg[0] - EXTENSION_DEG if measure == "knee extension" else \
            bends > pop.knee_deg[1] + EXTENSION_DEG
    if measure in ("elbow extension", "forearm folded"):
        bends = np.stack([flexion(points, Limb(a.shoulder, a.elbow, a.hand), lateral, forward) for a in parts.arms])
        return bends < pop.elbow_deg[0] - EXTENSION_DEG if measure == "elbow extension" else \
            bends > pop.elbow_deg[1] + FOLD_TOLERANCE_DEG
    return None


def _fast_points(maker: ClipMaker, speeds: np.ndarray) -> list[int]:
    pop = np.asarray(maker.population.bone_speed_deg_s)
    ok = pop > 1e-6
    return [int(p) for p in np.flatnonzero(ok & (speeds > (1 + SPEED_MARGIN) * np.where(ok, pop, 1.0)))]


def broken_frames(maker: ClipMaker, measures: list[str], points: np.ndarray) -> np.ndarray | None:
    """(F,) bool: the clip frames where an angle rule breaks (a knee or elbow past the recorded
    extremes, a bone turning faster than the fastest recorded); None where a failing measure is
    one of the loop's as a whole (a clearance, a slide, the floor, a joint's speed), which holds
    every frame."""
    out = np.zeros(len(points), dtype=bool)
    for what in measures:
        bad = _bone_turns(maker, points) if what == "bone speed" else _bends_broken(maker, what, points)
        if bad is None:
            return None
        out |= bad.any(axis=0)
    return out


def _bone_turns(maker: ClipMaker, points: np.ndarray) -> np.ndarray:
    """(P, F) where each bone turns (frame to the next) faster than the fastest recorded of it."""
    pop = np.asarray(maker.population.bone_speed_deg_s)
    fast = bone_turns(points, maker.figure.parents, maker.rate).T > (1 + SPEED_MARGIN) * pop[:, None]
    return fast & (pop > 1e-6)[:, None]


def frame_weights(clip: Clip, frames: np.ndarray) -> np.ndarray:
    """(R,) how much of the hold each reference frame takes (1 within WIDEN_S of a broken clip frame,
    easing to 0 over EASE_S beyond), from clip frames (F,) bool on the loop's timeline."""
    times = clip.syn.times
    duration = times[-1]
    at = np.flatnonzero(frames) * duration / len(frames)
    gap = np.abs(times[:, None] - at[None, :])
    gap = np.minimum(gap, duration - gap).min(axis=1)  # round the loop
    ease = np.clip((gap - WIDEN_S) / EASE_S, 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * ease))


class Remaker:
    """Makes each stimulus with `maker` and makes again those its judges find beyond a person."""

    def __init__(self, maker: ClipMaker):
        self.maker = maker

    def clip(self, walk: PreparedWalk, m: float) -> tuple[Clip, Judgement, Remade | None]:
        """The clip of `walk` at level m every judge passes, its judgement, and how it was made
        again (None: as synthesised)."""
        maker = self.maker
        clip = maker.make(walk, m)
        judged = maker.judge(walk.name, clip)
        if not judged.why or m == 0.0:
            return clip, judged, None
        first, original, tries = dict(judged.why), judged, [1]

        def attempt(level: float, hold: np.ndarray | None = None) -> tuple[Clip, Judgement]:
            tries[0] += 1
            made = maker.make(walk, level, hold)
            return made, maker.judge(walk.name, made)

        if not set(first) & set(TIMING_MEASURES):
            for how, weights in self._stages(clip, first):
                joints: set[int] = set()
                current = (clip, original)
                for _ in range(3):  # a hold may move the break to joints not yet held: they join
                    more = set().union(*(blamed_joints(maker, k, current[1], current[0].points)
                                         for k in current[1].why))
                    if not more - joints:
                        break
                    joints |= more
                    mask = np.zeros((len(clip.syn.times), maker.space.skeleton_.n_joints))
                    mask[:, sorted(joints)] = weights[:, None]
                    found, current = _largest(lambda s: attempt(m, 1.0 - (1.0 - s) * mask))
                    if found is not None:
                        s, (made, passed) = found
                        return made, passed, Remade(first, how, _names_of(maker, joints), s, m, tries[0])
        found, _ = _largest(lambda s: attempt(s * m))
        if found is not None:
            s, (made, passed) = found
            return made, passed, Remade(first, "level", [], 1.0, s * m, tries[0])
        made, passed = attempt(0.0)
        return made, passed, Remade(first, "walker", [], 1.0, 0.0, tries[0])

    def _stages(self, clip: Clip, why: dict[str, str]):
        """(stage, (R,) weight of the hold per reference frame): the broken frames, then every frame."""
        frames = broken_frames(self.maker, list(why), clip.points)
        if frames is not None and frames.any():
            yield "joints in frames", frame_weights(clip, frames)
        yield "joints", np.ones(len(clip.syn.times))


def _names_of(maker: ClipMaker, joints: set[int]) -> list[str]:
    return [maker.space.skeleton_.names[j] for j in sorted(joints)]


def _largest(attempt) -> tuple[tuple[float, tuple[Clip, Judgement]] | None, tuple[Clip, Judgement]]:
    """The largest share s in [0, 1) (of SEARCH_STEPS bisections) at which attempt(s) passes every
    judge, with its (clip, judgement), or None when s = 0 fails too; and the (clip, judgement) at s = 0."""
    got = attempt(0.0)
    if got[1].why:
        return None, got
    best, lo, hi = (0.0, got), 0.0, 1.0
    for _ in range(SEARCH_STEPS):
        mid = 0.5 * (lo + hi)
        got = attempt(mid)
        if got[1].why:
            hi = mid
        else:
            best, lo = (mid, got), mid
    return best, best[1]


def markdown(stimuli: list[dict], passed_over: list[dict] = ()) -> list[str]:
    """The quality.md sections on what each level achieved (nominal -> achieved m over the targets,
    and the walkers passed over as targets, `passed_over` [{walker, why}]) and on the stimuli the
    judges made again: which judge, how, which joints, what share or level."""
    got: dict[float, list[float]] = {}
    targets = {e["walker"] for e in stimuli if e["m"] not in (None, 0.0)}
    for e in stimuli:
        if e["walker"] in targets and e["m"] is not None and (e.get("achieved") or {}).get("m") is not None:
            got.setdefault(e["m"], []).append(e["achieved"]["m"])
    lines = ["", "## Levels: nominal and achieved", "",
             "The nominal m is the level a stimulus was asked for; the achieved m, the level its pose reads back at "
             "in the gait space (its scores against its walker's, `achieved` in the manifest). No stimulus beyond a "
             "person is shipped to reach its nominal level: the synthesis limits and the judges hold it back.", "",
             "| nominal m | targets | achieved m: median | range |", "|---|---|---|---|"]
    for m in sorted(got):
        a = np.array(got[m])
        lines.append(f"| {m:+g} | {len(a)} | {np.median(a):+.2f} | {a.min():+.2f} to {a.max():+.2f} |")
    if passed_over:
        lines += ["", f"Walkers passed over as targets ({len(passed_over)}; `targets = N` draws walkers whose levels "
                  "stay distinct, each level past the walker achieving 0.1 more than the one below):", ""]
        lines += [f"- {p['walker']}: {p['why']}" for p in passed_over]
    remade = [e for e in stimuli if e.get("remade")]
    lines += ["", "## Made again by the judges", ""]
    if not remade:
        return lines + ["No stimulus was found beyond a person as first synthesised."]
    lines += [f"{len(remade)} stimuli were found beyond a person as first synthesised and made again with less of "
              "their walker's extra deviation (stimuli/remake.py): held back in the joints and frames that broke the "
              "rule, then in those joints throughout, then as a lower level, down to the walker itself (m = 0). "
              "Each is within every judge as shipped.", "",
              "| stimulus | judge (as first synthesised) | made again | joints held back | share kept | level | "
              "achieved m |", "|---|---|---|---|---|---|---|"]
    for e in remade:
        r = e["remade"]
        achieved = (e.get("achieved") or {}).get("m")
        lines.append(f"| {e['id']} | {'; '.join(r['why'])} | {r['how']} | {', '.join(r['joints']) or 'all'} | "
                     f"{r['share']:.2f} | {r['level']:+.2f} | {'n/a' if achieved is None else f'{achieved:+.2f}'} |")
    return lines
