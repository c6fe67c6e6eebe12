"""A walker's clips as a set ships them: the figure's points of a walk, looped at the display rate,
standing on its own stance feet, cleaned up, and judged against the recorded walkers."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.jobs import map_jobs
from synthesis import GaitSpace, Pose, PreparedWalk, Synthesis
from synthesis.clearance import Arm, arm_distances, clear_arms, clear_legs, leg_distances
from synthesis.contacts import Leg, contact_at, lift_feet, plant_feet, stance_floor, walker_slide
from synthesis.levels import level_scale

from .body import BodyPoints, Clearances, clearances, figure_height
from .fidelity import limb_difference, limbs
from .measures import ClipMeasures, measure_clip
from .population import Population, beyond
from .quality import FigurePoints, Quality, measure

# the clean-up keeps arms this much (cm) farther from the spine than the recorded walkers come
CLEAR_MARGIN_CM = 0.5


@dataclass(frozen=True)
class Figure:
    """The points a set's clips show: keep, which FK points (joints, then End Sites but zero-length
    ones; a joint's point is its index); names and parents of those points; parts and body, the
    points' roles for the clean-up and quality (:class:`FigurePoints`) and for the capsule judge
    (:class:`stimuli.body.BodyPoints`)."""

    keep: np.ndarray
    names: list[str]
    parents: list[int]
    parts: FigurePoints
    body: BodyPoints

    @classmethod
    def of(cls, space: GaitSpace) -> "Figure":
        """The figure of a fitted space (:mod:`synthesis.figure`: its root is the body root, its joints
        have the figure's names)."""
        sk = space.skeleton_
        keep = list(range(sk.n_joints))
        names = list(sk.names)
        parents = [int(p) for p in sk.parents]
        for e, (par, off) in enumerate(zip(sk.end_sites, sk.end_offsets)):
            if np.linalg.norm(off) > 1e-6:
                keep.append(sk.n_joints + e)
                names.append(f"{sk.names[par]}_end")
                parents.append(int(par))
        below = lambda j: tuple(i for i, p in enumerate(keep)
                                if i != j and sk.is_below(joint_of(sk, p), j, inclusive=True))
        legs = tuple(Leg(sk.index(f"UpperLeg_{s}"), sk.index(f"LowerLeg_{s}"), sk.index(f"Foot_{s}"),
                         sk.index(f"Toes_{s}"), below(sk.index(f"Foot_{s}"))) for s in "LR")
        arms = tuple(Arm(sk.index(f"UpperArm_{s}"), sk.index(f"LowerArm_{s}"), sk.index(f"Hand_{s}"),
                         below(sk.index(f"Hand_{s}"))) for s in "LR")
        hands = (sk.index("Hand_L"), sk.index("Hand_R"))
        spine = (space.root_, sk.index("Spine"), sk.index("Chest"), sk.index("Neck"))
        parts = FigurePoints(space.root_, sk.index("Neck"), hands, legs, arms, spine)
        return cls(np.array(keep), names, parents, parts, BodyPoints.of(names))


def joint_of(sk, point: int) -> int:
    """The joint an FK point is (joints, then End Sites by their parent joint)."""
    return point if point < sk.n_joints else int(sk.end_sites[point - sk.n_joints])


def loop_points(pose: Pose, rate: float, keep: np.ndarray) -> tuple[np.ndarray, float]:
    """A looping clip of figure points at `rate` Hz from a pose whose last frame repeats its first
    phase; returns (N, P, 3) float64 and the jump (cm) closed by spreading it over the loop."""
    n = max(2, int(round(pose.duration * rate)))
    frames = np.arange(n + 1) * (pose.n_frames - 1) / n
    pts = pose.sample(frames).positions(end_sites=True)[:, keep]
    residual = pts[-1] - pts[0]
    jump = float(np.linalg.norm(residual, axis=-1).mean())
    closed = pts[:-1] - (np.arange(n) / n)[:, None, None] * residual
    return closed, jump


def standing(pts: np.ndarray, parts: FigurePoints, contact: np.ndarray, times: np.ndarray) -> np.ndarray:
    """A looping clip (N, P, 3) raised or lowered so that its feet stand at height 0 while they touch
    the floor (:func:`synthesis.contacts.stance_floor`): a capture's own floor height, or the sample's
    mean height a walk was made from, is no part of how it walks. contact: (R, 2, 2) its contact
    timing on the reference timeline; times: (R,) seconds into the clip of each reference frame."""
    n = len(pts)
    floor = stance_floor(pts, parts.legs, contact_at(contact, times, np.arange(n) / n * times[-1]))
    return pts - np.array([0.0, floor, 0.0])


def taken_points(pose: Pose, rate: float, keep: np.ndarray) -> np.ndarray:
    """(N, P, 3) a walker's cut as recorded (before its loop was closed) at the phases its shown clip
    is sampled at (:func:`loop_points`)."""
    n = max(2, int(round(pose.duration * rate)))
    return pose.sample(np.arange(n) * (pose.n_frames - 1) / n).positions(end_sites=True)[:, keep]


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
    def of(cls, pts: np.ndarray, jump: float, figure: Figure, rate: float, *, floor: float, height: float) -> "Walker":
        parts = figure.parts
        quality = measure(pts, parts, rate, floor, loop_jump=jump)
        measures, speeds = measure_clip(pts, parts, figure.parents, rate)
        hips = (parts.legs[0].hip, parts.legs[1].hip)
        arms = np.min([arm_distances(pts, arm, list(parts.spine), hips).min(axis=0) for arm in parts.arms], axis=0)
        return cls(pts, quality, measures, speeds, clearances(pts, figure.body, height), arms,
                   leg_distances(pts, parts.legs).min(axis=0))


@dataclass(frozen=True, eq=False)
class Clip:
    """One synthesised clip: syn, the walk and what its limits did; raw (N, P, 3) cm, its points as
    synthesised (standing on its stance feet); points, as shipped (cleaned up; raw where nothing was
    cleaned); jump (cm) closed at its loop's seam; level, the m it was synthesised at; hold, the
    shares of the way from the walker it kept per reference frame and joint (None: all of it)."""

    syn: Synthesis
    raw: np.ndarray
    points: np.ndarray
    jump: float
    level: float
    hold: np.ndarray | None = None


@dataclass(frozen=True)
class Judgement:
    """A clip as the judges see it: its measures and (P,) bone speeds (deg/s), its quality (by the
    clean-up's rules), its capsule clearances, and why it lies beyond a person ({} when it does not),
    by measure (:func:`stimuli.population.beyond`)."""

    measures: ClipMeasures
    speeds: np.ndarray
    quality: Quality
    clearance: Clearances
    why: dict[str, str]


@dataclass(frozen=True, eq=False)
class ClipMaker:
    """Makes and judges the clips of one set: the space, the figure, the display rate (Hz), whether to
    clean feet and arms, the recorded walkers ({name: Walker}) and their contact timing ({name: (R, 2, 2)}),
    their range, the least distances the clean-up keeps (arm_least (8,), leg_least (7, 7), cm) and
    the median figure height (cm) the capsules are sized by."""

    space: GaitSpace
    figure: Figure
    rate: float
    fix_feet: bool
    fix_arms: bool
    recorded: dict[str, Walker]
    contacts: dict[str, np.ndarray]
    population: Population
    arm_least: np.ndarray
    leg_least: np.ndarray
    height: float
    floor: float = 0.0
    _synthesised: dict = field(default_factory=dict, repr=False)  # (walker, level) -> Synthesis, nothing held

    @classmethod
    def of(cls, space: GaitSpace, rate: float, *, fix_feet: bool, fix_arms: bool,
           n_jobs: int | None = None) -> "ClipMaker":
        """The clip maker of a fitted space's walkers at `rate` Hz: their recordings' clips (each
        standing on its own stance feet, whatever sample or capture it came from) and their range,
        made on n_jobs workers (:func:`core.jobs.map_jobs`)."""
        figure = Figure.of(space)
        contacts = dict(zip(space.names_, space.contacts_))
        clips = map_jobs(_recorded_clip, list(zip(space.walks_, space.contacts_)), figure, rate, n_jobs=n_jobs)
        height = float(np.median([figure_height(pts) for pts, _ in clips]))
        walkers = map_jobs(_walker_of, clips, figure, rate, height, n_jobs=n_jobs)
        recorded = dict(zip(space.names_, walkers))
        population = Population.of([r.measures for r in recorded.values()], [r.speeds for r in recorded.values()],
                                   [r.clearance for r in recorded.values()])
        arm_least = np.min([r.arm_least for r in recorded.values()], axis=0)
        leg_least = np.min([r.leg_least for r in recorded.values()], axis=0)
        return cls(space, figure, float(rate), fix_feet, fix_arms, recorded, contacts, population, arm_least,
                   leg_least, height)

    def make(self, walk: PreparedWalk, level: float, hold: np.ndarray | None = None) -> Clip:
        """The clip of `walk` at `level`, its joints held back by `hold` (:meth:`GaitSpace.synthesise`)."""
        syn = self.space.synthesise(walk, level, hold=hold) if hold is not None else self.synthesis(walk, level)
        pts, jump = loop_points(Pose.from_motion(syn.motion), self.rate, self.figure.keep)
        raw = standing(pts, self.figure.parts, syn.contact, syn.times)
        # m = 0 is the walker as recorded (within a few millimetres): nothing to clean
        if not ((self.fix_feet or self.fix_arms) and level != 0.0):
            return Clip(syn, raw, raw, jump, level, hold)
        own = self.recorded[walk.name]
        contact = syn.contact_at(np.arange(len(raw)) / len(raw) * syn.times[-1])
        slide = walker_slide(own.points, walk.times, self.contacts[walk.name], syn.times, n=len(raw),
                             legs=list(self.figure.parts.legs))
        return Clip(syn, raw, self._clean(raw, contact, slide, level, own=own), jump, level, hold)

    def kept(self, name: str) -> dict:
        """The syntheses of walker `name` made so far (for :meth:`keep` in another process)."""
        return {k: v for k, v in self._synthesised.items() if k[0] == name}

    def keep(self, kept: dict) -> None:
        self._synthesised.update(kept)

    def synthesis(self, walk: PreparedWalk, level: float) -> Synthesis:
        """The walk at `level` as synthesised, nothing held back (made once per walker and level)."""
        key = (walk.name, float(level))
        if key not in self._synthesised:
            self._synthesised[key] = self.space.synthesise(walk, level)
        return self._synthesised[key]

    def judge(self, walker: str, clip: Clip) -> Judgement:
        """The clip measured from its points and judged against the recorded walkers and its own."""
        own = self.recorded[walker]
        quality = measure(clip.points, self.figure.parts, self.rate, self.floor, loop_jump=clip.jump)
        measures, speeds = measure_clip(clip.points, self.figure.parts, self.figure.parents, self.rate)
        clear = clearances(clip.points, self.figure.body, self.height)
        why = beyond(measures, speeds, quality, clear, own_quality=own.quality, own_clear=own.clearance,
                     pop=self.population, rate=self.rate)
        return Judgement(measures, speeds, quality, clear, why)

    def _clean(self, pts: np.ndarray, contact: np.ndarray, slide: np.ndarray, m: float, *, own: Walker) -> np.ndarray:
        """The clean-up of one synthesised clip. contact: (F, 2, 2) its feet's contact timing (the
        walker's, exaggerated with the level); slide: (F, 2, 2, 2) how the walker's own feet move over
        the floor at each frame's phase (:func:`synthesis.contacts.walker_slide`). Feet move over the
        floor while they touch as the walker's own do, in proportion between the mean walk (standing
        still) and the walker (m = 0, as recorded) and fading again past it (half at m = 4; the
        recording's slide is no part of the walker to exaggerate) (:func:`synthesis.contacts.plant_feet`),
        a leg in the air is turned out where it would pass through the other, no foot goes below the
        floor (or the walker's own lowest point), and an arm is turned out at the shoulder where it
        would come nearer the spine line than the recorded walkers' arms (or the walker's own) do.
        Between the mean walk (m = -4) and the walker (m = 0) the walker's own allowances count in
        proportion, so the mean walk is cleaned alike for every walker."""
        parts, rate = self.figure.parts, self.rate
        share = float(np.clip(level_scale(m), 0.0, 1.0))
        blend = lambda pop, mine: pop + share * (np.minimum(pop, mine) - pop)
        if self.fix_feet:
            # the walker's own slide is no part of its individuality: it fades away from m = 0 both ways
            fades = level_scale(m) if m <= 0 else 1.0 / level_scale(m)
            pts, _ = plant_feet(pts, list(parts.legs), parts.root, contact, rate=rate, slide=max(fades, 0.0) * slide)
            pts = clear_legs(pts, parts.legs, blend(self.leg_least, own.leg_least), ~contact.any(axis=2), rate=rate)
            pts = lift_feet(pts, list(parts.legs), self.floor + share * min(0.0, own.quality.lowest_cm), rate,
                            contact=contact)
        if self.fix_arms:
            hips = (parts.legs[0].hip, parts.legs[1].hip)
            pts = clear_arms(pts, list(parts.arms), list(parts.spine), hips,
                             least=blend(self.arm_least, own.arm_least) + CLEAR_MARGIN_CM, rate=rate)
        return pts


def _recorded_clip(walk_contact: tuple, figure: Figure, rate: float) -> tuple[np.ndarray, float]:
    walk, contact = walk_contact
    pts, jump = loop_points(walk.cut, rate, figure.keep)
    return standing(pts, figure.parts, contact, walk.times), jump


def _walker_of(clip: tuple[np.ndarray, float], figure: Figure, rate: float, height: float) -> Walker:
    return Walker.of(clip[0], clip[1], figure, rate, floor=0.0, height=height)


def changes(before: np.ndarray, after: np.ndarray, parts: FigurePoints) -> dict:
    """What the clean-up changed: points moved (cm, 95th percentile and largest) and knee and elbow
    angles (degrees, largest, :func:`stimuli.fidelity.limb_difference`)."""
    moved = np.linalg.norm(after - before, axis=-1)
    knees, elbows = [[float(limb_difference(after, before, limb).max()) for limb in group]
                     for group in (limbs(parts)[:2], limbs(parts)[2:])]
    return {"points_p95_cm": round(float(np.percentile(moved, 95)), 4), "points_max_cm": round(float(moved.max()), 4),
            "knee_max_deg": round(max(knees), 3), "elbow_max_deg": round(max(elbows), 3)}
