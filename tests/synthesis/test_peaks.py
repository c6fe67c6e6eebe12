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
