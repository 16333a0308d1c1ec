"""Behavioural cloning: a per-state action classifier from demonstrated state-action pairs.

States of different tasks are comparable only through a task-supplied *key* per state (for the
grid: the cell's offset from the target, so that "two cells west of the target" is the same
situation in every task). The classifier is

* the empirical action distribution of the key, where the key was seen in training, and
* for unseen keys (or when every seen action is infeasible for the executing process) a
  feature-based fallback: a conditional logit over actions with scores
  ``beta . E[phi(S') | s, a]`` (the expected features of where the action leads, under the
  executing process), fitted by L-BFGS on the demonstrated pairs.

No planning and no dynamics model beyond one step: that is the point of the baseline. It learns
from pairs recorded under the demonstrator's dynamics and is executed under the learner's.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp

from ..core import DecisionProcess, Features, as_features


@dataclass
class BCResult:
    """Result of :func:`fit_bc`."""

    counts: dict               # key -> (A,) action counts
    weights: np.ndarray        # (K,) conditional-logit fallback weights beta
    n_pairs: int
    n_actions: int
    info: dict = field(default_factory=dict)


def _successor_features(process: DecisionProcess, phi: np.ndarray) -> np.ndarray:
    """E[phi(S') | s, a] for every state and action: (S, A, K), stationary features."""
    return np.stack([process.expected_next(phi[:, k]) for k in range(phi.shape[1])],
                    axis=-1).transpose(1, 0, 2)


def _stationary(features: Features) -> np.ndarray:
    if features.phi is None or features.phi.ndim != 2:
        raise ValueError('bc: the feature fallback needs stationary (S, K) features')
    return features.phi


def fit_bc(processes: Sequence[DecisionProcess], features: Union[Features, Sequence[Features]],
           states: Sequence[np.ndarray], actions: Sequence[np.ndarray],
           keys: Sequence[np.ndarray], *, l2: float = 1e-2) -> BCResult:
    """Count actions per key and fit the conditional-logit fallback.

    ``states[n]`` (T_n,) and ``actions[n]`` (T_n - 1,) are one demonstration; ``keys[n]`` (S,)
    maps each state of process n to a hashable integer key shared across tasks.
    """
    procs = list(processes)
    N = len(procs)
    if N == 0:
        raise ValueError('processes: need at least one demonstration')
    feats = [as_features(f) for f in (features if isinstance(features, (list, tuple))
                                      else [features] * N)]
    if not (len(feats) == len(states) == len(actions) == len(keys) == N):
        raise ValueError('fit_bc: one features/states/actions/keys entry per process')
    A = procs[0].n_actions
    counts: dict = {}
    X, y, feasible = [], [], []
    for p, f, s, a, k in zip(procs, feats, states, actions, keys):
        s, a, k = np.asarray(s), np.asarray(a), np.asarray(k)
        if a.shape != (s.size - 1,):
            raise ValueError(f'actions: expected {s.size - 1} actions, got shape {a.shape}')
        if k.shape != (p.n_states,):
            raise ValueError(f'keys: expected ({p.n_states},), got {k.shape}')
        if np.any(~p.mask[s[:-1], a]):
            raise ValueError('actions: a demonstrated action is infeasible in its process')
        sk = k[s[:-1]]
        for key, act in zip(sk.tolist(), a.tolist()):
            c = counts.setdefault(key, np.zeros(A))
            c[act] += 1.0
        X.append(_successor_features(p, _stationary(f))[s[:-1]])      # (n, A, K)
        y.append(a)
        feasible.append(p.mask[s[:-1]])
    X = np.concatenate(X)
    y = np.concatenate(y)
    M = np.concatenate(feasible)
    K = X.shape[-1]
    rows = np.arange(y.size)

    def nll(beta):
        z = np.where(M, X @ beta, -np.inf)                 # (n, A)
        lse = logsumexp(z, axis=1)
        p = np.exp(z - lse[:, None])
        f = float(np.sum(lse - z[rows, y]) / y.size + 0.5 * l2 * beta @ beta)
        g = (np.einsum('na,nak->k', p, X) - X[rows, y].sum(axis=0)) / y.size + l2 * beta
        return f, g

    opt = minimize(nll, np.zeros(K), jac=True, method='L-BFGS-B')
    return BCResult(counts=counts, weights=opt.x, n_pairs=int(y.size), n_actions=A,
                    info={'fallback_nll': float(opt.fun), 'n_keys': len(counts)})


def bc_policy(model: BCResult, process: DecisionProcess, features, keys: np.ndarray) -> np.ndarray:
    """The cloned policy under ``process`` (the learner's) as a stationary (T, S, A) policy."""
    features = as_features(features)
    keys = np.asarray(keys)
    if keys.shape != (process.n_states,):
        raise ValueError(f'keys: expected ({process.n_states},), got {keys.shape}')
    if process.n_actions != model.n_actions:
        raise ValueError(f'process: {process.n_actions} actions, the model has {model.n_actions}')
    mask = process.mask
    z = np.where(mask, _successor_features(process, _stationary(features)) @ model.weights, -np.inf)
    pi = np.exp(z - logsumexp(z, axis=1, keepdims=True))
    for s, key in enumerate(keys.tolist()):
        c = model.counts.get(key)
        if c is not None:
            c = c * mask[s]
            if c.sum() > 0:
                pi[s] = c / c.sum()
    return np.broadcast_to(pi, (process.horizon,) + pi.shape)
