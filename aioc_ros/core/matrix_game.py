"""A compiled dense simplex for small zero-sum matrix games (the double oracle's subgame).

The subgame of :func:`aioc_ros.core.solve_game` has tens of rows and columns; HiGHS solves it
exactly but spends most of a call on its own set-up, which on the 9x9 grid games is more than
the passes. Here the game ``min_q max_r q^T A r`` becomes the textbook LP of the row player,
scaled so that every payoff lies in [1, 2]::

    B = (A - min A) / (max A - min A) + 1,   max 1^T x  s.t.  B^T x <= 1,  x >= 0,

whose slack basis is feasible (no phase 1). At the optimum ``q = x / 1^T x``, the column
player's mixture is the dual (the objective row under the slacks, also over ``1^T x``), and
``value = (1 / 1^T x - 1) * span + min A``. Dantzig's rule, switched to Bland's rule after
``2 (J + K)`` pivots so that degeneracy cannot cycle; ratio ties go to the lowest basic index.

Every solution is checked before it is returned: both mixtures' best replies must bracket
the value to ``check_tol`` of the payoff span (the status is 0 only then), so a failure is
reported, never a wrong answer; :func:`aioc_ros.core.solve_game` then falls back to HiGHS.
In the double oracle an approximate subgame solution could not break the certificate anyway
(the bounds come from best responses to the mixtures); it could only cost iterations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .kernels import _jit

OPTIMAL, PIVOT_LIMIT, CHECK_FAILED = 0, 1, 2


@_jit
def _simplex(A, psi, max_pivots, pivot_tol, check_tol, q, r):
    """Solve ``min_q max_r q^T (A + psi) r`` for A (J, K) (a view of the first J x K entries
    of a larger buffer is fine) plus the per-column offset psi (K,). Fills q (J,) and r (K,);
    returns (status, value, pivots)."""
    J, K = q.shape[0], r.shape[0]
    lo, hi = np.inf, -np.inf
    for j in range(J):
        for k in range(K):
            a = A[j, k] + psi[k]
            lo = min(lo, a)
            hi = max(hi, a)
    span = hi - lo
    if not span > 0:                     # a constant game: every pair of mixtures is optimal
        q[:] = 0.0
        r[:] = 0.0
        q[0] = 1.0
        r[0] = 1.0
        return OPTIMAL, lo, 0
    n = J + K                            # columns: x_0..x_{J-1}, then slacks s_0..s_{K-1}
    tab = np.zeros((K + 1, n + 1))
    inv = 1.0 / span
    for k in range(K):
        for j in range(J):
            tab[k, j] = (A[j, k] + psi[k] - lo) * inv + 1.0
        tab[k, J + k] = 1.0
        tab[k, n] = 1.0
    for j in range(J):
        tab[K, j] = -1.0
    basis = np.empty(K, dtype=np.int64)
    for k in range(K):
        basis[k] = J + k
    status = PIVOT_LIMIT
    pivots = 0
    bland_after = 2 * n
    obj = tab[K]
    while pivots < max_pivots:
        # Entering column: most negative reduced cost (Dantzig), or the first (Bland).
        e = -1
        best = -pivot_tol
        for c in range(n):
            if obj[c] < best:
                e = c
                if pivots >= bland_after:
                    break
                best = obj[c]
        if e < 0:
            status = OPTIMAL
            break
        # Leaving row: minimum ratio; ties to the lowest basic variable (Bland).
        p = -1
        ratio = np.inf
        for k in range(K):
            a = tab[k, e]
            if a > pivot_tol:
                t = tab[k, n] / a
                if p < 0 or t < ratio - 1e-14:
                    p, ratio = k, t
                elif t <= ratio + 1e-14 and basis[k] < basis[p]:
                    p, ratio = k, min(ratio, t)
        if p < 0:                        # unbounded: impossible with B >= 1, so numerics
            status = CHECK_FAILED
            break
        piv = 1.0 / tab[p, e]
        row = tab[p]
        for c in range(n + 1):
            row[c] *= piv
        row[e] = 1.0
        for k in range(K + 1):
            if k != p:
                f = tab[k, e]
                if f != 0.0:
                    tk = tab[k]
                    for c in range(n + 1):
                        tk[c] -= f * row[c]
                    tk[e] = 0.0
        basis[p] = e
        pivots += 1
    if status != OPTIMAL:
        return status, np.nan, pivots
    total = obj[n]                       # 1^T x = 1 / (scaled value)
    if not total > 0:
        return CHECK_FAILED, np.nan, pivots
    q[:] = 0.0
    for k in range(K):
        if basis[k] < J:
            q[basis[k]] = max(tab[k, n], 0.0)
    sq = 0.0
    for j in range(J):
        sq += q[j]
    sr = 0.0
    for k in range(K):
        r[k] = max(obj[J + k], 0.0)
        sr += r[k]
    if not (sq > 0 and sr > 0):
        return CHECK_FAILED, np.nan, pivots
    for j in range(J):
        q[j] /= sq
    for k in range(K):
        r[k] /= sr
    value = (1.0 / total - 1.0) * span + lo
    # The certificate of this solve: the best reply to q can gain at most, and to r lose at
    # least, the value (to check_tol of the span).
    upper = -np.inf
    for k in range(K):
        s = 0.0
        for j in range(J):
            s += q[j] * A[j, k]
        upper = max(upper, s + psi[k])
    lower = np.inf
    for j in range(J):
        s = 0.0
        for k in range(K):
            s += (A[j, k] + psi[k]) * r[k]
        lower = min(lower, s)
    tol = check_tol * max(span, abs(value))
    if upper > value + tol or lower < value - tol:
        return CHECK_FAILED, value, pivots
    return OPTIMAL, value, pivots


@dataclass
class MatrixGameResult:
    """Solution of ``min_q max_r q^T A r`` by :func:`solve_small_game`."""

    value: float
    learner_mixture: np.ndarray      # q (J,), the row player's (minimiser's) mixture
    adversary_mixture: np.ndarray    # r (K,), the column player's (maximiser's) mixture
    status: int                      # 0 optimal, 1 pivot limit, 2 check failed
    pivots: int

    @property
    def success(self) -> bool:
        return self.status == OPTIMAL


def solve_small_game(payoff: np.ndarray, offset: np.ndarray | None = None, *,
                     max_pivots: int | None = None, pivot_tol: float = 1e-12,
                     check_tol: float = 1e-9) -> MatrixGameResult:
    """Value and optimal mixtures of ``min_q max_r q^T (payoff + offset) r`` (compiled simplex).

    ``offset`` (K,) is added to every column (the subgame's ``psi_k = w . Phi_k``).
    ``max_pivots`` defaults to ``50 (J + K)``. ``status`` 0 means solved and checked: the best
    replies to both mixtures are within ``check_tol`` of the payoff span of ``value``.
    """
    A = np.asarray(payoff, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] == 0 or A.shape[1] == 0:
        raise ValueError(f'payoff: expected a non-empty 2-D matrix, got shape {A.shape}')
    J, K = A.shape
    psi = np.zeros(K) if offset is None else np.ascontiguousarray(offset, dtype=np.float64)
    if psi.shape != (K,):
        raise ValueError(f'offset: expected shape ({K},), got {psi.shape}')
    if max_pivots is None:
        max_pivots = 50 * (J + K)
    q, r = np.empty(J), np.empty(K)
    status, value, pivots = _simplex(A, psi, int(max_pivots), float(pivot_tol),
                                     float(check_tol), q, r)
    return MatrixGameResult(float(value), q, r, int(status), int(pivots))


def warm_up() -> None:
    """Load (or compile) the kernel for the argument types the solver uses."""
    solve_small_game(np.array([[0.0, 1.0], [1.0, 0.0]]))


warm_up()
