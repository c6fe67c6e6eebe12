import numpy as np
import pytest

from synthesis.dtw import dtw_path


def brute_force(cost, limit):
    """Cheapest path by enumeration, with at most `limit` horizontal or vertical steps in a row."""
    n, m = cost.shape
    best = [np.inf]

    def walk(i, j, total, run, direction):
        if (i, j) == (n - 1, m - 1):
            best[0] = min(best[0], total)
            return
        for di, dj, d in ((1, 1, "d"), (1, 0, "v"), (0, 1, "h")):
            ni, nj = i + di, j + dj
            if ni >= n or nj >= m:
                continue
            r = 0 if d == "d" else (run + 1 if d == direction else 1)
            if limit is not None and r > limit:
                continue
            walk(ni, nj, total + cost[ni, nj], r, d)

    walk(0, 0, cost[0, 0], 0, "d")
    return best[0]


def runs(path):
    steps = np.diff(path, axis=0)
    kind = np.where((steps == [1, 1]).all(1), 0, np.where(steps[:, 0] == 1, 1, 2))
    longest, current, prev = 0, 0, -1
    for k in kind:
        current = current + 1 if (k == prev and k != 0) else (1 if k != 0 else 0)
        longest = max(longest, current)
        prev = k
    return longest


@pytest.mark.parametrize("limit", [1, 2, 3, None])
def test_matches_exhaustive_search(limit):
    rng = np.random.default_rng(limit or 0)
    for _ in range(60):
        n, m = rng.integers(1, 7, 2)
        cost = rng.random((n, m))
        expect = brute_force(cost, limit)
        if not np.isfinite(expect):
            with pytest.raises(ValueError, match="no path"):
                dtw_path(cost, limit)
            continue
        path, total = dtw_path(cost, limit)
        assert total == pytest.approx(expect, abs=1e-12)
        assert cost[path[:, 0], path[:, 1]].sum() == pytest.approx(total, abs=1e-12)
        assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (n - 1, m - 1)
        if limit is not None:
            assert runs(path) <= limit


def test_slope_limit_binds_on_a_large_matrix():
    rng = np.random.default_rng(5)
    cost = rng.random((120, 150))
    cost[:, :40] *= 0.01  # cheap to stall in the first columns
    free, free_total = dtw_path(cost, None)
    limited, limited_total = dtw_path(cost, 2)
    assert runs(free) > 2 and runs(limited) <= 2
    assert limited_total >= free_total


def test_unconstrained_path_equals_constrained_where_limit_does_not_bind():
    rng = np.random.default_rng(7)
    x = np.sin(np.linspace(0, 6, 200))
    y = np.sin(np.linspace(0, 6, 210) ** 1.02)
    cost = (x[:, None] - y[None, :]) ** 2 + 1e-3 * rng.random((200, 210))
    free, _ = dtw_path(cost, None)
    limit = max(runs(free), 1)
    limited, _ = dtw_path(cost, limit)
    np.testing.assert_array_equal(free, limited)


def test_bad_input():
    with pytest.raises(ValueError, match="finite"):
        dtw_path(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="2-D"):
        dtw_path(np.zeros(3))
    with pytest.raises(ValueError, match="at least 1"):
        dtw_path(np.zeros((3, 3)), 0)
