"""A compiled dense simplex for small zero-sum matrix games (the double oracle's subgame).

The subgame of :func:`aioc_ros.core.solve_game` has tens of rows and columns; HiGHS solves it
exactly but spends most of a call on its own set-up, which on the 9x9 grid games is more than
the passes. Here the game ``min_q max_r q^T A r`` becomes the textbook LP of the row player,
scaled so that every payoff lies in [1, 2]::

    B = (A - min A) / (max A - min A) + 1,   max 1^T x  s.t.  B^T x <= 1,  x >= 0,

whose slack basis is feasible (no phase 1). At the optimum ``q = x / 1^T x``, and the
column player's mixture is the dual (the objective row under the slacks, normalised); the
value is their payoff. Dantzig's rule, switched to Bland's rule after
``2 (J + K)`` pivots so that degeneracy cannot cycle; ratio ties go to the lowest basic index.
A warm start (the previous solve's basic rows) is pivoted in first and repaired by the dual
simplex (see ``_crash``); in the double oracle it cuts the pivots of a re-solve to a few.

Every solution is checked before it is returned: the best replies to the two mixtures must
agree to ``check_tol`` of the payoff span, and ``value`` is the mixtures' payoff between them
(the status is 0 only then), so a failure is reported, never a wrong answer; :func:`aioc_ros.core.solve_game` then falls back to HiGHS.
In the double oracle an approximate subgame solution could not break the certificate anyway
(the bounds come from best responses to the mixtures); it could only cost iterations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernels import jit_cached as _jit

OPTIMAL, PIVOT_LIMIT, CHECK_FAILED = 0, 1, 2


@_jit
def _fill(tab, basis, A, psi, lo, inv):
    """The slack-basis tableau of the scaled game (rows: columns k of A; last row: objective)."""
    K = tab.shape[0] - 1
    J = tab.shape[1] - 1 - K
    n = J + K
    tab[:] = 0.0
    for k in range(K):
        for j in range(J):
            tab[k, j] = (A[j, k] + psi[k] - lo) * inv + 1.0
        tab[k, J + k] = 1.0
        # The right-hand side 1, perturbed by 1e-10 per row (differently in each): repeated
        # adversary strategies make the LP degenerate, where Dantzig's rule stalled for
        # thousands of pivots on 60-130-strategy camera subgames. The solution is then read
        # from the final basis with the exact right-hand side (see _simplex).
        tab[k, n] = 1.0 + 1e-10 * (1.0 + (k * 0.6180339887498949) % 1.0)
        basis[k] = J + k
    for j in range(J):
        tab[K, j] = -1.0


@_jit
def _pivot(tab, basis, p, e):
    rows, cols = tab.shape
    row = tab[p]
    piv = 1.0 / row[e]
    for c in range(cols):
        row[c] *= piv
    row[e] = 1.0
    for k in range(rows):
        if k != p:
            f = tab[k, e]
            if f != 0.0:
                tk = tab[k]
                for c in range(cols):
                    tk[c] -= f * row[c]
                tk[e] = 0.0
    basis[p] = e


@_jit
def _crash(tab, basis, warm, rows, pivot_tol):
    """Pivot the warm start's x columns into the basis (each on the slack row where its entry
    is largest among ``rows``, the rows whose slack the previous basis had left: so that
    basis is rebuilt as it was), then restore primal feasibility by the dual simplex over the columns that are
    dual feasible. Returns the pivots made, or -1 when that fails (start again from slacks).

    Why this works in the double oracle: the previous optimum's basis, with the new
    adversary's row (its slack basic, dual 0), leaves the old columns' reduced costs as they
    were (>= 0); only the new row is violated (the new response cuts the old solution), which
    the dual simplex repairs in a few pivots; the primal simplex then prices the new column."""
    K = tab.shape[0] - 1
    n = tab.shape[1] - 1
    J = n - K
    pivots = 0
    for i in range(warm.shape[0]):
        j = warm[i]
        if j < 0 or j >= J:
            continue
        p = -1
        best = 1e-9
        for k in range(K):
            if basis[k] >= J and rows[k] and abs(tab[k, j]) > best:
                best = abs(tab[k, j])
                p = k
        if p < 0:
            for k in range(K):
                if basis[k] >= J and abs(tab[k, j]) > best:
                    best = abs(tab[k, j])
                    p = k
        if p >= 0:
            _pivot(tab, basis, p, j)
            pivots += 1
    obj = tab[K]
    for _ in range(4 * (K + J)):
        p = -1
        most = -1e-12
        for k in range(K):
            if tab[k, n] < most:
                most = tab[k, n]
                p = k
        if p < 0:
            for k in range(K):           # rounding-level negatives: a degenerate zero
                if tab[k, n] < 0.0:
                    tab[k, n] = 0.0
            return pivots
        e = -1
        ratio = np.inf
        for c in range(n):
            a = tab[p, c]
            if a < -pivot_tol and obj[c] >= -pivot_tol:
                t = max(obj[c], 0.0) / -a
                if t < ratio:
                    ratio = t
                    e = c
        if e < 0:
            return -1
        _pivot(tab, basis, p, e)
        pivots += 1
    return -1


@_jit
def _bracket(A, psi, q, r):
    """``(value, upper, lower)`` of mixtures q (J,), r (K,) in ``A + psi``: their payoff, the
    best reply to q and the best reply to r (a solution is optimal when the two agree)."""
    J, K = q.shape[0], r.shape[0]
    upper = -np.inf
    value = 0.0
    for k in range(K):
        s = 0.0
        for j in range(J):
            s += q[j] * A[j, k]
        upper = max(upper, s + psi[k])
        value += (s + psi[k]) * r[k]
    lower = np.inf
    for j in range(J):
        s = 0.0
        for k in range(K):
            s += (A[j, k] + psi[k]) * r[k]
        lower = min(lower, s)
    return value, upper, lower


@_jit
def _simplex(A, psi, max_pivots, pivot_tol, check_tol, q, r, warm, rows, basis):
    """Solve ``min_q max_r q^T (A + psi) r`` for A (J, K) (a view of the first J x K entries
    of a larger buffer is fine) plus the per-column offset psi (K,). Fills q (J,), r (K,) and
    basis (K,) (the final basic columns: x_j as j, slack k as J + k); ``warm``: x columns to
    start from (a previous solve's basic x, same indices), may be empty; ``rows`` (K,) bool:
    the rows to pivot them in (where the previous basis had no slack). Returns
    (status, value, pivots)."""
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
        for k in range(K):
            basis[k] = J + k
        return OPTIMAL, lo, 0
    n = J + K                            # columns: x_0..x_{J-1}, then slacks s_0..s_{K-1}
    tab = np.empty((K + 1, n + 1))
    inv = 1.0 / span
    _fill(tab, basis, A, psi, lo, inv)
    pivots = 0
    if warm.shape[0] > 0:
        pivots = _crash(tab, basis, warm, rows, pivot_tol)
        if pivots < 0:
            _fill(tab, basis, A, psi, lo, inv)
            pivots = 0
    status = PIVOT_LIMIT
    bland_after = pivots + 2 * n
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
        _pivot(tab, basis, p, e)
        pivots += 1
    if status != OPTIMAL:
        return status, np.nan, pivots
    # The basic solution for the exact right-hand side 1: x_B = B^-1 1, B^-1 being the
    # tableau's slack columns (the reduced costs, so the duals, do not depend on it).
    q[:] = 0.0
    for k in range(K):
        if basis[k] < J:
            x = 0.0
            for i in range(K):
                x += tab[k, J + i]
            q[basis[k]] = max(x, 0.0)
    for k in range(K):
        r[k] = max(obj[J + k], 0.0)
    status, value = _checked(A, psi, q, r, span, check_tol)
    return status, value, pivots


@_jit
def _checked(A, psi, q, r, span, check_tol):
    """Normalise the LP's q (J,) and r (K,) (non-negative) to mixtures and check them:
    ``(OPTIMAL or CHECK_FAILED, value)``.

    The certificate of a solve: the best reply to q gains at most ``upper``, the best reply
    to r loses at least ``lower``, and the value is the mixtures' own payoff (between the
    two). Read from the mixtures, not from 1 / 1^T x: where degenerate basic variables were
    clamped at 0 the mixtures stay optimal but that sum is off (1e-6 relative seen)."""
    sq = 0.0
    for j in range(q.shape[0]):
        sq += q[j]
    sr = 0.0
    for k in range(r.shape[0]):
        sr += r[k]
    if not (sq > 0 and sr > 0):
        return CHECK_FAILED, np.nan
    for j in range(q.shape[0]):
        q[j] /= sq
    for k in range(r.shape[0]):
        r[k] /= sr
    value, upper, lower = _bracket(A, psi, q, r)
    if upper - lower > check_tol * max(span, abs(value)):
        return CHECK_FAILED, value
    return OPTIMAL, value


@dataclass
class MatrixGameResult:
    """Solution of ``min_q max_r q^T A r`` by :func:`solve_small_game`."""

    value: float
    learner_mixture: np.ndarray      # q (J,), the row player's (minimiser's) mixture
    adversary_mixture: np.ndarray    # r (K,), the column player's (maximiser's) mixture
    status: int                      # 0 optimal, 1 pivot limit, 2 check failed
    pivots: int
    basic_rows: np.ndarray           # the rows j whose x_j is basic at the end (warm starts)

    @property
    def success(self) -> bool:
        return self.status == OPTIMAL


def solve_small_game(payoff: np.ndarray, offset: np.ndarray | None = None, *,
                     max_pivots: int | None = None, pivot_tol: float = 1e-12,
                     check_tol: float = 1e-9,
                     warm_start: np.ndarray | None = None) -> MatrixGameResult:
    """Value and optimal mixtures of ``min_q max_r q^T (payoff + offset) r`` (compiled simplex).

    ``offset`` (K,) is added to every column (the subgame's ``psi_k = w . Phi_k``).
    ``max_pivots`` defaults to ``50 (J + K)``. ``status`` 0 means solved and checked: the best
    replies to both mixtures are within ``check_tol`` of the payoff span of ``value``.
    ``warm_start``: row indices to start the basis from (``result.basic_rows`` of a solve of a
    game with the same first rows, e.g. before a row and a column joined); any list is sound.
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
    warm = (np.empty(0, np.int64) if warm_start is None
            else np.ascontiguousarray(warm_start, dtype=np.int64))
    basis = np.empty(K, np.int64)
    status, value, pivots = _simplex(A, psi, int(max_pivots), float(pivot_tol),
                                     float(check_tol), q, r, warm, np.ones(K, np.bool_), basis)
    return MatrixGameResult(float(value), q, r, int(status), int(pivots), basis[basis < J])


def warm_up() -> None:
    """Load (or compile) the kernel for the argument types the solver uses."""
    solve_small_game(np.array([[0.0, 1.0], [1.0, 0.0]]))
    solve_small_game(np.array([[0.0, 1.0], [1.0, 0.0]]), warm_start=[0])


warm_up()
