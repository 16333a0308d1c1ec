"""The two task-specific ingredients of the game: an additive state loss and features.

Both are linear maps applied to state marginals, and both have structure worth exploiting:

* :class:`StateLoss` -- ``L[s_demo, s_learner]``, optionally factored through groups of states
  (``L[s_d, s_l] = base[group_d[s_d], group_l[s_l]]``). The camera's squared pan loss depends on
  the pan angle only, so a 305 x 305 matrix is a 61 x 61 one and every payoff product shrinks
  by 25x.
* :class:`Features` -- ``phi[t, s, k]`` dense (stationary or time-varying), and
  :class:`ProductFeatures` for features that are products of a time part and a state part
  (the camera's ``theta * X_t``), which never materialise the (T, S, K) array.

The solver needs from features only ``reward(w)`` (the (T, S) array ``phi . w``) and
``expectation(marginals)`` (``sum_t sum_s m[t, s] phi[t, s]``).
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np


class StateLoss:
    """Additive state loss ``L[s_demo, s_learner]``, possibly factored through state groups.

    Parameters
    ----------
    matrix
        (G_d, G_l) loss between demonstrator and learner groups (or states, without groups).
    demonstrator_groups, learner_groups
        Optional (S_d,) and (S_l,) integer arrays mapping each state to its group (row/column of
        ``matrix``). Without them the matrix is indexed by states directly.
    """

    def __init__(self, matrix, demonstrator_groups: Optional[Sequence[int]] = None,
                 learner_groups: Optional[Sequence[int]] = None):
        L = np.asarray(matrix, dtype=float)
        if L.ndim != 2:
            raise ValueError(f'loss: expected a 2-D matrix, got shape {L.shape}')
        if not np.all(np.isfinite(L)):
            raise ValueError('loss: contains NaN or inf')
        self.matrix = L
        self.demonstrator_groups = _groups('demonstrator_groups', demonstrator_groups, L.shape[0])
        self.learner_groups = _groups('learner_groups', learner_groups, L.shape[1])
        self._sum_d = _one_hot(self.demonstrator_groups, L.shape[0])
        self._sum_l = _one_hot(self.learner_groups, L.shape[1])
        self.n_demonstrator_states = (L.shape[0] if self.demonstrator_groups is None
                                      else self.demonstrator_groups.size)
        self.n_learner_states = (L.shape[1] if self.learner_groups is None
                                 else self.learner_groups.size)

    @property
    def shape(self) -> tuple:
        return self.n_demonstrator_states, self.n_learner_states

    def factors(self) -> Optional[tuple]:
        """``(U, V)`` with ``matrix = U @ V.T`` to rounding, when the group matrix has a rank
        r small enough to pay (r <= min(G_d, G_l) / 4); else None.

        The payoffs then need only r moments per time of each strategy's group marginals
        (the camera's squared pan loss ``(p - p')^2 = p^2 - 2 p p' + p'^2`` has r = 3 of 61):
        ``l[j, k] = sum_t (mdg_k[t] U) . (mlg_j[t] V)``. Kept only when the reconstruction
        is exact to 1e-13 of the largest entry, so the game's values move by rounding only.
        """
        if not hasattr(self, '_factors'):
            self._factors = _low_rank(self.matrix)
        return self._factors

    def transposed(self) -> np.ndarray:
        """The (G_l, G_d) transposed group matrix, contiguous (kept: solves of the same task
        share it)."""
        if getattr(self, '_transposed', None) is None:
            self._transposed = np.ascontiguousarray(self.matrix.T)
        return self._transposed

    def dense(self) -> np.ndarray:
        """The full (S_d, S_l) matrix (for tests and small problems)."""
        L = self.matrix
        if self.demonstrator_groups is not None:
            L = L[self.demonstrator_groups]
        if self.learner_groups is not None:
            L = L[:, self.learner_groups]
        return L

    def reduce_demonstrator(self, marginals: np.ndarray) -> np.ndarray:
        """(T, S_d) marginals -> (T, G_d) group marginals."""
        return marginals if self._sum_d is None else marginals @ self._sum_d

    def reduce_learner(self, marginals: np.ndarray) -> np.ndarray:
        """(T, S_l) marginals -> (T, G_l) group marginals."""
        return marginals if self._sum_l is None else marginals @ self._sum_l

    def expand_demonstrator(self, x: np.ndarray) -> np.ndarray:
        """(T, G_d) per-group values -> (T, S_d) per-state values."""
        return x if self.demonstrator_groups is None else x[:, self.demonstrator_groups]

    def expand_learner(self, x: np.ndarray) -> np.ndarray:
        return x if self.learner_groups is None else x[:, self.learner_groups]

    def learner_cost(self, demonstrator_marginals: np.ndarray) -> np.ndarray:
        """Expected loss of each learner state at each time, ``(L^T md[t])(s_l)``: (T, S_l)."""
        return self.expand_learner(self.reduce_demonstrator(demonstrator_marginals) @ self.matrix)

    def demonstrator_reward(self, learner_marginals: np.ndarray) -> np.ndarray:
        """Expected loss of each demonstrator state at each time, ``(L ml[t])(s_d)``: (T, S_d)."""
        return self.expand_demonstrator(self.reduce_learner(learner_marginals) @ self.matrix.T)

    def expected(self, demonstrator_marginals: np.ndarray, learner_marginals: np.ndarray) -> float:
        """``sum_t md[t] . (L ml[t])``: the exact expected total loss of two marginals."""
        return float(np.sum(self.reduce_demonstrator(demonstrator_marginals)
                            * (self.reduce_learner(learner_marginals) @ self.matrix.T)))


def _low_rank(L: np.ndarray) -> Optional[tuple]:
    if min(L.shape) < 8 or not np.any(L):
        return None
    u, sv, vt = np.linalg.svd(L, full_matrices=False)
    r = int(np.sum(sv > 1e-12 * sv[0]))
    if 4 * r > min(L.shape):
        return None
    U, V = u[:, :r] * sv[:r], vt[:r].T
    if np.max(np.abs(U @ V.T - L)) > 1e-13 * np.max(np.abs(L)):
        return None
    return np.ascontiguousarray(U), np.ascontiguousarray(V)


def _groups(name: str, groups, n_groups: int) -> Optional[np.ndarray]:
    if groups is None:
        return None
    g = np.asarray(groups)
    if g.ndim != 1 or not np.issubdtype(g.dtype, np.integer):
        raise ValueError(f'{name}: expected a 1-D integer array')
    if g.size and (g.min() < 0 or g.max() >= n_groups):
        raise ValueError(f'{name}: group index outside 0..{n_groups - 1}')
    return g.astype(np.intp)


def _one_hot(groups: Optional[np.ndarray], n_groups: int) -> Optional[np.ndarray]:
    # Summing states into groups as one product with a one-hot matrix beats np.add.at.
    if groups is None:
        return None
    m = np.zeros((groups.size, n_groups))
    m[np.arange(groups.size), groups] = 1.0
    return m


class Features:
    """Dense features ``phi[s, k]`` (stationary) or ``phi[t, s, k]`` (time-varying)."""

    def __init__(self, phi, names: Optional[Sequence[str]] = None):
        phi = np.asarray(phi, dtype=float)
        if phi.ndim not in (2, 3):
            raise ValueError(f'features: expected (S, K) or (T, S, K), got shape {phi.shape}')
        if not np.all(np.isfinite(phi)):
            raise ValueError('features: contains NaN or inf')
        self.phi = phi
        self.n_features = phi.shape[-1]
        self.n_states = phi.shape[-2]
        self.horizon = phi.shape[0] if phi.ndim == 3 else None
        self.names = list(names) if names is not None else [f'phi{k}' for k in range(self.n_features)]
        if len(self.names) != self.n_features:
            raise ValueError(f'features: {len(self.names)} names for {self.n_features} features')

    def check(self, horizon: int, n_states: int) -> None:
        if self.n_states != n_states or (self.horizon is not None and self.horizon != horizon):
            raise ValueError(f'features: shape {self.phi.shape} does not fit the demonstrator '
                             f'process (T={horizon}, S={n_states})')

    def reward(self, weights: np.ndarray, horizon: int) -> np.ndarray:
        """``phi[t, s] . w`` as a (T, S) array."""
        r = self.phi @ weights
        return np.broadcast_to(r, (horizon, self.n_states)) if r.ndim == 1 else r

    def expectation(self, marginals: np.ndarray) -> np.ndarray:
        """``sum_t sum_s m[t, s] phi[t, s, :]``: (K,)."""
        if self.phi.ndim == 2:
            return marginals.sum(axis=0) @ self.phi
        return np.einsum('ts,tsk->k', marginals, self.phi)

    def state_factors(self) -> Optional[np.ndarray]:
        """``F`` (S, J) such that the expectation is a function of the moments ``m @ F`` (T, J)
        alone (:meth:`expectation_from_moments`), or None (dense features: not used)."""
        return None

    def expectation_from_moments(self, moments: np.ndarray) -> np.ndarray:
        raise NotImplementedError('dense features have no state factors')

    def reward_factors(self, weights: np.ndarray, horizon: int) -> Optional[tuple]:
        """``(time (T, J), state (S, J))`` with ``reward(weights) = time @ state.T``, or None
        (dense features)."""
        return None

    def counts(self, states: np.ndarray) -> np.ndarray:
        """Empirical ``sum_t phi[t, s_t]`` of one demonstrated state sequence (T,)."""
        states = np.asarray(states)
        if self.phi.ndim == 2:
            return self.phi[states].sum(axis=0)
        return self.phi[np.arange(states.size), states].sum(axis=0)


class ProductFeatures(Features):
    """Features ``phi[t, s, (i, j)] = time[t, i] * state[s, j]`` for selected pairs (i, j).

    The (T, S, K) array is never built: ``reward(w) = state @ W^T @ time^T`` and
    ``expectation(m) = time^T m state`` at the selected pairs, with W the weights scattered into
    an (I, J) matrix.
    """

    def __init__(self, time_features, state_features, pairs: Optional[Sequence[tuple]] = None,
                 names: Optional[Sequence[str]] = None):
        tf = np.asarray(time_features, dtype=float)
        sf = np.asarray(state_features, dtype=float)
        if tf.ndim != 2 or sf.ndim != 2:
            raise ValueError('features: time_features (T, I) and state_features (S, J) must be 2-D')
        if not (np.all(np.isfinite(tf)) and np.all(np.isfinite(sf))):
            raise ValueError('features: contains NaN or inf')
        self.time_features, self.state_features = tf, sf
        I, J = tf.shape[1], sf.shape[1]
        if pairs is None:
            pairs = [(i, j) for i in range(I) for j in range(J)]
        p = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
        if np.any(p[:, 0] >= I) or np.any(p[:, 1] >= J) or np.any(p < 0):
            raise ValueError('features: pair index out of range')
        self.pairs = p
        self.n_features = len(p)
        self.n_states = sf.shape[0]
        self.horizon = tf.shape[0]
        self.phi = None
        self.names = list(names) if names is not None else [f'phi{i}_{j}' for i, j in p]
        if len(self.names) != self.n_features:
            raise ValueError(f'features: {len(self.names)} names for {self.n_features} features')

    def check(self, horizon: int, n_states: int) -> None:
        if self.n_states != n_states or self.horizon != horizon:
            raise ValueError(f'features: built for T={self.horizon}, S={self.n_states}; the '
                             f'demonstrator process has T={horizon}, S={n_states}')

    def _scatter(self, weights: np.ndarray) -> np.ndarray:
        W = np.zeros((self.time_features.shape[1], self.state_features.shape[1]))
        np.add.at(W, (self.pairs[:, 0], self.pairs[:, 1]), weights)
        return W

    def reward(self, weights: np.ndarray, horizon: int) -> np.ndarray:
        return (self.time_features @ self._scatter(weights)) @ self.state_features.T

    def reward_factors(self, weights: np.ndarray, horizon: int) -> tuple:
        return self.time_features @ self._scatter(weights), self.state_features

    def expectation(self, marginals: np.ndarray) -> np.ndarray:
        # States first: (T, S) x (S, J) then (I, T) x (T, J) is T S J + I T J multiplications
        # against I T S + I S J the other way round (the camera: 0.54 M against 1.9 M, once
        # per new adversary strategy); the first product over the reached states only (a
        # deterministic camera policy reaches one state per step).
        from .kernels import reached_product       # kernels load numba: not at import time
        m = np.asarray(marginals, dtype=float)
        return self.expectation_from_moments(reached_product(m, self.state_features))

    def state_factors(self) -> np.ndarray:
        return self.state_features

    def expectation_from_moments(self, moments: np.ndarray) -> np.ndarray:
        """The expectation from the state moments ``m @ state_features`` (T, J)."""
        E = self.time_features.T @ moments                 # (I, J)
        return E[self.pairs[:, 0], self.pairs[:, 1]]

    def counts(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states)
        E = self.time_features[: states.size].T @ self.state_features[states]
        return E[self.pairs[:, 0], self.pairs[:, 1]]

    def dense(self) -> np.ndarray:
        """The full (T, S, K) array (for tests)."""
        return (self.time_features[:, None, self.pairs[:, 0]]
                * self.state_features[None, :, self.pairs[:, 1]])


def as_features(features) -> Features:
    """Accept a Features object or a dense array."""
    return features if isinstance(features, Features) else Features(features)


def as_loss(loss) -> StateLoss:
    """Accept a StateLoss or a dense (S_d, S_l) matrix."""
    return loss if isinstance(loss, StateLoss) else StateLoss(loss)
