"""Both sides' best responses at once, on two threads.

Every iteration of the double oracle computes the adversary's best response to the learner's
mixture and the learner's to the adversary's. The two are independent (each reads the strategy
sets, neither changes them) and their compiled passes release the GIL, so on a machine with a
free core they can run side by side. On the camera game (376 steps x 305 states x 5 actions a
side) a pair of passes took 3.3-3.8 ms one after the other and 2.0-2.1 ms on two threads.
On small games (a 9x9 grid: 17 x 81 x 5, passes of 50 us) handing work to a thread costs
more than it saves, so ``'auto'`` threads only large games, and only where the process may
use two threads: two cores in its affinity mask and no ``OMP_NUM_THREADS`` below 2 (joblib's
workers and dask's get it set to their share of the cores, so parallel sweeps are not
oversubscribed).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Union

# Below this many state-action-steps on the smaller side, one thread: the hand-over (about
# 20-50 us) would cost more than the overlap gains. The camera has 573k, a 15x15 grid 33k.
PARALLEL_MIN_WORK = 100_000

_pools: dict = {}


def available_cores() -> int:
    """Threads this process may use: the cores of its affinity mask (not the machine's
    count), at most ``OMP_NUM_THREADS`` where that is set to a number."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:                     # not Linux
        cores = os.cpu_count() or 1
    limit = os.environ.get('OMP_NUM_THREADS', '').strip()
    return min(cores, int(limit)) if limit.isdigit() and int(limit) > 0 else cores


def worth_a_thread(work: int) -> bool:
    """Whether passes of ``work`` state-action-steps are worth a second thread here: at least
    ``PARALLEL_MIN_WORK`` and :func:`available_cores` at least 2."""
    return work >= PARALLEL_MIN_WORK and available_cores() >= 2


def pass_work(demonstrator, learner) -> int:
    """State-action-steps of the smaller side's backward pass (the unit of the threshold)."""
    return demonstrator.horizon * min(demonstrator.n_states * demonstrator.n_actions,
                                      learner.n_states * learner.n_actions)


def response_threads(threads: Union[str, int], work: int) -> int:
    """Threads for a pair of best responses: 1 or 2.

    ``threads``: ``'auto'`` (2 when the smaller side's passes have at least
    ``PARALLEL_MIN_WORK`` state-action-steps and :func:`available_cores` is at least 2), 1 or 2.
    """
    if threads == 'auto':
        return 2 if worth_a_thread(work) else 1
    if threads in (1, 2) and not isinstance(threads, bool):
        return int(threads)
    raise ValueError(f"threads: expected 'auto', 1 or 2, got {threads!r}")


def _pool() -> ThreadPoolExecutor:
    # One worker per process, made on first use: a pool inherited through fork() has no
    # thread behind it and would hang, so pools are kept by process id.
    pid = os.getpid()
    pool = _pools.get(pid)
    if pool is None:
        pool = _pools[pid] = ThreadPoolExecutor(1, thread_name_prefix='aioc-response')
    return pool


def both(first: Callable, x, second: Callable, y, threads: int = 1) -> tuple:
    """``(first(x), second(y))``; with ``threads=2`` ``first`` runs on a worker thread while
    ``second`` runs here. Exceptions of either are raised here."""
    if threads == 1:
        return first(x), second(y)
    future = _pool().submit(first, x)
    try:
        b = second(y)
    finally:
        a = future.result()                    # waits even when second raised
    return a, b
