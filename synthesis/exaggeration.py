"""A walker exaggerated to level m in a fitted gait space, within its limits (paper eq. 4): the pose
in the space, the range limits past the walker, the timing, and when its feet stand."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .contacts import CONTACT_TOLERANCE_CM, contact_at, foot_points, legs_of
from .gait_events import periodic_heel_strikes, periodic_toe_offs
from .levels import level_scale
from .limits import LimitReport, global_rotations
from .motion import Motion
from .pose import Pose, compose, inverse, slerp
from .preparation import PreparedWalk
from .timing import DURATION_LIMIT, stride_length

# a limited walk may turn a joint this much faster than its cap (the limits' soft bounds round off a
# little); past it the within-cycle timing is halved, at most RETIME_TRIES times
SPEED_TOLERANCE, RETIME_TRIES = 1.02, 6


@dataclass(frozen=True, eq=False)
class Synthesis:
    """One exaggerated walk and what its limits did.

    motion: the walk (a loop facing +Z in place). m: the level asked for. limited: the joints the
    range limit changed, and by how much (:class:`synthesis.limits.LimitReport`). duration_factor:
    the exponent its duration ratio to the mean got (1 + m/4 unless the duration limit bound).
    timing_share: the share of the within-cycle timing past the walker it kept (1 unless the speed
    limit bound). contact: (n_ref, 2, 2) whether each foot's (left, right) heel and toes (in that
    order) touch the floor at each reference frame: the walker's own contact timing
    (:func:`contact_pattern`) exaggerated with the level, as the pose is; times: (n_ref,)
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
        factor = level_scale(self.m)
        return (any(v > 0.5 for v in self.limited.changed.values()) or abs(self.duration_factor - factor) > 0.01
                or self.timing_share < 0.99)


def synthesise(space, walk: PreparedWalk, m: float, *, retime: bool = True,
               hold: np.ndarray | None = None) -> Synthesis:
    """The registered `walk` at level `m` in the fitted `space` (:meth:`synthesis.space.GaitSpace.synthesise`
    says what it is)."""
    factor = level_scale(m)
    theta = space.coder_.encode(walk.aligned)
    if factor <= 1:
        x = space.mean_ + factor * (theta - space.mean_)
    else:
        x = theta + (factor - 1) * ((theta - space.mean_) @ space.components_.T) @ space.components_
    name = f"{walk.name or 'walk'}_m{m:g}"
    fps = space.reference_pose_.fps
    pose = space.coder_.decode(x, fps, name)
    own = space.coder_.decode(theta, fps, name)
    pose, times, got, share, limited = _within_limits(space, walk, own, pose, factor=factor)
    if hold is not None:
        pose = _held(own, pose, np.broadcast_to(np.asarray(hold, dtype=float), pose.rotations.shape[:2]))
    if space.timing == "stride" and (space.limits and factor > 1 or hold is not None):
        times = np.linspace(0.0, stride_duration(space, pose), pose.n_frames)
    if retime:
        motion, times = _retimed(space, walk, own, pose, times=times, factor=factor, limited=limited)
    else:
        motion, times = pose.to_motion(), np.arange(pose.n_frames) / fps
    own_contact = contact_pattern(walk, space.skeleton_, space.root_, space.feet_)
    if factor < 1:  # between the sample's contact timing and the walker's, as the pose lies between
        sample = space.contacts_.mean(axis=0)
        own_contact = sample + factor * (own_contact - sample) > 0.5
    return Synthesis(motion, m, limited, got, share, own_contact, times - times[0])


def _within_limits(space, walk: PreparedWalk, own: Pose, pose: Pose, *, factor: float):
    """The level's pose and timing kept within the sample's range past the walker (with the space's
    `limits`): (pose, times (n_ref,) s, duration factor, timing share, LimitReport)."""
    # between the mean and the walker a walk stays inside the range its two ends lie in
    limit = space.limits and factor > 1
    world = global_rotations(own) if limit else None
    timed = None
    if space.timing == "registration":
        shortest = space.range_.shortest_duration(world, walk.times) if limit else 0.0
        timed = lambda share: space.timing_model_.exaggerate(walk.times, factor, space.limits, share, shortest=shortest)
        share = space.range_.timing_share(world, walk.times, lambda u: timed(u)[0]) if limit else 1.0
        times, got = timed(share)
    else:
        share = 1.0
        times, got = np.linspace(0.0, stride_duration(space, pose), pose.n_frames), factor
    limited = LimitReport({})
    if limit:
        cap = space.range_.speed_cap(world, walk.times)
        kept, limited = space.range_.limit(own, pose, times, cap, own_times=walk.times)
        # each joint keeps the share of its deviation its cap allows given its parents' motion; where
        # the parents' shares alone cannot bring it down (a within-cycle timing compressed past what
        # the exaggerated pose can take), that timing gives way, halved until every joint is within
        for _ in range(RETIME_TRIES if space.timing == "registration" else 0):
            if np.all(space.range_.fastest(global_rotations(kept), times) <= SPEED_TOLERANCE * cap):
                break
            share *= 0.5
            times, got = timed(share)
            kept, limited = space.range_.limit(own, pose, times, cap, own_times=walk.times)
        pose = kept
    return pose, times, got, share, limited


def _retimed(space, walk: PreparedWalk, own: Pose, pose: Pose, *, times: np.ndarray, factor: float,
             limited: LimitReport) -> tuple[Motion, np.ndarray]:
    """The walk on its own timing at the space's frame rate, with the walker's detail the reference
    timeline loses put back: (motion, the times its reference frames fall at)."""
    timed, times, frames = timed_pose(pose, times, space.fps_)
    # past the walker, a joint the limits changed keeps their result as it is
    part = float(np.clip(factor, 0.0, 1.0))
    names = space.skeleton_.names
    weight = np.array([0.0 if n in limited.changed else part for n in names])
    root_weight = 0.0 if f"{names[space.root_]} translation" in limited.changed else part
    return _with_detail(timed, walk, own, frames, weight=weight, root_weight=root_weight).to_motion(), times


def contact_pattern(walk: PreparedWalk, skeleton, root: int, feet) -> np.ndarray:
    """(n_ref, 2, 2) bool: when a registered walk's feet (left, right) stand on the floor on the
    reference timeline, heel and toes apart.

    A foot stands from its heel strike to its toe-off (Zeni et al.'s gait events, from the feet's
    travel relative to the pelvis: on recordings they give stances of 60-69 % of the cycle, where
    heights do not tell a flat foot from a lifted one across walkers). Within a stance the heel
    stands until the last frame it lies within CONTACT_TOLERANCE_CM of its lowest in that stance
    (heel-off) and the toes from the first frame they do (foot flat); every frame of a stance has
    at least one of them standing.
    """
    positions = walk.aligned.positions()
    n = len(positions) - 1
    fps = walk.aligned.fps
    legs = legs_of(skeleton, feet)
    strikes = periodic_heel_strikes(positions, root, feet, fps)
    offs = periodic_toe_offs(positions, root, tuple(leg.toes for leg in legs), fps)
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


def stride_duration(space, pose: Pose) -> float:
    """The paper's duration of two cycles from the stride length, within the duration limit."""
    duration = space.stride_fit_.predict(stride_length(pose.positions(), space.root_, space.feet_, pose.fps))
    if space.limits:
        lo, hi = space.timing_model_.duration_range
        duration = float(np.clip(duration, DURATION_LIMIT[0] * lo, DURATION_LIMIT[1] * hi))
    return duration


def timed_pose(pose: Pose, times: np.ndarray, fps: float) -> tuple[Pose, np.ndarray, np.ndarray]:
    """Resample a walk whose frames fall at `times` (s) onto an even grid near `fps`; returns it,
    the (F,) times its frames were taken to fall at (from 0) and the (G,) fractional frames of
    `pose` its G output frames were sampled at.

    The frame time is duration / round(duration * fps), so the loop lasts exactly the
    duration and its last frame is again the first phase. Steps in `times` under 10 % of the
    mean step (not increasing: possible far outside the sample, m >> 4) are raised to it and
    the others shortened to keep the duration.
    """
    duration = float(times[-1] - times[0])
    if not duration > 0:
        raise ValueError(f"the walk's timing has a duration of {duration:.3g} s; it must be positive")
    steps = np.maximum(np.diff(times), 0.1 * duration / (len(times) - 1))
    times = np.concatenate([[0.0], np.cumsum(steps)]) * (duration / steps.sum())
    n = max(2, int(round(duration * fps)))
    frames = np.interp(np.linspace(0.0, duration, n + 1), times, np.arange(pose.n_frames))
    return pose.sample(frames, fps=n / duration), times, frames


def _held(own: Pose, pose: Pose, share: np.ndarray) -> Pose:
    """`pose` moved back towards the walker's own (`own`, on the same frames) by share (F, J) per
    joint and frame: rotations slerped, the root's translation (joint 0's share) lerped."""
    share = np.clip(share, 0.0, 1.0)
    rot = slerp(own.rotations, pose.rotations, share)
    trans = own.translations + share[..., None] * (pose.translations - own.translations)
    return pose.replace(rotations=rot, translations=trans)


def _with_detail(timed: Pose, walk: PreparedWalk, own: Pose, frames: np.ndarray, *, weight: np.ndarray,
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


def walk_of_scores(space, alpha: np.ndarray, *, retime: bool = True, name: str = "",
                   times: np.ndarray | None = None) -> Motion:
    """The walk theta0 + alpha E of the fitted `space` (:meth:`synthesis.space.GaitSpace.inverse_transform`)."""
    alpha = np.asarray(alpha, dtype=float)
    if alpha.shape != (len(space.components_),):
        raise ValueError(f"alpha must have shape ({len(space.components_)},), got {alpha.shape}")
    pose = space.coder_.decode(space.mean_ + alpha @ space.components_, space.reference_pose_.fps, name)
    if not retime:
        return pose.to_motion()
    if space.timing == "registration":
        times = space.times_mean_ if times is None else np.asarray(times, dtype=float)
        if times.shape != space.times_mean_.shape:
            raise ValueError(f"times must have shape {space.times_mean_.shape}, got {times.shape}")
        return timed_pose(pose, times - times[0], space.fps_)[0].to_motion()
    return timed_pose(pose, np.linspace(0.0, stride_duration(space, pose), pose.n_frames), space.fps_)[0].to_motion()
