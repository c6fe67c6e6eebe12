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

from core.commands import CommandError

from .peaks import find_peaks
from .skeleton import Skeleton


class GaitCycleError(CommandError, ValueError):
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
                         "name them: exaggerate --feet LEFT RIGHT, feet = [\"LEFT\", \"RIGHT\"] in a protocol's "
                         "[stimuli], or GaitSpace(feet=('LEFT', 'RIGHT'))") from None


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
    peaks = find_peaks(signal, distance=max(1, int(0.5 * fps)), prominence=0.3 * span)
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
    return _periodic(positions, lambda p: heel_strikes(p, root, feet, fps))


def toe_offs(positions: np.ndarray, root: int, toes: tuple[int, int], fps: float) -> GaitEvents:
    """Left and right toe-offs of a walk facing +Z (Zeni et al.: where the toes lie farthest behind
    the pelvis). positions: (F, J, 3) global; toes: the left and right toe joints."""
    behind = positions[:, [root], 2] - positions[:, list(toes), 2]
    return GaitEvents(_strikes(behind[:, 0], fps), _strikes(behind[:, 1], fps))


def periodic_toe_offs(positions: np.ndarray, root: int, toes: tuple[int, int], fps: float) -> GaitEvents:
    """Toe-offs of a looping clip (its last frame repeats its first), all in [0, F - 1)."""
    return _periodic(positions, lambda p: toe_offs(p, root, toes, fps))


def _periodic(positions: np.ndarray, events) -> GaitEvents:
    """events(positions) of a looping clip, found on the loop played three times and kept once round."""
    n = len(positions) - 1
    ev = events(np.concatenate([positions[:n]] * 3, axis=0))
    keep = lambda s: np.sort((s[(s >= n - 0.5) & (s < 2 * n - 0.5)] - n) % n)
    return GaitEvents(keep(ev.left), keep(ev.right))


def is_loop(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float, *, tolerance: float = 6.0) -> bool:
    """Whether a clip loops: its last frame repeats its first phase, and it holds at most two
    gait cycles (fewer than four left heel strikes), as the loops this package writes do.

    positions: (F, J, 3), facing +Z. The pose relative to the body root's floor position must come back
    within `tolerance` (mean joint distance, file units, cm) and within 2.5 times the clip's median
    frame step (so, at any walking speed, within a few frames of the same phase), and the body must
    be moving at its ends (their mean step at least a quarter of the median), so that a take that
    starts and stops standing in one pose is not taken for a loop. The loops this package writes
    come back exactly; a two-cycle cut from a take, heel strike to heel strike, within 1-5 cm (the
    two strikes are of different cycles); a whole take can come back as close by chance (its last
    frame at its first's phase), so it is told apart by its length.
    """
    if len(positions) < 4:
        return False
    rel = positions.copy()
    rel[..., [0, 2]] -= positions[:, [root]][..., [0, 2]]
    gap = np.linalg.norm(rel[-1] - rel[0], axis=-1).mean()
    steps = np.linalg.norm(np.diff(rel, axis=0), axis=-1).mean(axis=1)
    typical = np.median(steps)
    if not (typical > 0 and gap < min(tolerance, 2.5 * typical) and (steps[0] + steps[-1]) / 2 > 0.25 * typical):
        return False
    return len(heel_strikes(positions, root, feet, fps).left) < 4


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


def steady_pairs(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float, *, name: str = "",
                 tolerance: float = 0.15) -> list[CycleCut]:
    """Every pair of consecutive steady gait cycles starting at a left heel strike, nearest the
    middle of the take first.

    A cycle (left strike to left strike, with one right strike inside) is steady when its mean
    forward speed and its duration lie within `tolerance` (fraction) of the median over the
    take's cycles, so the start from standing and the stop are left out. positions: (F, J, 3), walk
    facing +Z. Raises GaitCycleError naming the take when there is no such pair.
    """
    ev = heel_strikes(positions, root, feet, fps)
    left, right = ev.left, ev.right
    label = name or "walk"
    if len(left) < 3:
        raise GaitCycleError(f"{label}: found {len(left)} left heel strikes; two gait cycles need 3, one whole cycle "
                             "(used played twice) 2 with a right heel strike between")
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
    out = []
    for i in pairs[np.argsort(np.abs((starts[pairs] + ends[pairs + 1]) / 2 - centre), kind="stable")]:
        rs = [float(right[(right > starts[k]) & (right < ends[k])][0]) for k in (i, i + 1)]
        s, e = float(starts[i]), float(ends[i + 1])
        out.append(CycleCut(s, float(ends[i]), e, (rs[0], rs[1]), float((zi(e) - zi(s)) / (e - s) * fps)))
    return out


def one_cycle(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float) -> CycleCut | None:
    """The one whole gait cycle of a short pass (two left heel strikes with one right strike between,
    too few for two cycles), as a CycleCut whose `middle` is its end (the cycle is to be played twice);
    None where a take has no such cycle or has enough strikes for two. Of several, the one nearest
    the middle of the take."""
    ev = heel_strikes(positions, root, feet, fps)
    left, right = ev.left, ev.right
    if len(left) < 2 or len(left) >= 3:
        return None
    cycles = [(float(s), float(e)) for s, e in zip(left[:-1], left[1:]) if np.sum((right > s) & (right < e)) == 1]
    if not cycles:
        return None
    centre = (len(positions) - 1) / 2
    s, e = min(cycles, key=lambda c: abs((c[0] + c[1]) / 2 - centre))
    r = float(right[(right > s) & (right < e)][0])
    z = positions[:, root, 2]
    speed = float((np.interp(e, np.arange(len(z)), z) - np.interp(s, np.arange(len(z)), z)) / (e - s) * fps)
    return CycleCut(s, e, e, (r, r), speed)


def loop_cycles(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float, *, name: str = "") -> CycleCut:
    """Two gait cycles of a looping clip (last frame = first phase), from the left heel strike
    nearest its first frame.

    The cut may run past the clip's end: its frames count on through the loop played again (up
    to three times), so a one-cycle loop gives two cycles by repeating it. The steady-cycle rule
    does not apply: a loop is the steady walk. positions: (F, J, 3), walk facing +Z.
    Raises GaitCycleError naming the clip when a cycle lacks its one right heel strike.
    """
    label = name or "walk"
    n = len(positions) - 1
    ev = periodic_heel_strikes(positions, root, feet, fps)
    if len(ev.left) == 0 or len(ev.right) == 0:
        raise GaitCycleError(f"{label}: a loop of {n} frames with {len(ev.left)} left and {len(ev.right)} right "
                             "heel strikes; a gait cycle needs one of each")
    # start at the left strike nearest the clip's first frame (phase-wise), so that a loop cut at a
    # left heel strike, as this package writes them, keeps its cycles in order
    first = int(np.argmin(np.minimum(ev.left, n - ev.left)))
    left = np.concatenate([ev.left + k * n for k in range(3)])[first:]
    right = np.concatenate([ev.right + k * n for k in range(3)])
    s, mid, e = float(left[0]), float(left[1]), float(left[2])
    rs = []
    for a, b in ((s, mid), (mid, e)):
        inside = right[(right > a) & (right < b)]
        if len(inside) != 1:
            raise GaitCycleError(f"{label}: a gait cycle of the loop (frames {a:.1f}-{b:.1f}) has {len(inside)} "
                                 "right heel strikes; it needs exactly one")
        rs.append(float(inside[0]))
    speed = float((positions[n, root, 2] - positions[0, root, 2]) / n * fps)
    return CycleCut(s, mid, e, (rs[0], rs[1]), speed)
