"""Heel strikes and steady-state gait cycles.

Method: Zeni, Richards & Higginson (2008), "Two simple methods for determining gait events during
treadmill and overground walking using kinematic data". With the walk facing +Z, a foot's heel
strike is a local maximum of its forward (Z) distance ahead of the pelvis (the body root), and its
toe-off a local minimum. The foot joint (ankle) stands in for the heel marker. Peaks are located to
a fraction of a frame by a parabola through the three samples around each maximum. The method
works the same for overground, treadmill and in-place walks, since it uses the foot relative to the
pelvis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from .motion import Motion
from .skeleton import Skeleton


class GaitCycleError(ValueError):
    """A walk has no usable gait cycles; the message names the walk."""


def find_feet(skeleton: Skeleton) -> tuple[int, int]:
    """Indices of the left and right foot (ankle) joints, found by name.

    A foot is a joint whose name has the word 'foot' or 'ankle' (not 'toe') and a side word
    'l'/'left' or 'r'/'right', in any style: 'Foot_L', 'LeftFoot', 'l_ankle', 'mixamorig:LeftFoot'.
    Raises ValueError when either side is missing or ambiguous.
    """
    try:
        return skeleton.find_pair({"foot", "ankle"}, {"toe", "toes"})
    except ValueError:
        raise ValueError(f"cannot tell the left and right foot joints apart by name among {skeleton.names}; "
                         "pass feet=('LeftFootName', 'RightFootName')") from None


def _refine_peaks(signal: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Sub-frame peak positions from a parabola through each peak and its neighbours."""
    peaks = peaks[(peaks > 0) & (peaks < len(signal) - 1)]
    y0, y1, y2 = signal[peaks - 1], signal[peaks], signal[peaks + 1]
    denom = y0 - 2 * y1 + y2
    shift = np.where(np.abs(denom) > 1e-12, 0.5 * (y0 - y2) / np.where(denom == 0, 1, denom), 0.0)
    return peaks + np.clip(shift, -0.5, 0.5)


def _strikes(signal: np.ndarray, fps: float) -> np.ndarray:
    span = np.ptp(signal)
    if span < 1e-9:
        return np.zeros(0)
    peaks, _ = find_peaks(signal, distance=max(1, int(0.5 * fps)), prominence=0.3 * span)
    return _refine_peaks(signal, peaks)


@dataclass(frozen=True)
class GaitEvents:
    """Heel strikes as fractional frame indices, each (n,) increasing."""

    left: np.ndarray
    right: np.ndarray


def heel_strikes(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float) -> GaitEvents:
    """Left and right heel strikes of a walk facing +Z. positions: (F, J, 3) global."""
    forward = positions[:, list(feet), 2] - positions[:, [root], 2]
    return GaitEvents(_strikes(forward[:, 0], fps), _strikes(forward[:, 1], fps))


def periodic_heel_strikes(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float) -> GaitEvents:
    """Heel strikes of a looping clip (its last frame repeats its first), all in [0, F - 1)."""
    n = len(positions) - 1
    tiled = np.concatenate([positions[:n]] * 3, axis=0)
    ev = heel_strikes(tiled, root, feet, fps)
    keep = lambda s: np.sort(s[(s >= n - 0.5) & (s < 2 * n - 0.5)] - n) % n
    return GaitEvents(keep(ev.left), keep(ev.right))


@dataclass(frozen=True)
class CycleCut:
    """Where two consecutive steady gait cycles lie in a take, in fractional frames.

    start, end: left heel strikes bounding the two cycles; right: the right heel strikes between.
    speed: mean forward speed of the body root over the cut (file units per second).
    """

    start: float
    middle: float
    end: float
    right: tuple[float, float]
    speed: float


def steady_cycles(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float, name: str = "",
                  tolerance: float = 0.15) -> CycleCut:
    """Two consecutive steady gait cycles starting at a left heel strike.

    A cycle (left strike to left strike, with one right strike inside) is steady when its mean
    forward speed and its duration lie within `tolerance` (fraction) of the median over the
    take's cycles, so the start from standing and the stop are left out. Of the steady pairs the
    one nearest the middle of the take is chosen. positions: (F, J, 3), walk facing +Z.
    Raises GaitCycleError naming the take when there is no such pair.
    """
    ev = heel_strikes(positions, root, feet, fps)
    left, right = ev.left, ev.right
    label = name or "walk"
    if len(left) < 3:
        raise GaitCycleError(f"{label}: found {len(left)} left heel strikes; two gait cycles need 3")
    z = positions[:, root, 2]
    frames = np.arange(len(z))
    zi = lambda f: np.interp(f, frames, z)
    starts, ends = left[:-1], left[1:]
    durations = (ends - starts) / fps
    speeds = (zi(ends) - zi(starts)) / (ends - starts) * fps
    n_right = np.array([np.sum((right > s) & (right < e)) for s, e in zip(starts, ends)])
    med_speed, med_dur = np.median(speeds), np.median(durations)
    speed_ok = np.abs(speeds - med_speed) <= tolerance * abs(med_speed) if abs(med_speed) * med_dur > 10 else True
    ok = speed_ok & (np.abs(durations - med_dur) <= tolerance * med_dur) & (n_right == 1)
    pairs = np.flatnonzero(ok[:-1] & ok[1:])
    if pairs.size == 0:
        raise GaitCycleError(f"{label}: no two consecutive steady gait cycles (cycle speeds "
                             f"{np.round(speeds, 1).tolist()} per s, durations {np.round(durations, 2).tolist()} s)")
    centre = (len(z) - 1) / 2
    i = int(pairs[np.argmin(np.abs((starts[pairs] + ends[pairs + 1]) / 2 - centre))])
    rs = [float(right[(right > starts[k]) & (right < ends[k])][0]) for k in (i, i + 1)]
    s, e = float(starts[i]), float(ends[i + 1])
    return CycleCut(s, float(ends[i]), e, (rs[0], rs[1]), float((zi(e) - zi(s)) / (e - s) * fps))
