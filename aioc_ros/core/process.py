"""Finite-horizon decision processes with sparse successor lists.

A process has S states, A actions and a horizon of T time steps (states at t = 0 .. T-1, so
T-1 transitions). Transitions are stored as successor lists: for each action a and state s the
K most likely next states ``successors[a, s, k]`` with probabilities ``probabilities[a, s, k]``
(padding entries have probability 0). In the tasks of this package K is between 1 and 4, so a
backward or forward step costs O(A S K) instead of O(A S^2).

Transitions may be time-varying: arrays of shape (T-1, A, S, K).

The two passes every solver here is built from:

* :meth:`DecisionProcess.marginals` -- forward pass: the state marginals (T, S) of a
  deterministic time-varying policy (T, S) or a stochastic one (T, S, A).
* :meth:`DecisionProcess.best_response` -- backward pass: the deterministic time-varying policy
  that maximises (or minimises) a time-varying state reward (T, S), by value iteration.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import numpy as np
from scipy import sparse

from . import kernels as _k
from .low_rank import LowRankReward

ArrayLike = Union[np.ndarray, list, tuple]

_PROB_ATOL = 1e-8


def _check_finite(name: str, x: np.ndarray) -> None:
    if not np.all(np.isfinite(x)):
        raise ValueError(f'{name}: contains NaN or inf')


@dataclass(frozen=True)
class BestResponse:
    """A deterministic time-varying policy and its value from the initial distribution."""

    policy: np.ndarray   # (T, S) int action per time and state
    value: float         # expected total reward (or cost) from the initial distribution
    values: np.ndarray   # (S,) value of each state at t = 0


class DecisionProcess:
    """A finite-horizon Markov decision process (no rewards: those come per query).

    Parameters
    ----------
    transitions
        Dense ``P[a, s, s']`` of shape (A, S, S) or time-varying (T-1, A, S, S); or a list of A
        scipy sparse (S, S) matrices. Converted once to successor lists.
    initial
        Initial state distribution (S,), or one state index.
    horizon
        Number of time steps T >= 1.
    mask
        Optional (S, A) boolean array, True where the action is feasible. Rows of infeasible
        actions may be all zero. Every state needs at least one feasible action.
    """

    def __init__(self, transitions, initial, horizon: int, mask: Optional[ArrayLike] = None):
        successors, probabilities = _successor_lists(transitions)
        self._init(successors, probabilities, initial, horizon, mask)

    @classmethod
    def from_successors(cls, successors: ArrayLike, probabilities: ArrayLike, initial,
                        horizon: int, mask: Optional[ArrayLike] = None) -> 'DecisionProcess':
        """Build from successor lists directly: arrays (A, S, K) or time-varying (T-1, A, S, K)."""
        self = cls.__new__(cls)
        succ = np.asarray(successors)
        if not np.issubdtype(succ.dtype, np.integer):
            raise ValueError(f'successors: must be integer state indices, got {succ.dtype}')
        self._init(succ, np.asarray(probabilities, dtype=float), initial, horizon, mask)
        return self

    # -- construction and validation -------------------------------------------------------

    def _init(self, succ: np.ndarray, prob: np.ndarray, initial, horizon, mask) -> None:
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f'horizon: must be a positive integer, got {horizon!r}')
        self.horizon = T = int(horizon)
        if succ.shape != prob.shape:
            raise ValueError(f'successors/probabilities: shapes differ, {succ.shape} vs {prob.shape}')
        if succ.ndim == 4:
            if succ.shape[0] != T - 1:
                raise ValueError(f'transitions: time-varying transitions need T-1 = {T - 1} '
                                 f'steps, got {succ.shape[0]}')
        elif succ.ndim != 3:
            raise ValueError(f'transitions: expected (A, S, K) or (T-1, A, S, K), got {succ.shape}')
        A, S = succ.shape[-3], succ.shape[-2]
        if A < 1 or S < 1:
            raise ValueError(f'transitions: need at least one action and one state, got A={A}, S={S}')
        self.n_actions, self.n_states = A, S
        _check_finite('transitions', prob)
        if np.any(prob < 0):
            raise ValueError('transitions: negative probabilities')
        if np.any((succ < 0) | (succ >= S)):
            raise ValueError(f'transitions: successor index outside 0..{S - 1}')

        if mask is None:
            feasible = np.ones((S, A), dtype=bool)
        else:
            feasible = np.asarray(mask, dtype=bool)
            if feasible.shape != (S, A):
                raise ValueError(f'mask: expected shape (S, A) = {(S, A)}, got {feasible.shape}')
        dead = np.flatnonzero(~feasible.any(axis=1))
        if dead.size:
            raise ValueError(f'mask: state {int(dead[0])} has every action masked')
        row_sums = prob.sum(axis=-1)                        # (..., A, S)
        ok = np.isclose(row_sums, 1.0, atol=1e-6) | ~feasible.T
        if not np.all(ok):
            bad = np.argwhere(~ok)[0]
            raise ValueError(f'transitions: row {tuple(int(i) for i in bad)} (…, action, state) '
                             f'sums to {float(row_sums[tuple(bad)]):.6g}, not 1')
        # Infeasible rows may be empty; make them self-loops so passes never lose mass.
        if not feasible.all():
            a_idx, s_idx = np.nonzero(~feasible.T)
            succ = succ.copy()
            prob = prob.copy()
            succ[..., a_idx, s_idx, :] = s_idx[:, None]
            prob[..., a_idx, s_idx, :] = 0.0
            prob[..., a_idx, s_idx, 0] = 1.0
        self.successors = np.ascontiguousarray(succ, dtype=np.intp)
        self.probabilities = np.ascontiguousarray(prob, dtype=float)
        self.mask = feasible
        self._mask_t = np.ascontiguousarray(feasible.T)     # (A, S), for the compiled pass
        self._any_masked = not feasible.all()
        self._penalty = np.where(feasible.T, 0.0, -np.inf)  # (A, S), added to Q when maximising
        self._deterministic = self.successors.shape[-1] == 1
        self._next_state = self.successors[..., 0].copy() if self._deterministic else None
        # With several successors a CSR mat-vec over all (a, s) rows beats a gather + einsum.
        self._csr = None if self._deterministic else [
            self._stacked_csr(self.successors[t], self.probabilities[t])
            for t in range(T - 1)] if self.successors.ndim == 4 else \
            self._stacked_csr(self.successors, self.probabilities)
        self.initial = _initial_distribution(initial, S)
        self._rows = np.arange(S)
        # The compiled passes take every process as time-varying; a stationary one is a
        # (1, A, S, K) view with tv=False.
        tv = self.successors.ndim == 4
        self._kernel_args = (self.successors if tv else self.successors[None],
                             self.probabilities if tv else self.probabilities[None], tv)

    def _response_classes(self) -> Optional[tuple]:
        """The compiled backward pass's successor classes (:func:`kernels.successor_classes`),
        found on first use; None where they would not pay: a class saves A gathers per step
        for each state beyond its first and costs two per state, so they are used when
        ``A (S - C) > 2 S``."""
        cached = self.__dict__.get('_classes')
        if cached is None:
            succ, prob, _ = self._kernel_args
            rep, cls = _k.successor_classes(succ, prob, self._mask_t)
            S, A = self.n_states, self.n_actions
            cached = (True, cls, np.ascontiguousarray(succ[:, :, rep]),
                      np.ascontiguousarray(prob[:, :, rep]),
                      np.ascontiguousarray(self._mask_t[:, rep])) \
                if A * (S - rep.size) > 2 * S else ()
            self._classes = cached
        return cached or None

    @staticmethod
    def _stacked_csr(succ: np.ndarray, prob: np.ndarray) -> sparse.csr_matrix:
        A, S, K = succ.shape
        indptr = np.arange(0, A * S * K + 1, K)
        return sparse.csr_matrix((prob.ravel(), succ.ravel(), indptr), shape=(A * S, S))

    @property
    def time_varying(self) -> bool:
        return self.successors.ndim == 4

    def __repr__(self) -> str:
        return (f'DecisionProcess(S={self.n_states}, A={self.n_actions}, T={self.horizon}, '
                f'K={self.successors.shape[-1]}, time_varying={self.time_varying})')

    def with_initial(self, initial) -> 'DecisionProcess':
        """The same dynamics from another initial distribution (shares the transition arrays,
        and the successor classes: found here once for every copy, e.g. the planner's one
        per frame)."""
        self._response_classes()
        other = self.__class__.__new__(self.__class__)
        other.__dict__.update(self.__dict__)
        other.initial = _initial_distribution(initial, self.n_states)
        return other

    def with_horizon(self, horizon: int) -> 'DecisionProcess':
        """The same stationary dynamics over another horizon."""
        if self.time_varying:
            raise ValueError('with_horizon: only for stationary transitions')
        other = DecisionProcess.from_successors(self.successors, self.probabilities,
                                                self.initial, horizon, self.mask)
        if '_classes' in self.__dict__:          # stationary lists: the same classes
            other._classes = self._classes
        return other

    def _step(self, t: int):
        if self.successors.ndim == 4:
            return self.successors[t], self.probabilities[t]
        return self.successors, self.probabilities

    def transition_matrix(self, action: int, t: int = 0) -> sparse.csr_matrix:
        """P[action] at step t as a sparse (S, S) matrix (for inspection and tests)."""
        succ, prob = self._step(t)
        S = self.n_states
        rows = np.repeat(self._rows, succ.shape[-1])
        return sparse.csr_matrix((prob[action].ravel(), (rows, succ[action].ravel())), shape=(S, S))

    # -- the two passes --------------------------------------------------------------------

    def expected_next(self, values: np.ndarray, t: int = 0,
                      out: Optional[np.ndarray] = None) -> np.ndarray:
        """E[V(s') | s, a] for every action and state: (A, S), written into ``out`` if given."""
        if out is None:
            out = np.empty((self.n_actions, self.n_states))
        if self._deterministic:
            succ = self._next_state[t] if self.successors.ndim == 4 else self._next_state
            return values.take(succ, out=out)
        csr = self._csr[t] if self.successors.ndim == 4 else self._csr
        out.fill(0.0)
        _csr_matvec(csr, values, out.reshape(-1))
        return out

    def best_response(self, reward: np.ndarray, maximize: bool = True, *,
                      kernels: str = 'numba', policy_dtype=np.intp) -> BestResponse:
        """Best deterministic time-varying policy for a state reward (T, S), by value iteration.

        ``reward``: a (T, S) array or a :class:`~aioc_ros.core.low_rank.LowRankReward` (its
        factors expanded one step at a time by the compiled pass, never as a (T, S) array).

        ``maximize=False`` minimises (the reward is then a cost). The value counts the reward of
        every visited state, t = 0 .. T-1, from the initial distribution. Ties go to the lowest
        action index, so the result is reproducible. ``kernels='numpy'`` runs the reference
        implementation instead of the compiled loop (same result to rounding).
        ``policy_dtype``: the policy's integer type (the solver's strategy sets keep int8
        policies: a camera policy is then 129 kB, not 1 MB to allocate and convert).
        """
        T, S = self.horizon, self.n_states
        low_rank = isinstance(reward, LowRankReward)
        if not low_rank:
            reward = np.asarray(reward, dtype=float)
        if reward.shape != (T, S):
            raise ValueError(f'reward: expected shape (T, S) = {(T, S)}, got {reward.shape}')
        if policy_dtype is not np.intp:
            dt = np.dtype(policy_dtype)
            if dt.kind not in 'iu' or np.iinfo(dt).max < self.n_actions - 1:
                raise ValueError(f'policy_dtype: {dt} cannot hold the actions 0..'
                                 f'{self.n_actions - 1}')
        if _k.check_kernels(kernels) == 'numba':
            policy, values = _k.best_response(*self._kernel_args, reward, maximize, self._mask_t,
                                              policy_dtype, self._response_classes())
            return BestResponse(policy, float(self.initial @ values), values)
        if low_rank:
            reward = reward.toarray()
        sign = 1.0 if maximize else -1.0
        r = reward if maximize else -reward
        # Q-values and their maxima of every step are kept and the argmax found once at the
        # end, with A vectorised comparisons over (T, S) instead of T small strided argmaxes.
        A = self.n_actions
        q_all = np.empty((T, A, S))
        best = np.empty((T, S))
        value = r[T - 1].copy()
        penalty = self._penalty if self._any_masked else None
        for t in range(T - 2, -1, -1):
            q = self.expected_next(value, t, out=q_all[t])
            if penalty is not None:
                q += penalty
            np.maximum.reduce(q, axis=0, out=best[t])      # the ufunc: no wrapper overhead
            value = best[t] + r[t]
        # At the last step the action has no effect: take the first feasible one.
        q_all[T - 1] = np.where(self.mask.T, 0.0, -np.inf)
        best[T - 1] = 0.0
        policy = np.full((T, S), A - 1, dtype=policy_dtype)
        for a in range(A - 2, -1, -1):          # descending, so ties go to the lowest action
            policy[q_all[:, a, :] >= best] = a
        return BestResponse(policy, sign * float(self.initial @ value), sign * value)

    def marginals(self, policy: np.ndarray, *, kernels: str = 'numba') -> np.ndarray:
        """State marginals (T, S) of a deterministic (T, S) or stochastic (T, S, A) policy.

        ``kernels='numpy'`` runs the reference implementation instead of the compiled loop.
        """
        T, S, A = self.horizon, self.n_states, self.n_actions
        policy = np.asarray(policy)
        if _k.check_kernels(kernels) == 'numba' and policy.shape in ((T, S), (T, S, A)):
            if policy.ndim == 2 and policy.dtype.kind not in 'iu':   # issubdtype costs 2 us
                raise ValueError('policy: a deterministic policy must hold integer actions')
            return _k.marginals(*self._kernel_args, self.initial, policy)
        m = np.empty((T, S))
        m[0] = self.initial
        rows = self._rows
        if policy.shape == (T, S):
            if not np.issubdtype(policy.dtype, np.integer):
                raise ValueError('policy: a deterministic policy must hold integer actions')
            # Gather every step's successors and probabilities under the policy in one call;
            # the sequential part is then one bincount per step.
            a = policy[: T - 1]
            if self.successors.ndim == 4:
                steps = np.arange(T - 1)[:, None]
                nxt = self.successors[steps, a, rows]                  # (T-1, S, K)
                prob = self.probabilities[steps, a, rows]
            else:
                nxt = self.successors[a, rows]
                prob = self.probabilities[a, rows]
            if self._deterministic:
                nxt = nxt[..., 0]
                for t in range(T - 1):
                    m[t + 1] = np.bincount(nxt[t], weights=m[t], minlength=S)
            else:
                for t in range(T - 1):
                    m[t + 1] = np.bincount(nxt[t].ravel(), weights=(m[t][:, None] * prob[t]).ravel(),
                                           minlength=S)
            return m
        if policy.shape == (T, S, A):
            for t in range(T - 1):
                succ, prob = self._step(t)
                w = (m[t][:, None] * policy[t]).T[:, :, None] * prob       # (A, S, K)
                m[t + 1] = np.bincount(succ.ravel(), weights=w.ravel(), minlength=S)
            return m
        raise ValueError(f'policy: expected (T, S) = {(T, S)} or (T, S, A) = {(T, S, A)}, '
                         f'got {policy.shape}')

    def policy_value(self, policy: np.ndarray, reward: np.ndarray) -> float:
        """Expected total reward of a policy: sum_t m[t] . reward[t]."""
        return float(np.sum(self.marginals(policy) * reward))


def _csr_matvec(csr: sparse.csr_matrix, x: np.ndarray, y: np.ndarray) -> None:
    """y += csr @ x (the numpy reference path). Through scipy's public operator only: its
    private ``_sparsetools`` kernel saved about 2 us of dispatch per call, but may change or
    go in any scipy release, and the compiled kernels are the fast path now."""
    y += csr @ x


def _initial_distribution(initial, S: int) -> np.ndarray:
    if np.ndim(initial) == 0:
        if isinstance(initial, (bool, np.bool_)) or int(initial) != initial:
            raise ValueError(f'initial: expected a state index or a distribution, got {initial!r}')
        i = int(initial)
        if not 0 <= i < S:
            raise ValueError(f'initial: state {i} is off the state set 0..{S - 1}')
        p = np.zeros(S)
        p[i] = 1.0
        return p
    p = np.asarray(initial, dtype=float)
    if p.shape != (S,):
        raise ValueError(f'initial: expected a distribution of shape ({S},), got {p.shape}')
    _check_finite('initial', p)
    if np.any(p < 0) or not np.isclose(p.sum(), 1.0, atol=1e-6):
        raise ValueError(f'initial: must be non-negative and sum to 1 (sums to {p.sum():.6g})')
    return p


def _successor_lists(transitions):
    """Dense or sparse transition matrices -> successor lists (..., A, S, K)."""
    if isinstance(transitions, (list, tuple)) and transitions and sparse.issparse(transitions[0]):
        mats = [sparse.csr_matrix(m) for m in transitions]
        S = mats[0].shape[0]
        for a, m in enumerate(mats):
            if m.shape != (S, S):
                raise ValueError(f'transitions: action {a} matrix has shape {m.shape}, not {(S, S)}')
        dense_rows = max(int(np.diff(m.indptr).max(initial=0)) for m in mats) or 1
        succ = np.zeros((len(mats), S, dense_rows), dtype=np.intp)
        prob = np.zeros((len(mats), S, dense_rows))
        for a, m in enumerate(mats):
            m.sort_indices()
            counts = np.diff(m.indptr)
            slot = np.arange(m.nnz) - np.repeat(m.indptr[:-1], counts)
            row = np.repeat(np.arange(S), counts)
            succ[a, row, slot] = m.indices
            prob[a, row, slot] = m.data
            succ[a, counts == 0, :] = np.flatnonzero(counts == 0)[:, None]
        return succ, prob
    P = np.asarray(transitions, dtype=float)
    if P.ndim not in (3, 4) or P.shape[-1] != P.shape[-2]:
        raise ValueError(f'transitions: expected P[a, s, s\'] of shape (A, S, S) or '
                         f'(T-1, A, S, S), got {P.shape}')
    _check_finite('transitions', P)
    if np.any(P < 0):
        raise ValueError('transitions: negative probabilities')
    K = max(int((P > 0).sum(axis=-1).max(initial=0)), 1)
    # The K largest entries of each row, in state order for reproducibility.
    order = np.argsort(-P, axis=-1, kind='stable')[..., :K]
    order.sort(axis=-1)
    prob = np.take_along_axis(P, order, axis=-1)
    return order.astype(np.intp), prob
