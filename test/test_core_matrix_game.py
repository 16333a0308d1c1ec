"""The compiled simplex for small matrix games against HiGHS, and solve_game with each
subgame solver against the exact value."""
import numpy as np
import pytest

import aioc_ros.core.game.subgame as subgame_module
from aioc_ros.core import solve_game, solve_matrix_game
from aioc_ros.core.game import METHODS, SUBGAMES
from aioc_ros.core.matrix_game import PIVOT_LIMIT, solve_small_game

from conftest import random_process
from test_core_game import full_game_value, random_game


def _random_matrix(rng, kind):
    J, K = (int(x) for x in rng.integers(1, 30, 2))
    if kind == 'normal':
        return rng.normal(size=(J, K))
    if kind == 'ties':                      # many equal entries: degenerate pivots
        return np.round(rng.normal(size=(J, K)) * 2)
    if kind == 'binary':
        return rng.integers(0, 2, (J, K)).astype(float)
    if kind == 'duplicates':                # repeated rows and columns, as a double oracle makes
        A = rng.normal(size=(J, K))
        return A[rng.integers(0, J, J)][:, rng.integers(0, K, K)]
    return rng.normal(size=(J, K)) * 1e4 + 1e5   # large offset and scale


@pytest.mark.parametrize('kind', ['normal', 'ties', 'binary', 'duplicates', 'scaled'])
def test_compiled_matrix_game_equals_highs_and_its_mixtures_are_optimal(rng, kind):
    for _ in range(150):
        A = _random_matrix(rng, kind)
        offset = rng.normal(size=A.shape[1]) if rng.random() < 0.5 else None
        res = solve_small_game(A, offset)
        M = A if offset is None else A + offset[None, :]
        value, _, _ = solve_matrix_game(M)
        assert res.success, res.status
        scale = max(1.0, float(np.abs(M).max()))
        assert res.value == pytest.approx(value, abs=1e-9 * scale)
        q, r = res.learner_mixture, res.adversary_mixture
        for x in (q, r):                    # feasible mixtures
            assert np.all(x >= 0)
            assert x.sum() == pytest.approx(1.0, abs=1e-12)
        # ... and optimal: neither side's best reply beats the value.
        assert np.max(q @ M) <= res.value + 1e-9 * scale
        assert np.min(M @ r) >= res.value - 1e-9 * scale


def test_compiled_matrix_game_edge_cases():
    res = solve_small_game(np.full((3, 4), 2.5))            # constant: any mixtures
    assert res.success and res.value == 2.5
    res = solve_small_game(np.array([[3.0, 1.0, 2.0]]))      # one row: the column maximum
    assert res.value == pytest.approx(3.0)
    np.testing.assert_allclose(res.adversary_mixture, [1.0, 0.0, 0.0])
    res = solve_small_game(np.array([[3.0], [1.0], [2.0]]))  # one column: the row minimum
    assert res.value == pytest.approx(1.0)
    np.testing.assert_allclose(res.learner_mixture, [0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match='payoff'):
        solve_small_game(np.zeros((0, 3)))
    with pytest.raises(ValueError, match='offset'):
        solve_small_game(np.zeros((2, 3)), np.zeros(2))


def test_compiled_matrix_game_reports_its_pivot_limit(rng):
    A = rng.normal(size=(20, 20))
    res = solve_small_game(A, max_pivots=1)
    assert res.status == PIVOT_LIMIT and not res.success


@pytest.mark.parametrize('subgame', SUBGAMES)
@pytest.mark.parametrize('method', METHODS)
def test_every_subgame_solver_certifies_the_exact_value(rng, method, subgame):
    for _ in range(10):
        d, l, L, phi, w = random_game(rng)
        exact = full_game_value(d, l, L, phi, w)
        trace = []
        res = solve_game(d, l, L, phi, w, tol=1e-10, method=method, subgame=subgame,
                         callback=lambda *a: trace.append(a))
        assert res.converged, res.message
        for _, lower, _, upper in trace:
            assert lower - 1e-9 <= exact <= upper + 1e-9
        assert res.lower - 1e-9 <= res.value <= res.upper + 1e-9
        assert res.value == pytest.approx(exact, abs=1e-8)


def test_subgame_solvers_agree_on_larger_games_with_pruning_and_warm_starts(rng):
    for _ in range(3):
        T, S = 8, 15
        d, l = random_process(rng, S, 3, T), random_process(rng, S, 3, T)
        L, phi = rng.random((S, S)), rng.normal(size=(T, S, 3))
        w = 0.03 * rng.normal(size=3)
        runs = {sg: solve_game(d, l, L, phi, w, tol=1e-9, subgame=sg) for sg in SUBGAMES}
        values = [r.value for r in runs.values()]
        np.testing.assert_allclose(values, values[0], atol=1e-7)
        # Sets made under one solver warm-start another (the HiGHS model is rebuilt from the
        # stored payoffs when needed), also with pruning.
        for sg in SUBGAMES:
            warm = solve_game(d, l, L, phi, 2 * w, tol=1e-9, subgame=sg, max_strategies=4,
                              warm_start=runs['compiled' if sg == 'highs' else 'highs'].strategies)
            cold = solve_game(d, l, L, phi, 2 * w, tol=1e-9, subgame='highs')
            assert warm.value == pytest.approx(cold.value, abs=1e-7)


def test_a_failed_compiled_solve_falls_back_to_highs(rng, monkeypatch):
    def failing(A, psi, max_pivots, pivot_tol, check_tol, q, r, warm, rows, basis):
        return PIVOT_LIMIT, np.nan, max_pivots
    monkeypatch.setattr(subgame_module, '_simplex', failing)
    for _ in range(5):
        d, l, L, phi, w = random_game(rng)
        res = solve_game(d, l, L, phi, w, tol=1e-10, subgame='compiled')
        assert res.converged
        assert res.value == pytest.approx(full_game_value(d, l, L, phi, w), abs=1e-8)


def test_compiled_matrix_game_warm_starts_give_the_same_solution(rng):
    """A warm start from the game before a row and a column joined (as in the double oracle),
    or any list of rows at all, changes the pivots, never the solution."""
    for trial in range(200):
        J, K = (int(x) for x in rng.integers(2, 40, 2))
        A = rng.normal(size=(J, K)) if trial % 2 else np.round(rng.normal(size=(J, K)))
        offset = rng.normal(size=K)
        before = solve_small_game(A[:-1, :-1], offset[:-1])
        cold = solve_small_game(A, offset)
        warm = solve_small_game(A, offset, warm_start=before.basic_rows)
        junk = solve_small_game(A, offset, warm_start=rng.integers(-3, J + 3, 6))
        value = solve_matrix_game(A + offset[None, :])[0]
        for res in (cold, warm, junk):
            assert res.success
            assert res.value == pytest.approx(value, abs=1e-9 * max(1.0, np.abs(A).max()))
            M = A + offset[None, :]
            assert np.max(res.learner_mixture @ M) <= res.value + 1e-9
            assert np.min(M @ res.adversary_mixture) >= res.value - 1e-9
