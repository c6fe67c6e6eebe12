"""Work spread over cores, or over a cluster: joblib's Parallel, its engine chosen by the caller.

On one machine joblib runs the jobs in loky's worker processes; in a
``joblib.parallel_config(backend="dask")`` block (a ``dask.distributed.Client`` made first) the same
jobs go to a Dask cluster's workers (docs/fast-builds.md). Each job is a pure function of its item
and the shared arguments, and the results come back in the items' order, so the outcome is the same
on one core, on several, or on a cluster.
"""
from __future__ import annotations

import contextlib
import itertools
import pickle
from collections.abc import Callable, Sequence
from typing import Any

_warming: list = []  # the warm-up jobs under way (a dropped generator would cancel them)


def one_blas_thread():
    """A block in which BLAS computes on one thread: a matrix product on one thread and on two can
    differ in the last bit (summed in another order), so every job and the work around it computes
    on one, in the main process as in a worker, and a set is the same on one core and on many. On
    two cores a second BLAS thread gained no time (tests/conftest.py)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def warm_up(n_jobs: int | None, *modules: str) -> None:
    """Start the workers now and have each import `modules`, while this process reads its inputs:
    a worker's start (Python, numpy, scipy, numba's kernels) takes about a second, otherwise spent
    at the first job. Nothing is started where n_jobs means one worker, or where a warm-up is under way."""
    workers = effective_jobs(n_jobs)
    if workers == 1 or _warming:
        return
    from joblib import Parallel, delayed
    _warming.append(Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
        delayed(_import)(modules) for _ in range(workers)))


def _import(modules: tuple[str, ...]) -> None:
    import importlib
    for name in modules:
        importlib.import_module(name)


# samples of fewer takes are fitted and built on one worker unless a command is told otherwise
# (--jobs): the demo's 26 walkers build no faster on two, whose start and the space sent to each
# cost what they save (BENCHMARKS.md, "fast builds")
PARALLEL_FROM = 60


def jobs_for(takes: int, asked: int | None) -> int:
    """The workers a command works on: `asked`, or every core (-1) for PARALLEL_FROM takes or more, else 1."""
    if asked is not None:
        return asked
    return -1 if takes >= PARALLEL_FROM else 1


def effective_jobs(n_jobs: int | None) -> int:
    """How many workers n_jobs means here (joblib's rule: None is the surrounding
    ``parallel_config``'s, else 1; -1 is every core)."""
    from joblib import effective_n_jobs
    return effective_n_jobs(n_jobs)


def map_jobs(func: Callable, items: Sequence, *shared: Any, n_jobs: int | None = None,
             cost: Callable[[Any], float] | None = None, done: Callable[[int], Any] | None = None) -> list:
    """[func(item, *shared) for item in items], spread over n_jobs workers.

    n_jobs : int or None, default=None
        joblib's: None is 1 unless a ``joblib.parallel_config`` around the call says otherwise; -1
        every core.
    cost : callable or None, default=None
        An item's relative cost (a target walker's nine levels against a distractor's one): the items
        are dealt into one batch per worker with about equal cost, so `shared` (a fitted space, tens of
        MB) is sent once per worker, not once per item.
    done : callable or None, default=None
        Told how many more items are done, as they are (a progress bar's ``update``): item by item on
        one worker, batch by batch on several.
    """
    items = list(items)
    workers = effective_jobs(n_jobs) if len(items) > 1 else 1
    if workers == 1:
        return _run_batch(func, items, shared, done)
    from joblib import Parallel, delayed
    while _warming:
        with contextlib.suppress(Exception):  # a warm-up that failed leaves the jobs to say why
            list(_warming.pop())
    batches = _deal(items, min(workers, len(items)), cost or (lambda _: 1.0))
    # the caller computes the first batch itself while the workers compute the others: it would
    # only wait on them, and its batch is neither sent nor sent back. The shared arguments are
    # pickled here, before it starts: joblib sends the batches from a thread of its own, and would
    # otherwise pickle them while the caller's batch fills their caches ("dictionary changed size
    # during iteration"); pickled once, not once for every batch
    import cloudpickle  # joblib's (its dependency): what it would have pickled them with
    sent = cloudpickle.dumps(shared)
    results = Parallel(n_jobs=n_jobs, return_as="generator")(
        delayed(_run_sent_batch)(func, [items[i] for i in b], sent) for b in batches[1:])
    out: list = [None] * len(items)
    own = _run_batch(func, [items[i] for i in batches[0]], shared, done)
    for batch, values in zip(batches, itertools.chain([own], results)):
        for i, value in zip(batch, values):
            out[i] = value
        if done and batch is not batches[0]:
            done(len(batch))
    return out


def _run_sent_batch(func: Callable, items: list, sent: bytes) -> list:
    return _run_batch(func, items, pickle.loads(sent))


def _run_batch(func: Callable, items: list, shared: tuple, done: Callable[[int], Any] | None = None) -> list:
    out = []
    with one_blas_thread():
        for item in items:
            out.append(func(item, *shared))
            if done:
                done(1)
    return out


def _deal(items: list, n: int, cost: Callable[[Any], float]) -> list[list[int]]:
    """Item indices in n batches of about equal cost: the dearest first, each to the cheapest batch."""
    batches: list[list[int]] = [[] for _ in range(n)]
    load = [0.0] * n
    for i in sorted(range(len(items)), key=lambda i: -cost(items[i])):
        k = load.index(min(load))
        batches[k].append(i)
        load[k] += cost(items[i])
    return [sorted(b) for b in batches if b]
