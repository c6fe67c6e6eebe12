"""The gait space (paper eq. 1-4): registered walks in a PCA space, and exaggeration in it."""
from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from .gait_events import (CycleCut, GaitCycleError, find_feet, is_loop, loop_cycles, one_cycle,
                          periodic_heel_strikes, periodic_toe_offs, steady_pairs)
from .figure import Capture, fill_joints, to_figure, typical_rotations, unit_for
from .inplace import (STRAIGHT_DEG, TURN_LIMIT_DEG, body_sides, close_seam, face_forward, heading_track, level_floor,
                      move_body, straighten, tile_loop, travel_fit, walk_in_place)
from .contacts import CONTACT_TOLERANCE_CM, Leg, contact_at, foot_points, stance_floor
from .limits import LimitReport, PoseRange, global_rotations
from .motion import Motion
from .pose import Pose, compose, inverse, slerp
from .pose_vectors import PoseCoder
from .registration import register
from .joint_map import CaptureError, JointMapError, check_joint_map
from .retarget import canonical_skeleton, retarget
from .skeleton import Skeleton
from .timing import DURATION_LIMIT, StrideFit, TimingModel, stride_length

TIMINGS = ("registration", "stride")
_PARAMS = ("n_components", "pose", "timing", "reference", "window", "slope_limit", "tolerance", "feet",
           "skeleton", "loop", "limits", "joint_map", "unit", "up", "on_error")
# an overground take whose travel is faster than this (cm/s) must travel the way the body faces
_TRAVEL_CHECK_SPEED = 20.0
_TRAVEL_MAX_ANGLE = 45.0
# What a human walk's numbers can be. A take outside them has a wrong Frame Time (milliseconds, a
# frame count) or scale, or is not a walk; it would drag the stride fit and every walk synthesised.
FRAME_RATE_HZ = (10.0, 1000.0)
CYCLE_S = (0.5, 3.0)  # one gait cycle (two steps)
STRIDE_CM = (30.0, 300.0)  # one gait cycle's length
# and how far one take may lie from the sample's median (a factor either way, from 5 takes on);
# the 175 real takes lie within 0.78-1.25 (cycle duration) and 0.55-1.26 (stride) of theirs
CYCLE_FACTOR, STRIDE_FACTOR, FACTOR_FROM = 2.0, 2.5, 5


@dataclass(frozen=True, eq=False)
class Synthesis:
    """One exaggerated walk and what its limits did.

    motion: the walk (a loop facing +Z in place). m: the level asked for. limited: the joints the
    range limit changed, and by how much (:class:`synthesis.limits.LimitReport`). duration_factor:
    the exponent its duration ratio to the mean got (1 + m/4 unless the duration limit bound).
    timing_share: the share of the within-cycle timing past the walker it kept (1 unless the speed
    limit bound). contact: (n_ref, 2, 2) whether each foot's (left, right) heel and toes (in that
    order) touch the floor at each reference frame: the walker's own contact timing
    (:meth:`GaitSpace.contact_pattern`) exaggerated with the level, as the pose is; times: (n_ref,)
    seconds into `motion` of each reference frame.
    """

    motion: Motion
    m: float
    limited: LimitReport
    duration_factor: float
    timing_share: float = 1.0
    contact: np.ndarray | None = None
    times: np.ndarray | None = None

    def contact_at(self, seconds: np.ndarray) -> np.ndarray:
        """(k, 2, 2) the contact (feet x heel, toes) at `seconds` (k,) into the walk, looping past its end."""
        if self.contact is None or self.times is None:
            raise ValueError("this synthesis carries no contact timing")
        return contact_at(self.contact, self.times, seconds)

    @property
    def binds(self) -> bool:
        """Whether a limit changed this walk by more than a trace (0.5 degrees, 0.5 cm, 1 % of its
        duration's exponent or of its timing)."""
        factor = 1.0 + self.m / 4.0
        return (any(v > 0.5 for v in self.limited.changed.values()) or abs(self.duration_factor - factor) > 0.01
                or self.timing_share < 0.99)


@dataclass(frozen=True, eq=False)
class PreparedWalk:
    """A walk made ready for the space (steps 3-6 of the pipeline).

    name: the walk's label. cut: the two cycles, on the canonical skeleton, walking in place
    facing +Z, from one left heel strike to the next but one (last frame = same phase as the
    first), sampled at the space's frame rate whatever the take's. events: where the cut lay in the take (fractional frames of the take; for a loop,
    frames of the loop played on, see :func:`synthesis.gait_events.loop_cycles`). loop: whether
    the take was a loop. duration: seconds of the two cycles in the take. stride: mean stride
    length (cm). turn: degrees per gait cycle the walk turned over the cut, taken out (a walk on
    a curve; 0 for a straight one, :data:`synthesis.inplace.STRAIGHT_DEG`). seam_cm: how far apart the
    take's poses at the cut's two ends were (cm, :func:`_seam_gap`), what closing the loop took
    (:func:`synthesis.inplace.close_seam`); floor_rise: how far the take's floor rose, cm per metre
    of travel, levelled out (:func:`synthesis.inplace.level_floor`; 0 for a loop or a treadmill take);
    raw: the cut as recorded (its floor levelled), before it was closed. once: the take is a short
    pass with one whole cycle, cut as that cycle played twice (:meth:`GaitSpace._played_twice`). warp:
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


class GaitSpace:
    """Registered walks in a PCA space: theta = theta0 + alpha E.

    Parameters (checked by ``fit``)
    ----------
    n_components: None keeps all components; an int keeps that many; a float in (0, 1) keeps the
        fewest components whose explained variance reaches that fraction.
    pose: 'tangent' (default) or 'euler' pose vectors (see :mod:`synthesis.pose_vectors`).
    timing: how a synthesised walk is timed.
        'registration' (default): each walker's registration curve in seconds (:attr:`PreparedWalk.times`)
        is exaggerated with the same factor as its pose, t = t0 + (1 + m/4) (t_w - t0), t0 the
        samples' mean curve; so at m = 0 a walk has its recorded duration and within-cycle timing,
        at m = -4 the mean timing (Kovar & Gleicher blend timing through the registration curve).
        'stride' (the paper's rule, 4.2): every walk plays on the reference's frame spacing,
        re-timed to T = k l + a from its stride length l, with k and a fitted on the samples.
    reference: 'medoid' (default: the walk nearest all others under linear time normalisation),
        or the index or name of a walk.
    window: frames either side in the Kovar-Gleicher point clouds. slope_limit: most
        consecutive frames one walk may hold while the other moves (DTW), or None.
    tolerance: how far (fraction) a steady cycle's speed and duration may lie from the take's median.
    feet: names of the left and right foot joints (short for joint_map's Foot_L and Foot_R).
    joint_map: figure role -> joint name for joints of the takes' skeletons whose names do not say
        what they are (:mod:`synthesis.joint_map`); every take is put on the figure
        (:func:`synthesis.figure.to_figure`) whatever its skeleton.
    unit: the takes' length unit ('auto': from the walker's height; or mm, cm, m, in, cmu), or a table
        of take-name patterns to units for one rig's takes in a pooled sample (:func:`synthesis.figure.unit_for`).
    up: the takes' up axis ('auto': from feet to head; or x, y, z, -x, -y, -z).
    skeleton: the canonical skeleton (the figure's topology); the mean of the walks' when None.
    loop: 'auto' (default) finds out per walk whether it loops (:func:`synthesis.gait_events.is_loop`:
        its last frame repeats its first phase, as the walks ``exaggerate`` writes do); True or False
        declares it for every walk. Loops are cut with periodic heel strikes; a one-cycle loop is
        played twice.
    limits: True (default) keeps every exaggeration past the walker (m > 0) within the sample's
        range: joint rotations and the body root's translation (:mod:`synthesis.limits`) and the
        duration (:data:`synthesis.timing.DURATION_LIMIT`); False exaggerates without them.
    on_error: 'raise' (default) or 'skip' walks whose skeleton, unit or up axis cannot be told, with
        no two usable cycles, or whose frame rate,
        cycle duration or stride is not a person's (FRAME_RATE_HZ, CYCLE_S, STRIDE_CM) or lies far
        from the other walks' (CYCLE_FACTOR, STRIDE_FACTOR) (skipped ones are listed in
        ``skipped_`` with the reason, and a warning is given).

    Learned attributes (after ``fit``; a failed fit changes none of them):
    mean_ (D,) theta0; components_ (K, D) E, rows orthonormal; explained_variance_ (K,);
    explained_variance_ratio_ (K,); scores_ (n, K) alpha of each sample; walks_ (n PreparedWalk,
    registered); names_ (n,); reference_ (index into walks_); reference_pose_ (the reference's
    cut); reference_positions_ (n_ref, J, 3) cm; skeleton_ (canonical Skeleton); root_ (body root
    joint); feet_ (left, right foot joints); sides_ ((left, right) hip and shoulder joints that
    give the heading); timing_model_ (TimingModel of the registration curves); times_mean_ (n_ref,)
    the mean registration curve t0 in seconds; range_ (PoseRange: the sample's joint rotations);
    stride_fit_ (StrideFit, T = k l + a); fps_ (the rate every cut is sampled at and walks are
    written at: the samples' median); coder_ (PoseCoder); captures_ ({name: Capture}: each
    fitted take's unit, up axis, height and joint map); contacts_ ((n, n_ref, 2, 2) each sample
    walk's :meth:`contact_pattern`); fill_rotations_ ((21, 4) each figure
    joint's typical local rotation in the takes that have it, given to the joints a take lacks);
    skipped_ ([(name, reason)]).
    """

    def __init__(self, n_components: int | float | None = None, pose: str = "tangent",
                 timing: str = "registration", reference: str | int = "medoid", window: int = 2,
                 slope_limit: int | None = 2, tolerance: float = 0.15, feet: tuple[str, str] | None = None,
                 skeleton: Skeleton | None = None, loop: str | bool = "auto", limits: bool = True,
                 joint_map: dict[str, str | None] | None = None, unit: str | dict[str, str] = "auto", up: str = "auto",
                 on_error: str = "raise"):
        self.n_components = n_components
        self.pose = pose
        self.timing = timing
        self.reference = reference
        self.window = window
        self.slope_limit = slope_limit
        self.tolerance = tolerance
        self.feet = feet
        self.skeleton = skeleton
        self.loop = loop
        self.limits = limits
        self.joint_map = joint_map
        self.unit = unit
        self.up = up
        self.on_error = on_error

    # ------------------------------------------------------------------ parameters
    def get_params(self, deep: bool = True) -> dict:
        """The constructor's parameters by name (scikit-learn's convention; `deep` has no effect)."""
        return {k: getattr(self, k) for k in _PARAMS}

    def set_params(self, **params) -> "GaitSpace":
        """Set constructor parameters by name; returns self. Unknown names raise ValueError."""
        for k, v in params.items():
            if k not in _PARAMS:
                raise ValueError(f"GaitSpace has no parameter {k!r}; parameters are {', '.join(_PARAMS)}")
            setattr(self, k, v)
        return self

    def _check_params(self) -> None:
        if self.timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {self.timing!r}")
        if self.on_error not in ("raise", "skip"):
            raise ValueError(f"on_error must be 'raise' or 'skip', got {self.on_error!r}")
        if not isinstance(self.limits, bool):
            raise ValueError(f"limits must be True or False, got {self.limits!r}")
        if not (isinstance(self.loop, bool) or self.loop == "auto"):
            raise ValueError(f"loop must be 'auto', True or False, got {self.loop!r}")
        if not (isinstance(self.window, (int, np.integer)) and 0 <= self.window <= 30):
            raise ValueError(f"window must be a whole number of frames in 0..30, got {self.window!r}")
        if self.slope_limit is not None and not (isinstance(self.slope_limit, (int, np.integer))
                                                 and self.slope_limit >= 1):
            raise ValueError(f"slope_limit must be None or a whole number >= 1, got {self.slope_limit!r}")
        if not (isinstance(self.tolerance, (int, float)) and 0 < self.tolerance < 1):
            raise ValueError(f"tolerance must be a fraction in (0, 1), got {self.tolerance!r}")
        PoseCoder(self.pose)
        self._map()

    def _map(self) -> dict[str, str | None]:
        """The joint map with `feet` in it, checked."""
        given = dict(check_joint_map(self.joint_map or {}, "joint_map"))
        if self.feet is not None:
            if len(self.feet) != 2 or not all(isinstance(f, str) for f in self.feet):
                raise ValueError(f"feet must be the names of the left and right foot joints, got {self.feet!r}")
            given.setdefault("Foot_L", self.feet[0])
            given.setdefault("Foot_R", self.feet[1])
        return given

    def capture(self, motion: Motion | Pose) -> tuple[Pose, Capture]:
        """A take on the figure (cm, +Y up) and what was found about its file; GaitCycleError (a
        CaptureError) naming the take where its skeleton, unit or up axis cannot be told."""
        pose = motion if isinstance(motion, Pose) else Pose.from_motion(motion)
        try:
            figure, found = to_figure(pose, self._map(), unit_for(pose.name, self.unit), self.up)
        except CaptureError as err:
            raise FigureError(str(err)) from None
        if found.filled and hasattr(self, "fill_rotations_"):
            figure = fill_joints(figure, found.filled, self.fill_rotations_)
        return figure, found

    # ------------------------------------------------------------------ steps 3-6
    def prepare(self, motion: Motion | Pose) -> PreparedWalk:
        """Retarget, face +Z by the body, find two cycles, cut them and make them walk in place.

        A take (not a loop) gives its two steady cycles nearest its middle; it must travel the way
        the body faces when it travels at all (a sidestep or a backward walk raises GaitCycleError).
        A loop gives two cycles from the left heel strike nearest its first frame (played on past
        its end; a one-cycle loop twice). A take with one whole cycle and too few heel strikes for two (a
        short pass across a small volume) gives that cycle, in place and closed at its seam, played
        twice (``once``; :meth:`fit` warns naming them). A take along a curve (its heading, followed over a
        second, turns by more than :data:`~synthesis.inplace.STRAIGHT_DEG`) is straightened first,
        frame by frame (:func:`~synthesis.inplace.straighten`); one that turns more than
        :data:`~synthesis.inplace.TURN_LIMIT_DEG` per gait cycle over its cut raises GaitCycleError.
        A take whose floor rises or falls over it (a walkway that tilts) is levelled first
        (:func:`~synthesis.inplace.level_floor`; ``floor_rise`` says by how much).
        """
        self._check_fitted("skeleton_")
        return self._prepare(self.capture(motion)[0])

    def _prepare(self, pose: Pose) -> PreparedWalk:
        lo, hi = FRAME_RATE_HZ
        if not lo <= pose.fps <= hi:
            raise GaitCycleError(f"{pose.name or 'walk'}: a frame rate of {pose.fps:.6g} Hz (Frame Time "
                                 f"{1 / pose.fps:.6g} s) is not a motion capture rate ({lo:g}-{hi:g} Hz); "
                                 "is its Frame Time in milliseconds, or a frame count?")
        pose = retarget(pose, self.skeleton_, self.root_, self.feet_[0])
        yaw = heading_track(pose.positions(), self.sides_, pose.fps)
        curved = self.loop is not True and np.ptp(yaw) > np.radians(STRAIGHT_DEG)
        if curved:
            yaw = yaw - yaw[len(yaw) // 2]
            pose = straighten(pose, self.root_, yaw)
        pose, positions = face_forward(pose, self.root_, self.sides_)
        loop = not curved and (is_loop(positions, self.root_, self.feet_, pose.fps) if self.loop == "auto"
                               else bool(self.loop))
        single = None
        if loop:
            events = loop_cycles(positions, self.root_, self.feet_, pose.fps, pose.name)
            pose = tile_loop(pose, self.root_, 3)
            positions = pose.positions()
            turn, rise = 0.0, 0.0
        else:
            toes = [c for f in self.feet_ for c in self.skeleton_.children(f)]
            pose, positions, rise = level_floor(pose, positions, self.root_, [*self.feet_, *toes])
            self._check_travel(positions, pose.fps, pose.name)
            single = one_cycle(positions, self.root_, self.feet_, pose.fps)
            if single is None:
                pairs = steady_pairs(positions, self.root_, self.feet_, pose.fps, pose.name, self.tolerance)
                events, turn = self._best_cut(pairs, positions, yaw if curved else None, pose.fps, pose.name)
            else:
                steps = np.abs(np.diff(yaw))[int(single.start):int(np.ceil(single.end))] if curved else np.zeros(0)
                turn = float(np.degrees(steps.sum()))
                if turn > TURN_LIMIT_DEG:
                    raise GaitCycleError(f"{pose.name or 'walk'}: turns {turn:.0f} degrees over its one whole gait "
                                         f"cycle; at most {TURN_LIMIT_DEG:g} can be straightened")
                seam = float(_seam_gap(positions, single.start, single.end, self.root_, pose.fps))
                pose, events = self._played_twice(pose, single)
                positions = pose.positions()
        duration = (events.end - events.start) / pose.fps
        # every cut at one rate, so that registration's windows and steps span the same time whatever
        # rate a take was captured at
        n = max(3, int(round(duration * self.fps_)) + 1)
        raw = walk_in_place(pose.sample(np.linspace(events.start, events.end, n)), self.root_, self.sides_)
        cut = close_seam(raw, self.root_).replace(fps=(n - 1) / duration)
        # on its own stance feet: where a capture put its floor (or its origin) is no part of the walk
        floor = stance_floor(cut.positions(), self._feet())
        cut, raw = (move_body(p, self.root_, 0.0, np.array([0.0, -floor, 0.0])) for p in (cut, raw))
        stride = stride_length(cut.positions(), self.root_, self.feet_, cut.fps)
        if single is None:
            seam = float(_seam_gap(positions, events.start, events.end, self.root_, pose.fps))
        walk = PreparedWalk(pose.name, cut, events, duration, stride, loop, turn=turn, seam_cm=seam, floor_rise=rise,
                            raw=raw.replace(fps=cut.fps), once=single is not None)
        _check_human(walk)
        return walk

    def _played_twice(self, pose: Pose, single: CycleCut) -> tuple[Pose, CycleCut]:
        """A short pass's one whole cycle (:func:`synthesis.gait_events.one_cycle`) made to walk in
        place, closed at its seam and played twice: the pose and the cut of its two cycles."""
        k = max(3, int(round(single.end - single.start)) + 1)
        cycle = pose.sample(np.linspace(single.start, single.end, k))
        cycle = close_seam(walk_in_place(cycle, self.root_, self.sides_), self.root_)
        right = (single.right[0] - single.start) * (k - 1) / (single.end - single.start)
        n = k - 1
        return tile_loop(cycle, self.root_, 2), CycleCut(0.0, float(n), float(2 * n), (right, right + n), single.speed)

    def _best_cut(self, pairs: list[CycleCut], positions: np.ndarray, yaw: np.ndarray | None, fps: float,
                  name: str) -> tuple[CycleCut, float]:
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
            raise GaitCycleError(f"{name or 'walk'}: turns {min(turns):.0f} degrees per gait cycle over its straightest "
                                 f"two steady cycles; at most {TURN_LIMIT_DEG:g} can be straightened (a tighter turn "
                                 "pivots more than it walks)")
        gaps = [float(_seam_gap(positions, c.start, c.end, self.root_, fps)) for c, _ in usable]
        good = max(SEAM_MEETS_CM, SEAM_SLACK * min(gaps))
        meet = [(c, t) for (c, t), g in zip(usable, gaps) if g <= good]
        least = min(t for _, t in meet)
        return next((c, t) for c, t in meet if t <= least + TURN_TIE_DEG)

    def _check_travel(self, positions: np.ndarray, fps: float, name: str) -> None:
        velocity, _ = travel_fit(positions[:, self.root_], fps)
        speed = float(np.hypot(*velocity))
        if speed <= _TRAVEL_CHECK_SPEED:
            return
        angle = float(np.degrees(np.arccos(np.clip(velocity[1] / speed, -1, 1))))
        if angle > _TRAVEL_MAX_ANGLE:
            what = "backwards" if angle > 135 else "sideways"
            raise GaitCycleError(f"{name or 'walk'}: travels {what}, {angle:.0f} degrees away from where the body "
                                 f"faces (at {speed:.0f} cm/s); the gait space takes walks forward only "
                                 f"(at most {_TRAVEL_MAX_ANGLE:.0f} degrees off)")

    def align(self, walk: PreparedWalk) -> PreparedWalk:
        """Register a prepared walk onto the reference timeline."""
        self._check_fitted("reference_pose_")
        # every cut is closed into a loop (close_seam), the reference's too
        warp = register(self.reference_positions_, walk.cut.positions(), self.window, self.slope_limit, loop=True)
        aligned = walk.cut.sample(warp, fps=self.reference_pose_.fps)
        return replace(walk, warp=warp, aligned=aligned)

    # ------------------------------------------------------------------ fit
    def fit(self, motions: Sequence[Motion | Pose]) -> "GaitSpace":
        """Run the pipeline on sample walks and fit the PCA space. Returns self.

        The parameters are checked here; the learned attributes are set only once the whole fit
        has succeeded.
        """
        self._check_params()
        work = type(self)(**self.get_params())
        work._fit([m if isinstance(m, Pose) else Pose.from_motion(m) for m in motions])
        for k, v in vars(work).items():
            if k.endswith("_"):
                setattr(self, k, v)
        return self

    def _fit(self, poses: list[Pose]) -> None:
        if len(poses) < 2:
            raise ValueError(f"a gait space needs at least two walks, got {len(poses)}")
        self.skipped_, figures, self.captures_ = [], [], {}
        poses, self.skipped_ = _once_each(poses)
        named = {j for j in check_joint_map(self.joint_map or {}).values() if j is not None}
        if named and not any(named & set(p.skeleton.names) for p in poses):
            # a map for a lab's rig applies to the takes that have its joints: one no take has is a mistake
            raise JointMapError(f"the joint map names {', '.join(map(repr, sorted(named)))}, a joint of none of the "
                                f"{len(poses)} takes (their first has {', '.join(poses[0].skeleton.names)})")
        for p in poses:
            try:
                figure, self.captures_[p.name] = self.capture(p)
                figures.append(figure)
            except FigureError as err:
                if self.on_error == "raise":
                    raise
                self.skipped_.append((p.name, str(err)))
        if len(figures) < 2:
            more = f" ({len(self.skipped_) - 1} more takes cannot either)" if len(self.skipped_) > 1 else ""
            raise ValueError(f"fewer than two walks can be put on the figure: {self.skipped_[0][1]}{more}")
        found = [self.captures_[p.name] for p in figures]
        self.fill_rotations_ = typical_rotations(figures, [c.filled for c in found])
        figures = [fill_joints(p, c.filled, self.fill_rotations_) if c.filled else p for p, c in zip(figures, found)]
        sk0 = figures[0].skeleton
        self.root_ = 0
        self.feet_ = find_feet(sk0)
        self.sides_ = body_sides(sk0, self.feet_)
        self.skeleton_ = self.skeleton if self.skeleton is not None else canonical_skeleton(figures)
        self.fps_ = float(np.median([p.fps for p in figures]))
        walks = []
        for p in figures:
            try:
                walks.append(self._prepare(p))
            except GaitCycleError as err:
                if self.on_error == "raise":
                    raise
                self.skipped_.append((p.name, str(err)))
        walks = self._drop_outliers(walks)
        for _, reason in self.skipped_:  # one line each, naming the take (a command prints them as they are)
            warnings.warn(f"skipped {reason}", stacklevel=3)
        once = [w.name for w in walks if w.once]
        if once:
            warnings.warn(f"{len(once)} short passes with one whole gait cycle, each used as that cycle played twice: "
                          + ", ".join(once), stacklevel=3)
        if len(walks) < 2:
            raise ValueError("fewer than two walks have two usable gait cycles")
        self.reference_ = self._choose_reference(walks)
        self.reference_pose_ = walks[self.reference_].cut
        self.reference_positions_ = self.reference_pose_.positions()
        self.walks_ = [self.align(w) for w in walks]
        self.coder_ = PoseCoder(self.pose).fit([w.aligned for w in self.walks_], self.skeleton_, self.root_)
        self.names_ = [w.name for w in self.walks_]
        self.stride_fit_ = StrideFit.fit([w.stride for w in self.walks_], [w.duration for w in self.walks_])
        self.timing_model_ = TimingModel.fit(np.array([w.times for w in self.walks_]))
        self.times_mean_ = self.timing_model_.mean_curve()
        self.range_ = PoseRange.fit([w.aligned for w in self.walks_], [w.times for w in self.walks_], self.root_)
        self.contacts_ = np.stack([self.contact_pattern(w) for w in self.walks_])
        data = np.stack([self.coder_.encode(w.aligned) for w in self.walks_])
        self.mean_ = data.mean(axis=0)
        _, sing, vt = np.linalg.svd(data - self.mean_, full_matrices=False)
        var = sing ** 2 / max(len(data) - 1, 1)
        k = self._n_kept(var)
        self.components_ = vt[:k]
        self.explained_variance_ = var[:k]
        self.explained_variance_ratio_ = var[:k] / var.sum() if var.sum() > 0 else np.zeros(k)
        self.scores_ = (data - self.mean_) @ self.components_.T

    def _drop_outliers(self, walks: list[PreparedWalk]) -> list[PreparedWalk]:
        """Walks whose cycle duration or stride is far from the sample's median are refused
        (on_error='raise') or skipped, named, with the reason."""
        if len(walks) < FACTOR_FROM:
            return walks
        cycle = np.array([w.duration / 2 for w in walks])
        stride = np.array([w.stride for w in walks])
        keep = []
        for w, c, l in zip(walks, cycle, stride):
            why = [f"{what} {v:.3g} {unit} is {v / med:.2f} times the sample's median ({med:.3g} {unit})"
                   for what, v, med, unit, f in (("a cycle of", c, np.median(cycle), "s", CYCLE_FACTOR),
                                                 ("a stride of", l, np.median(stride), "cm", STRIDE_FACTOR))
                   if not 1 / f <= v / med <= f]
            if not why:
                keep.append(w)
                continue
            err = GaitCycleError(f"{w.name or 'walk'}: {' and '.join(why)}; a wrong Frame Time or scale, or not "
                                 "the same kind of walk as the others")
            if self.on_error == "raise":
                raise err
            self.skipped_.append((w.name, str(err)))
        return keep

    def _n_kept(self, var: np.ndarray) -> int:
        n = self.n_components
        if n is None:
            return len(var)
        if isinstance(n, float) and 0 < n < 1:
            return int(np.searchsorted(np.cumsum(var) / var.sum(), n) + 1)
        if isinstance(n, (int, np.integer)) and 1 <= n <= len(var):
            return int(n)
        raise ValueError(f"n_components must be None, an int in [1, {len(var)}] or a float in (0, 1), got {n!r}")

    def _choose_reference(self, walks: list[PreparedWalk]) -> int:
        if isinstance(self.reference, (int, np.integer)) and not isinstance(self.reference, bool):
            if not 0 <= self.reference < len(walks):
                raise ValueError(f"reference index {self.reference} is outside 0..{len(walks) - 1}")
            return int(self.reference)
        if self.reference != "medoid":
            names = [w.name for w in walks]
            if self.reference not in names:
                raise ValueError(f"reference {self.reference!r} is neither 'medoid' nor a walk name")
            return names.index(self.reference)
        # linear time normalisation to 64 frames, then the walk with the least summed distance
        stacks = np.stack([w.cut.sample(np.linspace(0, w.cut.n_frames - 1, 64)).positions().reshape(-1)
                           for w in walks])
        sq = np.sum(stacks ** 2, axis=1)
        dist = np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * stacks @ stacks.T, 0))
        return int(np.argmin(dist.sum(axis=1)))

    # ------------------------------------------------------------------ vectors
    def _registered(self, motion: Motion | Pose | PreparedWalk) -> PreparedWalk:
        if isinstance(motion, PreparedWalk):
            return motion if motion.aligned is not None else self.align(motion)
        return self.align(self.prepare(motion))

    def vector(self, motion: Motion | Pose | PreparedWalk) -> np.ndarray:
        """theta (D,): the pose vector of any walk, after the full pipeline (or of a prepared walk)."""
        self._check_fitted("mean_")
        return self.coder_.encode(self._registered(motion).aligned)

    def scores(self, motion: Motion | Pose | PreparedWalk) -> np.ndarray:
        """alpha (K,) = (theta - theta0) E^T for any walk, in the sample or not (eq. 3)."""
        return (self.vector(motion) - self.mean_) @ self.components_.T

    def transform(self, motions: Sequence[Motion | Pose | PreparedWalk]) -> np.ndarray:
        """(n, K) scores of several walks (scikit-learn's name for the batch of :meth:`scores`)."""
        self._check_fitted("mean_")
        return np.stack([self.scores(m) for m in motions]) if len(motions) else np.zeros((0, len(self.components_)))

    def exaggerate(self, motion: Motion | Pose | PreparedWalk, m: float, retime: bool = True) -> Motion:
        """The walk at exaggeration level m as a Motion (:meth:`synthesise` says what its limits did)."""
        return self.synthesise(motion, m, retime).motion

    def synthesise(self, motion: Motion | Pose | PreparedWalk, m: float, retime: bool = True, *,
                   hold: np.ndarray | None = None) -> Synthesis:
        """A walker exaggerated to level m (m = -4: the mean walk; 0: the walker; 4: twice its deviation).

        In the sample, with every component kept, this is the paper's x = theta0 + (1 + m/4) alpha E.
        For any walk, in the sample or not: from the mean (m = -4) to the walker (m = 0) it is the
        walk between them, x = theta0 + (1 + m/4)(theta - theta0); past the walker it is the
        paper's second form x = theta + (m/4) alpha E, the walker plus more of its deviation as the
        space sees it. So m = 0 is always the walker as registered, and m = -4 always the mean walk.
        With `limits`, a walk past the walker is kept within the sample's range (joint rotations,
        the body root's translation, the duration). With timing='registration' the duration is
        exaggerated as a ratio to the mean and the within-cycle timing with the pose
        (:meth:`TimingModel.exaggerate`). retime=False leaves the walk on the reference timeline.
        The walk is a loop facing +Z in place: its last frame is the first phase again.

        hold : ndarray of shape (n_ref, J) or (J,), default=None
            The share of its way from the walker (m = 0) to level m each joint keeps at each
            reference frame (1: all of it, 0: the walker's own pose there; the root's share moves
            its translation too). A stimulus set holds back the joints and frames its judges find
            beyond a person (:mod:`stimuli.remake`); the timing is the level's.
        """
        if not np.isfinite(m):
            raise ValueError(f"m must be a finite number, got {m!r}")
        self._check_fitted("mean_")
        walk = self._registered(motion)
        factor = 1.0 + m / 4.0
        theta = self.coder_.encode(walk.aligned)
        if factor <= 1:
            x = self.mean_ + factor * (theta - self.mean_)
        else:
            x = theta + (factor - 1) * ((theta - self.mean_) @ self.components_.T) @ self.components_
        name = f"{walk.name or 'walk'}_m{m:g}"
        fps = self.reference_pose_.fps
        pose = self.coder_.decode(x, fps, name)
        own = self.coder_.decode(theta, fps, name)
        # between the mean and the walker a walk stays inside the range its two ends lie in
        limit = self.limits and factor > 1
        world = global_rotations(own) if limit else None
        if self.timing == "registration":
            shortest = self.range_.shortest_duration(world, walk.times) if limit else 0.0
            timed = lambda share: self.timing_model_.exaggerate(walk.times, factor, self.limits, share, shortest)
            share = self.range_.timing_share(world, walk.times, lambda u: timed(u)[0]) if limit else 1.0
            times, got = timed(share)
        else:
            share = 1.0
            times, got = np.linspace(0.0, self._stride_duration(pose), pose.n_frames), factor
        limited = LimitReport({})
        if limit:
            cap = self.range_.speed_cap(world, walk.times)
            kept, limited = self.range_.limit(own, pose, times, cap, own_times=walk.times)
            # each joint keeps the share of its deviation its cap allows given its parents' motion; where
            # the parents' shares alone cannot bring it down (a within-cycle timing compressed past what
            # the exaggerated pose can take), that timing gives way, halved until every joint is within
            for _ in range(RETIME_TRIES if self.timing == "registration" else 0):
                if np.all(self.range_.fastest(global_rotations(kept), times) <= SPEED_TOLERANCE * cap):
                    break
                share *= 0.5
                times, got = timed(share)
                kept, limited = self.range_.limit(own, pose, times, cap, own_times=walk.times)
            pose = kept
        if hold is not None:
            pose = _held(own, pose, np.broadcast_to(np.asarray(hold, dtype=float), pose.rotations.shape[:2]))
        if self.timing == "stride" and (limit or hold is not None):
            times = np.linspace(0.0, self._stride_duration(pose), pose.n_frames)
        if retime:
            timed, times, frames = self._timed(pose, times)
            # past the walker, a joint the limits changed keeps their result as it is
            part = float(np.clip(factor, 0.0, 1.0))
            names = self.skeleton_.names
            weight = np.array([0.0 if n in limited.changed else part for n in names])
            root_weight = 0.0 if f"{names[self.root_]} translation" in limited.changed else part
            motion = _with_detail(timed, walk, own, frames, weight, root_weight).to_motion()
        else:
            motion, times = pose.to_motion(), np.arange(pose.n_frames) / fps
        own_contact = self.contact_pattern(walk)
        if factor < 1:  # between the sample's contact timing and the walker's, as the pose lies between
            sample = self.contacts_.mean(axis=0)
            own_contact = sample + factor * (own_contact - sample) > 0.5
        return Synthesis(motion, m, limited, got, share, own_contact, times - times[0])

    def _feet(self) -> list[Leg]:
        """The left and right foot (ankle and toe joints) as :class:`synthesis.contacts.Leg`."""
        kids = self.skeleton_.children
        return [Leg(0, 0, f, kids(f)[0] if kids(f) else f) for f in self.feet_]

    def contact_pattern(self, motion: Motion | Pose | PreparedWalk) -> np.ndarray:
        """(n_ref, 2, 2) bool: when a registered walk's feet (left, right) stand on the floor on the
        reference timeline, heel and toes apart.

        A foot stands from its heel strike to its toe-off (Zeni et al.'s gait events, from the feet's
        travel relative to the pelvis: on recordings they give stances of 60-69 % of the cycle, where
        heights do not tell a flat foot from a lifted one across walkers). Within a stance the heel
        stands until the last frame it lies within CONTACT_TOLERANCE_CM of its lowest in that stance
        (heel-off) and the toes from the first frame they do (foot flat); every frame of a stance has
        at least one of them standing.
        """
        walk = self._registered(motion)
        positions = walk.aligned.positions()
        n = len(positions) - 1
        fps = walk.aligned.fps
        legs = self._feet()
        strikes = periodic_heel_strikes(positions, self.root_, self.feet_, fps)
        offs = periodic_toe_offs(positions, self.root_, tuple(leg.toes for leg in legs), fps)
        out = np.zeros((n + 1, 2, 2), dtype=bool)
        for k, leg in enumerate(legs):
            points = foot_points(positions[:n], leg)  # (n, 2, 3) heel, toes
            off = (offs.left, offs.right)[k]
            for s in (strikes.left, strikes.right)[k]:
                if not len(off):
                    continue
                e = s + ((off - s) % n).min()
                idx = np.arange(int(np.ceil(s)), int(np.floor(e)) + 1) % n
                if not len(idx):
                    continue
                h = points[idx, :, 1]
                low = h <= h.min(axis=0) + CONTACT_TOLERANCE_CM
                heel_off = int(np.flatnonzero(low[:, 0]).max())
                flat = int(np.flatnonzero(low[:, 1]).min())
                on = np.zeros((len(idx), 2), dtype=bool)
                on[:heel_off + 1, 0] = True
                on[flat:, 1] = True
                gap = ~on.any(axis=1)  # neither: the lower one stands
                on[gap, np.argmin(h[gap], axis=1)] = True
                out[idx, k] |= on
        out[n] = out[0]
        return out

    def _stride_duration(self, pose: Pose) -> float:
        """The paper's duration of two cycles from the stride length, within the duration limit."""
        duration = self.stride_fit_.predict(stride_length(pose.positions(), self.root_, self.feet_, pose.fps))
        if self.limits:
            lo, hi = self.timing_model_.duration_range
            duration = float(np.clip(duration, DURATION_LIMIT[0] * lo, DURATION_LIMIT[1] * hi))
        return duration

    def inverse_transform(self, alpha: np.ndarray, retime: bool = True, name: str = "",
                          times: np.ndarray | None = None) -> Motion:
        """The walk theta0 + alpha E (alpha: (K,) scores) as a Motion on the canonical skeleton.

        times: (n_ref,) its registration curve in seconds from 0 (timing='registration'; None: the
        mean timing, ``times_mean_``). Ignored with timing='stride', which re-times from the stride
        length.
        """
        self._check_fitted("mean_")
        alpha = np.asarray(alpha, dtype=float)
        if alpha.shape != (len(self.components_),):
            raise ValueError(f"alpha must have shape ({len(self.components_)},), got {alpha.shape}")
        pose = self.coder_.decode(self.mean_ + alpha @ self.components_, self.reference_pose_.fps, name)
        if not retime:
            return pose.to_motion()
        if self.timing == "registration":
            times = self.times_mean_ if times is None else np.asarray(times, dtype=float)
            if times.shape != self.times_mean_.shape:
                raise ValueError(f"times must have shape {self.times_mean_.shape}, got {times.shape}")
            return self._timed(pose, times - times[0])[0].to_motion()
        return self._timed(pose, np.linspace(0.0, self._stride_duration(pose), pose.n_frames))[0].to_motion()

    def _timed(self, pose: Pose, times: np.ndarray) -> tuple[Pose, np.ndarray, np.ndarray]:
        """Resample a walk whose frames fall at `times` (s) onto an even grid near fps_; returns it,
        the (F,) times its frames were taken to fall at (from 0) and the (G,) fractional frames of
        `pose` its G output frames were sampled at.

        The frame time is duration / round(duration * fps_), so the loop lasts exactly the
        duration and its last frame is again the first phase. Steps in `times` under 10 % of the
        mean step (not increasing: possible far outside the sample, m >> 4) are raised to it and
        the others shortened to keep the duration.
        """
        duration = float(times[-1] - times[0])
        if not duration > 0:
            raise ValueError(f"the walk's timing has a duration of {duration:.3g} s; it must be positive")
        steps = np.maximum(np.diff(times), 0.1 * duration / (len(times) - 1))
        times = np.concatenate([[0.0], np.cumsum(steps)]) * (duration / steps.sum())
        n = max(2, int(round(duration * self.fps_)))
        frames = np.interp(np.linspace(0.0, duration, n + 1), times, np.arange(pose.n_frames))
        return pose.sample(frames, fps=n / duration), times, frames

    def _check_fitted(self, attr: str) -> None:
        if not hasattr(self, attr):
            raise RuntimeError("this GaitSpace is not fitted yet; call fit(motions) first")


def _held(own: Pose, pose: Pose, share: np.ndarray) -> Pose:
    """`pose` moved back towards the walker's own (`own`, on the same frames) by share (F, J) per
    joint and frame: rotations slerped, the root's translation (joint 0's share) lerped."""
    share = np.clip(share, 0.0, 1.0)
    rot = slerp(own.rotations, pose.rotations, share)
    trans = own.translations + share[..., None] * (pose.translations - own.translations)
    return pose.replace(rotations=rot, translations=trans)


def _with_detail(timed: Pose, walk: PreparedWalk, own: Pose, frames: np.ndarray, weight: np.ndarray,
                 root_weight: float) -> Pose:
    """A walk resampled from the reference timeline (`timed`, sampled at the fractional reference
    `frames`) with `weight` of what that timeline loses of the walker put back: at each frame the
    walker's own cut at the matching phase against its registered walk `own` there (rotations
    right-multiplied, the root's translation added). Where the registration compresses the cut
    (several cut frames to one reference step) a fast joint's turn between two reference frames
    is not a slerp: without this, m = 0 was up to 6.6 degrees off the walker's own cut at an ankle.
    weight (J,) per joint's rotation, root_weight for the root's translation: 1 gives m = 0 the cut
    itself; from the mean walk (0) to the walker it grows as the walker's share does, so the mean walk
    stays one walk."""
    if not (np.any(weight > 0) or root_weight > 0):
        return timed
    phase = np.interp(frames, np.arange(len(walk.warp)), walk.warp)  # (G,) fractional frames of the cut
    cut, reg = walk.cut.sample(phase), own.sample(frames)
    lost = Rotation.from_quat(compose(inverse(reg.rotations), cut.rotations).reshape(-1, 4)).as_rotvec()
    lost = Rotation.from_rotvec((lost.reshape(timed.rotations.shape[:2] + (3,)) * weight[:, None]).reshape(-1, 3))
    rot = compose(timed.rotations, lost.as_quat().reshape(timed.rotations.shape))
    trans = timed.translations + root_weight * (cut.translations - reg.translations)
    return timed.replace(rotations=rot, translations=trans)


class FigureError(GaitCycleError, CaptureError):
    """A take cannot be put on the figure: its skeleton, unit or up axis cannot be told."""


def _check_human(walk: PreparedWalk) -> None:
    """GaitCycleError unless the walk's cycle duration and stride are a person's."""
    cycle, stride = walk.duration / 2, walk.stride
    problems = [f"{what} {v:.3g} {unit} (a person's: {lo:g}-{hi:g})"
                for what, v, unit, (lo, hi) in (("a gait cycle of", cycle, "s", CYCLE_S),
                                               ("a stride of", stride, "cm", STRIDE_CM)) if not lo <= v <= hi]
    if problems:
        raise GaitCycleError(f"{walk.name or 'walk'}: {' and '.join(problems)}; is its Frame Time or its "
                             "length unit wrong?")


# a limited walk may turn a joint this much faster than its cap (the limits' soft bounds round off a
# little); past it the within-cycle timing is halved, at most RETIME_TRIES times
SPEED_TOLERANCE, RETIME_TRIES = 1.02, 6
# a pair of cycles whose ends lie within this (cm) of each other, or within this factor of the best
# pair's, meets well enough: of those, the straightest is cut, and of pairs that turn within
# TURN_TIE_DEG per cycle of the straightest, the one nearest the middle (a take's cycles differ along
# it, and its middle is steadiest: straightening a turn of 37 degrees per cycle keeps a walk's scores
# within cosine 0.99 of the straight take's, while cycles from elsewhere in one take differ by up to 0.89)
SEAM_MEETS_CM, SEAM_SLACK = 2.0, 2.0
TURN_TIE_DEG = 20.0


def _seam_gap(positions: np.ndarray, start: float, ends, root: int, fps: float) -> np.ndarray:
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


def _once_each(poses: list[Pose]) -> tuple[list[Pose], list[tuple[str, str]]]:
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

