"""The adaptive design's level chooser (issue 47): the shared vectors, in Python and on the page,
its generator and posterior against independent computations, and what it does on a simulated
participant."""
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from experiment.adaptive import (
    PRIOR_A,
    PRIOR_B,
    PRIOR_MEAN,
    PRIOR_PRECISION,
    VERSION,
    AdaptiveSettings,
    choose,
    posterior,
    uniforms,
)
from tests.experiment.make_adaptive_vectors import TRUTHS, session

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
VECTORS = json.loads((HERE / "adaptive_vectors.json").read_text())
SUMMARY = ("lowest_median", "lowest_lo", "lowest_hi", "lowest_at_edge", "criterion")


def settings_of(d: dict) -> AdaptiveSettings:
    return AdaptiveSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@pytest.mark.parametrize("case", VECTORS["cases"], ids=lambda c: c["case"])
def test_the_shared_vectors_in_python(case):
    assert VECTORS["algorithm_version"] == VERSION
    got = choose([tuple(h) for h in case["history"]], case["seed"], settings_of(case["settings"]))
    want = case["choice"]
    assert (got.k, got.rule, got.m) == (want["k"], want["rule"], want["m"])
    for key in SUMMARY:
        assert getattr(got, key) == pytest.approx(want[key], rel=1e-9, abs=1e-12), key


def test_the_shared_vectors_on_the_page():
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed (README's set-up installs it with npm)")
    done = subprocess.run([node, "--test", str(HERE / "adaptive.test.js")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert f"# pass {len(VECTORS['cases']) + 2}" in done.stdout


def _mulberry32(state: int, count: int) -> list[float]:
    """The generator as its JavaScript original writes it, step by step (Math.imul: the low 32 bits)."""
    imul = lambda a, b: (a * b) & 0xFFFFFFFF
    out, a = [], state
    for _ in range(count):
        a = (a + 0x6D2B79F5) & 0xFFFFFFFF
        t = imul(a ^ (a >> 15), 1 | a)
        t = ((t + imul(t ^ (t >> 7), 61 | t)) & 0xFFFFFFFF) ^ t
        out.append(((t ^ (t >> 14)) & 0xFFFFFFFF) / 4294967296)
    return out


@pytest.mark.parametrize("state", [0, 1, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 2718281828])
def test_the_generator_is_mulberry32(state):
    assert uniforms(state, 200).tolist() == _mulberry32(state, 200)


def test_the_posterior_is_the_conjugate_one():
    rng = np.random.default_rng(1)
    history = [(float(m), float(math.exp(rng.normal(0.5, 0.3)))) for m in rng.choice(np.arange(-4, 4.25, 0.25), 60)]
    history[7] = (history[7][0], None)  # a trial with no RT keeps its place
    post = posterior(history)
    used = [k for k, (_, rt) in enumerate(history) if rt is not None]
    u = np.array([history[k][0] for k in used]) / 4
    x = np.column_stack([np.ones_like(u), u, u ** 2, u ** 3, u ** 4, np.array(used) / 100])
    y = np.log([history[k][1] for k in used])
    lam0, mu0 = np.diag(PRIOR_PRECISION), np.array(PRIOR_MEAN)
    precision = lam0 + x.T @ x
    mean = np.linalg.solve(precision, lam0 @ mu0 + x.T @ y)
    np.testing.assert_allclose(post.mean, mean, rtol=1e-10, atol=1e-12)
    assert post.n == 59 and post.a == PRIOR_A + 59 / 2
    assert post.b == pytest.approx(PRIOR_B + 0.5 * (y @ y + mu0 @ lam0 @ mu0 - mean @ precision @ mean), rel=1e-9)
    low = np.array(post.chol)
    np.testing.assert_allclose(low @ low.T, precision, rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def inside_sessions():
    """Eight simulated sessions of 144 main trials with ln RT lowest at m = 0.8."""
    rng = np.random.default_rng(8)
    return [session(TRUTHS["inside"], seed, AdaptiveSettings(), 144, rng) for seed in range(8)]


def test_burn_in_fixed_share_and_runs(inside_sessions):
    s = AdaptiveSettings()
    for history in inside_sessions:
        levels = [m for m, _ in history]
        assert sorted(levels[:9]) == sorted(s.fixed_levels)
        rules = [choose(history[:k], 0, s).rule for k in range(9, 30)]
        assert rules.count("fixed") == 5  # one in four after the burn-in
        assert all(not (a == b == c) for a, b, c in zip(levels, levels[1:], levels[2:]))


def test_it_asks_where_the_lowest_point_is_told_apart(inside_sessions):
    """Against an even spread over the 33 levels, the chosen levels lie on the curve's flanks (where a
    trial moves the lowest point's estimate) more than at the lowest point itself."""
    picks = np.array([m for history in inside_sessions for m, _ in history[9:]])
    near = np.mean(np.abs(picks - 0.8) <= 0.5)
    flanks = np.mean(((picks >= -1.25) & (picks <= -0.25)) | ((picks >= 2.25) & (picks <= 3.25)))
    assert flanks > 1.1 * (10 / 33) and near < 0.75 * (4 / 33), (flanks, near)


def test_the_interval_narrows_and_holds_the_lowest_point(inside_sessions):
    s = AdaptiveSettings()
    widths, held = [], 0
    for seed, history in enumerate(inside_sessions):
        early, late = choose(history[:20], seed, s), choose(history, seed, s)
        widths.append((early.lowest_hi - early.lowest_lo, late.lowest_hi - late.lowest_lo))
        held += late.lowest_lo <= 0.8 <= late.lowest_hi
    assert all(b < a for a, b in widths) and held >= 6, (widths, held)


def test_a_resumed_session_chooses_as_it_would_have():
    s = AdaptiveSettings(draws=64)
    history = session(TRUTHS["edge"], 5, s, 30, np.random.default_rng(2))
    again = [choose(history[:k], 5, s).m for k in range(30)]
    assert again == [m for m, _ in history]
