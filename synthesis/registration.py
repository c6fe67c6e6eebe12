"""Time synchronisation of walks after Kovar & Gleicher (2003), "Flexible automatic motion blending
with registration curves".

Two frames are compared as point clouds: every joint over a short window of frames around each.
The clouds are first aligned by the rigid 2-D transform (rotation about the vertical, translation
on the floor) that best fits them (closed form), and the distance is the mean squared distance
between matched points after that alignment. Dynamic time warping with a slope limit finds the
frame correspondence; it is smoothed into a strictly increasing time-warp curve.
"""
from __future__ import annotations

import numpy as np

from .dtw import dtw_path


def _windowed(positions: np.ndarray, window: int, loop: bool = False) -> np.ndarray:
    """(F, J, 3) -> (F, (2 window + 1) J, 3): each frame's cloud with its neighbours, clamped at the
    ends, or for a loop (last frame = first) taken on around the seam."""
    n = len(positions)
    idx = np.arange(n)[:, None] + np.arange(-window, window + 1)[None, :]
    idx = idx % (n - 1) if loop and n > 1 else np.clip(idx, 0, n - 1)
    return positions[idx].reshape(n, -1, 3)


def frame_distances(a: np.ndarray, b: np.ndarray, window: int = 2, loop: bool = False) -> np.ndarray:
    """(n, m) Kovar-Gleicher frame distances between two walks.

    a: (n, J, 3), b: (m, J, 3) global joint positions, +Y up. Entry (i, k) is the mean squared
    distance (units^2) between the windowed clouds of a[i] and b[k] after the optimal rotation about
    +Y and floor translation of the b cloud. All pairs at once through matrix products. loop: both
    walks are loops (last frame = first), so the windows at the ends wrap instead of repeating the
    end frame, which would bias the match there.
    """
    pa, pb = _windowed(a, window, loop), _windowed(b, window, loop)
    k = pa.shape[1]
    xa, ya, za = pa[..., 0], pa[..., 1], pa[..., 2]
    xb, yb, zb = pb[..., 0], pb[..., 1], pb[..., 2]
    mxa, mza, mxb, mzb = xa.mean(1), za.mean(1), xb.mean(1), zb.mean(1)
    # centred cross terms of the 2-D Procrustes problem; the best rotation makes the cross term
    # equal to the norm of (cos-part, sin-part)
    cos_part = (xa @ xb.T + za @ zb.T) / k - (np.outer(mxa, mxb) + np.outer(mza, mzb))
    sin_part = (xa @ zb.T - za @ xb.T) / k - (np.outer(mxa, mzb) - np.outer(mza, mxb))
    var_a = (xa ** 2 + za ** 2).mean(1) - mxa ** 2 - mza ** 2
    var_b = (xb ** 2 + zb ** 2).mean(1) - mxb ** 2 - mzb ** 2
    floor = var_a[:, None] + var_b[None, :] - 2 * np.hypot(cos_part, sin_part)
    vertical = (ya ** 2).mean(1)[:, None] + (yb ** 2).mean(1)[None, :] - 2 * (ya @ yb.T) / k
    return np.maximum(floor + vertical, 0.0)


def warp_from_path(path: np.ndarray, n_ref: int, n: int, smooth: int = 2) -> np.ndarray:
    """A smooth, strictly increasing time warp from a DTW path.

    path: (k, 2) (reference frame, sample frame) pairs from (0, 0) to (n_ref-1, n-1).
    Returns (n_ref,) fractional sample frames, from 0 to n - 1. Each reference frame takes the
    mean of the sample frames it is matched with; a centred moving average of 2 smooth + 1 frames
    (monotone-preserving) smooths the steps; blending in 2 % of the straight line makes the curve
    strictly increasing while keeping the ends fixed.
    """
    sums = np.bincount(path[:, 0], weights=path[:, 1], minlength=n_ref)
    counts = np.bincount(path[:, 0], minlength=n_ref)
    w = sums / counts
    if smooth > 0 and n_ref > 2:
        padded = np.concatenate([2 * w[0] - w[smooth:0:-1], w, 2 * w[-1] - w[-2:-smooth - 2:-1]])
        w = np.convolve(padded, np.ones(2 * smooth + 1) / (2 * smooth + 1), mode="valid")
    line = np.linspace(0.0, n - 1, n_ref)
    w = 0.98 * w + 0.02 * line
    w = w - w[0]
    w = w * ((n - 1) / w[-1]) if w[-1] > 0 else line
    return w


def register(reference: np.ndarray, sample: np.ndarray, window: int = 2, slope_limit: int | None = 2,
             *, smooth: int = 2, loop: bool = False) -> np.ndarray:
    """Time warp (n_ref,) of a sample walk onto a reference, in fractional sample frames.

    reference: (n_ref, J, 3), sample: (n, J, 3) joint positions of walks in place; loop: both are
    loops (see :func:`frame_distances`).
    """
    cost = frame_distances(reference, sample, window, loop)
    limit = slope_limit
    if limit is not None:
        # the end must stay reachable however different the lengths are
        longer, shorter = max(cost.shape), min(cost.shape)
        limit = max(limit, int(np.ceil(longer / shorter)))
    path, _ = dtw_path(cost, limit)
    return refine_warp(warp_from_path(path, len(reference), len(sample), smooth), cost, smooth)


def refine_warp(warp: np.ndarray, cost: np.ndarray, smooth: int = 2) -> np.ndarray:
    """A time warp moved to sub-frame precision along the cost matrix.

    warp: (n_ref,) fractional sample frames; cost: (n_ref, n) frame distances. Each reference frame
    takes the minimum of a parabola through the cost at its nearest sample frame and that frame's
    neighbours (at most one frame away). A DTW path is whole frames, and a warp a quarter of a frame
    off misplaces fast joints by centimetres, which shows when a walk the space made is registered
    again. Within 2 smooth + 1 frames of the (fixed) ends the refinement fades out; the curve is
    kept strictly increasing as in :func:`warp_from_path`.
    """
    n_ref, n = cost.shape
    if n < 3:
        return warp
    k0 = np.clip(np.round(warp).astype(int), 1, n - 2)
    rows = np.arange(n_ref)
    c0, c1, c2 = cost[rows, k0 - 1], cost[rows, k0], cost[rows, k0 + 1]
    curve = c0 - 2 * c1 + c2
    shift = np.where(curve > 1e-12, 0.5 * (c0 - c2) / np.where(curve > 1e-12, curve, 1.0), 0.0)
    out = k0 + np.clip(shift, -1.0, 1.0)
    # fade the refinement in from the fixed ends, where the path is pinned and a sub-frame move
    # would put a jerk at the loop's seam
    taper = np.clip(np.minimum(rows, n_ref - 1 - rows) / (2 * smooth + 1), 0.0, 1.0)
    out = taper * out + (1 - taper) * warp
    out = np.maximum.accumulate(np.clip(out, 0.0, n - 1.0))
    return 0.98 * out + 0.02 * np.linspace(0.0, n - 1, n_ref)
