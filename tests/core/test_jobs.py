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
