"""solve_game against the exact value of the full payoff matrix, bounds, Theorem 1."""
import numpy as np
import pytest

from aioc_ros.core import (Demonstration, Features, ProductFeatures, StateLoss, fit_lp,
                           solve_game, solve_matrix_game)

from conftest import all_policies, random_process


def full_game_value(d, l, L, phi, w):
    """min_q max_r over ALL deterministic policies of both players."""
    Sd, Sl, T = d.n_states, l.n_states, d.horizon
    md = np.array([d.marginals(p) for p in all_policies(Sd, d.n_actions, T, d.mask)])
    ml = np.array([l.marginals(p) for p in all_policies(Sl, l.n_actions, T, l.mask)])
    loss = np.einsum('jts,kta,as->jk', ml, md, L)           # ml_j[t] . (L^T md_k[t])
    psi = np.einsum('kts,ts->k', md, np.broadcast_to(phi @ w, (T, Sd)))
    return solve_matrix_game(loss + psi[None, :])[0]


def random_game(rng):
    T = int(rng.integers(2, 4))
    Sd, Sl = (int(x) for x in rng.integers(2, 4, 2))
    Ad, Al = (int(x) for x in rng.integers(2, 3, 2))
    d = random_process(rng, Sd, Ad, T, K=int(rng.integers(1, 3)))
    l = random_process(rng, Sl, Al, T, K=int(rng.integers(1, 3)))
    L = rng.random((Sd, Sl))
    phi = rng.normal(size=(T, Sd, 2)) if rng.random() < 0.5 else rng.normal(size=(Sd, 2))
    w = rng.normal(size=2) * 2
    return d, l, L, phi, w


def test_double_oracle_value_equals_full_payoff_matrix_value(rng):
    errors = []
    for _ in range(40):
        d, l, L, phi, w = random_game(rng)
        res = solve_game(d, l, L, phi, w, tol=1e-10)
        exact = full_game_value(d, l, L, phi, w)
        assert res.converged, res.message
        assert res.lower - 1e-9 <= exact <= res.upper + 1e-9
        errors.append(abs(res.value - exact))
    assert max(errors) < 1e-8


def test_bounds_bracket_the_value_at_every_iteration(rng):
    for _ in range(10):
        d, l, L, phi, w = random_game(rng)
        exact = full_game_value(d, l, L, phi, w)
        trace = []
        solve_game(d, l, L, phi, w, tol=1e-10, callback=lambda *a: trace.append(a))
        assert trace
        for _, lower, _, upper in trace:
            assert lower - 1e-9 <= exact <= upper + 1e-9


def test_markov_policy_has_the_mixture_marginals_and_value(rng):
    for _ in range(10):
        d, l, L, phi, w = random_game(rng)
        res = solve_game(d, l, L, phi, w, tol=1e-10)
        np.testing.assert_allclose(l.marginals(res.learner_policy), res.learner_marginals, atol=1e-12)
        np.testing.assert_allclose(res.learner_policy.sum(-1), 1.0)
        loss = float(np.sum(res.adversary_marginals * (res.learner_marginals @ L.T)))
        assert loss == pytest.approx(res.expected_loss, abs=1e-9)
        np.testing.assert_allclose(res.adversary_marginals.sum(1), 1.0)


def test_warm_start_and_pruning_keep_the_value(rng):
    for _ in range(8):
        d, l, L, phi, w = random_game(rng)
        first = solve_game(d, l, L, phi, w, tol=1e-10)
        w2 = w + rng.normal(size=w.size)
        cold = solve_game(d, l, L, phi, w2, tol=1e-10)
        warm = solve_game(d, l, L, phi, w2, tol=1e-10, warm_start=first.strategies)
        pruned = solve_game(d, l, L, phi, w2, tol=1e-10, warm_start=first.strategies, max_strategies=2)
        assert warm.value == pytest.approx(cold.value, abs=1e-8)
        assert pruned.value == pytest.approx(cold.value, abs=1e-8)


def test_factored_loss_and_product_features_equal_their_dense_forms(rng):
    T, Sd, Sl = 4, 6, 4
    d = random_process(rng, Sd, 3, T)
    l = random_process(rng, Sl, 2, T)
    gd, gl = rng.integers(0, 3, Sd), rng.integers(0, 3, Sl)
    base = rng.random((3, 3))
    loss = StateLoss(base, gd, gl)
    feats = ProductFeatures(rng.normal(size=(T, 3)), rng.normal(size=(Sd, 2)),
                            pairs=[(0, 0), (1, 1), (2, 0)])
    w = rng.normal(size=3)
    a = solve_game(d, l, loss, feats, w, tol=1e-10)
    b = solve_game(d, l, loss.dense(), Features(feats.dense()), w, tol=1e-10)
    assert a.value == pytest.approx(b.value, abs=1e-9)
    m = d.marginals(rng.integers(0, 3, (T, Sd)))
    np.testing.assert_allclose(feats.expectation(m), Features(feats.dense()).expectation(m))
    states = rng.integers(0, Sd, T)
    np.testing.assert_allclose(feats.counts(states), Features(feats.dense()).counts(states))


def test_low_rank_loss_payoffs_from_moments_keep_the_full_payoff_matrix_value(rng):
    """A grouped loss of low rank (squared distance between 12 positions: rank 3) is used
    through its factors U V^T (r moments per time instead of 12 group marginals); the value
    stays that of the full payoff matrix over all deterministic policies, and that of the
    reference (numpy, group sums)."""
    for _ in range(15):
        d, l, _, phi, w = random_game(rng)
        x = rng.normal(size=12)
        loss = StateLoss((x[:, None] - x[None, :]) ** 2,
                         rng.integers(0, 12, d.n_states), rng.integers(0, 12, l.n_states))
        U, V = loss.factors()
        assert U.shape == V.shape == (12, 3)
        res = solve_game(d, l, loss, phi, w, tol=1e-10)
        assert res.strategies.factored and res.converged
        exact = full_game_value(d, l, loss.dense(), phi, w)
        assert res.lower - 1e-9 <= exact <= res.upper + 1e-9
        assert res.value == pytest.approx(exact, abs=1e-8)
        ref = solve_game(d, l, loss, phi, w, tol=1e-10, kernels='numpy')
        assert not ref.strategies.factored
        assert res.value == pytest.approx(ref.value, abs=1e-8)
    assert StateLoss(rng.random((12, 12))).factors() is None       # full rank: group path


def test_theorem_1_rich_features_make_the_learner_the_loss_minimiser(rng):
    """Indicator features of (t, s) pin the demonstrator's marginals: the equilibrium learner
    is then the best response to the true demonstrator (Fisher consistency)."""
    for _ in range(5):
        T, Sd, Sl = 3, 3, 3
        d = random_process(rng, Sd, 2, T)
        l = random_process(rng, Sl, 2, T)
        L = rng.random((Sd, Sl))
        phi = np.eye(T * Sd).reshape(T, Sd, T * Sd)        # phi[t, s] = e_(t, s)
        true_policy = rng.integers(0, 2, (T, Sd))
        md_true = d.marginals(true_policy)
        demo = Demonstration(d, l, L, phi, Features(phi).expectation(md_true))
        fitted = fit_lp([demo], bound=100.0, tol=1e-10)
        assert fitted.converged
        assert np.abs(fitted.feature_gap).max() < 1e-8      # features matched exactly
        res = solve_game(d, l, L, phi, fitted.weights, tol=1e-10)
        optimal = l.best_response(md_true @ L, maximize=False).value
        achieved = float(np.sum(md_true * (res.learner_marginals @ L.T)))
        assert achieved == pytest.approx(optimal, abs=1e-7)


@pytest.mark.parametrize('kwargs, match', [
    (dict(weights=np.zeros(3)), 'weights'),
    (dict(weights=np.array([np.nan, 0.0])), 'weights'),
    (dict(loss=np.zeros((2, 2))), 'loss'),
    (dict(features=np.zeros((5, 2))), 'features'),
    (dict(tol=0.0), 'tol'),
])
def test_bad_game_input_names_the_argument(rng, kwargs, match):
    d = random_process(rng, 3, 2, 3)
    l = random_process(rng, 2, 2, 3)
    args = dict(demonstrator=d, learner=l, loss=np.zeros((3, 2)), features=np.zeros((3, 2)),
                weights=np.zeros(2))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        solve_game(**args)
    with pytest.raises(ValueError, match='horizon'):
        solve_game(d, random_process(rng, 2, 2, 4), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(2))


def test_matrix_game_known_value():
    # Matching pennies with an offset: value 0.5, uniform strategies.
    v, q, r = solve_matrix_game(np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert v == pytest.approx(0.5)
    np.testing.assert_allclose(q, [0.5, 0.5])
    np.testing.assert_allclose(r, [0.5, 0.5])


def test_warm_start_across_horizons_keeps_the_value(rng):
    """Strategy sets of a longer or shorter task are only candidates: the value is the same."""
    d = random_process(rng, 3, 2, 4)
    l = random_process(rng, 3, 2, 4)
    L, phi, w = rng.random((3, 3)), rng.normal(size=(3, 2)), rng.normal(size=2)
    long = solve_game(d.with_horizon(6), l.with_horizon(6), L, phi, w, tol=1e-10)
    for T in (2, 4, 8):
        cold = solve_game(d.with_horizon(T), l.with_horizon(T), L, phi, w, tol=1e-10)
        warm = solve_game(d.with_horizon(T), l.with_horizon(T), L, phi, w, tol=1e-10,
                          warm_start=long.strategies)
        assert warm.value == pytest.approx(cold.value, abs=1e-8)
        assert warm.learner_policy.shape == (T, 3, 2)


def test_iteration_limit_with_pruning_returns_a_consistent_certificate(rng):
    """Stopped by max_iter right after a pruning, the result still describes its own
    strategies: marginals, expected loss and value all come from the returned mixtures."""
    checked = 0
    for _ in range(10):
        T, Sd, Sl = 6, 8, 7
        d, l = random_process(rng, Sd, 3, T), random_process(rng, Sl, 3, T)
        L, phi, w = rng.random((Sd, Sl)), rng.normal(size=(T, Sd, 3)), rng.normal(size=3)
        for max_iter in range(2, 9):
            res = solve_game(d, l, L, phi, w, tol=1e-12, max_iter=max_iter, max_strategies=2)
            if res.converged:
                continue
            checked += 1
            assert res.lower <= res.upper + 1e-9
            np.testing.assert_allclose(l.marginals(res.learner_policy), res.learner_marginals,
                                       atol=1e-12)
            loss = float(np.sum(res.adversary_marginals * (res.learner_marginals @ L.T)))
            assert loss == pytest.approx(res.expected_loss, abs=1e-9)
            psi = float(np.sum(res.adversary_marginals * (phi @ w)))
            assert loss + psi == pytest.approx(res.value, abs=1e-7)
    assert checked >= 10
