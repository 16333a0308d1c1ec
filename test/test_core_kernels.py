"""Compiled kernels against the numpy reference, and every solve_game method against the exact
value (random processes with masks, time-varying transitions, stochastic policies)."""
import subprocess
import sys

import numpy as np
import pytest

from aioc_ros.core import DecisionProcess, ProductFeatures, StateLoss, StrategySets, solve_game
from aioc_ros.core.game import METHODS, SUBGAMES
from aioc_ros.core.low_rank import LowRankReward, blend

from conftest import random_process
from test_core_game import full_game_value, random_game


def random_masked_process(rng, S, A, T, K, time_varying):
    shape = ((T - 1,) if time_varying else ()) + (A, S, K)
    succ = rng.integers(0, S, shape)
    prob = rng.random(shape)
    prob /= prob.sum(axis=-1, keepdims=True)
    mask = rng.random((S, A)) < 0.6
    mask[np.arange(S), rng.integers(0, A, S)] = True
    return DecisionProcess.from_successors(succ, prob, rng.dirichlet(np.ones(S)), T, mask=mask)


@pytest.mark.parametrize('time_varying', [False, True])
@pytest.mark.parametrize('K', [1, 3])
def test_compiled_passes_equal_the_numpy_reference(rng, time_varying, K):
    for _ in range(5):
        S, A, T = int(rng.integers(5, 40)), int(rng.integers(2, 6)), int(rng.integers(2, 30))
        p = random_masked_process(rng, S, A, T, K, time_varying)
        reward = rng.normal(size=(T, S))
        # Ties must break the same way: a reward on a coarse grid makes them common.
        tied = np.round(rng.normal(size=(T, S)))
        for r in (reward, tied):
            for maximize in (True, False):
                a = p.best_response(r, maximize, kernels='numba')
                b = p.best_response(r, maximize, kernels='numpy')
                np.testing.assert_array_equal(a.policy, b.policy)
                np.testing.assert_allclose(a.values, b.values, rtol=0, atol=1e-9)
                assert a.value == pytest.approx(b.value, abs=1e-9)
                for policy in (a.policy, a.policy.astype(np.int8)):
                    np.testing.assert_allclose(p.marginals(policy, kernels='numba'),
                                               p.marginals(policy, kernels='numpy'), atol=1e-9)
        stochastic = rng.dirichlet(np.ones(A), size=(T, S))
        np.testing.assert_allclose(p.marginals(stochastic, kernels='numba'),
                                   p.marginals(stochastic, kernels='numpy'), atol=1e-9)


def test_compiled_game_equals_the_numpy_game(rng):
    """Grouped loss, product features, masks: the whole solve agrees with the reference.

    The compiled path sums the rewards against a mixture from stored loss products (and may
    solve the subgame by the compiled simplex), so it adds in another order: where the
    equilibrium is not unique the mixtures may differ by a vertex, so the game is compared by
    its certified value, and the rewards it is built from to rounding."""
    for _ in range(6):
        T, S, A = int(rng.integers(3, 12)), 12, 3
        d = random_masked_process(rng, S, A, T, int(rng.integers(1, 3)), rng.random() < 0.5)
        groups = rng.integers(0, 4, S)
        loss = StateLoss(rng.random((4, 4)), groups, groups)
        feats = ProductFeatures(rng.normal(size=(T, 2)), rng.normal(size=(S, 3)))
        w = rng.normal(size=feats.n_features)
        b = solve_game(d, d, loss, feats, w, tol=1e-10, kernels='numpy')
        for subgame in SUBGAMES:
            a = solve_game(d, d, loss, feats, w, tol=1e-10, kernels='numba', subgame=subgame)
            assert a.converged and b.converged
            assert a.value == pytest.approx(b.value, abs=1e-9)
            assert a.lower - 1e-9 <= b.value <= a.upper + 1e-9
            np.testing.assert_allclose(d.marginals(a.learner_policy), a.learner_marginals,
                                       atol=1e-12)
        # The same strategies, both arithmetics: the rewards against mixtures agree.
        sets = {k: StrategySets(d, d, loss, feats, kernels=k) for k in ('numba', 'numpy')}
        for p in a.adversary_policies:
            for s in sets.values():
                s.add_adversary(p, w)
        for p in a.learner_policies:
            for s in sets.values():
                s.add_learner(p)
        q = rng.dirichlet(np.ones(len(a.learner_policies)))
        r = rng.dirichlet(np.ones(len(a.adversary_policies)))
        plus = feats.reward(w, T)
        np.testing.assert_allclose(sets['numba'].adversary_reward(q, plus=plus),
                                   sets['numpy'].adversary_reward(q, plus=plus), atol=1e-12)
        np.testing.assert_allclose(sets['numba'].learner_cost(r),
                                   sets['numpy'].learner_cost(r), atol=1e-12)
        np.testing.assert_allclose(sets['numba'].losses, sets['numpy'].losses, atol=1e-12)


@pytest.mark.parametrize('method', METHODS)
def test_every_method_certifies_the_exact_value(rng, method):
    for _ in range(15):
        d, l, L, phi, w = random_game(rng)
        exact = full_game_value(d, l, L, phi, w)
        res = solve_game(d, l, L, phi, w, tol=1e-10, method=method)
        assert res.converged, res.message
        assert res.lower - 1e-9 <= exact <= res.upper + 1e-9
        assert res.value == pytest.approx(exact, abs=1e-8)
        np.testing.assert_allclose(l.marginals(res.learner_policy), res.learner_marginals,
                                   atol=1e-12)


def test_methods_agree_on_larger_games_with_small_weights(rng):
    """Weakly constrained games (small w) are where the methods differ in work, not value."""
    for _ in range(3):
        T, S = 8, 15
        d, l = random_process(rng, S, 3, T), random_process(rng, S, 3, T)
        L, phi = rng.random((S, S)), rng.normal(size=(T, S, 3))
        w = 0.03 * rng.normal(size=3)
        values = [solve_game(d, l, L, phi, w, tol=1e-9, method=m).value for m in METHODS]
        np.testing.assert_allclose(values, values[0], atol=1e-7)


@pytest.mark.parametrize('kwargs, match', [
    (dict(method='simplex'), 'method'),
    (dict(kernels='fortran'), 'kernels'),
    (dict(responses=0), 'responses'),
    (dict(smoothing=1.0), 'smoothing'),
    (dict(smooth_after=-1), 'smooth_after'),
    (dict(subgame='glpk'), 'subgame'),
])
def test_bad_solver_options_name_the_argument(rng, kwargs, match):
    d, l, L, phi, w = random_game(rng)
    with pytest.raises(ValueError, match=match):
        solve_game(d, l, L, phi, w, **kwargs)
    with pytest.raises(ValueError, match='kernels'):
        d.best_response(np.zeros((d.horizon, d.n_states)), kernels='C')


_SOLVE = ('import numpy as np\n'
          'from aioc_ros.core import DecisionProcess\n'
          'p = DecisionProcess.from_successors(np.array([[[1], [0]]]), np.ones((1, 2, 1)), 0, 3)\n'
          'print(p.best_response(np.ones((3, 2))).value)\n')


def _run(env_extra):
    import os
    env = dict(os.environ, **env_extra)
    out = subprocess.run([sys.executable, '-W', 'always', '-c', _SOLVE], capture_output=True,
                         text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.strip().splitlines()[-1]) == pytest.approx(3.0)
    return out


def test_kernels_work_without_any_writable_cache():
    """Installed read-only with no usable cache location at all (simulated: no locator
    applies), the package still imports and solves; numba compiles per process."""
    out = _run({'NUMBA_CACHE_LOCATOR_CLASSES': 'IPythonCacheLocator'})
    assert 'numba cache unavailable' in out.stderr


def test_kernels_cache_in_numba_cache_dir_when_the_tree_is_not_used(tmp_path):
    """A read-only install caches where NUMBA_CACHE_DIR points (the in-tree locator excluded)."""
    _run({'NUMBA_CACHE_LOCATOR_CLASSES': 'UserProvidedCacheLocator',
          'NUMBA_CACHE_DIR': str(tmp_path)})
    assert list(tmp_path.rglob('kernels._backward*.nbi'))


def test_fit_lp_with_column_deletion_reaches_the_same_optimum(rng):
    """Dropping weightless columns and rows (max_strategies) and the compiled kernels leave
    the one-LP fit's optimum where the reference (numpy, nothing dropped) finds it."""
    from aioc_ros.core import fit_lp, objective
    from test_core_learn import random_demos
    dropped = 0
    for _ in range(4):
        demos = random_demos(rng, n=5, T=7, Sd=8, Sl=7)
        ref = fit_lp(demos, bound=5.0, tol=1e-9, kernels='numpy', max_strategies=None)
        new = fit_lp(demos, bound=5.0, tol=1e-9, max_strategies=4, workers=1)
        assert ref.converged and new.converged, (ref.message, new.message)
        assert new.objective == pytest.approx(ref.objective, abs=1e-7)
        assert objective(demos, new.weights) == pytest.approx(new.objective, abs=1e-6)
        dropped += sum(new.history['dropped'])
        threaded = fit_lp(demos, bound=5.0, tol=1e-9, max_strategies=4, workers=2)
        assert threaded.objective == new.objective and threaded.iterations == new.iterations
    assert dropped > 0          # the deletion path ran


def test_fit_lp_bad_max_strategies_names_the_argument(rng):
    from aioc_ros.core import fit_lp
    from test_core_learn import random_demos
    with pytest.raises(ValueError, match='max_strategies'):
        fit_lp(random_demos(rng, n=1), max_strategies=3)
    with pytest.raises(ValueError, match='kernels'):
        fit_lp(random_demos(rng, n=1), kernels='gpu')
    for bad in (0, 'many'):
        with pytest.raises(ValueError, match='workers'):
            fit_lp(random_demos(rng, n=1), workers=bad)


def test_stabilized_bounds_hold_at_every_iteration_and_with_pruning(rng):
    """The smoothed method keeps the best bounds found: each must bracket the exact value at
    every iteration, with pruning and when stopped by max_iter the returned mixtures still
    carry their bounds (value inside the bracket)."""
    for _ in range(10):
        d, l, L, phi, w = random_game(rng)
        exact = full_game_value(d, l, L, phi, w)
        trace = []
        res = solve_game(d, l, L, phi, w, tol=1e-10, method='stabilized', smoothing=0.7,
                         smooth_after=0, callback=lambda *a: trace.append(a))
        assert res.converged and res.value == pytest.approx(exact, abs=1e-8)
        np.testing.assert_allclose(l.marginals(res.learner_policy), res.learner_marginals,
                                   atol=1e-12)
        for _, lower, _, upper in trace:
            assert lower - 1e-9 <= exact <= upper + 1e-9
        pruned = solve_game(d, l, L, phi, w, tol=1e-10, method='stabilized', smooth_after=1,
                            max_strategies=2)
        assert pruned.value == pytest.approx(exact, abs=1e-8)
    for _ in range(5):
        T, S = 6, 8
        d, l = random_process(rng, S, 3, T), random_process(rng, S, 3, T)
        L, phi, w = rng.random((S, S)), rng.normal(size=(T, S, 3)), 0.05 * rng.normal(size=3)
        for max_iter in (2, 3, 5):
            res = solve_game(d, l, L, phi, w, tol=1e-12, max_iter=max_iter, method='stabilized',
                             smooth_after=0, max_strategies=3)
            assert res.lower - 1e-9 <= res.value <= res.upper + 1e-9
            loss = float(np.sum(res.adversary_marginals * (res.learner_marginals @ L.T)))
            assert loss == pytest.approx(res.expected_loss, abs=1e-9)


def test_initial_strategies_join_the_sets_and_keep_the_value(rng):
    """Policies passed in (of another length, e.g. a shifted previous plan) only add
    candidates: same value, and they are in the sets before the first best response."""
    for _ in range(8):
        d, l, L, phi, w = random_game(rng)
        cold = solve_game(d, l, L, phi, w, tol=1e-10)
        T = d.horizon
        seeds = (cold.learner_policies[:, 1:], cold.adversary_policies[:, :1])
        warm = solve_game(d, l, L, phi, w, tol=1e-10, initial_strategies=seeds)
        assert warm.value == pytest.approx(cold.value, abs=1e-8)
        J0, K0 = seeds[0].shape[0], seeds[1].shape[0]
        assert warm.strategies.sizes[0] >= J0 and warm.strategies.sizes[1] >= K0
        assert warm.strategies.learner_policies.view.shape[1] == T
    with pytest.raises(ValueError, match='initial_strategies'):
        solve_game(d, l, L, phi, w, initial_strategies=seeds, warm_start=cold.strategies)


@pytest.mark.parametrize('stored', [False, True])
def test_compiled_mixture_equals_the_numpy_mixture_policy(rng, stored):
    """Marginals and Markov policy of a mixture, also where no policy of the support reaches a
    state (a deterministic start and masks leave states unreached): the weights decide there."""
    from aioc_ros.core import kernels as _k
    from aioc_ros.core.policy import mixture_policy
    for _ in range(10):
        S, A, T = int(rng.integers(5, 30)), int(rng.integers(2, 5)), int(rng.integers(2, 15))
        p = random_masked_process(rng, S, A, T, int(rng.integers(1, 3)), rng.random() < 0.5)
        p = p.with_initial(int(rng.integers(0, S)))
        J = int(rng.integers(1, 6))
        policies = np.array([p.best_response(rng.normal(size=(T, S))).policy for _ in range(J)])
        weights = rng.dirichlet(np.ones(J))
        weights[rng.random(J) < 0.3] = 0.0
        if not weights.any():
            weights[0] = 1.0
        weights /= weights.sum()
        m = np.array([p.marginals(x, kernels='numpy') for x in policies])
        total, pi = _k.mixture(*p._kernel_args, p.initial, policies, weights, A, True,
                               m.reshape(J, -1) if stored else None)
        np.testing.assert_allclose(total, np.tensordot(weights, m, axes=1), atol=1e-12)
        np.testing.assert_allclose(pi, mixture_policy(policies, m, weights, A), atol=1e-12)


def test_mix_expand_equals_the_numpy_weighted_sum(rng):
    """The rewards against a mixture from stored loss products: with and without groups, with
    a dense, a broadcast (stationary) or no added reward, zero weights skipped."""
    from aioc_ros.core import kernels as _k
    for _ in range(20):
        T, G, S, J = (int(x) for x in rng.integers(1, 12, 4))
        stack = rng.normal(size=(J + 2, T * G))          # more rows stored than weighted
        weights = rng.random(J) * (rng.random(J) < 0.7)
        groups = rng.integers(0, G, S)
        expected = (weights @ stack[:J]).reshape(T, G)
        for grouped in (False, True):
            base = expected[:, groups] if grouped else expected
            n = base.shape[1]
            g = groups if grouped else np.zeros(0, dtype=np.intp)
            for plus in (None, rng.normal(size=(T, n)),
                         np.broadcast_to(rng.normal(size=n), (T, n))):
                out = _k.mix_expand(weights, stack, T, g, grouped,
                                    np.zeros((1, 1)) if plus is None else plus, plus is not None)
                np.testing.assert_allclose(out, base if plus is None else base + plus,
                                           atol=1e-12)


@pytest.mark.parametrize('K', [1, 3])
def test_reached_moments_equal_the_dense_products(rng, K):
    """A strategy's loss and feature moments from the pass over reached states only: the
    same sums as over the dense marginals (states in order), also for stochastic dynamics,
    a spread initial distribution and int8 policies."""
    from aioc_ros.core import kernels as _k
    for _ in range(10):
        S, A, T = int(rng.integers(3, 30)), int(rng.integers(2, 5)), int(rng.integers(1, 20))
        p = random_masked_process(rng, S, A, T, K, rng.random() < 0.5)
        if rng.random() < 0.5:
            p = p.with_initial(int(rng.integers(0, S)))
        U, F = rng.normal(size=(S, 3)), rng.normal(size=(S, int(rng.integers(0, 4))))
        for policy in (p.best_response(rng.normal(size=(T, S))).policy,
                       p.best_response(rng.normal(size=(T, S)), policy_dtype=np.int8).policy):
            m = p.marginals(policy, kernels='numpy')
            reward = rng.normal(size=(T, S))
            mom, fm, value = _k.reached_moments(*p._kernel_args, p.initial, policy, U, F,
                                                reward, True)
            np.testing.assert_array_equal(mom, _k.reached_product(m, U))
            np.testing.assert_allclose(mom, m @ U, atol=1e-12)
            np.testing.assert_allclose(fm, m @ F, atol=1e-12)
            assert value == pytest.approx(float(np.sum(m * reward)), abs=1e-12)
            assert _k.policy_value(p, policy, reward) == value


def test_factored_loss_sets_equal_the_numpy_sets(rng):
    """A low-rank grouped loss (the camera's squared pan difference) with product features:
    the sets' moments from reached states give the reference's payoffs, feature expectations
    and rewards, and the game its value."""
    for _ in range(4):
        T, S, A, G = int(rng.integers(3, 12)), 24, 3, 12
        d = random_masked_process(rng, S, A, T, int(rng.integers(1, 3)), rng.random() < 0.5)
        d = d.with_initial(int(rng.integers(0, S)))
        groups = rng.integers(0, G, S)
        level = np.arange(G, dtype=float)
        loss = StateLoss((level[:, None] - level[None, :]) ** 2 / G ** 2, groups, groups)
        assert loss.factors() is not None
        feats = ProductFeatures(rng.normal(size=(T, 2)), rng.normal(size=(S, 3)))
        w = rng.normal(size=feats.n_features)
        sets = {k: StrategySets(d, d, loss, feats, kernels=k) for k in ('numba', 'numpy')}
        policies = [d.best_response(rng.normal(size=(T, S)), policy_dtype=np.int8).policy
                    for _ in range(5)]
        for p in policies:
            for s in sets.values():
                s.add_adversary(p, w)
                s.add_learner(p)
        a, b = sets['numba'], sets['numpy']
        assert a.factored and not b.factored
        np.testing.assert_allclose(a.losses, b.losses, atol=1e-12)
        np.testing.assert_allclose(a.adversary_features.view, b.adversary_features.view,
                                   atol=1e-12)
        q = rng.dirichlet(np.ones(len(policies)))
        plus = feats.reward(w, T)
        np.testing.assert_allclose(a.adversary_reward(q, plus=plus),
                                   b.adversary_reward(q, plus=plus), atol=1e-12)
        np.testing.assert_allclose(a.learner_cost(q), b.learner_cost(q), atol=1e-12)
        # The same rewards as low-rank factors (what the solver's passes take).
        assert a.low_rank and not b.low_rank
        low = a.adversary_reward(q, plus=a.feature_reward(w, low_rank=True), low_rank=True)
        assert isinstance(low, LowRankReward)
        np.testing.assert_allclose(low.toarray(), b.adversary_reward(q, plus=plus), atol=1e-12)
        np.testing.assert_allclose(a.adversary_reward(q, plus=plus, low_rank=True).toarray(),
                                   b.adversary_reward(q, plus=plus), atol=1e-12)
        np.testing.assert_allclose(a.learner_cost(q, low_rank=True).toarray(),
                                   b.learner_cost(q), atol=1e-12)
        np.testing.assert_allclose(a.feature_reward(w, low_rank=True).toarray(), plus,
                                   atol=1e-12)
        assert isinstance(b.learner_cost(q, low_rank=True), np.ndarray)    # no factors there
        with pytest.raises(ValueError, match='plus'):
            b.adversary_reward(q, plus=a.feature_reward(w, low_rank=True))
        fast = solve_game(d, d, loss, feats, w, tol=1e-10)
        ref = solve_game(d, d, loss, feats, w, tol=1e-10, kernels='numpy')
        assert fast.value == pytest.approx(ref.value, abs=1e-9)


def test_best_response_policy_dtype_keeps_the_policy(rng):
    for _ in range(5):
        S, A, T = int(rng.integers(3, 30)), int(rng.integers(2, 6)), int(rng.integers(1, 20))
        p = random_masked_process(rng, S, A, T, int(rng.integers(1, 3)), rng.random() < 0.5)
        r = np.round(rng.normal(size=(T, S)))           # ties
        for kernels in ('numba', 'numpy'):
            wide = p.best_response(r, kernels=kernels)
            small = p.best_response(r, kernels=kernels, policy_dtype=np.int8)
            assert wide.policy.dtype == np.intp and small.policy.dtype == np.int8
            np.testing.assert_array_equal(wide.policy, small.policy)
            assert small.value == wide.value
    many = random_masked_process(rng, 4, 200, 3, 1, False)        # 200 actions
    for bad in (np.float64, np.int8):
        with pytest.raises(ValueError, match='policy_dtype'):
            many.best_response(np.zeros((3, 4)), policy_dtype=bad)
    assert many.best_response(np.zeros((3, 4)), policy_dtype=np.int16).policy.dtype == np.int16


def test_stacks_of_large_rows_keep_every_row_through_growth_and_reserve(rng):
    from aioc_ros.core.game.stacks import _Stack, solve_rows
    rows = rng.integers(0, 5, (300, 400, 350)).astype(np.int8)      # 140 kB rows: 'large'
    assert solve_rows(rows.shape[1:], np.int8) == 120               # 16 MiB of them
    assert solve_rows((17, 81), np.int8) == 4                       # a 9x9 grid's
    s = _Stack(rows.shape[1:], np.int8)
    assert s.dtype == np.int8 and s._large
    for i, x in enumerate(rows[:200]):
        s.append(x)
        assert s.n == i + 1
    buf = s.reserve(260)
    assert buf.shape[0] >= 260
    buf[200:260] = rows[200:260]
    s.n = 260
    np.testing.assert_array_equal(s.view, rows[:260])
    s.keep(np.arange(0, 260, 2))
    np.testing.assert_array_equal(s.view, rows[:260:2])
    buffer = s._data
    idx = np.sort(rng.choice(130, 40, replace=False))
    s.keep(idx, in_place=True)
    assert s._data is buffer
    np.testing.assert_array_equal(s.view, rows[:260:2][idx])
    s.append(rows[299])
    np.testing.assert_array_equal(s.view[-1], rows[299])


@pytest.mark.parametrize('time_varying', [False, True])
@pytest.mark.parametrize('K', [1, 3])
def test_low_rank_rewards_give_the_dense_best_responses(rng, time_varying, K):
    """A best response to factors (expanded step by step in the compiled pass) is the one to
    the dense reward, with and without a dense part, on both kernels; so are its value at
    the reached states and a blend in factor space."""
    from aioc_ros.core import kernels as _k
    for R in (1, 2, 3, 7, 8, 9, 11):          # the pass unrolls up to 8 factors, loops beyond
        S, A, T = int(rng.integers(4, 30)), int(rng.integers(2, 5)), int(rng.integers(2, 20))
        p = random_masked_process(rng, S, A, T, K, time_varying)
        state = rng.normal(size=(R, S))
        dense = rng.normal(size=(T, S)) if rng.random() < 0.5 else None
        low = LowRankReward(rng.normal(size=(T, R)), state, dense)
        full = low.toarray()
        for maximize in (True, False):
            ref = p.best_response(full, maximize)
            for kernels in ('numba', 'numpy'):
                br = p.best_response(low, maximize, kernels=kernels)
                np.testing.assert_array_equal(br.policy, ref.policy)
                np.testing.assert_allclose(br.values, ref.values, rtol=0, atol=1e-9)
            assert _k.policy_value(p, ref.policy, low) == pytest.approx(
                _k.policy_value(p, ref.policy, full), abs=1e-9)
        other = LowRankReward(rng.normal(size=(T, R)), state,
                              None if dense is None else rng.normal(size=(T, S)))
        np.testing.assert_allclose(blend(0.3, low, other).toarray(),
                                   0.3 * full + 0.7 * other.toarray(), atol=1e-12)
    with pytest.raises(ValueError, match='state factors'):
        blend(0.5, low, LowRankReward(low.time, rng.normal(size=state.shape), low.dense))
    with pytest.raises(ValueError, match='dense'):
        blend(0.5, low, full)
    with pytest.raises(ValueError, match='R >= 1'):
        LowRankReward(np.zeros((T, 0)), np.zeros((0, S)))
    with pytest.raises(ValueError, match='reward'):
        p.best_response(LowRankReward(np.zeros((T + 1, 1)), np.zeros((1, S))))


@pytest.mark.parametrize('time_varying', [False, True])
@pytest.mark.parametrize('K', [1, 2])
def test_successor_classes_give_the_same_best_responses_to_the_bit(rng, time_varying, K):
    """States that share successors, probabilities and masks (copies of a few states, as the
    camera's previous-command states) form classes; the pass over the classes gives the
    policies and values of the pass over every state, to the bit, ties included."""
    from aioc_ros.core import kernels as _k
    for _ in range(5):
        S0, A, T = int(rng.integers(2, 8)), int(rng.integers(2, 6)), int(rng.integers(2, 20))
        copies = int(rng.integers(2, 6))
        base = random_masked_process(rng, S0 * copies, A, T, K, time_varying)
        # Every state's successor lists and mask are those of its class's first state.
        of = rng.integers(0, S0, S0 * copies)
        of[:S0] = np.arange(S0)
        succ, prob = base.successors[..., of, :], base.probabilities[..., of, :]
        p = DecisionProcess.from_successors(succ, prob, base.initial, T, mask=base.mask[of])
        rep, cls = _k.successor_classes(*p._kernel_args[:2], p._mask_t)
        assert rep.size <= S0 and np.array_equal(rep, np.sort(rep))
        np.testing.assert_array_equal(rep[cls], rep[cls[rep[cls]]])
        for s in range(p.n_states):   # a class: the same mask, the same feasible successors
            r, feasible = rep[cls[s]], p.mask[s]
            np.testing.assert_array_equal(p.mask[r], feasible)
            np.testing.assert_array_equal(p.successors[..., feasible, s, :],
                                          p.successors[..., feasible, r, :])
        classes = (True, cls, np.ascontiguousarray(p._kernel_args[0][:, :, rep]),
                   np.ascontiguousarray(p._kernel_args[1][:, :, rep]),
                   np.ascontiguousarray(p._mask_t[:, rep]))
        tied = np.round(rng.normal(size=(T, p.n_states)))
        for reward in (rng.normal(size=(T, p.n_states)), tied,
                       LowRankReward(rng.normal(size=(T, 2)), rng.normal(size=(2, p.n_states)))):
            for maximize in (True, False):
                a = _k.best_response(*p._kernel_args, reward, maximize, p._mask_t, np.int8)
                b = _k.best_response(*p._kernel_args, reward, maximize, p._mask_t, np.int8,
                                     classes)
                np.testing.assert_array_equal(a[0], b[0])
                np.testing.assert_array_equal(a[1], b[1])
                ref = p.best_response(reward if isinstance(reward, np.ndarray)
                                      else reward.toarray(), maximize, kernels='numpy')
                np.testing.assert_array_equal(p.best_response(reward, maximize).policy,
                                              ref.policy)
        # The process uses them where they save gathers: A (S - C) > 2 S.
        used = p._response_classes()
        assert (used is not None) == (A * (p.n_states - rep.size) > 2 * p.n_states)
        if used is not None:
            np.testing.assert_array_equal(used[1], cls)
        # Copies from another start share them (the planner makes one per frame).
        assert p.with_initial(0)._response_classes() is used
        if not time_varying:
            assert p.with_horizon(T + 3)._response_classes() is used
    # Equal at the first step, not at a later one: the state is a class of its own (found
    # with any chunk of steps), and the pass over the classes still gives the plain pass.
    T, A = 6, 3
    succ = np.repeat(rng.integers(0, 4, (T - 1, A, 2, 1)), 3, axis=2)    # states 0-2, 3-5
    succ[3, 1, 4, 0] = (succ[3, 1, 4, 0] + 1) % 6
    p = DecisionProcess.from_successors(succ, np.ones(succ.shape), np.full(6, 1 / 6), T)
    for chunk in (1, 1 << 26):
        rep, cls = _k.successor_classes(*p._kernel_args[:2], p._mask_t, chunk_bytes=chunk)
        np.testing.assert_array_equal(rep, [0, 3, 4])
        np.testing.assert_array_equal(cls, [0, 0, 0, 1, 2, 1])
    classes = (True, cls, np.ascontiguousarray(p._kernel_args[0][:, :, rep]),
               np.ascontiguousarray(p._kernel_args[1][:, :, rep]),
               np.ascontiguousarray(p._mask_t[:, rep]))
    reward = rng.normal(size=(T, 6))
    a = _k.best_response(*p._kernel_args, reward, True, p._mask_t, np.int8)
    b = _k.best_response(*p._kernel_args, reward, True, p._mask_t, np.int8, classes)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    # Distinct states (stochastic lists): one class each, the plain pass.
    p = random_masked_process(rng, 20, 3, 5, 3, False)
    assert _k.successor_classes(*p._kernel_args[:2], p._mask_t)[0].size == 20
    assert p._response_classes() is None
