"""Stride re-timing (paper 4.2): the duration of two gait cycles from the stride length, T = k l + a."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gait_events import periodic_heel_strikes


def stride_length(positions: np.ndarray, root: int, feet: tuple[int, int], fps: float) -> float:
    """Mean stride length (file units, cm) of a looping walk in place facing +Z.

    positions: (F, J, 3), last frame repeating the first. At each heel strike the step length is
    how far the striking foot (ankle) is ahead of the other along Z; a stride is a left and a
    right step. The measure needs no forward travel, so it applies alike to recorded walks made
    to walk in place and to synthesised ones.
    """
    ev = periodic_heel_strikes(positions, root, feet, fps)
    if len(ev.left) == 0 or len(ev.right) == 0:
        raise ValueError("no heel strikes found: cannot measure the stride length")
    frames = np.arange(len(positions))
    z_left, z_right = positions[:, feet[0], 2], positions[:, feet[1], 2]
    left_steps = np.interp(ev.left, frames, z_left - z_right)
    right_steps = np.interp(ev.right, frames, z_right - z_left)
    return float((left_steps.sum() + right_steps.sum()) / len(ev.left))


@dataclass(frozen=True)
class StrideFit:
    """Least-squares line T = slope * l + intercept.

    slope: seconds per cm; intercept: seconds; r2: coefficient of determination;
    n: number of walks fitted.
    """

    slope: float
    intercept: float
    r2: float
    n: int

    @classmethod
    def fit(cls, stride: np.ndarray, duration: np.ndarray) -> "StrideFit":
        """stride: (n,) cm; duration: (n,) seconds of the two cycles."""
        stride = np.asarray(stride, dtype=float)
        duration = np.asarray(duration, dtype=float)
        if len(stride) < 2 or np.ptp(stride) == 0:
            raise ValueError("the stride fit needs at least two walks with different stride lengths")
        slope, intercept = np.polyfit(stride, duration, 1)
        resid = duration - (slope * stride + intercept)
        total = np.sum((duration - duration.mean()) ** 2)
        r2 = 1.0 - np.sum(resid ** 2) / total if total > 0 else 1.0
        return cls(float(slope), float(intercept), float(r2), len(stride))

    def predict(self, stride: float) -> float:
        """Predicted duration (s) of two cycles for a stride length in cm."""
        return self.slope * stride + self.intercept
