"""Work spread over cores, or over a cluster: joblib's engines, chosen by the caller.

On one machine the caller computes one batch and loky's worker processes (joblib's engine) the
others, one process fewer than the workers asked for; in a ``joblib.parallel_config(backend="dask")``
block (a ``dask.distributed.Client`` made first) the other batches go through joblib's Parallel to a
Dask cluster's workers (docs/fast-builds.md). Each job is a pure function of its item and the shared
arguments, and the results come back in the items' order, so the outcome is the same on one core,
on several, or on a cluster.
"""
from __future__ import annotations

import contextlib
import itertools
import pickle
from collections.abc import Callable, Sequence
from typing import Any

_warming: list = []  # the warm-up jobs under way (futures)


def one_blas_thread():
    """A block in which BLAS computes on one thread: a matrix product on one thread and on two can
    differ in the last bit (summed in another order), so every job and the work around it computes
    on one, in the main process as in a worker, and a set is the same on one core and on many. On
    two cores a second BLAS thread gained no time (tests/conftest.py)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def warm_up(n_jobs: int | None, *modules: str) -> None:
    """Start the worker processes now and have each import `modules`, while this process reads its
    inputs: a worker's start (Python, numpy, scipy, numba's kernels) takes about a second, otherwise
    spent at the first job. Nothing is started where n_jobs means one worker, on a cluster (its
    workers are running), or where a warm-up is under way."""
    workers = effective_jobs(n_jobs)
    if workers == 1 or _warming or not _on_this_machine():
        return
    pool = _processes(workers)
    _warming.extend(pool.submit(_import, modules) for _ in range(workers - 1))


def _on_this_machine() -> bool:
    """Whether joblib's engine here is loky's processes (no ``parallel_config`` naming another)."""
    from joblib.parallel import get_active_backend
    return type(get_active_backend()[0]).__name__ == "LokyBackend"


def _processes(workers: int):
    """loky's reusable pool of one process fewer than `workers`, the caller being one of them
    (joblib's Parallel would start as many as the workers: one started for nothing costs a second of
    a core, its imports, while the caller reads its inputs)."""
    from joblib.externals.loky import get_reusable_executor
    return get_reusable_executor(max_workers=workers - 1)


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
    while _warming:
        with contextlib.suppress(Exception):  # a warm-up that failed leaves the jobs to say why
            _warming.pop().result()
    batches = _deal(items, min(workers, len(items)), cost or (lambda _: 1.0))
    # the caller computes the first batch itself while the workers compute the others: it would
    # only wait on them, and its batch is neither sent nor sent back. The shared arguments are
    # pickled here, before it starts: the batches are sent from a thread of the engine's own, which
    # would otherwise pickle them while the caller's batch fills their caches ("dictionary changed
    # size during iteration"); pickled once, not once for every batch
    import cloudpickle  # joblib's (its dependency): what it would have pickled them with
    sent = cloudpickle.dumps(shared)
    sent_batches = [[items[i] for i in b] for b in batches[1:]]
    if _on_this_machine():
        pool = _processes(workers)
        futures = [pool.submit(_run_sent_batch, func, batch, sent) for batch in sent_batches]
        results = (f.result() for f in futures)
    else:
        from joblib import Parallel, delayed
        results = Parallel(n_jobs=n_jobs, return_as="generator")(
            delayed(_run_sent_batch)(func, batch, sent) for batch in sent_batches)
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
