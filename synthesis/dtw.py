"""Dynamic time warping with a slope limit (Kovar & Gleicher 2003, section 4.2).

A path runs from (0, 0) to (n-1, m-1) in unit steps: diagonal (1, 1), vertical (1, 0) or
horizontal (0, 1), and may take at most `slope_limit` horizontal or vertical steps in a row, so
one walk is never frozen while the other moves on. The path minimises the sum of the cost
matrix over the cells it visits (the same objective as tslearn's and dtw-python's 'symmetric1';
with slope_limit=None it gives their unconstrained path).
"""
from __future__ import annotations

import numpy as np
from numba import njit

_INF = np.inf


@njit(cache=True, nogil=True)
def _dtw_kernel(cost, limit):
    n, m = cost.shape
    s = 2 * limit + 1  # state 0: diagonal/start; 1..limit: k vertical steps; limit+1..2limit: k horizontal
    acc = np.empty((s, n, m))
    # cheapest over all states, over {diagonal, horizontal}, over {diagonal, vertical}
    best_all = np.empty((n, m))
    best_dh = np.empty((n, m))
    best_dv = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            c = cost[i, j]
            if i == 0 and j == 0:
                d = c
            elif i > 0 and j > 0:
                d = best_all[i - 1, j - 1] + c
            else:
                d = _INF
            acc[0, i, j] = d
            v = _INF
            if i > 0:  # vertical step from (i-1, j)
                x = best_dh[i - 1, j] + c
                acc[1, i, j] = x
                v = x
                for k in range(2, limit + 1):
                    x = acc[k - 1, i - 1, j] + c
                    acc[k, i, j] = x
                    if x < v:
                        v = x
            else:
                for k in range(1, limit + 1):
                    acc[k, i, j] = _INF
            h = _INF
            if j > 0:  # horizontal step from (i, j-1)
                x = best_dv[i, j - 1] + c
                acc[limit + 1, i, j] = x
                h = x
                for k in range(limit + 2, s):
                    x = acc[k - 1, i, j - 1] + c
                    acc[k, i, j] = x
                    if x < h:
                        h = x
            else:
                for k in range(limit + 1, s):
                    acc[k, i, j] = _INF
            best_dh[i, j] = min(d, h)
            best_dv[i, j] = min(d, v)
            best_all[i, j] = min(d, min(v, h))
    total = best_all[n - 1, m - 1]
    path = np.empty((n + m, 2), dtype=np.int64)
    if total == _INF:
        return path[:0], total
    i, j = n - 1, m - 1
    state = _argmin_state(acc, i, j, 0, s, 0, 0)
    length = 0
    while True:
        path[length, 0] = i
        path[length, 1] = j
        length += 1
        if i == 0 and j == 0:
            break
        if state == 0:
            i -= 1
            j -= 1
            state = _argmin_state(acc, i, j, 0, s, 0, 0)
        elif state <= limit:
            i -= 1
            state = _argmin_state(acc, i, j, 0, 1, limit + 1, s) if state == 1 else state - 1
        else:
            j -= 1
            state = _argmin_state(acc, i, j, 0, 1, 1, limit + 1) if state == limit + 1 else state - 1
    return path[:length][::-1].copy(), total


@njit(cache=True, nogil=True)
def _argmin_state(acc, i, j, a0, a1, b0, b1):
    """The cheapest state at (i, j) among states [a0, a1) and [b0, b1), lowest index on ties."""
    best = _INF
    state = a0
    for k in range(a0, a1):
        if acc[k, i, j] < best:
            best = acc[k, i, j]
            state = k
    for k in range(b0, b1):
        if acc[k, i, j] < best:
            best = acc[k, i, j]
            state = k
    return state


@njit(cache=True, nogil=True)
def _dtw_free_kernel(cost):
    n, m = cost.shape
    acc = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            if i == 0 and j == 0:
                prev = 0.0
            elif i == 0:
                prev = acc[0, j - 1]
            elif j == 0:
                prev = acc[i - 1, 0]
            else:
                prev = min(acc[i - 1, j - 1], min(acc[i - 1, j], acc[i, j - 1]))
            acc[i, j] = prev + cost[i, j]
    path = np.empty((n + m, 2), dtype=np.int64)
    i, j = n - 1, m - 1
    length = 0
    while True:
        path[length, 0] = i
        path[length, 1] = j
        length += 1
        if i == 0 and j == 0:
            break
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            d, v, h = acc[i - 1, j - 1], acc[i - 1, j], acc[i, j - 1]
            if d <= v and d <= h:
                i -= 1
                j -= 1
            elif v <= h:
                i -= 1
            else:
                j -= 1
    return path[:length][::-1].copy(), acc[n - 1, m - 1]


def dtw_path(cost: np.ndarray, slope_limit: int | None = 2) -> tuple[np.ndarray, float]:
    """Optimal warping path through a cost matrix.

    cost: (n, m) non-negative, finite. slope_limit: most consecutive horizontal or vertical
    steps (>= 1), or None for no limit. Returns path (k, 2) of (row, column) indices from
    (0, 0) to (n-1, m-1), and its total cost. Raises ValueError when the limit makes the end
    unreachable (it needs max(n, m) <= (slope_limit + 1) * min(n, m) roughly).
    """
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.size == 0:
        raise ValueError(f"cost must be a non-empty 2-D matrix, got shape {cost.shape}")
    if not np.all(np.isfinite(cost)):
        raise ValueError("cost matrix must be finite")
    n, m = cost.shape
    if slope_limit is None or slope_limit >= max(n, m):
        path, total = _dtw_free_kernel(cost)
    elif int(slope_limit) < 1:
        raise ValueError(f"slope_limit must be at least 1, got {slope_limit}")
    else:
        path, total = _dtw_kernel(cost, int(slope_limit))
    if not np.isfinite(total):
        raise ValueError(f"no path through a {n}x{m} cost matrix with slope_limit={slope_limit}")
    return path, float(total)
