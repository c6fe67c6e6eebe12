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
def _dtw_kernel(cost, limit, code):
    total = _dtw_fill(cost, limit, code)
    if total == _INF:
        return np.empty((0, 2), dtype=np.int64), total
    return _dtw_backtrack(code, limit), total


@njit(cache=True, nogil=True)
def _dtw_fill(cost, limit, code):
    """The accumulated cost of the cheapest slope-limited path, `code` filled for its backtrack."""
    n, m = cost.shape
    s = 2 * limit + 1  # state 0: diagonal/start; 1..limit: k vertical steps; limit+1..2limit: k horizontal
    # Two rolling rows of accumulated cost per state, and of the cheapest over all states and over
    # {diagonal, horizontal}. Column 0 is a border of infinities (cell j lives at j + 1), so the
    # loop needs no boundary tests; a virtual start before (0, 0) costs 0.
    # `code` (n, m) gets per cell the argmins the backtrack needs.
    prev = np.full((m + 1, s), _INF)
    cur = np.full((m + 1, s), _INF)
    prev_all = np.full(m + 1, _INF)
    prev_dh = np.full(m + 1, _INF)
    cur_all = np.full(m + 1, _INF)
    cur_dh = np.full(m + 1, _INF)
    prev_all[0] = 0.0
    for i in range(n):
        left_dv = _INF  # cheapest over {diagonal, vertical} at (i, j-1)
        for j in range(m):
            c = cost[i, j]
            q = j + 1
            d = prev_all[q - 1] + c
            cur[q, 0] = d
            v = prev_dh[q] + c
            cur[q, 1] = v
            kv = 1
            for k in range(2, limit + 1):
                x = prev[q, k - 1] + c
                cur[q, k] = x
                if x < v:
                    v = x
                    kv = k
            h = left_dv + c
            cur[q, limit + 1] = h
            kh = limit + 1
            for k in range(limit + 2, s):
                x = cur[q - 1, k - 1] + c
                cur[q, k] = x
                if x < h:
                    h = x
                    kh = k
            dh, adh, dv, adv, best, aall = _cheapest(d, (v, kv), (h, kh))
            cur_all[q] = best
            cur_dh[q] = dh
            left_dv = dv
            code[i, j] = aall + s * (adh + s * adv)
        prev, cur = cur, prev
        prev_all, cur_all = cur_all, prev_all
        prev_dh, cur_dh = cur_dh, prev_dh
        prev_all[0] = _INF
    return prev_all[m]


@njit(cache=True, nogil=True, inline="always")
def _cheapest(d, vertical, horizontal):
    """Of a cell's diagonal (d), cheapest vertical (v, state kv) and horizontal (h, state kh) costs:
    the cheapest over {diagonal, horizontal}, over {diagonal, vertical} and over all, each with its state."""
    v, kv = vertical
    h, kh = horizontal
    dh, adh = (d, 0) if d <= h else (h, kh)
    dv, adv = (d, 0) if d <= v else (v, kv)
    best, aall = (dv, adv) if dv <= h else (h, kh)
    return dh, adh, dv, adv, best, aall


@njit(cache=True, nogil=True)
def _dtw_backtrack(code, limit):
    """The cheapest path (L, 2) from (0, 0) to the last cell, read back from `code`."""
    n, m = code.shape
    s = 2 * limit + 1
    path = np.empty((n + m, 2), dtype=np.int64)
    i, j = n - 1, m - 1
    state = code[i, j] % s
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
            state = code[i, j] % s
        elif state <= limit:
            i -= 1
            state = (code[i, j] // s) % s if state == 1 else state - 1
        else:
            j -= 1
            state = code[i, j] // (s * s) if state == limit + 1 else state - 1
    return path[:length][::-1].copy()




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
        limit = int(slope_limit)
        # a small code array keeps the kernel in cache: int16 holds (2 limit + 1)^3 up to limit 15
        code = np.empty((n, m), dtype=np.int16 if limit <= 15 else np.int32)
        path, total = _dtw_kernel(cost, limit, code)
    if not np.isfinite(total):
        raise ValueError(f"no path through a {n}x{m} cost matrix with slope_limit={slope_limit}")
    return path, float(total)
