"""The gait space (paper eq. 1-3): registered walks in a PCA space, theta = theta0 + alpha E.

A take is made ready for it by :mod:`synthesis.preparation` and exaggerated in it by
:mod:`synthesis.exaggeration` (eq. 4); this module fits the space and puts walks in it."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from core.jobs import map_jobs, one_blas_thread

from . import fitting
from .exaggeration import Synthesis, contact_pattern, synthesise, walk_of_scores
from .figure import Capture, fill_joints, to_figure, typical_rotations
from .gait_events import GaitCycleError, find_feet
from .inplace import body_sides
from .joint_map import CaptureError, JointMapError, check_joint_map
from .limits import PoseRange
from .motion import Motion
from .pose import Pose
from .pose_vectors import PoseCoder
from .preparation import FigureError, PreparedWalk, TakePreparation, once_each
from .registration import register
from .retarget import canonical_skeleton
from .skeleton import Skeleton
from .timing import StrideFit, TimingModel
from .units import unit_for

TIMINGS = ("registration", "stride")
_PARAMS = ("n_components", "pose", "timing", "reference", "window", "slope_limit", "tolerance", "feet",
           "skeleton", "loop", "limits", "joint_map", "unit", "up", "on_error", "n_jobs", "cache")
# and how far one take may lie from the sample's median (a factor either way, from 5 takes on);
# the 175 real takes lie within 0.78-1.25 (cycle duration) and 0.55-1.26 (stride) of theirs
CYCLE_FACTOR, STRIDE_FACTOR, FACTOR_FROM = 2.0, 2.5, 5


class _Estimator:
    """Parameters by the constructor's names, scikit-learn's convention (`_PARAMS`)."""

    _PARAMS: tuple[str, ...] = ()

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's parameters by name (`deep` has no effect)."""
        return {k: getattr(self, k) for k in self._PARAMS}

    def set_params(self, **params):
        """Set constructor parameters by name; returns self. Unknown names raise ValueError."""
        for k, v in params.items():
            if k not in self._PARAMS:
                raise ValueError(f"{type(self).__name__} has no parameter {k!r}; parameters are "
                                 f"{', '.join(self._PARAMS)}")
            setattr(self, k, v)
        return self


class GaitSpace(_Estimator):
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
        of take-name patterns to units for one rig's takes in a pooled sample (:func:`synthesis.units.unit_for`).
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
    n_jobs: workers for the per-take steps (joblib's: None is 1 unless a ``joblib.parallel_config``
        says otherwise, -1 every core; docs/fast-builds.md); the space is the same whatever it is.
    cache: True keeps each take on the figure and the fitted space in the user cache folder and
        reads them back for the same takes, parameters and code (:mod:`synthesis.fitting`).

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
    preparation_ (TakePreparation: what every take is prepared with, :mod:`synthesis.preparation`);
    skipped_ ([(name, reason)]).
    """

    _PARAMS = _PARAMS

    def __init__(self, n_components: int | float | None = None, pose: str = "tangent",
                 timing: str = "registration", reference: str | int = "medoid", *, window: int = 2,
                 slope_limit: int | None = 2, tolerance: float = 0.15, feet: tuple[str, str] | None = None,
                 skeleton: Skeleton | None = None, loop: str | bool = "auto", limits: bool = True,
                 joint_map: dict[str, str | None] | None = None, unit: str | dict[str, str] = "auto", up: str = "auto",
                 on_error: str = "raise", n_jobs: int | None = None, cache: bool = False):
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
        self.n_jobs = n_jobs
        self.cache = cache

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
        self._check_fitted("preparation_")
        return self.preparation_.prepare(self.capture(motion)[0])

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
        check_params(self)
        with one_blas_thread():
            fitting.fit_or_read(self, motions)
        fitting.warn_skipped(self)
        return self

    def _fit(self, poses: list[Pose], keys: list[bytes]) -> None:
        if len(poses) < 2:
            raise ValueError(f"a gait space needs at least two walks, got {len(poses)}")
        self._fit_space(self._prepared(self._on_figure(poses, keys)))

    def _on_figure(self, poses: list[Pose], keys: list[bytes]) -> list[Pose]:
        """Each recording once, put on the figure, the joints a take lacks filled in; sets captures_,
        fill_rotations_ and skipped_ (the copies and the takes that cannot be put on it)."""
        self.skipped_, figures, self.captures_ = [], [], {}
        unique, self.skipped_ = once_each(poses)
        kept = {id(p) for p in unique}
        keys = [k for p, k in zip(poses, keys) if id(p) in kept]
        poses = unique
        named = {j for j in check_joint_map(self.joint_map or {}).values() if j is not None}
        if named and not any(named & set(p.skeleton.names) for p in poses):
            # a map for a lab's rig applies to the takes that have its joints: one no take has is a mistake
            raise JointMapError(f"the joint map names {', '.join(map(repr, sorted(named)))}, a joint of none of the "
                                f"{len(poses)} takes (their first has {', '.join(poses[0].skeleton.names)})")
        for p, (figure, found) in fitting.usable(self, poses, fitting.figures(self, poses, keys)):
            figures.append(figure)
            self.captures_[p.name] = found
        if len(figures) < 2:
            more = f" ({len(self.skipped_) - 1} more takes cannot either)" if len(self.skipped_) > 1 else ""
            raise ValueError(f"fewer than two walks can be put on the figure: {self.skipped_[0][1]}{more}")
        found = [self.captures_[p.name] for p in figures]
        self.fill_rotations_ = typical_rotations(figures, [c.filled for c in found])
        return [fill_joints(p, c.filled, self.fill_rotations_) if c.filled else p for p, c in zip(figures, found)]

    def _prepared(self, figures: list[Pose]) -> list[PreparedWalk]:
        """The takes on the figure prepared (steps 3-6), those that cannot be or lie far from the others
        skipped and warned of; sets the canonical skeleton and what preparing a take needs."""
        sk0 = figures[0].skeleton
        self.root_ = 0
        self.feet_ = find_feet(sk0)
        self.sides_ = body_sides(sk0, self.feet_)
        self.skeleton_ = self.skeleton if self.skeleton is not None else canonical_skeleton(figures)
        self.fps_ = float(np.median([p.fps for p in figures]))
        self.preparation_ = TakePreparation(self.skeleton_, self.root_, self.feet_, self.sides_, self.fps_,
                                            loop=self.loop, tolerance=self.tolerance)
        made = map_jobs(fitting.prepared, figures, self.preparation_, n_jobs=self.n_jobs)
        walks = [walk for _, walk in fitting.usable(self, figures, made)]
        walks = drop_outliers(walks, self.on_error, self.skipped_)
        if len(walks) < 2:
            raise ValueError("fewer than two walks have two usable gait cycles")
        return walks

    def _fit_space(self, walks: list[PreparedWalk]) -> None:
        """The reference, every walk registered onto it, the timing and range models, and the PCA."""
        self.reference_ = _choose_reference(self.reference, walks)
        self.reference_pose_ = walks[self.reference_].cut
        self.reference_positions_ = self.reference_pose_.positions()
        # one DTW a walk takes 2 ms: sending the walks to workers and back would cost more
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
        k = _n_kept(self.n_components, var)
        self.components_ = vt[:k]
        self.explained_variance_ = var[:k]
        self.explained_variance_ratio_ = var[:k] / var.sum() if var.sum() > 0 else np.zeros(k)
        self.scores_ = (data - self.mean_) @ self.components_.T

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
        return synthesise(self, self._registered(motion), m, retime=retime, hold=hold)

    def contact_pattern(self, motion: Motion | Pose | PreparedWalk) -> np.ndarray:
        """(n_ref, 2, 2) bool: when a registered walk's feet (left, right) stand on the floor on the
        reference timeline, heel and toes apart (:func:`synthesis.exaggeration.contact_pattern`)."""
        return contact_pattern(self._registered(motion), self.skeleton_, self.root_, self.feet_)

    def inverse_transform(self, alpha: np.ndarray, retime: bool = True, name: str = "",
                          times: np.ndarray | None = None) -> Motion:
        """The walk theta0 + alpha E (alpha: (K,) scores) as a Motion on the canonical skeleton.

        times: (n_ref,) its registration curve in seconds from 0 (timing='registration'; None: the
        mean timing, ``times_mean_``). Ignored with timing='stride', which re-times from the stride
        length.
        """
        self._check_fitted("mean_")
        return walk_of_scores(self, alpha, retime=retime, name=name, times=times)

    def _check_fitted(self, attr: str) -> None:
        if not hasattr(self, attr):
            raise RuntimeError("this GaitSpace is not fitted yet; call fit(motions) first")


def check_params(space: "GaitSpace") -> None:
    """ValueError naming the first of a space's parameters that cannot be used."""
    if space.timing not in TIMINGS:
        raise ValueError(f"timing must be one of {TIMINGS}, got {space.timing!r}")
    if space.on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', got {space.on_error!r}")
    if not isinstance(space.limits, bool):
        raise ValueError(f"limits must be True or False, got {space.limits!r}")
    if not (isinstance(space.loop, bool) or space.loop == "auto"):
        raise ValueError(f"loop must be 'auto', True or False, got {space.loop!r}")
    if not (isinstance(space.window, (int, np.integer)) and 0 <= space.window <= 30):
        raise ValueError(f"window must be a whole number of frames in 0..30, got {space.window!r}")
    if space.slope_limit is not None and not (isinstance(space.slope_limit, (int, np.integer))
                                             and space.slope_limit >= 1):
        raise ValueError(f"slope_limit must be None or a whole number >= 1, got {space.slope_limit!r}")
    if not (isinstance(space.tolerance, (int, float)) and 0 < space.tolerance < 1):
        raise ValueError(f"tolerance must be a fraction in (0, 1), got {space.tolerance!r}")
    if not (space.n_jobs is None or (isinstance(space.n_jobs, (int, np.integer)) and space.n_jobs != 0)):
        raise ValueError(f"n_jobs must be None or a whole number other than 0 (-1: every core), got {space.n_jobs!r}")
    if not isinstance(space.cache, bool):
        raise ValueError(f"cache must be True or False, got {space.cache!r}")
    PoseCoder(space.pose)
    space._map()


def drop_outliers(walks: list[PreparedWalk], on_error: str, skipped: list) -> list[PreparedWalk]:
    """Walks whose cycle duration or stride is far from the sample's median are refused
    (on_error='raise') or skipped, named, with the reason (added to `skipped`)."""
    if len(walks) < FACTOR_FROM:
        return walks
    cycle = np.array([w.duration / 2 for w in walks])
    stride = np.array([w.stride for w in walks])
    keep = []
    for w, c, length in zip(walks, cycle, stride):
        why = [f"{what} {v:.3g} {unit} is {v / med:.2f} times the sample's median ({med:.3g} {unit})"
               for what, v, med, unit, f in (("a cycle of", c, np.median(cycle), "s", CYCLE_FACTOR),
                                             ("a stride of", length, np.median(stride), "cm", STRIDE_FACTOR))
               if not 1 / f <= v / med <= f]
        if not why:
            keep.append(w)
            continue
        err = GaitCycleError(f"{w.name or 'walk'}: {' and '.join(why)}; a wrong Frame Time or scale, or not "
                             "the same kind of walk as the others")
        if on_error == "raise":
            raise err
        skipped.append((w.name, str(err)))
    return keep


def _n_kept(n, var: np.ndarray) -> int:
    """How many components n_components `n` keeps of variances `var`."""
    if n is None:
        return len(var)
    if isinstance(n, float) and 0 < n < 1:
        return int(np.searchsorted(np.cumsum(var) / var.sum(), n) + 1)
    if isinstance(n, (int, np.integer)) and 1 <= n <= len(var):
        return int(n)
    raise ValueError(f"n_components must be None, an int in [1, {len(var)}] or a float in (0, 1), got {n!r}")


def _choose_reference(reference: str | int, walks: list[PreparedWalk]) -> int:
    """The index of the reference walk: `reference` by index or name, or the medoid."""
    if isinstance(reference, (int, np.integer)) and not isinstance(reference, bool):
        if not 0 <= reference < len(walks):
            raise ValueError(f"reference index {reference} is outside 0..{len(walks) - 1}")
        return int(reference)
    if reference != "medoid":
        names = [w.name for w in walks]
        if reference not in names:
            raise ValueError(f"reference {reference!r} is neither 'medoid' nor a walk name")
        return names.index(reference)
    # linear time normalisation to 64 frames, then the walk with the least summed distance
    stacks = np.stack([w.cut.sample(np.linspace(0, w.cut.n_frames - 1, 64)).positions().reshape(-1)
                       for w in walks])
    sq = np.sum(stacks ** 2, axis=1)
    dist = np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * stacks @ stacks.T, 0))
    return int(np.argmin(dist.sum(axis=1)))
