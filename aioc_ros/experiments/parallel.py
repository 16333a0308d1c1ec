"""A small backend layer: run independent jobs in parallel, locally or on a dask cluster.

Experiment code hands over a module-level function and a list of keyword dicts and gets the
results back in job order; which backend runs them is a command-line choice:

* ``joblib`` (default): local worker processes (loky), ``n_jobs`` of them.
* ``dask``: a ``dask.distributed`` cluster at ``scheduler`` (``tcp://host:8786``), or a
  ``LocalCluster`` of ``n_jobs`` single-threaded worker processes when no address is given.
* ``serial``: in this process (debugging, profiling).

Progress is shown with tqdm as jobs complete.
"""
from __future__ import annotations

from typing import Callable, Optional, Sequence

BACKENDS = ('joblib', 'dask', 'serial')


def _call(fn: Callable, kwargs: dict):
    return fn(**kwargs)


def run_jobs(fn: Callable, jobs: Sequence[dict], *, backend: str = 'joblib',
             n_jobs: Optional[int] = None, scheduler: Optional[str] = None,
             progress: bool = True, desc: str = 'runs') -> list:
    """``[fn(**kw) for kw in jobs]``, in parallel; results in job order.

    ``fn`` must be importable by the workers (a module-level function).
    """
    if backend not in BACKENDS:
        raise ValueError(f'backend: expected one of {BACKENDS}, got {backend!r}')
    if scheduler is not None and backend != 'dask':
        raise ValueError('scheduler: only meaningful with backend="dask"')
    jobs = list(jobs)
    from tqdm import tqdm
    bar = tqdm(total=len(jobs), desc=desc, unit='run', disable=not progress)
    try:
        if backend == 'serial' or not jobs:
            out = []
            for kw in jobs:
                out.append(fn(**kw))
                bar.update(1)
            return out
        if backend == 'joblib':
            from joblib import Parallel, delayed
            par = Parallel(n_jobs=n_jobs or -1, return_as='generator')
            out = []
            for r in par(delayed(fn)(**kw) for kw in jobs):
                out.append(r)
                bar.update(1)
            return out
        return _run_dask(fn, jobs, n_jobs, scheduler, bar)
    finally:
        bar.close()


def _run_dask(fn: Callable, jobs: list, n_jobs: Optional[int], scheduler: Optional[str], bar):
    from dask.distributed import Client, LocalCluster, as_completed
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        import os
        cluster = LocalCluster(n_workers=n_jobs or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        futures = [client.submit(_call, fn, kw, pure=False) for kw in jobs]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list = [None] * len(jobs)
        for fut in as_completed(futures):
            out[index[fut.key]] = fut.result()
            bar.update(1)
        return out
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
