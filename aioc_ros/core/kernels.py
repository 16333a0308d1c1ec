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
from typing import Optional

import numba
import numpy as np

from .low_rank import LowRankReward

KERNELS = ('numba', 'numpy')


def check_kernels(kernels: str) -> str:
    if kernels not in KERNELS:
        raise ValueError(f"kernels: expected one of {KERNELS}, got {kernels!r}")
    return kernels


def jit_cached(func=None, **options):
    """``numba.njit(cache=True, nogil=True, **options)``: compiled once to the on-disk cache;
    where no cache location is writable, compiled per process with a warning instead of
    failing. Use as ``@jit_cached`` or ``@jit_cached(fastmath=...)``."""
    if func is None:
        return lambda f: jit_cached(f, **options)
    try:
        return numba.njit(cache=True, nogil=True, **options)(func)
    except RuntimeError as e:             # "cannot cache function ...: no locator available"
        warnings.warn(f'{func.__module__}: numba cache unavailable ({e}); compiling per process',
                      RuntimeWarning, stacklevel=2)
        return numba.njit(cache=False, nogil=True, **options)(func)


_jit = jit_cached


@_jit
def _expected(pa, sa, value, s, K):
    """``sum_k pa[s, k] value[sa[s, k]]``, added left to right as the loop over k would; with
    a constant K (see :func:`_q_row`) the sum is unrolled, which halves a grid's backward
    pass (K = 4). With one successor the probability is 1 and is not multiplied in, as the
    reference's gather does not either (2x faster on the camera)."""
    if K == 1:
        return value[sa[s, 0]]
    if K == 2:
        return 0.0 + pa[s, 0] * value[sa[s, 0]] + pa[s, 1] * value[sa[s, 1]]
    if K == 3:
        return (0.0 + pa[s, 0] * value[sa[s, 0]] + pa[s, 1] * value[sa[s, 1]]
                + pa[s, 2] * value[sa[s, 2]])
    if K == 4:
        return (0.0 + pa[s, 0] * value[sa[s, 0]] + pa[s, 1] * value[sa[s, 1]]
                + pa[s, 2] * value[sa[s, 2]] + pa[s, 3] * value[sa[s, 3]])
    q = 0.0
    for k in range(K):
        q += pa[s, k] * value[sa[s, k]]
    return q


@_jit
def _q_row(sa, pa, ma, value, best, pol, a, K, q):
    """One action's Q-values over all states, kept where they beat the best so far.

    Two loops: the gathers of the successors' values into ``q``, then the comparisons,
    which then run over contiguous rows and vectorise (the camera's pass 1.17 -> 0.87 ms;
    the same values and ties)."""
    for s in range(sa.shape[0]):
        q[s] = _expected(pa, sa, value, s, K)
    for s in range(sa.shape[0]):
        qs = q[s]
        b = best[s]
        up = ma[s] & (qs > b)             # branch-free: the comparison is unpredictable
        best[s] = qs if up else b
        pol[s] = a if up else pol[s]


@_jit
def _reward_row_r(t, time_f, state_f, dense, has_dense, row, R):
    """:func:`_reward_row` state by state; called with R a constant, the sum over factors is
    unrolled and the loop over states vectorises (the camera's 7 factors: 65 against 112 us a
    pass factor by factor; with R a variable 635 us)."""
    for s in range(row.shape[0]):
        acc = time_f[t, 0] * state_f[0, s]
        for k in range(1, R):
            acc += time_f[t, k] * state_f[k, s]
        row[s] = acc + dense[t, s] if has_dense else acc


@_jit
def _reward_row(t, time_f, state_f, dense, has_dense, row):
    """Step t of a low-rank reward, ``time_f[t] @ state_f`` (+ ``dense[t]``), the factors
    added in order (the same sums whichever loop runs)."""
    R, S = state_f.shape
    if R == 1:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 1)
    elif R == 2:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 2)
    elif R == 3:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 3)
    elif R == 4:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 4)
    elif R == 5:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 5)
    elif R == 6:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 6)
    elif R == 7:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 7)
    elif R == 8:
        _reward_row_r(t, time_f, state_f, dense, has_dense, row, 8)
    else:
        # Factor by factor: each loop over states streams over contiguous rows.
        c = time_f[t, 0]
        for s in range(S):
            row[s] = c * state_f[0, s]
        for k in range(1, R):
            c = time_f[t, k]
            for s in range(S):
                row[s] += c * state_f[k, s]
        if has_dense:
            for s in range(S):
                row[s] += dense[t, s]


@_jit
def _backward_pass(succ, prob, tv, reward, low_rank, time_f, state_f, has_dense, sign,
                   mask_t, classes, cls, mask_c, policy, value_out):
    """Value iteration for ``sign * reward`` (maximised); fills policy (T, S), value_out (S,).

    With ``low_rank`` the reward is ``time_f @ state_f`` (+ ``reward`` when ``has_dense``),
    expanded one step at a time into a row that stays in cache (:mod:`aioc_ros.core.low_rank`);
    else ``reward`` is the (T, S) reward.

    With ``classes``, ``succ`` and ``prob`` hold one row per successor class (states whose
    successors, probabilities and masks agree at every step: :func:`successor_classes`),
    ``mask_c`` their (A, C) mask and ``cls`` (S,) each state's class: the Q-values and best
    actions of a class are computed once, as the same sums they are for each of its states
    (the camera: 61 classes of 305 states). Else ``succ`` has every state's row and ``mask_c``
    is ``mask_t``.

    ``mask_t`` is the (A, S) transposed mask. Each step runs over actions, then states, so
    every inner loop streams over one contiguous row of successors (25% faster on the
    camera than states outer); the Q-value of each (s, a) is the same sum as before. Ties go
    to the lowest feasible action (strict ``>`` in ascending a), as in the numpy reference.
    The row loop is called with K as a constant for K <= 4, so that the compiler unrolls the
    sum over successors (same additions in the same order: the same values).
    """
    T, S = policy.shape
    A, C, K = succ.shape[1], succ.shape[2], succ.shape[3]
    value = np.empty(S)
    best = np.empty(C)
    # The best actions of a step are kept in machine integers and copied to the policy's
    # type once per step: selecting into an int8 row in the inner loop made the camera's
    # pass 25% slower (1.42 against 1.15 ms).
    pol = np.empty(C, np.intp)
    q = np.empty(C)
    row = np.empty(S)
    if low_rank:
        _reward_row(T - 1, time_f, state_f, reward, has_dense, row)
    for s in range(S):
        value[s] = sign * (row[s] if low_rank else reward[T - 1, s])
        a0 = 0
        while not mask_t[a0, s]:
            a0 += 1
        policy[T - 1, s] = a0
    for t in range(T - 2, -1, -1):
        st = t if tv else 0
        for c in range(C):
            best[c] = -np.inf
            pol[c] = 0
        for a in range(A):
            sa, pa, ma = succ[st, a], prob[st, a], mask_c[a]
            if K == 1:
                _q_row(sa, pa, ma, value, best, pol, a, 1, q)
            elif K == 2:
                _q_row(sa, pa, ma, value, best, pol, a, 2, q)
            elif K == 3:
                _q_row(sa, pa, ma, value, best, pol, a, 3, q)
            elif K == 4:
                _q_row(sa, pa, ma, value, best, pol, a, 4, q)
            else:
                _q_row(sa, pa, ma, value, best, pol, a, K, q)
        if low_rank:
            _reward_row(t, time_f, state_f, reward, has_dense, row)
        if classes:
            for s in range(S):
                value[s] = best[cls[s]] + sign * (row[s] if low_rank else reward[t, s])
            for s in range(S):
                policy[t, s] = pol[cls[s]]
        else:
            if low_rank:
                for s in range(S):
                    value[s] = best[s] + sign * row[s]
            else:
                for s in range(S):
                    value[s] = best[s] + sign * reward[t, s]
            for s in range(S):
                policy[t, s] = pol[s]
    value_out[:] = value


_NO_TIME_FACTORS = np.zeros((1, 1))
_NO_CLASSES = np.zeros(1, np.intp)


@_jit
def _backward(succ, prob, tv, reward, sign, mask_t, policy, value_out):
    """:func:`_backward_pass` of a dense (T, S) reward over every state's own successors
    (the compiled game loop's call)."""
    _backward_pass(succ, prob, tv, reward, False, _NO_TIME_FACTORS, _NO_TIME_FACTORS, False,
                   sign, mask_t, False, _NO_CLASSES, mask_t, policy, value_out)


def successor_classes(succ: np.ndarray, prob: np.ndarray, mask_t: np.ndarray,
                      chunk_bytes: int = 1 << 26):
    """States whose successor lists, probabilities and masks agree at every step (the lists
    of masked actions aside).

    ``succ``, ``prob`` (T', A, S, K), ``mask_t`` (A, S). Returns ``(representatives (C,),
    classes (S,))``: each class's first state, in ascending order, and each state's class. The
    best responses of a backward pass agree on a class (the same Q-values, whatever the
    reward), so the pass computes them once per class. The camera's 305 states are 61
    classes: the pan bins, whose successors do not depend on the previous command.

    Candidates are the states equal at the first step (a dict over each state's bytes:
    ``np.unique(axis=0)`` sorted them as records, 1.4 ms for a 9x9 grid's 81 states); each is
    then compared with its class's first state at the later steps, ``chunk_bytes`` of steps at
    a time, so a long time-varying process is never copied whole. A state that differs
    somewhere becomes a class of its own (exact, at worst fewer shared classes).
    """
    T1, A, S, K = succ.shape
    masked = not mask_t.all()

    def steps(t0: int, t1: int) -> tuple:
        # Integer views: equal bits, so equal sums in the pass (0.0 and -0.0 differ here).
        sc, pc = succ[t0:t1], prob[t0:t1].view(np.int64)
        if masked:
            # Masked actions' lists are never chosen (each process makes them self-loops).
            feasible = mask_t[None, :, :, None]
            sc, pc = np.where(feasible, sc, 0), np.where(feasible, pc, 0)
        return sc, pc

    sc, pc = steps(0, 1)
    rows = np.concatenate([
        np.ascontiguousarray(np.moveaxis(sc, 2, 0)).reshape(S, -1).view(np.uint8),
        np.ascontiguousarray(np.moveaxis(pc, 2, 0)).reshape(S, -1).view(np.uint8),
        np.ascontiguousarray(mask_t.T).view(np.uint8)], axis=1)
    first: dict = {}
    cls = np.empty(S, dtype=np.intp)
    rep = []
    for s, row in enumerate(rows):
        c = first.setdefault(row.tobytes(), len(first))
        if c == len(rep):
            rep.append(s)
        cls[s] = c
    rep = np.array(rep, dtype=np.intp)
    if T1 > 1 and rep.size < S:
        same = np.ones(S, dtype=bool)
        of = rep[cls]
        per_step = max(1, 16 * A * S * K)
        for t0 in range(1, T1, max(1, chunk_bytes // per_step)):
            sc, pc = steps(t0, t0 + max(1, chunk_bytes // per_step))
            same &= (np.all(sc == sc[:, :, of], axis=(0, 1, 3))
                     & np.all(pc == pc[:, :, of], axis=(0, 1, 3)))
        if not same.all():
            # Own classes for the states that differ; renumbered by first state again.
            alone = np.flatnonzero(~same)
            cls[alone] = rep.size + np.arange(alone.size)
            rep = np.concatenate([rep, alone])
            order = np.argsort(rep, kind='stable')
            rank = np.empty_like(order)
            rank[order] = np.arange(order.size)
            rep, cls = rep[order], rank[cls]
    return rep, cls


def best_response(succ: np.ndarray, prob: np.ndarray, tv: bool, reward, maximize: bool,
                  mask_t: np.ndarray, policy_dtype=np.intp, classes: Optional[tuple] = None):
    """Compiled backward pass: ``(policy (T, S), values at t = 0 (S,))`` in the reward's sign.

    ``reward``: a (T, S) array or a :class:`~aioc_ros.core.low_rank.LowRankReward`.
    ``mask_t``: the (A, S) feasibility mask, transposed and contiguous. ``classes``: None, or
    ``(True, classes (S,), succ, prob, mask_t)`` restricted to the classes' representatives
    (:func:`successor_classes`; the process keeps them)."""
    T, S = reward.shape
    policy = np.empty((T, S), dtype=policy_dtype)
    values = np.empty(S)
    sign = 1.0 if maximize else -1.0
    if classes is None:
        classes = (False, _NO_CLASSES, succ, prob, mask_t)
    grouped, cls, succ_c, prob_c, mask_c = classes
    if isinstance(reward, LowRankReward):
        dense = reward.dense
        _backward_pass(succ_c, prob_c, tv, _NO_REWARD if dense is None else dense, True,
                       reward.time, reward.state, dense is not None, sign, mask_t, grouped, cls,
                       mask_c, policy, values)
    else:
        reward = np.ascontiguousarray(reward, dtype=np.float64)
        _backward_pass(succ_c, prob_c, tv, reward, False, _NO_TIME_FACTORS, _NO_TIME_FACTORS,
                       False, sign, mask_t, grouped, cls, mask_c, policy, values)
    return policy, sign * values


@_jit
def _push(succ_t, prob_t, pol_t, m_t, row, K):
    """One step of the forward pass: the mass of every reached state to its successors under
    the policy's action (a constant K <= 4 unrolls the loop over successors)."""
    for s in range(m_t.shape[0]):
        ms = m_t[s]
        if ms == 0.0:
            # Unreached: adding 0 * p changes no entry, so skipping is exact (a grid game's
            # marginals are about two thirds zeros).
            continue
        a = pol_t[s]
        if K == 1:                      # as the reference: the probability is 1
            row[succ_t[a, s, 0]] += ms
        else:
            for k in range(K):
                row[succ_t[a, s, k]] += ms * prob_t[a, s, k]


@_jit
def _forward_deterministic(succ, prob, tv, policy, m):
    T, S = m.shape
    K = succ.shape[3]
    for t in range(T - 1):
        st = t if tv else 0
        row = m[t + 1]
        row[:] = 0.0
        if K == 1:
            _push(succ[st], prob[st], policy[t], m[t], row, 1)
        elif K == 2:
            _push(succ[st], prob[st], policy[t], m[t], row, 2)
        elif K == 3:
            _push(succ[st], prob[st], policy[t], m[t], row, 3)
        elif K == 4:
            _push(succ[st], prob[st], policy[t], m[t], row, 4)
        else:
            _push(succ[st], prob[st], policy[t], m[t], row, K)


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
                if w == 0.0:            # exact, as in the deterministic pass
                    continue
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
def _frontier(initial):
    """The work arrays of a pass over reached states, at t = 0: ``(cur, nxt, seen, front,
    new, n)``, the reached states ascending in ``front[:n]`` and their mass in ``cur``."""
    S = initial.shape[0]
    cur, nxt = np.zeros(S), np.zeros(S)
    seen = np.zeros(S, np.bool_)
    front, new = np.empty(S, np.intp), np.empty(S, np.intp)
    n = 0
    for s in range(S):
        if initial[s] != 0.0:
            cur[s] = initial[s]
            front[n] = s
            n += 1
    return cur, nxt, seen, front, new, n


@_jit
def _frontier_step(succ_t, prob_t, pol_t, front, n, cur, nxt, seen, new):
    """One step of a forward pass over the reached states only: the mass ``cur`` of the ``n``
    states in ``front`` (ascending) to their successors in ``nxt`` (as the dense pass adds
    it: states in order, successors in order; unreached states skipped, which is exact),
    ``cur`` cleared; the next reached states, ascending, into ``new``. Returns their number.
    Each pass repeats the few lines that call this and swap the arrays: a helper that
    returned them swapped made the camera's reached_moments 25-45% slower (measured)."""
    K = succ_t.shape[2]
    m = 0
    for i in range(n):
        s = front[i]
        x = cur[s]
        cur[s] = 0.0
        if x == 0.0:
            continue
        a = pol_t[s]
        for k in range(K):
            s2 = succ_t[a, s, k]
            if K == 1:                    # as the dense pass: the probability is 1
                nxt[s2] += x
            else:
                nxt[s2] += x * prob_t[a, s, k]
            if not seen[s2]:
                seen[s2] = True
                new[m] = s2
                m += 1
    if m <= 16:                 # insertion sort: the frontier is one state or a few
        for i in range(1, m):
            x = new[i]
            j = i - 1
            while j >= 0 and new[j] > x:
                new[j + 1] = new[j]
                j -= 1
            new[j + 1] = x
    else:
        new[:m] = np.sort(new[:m])
    for i in range(m):
        seen[new[i]] = False
    return m


@_jit
def reached_moments(succ, prob, tv, initial, policy, U, F, reward, has_reward):
    """A deterministic (T, S) policy's moments ``m @ U`` (T, r) and ``m @ F`` (T, J), and with
    ``has_reward`` its value ``sum(m * reward)``, without its (T, S) marginals: a forward pass
    over the reached states only (:func:`_frontier_step`: each sum in state order, as the
    dense pass and :func:`reached_product` add them). The camera's factored loss and product
    features need nothing else of a new strategy, and its fit prices with the value; its
    policies reach one state per step, so this is T steps of a few operations where the
    dense pass, the moments, the features and the value each swept all T x S = 128,710
    entries (about 100 us each)."""
    T = policy.shape[0]
    r, nf = U.shape[1], F.shape[1]
    mom = np.zeros((T, r))
    fm = np.zeros((T, nf))
    value = 0.0
    cur, nxt, seen, front, new, n = _frontier(initial)
    for t in range(T):
        for i in range(n):
            s = front[i]
            x = cur[s]
            if x != 0.0:            # as the dense passes: unreached adds nothing
                for k in range(r):
                    mom[t, k] += x * U[s, k]
                for k in range(nf):
                    fm[t, k] += x * F[s, k]
                if has_reward:
                    value += x * reward[t, s]
        if t == T - 1:
            break
        st = t if tv else 0
        n = _frontier_step(succ[st], prob[st], policy[t], front, n, cur, nxt, seen, new)
        front, new = new, front
        cur, nxt = nxt, cur
    return mom, fm, value


@_jit
def _accumulate_reached(succ, prob, tv, initial, policy, weight, total, numerator, markov):
    """:func:`_accumulate` of a deterministic policy with its marginals from a pass over the
    reached states: the same additions (unreached states add exact zeros there), without the
    dense pass and the T x S sweep (a camera mixture's support: 0.2 ms a policy)."""
    T = policy.shape[0]
    cur, nxt, seen, front, new, n = _frontier(initial)
    for t in range(T):
        for i in range(n):
            s = front[i]
            wm = weight * cur[s]
            total[t, s] += wm
            if markov:
                numerator[t, s, policy[t, s]] += wm
        if t == T - 1:
            break
        st = t if tv else 0
        n = _frontier_step(succ[st], prob[st], policy[t], front, n, cur, nxt, seen, new)
        front, new = new, front
        cur, nxt = nxt, cur


def reached_product(m: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """``m @ factors`` into a new (T, r) array, over the reached states only
    (:func:`loss_product`): a deterministic camera policy reaches one state per step (422 of
    128,710 entries), where BLAS multiplied every zero (110 us a strategy)."""
    out = np.empty((m.shape[0], factors.shape[1]))
    loss_product(m, factors, out)
    return out


_NO_FACTORS = np.zeros((1, 0))
_NO_REWARD = np.zeros((1, 1))


def policy_value(process, policy: np.ndarray, reward) -> float:
    """``sum(marginals(policy) * reward)`` for a deterministic (T, S) policy, over its reached
    states (:func:`reached_moments`). ``reward``: (T, S) or a
    :class:`~aioc_ros.core.low_rank.LowRankReward` (then the moments of its state factors
    times its time factors)."""
    if isinstance(reward, LowRankReward):
        dense = reward.dense
        mom, _, value = reached_moments(
            *process._kernel_args, process.initial, policy,
            np.ascontiguousarray(reward.state.T), _NO_FACTORS,
            _NO_REWARD if dense is None else dense, dense is not None)
        return float(np.sum(mom * reward.time)) + value
    return reached_moments(*process._kernel_args, process.initial, policy, _NO_FACTORS,
                           _NO_FACTORS, np.ascontiguousarray(reward, dtype=np.float64), True)[2]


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
    a best response's reward against a mixture, from the strategies' stored loss products.
    The sum is in ascending j, four strategies per pass over the accumulator."""
    n = stack.shape[1]
    G = n // T
    acc = np.zeros(n)
    idx = np.empty(weights.shape[0], np.intp)
    c = 0
    for j in range(weights.shape[0]):
        if weights[j] != 0.0:
            idx[c] = j
            c += 1
    b = 0
    while b + 4 <= c:
        j0, j1, j2, j3 = idx[b], idx[b + 1], idx[b + 2], idx[b + 3]
        w0, w1, w2, w3 = weights[j0], weights[j1], weights[j2], weights[j3]
        r0, r1, r2, r3 = stack[j0], stack[j1], stack[j2], stack[j3]
        for i in range(n):
            acc[i] = (((acc[i] + w0 * r0[i]) + w1 * r1[i]) + w2 * r2[i]) + w3 * r3[i]
        b += 4
    while b < c:
        wj, row = weights[idx[b]], stack[idx[b]]
        for i in range(n):
            acc[i] += wj * row[i]
        b += 1
    S = groups.shape[0] if grouped else G
    out = np.empty((T, S))
    for t in range(T):
        for s in range(S):
            x = acc[t * G + (groups[s] if grouped else s)]
            out[t, s] = x + plus[t, s] if has_plus else x
    return out


@_jit
def loss_product(m, M, out):
    """``out = m @ M`` for (T, S) marginals, over the states each step reaches (a
    deterministic policy's marginals on a grid are about two thirds zeros), four rows of M
    per pass over the output row: 1.4x faster than the dense BLAS product on a 9x9 grid.
    Each output entry is summed over s in ascending order."""
    T, S = m.shape
    n = M.shape[1]
    nz = np.empty(S, np.intp)
    for t in range(T):
        o = out[t]
        for i in range(n):
            o[i] = 0.0
        c = 0
        for s in range(S):
            if m[t, s] != 0.0:
                nz[c] = s
                c += 1
        b = 0
        while b + 4 <= c:
            s0, s1, s2, s3 = nz[b], nz[b + 1], nz[b + 2], nz[b + 3]
            x0, x1, x2, x3 = m[t, s0], m[t, s1], m[t, s2], m[t, s3]
            r0, r1, r2, r3 = M[s0], M[s1], M[s2], M[s3]
            for i in range(n):
                o[i] = (((o[i] + x0 * r0[i]) + x1 * r1[i]) + x2 * r2[i]) + x3 * r3[i]
            b += 4
        while b < c:
            x0, r0 = m[t, nz[b]], M[nz[b]]
            for i in range(n):
                o[i] += x0 * r0[i]
            b += 1


@_jit
def _dot(a, b):
    """``a . b`` summed in index order. The solver's small reductions (best-response values,
    psi, cuts) go through this one function in the Python and the compiled loop alike, so
    the two take the same decisions to the last bit (BLAS sums in another order)."""
    x = 0.0
    for i in range(a.shape[0]):
        x += a[i] * b[i]
    return x


@_jit
def dots(A, n, b, out):
    """``out[j] = _dot(A[j], b)`` for j < n, four rows per pass over b: the same sums, 3x
    faster than one at a time (a single running sum waits on each addition; four rows'
    sums are independent). The last block repeats row n - 1 where n is not a multiple of 4."""
    m = b.shape[0]
    for j in range(0, n, 4):
        j1, j2, j3 = min(j + 1, n - 1), min(j + 2, n - 1), min(j + 3, n - 1)
        a0, a1, a2, a3 = A[j], A[j1], A[j2], A[j3]
        s0 = s1 = s2 = s3 = 0.0
        for i in range(m):
            x = b[i]
            s0 += a0[i] * x
            s1 += a1[i] * x
            s2 += a2[i] * x
            s3 += a3[i] * x
        out[j] = s0
        out[j1] = s1
        out[j2] = s2
        out[j3] = s3


@_jit
def row_dots(A, b):
    """``A @ b`` for a 2-D A, each entry as :func:`_dot` sums it."""
    out = np.empty(A.shape[0])
    dots(A, A.shape[0], b, out)
    return out


@_jit
def feature_reward(phi, tv_phi, w, T):
    """``phi[t, s] . w`` as a (T, S) array, each entry as :func:`_dot` sums it; ``phi`` is
    (T, S, n) or, stationary (``tv_phi`` False), (1, S, n)."""
    out = np.empty((T, phi.shape[1]))
    r = row_dots(phi[0], w)
    for t in range(T):
        if tv_phi and t > 0:
            r = row_dots(phi[t], w)
        out[t] = r
    return out


@_jit
def _new_strategy(policy, succ, prob, tv, initial, loss, other_reduced, n_other, policies,
                  reduced, partner, payoff, i):
    """The part of a new strategy ``i`` both sides share: the policy into ``policies[i]``, its
    marginals into ``reduced[i]`` (returned as (T, S)), their product with ``loss`` into
    ``partner[i]`` and the payoffs against the other side's first ``n_other`` strategies
    into ``payoff``."""
    T, S = policy.shape
    policies[i] = policy
    m = reduced[i].reshape((T, S))
    m[0] = initial
    _forward_deterministic(succ, prob, tv, policies[i], m)
    loss_product(m, loss, partner[i].reshape((T, loss.shape[1])))
    dots(other_reduced, n_other, partner[i], payoff)
    return m


@_jit
def new_adversary(policy, succ, prob, tv, initial, L, phi, tv_phi, w, learner_reduced, J,
                  policies, reduced, partner, features, payoffs, k):
    """Everything a new adversary strategy ``k`` needs, in one call, for a loss over states
    (no groups, no factors) and dense features: the policy (T, S_d) into ``policies[k]``,
    its marginals into ``reduced[k]``, ``md @ L`` into ``partner[k]``, its payoff column
    against the first J learner strategies into ``payoffs[:J, k]`` and ``E[sum_t phi]``
    into ``features[k]``; returns ``psi_k = w . E[sum_t phi]``. ``phi`` is (T, S, n) or,
    stationary (``tv_phi`` False), (1, S, n)."""
    T, S = policy.shape
    m = _new_strategy(policy, succ, prob, tv, initial, L, learner_reduced, J, policies,
                      reduced, partner, payoffs[:, k], k)
    f = features[k]
    f[:] = 0.0
    if tv_phi:
        for t in range(T):
            for s in range(S):
                x = m[t, s]
                if x != 0.0:
                    for i in range(f.shape[0]):
                        f[i] += x * phi[t, s, i]
    else:
        for s in range(S):
            x = 0.0
            for t in range(T):
                x += m[t, s]
            if x != 0.0:
                for i in range(f.shape[0]):
                    f[i] += x * phi[0, s, i]
    return _dot(f, w)


@_jit
def new_learner(policy, succ, prob, tv, initial, LT, adversary_reduced, K, policies, reduced,
                partner, payoffs, j):
    """As :func:`new_adversary` for a new learner strategy ``j``: ``ml @ L^T`` (``LT`` is the
    transposed loss, contiguous) into ``partner[j]`` and its payoff row against the first K
    adversary strategies into ``payoffs[j, :K]``."""
    _new_strategy(policy, succ, prob, tv, initial, LT, adversary_reduced, K, policies, reduced,
                  partner, payoffs[j], j)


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
def _normalise_mixture(total, numerator, policies, support, weights):
    """In place: numerator (T, S, A) -> the Markov policy, per (t, s) the state-action mass over
    the state mass where the mixture reaches s, else the mixture weights of the support's
    actions there (``policies`` (J, T, S) and ``weights`` (J,) of all strategies, ``support``
    the indices with weight: no copy of their policies). The weights are summed only for
    the unreached states: a second (T, S, A) array for them cost more than the camera game's
    last iterations (two 4.6 MB arrays zeroed and written per solve). They are summed policy
    by policy, each a contiguous (T, S) sweep: with the policies innermost every addition
    jumped T * S bytes (23 ms of 500 in the hardest camera game); per state the additions
    are the same, in the same order."""
    T, S, A = numerator.shape
    for t in range(T):
        for s in range(S):
            if not total[t, s] > 1e-300:
                for a in range(A):
                    numerator[t, s, a] = 0.0
    for j in support:
        pj, wj = policies[j], weights[j]
        for t in range(T):
            for s in range(S):
                if not total[t, s] > 1e-300:
                    numerator[t, s, pj[t, s]] += wj
    for t in range(T):
        for s in range(S):
            nts = numerator[t, s]
            z = 0.0
            for a in range(A):
                z += nts[a]
            for a in range(A):
                nts[a] = nts[a] / z


@_jit
def _mixture_stored(policies, weights, stored, n_actions, markov):
    """:func:`mixture` from stored marginals, in one call (the same steps as the Python
    loop there: 20-30 us less per small game)."""
    T, S = policies.shape[1], policies.shape[2]
    total = np.zeros((T, S))
    numerator = np.zeros((T, S, n_actions) if markov else (1, 1, 1))
    n = 0
    for j in range(weights.shape[0]):
        if weights[j] > 0:
            n += 1
    support = np.empty(n, np.intp)
    n = 0
    for j in range(weights.shape[0]):
        if weights[j] > 0:
            support[n] = j
            n += 1
            _accumulate(policies[j], stored[j].reshape((T, S)), weights[j], total, numerator,
                        markov)
    if markov:
        _normalise_mixture(total, numerator, policies, support, weights)
    return total, numerator


def mixture(succ, prob, tv, initial, policies, weights, n_actions: int, markov: bool,
            stored=None):
    """Marginals (T, S) of a mixture of deterministic policies and, with ``markov``, the Markov
    policy (T, S, A) with the same marginals (see :func:`aioc_ros.core.mixture_policy`).

    ``stored``: the policies' marginals, (J, T * S), when the caller keeps them (the strategy
    sets of a loss without groups or factors do): no forward pass then."""
    T, S = policies.shape[1:]
    if stored is not None:
        total, numerator = _mixture_stored(policies, np.ascontiguousarray(weights, np.float64),
                                           stored, n_actions, markov)
        return total, numerator if markov else None
    total = np.zeros((T, S))
    numerator = np.zeros((T, S, n_actions) if markov else (1, 1, 1))
    support = np.flatnonzero(weights > 0)
    for j in support:
        _accumulate_reached(succ, prob, tv, initial, policies[j], float(weights[j]), total,
                            numerator, markov)
    if not markov:
        return total, None
    _normalise_mixture(total, numerator, policies, support,
                       np.ascontiguousarray(weights, np.float64))
    return total, numerator


def warm_up() -> None:
    """Load the kernels for the argument types the solver uses (compile them if the cache is
    empty), so that the first solve of a process does not pay it: loading takes 0.3-1.6 s on
    this machine, and in the learner node it delayed the first plan by that much."""
    succ = np.zeros((1, 1, 1, 1), dtype=np.intp)
    prob = np.ones((1, 1, 1, 1))
    for dtype in (np.intp, np.int8):           # public default, and the strategy sets' type
        best_response(succ, prob, False, np.zeros((2, 1)), True, np.ones((1, 1), dtype=bool),
                      dtype)
    for dtype in (np.intp, np.int8):           # best responses, and the strategy stacks
        marginals(succ, prob, False, np.ones(1), np.zeros((2, 1), dtype=dtype))
        mixture(succ, prob, False, np.ones(1), np.zeros((1, 2, 1), dtype=dtype), np.ones(1), 1,
                True)
    marginals(succ, prob, False, np.ones(1), np.ones((2, 1, 1)))
    group_sum(np.zeros((1, 1)), np.zeros(1, dtype=np.intp), 1)
    loss_product(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)))
    for dtype in (np.intp, np.int8):
        reached_moments(succ, prob, False, np.ones(1), np.zeros((2, 1), dtype=dtype),
                        np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((2, 1)), True)
    expand_add(np.zeros((1, 1)), np.zeros(1, dtype=np.intp), np.zeros((1, 1)), True)
    plus = np.zeros((1, 1))
    for p in (plus, np.broadcast_to(np.zeros(1), (1, 1))):     # dense and stationary rewards
        mix_expand(np.ones(1), np.zeros((1, 1)), 1, np.zeros(1, dtype=np.intp), False, p, True)


warm_up()
