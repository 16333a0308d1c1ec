"""Maximum causal entropy IRL (Ziebart et al. 2010), finite horizon, on core processes; and an
adapter that runs the PyPI ``irl-maxent`` package on the same tasks.

Ours (:func:`fit_maxent`): for the cost ``c_t(s) = phi_t(s) . w`` the soft backward pass

    V_{T-1}(s) = -c_{T-1}(s),   Q_t(s, a) = -c_t(s) + sum_s' P(s'|s, a) V_{t+1}(s'),
    V_t(s) = logsumexp_a Q_t(s, a),   pi_t(a|s) = exp(Q_t(s, a) - V_t(s))

(infeasible actions masked out), a compiled loop over the process's successor lists
(:mod:`aioc_ros.core.soft_kernels`; ``kernels='numpy'`` runs the vectorised numpy reference over
:meth:`DecisionProcess.expected_next`); forward marginals give ``Phi(pi)``. The
state-only negative log-likelihood of a demonstration is ``w . c_n + V_0(s_n,0)`` (exact for
deterministic dynamics; for stochastic dynamics it differs from the causal likelihood of the
unobserved actions by a term that does not depend on w in expectation), its gradient is
``c_n - Phi_n(pi)``, i.e. the likelihood ascends along ``Phi(pi) - c`` (solver-math.md).
AdaGrad descent with L2, best iterate kept.

The package (:func:`fit_maxent_package`): ``irl-maxent`` 0.1.0 implements *stationary,
infinite-horizon* MaxEnt on a single MDP with dense ``p_transition[from, to, action]`` and a set
of terminal states (its backward pass iterates ``2 |S|`` times, its forward pass until the
visitation frequencies converge, with terminal states made absorbing-with-no-mass). Its causal
variant (``irl_causal``) uses ``np.float``, removed in numpy 1.24, and fails on this numpy, so
we use its plain MaxEnt (Ziebart et al. 2008) functions. Differences from ours, on purpose:
no horizon (trajectories are truncated at the first arrival at the target, which is the
package's terminal state), a stationary policy, the non-causal backward pass (wrong in
principle for stochastic dynamics), and several tasks (each with its own MDP) handled by summing
the package's per-task gradients ``e_features - features^T e_svf`` and stepping the package's
own optimiser once per iteration. Infeasible actions are given all-zero transition rows, which
the package's passes treat as zero-probability actions. Its reward is ``features . theta``, so
``theta = -w`` in our cost convention.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np
from scipy.special import logsumexp

from ._common import checked_demonstrations
from ..core import DecisionProcess, Features, as_features
from ..core import soft_kernels as _sk
from ..core._blas import one_blas_thread
from ..core.descent import adagrad_minimize
from ..core.kernels import check_kernels


@dataclass
class SoftPolicy:
    """A soft-optimal (MaxEnt) stochastic policy."""

    policy: np.ndarray   # (T, S, A)
    values: np.ndarray   # (S,) soft value V_0 (log partition) at t = 0
    value: float         # initial . V_0


def soft_backward(process: DecisionProcess, cost: np.ndarray, *,
                  kernels: str = 'numba') -> SoftPolicy:
    """Finite-horizon soft value iteration for a state cost (T, S).

    ``kernels='numpy'`` runs the numpy reference instead of the compiled loop (same result to
    rounding)."""
    T, S, A = process.horizon, process.n_states, process.n_actions
    cost = np.asarray(cost, dtype=float)
    if cost.shape != (T, S):
        raise ValueError(f'cost: expected shape (T, S) = {(T, S)}, got {cost.shape}')
    if check_kernels(kernels) == 'numba':
        tv = process.time_varying
        succ, prob = process.successors, process.probabilities
        pi, v = _sk.soft_backward(succ if tv else succ[None], prob if tv else prob[None], tv,
                                  cost, process.mask.T)
        return SoftPolicy(pi, v, float(process.initial @ v))
    mask = process.mask.T                                  # (A, S)
    pi = np.empty((T, S, A))
    # The last step's action has no effect: uniform over feasible actions.
    pi[T - 1] = (mask / mask.sum(axis=0, keepdims=True)).T
    v = -cost[T - 1]
    for t in range(T - 2, -1, -1):
        q = -cost[t][None, :] + process.expected_next(v, t)   # (A, S)
        q = np.where(mask, q, -np.inf)
        v = logsumexp(q, axis=0)
        pi[t] = np.exp(q - v[None, :]).T
    return SoftPolicy(pi, v, float(process.initial @ v))


@dataclass
class MaxEntResult:
    """Result of :func:`fit_maxent` / :func:`fit_maxent_package`."""

    weights: np.ndarray       # cost weights w (cost = phi . w)
    objective: float          # mean NLL (+ l2) at the best w
    iterations: int
    converged: bool
    message: str
    feature_gap: np.ndarray   # mean (Phi(pi) - c) at the best w
    history: dict = field(repr=False, default_factory=dict)
    fit_time: float = 0.0


def maxent_terms(weights: np.ndarray, process: DecisionProcess, features: Features,
                 counts: np.ndarray, start: int, *, kernels: str = 'numba') -> tuple:
    """NLL ``w . c + V_0(s_0)`` and ``Phi(pi)`` of one demonstration."""
    sp = soft_backward(process, features.reward(weights, process.horizon), kernels=kernels)
    phi = features.expectation(process.marginals(sp.policy, kernels=kernels))
    return float(weights @ counts + sp.values[start]), phi


def fit_maxent(processes: Sequence[DecisionProcess], features: Union[Features, Sequence[Features]],
               states: Sequence[np.ndarray], *, l2: float = 1e-3, step_size: float = 0.5,
               max_iter: int = 100, weights0: Optional[np.ndarray] = None, gtol: float = 1e-4,
               ftol: float = 1e-7, patience: int = 20, kernels: str = 'numba') -> MaxEntResult:
    """Maximum causal entropy IRL by AdaGrad on the mean state-only NLL.

    Each process's initial distribution is replaced by its demonstration's first state for
    the expected features (MaxEnt conditions on the observed start). ``kernels='numpy'`` runs
    the passes' numpy reference (same weights to rounding).
    """
    check_kernels(kernels)
    procs, feats, seqs, K = checked_demonstrations('fit_maxent', processes, features, states,
                                                   l2, step_size, max_iter)
    counts, starts = [], []
    for f, s in zip(feats, seqs):
        counts.append(f.counts(s))
        starts.append(int(s[0]))
    procs = [p.with_initial(s0) for p, s0 in zip(procs, starts)]
    w0 = np.zeros(K) if weights0 is None else np.array(weights0, dtype=float)
    c_mean = np.mean(counts, axis=0)

    def nll_and_gradient(w: np.ndarray):
        nll, phis = zip(*(maxent_terms(w, p, f, c, s0, kernels=kernels)
                          for p, f, c, s0 in zip(procs, feats, counts, starts)))
        gap = np.mean(phis, axis=0) - c_mean
        # The gradient of the NLL is c - Phi(pi).
        return float(np.mean(nll) + 0.5 * l2 * w @ w), -gap + l2 * w, {'feature_gap': gap}

    res = adagrad_minimize(nll_and_gradient, w0, step_size=step_size, max_iter=max_iter,
                           gtol=gtol, ftol=ftol, patience=patience)
    return MaxEntResult(weights=res.x, objective=res.fun, iterations=res.iterations,
                        converged=res.converged, message=res.message,
                        feature_gap=res.info.get('feature_gap', np.zeros(K)),
                        history=res.history, fit_time=res.time)


def maxent_policy(weights: np.ndarray, process: DecisionProcess, features, *,
                  kernels: str = 'numba') -> SoftPolicy:
    """MaxEnt's prediction under ``process`` (the learner's dynamics): the soft policy of
    cost ``phi . w``."""
    features = as_features(features)
    features.check(process.horizon, process.n_states)
    return soft_backward(process, features.reward(np.asarray(weights, float), process.horizon),
                         kernels=kernels)


# -- the PyPI irl-maxent package, side by side -------------------------------------------------

def _package_transitions(process: DecisionProcess, terminal: int) -> np.ndarray:
    """``p_transition[from, to, action]`` for the package: infeasible actions get all-zero rows
    (zero probability in its passes). The terminal keeps its A self-loops: its partition value
    then grows as A^k in the package's backward pass (an implicit per-step discount of log A,
    which keeps the non-terminal partition values from outgrowing it at w = 0). Keeping a single
    self-loop instead makes the package's first gradients ~20x larger and its default step
    diverge (NaN) on these grids."""
    P = np.stack([process.transition_matrix(a).toarray() for a in range(process.n_actions)],
                 axis=2)
    s_idx, a_idx = np.nonzero(~process.mask)
    P[s_idx, :, a_idx] = 0.0
    return P


def truncate_at(states: np.ndarray, terminal: int) -> np.ndarray:
    """The trajectory up to and including its first visit of ``terminal``."""
    states = np.asarray(states)
    hit = np.flatnonzero(states == terminal)
    return states[: hit[0] + 1] if hit.size else states


# The package's passes are dense (S, S) mat-vecs (A per sweep; 2 S sweeps backward, forward until
# the visitation frequencies settle). They run on one BLAS thread whatever the backend: joblib's
# workers already have one (loky sets OPENBLAS_NUM_THREADS to cores / jobs), and a second thread
# bought nothing on a 2-core machine (size 15: 119 vs 118 ms a pass) while it would compete with
# the other worker wherever the limit is not set (--jobs 1 next to other work, a custom cluster).
@one_blas_thread
def fit_maxent_package(processes: Sequence[DecisionProcess], features: Sequence[Features],
                       states: Sequence[np.ndarray], terminals: Sequence[int], *,
                       lr0: float = 0.2, max_iter: int = 50, eps: float = 1e-4,
                       eps_svf: float = 1e-5) -> MaxEntResult:
    """The ``irl-maxent`` package's MaxEnt (2008) over several MDPs (see the module docstring).

    ``features`` must be stationary (S, K); ``terminals`` is each task's terminal state (the
    grid's target). Steps ``irl_maxent.optimizer.Sga(linear_decay(lr0))`` on the summed
    (mean) gradient, normalised by the package's ``normalize_grad()``, until the parameters
    change by less than ``eps`` or ``max_iter``.
    """
    from irl_maxent import maxent as M
    from irl_maxent import optimizer as O
    from irl_maxent.trajectory import Trajectory

    procs = list(processes)
    N = len(procs)
    if N == 0:
        raise ValueError('processes: need at least one demonstration')
    feats = [as_features(f) for f in features]
    if len(feats) != N or len(states) != N or len(terminals) != N:
        raise ValueError('fit_maxent_package: one features/states/terminal per process')
    t0 = time.perf_counter()
    data = []
    for p, f, s, term in zip(procs, feats, states, terminals):
        if f.phi is None or f.phi.ndim != 2:
            raise ValueError('fit_maxent_package: the package needs stationary (S, K) features')
        P = _package_transitions(p, int(term))
        s = truncate_at(s, term)
        # The package's Trajectory wants (from, action, to) triples; actions are not used.
        traj = Trajectory([(int(a), 0, int(b)) for a, b in zip(s[:-1], s[1:])]
                          or [(int(s[0]), 0, int(s[0]))])
        e_feat = M.feature_expectation_from_trajectories(f.phi, [traj])
        p_init = M.initial_probabilities_from_trajectories(p.n_states, [traj])
        data.append((P, f.phi, [int(term)], e_feat, p_init))
    K = feats[0].n_features
    theta = O.Constant(0.0)(K)
    optim = O.Sga(lr=O.linear_decay(lr0=lr0)).normalize_grad()
    optim.reset(theta)
    hist = {'gradient_norm': []}
    converged, message = False, f'max_iter={max_iter} reached'
    it = 0
    grad = np.zeros(K)
    # The package's plain Sga on raw gradients (feature counts of tens of steps) overshoots
    # on the first step and underflows exp(reward) to 0/0 = NaN from N = 13 on; its own
    # normalize_grad() wrapper (unit-norm steps, linearly decaying) is stable on every grid.
    for it in range(1, max_iter + 1):
        old = theta.copy()
        grad = np.zeros(K)
        for P, phi, term, e_feat, p_init in data:
            e_svf = M.compute_expected_svf(P, p_init, term, phi @ theta, eps_svf)
            grad += e_feat - phi.T @ e_svf
        grad /= N
        hist['gradient_norm'].append(float(np.linalg.norm(grad)))
        optim.step(grad)
        if np.max(np.abs(theta - old)) < eps:
            converged, message = True, 'parameter change below eps (package criterion)'
            break
    return MaxEntResult(weights=-theta.copy(), objective=float('nan'), iterations=it,
                        converged=converged, message=message, feature_gap=-grad,
                        history={k: np.asarray(v) for k, v in hist.items()},
                        fit_time=time.perf_counter() - t0)


@one_blas_thread
def maxent_package_policy(weights: np.ndarray, process: DecisionProcess, features,
                          terminal: int) -> np.ndarray:
    """The package's stationary MaxEnt policy of cost ``phi . w`` under ``process``, as a
    (T, S, A) policy for the core's forward pass."""
    from irl_maxent import maxent as M
    features = as_features(features)
    P = _package_transitions(process, int(terminal))
    with np.errstate(invalid='ignore', divide='ignore'):
        pa = M.local_action_probabilities(P, [int(terminal)], -(features.phi @ weights))
    pa = np.where(np.isfinite(pa), pa, 0.0) * process.mask
    z = pa.sum(axis=1, keepdims=True)
    uniform = process.mask / process.mask.sum(axis=1, keepdims=True)
    pa = np.where(z > 0, pa / np.where(z > 0, z, 1.0), uniform)
    return np.broadcast_to(pa, (process.horizon,) + pa.shape)
