"""Compiled soft (maximum causal entropy) backward pass over successor lists (numba).

The soft value iteration of MaxEnt IRL (:func:`aioc_ros.baselines.maxent.soft_backward`) is T
sequential steps of O(A S K) work. Written with numpy and scipy's ``logsumexp``, each step paid
about 0.2 ms of dispatch (scipy's array-API wrapper alone is ~15 calls) for a few microseconds of
arithmetic: on the Figure 4 grids it was 38% of the whole run. The numpy version stays as the
reference (``kernels='numpy'``), which the tests compare this against.

Inputs are those of :mod:`aioc_ros.core.kernels`: successor lists as (T-1 or 1, A, S, K) with
``tv``, the (A, S) transposed feasibility mask. The sums are taken in the reference's order (the
CSR product's over k, and scipy's log-sum-exp: the maximum term separated out, ``log1p`` of the
rest), so both agree to rounding.
"""
from __future__ import annotations

import math

import numpy as np

from .kernels import jit_cached as _jit


@_jit
def _soft_backward(succ, prob, tv, cost, mask_t, policy, value_out):
    """Soft value iteration for a state cost (T, S); fills policy (T, S, A) and value_out (S,).

    ``V_{T-1} = -c_{T-1}``, ``Q_t(s, a) = -c_t(s) + E[V_{t+1} | s, a]`` (-inf where a is
    infeasible), ``V_t = logsumexp_a Q_t``, ``pi_t = exp(Q_t - V_t)``; the last step's policy is
    uniform over the feasible actions (its action has no effect).
    """
    T, S = cost.shape
    A, K = succ.shape[1], succ.shape[3]
    value = np.empty(S)
    q = np.empty((A, S))
    for s in range(S):
        n = 0
        for a in range(A):
            n += mask_t[a, s]
        for a in range(A):
            policy[T - 1, s, a] = 1.0 / n if mask_t[a, s] else 0.0
        value[s] = -cost[T - 1, s]
    for t in range(T - 2, -1, -1):
        st = t if tv else 0
        for a in range(A):
            sa, pa, ma = succ[st, a], prob[st, a], mask_t[a]
            for s in range(S):
                if not ma[s]:
                    q[a, s] = -np.inf
                elif K == 1:                 # as the reference's gather: the probability is 1
                    q[a, s] = -cost[t, s] + value[sa[s, 0]]
                else:
                    e = 0.0
                    for k in range(K):
                        e += pa[s, k] * value[sa[s, k]]
                    q[a, s] = -cost[t, s] + e
        for s in range(S):
            # log-sum-exp as scipy's: the m maximal terms out of the sum, log1p(rest / m) + log m.
            top = -np.inf
            for a in range(A):
                if q[a, s] > top:
                    top = q[a, s]
            m = 0
            rest = 0.0
            for a in range(A):
                if q[a, s] == top:
                    m += 1
                else:
                    rest += math.exp(q[a, s] - top)
            v = math.log1p(rest / m) + math.log(m) + top
            for a in range(A):
                policy[t, s, a] = math.exp(q[a, s] - v)
            value[s] = v
    value_out[:] = value


def soft_backward(succ: np.ndarray, prob: np.ndarray, tv: bool, cost: np.ndarray,
                  mask_t: np.ndarray) -> tuple:
    """Compiled soft backward pass: ``(policy (T, S, A), V_0 (S,))`` for a state cost (T, S).

    ``mask_t``: the (A, S) feasibility mask, transposed and contiguous."""
    T, S = cost.shape
    policy = np.empty((T, S, succ.shape[1]))
    values = np.empty(S)
    _soft_backward(succ, prob, tv, np.ascontiguousarray(cost, dtype=np.float64),
                   np.ascontiguousarray(mask_t), policy, values)
    return policy, values


def warm_up() -> None:
    """Load (or compile into the cache) the kernel for the argument types MaxEnt uses."""
    succ = np.zeros((1, 1, 1, 1), dtype=np.intp)
    soft_backward(succ, np.ones((1, 1, 1, 1)), False, np.zeros((2, 1)), np.ones((1, 1), bool))


warm_up()
