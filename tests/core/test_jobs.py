"""core.jobs: results in the items' order, the caller taking a share of the work."""
import os

import pytest

from core.jobs import map_jobs


def _where(item: int, offset: int) -> tuple[int, int]:
    return item + offset, os.getpid()


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_results_come_back_in_order_and_every_item_is_counted(n_jobs):
    told = []
    out = map_jobs(_where, range(9), 100, n_jobs=n_jobs, done=told.append)
    assert [v for v, _ in out] == list(range(100, 109))
    assert sum(told) == 9


def test_the_caller_computes_a_batch_while_a_worker_computes_the_rest():
    pids = {pid for _, pid in map_jobs(_where, range(8), 0, n_jobs=2)}
    assert os.getpid() in pids and len(pids) == 2


class _Entry:
    """An entry of the cache: pickled through Python code (cloudpickle's hooks), so joblib's thread
    lets the caller run between entries, as with a fitted space's parts."""


class _Cache:
    """A shared argument whose cache the work fills, as a fitted space's lazily computed parts are."""

    def __init__(self):
        self.filled = {k: _Entry() for k in range(100_000)}


def _fill(item: int, cache: _Cache) -> int:
    for k in range(100_000):
        cache.filled[(item, k)] = None
    return item


def test_the_shared_arguments_are_sent_as_they_were_before_the_callers_batch_changes_them():
    """The batches are sent from joblib's thread while the caller computes its own: a shared cache
    the caller's batch fills must not be pickled as it changes (a build once failed so, under load:
    "dictionary changed size during iteration")."""
    assert map_jobs(_fill, range(6), _Cache(), n_jobs=2) == list(range(6))
