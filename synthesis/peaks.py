"""Peaks of a 1-D signal as ``scipy.signal.find_peaks(x, distance=..., prominence=...)`` finds them.

Why not scipy's own: importing scipy.signal takes a second (it loads scipy.stats, interpolate and
optimize), more than the fit it serves spends finding heel strikes, and every worker of a parallel
build would pay it again. These are its rules for the two options the project uses, the same peaks
index for index (tests/synthesis/test_peaks.py compares the two on random and flat-topped signals).
The per-peak rules are compiled (numba): a fit finds the peaks of some 6,000 signals, and a Python
loop per peak was a tenth of preparing a take.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


def find_peaks(x: np.ndarray, *, distance: float | None = None, prominence: float | None = None) -> np.ndarray:
    """Indices of the local maxima of `x` (1-D), a flat top by its middle sample (the left one of two),
    kept where no higher peak lies nearer than `distance` samples and where each rises at least
    `prominence` above the higher of its two bases (scipy's definitions, in scipy's order)."""
    x = np.asarray(x, dtype=float)
    peaks = _local_maxima(x)
    if distance is not None and len(peaks) > 1:
        if distance < 1:
            raise ValueError("distance must be at least 1")
        peaks = peaks[_apart(peaks, x[peaks], math.ceil(distance))]
    if prominence is not None and len(peaks):
        peaks = peaks[_prominences(x, peaks) >= prominence]
    return peaks


def _local_maxima(x: np.ndarray) -> np.ndarray:
    """Each run of equal samples higher than the runs either side (never one at an end), by its middle."""
    if len(x) < 3:
        return np.zeros(0, dtype=np.intp)
    start = np.flatnonzero(np.concatenate([[True], x[1:] != x[:-1]]))
    end = np.append(start[1:] - 1, len(x) - 1)
    value = x[start]
    inner = np.arange(1, len(start) - 1)
    top = inner[(value[inner - 1] < value[inner]) & (value[inner + 1] < value[inner])]
    return ((start[top] + end[top]) // 2).astype(np.intp)


def _apart(peaks: np.ndarray, priority: np.ndarray, distance: int) -> np.ndarray:
    """Which peaks are kept: the highest first (scipy's argsort order among equals), each removing
    the peaks nearer than `distance` to it."""
    return _apart_in_order(peaks, np.argsort(priority)[::-1].copy(), distance)


@njit(cache=True, nogil=True)
def _apart_in_order(peaks, order, distance):
    keep = np.ones(len(peaks), dtype=np.bool_)
    for j in order:
        if not keep[j]:
            continue
        for k in range(len(peaks)):
            if k != j and abs(peaks[k] - peaks[j]) < distance:
                keep[k] = False
    return keep


def _prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Each peak's height over the higher of its bases: the lowest sample either side before the
    signal rises above the peak (or ends)."""
    return _prominences_of(np.ascontiguousarray(x, dtype=float), np.asarray(peaks, dtype=np.intp))


@njit(cache=True, nogil=True)
def _prominences_of(x, peaks):
    out = np.empty(len(peaks))
    for k in range(len(peaks)):
        p = peaks[k]
        lo = p
        while lo > 0 and not x[lo - 1] > x[p]:
            lo -= 1
        hi = p
        while hi < len(x) - 1 and not x[hi + 1] > x[p]:
            hi += 1
        left, right = _lowest(x, lo, p), _lowest(x, p, hi)
        out[k] = x[p] - (right if right > left else left)  # Python's max(left, right), NaN as it takes it
    return out


@njit(cache=True, nogil=True)
def _lowest(x, lo, hi):
    """x[lo:hi + 1].min() as numpy takes it: NaN where any sample is."""
    low = x[lo]
    for i in range(lo, hi + 1):
        if math.isnan(x[i]):
            return x[i]
        low = min(low, x[i])
    return low
