"""The test a limit's search makes thousands of times: does a joint, at each of many candidate shares
of its exaggeration, turn and bend within its caps? Compiled (numba): in numpy the test was two dozen
array operations on (frames, joints, candidates) arrays each time, most of a build's limits search.

It computes what :func:`synthesis.limits.angular_speeds`, :func:`~synthesis.limits.direction_speeds`
and :func:`~synthesis.limits.bend_speeds` compute, frame pair by frame pair, and compares them with
the caps with the same tolerance; its speeds agree with theirs to rounding
(tests/synthesis/test_limits.py), far inside that tolerance.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kinematics import cross_of, product_of, turned_by

TOLERANCE = 1e-9  # deg/s: a speed this far past its cap still passes (rounding, not motion)


def within_caps(q: np.ndarray, above: np.ndarray | None, times: np.ndarray, *, bones: np.ndarray, caps: np.ndarray,
                bends: tuple[np.ndarray, np.ndarray], bend_caps: np.ndarray) -> np.ndarray:
    """(m, K) whether each of m joints, its local rotations q (F, m, K, 4) at K candidate shares under
    its parent's world rotations above (F, m, 4) (None: a root), keeps within its caps on frames at
    `times` (F,) s: its world angular speed and the direction speed of each bone it carries (bones
    (m, C, 3), zero-padded) within caps (m, 1 + C) deg/s, and its bend (bends: the incoming and
    outgoing bones, (m, 3) each; no outgoing bone: no bend) opening or closing within bend_caps (m,)
    deg/s. A speed that is not a number fails."""
    f, m = q.shape[:2]
    top = np.broadcast_to(np.array([0.0, 0.0, 0.0, 1.0]), (f, m, 4)) if above is None else above
    dense = lambda a: np.ascontiguousarray(a, dtype=float)
    return _within(dense(q), dense(top), dense(times),
                   (dense(bones), dense(caps), dense(bends[0]), dense(bends[1]), dense(bend_caps)))


def box_within_caps(coords: tuple[np.ndarray, np.ndarray], shares: np.ndarray, above: np.ndarray | None,
                    times: np.ndarray, *, box: tuple, bones: np.ndarray, caps: np.ndarray,
                    bends: tuple[np.ndarray, np.ndarray], bend_caps: np.ndarray) -> np.ndarray:
    """:func:`within_caps` of the rotations m joints take at shares (m, K) of their extra deviation,
    kept within their box: coords (the walker's principal-axis coordinates, the exaggeration's extra
    over them; (F, m, 3) degrees each), box (lo, hi (m, 3) degrees, axes (m, 3, 3), mean rotations
    (m, 4), the soft width in degrees), as :meth:`synthesis.limits.PoseRange` makes them; the
    rotations themselves are never made."""
    dense = lambda a: np.ascontiguousarray(a, dtype=float)
    f, m = coords[0].shape[:2]
    top = np.broadcast_to(np.array([0.0, 0.0, 0.0, 1.0]), (f, m, 4)) if above is None else above
    lo, hi, axes, means, width = box
    return _box_within((dense(coords[0]), dense(coords[1]), dense(shares)),
                       (dense(lo), dense(hi), dense(axes), dense(means), float(width)), (dense(top), dense(times)),
                       (dense(bones), dense(caps), dense(bends[0]), dense(bends[1]), dense(bend_caps)))


@njit(cache=True, nogil=True)
def _between(a, b):
    """Degrees between vectors a and b (0 where either is zero)."""
    c0, c1, c2 = cross_of(a, b)
    return math.degrees(math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]))


@njit(cache=True, nogil=True)
def _within(q, top, times, limits):
    out = np.zeros(q.shape[1:3], dtype=np.bool_)
    for i in range(q.shape[1]):
        for k in range(q.shape[2]):
            out[i, k] = _passes(q[:, i, k], (top[:, i], times), i, limits)
    return out


@njit(cache=True, nogil=True)
def _box_within(coords, box, motion, limits):
    base, extra, shares = coords
    lo, hi, axes, means, width = box
    top, times = motion
    n_frames, m, n_k = base.shape[0], base.shape[1], shares.shape[1]
    out = np.zeros((m, n_k), dtype=np.bool_)
    q = np.empty((n_frames, 4))
    rotvec = np.empty(3)
    for i in range(m):
        for k in range(n_k):
            for f in range(n_frames):
                rotvec[:] = 0.0
                for a in range(3):
                    kept = _soft(base[f, i, a] + shares[i, k] * extra[f, i, a], base[f, i, a], (lo[i, a], hi[i, a]),
                                 width)
                    for b in range(3):
                        rotvec[b] += kept * axes[i, a, b]
                q[f] = product_of(means[i], _from_rotvec_degrees(rotvec))
            out[i, k] = _passes(q, (top[:, i], times), i, limits)
    return out


@njit(cache=True, nogil=True)
def _soft(value, own, bounds, width):
    """synthesis.limits.soft_limit of one value within bounds (lo, hi)."""
    lo, hi = bounds
    upper, lower = max(hi, own), min(lo, own)
    knee_hi, knee_lo = max(upper - width, own), min(lower + width, own)
    if value > knee_hi:
        span = max(upper - knee_hi, 1e-12)
        return knee_hi + span * math.tanh((value - knee_hi) / span)
    if value < knee_lo:
        span = max(knee_lo - lower, 1e-12)
        return knee_lo - span * math.tanh((knee_lo - value) / span)
    return value


@njit(cache=True, nogil=True)
def _from_rotvec_degrees(rotvec):
    """The unit quaternion (scalar last) of a rotation vector in degrees (scipy's formula)."""
    x, y, z = rotvec[0] * (math.pi / 180.0), rotvec[1] * (math.pi / 180.0), rotvec[2] * (math.pi / 180.0)
    angle = math.sqrt(x * x + y * y + z * z)
    if angle <= 1e-3:
        a2 = angle * angle
        scale = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        scale = math.sin(angle / 2.0) / angle
    return x * scale, y * scale, z * scale, math.cos(angle / 2.0)


@njit(cache=True, nogil=True)
def _passes(q, motion, i, limits):
    """Whether joint i with local rotations q (F, 4) under its parent's top (F, 4) keeps within its caps."""
    top, times = motion
    bones, caps, bend_in, bend_out, bend_caps = limits
    bent = bend_out[i, 0] ** 2 + bend_out[i, 1] ** 2 + bend_out[i, 2] ** 2 > 1e-18
    w0 = product_of(top[0], q[0])
    size0 = _between(bend_in[i], turned_by(q[0], bend_out[i]))
    for f in range(1, q.shape[0]):
        dt = times[f] - times[f - 1]
        w1 = product_of(top[f], q[f])
        dot = abs(w0[0] * w1[0] + w0[1] * w1[1] + w0[2] * w1[2] + w0[3] * w1[3])
        if not 2.0 * math.degrees(math.acos(min(max(dot, 0.0), 1.0))) / dt <= caps[i, 0] + TOLERANCE:
            return False
        for c in range(bones.shape[1]):
            if not _between(turned_by(w0, bones[i, c]), turned_by(w1, bones[i, c])) / dt <= caps[i, 1 + c] + TOLERANCE:
                return False
        if bent:
            size1 = _between(bend_in[i], turned_by(q[f], bend_out[i]))
            if not abs(size1 - size0) / dt <= bend_caps[i] + TOLERANCE:
                return False
            size0 = size1
        w0 = w1
    return True
