"""The compiled loop of the stabilised double oracle (core/game/compiled_loop.py) against the
Python loop: the same solves to the last bit, on random small games (degenerate ones too),
grid games, long runs, warm starts, iteration limits and the hand-over to HiGHS; and that
loop='auto' takes it for small dense games only."""
import numpy as np
import pytest

import aioc_ros.core.game.compiled_loop as compiled_loop
import aioc_ros.core.game.double_oracle as double_oracle
import aioc_ros.core.game.subgame as subgame_module
from aioc_ros.core import DecisionProcess, Features, ProductFeatures, StateLoss, solve_game
from aioc_ros.core import kernels as K
from aioc_ros.tasks import gridworld

from test_core_game import full_game_value
from test_core_kernels import random_masked_process


FIELDS = ('value', 'lower', 'upper', 'gap', 'iterations', 'converged', 'message',
          'learner_mixture', 'adversary_mixture', 'learner_policies', 'adversary_policies',
          'learner_marginals', 'adversary_marginals', 'learner_policy', 'feature_expectation',
          'expected_loss')


def assert_same_solve(a, b):
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f)
        else:
            assert x == y, (f, x, y)
    assert a.strategies.sizes == b.strategies.sizes
    np.testing.assert_array_equal(a.strategies.losses, b.strategies.losses)
    assert a.strategies.age_learner == b.strategies.age_learner
    assert a.strategies.age_adversary == b.strategies.age_adversary


def small_game(rng, degenerate=None):
    """A random game small enough for the full payoff matrix; ``degenerate``: 'zero_w'
    (no feature reward), 'zero_loss' (a constant game), 'ties' (payoffs on a coarse grid,
    repeated successors)."""
    T = int(rng.integers(2, 4))
    Sd, Sl = (int(x) for x in rng.integers(2, 4, 2))
    d = random_masked_process(rng, Sd, 2, T, int(rng.integers(1, 5)), rng.random() < 0.5)
    lr = random_masked_process(rng, Sl, 2, T, int(rng.integers(1, 5)), rng.random() < 0.5)
    L = rng.random((Sd, Sl))
    phi = rng.normal(size=(T, Sd, 2)) if rng.random() < 0.5 else rng.normal(size=(Sd, 2))
    w = rng.normal(size=2) * 2
    if degenerate == 'zero_w':
        w = np.zeros(2)
    elif degenerate == 'zero_loss':
        L = np.zeros((Sd, Sl))
        w = np.zeros(2)
    elif degenerate == 'ties':
        L = np.round(2 * L) / 2
        phi = np.round(phi)
        w = np.round(w)
    return d, lr, L, phi, w


@pytest.mark.parametrize('degenerate', [None, 'zero_w', 'zero_loss', 'ties'])
def test_compiled_loop_equals_the_python_loop_on_small_games(rng, degenerate):
    for _ in range(12):
        d, lr, L, phi, w = small_game(rng, degenerate)
        a = solve_game(d, lr, L, phi, w, tol=1e-10, loop='compiled')
        b = solve_game(d, lr, L, phi, w, tol=1e-10, loop='python')
        assert_same_solve(a, b)
        exact = full_game_value(d, lr, L, phi, w)
        assert a.converged, a.message
        assert a.lower - 1e-9 <= exact <= a.upper + 1e-9
        assert abs(a.value - exact) < 1e-8


def grid_games(rng, n, size=9, scale=1.0):
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    tasks = gridworld.make_tasks(rng, n, theta, size=size)
    return [((t.demonstrator, t.learner, t.loss, t.features),
             scale * rng.normal(size=t.features.n_features)) for t in tasks]


def test_compiled_loop_equals_the_python_loop_on_grid_games(rng):
    for g, w in grid_games(rng, 4):
        assert_same_solve(solve_game(*g, w), solve_game(*g, w, loop='python'))


def test_long_runs_grow_the_buffers_and_smooth_alike(rng):
    """Small weights: dozens of iterations, so the loop is called again with grown buffers,
    and smoothing (after 20 iterations) with its second responses is reached."""
    iterations = []
    for g, w in grid_games(rng, 2, scale=0.02):
        a = solve_game(*g, w, tol=1e-8, loop='compiled')
        b = solve_game(*g, w, tol=1e-8, loop='python')
        assert_same_solve(a, b)
        assert a.gap <= 1e-8 * max(1.0, abs(a.value))
        iterations.append(a.iterations)
    assert max(iterations) > 20, iterations


@pytest.mark.parametrize('max_iter', [1, 2, 5])
def test_iteration_limit_is_honoured_alike(rng, max_iter):
    for g, w in grid_games(rng, 3):
        a = solve_game(*g, w, tol=1e-12, max_iter=max_iter, loop='compiled')
        b = solve_game(*g, w, tol=1e-12, max_iter=max_iter, loop='python')
        assert_same_solve(a, b)
        assert a.iterations <= max_iter
        assert a.lower <= a.value + 1e-12 and a.value <= a.upper + 1e-12


def test_warm_starts_and_initial_strategies_alike(rng):
    for g, w in grid_games(rng, 3):
        first = solve_game(*g, w)
        w2 = w + rng.normal(size=w.size)
        # The warm-start sets are grown by the solve: each loop gets its own copy.
        a = solve_game(*g, w2, warm_start=solve_game(*g, w).strategies, loop='compiled')
        b = solve_game(*g, w2, warm_start=solve_game(*g, w).strategies, loop='python')
        assert_same_solve(a, b)
        seeds = (first.learner_policies, first.adversary_policies)
        assert_same_solve(solve_game(*g, w2, initial_strategies=seeds, loop='compiled'),
                          solve_game(*g, w2, initial_strategies=seeds, loop='python'))


def test_hand_over_to_highs_when_the_subgame_outgrows_the_compiled_simplex(rng, monkeypatch):
    """With the compiled simplex limited to 6 payoff entries, both loops solve larger
    subgames by HiGHS: the compiled loop stops and the Python loop continues its run."""
    monkeypatch.setattr(compiled_loop, 'COMPILED_MAX_ENTRIES', 6)
    monkeypatch.setattr(subgame_module, 'COMPILED_MAX_ENTRIES', 6)
    resumed = []
    original = double_oracle._stabilized

    def spy(*args, **kwargs):
        resumed.append(kwargs.get('start'))
        return original(*args, **kwargs)

    monkeypatch.setattr(double_oracle, '_stabilized', spy)
    for g, w in grid_games(rng, 3):
        resumed.clear()
        a = solve_game(*g, w, loop='compiled')
        assert resumed and resumed[0] is not None       # handed over, with the run's state
        b = solve_game(*g, w, loop='python')
        assert_same_solve(a, b)
        assert a.converged


def test_auto_takes_the_compiled_loop_for_small_dense_games_only(rng, monkeypatch):
    calls = []
    original = double_oracle.stabilized_compiled

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(double_oracle, 'stabilized_compiled', spy)
    (g, w), = grid_games(rng, 1)
    solve_game(*g, w)
    assert len(calls) == 1
    # Everything the loop lacks goes to the Python loop.
    d, lr, loss, feats = g
    solve_game(*g, w, callback=lambda *a: None)
    solve_game(*g, w, max_strategies=8)
    solve_game(*g, w, method='double_oracle')
    solve_game(*g, w, subgame='highs')
    solve_game(*g, w, threads=2)
    solve_game(*g, w, kernels='numpy')
    solve_game(*g, w, loop='python')
    groups = np.arange(d.n_states) % 9
    solve_game(d, lr, StateLoss(loss.matrix[::9][:, ::9], groups, groups), feats, w)
    T = d.horizon
    prod = ProductFeatures(rng.normal(size=(T, 2)), rng.normal(size=(d.n_states, 4)))
    solve_game(d, lr, loss, prod, rng.normal(size=prod.n_features))
    assert len(calls) == 1
    with pytest.raises(ValueError, match='loop'):
        solve_game(*g, w, loop='compiled', callback=lambda *a: None)
    with pytest.raises(ValueError, match='loop'):
        solve_game(*g, w, loop='fast')
    # Above the size limit, 'auto' keeps the Python loop and 'compiled' still runs it.
    monkeypatch.setattr(compiled_loop, 'COMPILED_LOOP_MAX_WORK', 10)
    solve_game(*g, w)
    assert len(calls) == 1
    solve_game(*g, w, loop='compiled')
    assert len(calls) == 2


@pytest.mark.parametrize('Ks', [2, 4, 5])
def test_unrolled_passes_equal_the_numpy_reference(rng, Ks):
    for time_varying in (False, True):
        S, A, T = int(rng.integers(5, 40)), int(rng.integers(2, 6)), int(rng.integers(2, 20))
        p = random_masked_process(rng, S, A, T, Ks, time_varying)
        for r in (rng.normal(size=(T, S)), np.round(rng.normal(size=(T, S)))):
            for maximize in (True, False):
                a = p.best_response(r, maximize, kernels='numba')
                b = p.best_response(r, maximize, kernels='numpy')
                np.testing.assert_array_equal(a.policy, b.policy)
                np.testing.assert_allclose(a.values, b.values, rtol=0, atol=1e-9)
                np.testing.assert_allclose(p.marginals(a.policy, kernels='numba'),
                                           p.marginals(a.policy, kernels='numpy'), atol=1e-12)


def test_dot_kernels_sum_in_index_order(rng):
    A = rng.normal(size=(11, 37))
    b = rng.normal(size=37)
    for n in range(12):
        out = np.full(11, np.nan)
        K.dots(A, n, b, out)
        for j in range(n):
            expected = 0.0
            for i in range(37):
                expected += A[j, i] * b[i]
            assert out[j] == expected
        assert np.all(np.isnan(out[n:]))
    np.testing.assert_array_equal(K.row_dots(A, b), [K._dot(a, b) for a in A])
    m = rng.random((6, 37)) * (rng.random((6, 37)) < 0.4)
    M = rng.normal(size=(37, 23))
    out = np.empty((6, 23))
    K.loss_product(m, M, out)
    np.testing.assert_allclose(out, m @ M, rtol=0, atol=1e-12)


def test_fused_strategy_sets_keep_the_payoffs_of_the_general_path(rng):
    """The fused new-strategy kernels (grid loss and features) fill the same payoffs, loss
    products and feature expectations as the general path (the numpy reference)."""
    (g, w), = grid_games(rng, 1)
    res = solve_game(*g, w)
    ref = solve_game(*g, w, kernels='numpy', loop='python')
    assert res.strategies.fused and not ref.strategies.fused
    assert res.value == pytest.approx(ref.value, abs=1e-9)
    from aioc_ros.core import StrategySets
    d, lr, loss, feats = g
    general = StrategySets(d, lr, loss, feats, 'numpy', subgame=False)
    for p in res.adversary_policies:
        general.add_adversary(p, w)
    for p in res.learner_policies:
        general.add_learner(p)
    fused = StrategySets(d, lr, loss, feats, 'numba', subgame=False)
    for p in res.adversary_policies:
        fused.add_adversary(p, w)
    for p in res.learner_policies:
        fused.add_learner(p)
    np.testing.assert_allclose(fused.losses, general.losses, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fused.adversary_features.view, general.adversary_features.view,
                               rtol=0, atol=1e-12)
    q = res.learner_mixture
    np.testing.assert_allclose(fused.adversary_reward(q), general.adversary_reward(q),
                               rtol=0, atol=1e-12)
    assert isinstance(d, DecisionProcess) and isinstance(feats, Features)
