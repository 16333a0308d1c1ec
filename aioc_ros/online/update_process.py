"""The one-LP w update as it runs in the node's update process (spawned, below the node in
priority)."""
from __future__ import annotations

import ctypes
import hashlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
import zipfile
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Optional, Sequence

import numpy as np

from ..tasks.camera.sequences import CameraSequence
from .demonstrations import node_demonstration
from .memory import run_released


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
               stabilised: Optional[bool] = None, checkpoint: Optional[str] = None) -> tuple:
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

    ``checkpoint``: a file where a cold fit saves its progress (:class:`FitCheckpoint`).
    """
    key = ('camera', repr(sorted(learner_options.items())), int(window))
    plain = {} if (resume if stabilised is None else stabilised) else dict(
        stabilisation=None, smoothing=0.0)
    return resumed_fit(key, [_digest(s) for s in sequences],
                       lambda i: node_demonstration(sequences[i], learner_options, window),
                       bound, max_iter, resume=resume, price_limit=price_limit,
                       certify_every=certify_every, time_limit=time_limit, details=details,
                       checkpoint=checkpoint, **plain)


def resumed_fit(key, ids: Sequence, build: Callable[[int], object], bound: float,
                max_iter: int, *, resume: bool = False, price_limit: Optional[int] = None,
                certify_every: int = 1, time_limit: Optional[float] = None,
                details: bool = False, checkpoint: Optional[str] = None,
                **fit_options) -> tuple:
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
    ``priced`` (best-response pairs), ``lp_time``, ``fit_time`` (seconds), ``converged``,
    ``restored`` (rounds taken over from a checkpoint, 0 when none).
    ``fit_options`` go to ``fit_lp`` as they are.

    ``checkpoint``: a file (next to the model file) where a cold fit saves its progress
    after its rounds; a cold fit with the same key, demonstrations and arguments continues
    from it with the rounds left (:class:`FitCheckpoint`). Not with ``resume``.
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
    options = dict(bound=bound, price_limit=price_limit, certify=certify,
                   time_limit=time_limit, **{'workers': 1, **fit_options})
    saved, restored = None, 0
    if checkpoint is not None:
        if resume:
            raise ValueError('checkpoint: for cold fits only (resume continues a live LP)')
        saved = FitCheckpoint(checkpoint, _fit_key(key, ids, max_iter, options), max_iter)
        done = saved.result()
        if done is not None:           # this very fit had finished before a kill
            _LIVE.update(key=key, state=None, demos=dict(zip(ids, demos)), updates=0)
            return done if details else done[:4]
        previous, restored = saved.restore(demos, options)
    res = fit_lp(demos, max_iter=max_iter - restored, resume=previous,
                 callback=saved, **options)
    _LIVE.update(key=key, state=res.lp_state if resume else None, demos=dict(zip(ids, demos)),
                 updates=(_LIVE['updates'] + 1 if previous is not None else 1) if resume else 0)
    h = res.history
    w, (lower, upper), gap = np.asarray(res.weights, float), (float(b) for b in h['bounds']), \
        float(res.gap)
    if restored:
        w, lower, upper = saved.best(w, lower, upper)
        gap = max(upper - lower, 0.0) if np.isfinite(lower) and np.isfinite(upper) else np.nan
    out = (w, restored + int(res.iterations), float(res.objective), float(res.gradient_norm))
    info = {'gap': gap, 'lower': lower, 'upper': upper,
            'resumed': previous is not None and not restored, 'joined': joined, 'left': left,
            'priced': int(h['priced'].sum() + h.get('certify_priced', [0])[0]),
            'lp_time': float(h['lp_time'].sum()), 'fit_time': float(res.fit_time),
            'converged': bool(res.converged), 'restored': restored}
    if saved is not None:
        saved.finish(out, info)
    return out + (info,) if details else out


CHECKPOINT_FORMAT = 'aioc_ros.fit-checkpoint/1'
# A checkpoint is written when the time since the last one is at least this many times what
# the last one took: at most a fifth of a fit's time goes to its checkpoints, however large
# its strategy sets (seconds decide only when progress is saved, never what a fit computes).
CHECKPOINT_SPACING = 4.0


def checkpoint_file(model_file: str) -> str:
    """Where the node's update saves the progress of its fit: next to the model file."""
    return os.fspath(model_file) + '.fit-checkpoint.npz'


def _fit_key(key, ids: Sequence, max_iter: int, options: dict) -> str:
    """What a checkpoint belongs to: the model, its demonstrations (their ids: content
    digests), the round budget and every option of the fit."""
    h = hashlib.blake2b(digest_size=20)
    h.update(repr((CHECKPOINT_FORMAT, key, int(max_iter),
                   sorted((k, repr(v)) for k, v in options.items()))).encode())
    for g in ids:
        h.update(g if isinstance(g, bytes) else repr(g).encode())
        h.update(b'|')
    return h.hexdigest()


class _Policies:
    """A saved policy stack, as ``fit_lp(warm_start=)`` reads a task's strategy sets."""

    def __init__(self, view: np.ndarray):
        self.view = view


class _SavedSets:
    """One task's saved strategies: what ``fit_lp(warm_start=)`` takes of a
    :class:`~aioc_ros.core.game.strategy_sets.StrategySets` (its processes and policies)."""

    def __init__(self, demo, adversary: np.ndarray, learner: np.ndarray):
        self.demonstrator, self.learner = demo.demonstrator, demo.learner
        self.adversary_policies, self.learner_policies = _Policies(adversary), _Policies(learner)

    @property
    def sizes(self) -> tuple:
        return len(self.learner_policies.view), len(self.adversary_policies.view)


class FitCheckpoint:
    """The progress of one cold one-LP fit in a file, so that a fit cut short by a kill
    continues where it was (``fit_lp(callback=self)`` saves it after its rounds).

    Saved, atomically (:func:`~aioc_ros.online.store.atomic_savez`): the fit's key
    (:func:`_fit_key`), the rounds done, each task's strategy sets (the LP's columns and
    rows: its adversary and learner policies) and the stabilisation's centre, box radius,
    certified bounds and pricing rotation; once the fit has finished, its result instead.
    A restart that makes the same fit takes the result, or rebuilds the LP from the saved
    policies and runs the rounds left. The resumed fit is not bit-for-bit the uninterrupted
    one: the LP is re-solved from a cold basis (another optimal vertex where it is
    degenerate), the smoothing's tail detection and the tasks' deletion memory start afresh.
    The restored centre and bounds are certificates of these demonstrations, so the resumed
    fit returns a w whose certified upper bound on F is at most the one saved. A file that
    does not read, or of another fit, is ignored (and overwritten by this fit's progress).
    """

    def __init__(self, path: str, key: str, max_iter: int):
        self.path, self.key, self.max_iter = os.fspath(path), key, int(max_iter)
        self.rounds = 0                  # rounds done (restored ones included)
        self.saves = 0
        self.saved_bounds = None         # (best lower, centre's upper, centre) restored
        self._last_end = time.perf_counter()
        self._last_cost = 0.0
        self._arrays = self._read()

    def _read(self) -> Optional[dict]:
        try:
            with np.load(self.path, allow_pickle=False) as z:
                if str(z['format']) != CHECKPOINT_FORMAT or str(z['key']) != self.key:
                    return None
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            return None           # none, or a foreign or torn file

    def result(self) -> Optional[tuple]:
        """``(w, rounds, objective, |g|, details)`` of this fit when it had finished."""
        a = self._arrays
        if a is None or not bool(a['done']):
            return None
        info = json.loads(str(a['info']))
        return (np.asarray(a['w'], float), int(a['rounds']), float(a['objective']),
                float(a['gradient_norm']), info)

    def restore(self, demos: Sequence, options: dict):
        """``(lp_state, rounds)`` to continue from: the saved strategy sets in a new LP with
        the saved stabilisation state; ``(None, 0)`` without a usable checkpoint."""
        from ..core.learn_lp import fit_lp
        a = self._arrays
        if a is None or int(a['n']) != len(demos) or not 0 < int(a['rounds']) < self.max_iter:
            return None, 0
        sets = [_SavedSets(d, a[f'adversary_{n}'], a[f'learner_{n}'])
                for n, d in enumerate(demos)]
        try:
            # A fit of no rounds builds the LP of the saved policies (fit_lp's warm start).
            state = fit_lp(demos, warm_start=sets, max_iter=0,
                           **{**options, 'certify': False}).lp_state
        except ValueError:               # policies of other processes: start cold
            return None, 0
        # The box where it was. Its bounds are not given to the LP state: the smoothing
        # keeps, per task, the rewards at the best bounds, which are not saved; the fit finds
        # its own, and :meth:`best` adds the saved ones to its result.
        state.center = np.asarray(a['center'], float).copy()
        state.radius, state.rotation = float(a['radius']), int(a['rotation'])
        self.rounds = int(a['rounds'])
        self.saved_bounds = (float(a['best_lower']), float(a['center_upper']), state.center.copy())
        return state, self.rounds

    def best(self, w: np.ndarray, lower: float, upper: float) -> tuple:
        """``(w, lower, upper)`` of a restored fit with the saved certificates: the best
        lower bound on min F of both parts, and the saved centre when its certified upper
        bound on F is lower than the resumed fit's (as the uninterrupted fit returns its
        best certified centre)."""
        if self.saved_bounds is None:
            return w, lower, upper
        saved_lower, saved_upper, center = self.saved_bounds
        lower = max(lower, saved_lower) if np.isfinite(lower) else saved_lower
        if saved_upper < upper or not np.isfinite(upper):
            w, upper = center, saved_upper
        return w, lower, upper

    def __call__(self, state) -> None:
        """After a round of the fit (``fit_lp(callback=)``): saved when it is due."""
        self.rounds += 1
        now = time.perf_counter()
        # (Not after the last round: only the certification is left, and a restored fit
        # needs a round to re-solve its LP.)
        if self.rounds >= self.max_iter or now - self._last_end < CHECKPOINT_SPACING * self._last_cost:
            return
        arrays = {f'adversary_{n}': np.array(t.sets.adversary_policies.view)
                  for n, t in enumerate(state.tasks)}
        arrays.update({f'learner_{n}': np.array(t.sets.learner_policies.view)
                       for n, t in enumerate(state.tasks)})
        center = state.center if state.center is not None else np.zeros(state.n_features)
        self._save(done=False, n=len(state.tasks), center=center,
                   center_upper=state.center_upper, best_lower=state.best_lower,
                   radius=state.radius, rotation=state.rotation, **arrays)
        self._last_cost = time.perf_counter() - now
        self._last_end = time.perf_counter()

    def finish(self, out: tuple, info: dict) -> None:
        """The fit's result, kept until another fit's progress replaces it: a kill between
        the fit's end and the model's save costs nothing."""
        w, rounds, objective, gnorm = out
        self._save(done=True, w=w, rounds=rounds, objective=objective, gradient_norm=gnorm,
                   info=json.dumps(info))

    def _save(self, **arrays) -> None:
        from .store import atomic_savez
        arrays.setdefault('rounds', self.rounds)
        try:
            atomic_savez(self.path, format=CHECKPOINT_FORMAT, key=self.key, **arrays)
        except OSError:          # a full disk: the fit goes on, only its progress is not kept
            return
        self.saves += 1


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
            # (each job then gives back what it freed: RSS stays what the process holds)
            return self._executor().submit(run_released, fn, *args).result()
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
