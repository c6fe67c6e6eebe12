"""Model observers for the search task, and the evidence model that turns their comparisons into
choices and reaction times. Everything is vectorised over trials.

template: the observer remembers the target's original walk with memory noise (independent
  Gaussian noise of SD `memory_noise`, in figure heights, on every feature element; and SD
  `duration_noise_s` on its duration). Each figure is aligned to the remembered walk by the
  circular shift that best matches the noise-free walk, then its distance is the mean squared
  difference plus `duration_weight` times the squared duration difference (s^2). Score = -distance.
  The noise enters the distances linearly (plus a term common to all figures), so for each trial
  the six noisy distances are drawn exactly from their joint normal distribution.
norm: norm-based coding. The norm is the mean of all walkers' m = 0 walks. Each figure is coded
  by its deviation from the norm (aligned to the norm by its best shift); the remembered target
  likewise, with memory noise. Score = cosine of the angle between the figure's and the memory's
  deviations (direction) minus `magnitude_weight` times |log(|figure| / |memory|)| (magnitude).

Evidence and RT: figures are clicked in order of score until the target is clicked ('until the
correct one', the paper's mode) or once ('single choice'). Each click ends a one-boundary diffusion
with boundary `boundary`, diffusion SD `diffusion` and drift `drift_floor + drift_scale * margin`,
where margin is the chosen figure's score minus the best remaining alternative's, in units of the
observer's typical score difference; its decision time is the first-passage time (an inverse
Gaussian, mean boundary / drift). RT = `non_decision_s` + the decision times up to the click on the
target. The first click is correct when the target scored best.
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .features import Features

OBSERVERS = ("template", "norm")
# what each observer predicts, in words, for reports and the command line (measured: BENCHMARKS.md)
PREDICTS = {
    "template": "it compares each figure with a noisy memory of the target's recorded walk, so it finds the "
                "figure that is closest to that walk fastest: its reaction times are lowest near m = 0",
    "norm": "it codes each figure by its deviation from the average walk and compares directions and sizes, so "
            "larger deviations in the remembered direction stand out: its reaction times fall towards "
            "large m, to a flat lowest stretch near m = 3.5 (2.5-4.5 within 4 ms; it never finds the target at "
            "m = -4)",
}


class ObserverParams(BaseModel):
    """Parameters of a model observer (all can be set in a TOML file, `simulate --params`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    observer: Literal["template", "norm"] = "template"
    memory_noise: float = Field(0.02, ge=0, description="SD of memory noise per feature element, figure heights")
    duration_noise_s: float = Field(0.05, ge=0, description="SD of the remembered duration, s")
    duration_weight: float = Field(0.001, ge=0, description="weight of squared duration differences (per s^2)")
    magnitude_weight: float = Field(0.2, ge=0, description="norm observer: weight of the log magnitude ratio")
    non_decision_s: float = Field(0.45, ge=0, description="encoding and motor time, s")
    boundary: float = Field(1.0, gt=0, description="diffusion boundary")
    diffusion: float = Field(1.0, gt=0, description="diffusion SD per sqrt(s)")
    drift_scale: float = Field(2.0, gt=0, description="drift per unit of normalised margin, per s")
    drift_floor: float = Field(0.35, gt=0, description="drift with no margin, per s")


def load_params(path: str | Path | None, observer: str | None = None) -> ObserverParams:
    data = {}
    if path:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as err:
            raise ValueError(f"{path}: cannot read observer parameters: {err}") from None
    if observer:
        data["observer"] = observer
    try:
        return ObserverParams(**data)
    except ValidationError as err:
        lines = [f"{path or 'parameters'}: {'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors()]
        raise ValueError("\n".join(lines)) from None


class Observer:
    """Scores the figures of many trials at once.

    target: (T,) index of the target's original walk in the features; figures: (T, n) indices of
    the figures shown. score() returns (T, n) noisy scores and the score unit (for margins).
    """

    def __init__(self, features: Features, params: ObserverParams, zero_walks: list[int]):
        self.f = features
        self.p = params
        k = features.x[0].size
        self._k = k
        if params.observer == "norm":
            norm = features.x[zero_walks].mean(axis=0)
            # align every stimulus to the norm by its best shift, then code it by its deviation
            spec_n = np.fft.rfft(norm, axis=0)
            spec = np.fft.rfft(features.x, axis=1)
            corr = np.fft.irfft(np.einsum("fd,sfd->sf", spec_n, np.conj(spec)), n=features.x.shape[1], axis=-1)
            shift = np.argmax(corr, axis=1)
            aligned = np.stack([np.roll(x, s, axis=0) for x, s in zip(features.x, shift)])
            self.dev = (aligned - norm).reshape(len(aligned), -1)
            self.gram = self.dev @ self.dev.T / k
            self.unit = 0.1
        else:
            d = self._distances(np.arange(len(features.keys))[:, None], np.arange(len(features.keys))[None, :])
            off = d[~np.eye(len(d), dtype=bool)]
            self.unit = float(np.median(off)) if off.size else 1.0

    def _distances(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Noise-free shape distance of b to a at b's best shift (mean squared difference)."""
        e = self.f.energy
        return e[a] + e[b] - 2 * self.f.corr[a, b].max(axis=-1)

    def score(self, target: np.ndarray, figures: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self.p.observer == "norm":
            return self._norm(target, figures, rng)
        return self._template(target, figures, rng)

    def _template(self, target, figures, rng):
        p, f = self.p, self.f
        a = target[:, None]
        shape = self._distances(a, figures)  # (T, n)
        if p.memory_noise > 0:
            # cross term 2/K <E, A - B'_f>: joint normal with covariance 4 s^2 / K G, G the Gram matrix of A - B'_f
            shift = f.best_shift(np.broadcast_to(a, figures.shape), figures)  # (T, n)
            e_a = f.energy[target][:, None, None]
            c_ab = f.corr[a, figures, shift]  # <A, B'_f>
            rel = (shift[:, None, :] - shift[:, :, None]) % f.x.shape[1]
            c_bb = f.corr[figures[:, :, None], figures[:, None, :], rel]  # <B'_f, B'_g>
            gram = e_a - c_ab[:, :, None] - c_ab[:, None, :] + c_bb
            cov = 4 * p.memory_noise ** 2 / self._k * gram
            shape = shape + _mvn(cov, rng)
        remembered = f.duration[target] + p.duration_noise_s * rng.standard_normal(len(target))
        timing = p.duration_weight * (remembered[:, None] - f.duration[figures]) ** 2
        return -(shape + timing)

    def _norm(self, target, figures, rng):
        p = self.p
        t_idx = np.concatenate([figures, target[:, None]], axis=1)  # (T, n + 1): figures, then the memory
        gram = self.gram[t_idx[:, :, None], t_idx[:, None, :]]
        dots = gram[:, -1, :-1]  # <t0, d_f>
        t_sq = gram[:, -1, -1]
        if p.memory_noise > 0:
            z = _mvn(p.memory_noise ** 2 / self._k * gram, rng)  # <e, d_f> and <e, t0>
            e_sq = p.memory_noise ** 2 * rng.chisquare(self._k, len(target)) / self._k
            dots = dots + z[:, :-1]
            t_sq = t_sq + 2 * z[:, -1] + e_sq
        d_norm = np.sqrt(np.diagonal(gram, axis1=1, axis2=2)[:, :-1])
        t_norm = np.sqrt(np.maximum(t_sq, 1e-12))[:, None]
        cos = dots / np.maximum(d_norm * t_norm, 1e-12)
        return cos - p.magnitude_weight * np.abs(np.log(np.maximum(d_norm, 1e-12) / t_norm))


def _mvn(cov: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One draw per trial from N(0, cov), cov (T, n, n) positive semi-definite."""
    n = cov.shape[-1]
    jitter = 1e-12 * (np.trace(cov, axis1=1, axis2=2)[:, None, None] / n + 1e-30) * np.eye(n)
    chol = np.linalg.cholesky(cov + jitter)
    return np.einsum("tij,tj->ti", chol, rng.standard_normal(cov.shape[:2]))


def respond(scores: np.ndarray, target_col: np.ndarray, params: ObserverParams, unit: float, *, until_correct: bool,
            rng: np.random.Generator) -> dict:
    """Clicks, RTs and correctness from (T, n) scores; target_col: (T,) column of the target.

    Returns order (T, n) of figure columns by score, n_clicks (T,), click_times (T, n) cumulative
    seconds from onset (NaN past the last click), rt (T,), correct (T,).
    """
    t, n = scores.shape
    order = np.argsort(-scores, axis=1, kind="stable")
    ranked = np.take_along_axis(scores, order, axis=1)
    margin = np.diff(-ranked, axis=1)  # best remaining minus next
    margin = np.concatenate([margin, np.full((t, 1), 10 * unit)], axis=1) / unit  # the last one left is sure
    drift = params.drift_floor + params.drift_scale * margin
    decision = rng.wald(params.boundary / drift, (params.boundary / params.diffusion) ** 2)
    times = params.non_decision_s + np.cumsum(decision, axis=1)
    rank = np.argmax(order == target_col[:, None], axis=1)
    n_clicks = rank + 1 if until_correct else np.ones(t, int)
    click_times = np.where(np.arange(n)[None, :] < n_clicks[:, None], times, np.nan)
    rt = times[np.arange(t), rank] if until_correct else times[:, 0]
    return {"order": order, "n_clicks": n_clicks, "click_times": click_times, "rt": rt, "correct": rank == 0}
