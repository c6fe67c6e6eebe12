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


# the within-cycle timing exaggerated past the walker is its registration curve's slow part: the
# first harmonics of its log rate over the two cycles (2 per cycle: when each foot strikes and
# leaves, step asymmetry); the frame-to-frame steps of the registration are not amplified
TIMING_HARMONICS = 4
# an exaggerated duration stays within the sample's range widened by these factors: within it
DURATION_LIMIT = (1.0, 1.0)


def _smooth(loop: np.ndarray, harmonics: int) -> np.ndarray:
    """The first `harmonics` Fourier harmonics (and the mean) of a looping (n,) signal."""
    spec = np.fft.rfft(loop)
    spec[harmonics + 1:] = 0
    return np.fft.irfft(spec, n=len(loop))


@dataclass(frozen=True, eq=False)
class TimingModel:
    """The sample's registration curves as durations and within-cycle log rates.

    A curve t(i) (seconds at reference frame i, t(0) = 0) is its duration T = t(-1) and its shape,
    the log of each reference step's share of T. log_duration_mean: mean log T (so
    exp(log_duration_mean) is the geometric mean duration, s); log_shape_mean: (n_ref - 1,) mean
    shape; duration_range: (shortest, longest) sample duration (s).
    """

    log_duration_mean: float
    log_shape_mean: np.ndarray
    duration_range: tuple[float, float]

    @staticmethod
    def _split(curve: np.ndarray) -> tuple[float, np.ndarray]:
        steps = np.diff(np.asarray(curve, dtype=float))
        if steps.ndim != 1 or not np.all(steps > 0):
            raise ValueError("a registration curve must increase strictly")
        duration = float(steps.sum())
        return duration, np.log(steps / duration)

    @classmethod
    def fit(cls, curves: np.ndarray) -> "TimingModel":
        """curves: (n, n_ref) registration curves in seconds, each from 0."""
        parts = [cls._split(c) for c in curves]
        durations = np.array([d for d, _ in parts])
        return cls(float(np.log(durations).mean()), np.mean([s for _, s in parts], axis=0),
                   (float(durations.min()), float(durations.max())))

    def curve(self, log_duration: float, log_shape: np.ndarray) -> np.ndarray:
        steps = np.exp(log_shape)
        return np.concatenate([[0.0], np.cumsum(steps / steps.sum())]) * np.exp(log_duration)

    def mean_curve(self) -> np.ndarray:
        """(n_ref,) the mean timing (s): the mean shape at the geometric mean duration."""
        return self.curve(self.log_duration_mean, self.log_shape_mean)

    def exaggerate(self, curve: np.ndarray, factor: float, limit: bool = True, shape_share: float = 1.0,
                   *, shortest: float = 0.0) -> tuple[np.ndarray, float]:
        """A walker's curve (n_ref,) exaggerated by `factor` (1 + m/4) and the factor its duration got.

        The duration as a ratio to the mean: T = T0 (T_w / T0)^factor, so m = -4 lasts the mean
        duration, m = 0 the walker's own and m = 4 its ratio squared; with `limit`, no farther out
        than DURATION_LIMIT times the sample's range (nor the walker's own duration, if that lies
        beyond), nor shorter than `shortest` (s; the gait space's speed limit) unless the walker's own
        is. The shape: from the mean (factor 0) to the walker's (factor 1) in log rates, and
        past the walker only its slow part (TIMING_HARMONICS) further, `shape_share` of it (the
        gait space lowers it where the walker would otherwise turn faster than a person).
        """
        duration, shape = self._split(curve)
        own = np.log(duration) - self.log_duration_mean
        log_t = self.log_duration_mean + factor * own
        if limit:
            lo = np.log(min(max(DURATION_LIMIT[0] * self.duration_range[0], shortest), duration))
            hi = np.log(max(DURATION_LIMIT[1] * self.duration_range[1], duration))
            log_t = float(np.clip(log_t, lo, hi))
        got = (log_t - self.log_duration_mean) / own if abs(own) > 1e-12 else factor
        deviation = shape - self.log_shape_mean
        if factor <= 1:
            log_shape = self.log_shape_mean + factor * deviation
        else:
            log_shape = shape + shape_share * (factor - 1) * _smooth(deviation, TIMING_HARMONICS)
        return self.curve(log_t, log_shape), float(got)
