"""The compiled MaxEnt soft backward pass against its numpy reference and a brute-force sum."""
import itertools

import numpy as np
import pytest

from aioc_ros.baselines.maxent import fit_maxent, maxent_policy, maxent_terms, soft_backward
from aioc_ros.core import DecisionProcess, Features
from aioc_ros.tasks.gridworld import make_tasks


def _grid_tasks(p, obstacles=0, n=6, seed=0):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(size=7)
    return make_tasks(rng, n, theta, size=7, p_demonstrator=p, p_learner=p, epsilon=1.0,
                      n_obstacles=obstacles)


def _random_process(rng, S, A, T, K, time_varying, masked):
    shape = ((T - 1,) if time_varying else ()) + (A, S, K)
    succ = rng.integers(0, S, size=shape)
    prob = rng.dirichlet(np.ones(K), size=shape[:-1])
    mask = None
    if masked:
        mask = rng.uniform(size=(S, A)) < 0.6
        mask[np.arange(S), rng.integers(0, A, size=S)] = True      # one feasible action each
    return DecisionProcess.from_successors(succ, prob, 0, T, mask)


def _assert_same(process, cost):
    a = soft_backward(process, cost)
    b = soft_backward(process, cost, kernels='numpy')
    assert a.policy.shape == b.policy.shape == (process.horizon, process.n_states,
                                                process.n_actions)
    np.testing.assert_allclose(a.policy, b.policy, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.values, b.values, rtol=1e-12, atol=1e-9)
    assert a.value == pytest.approx(b.value, rel=1e-12, abs=1e-9)
    assert np.allclose(a.policy.sum(axis=2), 1.0)
    assert np.all(a.policy[:, ~process.mask] == 0.0)
    return a


@pytest.mark.parametrize('p', [0.7, 1.0])           # stochastic (K = 4) and deterministic (K = 1)
@pytest.mark.parametrize('scale', [0.0, 1.0, 50.0])  # uniform, soft and nearly hard policies
def test_compiled_soft_backward_matches_numpy_on_grids(p, scale):
    rng = np.random.default_rng(1)
    for x in _grid_tasks(p, obstacles=8 if p == 1.0 else 0, n=3):
        cost = scale * x.features.reward(rng.normal(size=x.features.n_features), x.horizon)
        _assert_same(x.demonstrator, cost)
        _assert_same(x.learner, cost)


@pytest.mark.parametrize('time_varying', [False, True])
@pytest.mark.parametrize('K', [1, 3])
def test_compiled_soft_backward_matches_numpy_on_random_processes(time_varying, K):
    rng = np.random.default_rng(K + 10 * time_varying)
    proc = _random_process(rng, S=11, A=3, T=9, K=K, time_varying=time_varying, masked=True)
    _assert_same(proc, rng.normal(size=(9, 11)) * 3.0)
    # Ties (equal Q-values, scipy separates every maximal term) and a one-step horizon.
    _assert_same(proc, np.zeros((9, 11)))
    one = DecisionProcess.from_successors(proc.successors[0] if time_varying else proc.successors,
                                          proc.probabilities[0] if time_varying
                                          else proc.probabilities, 0, 1, proc.mask)
    _assert_same(one, rng.normal(size=(1, 11)))


def test_soft_value_is_the_log_partition_over_action_sequences():
    # Deterministic dynamics: V_0(s) = log sum over feasible action sequences of exp(-cost of
    # the visited states), by enumeration.
    rng = np.random.default_rng(4)
    S, A, T = 4, 3, 4
    proc = _random_process(rng, S, A, T, K=1, time_varying=True, masked=True)
    cost = rng.normal(size=(T, S))
    for kernels in ('numba', 'numpy'):
        sp = soft_backward(proc, cost, kernels=kernels)
        for s0 in range(S):
            total = []
            for seq in itertools.product(range(A), repeat=T - 1):
                s, c, ok = s0, cost[0, s0], True
                for t, a in enumerate(seq):
                    ok &= bool(proc.mask[s, a])
                    s = int(proc.successors[t, a, s, 0])
                    c += cost[t + 1, s]
                if ok:
                    total.append(-c)
            assert sp.values[s0] == pytest.approx(np.logaddexp.reduce(total), rel=1e-12)


@pytest.mark.parametrize('p', [0.7, 1.0])
def test_nll_gradient_and_fit_agree_between_kernels(p):
    tasks = _grid_tasks(p, obstacles=0, n=8, seed=3)
    rng = np.random.default_rng(5)
    for x in tasks[:3]:
        w = rng.normal(size=x.features.n_features)
        proc = x.demonstrator.with_initial(int(x.states[0]))
        counts = x.features.counts(x.states)
        nll_a, phi_a = maxent_terms(w, proc, x.features, counts, int(x.states[0]))
        nll_b, phi_b = maxent_terms(w, proc, x.features, counts, int(x.states[0]),
                                    kernels='numpy')
        assert nll_a == pytest.approx(nll_b, rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(phi_a, phi_b, rtol=1e-12, atol=1e-9)
    args = ([x.demonstrator for x in tasks], [x.features for x in tasks],
            [x.states for x in tasks])
    a = fit_maxent(*args, max_iter=15)
    b = fit_maxent(*args, max_iter=15, kernels='numpy')
    np.testing.assert_allclose(a.weights, b.weights, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.feature_gap, b.feature_gap, rtol=0, atol=1e-9)
    assert a.objective == pytest.approx(b.objective, rel=1e-12)
    assert a.iterations == b.iterations
    pa = maxent_policy(a.weights, tasks[0].learner, tasks[0].features).policy
    pb = maxent_policy(b.weights, tasks[0].learner, tasks[0].features, kernels='numpy').policy
    np.testing.assert_allclose(pa, pb, rtol=0, atol=1e-9)


def test_unknown_kernels_and_bad_cost_are_rejected():
    x = _grid_tasks(0.7, n=1)[0]
    with pytest.raises(ValueError, match='kernels'):
        soft_backward(x.demonstrator, np.zeros((x.horizon, 49)), kernels='fortran')
    with pytest.raises(ValueError, match='cost'):
        soft_backward(x.demonstrator, np.zeros((x.horizon + 1, 49)))
    with pytest.raises(ValueError, match='kernels'):
        fit_maxent([x.demonstrator], [Features(np.zeros((49, 2)))], [x.states], kernels='c')
