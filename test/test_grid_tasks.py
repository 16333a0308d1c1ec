"""Grid navigation tasks: dynamics, masks, obstacles, loss and the demonstrator's optimality."""
import numpy as np
import pytest

from aioc_ros.tasks.gridworld import (grid_coordinates, grid_horizon, grid_loss, grid_process,
                                      grid_successors, make_task, relative_keys, sample_obstacles)


def _dense(process):
    return np.stack([process.transition_matrix(a).toarray() for a in range(process.n_actions)])


@pytest.mark.parametrize('p', [1.0, 0.7, 0.5])
def test_rows_sum_to_one_and_slips_go_to_neighbours(p):
    N = 5
    proc = grid_process(N, p, start=0, target=12)
    P = _dense(proc)                                  # (A, S, S)
    xy = grid_coordinates(N)
    manhattan = np.abs(xy[:, None, :] - xy[None, :, :]).sum(-1)
    for a in range(4):
        for s in range(N * N):
            row = P[a, s]
            assert row.sum() == pytest.approx(1.0)
            if s == 12:
                assert row[12] == 1.0                 # absorbing target
                continue
            if not proc.mask[s, a]:
                continue
            support = np.flatnonzero(row > 0)
            assert np.all(manhattan[s, support] == 1), (a, s, support)
            intended = s + [N, -N, 1, -1][a]
            assert row[intended] == pytest.approx(p)
    # Moves past the border are masked: corner 0 = (0, 0) can go north and east only.
    assert proc.mask[0].tolist() == [True, False, True, False]


def test_deterministic_dynamics_use_single_successor():
    succ, prob, mask = grid_successors(4, 1.0)
    assert succ.shape == (4, 16, 1) and np.all(prob == 1.0)


def test_obstacles_block_only_learner_and_stay_connected():
    rng = np.random.default_rng(3)
    theta = rng.uniform(size=7)
    task = make_task(rng, theta, size=7, p_demonstrator=1.0, p_learner=0.7, n_obstacles=25)
    obs = task.obstacles
    assert obs.sum() == 25 and not obs[task.start] and not obs[task.target]
    P = _dense(task.learner)
    free = np.flatnonzero(~obs)
    # No feasible learner action from a free cell can land on an obstacle.
    for a in range(4):
        rows = P[a][free][task.learner.mask[free, a]]
        assert rows[:, obs].sum() == 0
    # Any learner policy stays off obstacles.
    policy = np.argmax(task.learner.mask, axis=1)[None, :].repeat(task.horizon, 0)
    m = task.learner.marginals(policy)
    assert m[:, obs].sum() == pytest.approx(0.0)
    blocked = sample_obstacles(np.random.default_rng(0), 6, 20, keep_free=(0, 35))
    assert blocked.sum() == 20


def test_loss_normalised_euclidean():
    L = grid_loss(4).dense()
    assert L.max() == pytest.approx(1.0) and np.allclose(np.diag(L), 0.0)
    assert L[0, 1] == pytest.approx(1 / (3 * np.sqrt(2)))


def test_demonstrator_is_optimal_and_sample_is_feasible():
    rng = np.random.default_rng(0)
    theta = rng.uniform(size=7)
    task = make_task(rng, theta, size=6, p_demonstrator=0.7, p_learner=0.7, epsilon=1.0)
    T, S = task.horizon, 36
    assert T == grid_horizon(6) == 11
    cost = np.broadcast_to(task.cost, (T, S))
    best = task.demonstrator.policy_value(task.demonstrator_policy, cost)
    assert task.cost[task.target] == 0.0
    for _ in range(30):
        # Random feasible deterministic policies never beat the demonstrator's.
        r = rng.random((T, S, 4)) * task.demonstrator.mask
        other = r.argmax(axis=2)
        assert task.demonstrator.policy_value(other, cost) >= best - 1e-9
    P = _dense(task.demonstrator)
    for t, a in enumerate(task.actions):
        assert P[a, task.states[t], task.states[t + 1]] > 0
    assert np.allclose(task.demonstrator_marginals.sum(axis=1), 1.0)
    # The learning features: 7 cost features zeroed at the target plus 'not at target'.
    phi = task.features.phi
    assert phi.shape == (S, 8) and np.all(phi[task.target] == 0)
    assert np.all(np.delete(phi[:, 7], task.target) == 1)


def test_relative_keys_shared_across_targets():
    k1, k2 = relative_keys(5, 0), relative_keys(5, 6)
    # Cell 1 relative to target 0 equals cell 7 relative to target 6 (one step east).
    assert k1[1] == k2[7] and k1[0] == k2[6]


def test_bad_input():
    with pytest.raises(ValueError):
        grid_successors(1, 0.7)
    with pytest.raises(ValueError):
        grid_successors(4, 0.0)
    with pytest.raises(ValueError):
        make_task(np.random.default_rng(0), np.ones(3))
