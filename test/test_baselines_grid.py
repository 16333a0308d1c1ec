"""MMP, MaxEnt (ours and the irl-maxent package) and BC on small grid tasks."""
import numpy as np
import pytest

from aioc_ros.baselines.bc import bc_policy, fit_bc
from aioc_ros.baselines.maxent import (fit_maxent, fit_maxent_package, maxent_package_policy,
                                       maxent_policy, soft_backward)
from aioc_ros.baselines.mmp import augmented_loss, fit_mmp, mmp_objective_terms, mmp_policy
from aioc_ros.core import DecisionProcess, Features, ProductFeatures, StateLoss
from aioc_ros.tasks.gridworld import make_tasks, relative_keys


@pytest.fixture(scope='module')
def tasks():
    rng = np.random.default_rng(7)
    theta = rng.uniform(size=7)
    return make_tasks(rng, 24, theta, size=5, p_demonstrator=0.8, p_learner=0.8, epsilon=0.5)


def _test_loss(tasks, policy_of):
    return np.mean([x.loss.expected(x.demonstrator_marginals, x.learner.marginals(policy_of(x)))
                    for x in tasks])


def test_mmp_improves_objective_and_loss(tasks):
    train, test = tasks[:12], tasks[12:]
    res = fit_mmp([x.demonstrator for x in train], [x.features for x in train],
                  [x.states for x in train], train[0].loss, l2=1e-2, max_iter=40)
    assert res.objective < res.history['objective'][0] - 1e-3
    assert np.all(res.weights >= 0)
    trained = _test_loss(test, lambda x: mmp_policy(res.weights, x.learner, x.features).policy)
    untrained = _test_loss(test, lambda x: mmp_policy(np.zeros(8), x.learner, x.features).policy)
    assert trained < untrained


def test_mmp_is_generic_time_varying_features_and_grouped_loss():
    # A camera-like process: 3 'pan' levels x 2 'velocity' states, loss on the pan group only.
    rng = np.random.default_rng(0)
    S, A, T = 6, 3, 7
    succ = rng.integers(0, S, size=(A, S, 2))
    prob = np.full((A, S, 2), 0.5)
    proc = DecisionProcess.from_successors(succ, prob, 0, T)
    groups = np.arange(S) // 2
    loss = StateLoss(np.abs(np.subtract.outer(np.arange(3), np.arange(3))) / 2.0, groups, groups)
    feats = ProductFeatures(rng.uniform(size=(T, 2)), rng.uniform(size=(S, 3)))
    states = [rng.integers(0, S, size=T) for _ in range(3)]
    res = fit_mmp([proc] * 3, feats, states, loss, max_iter=20)
    assert res.weights.shape == (6,)

    def F(w):                   # MMP's objective (mmp.py), from its per-demonstration terms
        hinge = [mmp_objective_terms(w, proc, feats, feats.counts(s),
                                     augmented_loss(loss, s, S))[0] for s in states]
        return float(np.mean(hinge) + 0.5 * 1e-2 * w @ w)
    # The problem lets F fall below its start: the best step along one weight (w >= 0) does.
    F0 = F(np.zeros(6))
    line = min(F(t * np.eye(6)[k]) for k in range(6) for t in np.linspace(0, 1, 21))
    assert F0 - line > 0.01
    # The fit does at least as well as that line search; its reported F is F at its w.
    assert F(res.weights) == pytest.approx(res.objective, abs=1e-9)
    assert res.objective <= line + 1e-9
    assert mmp_policy(res.weights, proc, feats).policy.shape == (T, S)
    with pytest.raises(ValueError):
        fit_mmp([proc], feats, [np.zeros(T + 1, int)], loss)


def test_soft_backward_is_a_policy_and_sharpens_to_best_response(tasks):
    x = tasks[0]
    T = x.horizon
    sp = soft_backward(x.demonstrator, np.broadcast_to(x.cost, (T, 25)))
    assert np.allclose(sp.policy.sum(axis=2), 1.0)
    assert np.all(sp.policy[:, ~x.demonstrator.mask] == 0)
    sharp = soft_backward(x.demonstrator, 200 * np.broadcast_to(x.cost, (T, 25)))
    br = x.demonstrator.best_response(np.broadcast_to(x.cost, (T, 25)), maximize=False)
    m_soft = x.demonstrator.marginals(sharp.policy)
    m_br = x.demonstrator.marginals(br.policy)
    cost = np.broadcast_to(x.cost, (T, 25))
    assert np.sum(m_soft * cost) == pytest.approx(np.sum(m_br * cost), rel=1e-3)


def test_maxent_improves_nll_and_loss(tasks):
    train, test = tasks[:12], tasks[12:]
    res = fit_maxent([x.demonstrator for x in train], [x.features for x in train],
                     [x.states for x in train], max_iter=40)
    assert res.objective < res.history['objective'][0] - 1e-2
    trained = _test_loss(test, lambda x: maxent_policy(res.weights, x.learner, x.features).policy)
    untrained = _test_loss(test, lambda x: maxent_policy(np.zeros(8), x.learner, x.features).policy)
    assert trained < untrained


def test_irl_maxent_package_side_by_side(tasks):
    train, test = tasks[:8], tasks[12:]
    res = fit_maxent_package([x.demonstrator for x in train], [x.features for x in train],
                             [x.states for x in train], [x.target for x in train], max_iter=10)
    assert np.all(np.isfinite(res.weights))
    pol = maxent_package_policy(res.weights, test[0].learner, test[0].features, test[0].target)
    assert pol.shape == (test[0].horizon, 25, 4) and np.allclose(pol.sum(axis=2), 1.0)
    trained = _test_loss(test, lambda x: maxent_package_policy(res.weights, x.learner,
                                                               x.features, x.target))
    untrained = _test_loss(test, lambda x: maxent_package_policy(np.zeros(8), x.learner,
                                                                 x.features, x.target))
    assert trained < untrained


def test_bc_recovers_deterministic_demonstrator_on_seen_states():
    # One fixed task, deterministic dynamics, a stationary deterministic demonstrator.
    rng = np.random.default_rng(1)
    S, A, T = 8, 2, 10
    succ = rng.integers(0, S, size=(A, S, 1))
    proc = DecisionProcess.from_successors(succ, np.ones((A, S, 1)), 0, T)
    delta = rng.integers(0, A, size=S)
    feats = Features(rng.uniform(size=(S, 3)))
    keys = np.arange(S)
    runs = []
    for s0 in range(S):
        p = proc.with_initial(s0)
        states = [s0]
        for _ in range(T - 1):
            states.append(int(succ[delta[states[-1]], states[-1], 0]))
        runs.append((p, np.array(states), delta[np.array(states[:-1])]))
    model = fit_bc([r[0] for r in runs], feats, [r[1] for r in runs], [r[2] for r in runs],
                   [keys] * S)
    pi = bc_policy(model, proc, feats, keys)
    seen = np.unique(np.concatenate([r[1][:-1] for r in runs]))
    assert np.array_equal(pi[0, seen].argmax(axis=1), delta[seen])
    assert np.allclose(pi[0, seen].max(axis=1), 1.0)


def test_bc_on_grid_runs_and_beats_uniform(tasks):
    train, test = tasks[:12], tasks[12:]
    model = fit_bc([x.demonstrator for x in train], [x.features for x in train],
                   [x.states for x in train], [x.actions for x in train],
                   [relative_keys(5, x.target) for x in train])
    trained = _test_loss(test, lambda x: bc_policy(model, x.learner, x.features,
                                                   relative_keys(5, x.target)))
    uniform = _test_loss(test, lambda x: np.broadcast_to(
        x.learner.mask / x.learner.mask.sum(1, keepdims=True), (x.horizon, 25, 4)))
    assert trained < uniform


@pytest.mark.parametrize('fit', ['mmp', 'maxent'])
def test_both_feature_matching_baselines_refuse_the_same_bad_demonstrations(tasks, fit):
    # One check serves both (baselines._common.checked_demonstrations).
    x = tasks[0]
    run = ((lambda p, f, s, **kw: fit_mmp(p, f, s, x.loss, **kw)) if fit == 'mmp'
           else fit_maxent)
    good = x.states
    cases = [
        (([], x.features, []), {}, 'at least one demonstration'),
        (([x.demonstrator], x.features, [good, good]), {}, 'expected 1 sequences'),
        (([x.demonstrator], x.features, [good.astype(float)]), {}, 'integer states'),
        (([x.demonstrator], x.features, [good[:-1]]), {}, 'integer states'),
        (([x.demonstrator], x.features, [np.full_like(good, x.demonstrator.n_states)]), {},
         'integer states'),
        (([x.demonstrator], x.features, [good]), {'l2': -1.0}, f'fit_{fit}: need l2 >= 0'),
        (([x.demonstrator], x.features, [good]), {'max_iter': 0}, f'fit_{fit}: need'),
    ]
    for args, kw, message in cases:
        with pytest.raises(ValueError, match=message):
            run(*args, **kw)
