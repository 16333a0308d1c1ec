"""Compiled per-step loops of the solver (numba), in one place.

A backward or forward pass is T sequential steps of O(A S K) work each. Written with numpy,
every step pays several microseconds of dispatch for a few microseconds of arithmetic (the
camera game: 305 states, T = 376); compiled, a pass costs what its arithmetic costs. The numpy
versions in :mod:`aioc_ros.core.process` stay as the reference (``kernels='numpy'``) that the
tests compare these against: the loops below add in the same order as numpy's bincount and
scipy's CSR product, so both give the same values to rounding.

Stationary successor lists (A, S, K) are passed as a (1, A, S, K) view with ``tv=False``.

``cache=True`` writes the compiled code next to this file (or, when the package is installed
read-only, to numba's user cache / ``NUMBA_CACHE_DIR``), so only the first process compiles.
When no cache location is writable at all, numba refuses ``cache=True``; the kernels then
compile per process instead of failing the import.
"""
from __future__ import annotations

import warnings

import numba
import numpy as np

KERNELS = ('numba', 'numpy')


def check_kernels(kernels: str) -> str:
    if kernels not in KERNELS:
        raise ValueError(f"kernels: expected one of {KERNELS}, got {kernels!r}")
    return kernels


def jit_cached(func):
    """``numba.njit(cache=True, nogil=True)``: compiled once to the on-disk cache; where no
    cache location is writable, compiled per process with a warning instead of failing."""
    try:
        return numba.njit(cache=True, nogil=True)(func)
    except RuntimeError as e:             # "cannot cache function ...: no locator available"
        warnings.warn(f'{func.__module__}: numba cache unavailable ({e}); compiling per process',
                      RuntimeWarning, stacklevel=2)
        return numba.njit(cache=False, nogil=True)(func)


_jit = jit_cached


@_jit
def _backward(succ, prob, tv, reward, sign, mask_t, policy, value_out):
    """Value iteration for ``sign * reward`` (maximised); fills policy (T, S), value_out (S,).

    ``mask_t`` is the (A, S) transposed mask. Each step runs over actions, then states, so
    every inner loop streams over one contiguous (S,) row of successors (25% faster on the
    camera than states outer); the Q-value of each (s, a) is the same sum as before. Ties go
    to the lowest feasible action (strict ``>`` in ascending a), as in the numpy reference.
    With one successor per action (K = 1) the probability is 1 and is not multiplied in, as
    the reference's gather does not either (2x faster on the camera).
    """
    T, S = reward.shape
    A, K = succ.shape[1], succ.shape[3]
    value = np.empty(S)
    best = np.empty(S)
    for s in range(S):
        value[s] = sign * reward[T - 1, s]
        a0 = 0
        while not mask_t[a0, s]:
            a0 += 1
        policy[T - 1, s] = a0
    for t in range(T - 2, -1, -1):
        st = t if tv else 0
        pol = policy[t]
        for s in range(S):
            best[s] = -np.inf
            pol[s] = 0
        for a in range(A):
            sa, pa, ma = succ[st, a], prob[st, a], mask_t[a]
            for s in range(S):
                if K == 1:
                    q = value[sa[s, 0]]
                else:
                    q = 0.0
                    for k in range(K):
                        q += pa[s, k] * value[sa[s, k]]
                b = best[s]
                up = ma[s] & (q > b)          # branch-free: the comparison is unpredictable
                best[s] = q if up else b
                pol[s] = a if up else pol[s]
        for s in range(S):
            value[s] = best[s] + sign * reward[t, s]
    value_out[:] = value


def best_response(succ: np.ndarray, prob: np.ndarray, tv: bool, reward: np.ndarray,
                  maximize: bool, mask_t: np.ndarray, policy_dtype=np.intp):
    """Compiled backward pass: ``(policy (T, S), values at t = 0 (S,))`` in the reward's sign.

    ``mask_t``: the (A, S) feasibility mask, transposed and contiguous."""
    T, S = reward.shape
    policy = np.empty((T, S), dtype=policy_dtype)
    values = np.empty(S)
    sign = 1.0 if maximize else -1.0
    reward = np.ascontiguousarray(reward, dtype=np.float64)
    _backward(succ, prob, tv, reward, sign, mask_t, policy, values)
    return policy, sign * values


@_jit
def _forward_deterministic(succ, prob, tv, policy, m):
    T, S = m.shape
    K = succ.shape[3]
    for t in range(T - 1):
        st = t if tv else 0
        row = m[t + 1]
        row[:] = 0.0
        for s in range(S):
            a = policy[t, s]
            ms = m[t, s]
            if K == 1:                  # as the reference: the probability is 1
                row[succ[st, a, s, 0]] += ms
            else:
                for k in range(K):
                    row[succ[st, a, s, k]] += ms * prob[st, a, s, k]


@_jit
def _forward_stochastic(succ, prob, tv, policy, m):
    T, S = m.shape
    A, K = succ.shape[1], succ.shape[3]
    for t in range(T - 1):
        st = t if tv else 0
        row = m[t + 1]
        row[:] = 0.0
        for a in range(A):
            for s in range(S):
                w = m[t, s] * policy[t, s, a]
                for k in range(K):
                    row[succ[st, a, s, k]] += w * prob[st, a, s, k]


def marginals(succ: np.ndarray, prob: np.ndarray, tv: bool, initial: np.ndarray,
              policy: np.ndarray) -> np.ndarray:
    """Compiled forward pass of a deterministic (T, S) or stochastic (T, S, A) policy."""
    T, S = policy.shape[:2]
    m = np.empty((T, S))
    m[0] = initial
    if policy.ndim == 2:
        _forward_deterministic(succ, prob, tv, policy, m)
    else:
        _forward_stochastic(succ, prob, tv, np.ascontiguousarray(policy, dtype=np.float64), m)
    return m


@_jit
def group_sum(x, groups, n_groups):
    """(T, S) per-state values -> (T, G) sums over each state's group (the loss reduction)."""
    T, S = x.shape
    out = np.zeros((T, n_groups))
    for t in range(T):
        for s in range(S):
            out[t, groups[s]] += x[t, s]
    return out


@_jit
def expand_add(x, groups, base, has_base):
    """``x[:, groups] (+ base)``: (T, G) per-group values spread to (T, S) states, plus a reward."""
    T, S = x.shape[0], groups.shape[0]
    out = np.empty((T, S))
    for t in range(T):
        for s in range(S):
            out[t, s] = x[t, groups[s]] + base[t, s] if has_base else x[t, groups[s]]
    return out


@_jit
def mix_expand(weights, stack, T, groups, grouped, plus, has_plus):
    """``sum_j weights[j] stack[j]`` over the strategies with weight, as (T, G) values spread
    to (T, S) states by ``groups`` (when ``grouped``), plus a (T, S) reward (``has_plus``):
    a best response's reward against a mixture, from the strategies' stored loss products."""
    n = stack.shape[1]
    G = n // T
    acc = np.zeros(n)
    for j in range(weights.shape[0]):
        wj = weights[j]
        if wj != 0.0:
            row = stack[j]
            for i in range(n):
                acc[i] += wj * row[i]
    S = groups.shape[0] if grouped else G
    out = np.empty((T, S))
    for t in range(T):
        for s in range(S):
            x = acc[t * G + (groups[s] if grouped else s)]
            out[t, s] = x + plus[t, s] if has_plus else x
    return out


@_jit
def _accumulate(policy, m, weight, total, numerator, markov):
    """Add one deterministic policy of a mixture: marginals to ``total`` and, for the Markov
    policy, its state-action mass to ``numerator``."""
    T, S = m.shape
    for t in range(T):
        for s in range(S):
            wm = weight * m[t, s]
            total[t, s] += wm
            if markov:
                numerator[t, s, policy[t, s]] += wm


@_jit
def _normalise_mixture(total, numerator, policies, weights):
    """In place: numerator (T, S, A) -> the Markov policy, per (t, s) the state-action mass over
    the state mass where the mixture reaches s, else the mixture weights of the support's
    actions there (``policies`` (J, T, S), ``weights`` (J,)). The weights are summed only for
    the unreached states: a second (T, S, A) array for them cost more than the camera game's
    last iterations (two 4.6 MB arrays zeroed and written per solve)."""
    T, S, A = numerator.shape
    for t in range(T):
        for s in range(S):
            nts = numerator[t, s]
            if not total[t, s] > 1e-300:
                for a in range(A):
                    nts[a] = 0.0
                for j in range(weights.shape[0]):
                    nts[policies[j, t, s]] += weights[j]
            z = 0.0
            for a in range(A):
                z += nts[a]
            for a in range(A):
                nts[a] = nts[a] / z


def mixture(succ, prob, tv, initial, policies, weights, n_actions: int, markov: bool,
            stored=None):
    """Marginals (T, S) of a mixture of deterministic policies and, with ``markov``, the Markov
    policy (T, S, A) with the same marginals (see :func:`aioc_ros.core.mixture_policy`).

    ``stored``: the policies' marginals, (J, T * S), when the caller keeps them (the strategy
    sets of a loss without groups or factors do): no forward pass then."""
    T, S = policies.shape[1:]
    total = np.zeros((T, S))
    numerator = np.zeros((T, S, n_actions) if markov else (1, 1, 1))
    support = np.flatnonzero(weights > 0)
    for j in support:
        m = (marginals(succ, prob, tv, initial, policies[j]) if stored is None
             else stored[j].reshape(T, S))
        _accumulate(policies[j], m, float(weights[j]), total, numerator, markov)
    if not markov:
        return total, None
    _normalise_mixture(total, numerator, policies[support], np.ascontiguousarray(weights[support]))
    return total, numerator


def warm_up() -> None:
    """Load the kernels for the argument types the solver uses (compile them if the cache is
    empty), so that the first solve of a process does not pay it: loading takes 0.3-1.6 s on
    this machine, and in the learner node it delayed the first plan by that much."""
    succ = np.zeros((1, 1, 1, 1), dtype=np.intp)
    prob = np.ones((1, 1, 1, 1))
    best_response(succ, prob, False, np.zeros((2, 1)), True, np.ones((1, 1), dtype=bool))
    for dtype in (np.intp, np.int8):           # best responses, and the strategy stacks
        marginals(succ, prob, False, np.ones(1), np.zeros((2, 1), dtype=dtype))
        mixture(succ, prob, False, np.ones(1), np.zeros((1, 2, 1), dtype=dtype), np.ones(1), 1,
                True)
    marginals(succ, prob, False, np.ones(1), np.ones((2, 1, 1)))
    group_sum(np.zeros((1, 1)), np.zeros(1, dtype=np.intp), 1)
    expand_add(np.zeros((1, 1)), np.zeros(1, dtype=np.intp), np.zeros((1, 1)), True)
    plus = np.zeros((1, 1))
    for p in (plus, np.broadcast_to(np.zeros(1), (1, 1))):     # dense and stationary rewards
        mix_expand(np.ones(1), np.zeros((1, 1)), 1, np.zeros(1, dtype=np.intp), False, p, True)


warm_up()
