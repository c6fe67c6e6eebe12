"""What a model observer sees: each stimulus as the participant sees it, as a feature array.

A clip is projected as the display projects it (:func:`stimuli.store.project` from the
protocol's `view_azimuth_deg`), centred on its mean position and divided by the set's standing height, so units are
figure heights. Each loop (two gait cycles) is resampled to `samples` evenly spaced phases, so
clips of different durations compare phase by phase; the duration (s) is kept beside it. Since
figures start at random phases, comparisons take the best circular shift; the cross-correlations
of every pair of stimuli at every shift are computed once, by FFT.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stimuli import StimulusSet
from stimuli.store import project


@dataclass
class Features:
    keys: list[tuple[str, float | None]]  # (walker, m); m None: the original walk
    index: dict
    x: np.ndarray  # (S, samples, D) features, D = points * 2
    duration: np.ndarray  # (S,) seconds
    corr: np.ndarray  # (S, S, samples): mean over elements of x[i] * roll(x[j], s) (roll along phases)

    @property
    def energy(self) -> np.ndarray:
        return self.corr[np.arange(len(self.keys)), np.arange(len(self.keys)), 0]

    def best_shift(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """The shift of j that best matches i (largest correlation), elementwise."""
        return np.argmax(self.corr[i, j], axis=-1)


def stimulus_features(stim: StimulusSet, azimuth_deg: float, samples: int = 32) -> Features:
    keys = [(w, None) for w in stim.walkers] + [(s["walker"], s["m"]) for s in stim.manifest["stimuli"]
                                                 if s["m"] is not None]
    clips = [stim.positions(*k) for k in keys]
    height = stim.standing_height()
    x = np.empty((len(keys), samples, clips[0].shape[1] * 2))
    for n, clip in enumerate(clips):
        p2 = project(clip.astype(float), azimuth_deg)
        p2 -= p2.reshape(-1, 2).mean(axis=0)
        f = len(clip)
        phase = np.arange(samples) * f / samples
        lo = np.floor(phase).astype(int) % f
        w = (phase - np.floor(phase))[:, None, None]
        sampled = p2[lo] * (1 - w) + p2[(lo + 1) % f] * w  # the loop wraps
        x[n] = (sampled / height).reshape(samples, -1)
    duration = np.array([len(c) / stim.display_rate for c in clips])
    spec = np.fft.rfft(x, axis=1)  # (S, freq, D)
    cross = np.einsum("afd,bfd->abf", spec, np.conj(spec))
    corr = np.fft.irfft(cross, n=samples, axis=-1) / x[0].size
    return Features(keys, {k: i for i, k in enumerate(keys)}, x, duration, corr)
