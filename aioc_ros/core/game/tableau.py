"""The subgame's simplex tableau kept between solves: a row and a column join, a few pivots.

The double oracle's subgame changes by one adversary row and one learner column per side and
iteration. Rebuilt from the payoffs at each solve, a warm-started dense simplex must pivot its
whole basis back in first (some 100-200 pivots of O(J K) each at 100-160 strategies, 10-15 ms
on the camera's hardest games, and HiGHS 30-130 ms beyond); the tableau here is kept instead.
A new learner column enters as ``B^-1 a`` (the slack columns hold B^-1) with its reduced
cost from the duals; a new adversary row is reduced against the basic rows and its slack
enters the basis. The dual simplex then restores feasibility (the new row cuts the old
solution), the primal simplex prices the new columns: a handful of pivots.

The LP is :mod:`aioc_ros.core.matrix_game`'s: ``max 1^T x  s.t.  B^T x <= 1 (+ 1e-10 per row
against degeneracy), x >= 0`` with ``B = (A + psi - lo) * inv + 1``; the scale (lo, inv) is
fixed when the tableau is built, and a payoff that would scale outside [0.25, 1000] rebuilds
it (as does pivoting error that fails the solution's check). Every solution is checked as
there (the best replies to both mixtures bracket the value to ``check_tol`` of the span);
the caller falls back to the rebuilt solve, then HiGHS, so a failure costs time, never a
wrong answer.
"""

from __future__ import annotations

import numpy as np

from ..kernels import jit_cached as _jit
from ..matrix_game import CHECK_FAILED, OPTIMAL, PIVOT_LIMIT, _checked

RESCALE = 3                      # status: a new payoff is outside the tableau's scale
_LO_SCALED, _HI_SCALED = 0.25, 1000.0


@_jit
def _entry(X, S, i, e, J):
    return X[i, e] if e < J else S[i, e - J]


@_jit
def _subtract_row(X, S, rhs, dst, src, f, J, n_slacks):
    """Row ``dst`` -= f * row ``src`` over the J x columns and the first n_slacks slacks."""
    xd, sd, xs, ss = X[dst], S[dst], X[src], S[src]
    for c in range(J):
        xd[c] -= f * xs[c]
    for c in range(n_slacks):
        sd[c] -= f * ss[c]
    rhs[dst] -= f * rhs[src]


@_jit
def _pivot(X, S, rhs, dx, ds, basis, J, K, p, e):
    """Pivot column e (x_e for e < J, slack e - J otherwise) into row p."""
    piv = 1.0 / _entry(X, S, p, e, J)
    xp, sp = X[p], S[p]
    for c in range(J):
        xp[c] *= piv
    for c in range(K):
        sp[c] *= piv
    rhs[p] *= piv
    if e < J:
        xp[e] = 1.0
    else:
        sp[e - J] = 1.0
    for i in range(K):
        if i == p:
            continue
        f = _entry(X, S, i, e, J)
        if f != 0.0:
            _subtract_row(X, S, rhs, i, p, f, J, K)
            if e < J:
                X[i, e] = 0.0
            else:
                S[i, e - J] = 0.0
    f = dx[e] if e < J else ds[e - J]
    if f != 0.0:
        for c in range(J):
            dx[c] -= f * xp[c]
        for c in range(K):
            ds[c] -= f * sp[c]
        if e < J:
            dx[e] = 0.0
        else:
            ds[e - J] = 0.0
    basis[p] = e if e < J else -1 - (e - J)


@_jit
def _scaled(a, lo, inv):
    return (a - lo) * inv + 1.0


@_jit
def add_columns(X, S, dx, ds, A, psi, lo, inv, J0, J1, K):
    """Learner columns J0..J1-1 of A (their payoffs against the K rows) join: ``B^-1 a`` and
    the reduced cost ``-1 + y . a``. Returns False when a payoff is outside the scale."""
    a = np.empty(K)
    for j in range(J0, J1):
        for k in range(K):
            a[k] = _scaled(A[j, k] + psi[k], lo, inv)
            if not (_LO_SCALED <= a[k] <= _HI_SCALED):
                return False
        d = -1.0
        for k in range(K):
            d += ds[k] * a[k]
        dx[j] = d
        for i in range(K):
            s = 0.0
            Si = S[i]
            for k in range(K):
                s += Si[k] * a[k]
            X[i, j] = s
    return True


@_jit
def add_rows(X, S, rhs, ds, basis, A, psi, lo, inv, J, K0, K1):
    """Adversary rows K0..K1-1 join, their slacks basic, reduced against the basic rows.
    Returns False when a payoff is outside the scale."""
    for k in range(K0, K1):
        xk, sk = X[k], S[k]
        for j in range(J):
            xk[j] = _scaled(A[j, k] + psi[k], lo, inv)
            if not (_LO_SCALED <= xk[j] <= _HI_SCALED):
                return False
        for c in range(k + 1):
            sk[c] = 0.0
        for i in range(k):
            S[i, k] = 0.0
        sk[k] = 1.0
        rhs[k] = 1.0 + 1e-10 * (1.0 + (k * 0.6180339887498949) % 1.0)
        ds[k] = 0.0
        for i in range(k):
            b = basis[i]
            if b >= 0:
                f = xk[b]
                if f != 0.0:
                    _subtract_row(X, S, rhs, k, i, f, J, k)
                    xk[b] = 0.0
        basis[k] = -1 - k
    return True


@_jit
def _order(b, big):
    return b if b >= 0 else big - b


@_jit
def solve(X, S, rhs, dx, ds, basis, J, K, A, psi, max_pivots, pivot_tol, check_tol, q, r):
    """Dual simplex to feasibility, primal simplex to optimality, from the tableau as it is;
    then the mixtures q (J,), r (K,) and their check. Returns (status, value, pivots)."""
    pivots = 0
    n = J + K
    # Dual simplex: the most negative right-hand side leaves; among the columns that keep
    # the reduced costs non-negative, the minimum ratio enters.
    while True:
        p = -1
        most = -1e-12
        for i in range(K):
            if rhs[i] < most:
                most = rhs[i]
                p = i
        if p < 0:
            for i in range(K):
                if rhs[i] < 0.0:
                    rhs[i] = 0.0
            break
        if pivots >= max_pivots:
            return PIVOT_LIMIT, np.nan, pivots
        e = -1
        ratio = np.inf
        for c in range(n):
            a = _entry(X, S, p, c, J)
            d = dx[c] if c < J else ds[c - J]
            if a < -pivot_tol and d >= -pivot_tol:
                t = max(d, 0.0) / -a
                if t < ratio:
                    ratio = t
                    e = c
        if e < 0:
            return CHECK_FAILED, np.nan, pivots
        _pivot(X, S, rhs, dx, ds, basis, J, K, p, e)
        pivots += 1
    # Primal simplex: Dantzig's rule, Bland's after 2 (J + K) pivots (no cycling).
    bland_after = pivots + 2 * n
    big = 1 << 40
    status = PIVOT_LIMIT
    while pivots < max_pivots:
        e = -1
        best = -pivot_tol
        for c in range(n):
            d = dx[c] if c < J else ds[c - J]
            if d < best:
                e = c
                if pivots >= bland_after:
                    break
                best = d
        if e < 0:
            status = OPTIMAL
            break
        p = -1
        ratio = np.inf
        for i in range(K):
            a = _entry(X, S, i, e, J)
            if a > pivot_tol:
                t = rhs[i] / a
                if p < 0 or t < ratio - 1e-14:
                    p, ratio = i, t
                elif t <= ratio + 1e-14 and _order(basis[i], big) < _order(basis[p], big):
                    p, ratio = i, min(ratio, t)
        if p < 0:
            return CHECK_FAILED, np.nan, pivots
        _pivot(X, S, rhs, dx, ds, basis, J, K, p, e)
        pivots += 1
    if status != OPTIMAL:
        return status, np.nan, pivots
    # x_B of the perturbed right-hand side, as solved (feasible, >= 0): B^-1 of the exact
    # one can be off by |B^-1| 1e-10, which on degenerate subgames (rank 70 of 93 on the
    # camera, |B^-1| ~ 2e6) clamps entries and spoils q by 1e-8 of the span. The duals
    # are the slacks' reduced costs.
    for j in range(J):
        q[j] = 0.0
    for i in range(K):
        b = basis[i]
        if b >= 0:
            q[b] = max(rhs[i], 0.0)
    lo, hi = np.inf, -np.inf
    for k in range(K):
        for j in range(J):
            a = A[j, k] + psi[k]
            lo = min(lo, a)
            hi = max(hi, a)
    for k in range(K):
        r[k] = max(ds[k], 0.0)
    status, value = _checked(A, psi, q, r, hi - lo, check_tol)
    return status, value, pivots


class Tableau:
    """The subgame's tableau over growing strategy sets (see the module doc)."""

    def __init__(self, A: np.ndarray, psi: np.ndarray, J: int, K: int):
        """A tableau of the first J x K payoffs ``A + psi``, from the slack basis."""
        a = A[:J, :K] + psi[None, :K]
        lo, hi = float(a.min()), float(a.max())
        span = hi - lo if hi > lo else max(1.0, abs(hi))
        # Room below and above the payoffs so far: later strategies' payoffs stay in scale.
        self.lo, self.inv = lo - 0.5 * span, 1.0 / (2.0 * span)
        cap_j, cap_k = max(64, 2 * J), max(64, 2 * K)
        self.X = np.zeros((cap_k, cap_j))
        self.S = np.zeros((cap_k, cap_k))
        self.rhs = np.zeros(cap_k)
        self.dx = np.zeros(cap_j)
        self.ds = np.zeros(cap_k)
        self.basis = np.zeros(cap_k, np.int64)
        self.J = self.K = 0
        self.ok = self.grow(A, psi, J, K)

    def _room(self, J: int, K: int) -> None:
        cap_k, cap_j = self.X.shape
        if J <= cap_j and K <= cap_k:
            return
        nj, nk = max(cap_j, 2 * J), max(cap_k, 2 * K)
        X = np.zeros((nk, nj))
        X[:cap_k, :cap_j] = self.X
        S = np.zeros((nk, nk))
        S[:cap_k, :cap_k] = self.S
        self.X, self.S = X, S
        for name, size in (('rhs', nk), ('dx', nj), ('ds', nk), ('basis', nk)):
            old = getattr(self, name)
            new = np.zeros(size, old.dtype)
            new[: old.size] = old
            setattr(self, name, new)

    def grow(self, A: np.ndarray, psi: np.ndarray, J: int, K: int) -> bool:
        """The strategies beyond the tableau's join (columns first, then rows); False when
        a payoff is outside the scale (build a new tableau then)."""
        self._room(J, K)
        if J > self.J:
            if not add_columns(self.X, self.S, self.dx, self.ds, A, psi, self.lo, self.inv,
                               self.J, J, self.K):
                return False
            self.J = J
        if K > self.K:
            if not add_rows(self.X, self.S, self.rhs, self.ds, self.basis, A, psi, self.lo,
                            self.inv, self.J, self.K, K):
                return False
            self.K = K
        return True

    def solve(self, A: np.ndarray, psi: np.ndarray, check_tol: float = 1e-9):
        """``(status, value, q, r, pivots)`` of the subgame over the tableau's strategies."""
        J, K = self.J, self.K
        q, r = np.empty(J), np.empty(K)
        status, value, pivots = solve(self.X, self.S, self.rhs, self.dx, self.ds, self.basis,
                                      J, K, A, psi, 4 * (J + K) + 100, 1e-12, check_tol, q, r)
        return status, value, q, r, pivots

    def refactor(self, A: np.ndarray, psi: np.ndarray) -> bool:
        """The tableau recomputed from its basis (``B^-1`` by a dense solve): the pivots'
        rounding gone. False when the basis matrix is singular."""
        J, K = self.J, self.K
        M = ((A[:J, :K] + psi[None, :K] - self.lo) * self.inv + 1.0).T     # (K, J) rows
        basis = self.basis[:K]
        Bm = np.zeros((K, K))
        x_rows = basis >= 0
        Bm[:, x_rows] = M[:, basis[x_rows]]
        Bm[-1 - basis[~x_rows], np.flatnonzero(~x_rows)] = 1.0
        try:
            inv = np.linalg.inv(Bm)
        except np.linalg.LinAlgError:
            return False
        if not np.all(np.isfinite(inv)):
            return False
        b = 1.0 + 1e-10 * (1.0 + (np.arange(K) * 0.6180339887498949) % 1.0)
        self.X[:K, :J] = inv @ M
        self.S[:K, :K] = inv
        self.rhs[:K] = inv @ b
        c_b = np.where(x_rows, -1.0, 0.0)
        u = c_b @ inv
        self.dx[:J] = -1.0 - u @ M
        self.ds[:K] = -u
        # Exact zeros where the basic columns are (the pivots set them so too).
        rows = np.arange(K)
        self.X[rows[x_rows], basis[x_rows]] = 1.0
        self.dx[basis[x_rows]] = 0.0
        self.ds[-1 - basis[~x_rows]] = 0.0
        return True

