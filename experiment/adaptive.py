"""The adaptive design's level chooser: each participant's next exaggeration level m, chosen where it
says most about where their reaction time is lowest (issue 47).

Model (one participant): ln RT = beta . x(m, k) + e, e ~ N(0, sigma^2), x = [1, u, u^2, u^3, u^4, k / 100]
with u = m / 4 and k the trial's place among the main trials (practice: the last term). The posterior
is the conjugate Normal-Inverse-Gamma one, exact: beta | sigma^2 ~ N(mean, sigma^2 P^-1), sigma^2 ~
IG(a, b). The lowest point's posterior is the argmin over [-4, 4] of the quartic in each of `draws`
draws of (beta, sigma^2); its summary (median, 95 % interval, the share of draws at an edge) is what
each trial records.

Next level (after a burn-in on the fixed levels, and with a share of trials kept on them): the
candidate expected to shrink the posterior variance of the lowest point most, found on the draws
themselves (no linearisation): HYPOTHESES of the draws are each taken in turn as the truth, with an
outcome at each of the four quartile means Z of its noise; each such outcome reweights every draw by
its likelihood, and the reweighted variance of the draws' lowest points, averaged over the outcomes, is
the variance expected after a trial at that candidate (importance reweighting of the posterior sample,
as in Myung, Cavagnaro & Pitt 2013's design optimisation). The shrink is rounded to six digits of the
range over candidates before ranking, so this module and the online page's adaptive.js, whose exp, log
and cosine may differ in the last bit, rank alike; one of the `pick_among` best is drawn at random, and
no level is chosen more than `max_run` trials running.

Every random number comes from mulberry32 (a counter-based 32-bit generator, exact in integer
arithmetic in Python and in JavaScript) seeded by the session's 32-bit seed and the trial's place,
so the same history and seed give the same level in run_session, after a resume, and on the page
(tests/experiment/adaptive_vectors.json, checked by both).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

ALGORITHM = "lowest-point variance by reweighted posterior draws (gait_exaggeration experiment.adaptive)"
VERSION = 1
# the prior (per trial, on ln RT): a mean RT of 2 s, each quartic coefficient about +-0.4 ln units
# on u = m / 4, sigma about 0.4
PRIOR_MEAN = (math.log(2.0), 0.0, 0.0, 0.0, 0.0, 0.0)
PRIOR_PRECISION = (0.01, 0.5, 0.5, 0.5, 0.5, 1.0)
PRIOR_A, PRIOR_B = 2.0, 0.18
HYPOTHESES = 4  # draws taken as the truth for the expected shrink
Z = (-1.2711, -0.3246, 0.3246, 1.2711)  # the means of a normal's quartiles: an even four-point quadrature
GRID_STEPS = 160  # the lowest point searched on u = -1..1 in this many steps, then by Newton's method
_GOLDEN = 0x9E3779B9  # the trial's place, spread over the 32-bit seeds
_MULBERRY = 0x6D2B79F5
_MASK = 0xFFFFFFFF


@dataclass(frozen=True)
class AdaptiveSettings:
    """What the chooser is asked to do; each a protocol setting with its default.

    levels : tuple of float, default=-4..4 in 0.25 steps
        The candidate levels (each a pre-built stimulus).
    fixed_levels : tuple of float, default=the paper's nine
        The levels of the burn-in and of the fixed share.
    burn_in : int, default=9
        The first main trials, one at each fixed level (shuffled; repeated when longer).
    fixed_share : float, default=0.25
        The share of the later trials kept on the fixed levels, in turn.
    pick_among : int, default=3
        The chosen level is drawn from this many best candidates.
    max_run : int, default=2
        No level is chosen for more trials running.
    draws : int, default=256
        Posterior draws (the lowest point's summary and the criterion).
    """

    levels: tuple[float, ...] = tuple(-4.0 + 0.25 * i for i in range(33))
    fixed_levels: tuple[float, ...] = (-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0)
    burn_in: int = 9
    fixed_share: float = 0.25
    pick_among: int = 3
    max_run: int = 2
    draws: int = 256

    def as_dict(self) -> dict:
        """The settings as the sidecar and the page's study.json carry them."""
        d = asdict(self)
        d["levels"], d["fixed_levels"] = list(self.levels), list(self.fixed_levels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "AdaptiveSettings":
        """The settings as_dict() gave (a sidecar's, study.json's)."""
        return cls(**{**d, "levels": tuple(float(m) for m in d["levels"]),
                      "fixed_levels": tuple(float(m) for m in d["fixed_levels"])})


@dataclass(frozen=True)
class Choice:
    """The level of one main trial and the posterior that chose it.

    k: the trial's place among the main trials (0-based); m: the level; rule: 'burn_in', 'fixed' or
    'adaptive'; lowest_median, lowest_lo, lowest_hi: the posterior median and 95 % interval of the
    lowest point (m) before this trial; lowest_at_edge: the share of draws lowest at -4 or 4;
    criterion: the chosen level's expected shrink of the lowest point's variance (m^2; 0 off the
    adaptive rule).
    """

    k: int
    m: float
    rule: str
    lowest_median: float
    lowest_lo: float
    lowest_hi: float
    lowest_at_edge: float
    criterion: float


def uniforms(state: int, count: int) -> np.ndarray:
    """(count,) mulberry32's outputs in [0, 1) from the 32-bit `state`, as the JavaScript
    original computes them (every step is modulo 2^32)."""
    with np.errstate(over="ignore"):
        a = (np.uint32(state & _MASK) + np.arange(1, count + 1, dtype=np.uint32) * np.uint32(_MULBERRY))
        t = (a ^ (a >> np.uint32(15))) * (a | np.uint32(1))
        t = (t + (t ^ (t >> np.uint32(7))) * (t | np.uint32(61))) ^ t
    return (t ^ (t >> np.uint32(14))).astype(np.float64) / 4294967296.0


def trial_state(seed: int, k: int) -> int:
    """The generator's 32-bit state for main trial k (k = -1: the session's fixed orders)."""
    return (seed + (k + 1) * _GOLDEN) & _MASK


def features(m: float, k: int) -> list[float]:
    """x(m, k) of the model (module docstring)."""
    u = m / 4.0
    u2 = u * u
    u3 = u2 * u
    return [1.0, u, u2, u3, u3 * u, k / 100.0]


def shuffled(values: Sequence[float], u: np.ndarray) -> list[float]:
    """`values` in the Fisher-Yates order that uniforms u (len(values) - 1,) give."""
    out = list(values)
    for n, i in enumerate(range(len(out) - 1, 0, -1)):
        j = int(u[n] * (i + 1))
        out[i], out[j] = out[j], out[i]
    return out


@dataclass(frozen=True)
class Posterior:
    """The Normal-Inverse-Gamma posterior: mean (6,), chol the lower Cholesky factor of the
    precision P (6 x 6, nested lists), a and b of sigma^2's inverse gamma, n the trials it holds."""

    mean: list[float]
    chol: list[list[float]]
    a: float
    b: float
    n: int


def posterior(history: Sequence[tuple[float, float | None]]) -> Posterior:
    """The posterior after the main trials `history`: (m, RT s) each in order, RT None (or not a
    positive number) for a trial with none, which keeps its place."""
    used = [(features(m, k), math.log(rt)) for k, (m, rt) in enumerate(history)
            if rt is not None and math.isfinite(rt) and rt > 0]
    x = np.array([f for f, _ in used]).reshape(-1, 6)
    y = np.array([v for _, v in used])
    # summed along the trials from the prior on, in order: an axis-0 sum adds row after row, as the page's loop
    p = np.add.reduce(np.concatenate([np.diag(PRIOR_PRECISION)[None], x[:, :, None] * x[:, None, :]]), axis=0)
    r = np.add.reduce(np.concatenate([(np.array(PRIOR_PRECISION) * np.array(PRIOR_MEAN))[None], x * y[:, None]]),
                      axis=0)
    prior_q = _dot([PRIOR_PRECISION[i] * PRIOR_MEAN[i] for i in range(6)], PRIOR_MEAN)
    yy, n = float(np.cumsum(np.concatenate([[0.0], y * y]))[-1]), len(used)
    p, r = p.tolist(), r.tolist()
    chol = _cholesky(p)
    mean = _back(chol, _forward(chol, r))
    b = PRIOR_B + 0.5 * (yy + prior_q - _dot(mean, r))
    return Posterior(mean, chol, PRIOR_A + 0.5 * n, max(b, 1e-9), n)


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    """a . b summed in order (Python 3.12's sum() compensates, the page's loop does not)."""
    out = 0.0
    for x, y in zip(a, b):
        out += x * y
    return out


def _cholesky(p: list[list[float]]) -> list[list[float]]:
    n = len(p)
    low = [[0.0] * n for _ in range(n)]
    for j in range(n):
        s = p[j][j]
        for k in range(j):
            s -= low[j][k] * low[j][k]
        low[j][j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = p[i][j]
            for k in range(j):
                s -= low[i][k] * low[j][k]
            low[i][j] = s / low[j][j]
    return low


def _forward(low: list[list[float]], v: Sequence[float]) -> list[float]:
    out = []
    for i in range(len(v)):
        s = v[i]
        for k in range(i):
            s -= low[i][k] * out[k]
        out.append(s / low[i][i])
    return out


def _back(low: list[list[float]], v: Sequence[float]) -> list[float]:
    n = len(v)
    out = [0.0] * n
    for i in range(n - 1, -1, -1):
        s = v[i]
        for k in range(i + 1, n):
            s -= low[k][i] * out[k]
        out[i] = s / low[i][i]
    return out


@dataclass(frozen=True)
class Draws:
    """Posterior draws: beta (S, 6), variance (S,) sigma^2, lowest (S,) each draw's lowest point u* on
    u = m / 4 in [-1, 1], edge (S,) whether it lies at -1 or 1."""

    beta: np.ndarray
    variance: np.ndarray
    lowest: np.ndarray
    edge: np.ndarray


def draw(post: Posterior, u: np.ndarray) -> Draws:
    """Draws of the posterior from uniforms u (8 S,): per draw four Box-Muller pairs, six normals
    for beta and one for sigma^2 (chi-square by Wilson-Hilferty's cube)."""
    u = u.reshape(-1, 4, 2)
    radius = np.sqrt(-2.0 * np.log(np.maximum(u[..., 0], 2.0 ** -32)))
    angle = 2.0 * math.pi * u[..., 1]
    z = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1).reshape(len(u), 8)
    dof = 2.0 * post.a
    c = 2.0 / (9.0 * dof)
    cube = np.maximum(1.0 - c + z[:, 6] * math.sqrt(c), 1e-3)
    chi = dof * (cube * cube * cube)
    variance = 2.0 * post.b / chi
    scale = np.sqrt(variance)
    low = post.chol
    v = np.zeros((len(u), 6))
    for i in range(5, -1, -1):  # L^T v = z, column by column as _back does
        s = z[:, i].copy()
        for k in range(i + 1, 6):
            s -= low[k][i] * v[:, k]
        v[:, i] = s / low[i][i]
    beta = np.asarray(post.mean)[None, :] + scale[:, None] * v
    lowest = lowest_points(beta[:, 1:5])
    return Draws(beta, variance, lowest, np.abs(lowest) >= 1.0 - 1e-12)


def lowest_points(c: np.ndarray) -> np.ndarray:
    """(S,) the lowest point u* in [-1, 1] of f(u) = c1 u + c2 u^2 + c3 u^3 + c4 u^4 for each row
    of c (S, 4): the grid's lowest, then three Newton steps within two steps of it."""
    c1, c2, c3, c4 = (c[:, i:i + 1] for i in range(4))
    grid = -1.0 + (2.0 / GRID_STEPS) * np.arange(GRID_STEPS + 1)[None, :]
    f = (((c4 * grid + c3) * grid + c2) * grid + c1) * grid
    at = grid[0, np.argmin(f, axis=1)]
    lo, hi = np.maximum(at - 2.0 / GRID_STEPS, -1.0), np.minimum(at + 2.0 / GRID_STEPS, 1.0)
    c1, c2, c3, c4 = c[:, 0], c[:, 1], c[:, 2], c[:, 3]
    for _ in range(3):
        d1 = ((4.0 * c4 * at + 3.0 * c3) * at + 2.0 * c2) * at + c1
        d2 = (12.0 * c4 * at + 6.0 * c3) * at + 2.0 * c2
        step = np.where(d2 > 0, d1 / np.where(d2 > 0, d2, 1.0), 0.0)
        at = np.minimum(np.maximum(at - step, lo), hi)
    return at


def shrink(d: Draws, candidates: Sequence[float], k: int) -> np.ndarray:
    """(C,) each candidate level's expected shrink of the lowest point's posterior variance (m^2) for a
    trial at main place k (the module docstring's rule). Its sums are numpy's (pairwise, BLAS), the
    page's in order: they differ in the last bits, which the ranking's rounding does not see."""
    m_low, sd = 4.0 * d.lowest, np.sqrt(d.variance)
    truth = np.arange(0, len(m_low), max(1, len(m_low) // HYPOTHESES))[:HYPOTHESES]
    x = np.array([features(m, k) for m in candidates])  # (C, 6)
    mu = x[:, None, 0] * d.beta[None, :, 0]
    for j in range(1, 6):
        mu = mu + x[:, None, j] * d.beta[None, :, j]  # (C, S) each draw's expected ln RT there
    y = (mu[:, truth, None] + sd[truth][None, :, None] * np.asarray(Z)[None, None, :]).reshape(len(x), -1, 1)
    r = (y - mu[:, None, :]) * (1.0 / sd)[None, None, :]  # (C, H, S)
    logw = -0.5 * r * r - np.log(sd)[None, None, :]
    w = np.exp(logw - logw.max(axis=2, keepdims=True))
    total = w.sum(axis=2)
    mean = (w @ m_low) / total
    after = (w @ (m_low * m_low)) / total - mean * mean  # (C, H) the reweighted variances
    return float(np.mean(m_low * m_low) - np.mean(m_low) ** 2) - after.mean(axis=1)


def choose(history: Sequence[tuple[float, float | None]], seed: int, settings: AdaptiveSettings) -> Choice:
    """The level of the next main trial (place len(history)) given the main trials so far and the
    session's 32-bit seed."""
    s, k = settings, len(history)
    post = posterior(history)
    u = uniforms(trial_state(seed, k), 8 * s.draws + 1)
    d = draw(post, u[:-1])
    m_low = np.sort(4.0 * d.lowest)
    mid = len(m_low) // 2
    median = float(m_low[mid]) if len(m_low) % 2 else float(0.5 * (m_low[mid - 1] + m_low[mid]))
    summary = (median, float(m_low[int(0.025 * len(m_low))]), float(m_low[math.ceil(0.975 * len(m_low)) - 1]),
               float(np.mean(d.edge)))
    rule, level = _fixed_rule(k, seed, s)
    if rule is not None:
        return Choice(k, level, rule, *summary, 0.0)
    crit = shrink(d, s.levels, k)
    best, worst = float(crit.max()), float(crit.min())
    score = np.floor((crit - worst) / (best - worst) * 1e6 + 0.5) if best > worst else np.zeros(len(crit))
    last = [m for m, _ in history[-s.max_run:]] if s.max_run else []
    banned = last[0] if len(last) == s.max_run and len(set(last)) == 1 else None
    order = sorted((i for i in range(len(s.levels)) if s.levels[i] != banned), key=lambda i: (-score[i], i))
    top = order[:s.pick_among]
    pick = top[int(u[-1] * len(top))]
    return Choice(k, float(s.levels[pick]), "adaptive", *summary, float(crit[pick]))


def _fixed_rule(k: int, seed: int, s: AdaptiveSettings) -> tuple[str | None, float]:
    """('burn_in' or 'fixed', the level) where main trial k is on a fixed level, else (None, 0)."""
    n = len(s.fixed_levels)
    orders = uniforms(trial_state(seed, -1), 2 * (n - 1))
    if k < s.burn_in:
        return "burn_in", shuffled(s.fixed_levels, orders[:n - 1])[k % n]
    j = k - s.burn_in
    slots = math.floor((j + 1) * s.fixed_share + 1e-9)
    if slots > math.floor(j * s.fixed_share + 1e-9):
        return "fixed", shuffled(s.fixed_levels, orders[n - 1:])[(slots - 1) % n]
    return None, 0.0
