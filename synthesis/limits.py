"""A person's range: how far and how fast the sample walkers' joints turn, and limits that keep an
exaggerated walk inside it.

Linear maths on rotations does not know anatomy: twice a walker's deviation can extend a knee past
straight, fold a forearm back onto the upper arm, or swing a limb faster than anyone walks. The
range is learned from the registered sample walks, per joint:

- a box along the principal axes of the joint's rotations in the tangent space at its mean
  rotation (degrees; for a hinge like the knee the first axis is its flexion), and one for the body
  root's translation in place (cm), each reaching MARGIN_DEG (MARGIN_CM) past the sample's extremes;
- the bend: the angle between the bone into a joint and the bone out of it (a knee's flexion, an
  elbow's, how far a thigh swings from the pelvis), for joints with one child bone, signed by the side
  it bends to about the joint's usual bending axis (so a knee or elbow extended past straight bends
  negatively);
- the angular speed in the world (its rotation composed with its parents', degrees per second on
  the walk's own timing).

Limits act only on the part of an exaggerated walk that lies past the walker (m > 0), so m = 0 is
the walker and nothing changes where no limit binds. Joints are taken parents first. Each keeps the
largest share of its extra deviation (one share for the whole loop, so its motion keeps its shape)
that turns it in the world no faster than SPEED_LIMIT times the sample's fastest; then, frame by frame, a value that
runs past the box or the bend range is softly compressed towards it: ``K + w tanh((v - K) / w)`` above the
knee point ``K`` (the bound less the soft width ``w``, never below the walker's own value), which stays
inside the bound and is smooth in time. A walker who is itself outside the range (out of the sample)
is never pulled in: its own value is the bound.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .inplace import subtree
from .limit_speeds import box_within_caps, within_caps
from .pose import Pose, compose, cross, rotate, tangent
from .skeleton import Skeleton

SOFT_DEG = 5.0  # soft width of a rotation limit, degrees
SOFT_CM = 2.0  # soft width of the body root's translation limit, cm
# the box reaches this far past the sample's extremes (a quarter of an axis's span at most): the
# sample is a few actors, a person's range a little wider
MARGIN_DEG, MARGIN_CM = 3.0, 1.0
# an exaggerated joint turns at most this many times as fast as the sample's fastest: no faster than
# anyone recorded (the figure's bones and joint angles, measured from their points, are judged
# against the recorded walkers' fastest, stimuli.population)
SPEED_LIMIT = 1.0
_BISECT = 10  # halvings of a share in [0, 1]: to 2^-10
_ROUNDS = 12  # rounds of lowering parents' shares where they alone carry a joint too fast


def _largest(ok) -> float:
    """The largest u in [0, 1] with ok(u), by halving (0 when ok(1) fails and no smaller u passes;
    ok(u) is taken to hold from 0 up to some u)."""
    if ok(1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(_BISECT):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _largest_of(ok, top: np.ndarray, steps: int = 16) -> np.ndarray:
    """As :func:`_largest` for many searches at once, each testing many values in one call:
    ok(sel (m,), u (m, K)) -> (m, K) bools for the searches `sel`; top (n,) whether each passes at 1
    (the caller has tested it). Two grids of `steps` per search, the second between the last passing
    and the first failing value of the first; returns (n,) the largest passing values."""
    n = len(top)
    out, lo, hi = np.ones(n), np.zeros(n), np.ones(n)
    active = np.flatnonzero(~np.asarray(top, dtype=bool))
    for _ in range(2):
        if not len(active):
            break
        grid = np.linspace(lo[active], hi[active], steps + 1, axis=1)  # (m, steps + 1)
        passed = ok(active, grid)
        fail = np.where(passed.all(axis=1), steps + 1, np.argmin(passed, axis=1))
        out[active[fail == 0]] = lo[active[fail == 0]]
        keep = fail > 0
        rows, fail = np.flatnonzero(keep), fail[keep]
        active = active[keep]
        lo[active], hi[active] = grid[rows, fail - 1], grid[rows, np.minimum(fail, steps)]
    out[active] = lo[active]
    return out


def soft_limit(value: np.ndarray, own: np.ndarray, lo: np.ndarray, hi: np.ndarray, *, width: float) -> np.ndarray:
    """`value` kept within [lo, hi] widened to hold `own` (the walker's own value), compressed
    smoothly over the last `width` before either bound; all arrays broadcast together."""
    upper = np.maximum(hi, own)
    lower = np.minimum(lo, own)
    knee_hi = np.maximum(upper - width, own)
    knee_lo = np.minimum(lower + width, own)
    span_hi = np.maximum(upper - knee_hi, 1e-12)
    span_lo = np.maximum(knee_lo - lower, 1e-12)
    out = np.where(value > knee_hi, knee_hi + span_hi * np.tanh((value - knee_hi) / span_hi), value)
    return np.where(value < knee_lo, knee_lo - span_lo * np.tanh((knee_lo - value) / span_lo), out)


def angular_speeds(rotations: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(F - 1, ...) degrees per second of rotations (F, ..., 4) between frames at `times` (F,) s."""
    dot = np.abs(np.sum(rotations[:-1] * rotations[1:], axis=-1))
    angle = 2 * np.degrees(np.arccos(np.clip(dot, 0.0, 1.0)))
    return angle / np.diff(times).reshape((-1,) + (1,) * (angle.ndim - 1))


def direction_speeds(world: np.ndarray, bones: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(F - 1, J, C) degrees per second of the directions of bones (J, C, 3) carried by rotations
    (F, J, 4) in the world, between frames at `times` (F,) s; 0 for zero-length bones. (World
    rotations (F, ..., 4) and bones (..., C, 3) broadcast: (F - 1, ..., C).)"""
    d = rotate(world[..., None, :], bones)  # (F, J, C, 3)
    across = np.sqrt(np.sum(cross(d[:-1], d[1:]) ** 2, axis=-1))
    angle = np.degrees(np.arctan2(across, np.sum(d[:-1] * d[1:], axis=-1)))
    return angle / np.diff(times).reshape((-1,) + (1,) * (angle.ndim - 1))


def global_rotations(pose: Pose) -> np.ndarray:
    """(F, J, 4) each joint's rotation in the world (its parents' rotations and its own)."""
    return _compose(pose.skeleton.parents, pose.rotations)


def _compose(parents: np.ndarray, local: np.ndarray) -> np.ndarray:
    out = np.empty_like(local)
    for j, p in enumerate(parents):
        out[:, j] = local[:, j] if p < 0 else compose(out[:, p], local[:, j])
    return out


@dataclass(frozen=True)
class LimitReport:
    """What the limits changed: per joint name, the largest change of its rotation (degrees; the
    body root's translation under '<root> translation', cm), where over 0.01."""

    changed: dict[str, float]

    @property
    def binds(self) -> bool:
        return bool(self.changed)


@dataclass(frozen=True, eq=False)
class _LimitJob:
    """One walk being limited (PoseRange.limit): the walker and its exaggeration, their principal-axis
    coordinates c_own and c (F, J, 3) degrees, the frames' times (F,) s, the caps of each joint and its bones
    (J, 1 + C) and of its bend (J,) deg/s, and what the rounds fill in: most (J,) the share each joint may
    keep, quat and world (F, J, 4) its local and world rotations, shares (J,) the share it kept."""

    own: Pose
    pose: Pose
    c_own: np.ndarray
    c: np.ndarray
    times: np.ndarray
    caps: np.ndarray
    bend_caps: np.ndarray
    most: np.ndarray
    quat: np.ndarray
    world: np.ndarray
    shares: np.ndarray


@dataclass(frozen=True, eq=False)
class PoseRange:
    """The sample's range of joint rotations, bends, angular speeds and body root translation.

    mean_rotations: (J, 4) quaternions; axes: (J, 3, 3) each joint's principal axes (rows) in its
    tangent space; lo, hi: (J, 3) degrees along them (the margin included); bend_in, bend_out: (J, 3)
    the bone into each joint (its offset) and the bone out of it (its one child's offset; zero for
    joints without a single child); bend_axis: (J, 3) the joint's usual bending axis (the sample's
    mean normal of the two bones); bend_lo, bend_hi: (J,) signed degrees; speed: (J,) the fastest each joint turned in
    the world (its rotation with its parents'), deg/s; bones: (J, C, 3) the bones each joint carries
    (its children's offsets, zero-padded); bone_speed: (J, C) the fastest each bone's direction
    turned, deg/s; bend_speed: (J,) the fastest each joint's bend opened or closed, deg/s (0 for
    joints without one);
    root: the body root joint; root_lo, root_hi: (3,) cm of its local translation; names: joints.
    """

    mean_rotations: np.ndarray
    axes: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    bend_in: np.ndarray
    bend_out: np.ndarray
    bend_axis: np.ndarray
    bend_lo: np.ndarray
    bend_hi: np.ndarray
    speed: np.ndarray
    bones: np.ndarray
    bone_speed: np.ndarray
    bend_speed: np.ndarray
    root: int
    root_lo: np.ndarray
    root_hi: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def fit(cls, poses: Sequence[Pose], curves: Sequence[np.ndarray], root: int) -> "PoseRange":
        """The range of registered sample walks (all on one skeleton) whose frames fall at `curves`
        (one (F,) array of seconds per walk)."""
        quat = np.concatenate([p.rotations for p in poses])  # (N, J, 4)
        n_joints = quat.shape[1]
        means = np.stack([Rotation.from_quat(quat[:, j]).mean().as_quat() for j in range(n_joints)])
        turns = tangent(means, quat)
        axes = np.empty((n_joints, 3, 3))
        for j in range(n_joints):
            _, _, vt = np.linalg.svd(turns[:, j] - turns[:, j].mean(axis=0), full_matrices=False)
            axes[j] = vt
        coords = np.einsum("njb,jab->nja", turns, axes)
        sk = poses[0].skeleton
        bend_in, bend_out = _bones(sk)
        axis = _turned(quat, bend_in, bend_out)[0].mean(axis=0)
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
        bends = _bend(quat, bend_in, bend_out, axis)
        bones = _carried(sk)
        worlds = [(global_rotations(p), np.asarray(c)) for p, c in zip(poses, curves)]
        speed = np.max([angular_speeds(w, c).max(axis=0) for w, c in worlds], axis=0)
        bone_speed = np.max([direction_speeds(w, bones, c).max(axis=0) for w, c in worlds], axis=0)
        bend_speed = np.max([bend_speeds(p.rotations, c, bend_in, bend_out, axis=axis) for p, c in zip(poses, curves)],
                            axis=0)
        trans = np.concatenate([p.translations[:, root] for p in poses])
        lo, hi = coords.min(axis=0), coords.max(axis=0)
        margin = np.minimum(MARGIN_DEG, 0.25 * (hi - lo))
        t_lo, t_hi = trans.min(axis=0), trans.max(axis=0)
        t_margin = np.minimum(MARGIN_CM, 0.25 * (t_hi - t_lo))
        return cls(means, axes, lo - margin, hi + margin, bend_in, bend_out, axis, bends.min(axis=0), bends.max(axis=0),
                   speed, bones, bone_speed, bend_speed, root, t_lo - t_margin, t_hi + t_margin, sk.names)

    @property
    def speeds(self) -> np.ndarray:
        """(J + J C,) the sample's fastest joints (deg/s) and then bones, as :func:`timing_share` takes them."""
        return np.concatenate([self.speed, self.bone_speed.ravel()])

    def coords(self, pose: Pose) -> np.ndarray:
        """(F, J, 3) degrees: each joint's rotation along its principal axes."""
        return np.einsum("fjb,jab->fja", tangent(self.mean_rotations, pose.rotations), self.axes)

    def fastest(self, world: np.ndarray, times: np.ndarray) -> np.ndarray:
        """(J + J C,) the fastest each joint turns in the world and then each bone it carries turns
        its direction (deg/s), for world rotations (F, J, 4) at `times` (F,) s."""
        return np.concatenate([angular_speeds(world, times).max(axis=0),
                               direction_speeds(world, self.bones, times).max(axis=0).ravel()])

    def speed_cap(self, world: np.ndarray, times: np.ndarray) -> np.ndarray:
        """(J + J C,) how fast each joint and bone of a walker may turn once exaggerated: SPEED_LIMIT
        times the sample's fastest, or the walker's own speed (world (F, J, 4) on its own `times`)
        where that is faster."""
        return np.maximum(SPEED_LIMIT * self.speeds, self.fastest(world, times))

    def shortest_duration(self, world: np.ndarray, times: np.ndarray) -> float:
        """The shortest duration (s) the walker's own motion (world rotations on its own `times`) may
        be played in, uniformly faster, without a joint or bone past its :meth:`speed_cap`."""
        own = self.fastest(world, times)
        cap = self.speed_cap(world, times)
        return float((times[-1] - times[0]) * np.max(np.where(cap > 0, own / np.maximum(cap, 1e-12), 0.0)))

    def timing_share(self, world: np.ndarray, own_times: np.ndarray, timed) -> float:
        """The largest share in [0, 1] of a walker's extra within-cycle timing that keeps its own
        motion (world (F, J, 4)) within its :meth:`speed_cap`; timed(share) -> (F,) the exaggerated
        curve with that share; found by halving."""
        cap = self.speed_cap(world, own_times)
        return _largest(lambda u: bool(np.all(self.fastest(world, timed(u)) <= cap)))

    def limit(self, own: Pose, pose: Pose, times: np.ndarray, cap: np.ndarray | None = None,
              *, own_times: np.ndarray | None = None) -> tuple[Pose, LimitReport]:
        """`pose`, an exaggeration of the walker `own` (same frames and skeleton) whose frames will
        fall at `times` (F,) seconds, kept within the range; and what was changed.

        cap: (J + J C,) deg/s, as :meth:`speed_cap` gives it (None: SPEED_LIMIT times the sample's
        fastest); a joint's bend opens and closes no faster than SPEED_LIMIT times the sample's
        fastest, or the walker's own on `own_times` (its frames' seconds; None: `times`) where that is
        faster. Joints are taken parents first, each keeping the largest share of its extra
        deviation that turns it and its bones within the cap given its parents' motion as limited;
        where its parent's motion alone carries a joint past its cap, the parent's share is lowered
        and the joints taken again (a few rounds; up the chain if the parent's parent is the cause).
        """
        if own.rotations.shape != pose.rotations.shape or len(times) != pose.n_frames:
            raise ValueError(f"the walker has {own.rotations.shape[:2]} frames x joints, the walk to limit "
                             f"{pose.rotations.shape[:2]} and {len(times)} frame times")
        cap = SPEED_LIMIT * self.speeds if cap is None else np.asarray(cap, dtype=float)
        n_joints = pose.skeleton.n_joints
        caps = np.concatenate([cap[:n_joints, None], cap[n_joints:].reshape(n_joints, -1)], axis=1)
        c_own, c = self.coords(own), self.coords(pose)
        own_bends = bend_speeds(own.rotations, times if own_times is None else own_times, self.bend_in, self.bend_out,
                                axis=self.bend_axis)
        bend_caps = np.maximum(SPEED_LIMIT * self.bend_speed, own_bends)
        parents = pose.skeleton.parents
        most, shares = np.ones(n_joints), np.zeros(n_joints)
        quat, world = np.empty_like(pose.rotations), np.empty_like(pose.rotations)
        job = _LimitJob(own, pose, c_own, c, times=times, caps=caps, bend_caps=bend_caps, most=most, quat=quat,
                        world=world, shares=shares)
        todo = np.ones(n_joints, dtype=bool)
        for _ in range(_ROUNDS):
            over = self._shares(job, todo)
            # blame the nearest ancestor that still moves past the walker
            blamed = set()
            for j in over:
                k = int(parents[j])
                while k >= 0 and shares[k] < 0.05:
                    k = int(parents[k])
                if k >= 0:
                    blamed.add(k)
            if not blamed:
                break
            todo[:] = False
            for k in blamed:
                most[k] = 0.5 * shares[k]
                todo |= subtree(parents, k)
        t_own, t = own.translations[:, self.root], pose.translations[:, self.root]
        trans = pose.translations.copy()
        trans[:, self.root] = soft_limit(t, t_own, self.root_lo, self.root_hi, width=SOFT_CM)
        change = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(quat * pose.rotations, -1)), 0, 1))).max(axis=0)
        changed = {self.names[j]: round(float(change[j]), 3) for j in np.flatnonzero(change > 0.01)}
        moved = float(np.abs(trans[:, self.root] - t).max())
        if moved > 0.01:
            changed[f"{self.names[self.root]} translation"] = round(moved, 3)
        return pose.replace(rotations=quat, translations=trans), LimitReport(changed)

    def _shares(self, job: _LimitJob, todo: np.ndarray) -> list[int]:
        """One round of :meth:`limit` over the joints marked in `todo` (J,), parents first, into the job's
        quat, world and shares; returns the joints carried past their cap by their parents' motion alone.
        The joints of one depth hang on parents taken already, so each depth's are searched together: the
        same search for each, in one array."""
        parents = job.pose.skeleton.parents
        depth = np.zeros(len(parents), dtype=int)
        for j, p in enumerate(parents):
            depth[j] = 0 if p < 0 else depth[p] + 1
        over: list[int] = []
        for level in range(depth.max() + 1):
            js = np.flatnonzero((depth == level) & todo)
            if len(js):
                over += self._level(js, job)
        return over

    def _level(self, js: np.ndarray, job: _LimitJob) -> list[int]:
        """:meth:`_shares` for joints `js` (n,) of one depth, whose parents' world rotations are in the job's."""
        own, pose, c_own, c, times, most = job.own, job.pose, job.c_own, job.c, job.times, job.most
        caps, bend_caps = job.caps, job.bend_caps
        parents = pose.skeleton.parents[js]
        above = None if parents[0] < 0 else job.world[:, parents]  # (F, n, 4)
        extra, base = c[:, js] - c_own[:, js], c_own[:, js]  # (F, n, 3)
        own_bend = _bend(own.rotations[:, js], self.bend_in[js], self.bend_out[js], self.bend_axis[js])  # (F, n)
        # a zero-padded bone turns at no speed, within any cap
        bones, cap, bend_cap = self.bones[js][:, None], caps[js][:, None], bend_caps[js][:, None]
        bent = np.linalg.norm(self.bend_out[js], axis=-1) > 1e-9

        def final(sel: np.ndarray, u: np.ndarray) -> np.ndarray:
            """(F, m, K, 4) the joints `sel` (m,) (of js) with shares u (m, K) of their extra deviation,
            kept within the box and the bend range: what is shipped."""
            kept = soft_limit(base[:, sel, None] + u[None, :, :, None] * extra[:, sel, None], base[:, sel, None],
                              self.lo[js[sel]][:, None], self.hi[js[sel]][:, None], width=SOFT_DEG)
            return self._bend_limited(js[sel], own_bend[:, sel], self._rotations(kept, js[sel]))

        def fits(sel: np.ndarray, q: np.ndarray) -> np.ndarray:
            """(m, K) whether the joints `sel`'s rotations q (F, m, K, 4) keep them within their caps."""
            return within_caps(q, None if above is None else above[:, sel], times, bones=bones[sel, 0],
                               caps=cap[sel, 0], bend_caps=bend_cap[sel, 0],
                               bends=(self.bend_in[js[sel]], np.where(bent[sel, None], self.bend_out[js[sel]], 0.0)))

        def within(sel: np.ndarray, u: np.ndarray) -> np.ndarray:
            """(m, K) whether the joints `sel` with shares u (m, K), box-limited, stay within their caps."""
            j = js[sel]
            return box_within_caps((base[:, sel], extra[:, sel]), u, None if above is None else above[:, sel], times,
                                   box=(self.lo[j], self.hi[j], self.axes[j], self.mean_rotations[j], SOFT_DEG),
                                   bones=bones[sel, 0], caps=cap[sel, 0], bend_caps=bend_cap[sel, 0],
                                   bends=(self.bend_in[j], np.where(bent[sel, None], self.bend_out[j], 0.0)))

        every = np.arange(len(js))
        # none of its extra deviation, and all it may keep, in one test
        none, top = within(every, np.stack([np.zeros(len(js)), most[js]], axis=1)).T
        # the share found on the box-limited rotations (cheap), then checked on what is shipped, the bend
        # limit too, and halved until that passes as well
        share = most[js] * _largest_of(lambda sel, u: within(sel, most[js[sel], None] * u), top)
        q = np.empty((len(times), len(js), 4))
        shipped = np.zeros(len(js), dtype=bool)
        for _ in range(_BISECT):
            sel = np.flatnonzero(~shipped & (share > 0.0))
            if not len(sel):
                break
            tried = final(sel, share[sel, None])
            ok = fits(sel, tried)[:, 0]
            q[:, sel[ok]] = tried[:, ok, 0]
            shipped[sel[ok]] = True
            share[sel[~ok]] *= 0.5
        share[~shipped] = 0.0  # no share down to 2^-10 of it passed, or none to begin with
        rest = np.flatnonzero(~shipped)
        if len(rest):
            q[:, rest] = final(rest, np.zeros((len(rest), 1)))[:, :, 0]
        q[np.sum(q * pose.rotations[:, js], axis=-1) < 0] *= -1  # the input's side, so slerp takes the short way
        job.shares[js] = share
        job.quat[:, js] = q
        job.world[:, js] = q if above is None else compose(above, q)
        return [int(j) for j in js[~none]]

    def _rotations(self, coords: np.ndarray, js: np.ndarray) -> np.ndarray:
        """Quaternions (F, m, K, 4) of joints js' (m,) principal-axis coordinates (F, m, K, 3)."""
        rotvec = np.einsum("fmka,mab->fmkb", coords, self.axes[js])
        local = Rotation.from_rotvec(rotvec.reshape(-1, 3), degrees=True).as_quat().reshape(coords.shape[:-1] + (4,))
        return compose(self.mean_rotations[js][:, None], local)

    def _bend_limited(self, js: np.ndarray, b_own: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """Joints js' (m,) rotations (F, m, K, 4) whose bend lies past the bend range turned back to the
        soft-limited bend by the least rotation that does it: about the normal of the bend's plane,
        applied in the parent's frame, so the joint keeps the rest of its deviation (its twist, the
        plane it bends in) and loses only the bend past the range (b_own: (F, m) the walker's own
        bends, which widen the range)."""
        bone_in, bone_out, axis = self.bend_in[js], self.bend_out[js], self.bend_axis[js]
        b = _bend(quat, bone_in[:, None], bone_out[:, None], axis[:, None])  # (F, m, K)
        want = soft_limit(b, b_own[..., None], self.bend_lo[js][:, None], self.bend_hi[js][:, None], width=SOFT_DEG)
        fix = (np.abs(want - b) > 1e-6) & (np.linalg.norm(bone_out, axis=-1) > 1e-9)[:, None]
        if not fix.any():
            return quat
        joint = np.nonzero(fix)[1]
        q, bone_in, bone_out, axis, want = quat[fix], bone_in[joint], bone_out[joint], axis[joint], want[fix]
        # the axis's part across the incoming bone: the turn's axis where the bone is nearly straight
        # (where the plane's normal is too short to say which way it faces)
        u_in = bone_in / np.linalg.norm(bone_in, axis=-1, keepdims=True)
        u_out = bone_out / np.linalg.norm(bone_out, axis=-1, keepdims=True)
        across = axis - np.sum(axis * u_in, axis=-1, keepdims=True) * u_in
        across *= np.sin(np.radians(1.0)) / np.maximum(np.linalg.norm(across, axis=-1, keepdims=True), 1e-12)
        for _ in range(3):  # the turn is exact in its plane; a second and third pass take up the fallback's error
            normal, _ = _turned(q, u_in, u_out)
            side = np.where(np.sum(normal * axis, axis=-1) < 0, -1.0, 1.0)[:, None]
            n = side * normal + across
            n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
            delta = np.radians(want - _bend(q, bone_in, bone_out, axis))
            q = compose(Rotation.from_rotvec(n * delta[:, None]).as_quat(), q)
        out = quat.copy()
        out[fix] = q
        return out


def bend_speeds(rotations: np.ndarray, times: np.ndarray, bend_in: np.ndarray, bend_out: np.ndarray,
                *, axis: np.ndarray) -> np.ndarray:
    """(J,) the fastest (deg/s) each joint's bend (:func:`_bend`, unsigned) opens or closes, local
    rotations (F, J, 4) at `times` (F,) s; 0 for joints without a bend."""
    size = np.abs(_bend(rotations, bend_in, bend_out, axis))
    return (np.abs(np.diff(size, axis=0)) / np.diff(times)[:, None]).max(axis=0)


def _bones(sk: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3) each joint's incoming bone (its offset) and its outgoing bone (its only child's
    offset, or its only End Site's; zero where it has none or several)."""
    out = np.zeros((sk.n_joints, 3))
    for j in range(sk.n_joints):
        kids = [sk.offsets[c] for c in sk.children(j)] + [o for e, o in zip(sk.end_sites, sk.end_offsets) if e == j]
        kids = [k for k in kids if np.linalg.norm(k) > 1e-6]
        if len(kids) == 1:
            out[j] = kids[0]
    bend_in = sk.offsets.copy()
    bend_in[np.linalg.norm(bend_in, axis=1) < 1e-6] = 0.0
    out[np.linalg.norm(bend_in, axis=1) < 1e-6] = 0.0
    return bend_in, out


def _carried(sk: Skeleton) -> np.ndarray:
    """(J, C, 3) the bones each joint carries: its children's offsets and its End Sites' (non-zero
    ones), zero-padded to the most any joint carries."""
    carried = []
    for j in range(sk.n_joints):
        kids = [sk.offsets[c] for c in sk.children(j)] + [o for e, o in zip(sk.end_sites, sk.end_offsets) if e == j]
        carried.append([k for k in kids if np.linalg.norm(k) > 1e-6])
    out = np.zeros((sk.n_joints, max(1, max(len(c) for c in carried)), 3))
    for j, kids in enumerate(carried):
        if kids:
            out[j, :len(kids)] = kids
    return out


def _turned(quat: np.ndarray, bone_in: np.ndarray, bone_out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The normals in_bone x turned and the outgoing bones turned by rotations (..., J, 4), (..., J, 3) each
    (unit quaternions, scalar last)."""
    turned = rotate(quat, np.broadcast_to(bone_out, quat.shape[:-1] + (3,)))
    return cross(np.broadcast_to(bone_in, turned.shape), turned), turned


def _bend(quat: np.ndarray, bone_in: np.ndarray, bone_out: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(..., J) signed degrees between each joint's incoming bone and its outgoing bone turned by the
    joint's rotation (quat (..., J, 4)): negative where it bends the other way about `axis` (J, 3);
    0 where there is no outgoing bone."""
    normal, turned = _turned(quat, bone_in, bone_out)
    a = np.broadcast_to(bone_in, turned.shape)
    size = np.degrees(np.arctan2(np.linalg.norm(normal, axis=-1), np.sum(a * turned, axis=-1)))
    return np.where(np.sum(normal * axis, axis=-1) < 0, -size, size)
