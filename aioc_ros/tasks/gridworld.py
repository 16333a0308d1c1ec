"""Grid navigation tasks of section 5.1 (Figure 4) as core decision processes.

An N x N grid, cell (x, y) with x, y in 0..N-1 is state ``s = y * N + x``. Four actions, in this
order: north (y+1), south (y-1), east (x+1), west (x-1).

Decisions made here (the paper leaves them open):

* Moves past the border are *masked* (infeasible), not "stay in place": the paper says the robot
  "is unable to move beyond the boundaries", and a mask keeps every feasible action a real move.
* Slips: the intended neighbour with probability ``p_m``; otherwise uniformly one of the *other*
  neighbouring cells the robot can enter (in the grid and, for the learner, not an obstacle).
  With no other enterable neighbour the intended move happens with probability 1.
* The target is absorbing (every action stays) and costs 0; other cells cost
  ``C(s) = theta . phi(s) + eps(s)``, theta ~ U(0, 1)^7 drawn once per experiment run (shared by
  all its tasks, so that there is something to learn across tasks), phi(s) ~ U(0, 1)^7 and
  eps(s) ~ U(0, epsilon) drawn per task.
* Horizon: 2 (N - 1) moves (the most steps needed to reach any cell from any other), so
  T = 2 N - 1 time steps of states.
* Obstacles (embodiment variant b) block only the learner: actions into them are masked and
  slips never enter them. They are drawn so that the free cells stay connected (a cell becomes
  an obstacle only if the free cells remain one component), so the target is always reachable
  for the learner, possibly by a long detour. Start and target are never obstacles.

Features for learning (AIOC, MMP, MaxEnt, BC) are over demonstrator states, 8 per cell:
the 7 cost features zeroed at the target (so that ``w . phi`` can represent the zero target
cost exactly), plus a "not at target" indicator. The indicator's count is the number of steps
before arrival: matching it is what forces the adversary (and MaxEnt's model) to be as
goal-directed as the demonstrator, and its weight is a learnable constant cost per step that
absorbs the mean of theta . phi + eps. Without it the learned cost cannot say that arriving is
good. All features are in [0, 1] and non-negative, as MMP's non-negativity projection needs.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..core import DecisionProcess, Features, StateLoss

N_COST_FEATURES = 7
ACTIONS = ('north', 'south', 'east', 'west')
_DX = np.array([0, 0, 1, -1])
_DY = np.array([1, -1, 0, 0])
FEATURE_NAMES = [f'phi{k}' for k in range(N_COST_FEATURES)] + ['not_at_target']


def grid_horizon(size: int) -> int:
    """T = 2 (N - 1) moves + 1: states at t = 0 .. T-1."""
    return 2 * (size - 1) + 1


def grid_coordinates(size: int) -> np.ndarray:
    """(S, 2) integer (x, y) of every state."""
    s = np.arange(size * size)
    return np.stack([s % size, s // size], axis=1)


def _neighbours(size: int, blocked: Optional[np.ndarray]) -> tuple:
    """(S, 4) neighbour index per direction and whether it can be entered."""
    xy = grid_coordinates(size)
    nx = xy[:, :1] + _DX[None, :]
    ny = xy[:, 1:] + _DY[None, :]
    inside = (nx >= 0) & (nx < size) & (ny >= 0) & (ny < size)
    nb = np.where(inside, np.clip(ny, 0, size - 1) * size + np.clip(nx, 0, size - 1),
                  np.arange(size * size)[:, None])
    enterable = inside if blocked is None else inside & ~blocked[nb]
    return nb, enterable


def grid_successors(size: int, p_match: float, target: Optional[int] = None,
                    blocked: Optional[np.ndarray] = None) -> tuple:
    """Successor lists of the slip dynamics, vectorised over states and actions.

    Returns ``(successors (4, S, K), probabilities (4, S, K), mask (S, 4))`` for
    :meth:`DecisionProcess.from_successors`; K = 1 when ``p_match == 1`` (the core's fast
    deterministic path), else K = 4 (one slot per direction; slots that cannot be entered carry
    probability 0). A state with no enterable neighbour (an isolated free cell, or an obstacle
    cell walled in) gets a feasible self-loop as action 0, since every state needs one action.
    """
    if int(size) != size or size < 2:
        raise ValueError(f'size: need an integer >= 2, got {size!r}')
    if not 0.0 < p_match <= 1.0:
        raise ValueError(f'p_match: must be in (0, 1], got {p_match!r}')
    S = size * size
    if blocked is not None:
        blocked = np.asarray(blocked, dtype=bool)
        if blocked.shape != (S,):
            raise ValueError(f'blocked: expected shape ({S},), got {blocked.shape}')
    nb, ok = _neighbours(size, blocked)                      # (S, 4)
    mask = ok.copy()
    stuck = ~mask.any(axis=1)
    states = np.arange(S)
    if p_match == 1.0:
        succ = np.where(ok, nb, states[:, None]).T[:, :, None].copy()      # (4, S, 1)
        prob = np.ones_like(succ, dtype=float)
    else:
        succ = np.broadcast_to(np.where(ok, nb, states[:, None])[None], (4, S, 4)).copy()
        n_other = ok.sum(axis=1)[None, :] - 1                                # (1, S)
        eye = np.eye(4, dtype=bool)[:, None, :]                              # (a, 1, d)
        slip = np.where(n_other > 0, (1.0 - p_match) / np.maximum(n_other, 1), 0.0)[..., None]
        hit = np.where(n_other > 0, p_match, 1.0)[..., None]
        prob = np.where(eye, hit, np.where(ok[None], slip, 0.0))             # (4, S, 4)
    if stuck.any():
        mask[stuck, 0] = True
        succ[0, stuck, :] = states[stuck, None]
        prob[0, stuck, :] = 0.0
        prob[0, stuck, 0] = 1.0
    if target is not None:
        # Absorbing target: every action stays (and costs 0 from then on).
        mask[target] = True
        succ[:, target, :] = target
        prob[:, target, :] = 0.0
        prob[:, target, 0] = 1.0
    return succ, prob, mask


def grid_process(size: int, p_match: float, start: int, target: int,
                 blocked: Optional[np.ndarray] = None, horizon: Optional[int] = None
                 ) -> DecisionProcess:
    """The navigation process from ``start`` with absorbing ``target``."""
    succ, prob, mask = grid_successors(size, p_match, target, blocked)
    return DecisionProcess.from_successors(succ, prob, start, horizon or grid_horizon(size), mask)


def grid_loss(size: int) -> StateLoss:
    """Euclidean cell distance normalised by its maximum (the diagonal)."""
    xy = grid_coordinates(size).astype(float)
    d = np.sqrt(((xy[:, None, :] - xy[None, :, :]) ** 2).sum(axis=-1))
    return StateLoss(d / d.max())


def grid_features(cell_features: np.ndarray, target: int) -> Features:
    """The 8 learning features: cost features zeroed at the target, plus 'not at target'."""
    phi = np.asarray(cell_features, dtype=float)
    not_target = np.ones(phi.shape[0])
    not_target[target] = 0.0
    return Features(np.column_stack([phi * not_target[:, None], not_target]), FEATURE_NAMES)


def sample_obstacles(rng: np.random.Generator, size: int, count: int, keep_free=()) -> np.ndarray:
    """``count`` obstacle cells (bool (S,)) that leave the free cells connected.

    Random order; a cell is blocked only if the remaining free cells stay one component.
    Repeats passes until the count is reached or no cell can be added (then fewer are placed;
    the caller records the actual number).
    """
    S = size * size
    if not 0 <= count <= S - len(set(keep_free)):
        raise ValueError(f'count: {count} obstacles do not fit a {size}x{size} grid')
    blocked = np.zeros(S, dtype=bool)
    nb, inside = _neighbours(size, None)
    rows = np.repeat(np.arange(S), 4)[inside.ravel()]
    cols = nb.ravel()[inside.ravel()]
    protected = np.zeros(S, dtype=bool)
    protected[list(keep_free)] = True
    placed = 0
    progress = True
    while placed < count and progress:
        progress = False
        for c in rng.permutation(S):
            if placed >= count:
                break
            if blocked[c] or protected[c]:
                continue
            blocked[c] = True
            free = np.flatnonzero(~blocked)
            keep = ~blocked[rows] & ~blocked[cols]
            g = coo_matrix((np.ones(keep.sum()), (rows[keep], cols[keep])), shape=(S, S))
            _, labels = connected_components(g, directed=False)
            if np.unique(labels[free]).size == 1:
                placed += 1
                progress = True
            else:
                blocked[c] = False
    return blocked


@dataclass
class GridTask:
    """One navigation task: processes, loss, features, the true demonstrator and its sample."""

    size: int
    start: int
    target: int
    cost: np.ndarray                    # (S,) true cost C(s), 0 at the target
    cell_features: np.ndarray           # (S, 7)
    features: Features                  # (S, 8) learning features over demonstrator states
    demonstrator: DecisionProcess
    learner: DecisionProcess
    loss: StateLoss
    demonstrator_policy: np.ndarray     # (T, S) optimal finite-horizon policy of the cost
    demonstrator_marginals: np.ndarray  # (T, S) its exact state marginals
    states: np.ndarray                  # (T,) one sampled demonstration
    actions: np.ndarray                 # (T-1,) its actions
    obstacles: np.ndarray               # (S,) bool, cells only the learner cannot enter

    @property
    def horizon(self) -> int:
        return self.demonstrator.horizon


def simulate(process: DecisionProcess, policy: np.ndarray, rng: np.random.Generator) -> tuple:
    """Sample one (states (T,), actions (T-1,)) run of a deterministic (T, S) policy."""
    T = process.horizon
    states = np.empty(T, dtype=np.intp)
    actions = np.empty(T - 1, dtype=np.intp)
    s = int(rng.choice(process.n_states, p=process.initial))
    states[0] = s
    for t in range(T - 1):
        succ = process.successors if not process.time_varying else process.successors[t]
        prob = process.probabilities if not process.time_varying else process.probabilities[t]
        a = int(policy[t, s])
        p = prob[a, s]
        s = int(succ[a, s, rng.choice(p.size, p=p / p.sum())])
        actions[t] = a
        states[t + 1] = s
    return states, actions


def make_task(rng: np.random.Generator, theta: np.ndarray, *, size: int = 9,
              p_demonstrator: float = 0.7, p_learner: float = 0.7, epsilon: float = 1.0,
              n_obstacles: int = 0, loss: Optional[StateLoss] = None) -> GridTask:
    """Draw one task: start and target uniformly (distinct), features, noise, demonstration."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (N_COST_FEATURES,):
        raise ValueError(f'theta: expected shape ({N_COST_FEATURES},), got {theta.shape}')
    if epsilon < 0:
        raise ValueError(f'epsilon: must be >= 0, got {epsilon}')
    S = size * size
    start, target = (int(i) for i in rng.choice(S, size=2, replace=False))
    phi = rng.uniform(0.0, 1.0, size=(S, N_COST_FEATURES))
    cost = phi @ theta + rng.uniform(0.0, epsilon, size=S)
    cost[target] = 0.0
    blocked = (sample_obstacles(rng, size, n_obstacles, keep_free=(start, target))
               if n_obstacles else np.zeros(S, dtype=bool))
    T = grid_horizon(size)
    demo = grid_process(size, p_demonstrator, start, target, None, T)
    learner = grid_process(size, p_learner, start, target, blocked if n_obstacles else None, T)
    policy = demo.best_response(np.broadcast_to(cost, (T, S)), maximize=False).policy
    states, actions = simulate(demo, policy, rng)
    return GridTask(size=size, start=start, target=target, cost=cost, cell_features=phi,
                    features=grid_features(phi, target), demonstrator=demo, learner=learner,
                    loss=loss if loss is not None else grid_loss(size),
                    demonstrator_policy=policy, demonstrator_marginals=demo.marginals(policy),
                    states=states, actions=actions, obstacles=blocked)


def make_tasks(rng: np.random.Generator, n: int, theta: np.ndarray, **kwargs) -> list:
    """``n`` independent tasks sharing theta (and one loss matrix)."""
    loss = grid_loss(kwargs.get('size', 9))
    return [make_task(rng, theta, loss=loss, **kwargs) for _ in range(n)]


def relative_keys(size: int, target: int) -> np.ndarray:
    """(S,) integer key of each cell's offset from the target, shared across tasks (for BC)."""
    xy = grid_coordinates(size)
    d = xy - xy[target]
    return (d[:, 0] + size - 1) * (2 * size - 1) + (d[:, 1] + size - 1)
