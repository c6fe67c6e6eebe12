"""Steps 3-6 of the pipeline: a take on the figure made ready for the gait space. Retargeted to the
canonical skeleton, faced +Z by the body, straightened and levelled where it curves or tilts, cut to
two gait cycles from a left heel strike, walking in place, closed at its seam and sampled at the
space's frame rate (:class:`PreparedWalk`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contacts import legs_of, stance_floor
from .gait_events import CycleCut, GaitCycleError, is_loop, loop_cycles, one_cycle, steady_pairs
from .inplace import (
    STRAIGHT_DEG,
    TURN_LIMIT_DEG,
    close_seam,
    face_forward,
    heading_track,
    level_floor,
    move_body,
    straighten,
    tile_loop,
    travel_fit,
    walk_in_place,
)
from .joint_map import CaptureError
from .pose import Pose
from .retarget import retarget
from .skeleton import Skeleton
from .timing import stride_length

# an overground take whose travel is faster than this (cm/s) must travel the way the body faces
TRAVEL_CHECK_SPEED = 20.0
TRAVEL_MAX_ANGLE = 45.0
# What a human walk's numbers can be. A take outside them has a wrong Frame Time (milliseconds, a
# frame count) or scale, or is not a walk; it would drag the stride fit and every walk synthesised.
FRAME_RATE_HZ = (10.0, 1000.0)
CYCLE_S = (0.5, 3.0)  # one gait cycle (two steps)
STRIDE_CM = (30.0, 300.0)  # one gait cycle's length


@dataclass(frozen=True, eq=False)
class PreparedWalk:
    """A walk made ready for the space (steps 3-6 of the pipeline).

    name: the walk's label. cut: the two cycles, on the canonical skeleton, walking in place
    facing +Z, from one left heel strike to the next but one (last frame = same phase as the
    first), sampled at the space's frame rate whatever the take's. events: where the cut lay in the take (fractional
    frames of the take; for a loop, frames of the loop played on, see :func:`synthesis.gait_events.loop_cycles`). loop:
    whether the take was a loop. duration: seconds of the two cycles in the take. stride: mean stride
    length (cm). turn: degrees per gait cycle the walk turned over the cut, taken out (a walk on
    a curve; 0 for a straight one, :data:`synthesis.inplace.STRAIGHT_DEG`). seam_cm: how far apart the
    take's poses at the cut's two ends were (cm, :func:`_seam_gap`), what closing the loop took
    (:func:`synthesis.inplace.close_seam`); floor_rise: how far the take's floor rose, cm per metre
    of travel, levelled out (:func:`synthesis.inplace.level_floor`; 0 for a loop or a treadmill take);
    raw: the cut as recorded (its floor levelled), before it was closed. once: the take is a short
    pass with one whole cycle, cut as that cycle played twice (:meth:`TakePreparation._played_twice`). warp:
    (n_ref,) fractional cut frames matched to each reference frame (None before registration).
    aligned: the cut warped onto the reference timeline.
    """

    name: str
    cut: Pose
    events: CycleCut
    duration: float
    stride: float
    loop: bool = False
    turn: float = 0.0
    seam_cm: float = 0.0
    floor_rise: float = 0.0
    raw: Pose | None = None
    warp: np.ndarray | None = None
    aligned: Pose | None = None
    once: bool = False

    @property
    def times(self) -> np.ndarray:
        """(n_ref,) seconds into the walker's own two cycles at each reference frame: its
        registration curve in time (0 at the first frame, `duration` at the last)."""
        if self.warp is None:
            raise ValueError(f"{self.name}: not registered yet (GaitSpace.align)")
        return self.warp * (self.duration / (self.cut.n_frames - 1))


class FigureError(GaitCycleError, CaptureError):
    """A take cannot be put on the figure: its skeleton, unit or up axis cannot be told."""


@dataclass(frozen=True, eq=False)
class TakePreparation:
    """What a fitted space prepares every take with (its learned ``preparation_``): the canonical
    `skeleton`, its body `root`, `feet` (left, right) and `sides` (hip and shoulder joints that give
    the heading), the frame rate `fps` every cut is sampled at, and the space's `loop` and
    `tolerance` parameters (:class:`synthesis.space.GaitSpace`)."""

    skeleton: Skeleton
    root: int
    feet: tuple[int, int]
    sides: tuple
    fps: float
    loop: str | bool = "auto"
    tolerance: float = 0.15

    def prepare(self, pose: Pose) -> PreparedWalk:
        """A take already on the figure (:meth:`GaitSpace.capture`) made ready for the space: see
        :meth:`GaitSpace.prepare`."""
        lo, hi = FRAME_RATE_HZ
        if not lo <= pose.fps <= hi:
            raise GaitCycleError(f"{pose.name or 'walk'}: a frame rate of {pose.fps:.6g} Hz (Frame Time "
                                 f"{1 / pose.fps:.6g} s) is not a motion capture rate ({lo:g}-{hi:g} Hz); "
                                 "is its Frame Time in milliseconds, or a frame count?")
        pose = retarget(pose, self.skeleton, self.root, self.feet[0])
        yaw = heading_track(pose.positions(), self.sides, pose.fps)
        curved = self.loop is not True and np.ptp(yaw) > np.radians(STRAIGHT_DEG)
        if curved:
            yaw = yaw - yaw[len(yaw) // 2]
            pose = straighten(pose, self.root, yaw)
        pose, positions = face_forward(pose, self.root, self.sides)
        loop = not curved and (is_loop(positions, self.root, self.feet, pose.fps) if self.loop == "auto"
                               else bool(self.loop))
        single = None
        if loop:
            events = loop_cycles(positions, self.root, self.feet, pose.fps, name=pose.name)
            pose = tile_loop(pose, self.root, 3)
            positions = pose.positions()
            turn, rise = 0.0, 0.0
        else:
            toes = [c for f in self.feet for c in self.skeleton.children(f)]
            pose, positions, rise = level_floor(pose, positions, self.root, [*self.feet, *toes])
            self._check_travel(positions, pose.fps, pose.name)
            single = one_cycle(positions, self.root, self.feet, pose.fps)
            if single is None:
                pairs = steady_pairs(positions, self.root, self.feet, pose.fps, name=pose.name,
                                     tolerance=self.tolerance)
                events, turn = self._best_cut(pairs, positions, yaw if curved else None, pose.fps, name=pose.name)
            else:
                steps = np.abs(np.diff(yaw))[int(single.start):int(np.ceil(single.end))] if curved else np.zeros(0)
                turn = float(np.degrees(steps.sum()))
                if turn > TURN_LIMIT_DEG:
                    raise GaitCycleError(f"{pose.name or 'walk'}: turns {turn:.0f} degrees over its one whole gait "
                                         f"cycle; at most {TURN_LIMIT_DEG:g} can be straightened")
                seam = float(_seam_gap(positions, single.start, single.end, self.root, fps=pose.fps))
                pose, events = self._played_twice(pose, single)
                positions = pose.positions()
        duration = (events.end - events.start) / pose.fps
        # every cut at one rate, so that registration's windows and steps span the same time whatever
        # rate a take was captured at
        n = max(3, int(round(duration * self.fps)) + 1)
        raw = walk_in_place(pose.sample(np.linspace(events.start, events.end, n)), self.root, self.sides)
        cut = close_seam(raw, self.root).replace(fps=(n - 1) / duration)
        # on its own stance feet: where a capture put its floor (or its origin) is no part of the walk
        floor = stance_floor(cut.positions(), legs_of(self.skeleton, self.feet))
        cut, raw = (move_body(p, self.root, 0.0, np.array([0.0, -floor, 0.0])) for p in (cut, raw))
        stride = stride_length(cut.positions(), self.root, self.feet, cut.fps)
        if single is None:
            seam = float(_seam_gap(positions, events.start, events.end, self.root, fps=pose.fps))
        walk = PreparedWalk(pose.name, cut, events, duration, stride, loop, turn=turn, seam_cm=seam, floor_rise=rise,
                            raw=raw.replace(fps=cut.fps), once=single is not None)
        _check_human(walk)
        return walk

    def _played_twice(self, pose: Pose, single: CycleCut) -> tuple[Pose, CycleCut]:
        """A short pass's one whole cycle (:func:`synthesis.gait_events.one_cycle`) made to walk in
        place, closed at its seam and played twice: the pose and the cut of its two cycles."""
        k = max(3, int(round(single.end - single.start)) + 1)
        cycle = pose.sample(np.linspace(single.start, single.end, k))
        cycle = close_seam(walk_in_place(cycle, self.root, self.sides), self.root)
        right = (single.right[0] - single.start) * (k - 1) / (single.end - single.start)
        n = k - 1
        return tile_loop(cycle, self.root, 2), CycleCut(0.0, float(n), float(2 * n), (right, right + n), single.speed)

    def _best_cut(self, pairs: list[CycleCut], positions: np.ndarray, yaw: np.ndarray | None, fps: float,
                  *, name: str) -> tuple[CycleCut, float]:
        """Of a take's steady cycle pairs (nearest the middle first), the one to cut, and its turn per
        gait cycle (degrees, how far the body's heading swings over the pair, every way it turns):
        among the pairs that turn at most TURN_LIMIT_DEG per cycle (every pair of a straight take),
        those whose ends meet (:func:`_seam_gap` within SEAM_SLACK of the best pair's, or
        SEAM_MEETS_CM), the straightest (within TURN_TIE_DEG per cycle, the one nearest the middle
        of the take): straightening distorts a walk the less, the less it turns."""
        steps = np.abs(np.diff(yaw)) if yaw is not None else None
        turns = [0.0 if steps is None else
                 float(np.degrees(steps[int(c.start):int(np.ceil(c.end))].sum())) / 2 for c in pairs]
        usable = [(c, t) for c, t in zip(pairs, turns) if t <= TURN_LIMIT_DEG]
        if not usable:
            raise GaitCycleError(f"{name or 'walk'}: turns {min(turns):.0f} degrees per gait cycle over "
                                 f"its straightest "
                                 f"two steady cycles; at most {TURN_LIMIT_DEG:g} can be straightened (a tighter turn "
                                 "pivots more than it walks)")
        gaps = [float(_seam_gap(positions, c.start, c.end, self.root, fps=fps)) for c, _ in usable]
        good = max(SEAM_MEETS_CM, SEAM_SLACK * min(gaps))
        meet = [(c, t) for (c, t), g in zip(usable, gaps) if g <= good]
        least = min(t for _, t in meet)
        return next((c, t) for c, t in meet if t <= least + TURN_TIE_DEG)

    def _check_travel(self, positions: np.ndarray, fps: float, name: str) -> None:
        velocity, _ = travel_fit(positions[:, self.root], fps)
        speed = float(np.hypot(*velocity))
        if speed <= TRAVEL_CHECK_SPEED:
            return
        angle = float(np.degrees(np.arccos(np.clip(velocity[1] / speed, -1, 1))))
        if angle > TRAVEL_MAX_ANGLE:
            what = "backwards" if angle > 135 else "sideways"
            raise GaitCycleError(f"{name or 'walk'}: travels {what}, {angle:.0f} degrees away from where the body "
                                 f"faces (at {speed:.0f} cm/s); the gait space takes walks forward only "
                                 f"(at most {TRAVEL_MAX_ANGLE:.0f} degrees off)")


def _check_human(walk: PreparedWalk) -> None:
    """GaitCycleError unless the walk's cycle duration and stride are a person's."""
    cycle, stride = walk.duration / 2, walk.stride
    problems = [f"{what} {v:.3g} {unit} (a person's: {lo:g}-{hi:g})"
                for what, v, unit, (lo, hi) in (("a gait cycle of", cycle, "s", CYCLE_S),
                                               ("a stride of", stride, "cm", STRIDE_CM)) if not lo <= v <= hi]
    if problems:
        raise GaitCycleError(f"{walk.name or 'walk'}: {' and '.join(problems)}; is its Frame Time or its "
                             "length unit wrong?")


# a pair of cycles whose ends lie within this (cm) of each other, or within this factor of the best
# pair's, meets well enough: of those, the straightest is cut, and of pairs that turn within
# TURN_TIE_DEG per cycle of the straightest, the one nearest the middle (a take's cycles differ along
# it, and its middle is steadiest: straightening a turn of 37 degrees per cycle keeps a walk's scores
# within cosine 0.99 of the straight take's, while cycles from elsewhere in one take differ by up to 0.89)
SEAM_MEETS_CM, SEAM_SLACK = 2.0, 2.0
TURN_TIE_DEG = 20.0


def _seam_gap(positions: np.ndarray, start: float, ends, root: int, *, fps: float) -> np.ndarray:
    """How far apart (cm, root mean square over joints) a take's pose at `start` and at each of
    `ends` (fractional frames) are: the joints relative to the body root's floor position, and their
    velocities (over SEAM_STEP_S either way, so the same at any frame rate) times 0.1 s (so that a
    seam where the poses meet but the movement jumps counts)."""
    rel = positions.copy()
    rel[..., [0, 2]] -= positions[:, root:root + 1, [0, 2]]

    def at(x, f):
        """x (F, J, 3) at fractional frames f (any shape), clamped to the take."""
        f = np.clip(np.asarray(f, dtype=float), 0.0, len(x) - 1)
        lo = np.minimum(np.floor(f).astype(int), len(x) - 2)
        w = (f - lo)[..., None, None]
        return x[lo] * (1 - w) + x[lo + 1] * w
    h = SEAM_STEP_S * fps
    vel = lambda f: (at(positions, np.asarray(f) + h) - at(positions, np.asarray(f) - h)) / (2 * SEAM_STEP_S) * 0.1
    a = np.concatenate([at(rel, start), vel(start)])
    ends = np.asarray(ends, dtype=float)
    b = np.concatenate([at(rel, ends), vel(ends)], axis=-2)
    return np.sqrt(np.mean(np.sum((b - a) ** 2, axis=-1), axis=-1))


SEAM_STEP_S = 1.0 / 30.0


def _same_take(a: Pose, b: Pose) -> bool:
    """Whether two poses are one recording (to 0.01 cm and 0.02 degrees at every frame), whatever
    their names: a take copied under a second file name."""
    if a.rotations.shape != b.rotations.shape or not np.isclose(a.fps, b.fps):
        return False
    if not np.allclose(a.translations[0], b.translations[0], atol=0.01, rtol=0):  # most pairs part here
        return False
    if not np.allclose(a.translations, b.translations, atol=0.01, rtol=0):
        return False
    return bool(np.all(np.abs(np.sum(a.rotations * b.rotations, axis=-1)) > 1 - 1e-8))


def once_each(poses: list[Pose]) -> tuple[list[Pose], list[tuple[str, str]]]:
    """The poses with each recording once (the first of its names kept), and (name, reason) for each
    copy left out: a copy would be a walker beside its own double in a trial."""
    kept, copies = [], []
    for p in poses:
        first = next((k for k in kept if _same_take(k, p)), None)
        if first is None:
            kept.append(p)
        else:
            copies.append((p.name, f"{p.name}: the same take as {first.name} (the same motion at every frame); "
                                   f"kept once, as {first.name}"))
    return kept, copies

