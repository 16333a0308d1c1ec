"""DecisionProcess: validation, forward and backward passes against brute force."""
import numpy as np
import pytest
from scipy import sparse

from aioc_ros.core import DecisionProcess

from conftest import all_policies, random_process


def dense_P(rng, A, S):
    P = rng.random((A, S, S)) * (rng.random((A, S, S)) < 0.5)
    P[..., 0] += 1e-3
    return P / P.sum(-1, keepdims=True)


def test_best_response_is_optimal_over_all_policies(rng):
    for _ in range(10):
        S, A, T = int(rng.integers(2, 4)), 2, 3
        mask = None
        if rng.random() < 0.5:
            mask = rng.random((S, A)) < 0.7
            mask[np.arange(S), rng.integers(0, A, S)] = True
        p = random_process(rng, S, A, T, mask=mask)
        reward = rng.normal(size=(T, S))
        best = max(p.policy_value(pi, reward) for pi in all_policies(S, A, T, mask))
        worst = min(p.policy_value(pi, reward) for pi in all_policies(S, A, T, mask))
        br = p.best_response(reward)
        assert br.value == pytest.approx(best, abs=1e-12)
        assert p.policy_value(br.policy, reward) == pytest.approx(best, abs=1e-12)
        assert p.best_response(reward, maximize=False).value == pytest.approx(worst, abs=1e-12)
        if mask is not None:
            assert mask[np.arange(S)[None, :], br.policy[:-1]].all()


def test_marginals_match_dense_matrix_products(rng):
    A, S, T = 3, 6, 5
    P = dense_P(rng, A, S)
    p = DecisionProcess(P, rng.dirichlet(np.ones(S)), T)
    pi = rng.integers(0, A, (T, S))
    m = p.marginals(pi)
    ref = [p.initial]
    for t in range(T - 1):
        ref.append(ref[-1] @ P[pi[t], np.arange(S)])
    np.testing.assert_allclose(m, np.array(ref), atol=1e-12)
    np.testing.assert_allclose(m.sum(1), 1.0)
    # A stochastic policy that is one-hot equals the deterministic one.
    onehot = np.eye(A)[pi]
    np.testing.assert_allclose(p.marginals(onehot), m, atol=1e-12)
    # Stochastic mixing of two policies at step 0 only mixes marginals linearly at step 1.
    pi2 = rng.integers(0, A, (T, S))
    mix = 0.3 * np.eye(A)[pi] + 0.7 * np.eye(A)[pi2]
    mix[1:] = np.eye(A)[pi[1:]]
    pi2[1:] = pi[1:]
    np.testing.assert_allclose(p.marginals(mix), 0.3 * m + 0.7 * p.marginals(pi2), atol=1e-12)


def test_dense_sparse_and_successor_forms_agree(rng):
    A, S, T = 2, 5, 4
    P = dense_P(rng, A, S)
    a = DecisionProcess(P, 0, T)
    b = DecisionProcess([sparse.csr_matrix(P[i]) for i in range(A)], 0, T)
    reward = rng.normal(size=(T, S))
    assert a.best_response(reward).value == pytest.approx(b.best_response(reward).value)
    np.testing.assert_allclose(a.transition_matrix(1).toarray(), P[1])
    np.testing.assert_allclose(b.transition_matrix(0).toarray(), P[0])


def test_time_varying_transitions(rng):
    A, S, T = 2, 4, 4
    Ps = np.stack([dense_P(rng, A, S) for _ in range(T - 1)])
    p = DecisionProcess(Ps, rng.dirichlet(np.ones(S)), T)
    assert p.time_varying
    pi = rng.integers(0, A, (T, S))
    m = [p.initial]
    for t in range(T - 1):
        m.append(m[-1] @ Ps[t][pi[t], np.arange(S)])
    np.testing.assert_allclose(p.marginals(pi), np.array(m), atol=1e-12)
    reward = rng.normal(size=(T, S))
    best = max(p.policy_value(q, reward) for q in all_policies(S, A, T))
    assert p.best_response(reward).value == pytest.approx(best)


@pytest.mark.parametrize('make, match', [
    (lambda P: DecisionProcess(P[:, :, :3], 0, 3), 'transitions'),
    (lambda P: DecisionProcess(-P, 0, 3), 'negative'),
    (lambda P: DecisionProcess(P * 0.5, 0, 3), 'sums to'),
    (lambda P: DecisionProcess(np.where(P > 0, np.nan, 0), 0, 3), 'NaN'),
    (lambda P: DecisionProcess(P, 7, 3), 'off the state set'),
    (lambda P: DecisionProcess(P, np.ones(3) / 3, 3), r'initial'),
    (lambda P: DecisionProcess(P, np.array([0.5, 0.5, 0.5, -0.5]), 3), 'initial'),
    (lambda P: DecisionProcess(P, 0, 0), 'horizon'),
    (lambda P: DecisionProcess(P, 0, 3, mask=np.array([[1, 1], [0, 0], [1, 0], [1, 1]])), 'every action masked'),
    (lambda P: DecisionProcess(P, 0, 3, mask=np.ones((3, 2))), 'mask'),
])
def test_bad_input_names_the_argument(make, match):
    P = np.full((2, 4, 4), 0.25)
    with pytest.raises(ValueError, match=match):
        make(P)


def test_masked_rows_may_be_empty_and_are_never_chosen():
    P = np.zeros((2, 3, 3))
    P[0] = np.eye(3)
    P[1, :2] = np.roll(np.eye(3), 1, axis=1)[:2]     # action 1 infeasible in state 2: empty row
    mask = np.array([[1, 1], [1, 1], [1, 0]], bool)
    p = DecisionProcess(P, 0, 4, mask=mask)
    reward = np.tile([0.0, 0.0, 1.0], (4, 1))
    br = p.best_response(reward)
    assert br.value == pytest.approx(2.0)
    assert (br.policy[:, 2] == 0).all()
    with pytest.raises(ValueError, match='reward'):
        p.best_response(np.zeros((3, 3)))
    with pytest.raises(ValueError, match='policy'):
        p.marginals(np.zeros((4, 2), int))
