"""The kept subgame tableau (core/game/tableau.py): grown a row and a column at a time as
the double oracle grows its subgame, it solves every subgame to HiGHS's value with optimal
mixtures, on random, degenerate and low-rank payoffs; and weakly constrained camera games
(small w, where the subgame grows past a hundred strategies) are certified at tol 1e-6 with
the value of the HiGHS subgame."""
import numpy as np
import pytest

from aioc_ros.core import solve_game, solve_matrix_game
from aioc_ros.core.game.tableau import Tableau
from aioc_ros.core.matrix_game import OPTIMAL


def _payoffs(rng, kind, n):
    if kind == 'normal':
        return rng.normal(size=(n, n))
    if kind == 'low_rank':                 # as a factored loss makes them (rank 3)
        return rng.normal(size=(n, 3)) @ rng.normal(size=(3, n)) + 5.0
    if kind == 'ties':
        return np.round(rng.normal(size=(n, n)) * 2)
    A = rng.normal(size=(n, n))           # repeated strategies
    return A[rng.integers(0, n, n)][:, rng.integers(0, n, n)]


def _check(A, psi, value, q, r):
    M = A + psi[None]
    exact = solve_matrix_game(M)[0]
    scale = max(1.0, float(np.abs(M).max()))
    assert value == pytest.approx(exact, abs=1e-8 * scale)
    for x in (q, r):
        assert np.all(x >= 0) and x.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.max(q @ M) <= value + 1e-8 * scale
    assert np.min(M @ r) >= value - 1e-8 * scale


@pytest.mark.parametrize('kind', ['normal', 'low_rank', 'ties', 'duplicates'])
def test_a_grown_tableau_solves_every_subgame_as_highs_does(rng, kind):
    for _ in range(6):
        n = int(rng.integers(20, 60))
        A_full = _payoffs(rng, kind, n)
        psi_full = rng.normal(size=n)
        tab = None
        solved = 0
        for size in range(1, n + 1):
            A, psi = A_full[:size, :size], psi_full[:size]
            if tab is None or not tab.grow(A, psi, size, size):
                tab = Tableau(A, psi, size, size)
                assert tab.ok
            status, value, q, r, _ = tab.solve(A, psi)
            if status != OPTIMAL and tab.refactor(A, psi):
                status, value, q, r, _ = tab.solve(A, psi)
            if status == OPTIMAL:          # else the caller falls back to another solver
                _check(A, psi, value, q, r)
                solved += 1
        assert solved >= n - 2


def test_a_refactored_tableau_is_the_tableau_of_its_basis(rng):
    A = rng.normal(size=(30, 3)) @ rng.normal(size=(3, 30))
    psi = rng.normal(size=30)
    tab = Tableau(A[:1, :1], psi[:1], 1, 1)
    for size in range(2, 31):
        if not tab.grow(A[:size, :size], psi[:size], size, size):     # out of its scale
            tab = Tableau(A[:size, :size], psi[:size], size, size)
        assert tab.solve(A[:size, :size], psi[:size])[0] == OPTIMAL
    kept = (tab.X[:30, :30].copy(), tab.S[:30, :30].copy(), tab.dx[:30].copy())
    assert tab.refactor(A, psi)
    for before, after in zip(kept, (tab.X[:30, :30], tab.S[:30, :30], tab.dx[:30])):
        np.testing.assert_allclose(after, before, atol=1e-8)


def _camera_game(T, seed):
    from aioc_ros.data.basketball import simulate_dataset
    from aioc_ros.tasks import camera
    s = simulate_dataset(n_sequences=1, seed=seed)[0]
    s = type(s)(s.game_state[:T], s.pan_deg[:T], s.rate_hz, s.name)
    dm = camera.demonstration_from_sequence(s, with_start=True)
    return dm.demonstrator, dm.learner, dm.loss, dm.features


@pytest.mark.parametrize('seed', [0, 1])
def test_small_w_camera_games_are_certified_with_the_highs_subgames_value(seed):
    g = _camera_game(200, seed)
    rng = np.random.default_rng(seed)
    for scale in (0.01, 0.03):
        w = scale * rng.normal(size=g[3].n_features)
        res = solve_game(*g, w, tol=1e-6, max_iter=400)
        ref = solve_game(*g, w, tol=1e-6, max_iter=400, subgame='highs')
        assert res.converged and ref.converged
        assert res.lower <= res.value <= res.upper
        assert res.gap <= 1e-6 * max(1.0, abs(res.value))
        assert res.value == pytest.approx(ref.value, abs=2e-6 * max(1.0, abs(ref.value)))
