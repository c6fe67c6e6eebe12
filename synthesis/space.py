"""The gait space (paper eq. 1-4): registered walks in a PCA space, and exaggeration in it."""
from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .gait_events import GaitCycleError, CycleCut, find_feet, steady_cycles
from .inplace import face_forward, walk_in_place
from .motion import Motion
from .pose import Pose
from .pose_vectors import PoseCoder
from .registration import register
from .retarget import body_root, canonical_skeleton, retarget
from .skeleton import Skeleton
from .timing import StrideFit, stride_length

TIMINGS = ("stride", "pca")


@dataclass(frozen=True, eq=False)
class PreparedWalk:
    """A walk made ready for the space (steps 3-6 of the pipeline).

    name: the walk's label. cut: the two steady cycles, on the canonical skeleton, walking in
    place facing +Z, from one left heel strike to the next but one (last frame = same phase as
    the first). events: where the cut lay in the take (fractional frames of the take).
    duration: seconds of the two cycles in the take. stride: mean stride length (cm).
    warp: (n_ref,) fractional cut frames matched to each reference frame (None before
    registration). aligned: the cut warped onto the reference timeline.
    """

    name: str
    cut: Pose
    events: CycleCut
    duration: float
    stride: float
    warp: np.ndarray | None = None
    aligned: Pose | None = None


class GaitSpace:
    """Registered walks in a PCA space: theta = theta0 + alpha E.

    Parameters
    ----------
    n_components: None keeps all components; an int keeps that many; a float in (0, 1) keeps the
        fewest components whose explained variance reaches that fraction.
    pose: 'tangent' (default) or 'euler' pose vectors (see :mod:`synthesis.pose_vectors`).
    timing: 'stride' (default, the paper's): re-time synthesised walks from their stride length
        with T = k l + a. 'pca': the time warp (seconds of the original walk at each reference
        frame, times `timing_weight`) joins the PCA vector, so each walker's timing is
        exaggerated too.
    reference: 'medoid' (default: the walk nearest all others under linear time normalisation),
        or the index or name of a walk.
    window: frames either side in the Kovar-Gleicher point clouds. slope_limit: most
        consecutive frames one walk may hold while the other moves (DTW).
    tolerance: how far (fraction) a steady cycle's speed and duration may lie from the take's median.
    feet: names of the left and right foot joints; found by name when None.
    skeleton: the canonical skeleton; the mean of the walks' skeletons when None.
    on_error: 'raise' (default) or 'skip' walks with no two steady cycles (skipped ones are
        listed in ``skipped_`` with the reason, and a warning is given).

    Learned attributes (after ``fit``): mean_ (D,), components_ (K, D), explained_variance_ (K,),
    explained_variance_ratio_ (K,), scores_ (n, K), walks_ (PreparedWalk list), names_,
    reference_ (index into walks_), skeleton_, root_, feet_, stride_fit_ (StrideFit), fps_ (output
    frame rate: the samples' median), coder_ (PoseCoder), skipped_.
    """

    def __init__(self, n_components: int | float | None = None, pose: str = "tangent", timing: str = "stride",
                 reference: str | int = "medoid", window: int = 2, slope_limit: int | None = 2,
                 tolerance: float = 0.15, feet: tuple[str, str] | None = None, skeleton: Skeleton | None = None,
                 timing_weight: float = 100.0, on_error: str = "raise"):
        if timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
        if on_error not in ("raise", "skip"):
            raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
        self.n_components = n_components
        self.pose = pose
        self.timing = timing
        self.reference = reference
        self.window = window
        self.slope_limit = slope_limit
        self.tolerance = tolerance
        self.feet = feet
        self.skeleton = skeleton
        self.timing_weight = timing_weight
        self.on_error = on_error
        PoseCoder(pose)  # validates the name now rather than after the heavy steps

    # ------------------------------------------------------------------ steps 3-6
    def prepare(self, motion: Motion | Pose) -> PreparedWalk:
        """Retarget, find two steady cycles, cut them and make them walk in place."""
        self._check_fitted("skeleton_")
        pose = motion if isinstance(motion, Pose) else Pose.from_motion(motion)
        pose = face_forward(retarget(pose, self.skeleton_, self.root_, self.feet_[0]), self.root_)
        events = steady_cycles(pose.positions(), self.root_, self.feet_, pose.fps, pose.name, self.tolerance)
        n = max(3, int(round(events.end - events.start)) + 1)
        cut = walk_in_place(pose.sample(np.linspace(events.start, events.end, n)), self.root_)
        duration = (events.end - events.start) / pose.fps
        cut = cut.replace(fps=(n - 1) / duration)
        stride = stride_length(cut.positions(), self.root_, self.feet_, cut.fps)
        return PreparedWalk(pose.name, cut, events, duration, stride)

    def align(self, walk: PreparedWalk) -> PreparedWalk:
        """Register a prepared walk onto the reference timeline."""
        self._check_fitted("reference_pose_")
        warp = register(self.reference_positions_, walk.cut.positions(), self.window, self.slope_limit)
        aligned = walk.cut.sample(warp, fps=self.reference_pose_.fps)
        return PreparedWalk(walk.name, walk.cut, walk.events, walk.duration, walk.stride, warp, aligned)

    # ------------------------------------------------------------------ fit
    def fit(self, motions: Sequence[Motion | Pose]) -> "GaitSpace":
        """Run the pipeline on sample walks and fit the PCA space. Returns self."""
        poses = [m if isinstance(m, Pose) else Pose.from_motion(m) for m in motions]
        if len(poses) < 2:
            raise ValueError(f"a gait space needs at least two walks, got {len(poses)}")
        self.root_ = body_root(poses[0])
        sk0 = poses[0].skeleton
        self.feet_ = tuple(sk0.index(n) for n in self.feet) if self.feet else find_feet(sk0)
        self.skeleton_ = self.skeleton if self.skeleton is not None else canonical_skeleton(poses)
        walks, self.skipped_ = [], []
        for p in poses:
            try:
                walks.append(self.prepare(p))
            except GaitCycleError as err:
                if self.on_error == "raise":
                    raise
                self.skipped_.append((p.name, str(err)))
        if self.skipped_:
            warnings.warn(f"skipped {len(self.skipped_)} walks with no two steady cycles: "
                          + "; ".join(r for _, r in self.skipped_), stacklevel=2)
        if len(walks) < 2:
            raise ValueError("fewer than two walks have two steady gait cycles")
        self.reference_ = self._choose_reference(walks)
        self.reference_pose_ = walks[self.reference_].cut
        self.reference_positions_ = self.reference_pose_.positions()
        self.walks_ = [self.align(w) for w in walks]
        self.names_ = [w.name for w in self.walks_]
        self.fps_ = float(np.median([p.fps for p in poses]))
        self.coder_ = PoseCoder(self.pose).fit([w.aligned for w in self.walks_], self.skeleton_, self.root_)
        self.stride_fit_ = StrideFit.fit([w.stride for w in self.walks_], [w.duration for w in self.walks_])
        data = np.stack([self._vector(w) for w in self.walks_])
        self.mean_ = data.mean(axis=0)
        _, sing, vt = np.linalg.svd(data - self.mean_, full_matrices=False)
        var = sing ** 2 / max(len(data) - 1, 1)
        k = self._n_kept(var)
        self.components_ = vt[:k]
        self.explained_variance_ = var[:k]
        self.explained_variance_ratio_ = var[:k] / var.sum() if var.sum() > 0 else np.zeros(k)
        self.scores_ = (data - self.mean_) @ self.components_.T
        return self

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
    def _vector(self, walk: PreparedWalk) -> np.ndarray:
        vec = self.coder_.encode(walk.aligned)
        if self.timing == "pca":
            seconds = walk.warp * (walk.duration / (walk.cut.n_frames - 1))
            vec = np.concatenate([vec, self.timing_weight * seconds])
        return vec

    def vector(self, motion: Motion | Pose) -> np.ndarray:
        """theta (D,): the pose vector of any walk, after the full pipeline."""
        self._check_fitted("mean_")
        return self._vector(self.align(self.prepare(motion)))

    def scores(self, motion: Motion | Pose) -> np.ndarray:
        """alpha (K,) = (theta - theta0) E^T for any walk, in the sample or not (eq. 3)."""
        return (self.vector(motion) - self.mean_) @ self.components_.T

    def exaggerate(self, motion: Motion | Pose, m: float, retime: bool = True) -> Motion:
        """x = theta0 + (1 + m/4) alpha E as a Motion (m = -4: the mean walk; m = 4: twice the deviation).

        retime=False leaves the walk on the reference timeline (no stride re-timing).
        """
        alpha = self.scores(motion)
        name = getattr(motion, "name", "") or "walk"
        return self.inverse_transform((1.0 + m / 4.0) * alpha, retime=retime, name=f"{name}_m{m:g}")

    def inverse_transform(self, alpha: np.ndarray, retime: bool = True, name: str = "") -> Motion:
        """The walk theta0 + alpha E (alpha: (K,) scores) as a Motion on the canonical skeleton."""
        self._check_fitted("mean_")
        alpha = np.asarray(alpha, dtype=float)
        if alpha.shape != (len(self.components_),):
            raise ValueError(f"alpha must have shape ({len(self.components_)},), got {alpha.shape}")
        vec = self.mean_ + alpha @ self.components_
        n_pose = self.coder_.n_frames_ * self.coder_.frame_dims
        pose = self.coder_.decode(vec[:n_pose], self.reference_pose_.fps, name)
        if not retime:
            return pose.to_motion()
        if self.timing == "pca":
            times = vec[n_pose:] / self.timing_weight
            return self._timed(pose, times - times[0]).to_motion()
        stride = stride_length(pose.positions(), self.root_, self.feet_, pose.fps)
        return self._timed(pose, np.linspace(0.0, self.stride_fit_.predict(stride), pose.n_frames)).to_motion()

    def _timed(self, pose: Pose, times: np.ndarray) -> Pose:
        """Resample a walk whose frames fall at `times` (s) onto an even grid near fps_.

        The frame time is duration / round(duration * fps_), so the loop lasts exactly the
        duration and its last frame is again the first phase. Steps in `times` that are not
        increasing (possible far outside the sample, m >> 4) are raised to 10 % of the mean step.
        """
        steps = np.diff(times)
        floor = 0.1 * max(float(np.mean(steps)), 1e-3)
        times = np.concatenate([[0.0], np.cumsum(np.maximum(steps, floor))])
        duration = float(times[-1])
        n = max(2, int(round(duration * self.fps_)))
        frames = np.interp(np.linspace(0.0, duration, n + 1), times, np.arange(pose.n_frames))
        return pose.sample(frames, fps=n / duration)

    def _check_fitted(self, attr: str) -> None:
        if not hasattr(self, attr):
            raise RuntimeError("this GaitSpace is not fitted yet; call fit(motions) first")
