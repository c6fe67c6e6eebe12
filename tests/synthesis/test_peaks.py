"""synthesis.peaks finds the peaks scipy.signal.find_peaks finds, index for index (its reason to
exist is scipy.signal's import time, not other peaks)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import find_peaks as scipy_peaks

from synthesis.peaks import find_peaks

pytestmark = pytest.mark.quick


@settings(max_examples=300, deadline=None)
@given(st.lists(st.integers(0, 6), min_size=0, max_size=80), st.floats(1, 12), st.floats(0, 4))
def test_flat_topped_and_tied_signals_give_scipys_peaks(values, distance, prominence):
    x = np.array(values, dtype=float)  # few levels: plateaus and equal peaks everywhere
    want, _ = scipy_peaks(x, distance=distance, prominence=prominence)
    np.testing.assert_array_equal(find_peaks(x, distance=distance, prominence=prominence), want)


@pytest.mark.parametrize("seed", range(20))
def test_gait_like_signals_give_scipys_peaks(seed):
    rng = np.random.default_rng(seed)
    t = np.arange(rng.integers(50, 700))
    x = np.sin(2 * np.pi * t / rng.uniform(20, 40)) + 0.3 * rng.standard_normal(len(t))
    for distance, prominence in ((15, 0.3 * np.ptp(x)), (1, None), (None, 0.5), (3.5, 0.0)):
        want, _ = scipy_peaks(x, distance=distance, prominence=prominence)
        np.testing.assert_array_equal(find_peaks(x, distance=distance, prominence=prominence), want)


def test_a_distance_below_one_is_refused_as_scipy_refuses_it():
    with pytest.raises(ValueError, match="distance"):
        find_peaks(np.array([0.0, 1.0, 0.0, 1.0, 0.0]), distance=0.5)


def _prominences_in_numpy(x, peaks):
    out = np.empty(len(peaks))
    for k, p in enumerate(peaks):
        higher_left, higher_right = np.flatnonzero(x[:p] > x[p]), np.flatnonzero(x[p + 1:] > x[p])
        lo = higher_left[-1] + 1 if len(higher_left) else 0
        hi = p + 1 + higher_right[0] if len(higher_right) else len(x)
        out[k] = x[p] - max(x[lo:p + 1].min(), x[p:hi].min())
    return out


def test_the_compiled_prominences_are_the_numpy_rules_gaps_in_the_signal_too():
    # the rule as it was written in numpy before it was compiled, NaN samples (a gap) as it took them
    from synthesis.peaks import _prominences

    rng = np.random.default_rng(0)
    for trial in range(500):
        x = rng.normal(size=rng.integers(5, 60)).round(1)
        if trial % 2:
            x[rng.integers(0, len(x), 2)] = np.nan
        peaks = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1
        np.testing.assert_array_equal(_prominences(x, peaks), _prominences_in_numpy(x, peaks))
