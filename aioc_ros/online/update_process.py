"""The one-LP w update as it runs in the node's update process (spawned, below the node in
priority)."""
from __future__ import annotations

import ctypes
import hashlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Optional, Sequence

import numpy as np

from ..data.sequences import CameraSequence
from .demonstrations import node_demonstration


# Kept in the update process between fits (the process lives as long as the node): the
# demonstrations built for the last fit of a model (``key``), matched by content, so that the
# next fit of the same model builds only the new ones; and, for ``resume`` calls only, that
# fit's LP (``fit_lp(resume=)``), which the next ``resume`` call continues. The node's
# scheduled fits do not resume (online/schedule.py: each is a function of its demonstrations
# alone), so the LP state only serves callers that ask for it (benchmarks). Lost with the
# process: the demonstrations are then built again, with the same result.
_LIVE: dict = {'key': None, 'state': None, 'demos': {}, 'updates': 0}
# What the node's fits price per round (with its lp_max_iter rounds): the work of a fit stays
# bounded however many demonstrations the set holds (benchmarks/bench_online_update.py).
NODE_PRICE_LIMIT = 32


def fit_lp_job(sequences: Sequence[CameraSequence], learner_options: dict, window: int,
               bound: float, max_iter: int, *, resume: bool = False,
               price_limit: Optional[int] = None, certify_every: int = 1,
               time_limit: Optional[float] = None, details: bool = False,
               stabilised: Optional[bool] = None) -> tuple:
    """One one-LP fit of the camera learner (run in the update process):
    ``(w, rounds, objective, |g|)``, and a dict of what it did as a fifth entry when
    ``details``.

    ``resume``: continue from the previous ``resume`` call's LP when the learner options and
    window are the same (sequences are matched by content; new ones join, missing ones leave);
    otherwise start cold. The other arguments are :func:`resumed_fit`'s.

    ``stabilised``: the fit's stabilised default (box step and smoothing, ``fit_lp``), or
    plain column generation (``fit_lp(stabilisation=None, smoothing=0)``); by default
    stabilised when resumed, plain otherwise. Selection's validation fits are plain: a changed
    fit could change what selection chooses, which was not checked on the operators. The
    node's scheduled fits pass ``stabilised=True`` without resuming.
    """
    key = ('camera', repr(sorted(learner_options.items())), int(window))
    plain = {} if (resume if stabilised is None else stabilised) else dict(
        stabilisation=None, smoothing=0.0)
    return resumed_fit(key, [_digest(s) for s in sequences],
                       lambda i: node_demonstration(sequences[i], learner_options, window),
                       bound, max_iter, resume=resume, price_limit=price_limit,
                       certify_every=certify_every, time_limit=time_limit, details=details,
                       **plain)


def resumed_fit(key, ids: Sequence, build: Callable[[int], object], bound: float,
                max_iter: int, *, resume: bool = False, price_limit: Optional[int] = None,
                certify_every: int = 1, time_limit: Optional[float] = None,
                details: bool = False, **fit_options) -> tuple:
    """The one-LP update of any learner (run in the update process), resumed and bounded.

    ``key`` names the model (a learner's embodiment and window, a task object): a
    ``resume`` call with the key of the previous ``resume`` call continues its LP
    (``fit_lp(resume=)``); any other call starts cold. Every call with the key of the
    previous one reuses its built demonstrations (equal ids), resumed or not: a cold fit ends
    where it would have ended with freshly built ones. ``ids`` name the demonstrations (equal ids: the same
    demonstration, kept with its part of the LP; new ones join, missing ones leave);
    ``build(i)`` makes the i-th demonstration when it is new. ``price_limit``: tasks priced
    per round (``fit_lp``); with ``max_iter`` it bounds the pricing work of an update
    whatever the number of demonstrations; ``time_limit`` (seconds, before certifying)
    bounds the LP re-solves too. ``certify_every``: price every task at the returned w (the
    certified gap) on every k-th resumed update, and always when starting cold.
    The details: ``gap`` (certified bound on F(w) - min F over the box, NaN when not
    certified), ``lower``/``upper`` (on min F / F(w)), ``resumed``, ``joined``, ``left``,
    ``priced`` (best-response pairs), ``lp_time``, ``fit_time`` (seconds), ``converged``.
    ``fit_options`` go to ``fit_lp`` as they are.
    """
    from ..core.learn_lp import fit_lp
    ids = list(ids)
    same = _LIVE['key'] == key
    cache = _LIVE['demos'] if same else {}
    demos = [cache.get(g) or build(i) for i, g in enumerate(ids)]
    previous = _LIVE['state'] if resume and same else None
    joined = sum(g not in cache for g in ids)
    left = len(set(cache) - set(ids))
    certify = previous is None or _LIVE['updates'] % max(1, int(certify_every)) == 0
    # (until this fit has finished: a fit abandoned half-way leaves nothing to continue)
    _LIVE.update(key=None, state=None, demos={})
    # One pricing thread: the update's process shares the machine with the node's control
    # (and one thread prices in a fixed order: the same w whatever the machine's load).
    res = fit_lp(demos, bound=bound, max_iter=max_iter, resume=previous,
                 price_limit=price_limit, certify=certify, time_limit=time_limit,
                 **{'workers': 1, **fit_options})
    _LIVE.update(key=key, state=res.lp_state if resume else None, demos=dict(zip(ids, demos)),
                 updates=(_LIVE['updates'] + 1 if previous is not None else 1) if resume else 0)
    out = (np.asarray(res.weights, float), int(res.iterations), float(res.objective),
           float(res.gradient_norm))
    if not details:
        return out
    h = res.history
    lower, upper = (float(b) for b in h['bounds'])
    return out + ({'gap': float(res.gap), 'lower': lower, 'upper': upper,
                   'resumed': previous is not None, 'joined': joined, 'left': left,
                   'priced': int(h['priced'].sum() + h.get('certify_priced', [0])[0]),
                   'lp_time': float(h['lp_time'].sum()), 'fit_time': float(res.fit_time),
                   'converged': bool(res.converged)},)


def _digest(seq: CameraSequence) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for a in (seq.game_state, seq.pan_deg):
        h.update(np.ascontiguousarray(a, float).tobytes())
    h.update(repr((seq.rate_hz, seq.name)).encode())
    return h.digest()


def task_fit_job(task, sequences: Sequence, bound: float, max_iter: int,
                 warm_token: Optional[str] = None, keys: Optional[Sequence] = None, *,
                 resume: Optional[bool] = None, price_limit: Optional[int] = None,
                 certify_every: int = 1, time_limit: Optional[float] = None,
                 details: bool = False) -> tuple:
    """One one-LP fit of a task's learner (run in the update process):
    ``(w, rounds, objective, |g|)`` (and the details, as :func:`resumed_fit`).

    With a ``warm_token`` (the learner's name for its task object) and ``keys`` (one per
    sequence, equal for the same sequence) the demonstrations built for the previous fit of
    the same token are reused, and with ``resume`` (by default: when both are given) its LP
    is continued (:func:`resumed_fit`); without, it fits cold from new demonstrations.
    """
    cached = warm_token is not None and keys is not None
    resume = cached if resume is None else bool(resume) and cached
    # (without keys: an id of this call only, so that nothing of another fit is taken)
    ids = list(keys) if cached else [(id(sequences), i) for i in range(len(sequences))]
    key = ('task', warm_token) if cached else ('task', object())
    return resumed_fit(key, ids, lambda i: task.demonstration(sequences[i]),
                       bound, max_iter, resume=resume, price_limit=price_limit,
                       certify_every=certify_every, time_limit=time_limit, details=details)


class UpdateAbandoned(RuntimeError):
    """The learner was closed (the node shuts down) during an update: w is kept as it was."""


class UpdateProcessClient:
    """The one update process of a learner (the camera's and the task-generic one): started on
    first use, stopped by :meth:`close`; jobs run there through :meth:`_in_process`."""

    def _init_update_process(self) -> None:
        # (executor, future of its process's pid) of the updates, made on first use; made and
        # stopped under _pool_lock, so that close() never misses one being started.
        self._pool = None
        self._pool_lock = threading.Lock()
        self._closed = threading.Event()

    def close(self) -> None:
        """Stop the process of the one-LP updates; an update in progress is abandoned (raises
        :class:`UpdateAbandoned`) and no new one starts."""
        self._closed.set()
        self._stop_pool()

    def update_process_pid(self) -> Optional[int]:
        """The pid of the one-LP updates' process; None before the first such update."""
        pool = self._pool
        return None if pool is None else pool[1].result()

    def _executor(self) -> ProcessPoolExecutor:
        with self._pool_lock:
            if self._closed.is_set():
                raise UpdateAbandoned('the learner is closed; w kept')
            if self._pool is None:
                # A process of its own: in a thread, the fit's Python work would hold the GIL
                # against the planner (p99 command latency 85 ms instead of under 50). 'spawn',
                # because forking a process that runs DDS threads is not safe. Its pid, so
                # that close() can stop an update in progress. It ends with the node however
                # the node ends (update_process_init).
                executor = ProcessPoolExecutor(
                    1, mp_context=multiprocessing.get_context('spawn'),
                    initializer=update_process_init, initargs=(os.getpid(),))
                self._pool = (executor, executor.submit(os.getpid))
            return self._pool[0]

    def _stop_pool(self) -> None:
        with self._pool_lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            executor, pid = pool
            try:
                # (A process still starting is waited for: it would run the next job queued.)
                os.kill(pid.result(timeout=60), signal.SIGTERM)
            except Exception:       # already gone, or it never started
                pass
            # Then wait for the executor's manager thread (quick: the process is gone). Left
            # running, it races Python 3.11's exit hook, which then writes to the wake-up pipe
            # the thread has just closed ('OSError: Bad file descriptor' at exit).
            executor.shutdown(wait=True, cancel_futures=True)

    def _in_process(self, fn, *args):
        """``fn(*args)`` in the update process (started on first use)."""
        try:
            return self._executor().submit(fn, *args).result()
        except (BrokenProcessPool, RuntimeError) as e:   # (submit after shutdown: RuntimeError)
            if self._closed.is_set():
                raise UpdateAbandoned('the learner was closed during an update; w kept') from None
            if not isinstance(e, BrokenProcessPool):
                raise
            # The process died (killed, out of memory): the next update starts a new one.
            self._stop_pool()
            raise RuntimeError('the w-update process died; w kept') from None


PR_SET_PDEATHSIG = 1            # <linux/prctl.h>
PARENT_POLL_S = 0.5


def update_process_init(parent_pid: int) -> None:
    """Initializer of the update process. ``parent_pid``: the node's pid, as the node saw it."""
    # The update process shares the node's process group: Ctrl-C is the node's to handle.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
    # Below the node in priority: on a busy machine a plan is due every tick, an update is not.
    try:
        os.nice(10)
    except OSError:
        pass


def die_with_parent(parent_pid: int) -> None:
    """End this process when the node ends, however it ends (a SIGKILL runs no clean-up).

    On Linux the kernel sends SIGKILL when the parent goes (PR_SET_PDEATHSIG; strictly, when the
    parent *thread* that started this process ends: the learner starts it from its learning
    thread, which lives as long as the node). A watchdog thread exits when the parent changes:
    the portable fallback, and it covers a parent that died before prctl took effect.
    """
    if sys.platform.startswith('linux'):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:       # already an orphan
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name='aioc-parent-watch',
                     daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)                          # no clean-up: the node that wanted the result is gone
