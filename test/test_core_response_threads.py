"""Both sides' best responses on two threads: the same game, the same answer."""
import os
import threading

import numpy as np
import pytest

from aioc_ros.core import response_threads as rt
from aioc_ros.core import solve_game
from aioc_ros.core.game import METHODS
from aioc_ros.tasks import camera as cam

from test_camera_task import _sequence
from test_core_game import random_game


def test_auto_threads_only_large_games_on_two_cores(monkeypatch):
    monkeypatch.setattr(rt, 'available_cores', lambda: 2)
    assert rt.response_threads('auto', rt.PARALLEL_MIN_WORK) == 2
    assert rt.response_threads('auto', rt.PARALLEL_MIN_WORK - 1) == 1
    monkeypatch.setattr(rt, 'available_cores', lambda: 1)
    assert rt.response_threads('auto', 10 * rt.PARALLEL_MIN_WORK) == 1
    assert rt.response_threads(2, 1) == 2 and rt.response_threads(1, 10**9) == 1
    for bad in (0, 3, True, 'two', 1.5):
        with pytest.raises(ValueError, match='threads'):
            rt.response_threads(bad, 1)


def test_pass_work_counts_the_smaller_side_and_sets_the_threshold(monkeypatch, rng):
    d, l, *_ = random_game(rng)
    assert rt.pass_work(d, l) == d.horizon * min(d.n_states * d.n_actions,
                                                 l.n_states * l.n_actions)
    seq = _sequence(T=120, start=5.0)
    dm = cam.demonstration_from_sequence(seq, with_start=True)
    assert rt.pass_work(dm.demonstrator, dm.learner) == 120 * 305 * 5
    monkeypatch.setattr(rt, 'available_cores', lambda: 2)
    assert rt.worth_a_thread(rt.pass_work(dm.demonstrator, dm.learner))
    assert not rt.worth_a_thread(rt.pass_work(d, l))


def test_available_cores_respects_omp_num_threads(monkeypatch):
    monkeypatch.setattr(rt.os, 'sched_getaffinity', lambda pid: {0, 1, 2, 3}, raising=False)
    monkeypatch.delenv('OMP_NUM_THREADS', raising=False)
    assert rt.available_cores() == 4
    monkeypatch.setenv('OMP_NUM_THREADS', '1')               # a joblib or dask worker
    assert rt.available_cores() == 1
    assert rt.response_threads('auto', 10 * rt.PARALLEL_MIN_WORK) == 1
    monkeypatch.setenv('OMP_NUM_THREADS', '8')
    assert rt.available_cores() == 4
    monkeypatch.setenv('OMP_NUM_THREADS', 'lots')            # not a number: ignored
    assert rt.available_cores() == 4


def test_both_runs_the_first_on_another_thread_and_raises_either_error():
    here = threading.get_ident()
    a, b = rt.both(lambda x: (x, threading.get_ident()), 1,
                   lambda y: (y, threading.get_ident()), 2, threads=2)
    assert a[0] == 1 and b == (2, here) and a[1] != here
    assert rt.both(lambda x: x + 1, 1, lambda y: y * 2, 3, threads=1) == (2, 6)

    def boom(_):
        raise KeyError('first')
    with pytest.raises(KeyError, match='first'):
        rt.both(boom, 0, lambda y: y, 0, threads=2)
    with pytest.raises(ZeroDivisionError):
        rt.both(lambda x: x, 0, lambda y: 1 / y, 0, threads=2)
    # The pool is still usable after both errors.
    assert rt.both(lambda x: x, 5, lambda y: y, 6, threads=2) == (5, 6)


@pytest.mark.skipif(not hasattr(os, 'fork'), reason='fork() is POSIX-only')
def test_a_forked_child_gets_its_own_pool():
    rt.both(lambda x: x, 0, lambda y: y, 0, threads=2)         # the parent's pool exists
    pid = os.fork()
    if pid == 0:                                                 # child: would hang on the
        try:                                                     # parent's thread-less pool
            ok = rt.both(lambda x: x + 1, 1, lambda y: y, 0, threads=2) == (2, 0)
        finally:
            os._exit(0 if ok else 1)
    _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0


@pytest.mark.parametrize('method', METHODS)
def test_two_threads_give_the_same_solve(rng, method):
    for _ in range(8):
        d, l, L, phi, w = random_game(rng)
        a = solve_game(d, l, L, phi, w, tol=1e-10, method=method, threads=1)
        b = solve_game(d, l, L, phi, w, tol=1e-10, method=method, threads=2)
        assert (a.value, a.lower, a.upper, a.iterations) == (b.value, b.lower, b.upper,
                                                              b.iterations)
        np.testing.assert_array_equal(a.learner_policies, b.learner_policies)
        np.testing.assert_array_equal(a.adversary_policies, b.adversary_policies)


def test_two_threads_on_a_camera_game(rng, monkeypatch):
    """A game large enough for 'auto' to thread it: identical to one thread."""
    seq = _sequence(T=120, start=5.0)
    dm = cam.demonstration_from_sequence(seq, with_start=True)
    g = (dm.demonstrator, dm.learner, dm.loss, dm.features)
    w = 0.03 * rng.normal(size=dm.features.n_features)
    a = solve_game(*g, w, threads=1)
    b = solve_game(*g, w, threads=2)
    assert a.converged and b.converged
    # 'auto' on two cores does run the responses on two threads (the wiring, not only `both`).
    import aioc_ros.core.game.stabilized as stabilized_module
    seen = []
    real = rt.both

    def spy(f, x, g_, y, threads=1):
        seen.append(threads)
        return real(f, x, g_, y, threads)
    monkeypatch.setattr(stabilized_module, 'both', spy)
    monkeypatch.setattr(rt, 'available_cores', lambda: 2)
    c = solve_game(*g, w)
    assert seen and set(seen) == {2} and c.value == a.value
    assert (a.value, a.iterations) == (b.value, b.iterations)
    np.testing.assert_array_equal(a.learner_policy, b.learner_policy)
