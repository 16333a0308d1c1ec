"""The subgame: the matrix game over the strategy sets at fixed w, solved by HiGHS
(incremental) or by the compiled dense simplex of :mod:`aioc_ros.core.matrix_game`."""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

import highspy
import numpy as np

from ..kernels import row_dots as _row_dots
from ..matrix_game import OPTIMAL as _OPTIMAL, _simplex

if TYPE_CHECKING:
    from .strategy_sets import StrategySets


_INF = highspy.kHighsInf
_NO_WARM = np.empty(0, np.int64)


_banner_shown = False


def new_highs() -> highspy.Highs:
    """A silent HiGHS instance.

    HiGHS prints its banner to the C-level stdout when the first instance of a process is
    made, before any option can switch output off; every worker of a parallel sweep would print
    it. The first construction runs with file descriptor 1 pointed at /dev/null.
    """
    global _banner_shown
    if _banner_shown:
        h = highspy.Highs()
    else:
        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, 'wb') as null:
                os.dup2(null.fileno(), 1)
                h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        _banner_shown = True
    h.silent()
    h.setOptionValue('output_flag', False)
    return h


class _SubgameLP:
    """``min v  s.t.  sum_j l[j, k] q_j - v <= -psi_k,  sum_j q_j = 1,  q >= 0`` in HiGHS.

    Column 0 is v, column 1 + j is q_j; row 0 is the simplex row, row 1 + k is adversary k.
    Rows and columns are added in place, so each re-solve starts from the last basis.
    """

    def __init__(self):
        h = new_highs()
        h.addCol(1.0, -_INF, _INF, 0, np.empty(0, np.int32), np.empty(0))
        h.addRow(1.0, 1.0, 0, np.empty(0, np.int32), np.empty(0))
        self.h = h
        self.n_learner = 0
        self.n_adversary = 0

    def add_learner(self, losses: np.ndarray) -> None:
        """A new q column with its loss against every existing adversary row."""
        K = self.n_adversary
        idx = np.arange(K + 1, dtype=np.int32)
        vals = np.concatenate(([1.0], losses[:K]))
        self.h.addCol(0.0, 0.0, _INF, K + 1, idx, vals)
        self.n_learner += 1

    def add_adversary(self, losses: np.ndarray, psi: float) -> None:
        """A new row with its loss against every existing learner column."""
        J = self.n_learner
        idx = np.arange(J + 1, dtype=np.int32)
        vals = np.concatenate(([-1.0], losses[:J]))
        self.h.addRow(-_INF, -psi, J + 1, idx, vals)
        self.n_adversary += 1

    def set_psi(self, psi: np.ndarray) -> None:
        K = self.n_adversary
        if K:
            rows = np.arange(1, K + 1, dtype=np.int32)
            self.h.changeRowsBounds(K, rows, np.full(K, -_INF), -np.asarray(psi, float))

    def solve(self):
        h = self.h
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return None
        sol = h.getSolution()
        x = np.asarray(sol.col_value)
        q = _distribution(x[1:])
        r = _distribution(-np.asarray(sol.row_dual)[1:])
        return float(x[0]), q, r


def _distribution(x: np.ndarray) -> np.ndarray:
    x = np.maximum(x, 0.0)              # np.clip costs 10x more on these small arrays
    s = x.sum()
    return x / s if s > 0 else np.full(x.size, 1.0 / x.size)


def solve_matrix_game(payoff: np.ndarray):
    """Value and optimal mixtures of the zero-sum game ``min_q max_r q^T M r`` by LP.

    Returns ``(value, q, r)``; the row player minimises. Used for subgames and in tests.
    """
    M = np.asarray(payoff, dtype=float)
    lp = _SubgameLP()
    J, K = M.shape
    for k in range(K):
        lp.add_adversary(np.empty(0), 0.0)
    for j in range(J):
        lp.add_learner(M[j])
    out = lp.solve()
    if out is None:
        raise RuntimeError('solve_matrix_game: HiGHS did not reach an optimal solution')
    return out


SUBGAMES = ('auto', 'compiled', 'highs')
# 'auto': the compiled simplex while the subgame has at most this many payoff entries, HiGHS
# above. Warm-started, the compiled solver beat HiGHS at every subgame size the camera suite
# reaches (0.67 against 1.9 ms at 80 x 80; docs/solver.md); beyond, a dense
# tableau's O(J K) per pivot is left to HiGHS's sparse LU.
COMPILED_MAX_ENTRIES = 160 * 160


class _Subgame:
    """The subgame of a :class:`StrategySets` at fixed w, solved by HiGHS (incremental: rows
    and columns join the model, each re-solve starts from the last basis) or by the compiled
    dense simplex of :mod:`aioc_ros.core.matrix_game` (on the stored payoffs, warm-started
    from the last compiled solve's basis).

    The compiled solver's solution is checked (its mixtures' best replies bracket its value)
    and its pivots are limited; after a failure the game's remaining solves go to HiGHS
    (built then from the stored payoffs, and warm from there on), since a cold re-solve of
    a large degenerate subgame is where the dense tableau is slow.
    """

    def __init__(self, sets: 'StrategySets', w: np.ndarray, mode: str):
        self.sets, self.w, self.mode = sets, w, mode
        self.fallbacks = 0
        self.compiled_solves = self.highs_solves = 0
        self._basis = None       # the last compiled solve's basis and its J (warm starts)
        if mode == 'highs':
            sets.subgame_lp().set_psi(self.psi())
        else:
            # Nothing keeps a HiGHS model up to date until one is needed (auto: a large
            # subgame; a fallback): it is built then from the stored payoffs.
            sets.lp = None

    def psi(self) -> np.ndarray:
        # Summed as the compiled loop sums it where that loop can run (sets.fused), else BLAS.
        if self.sets.fused:
            return _row_dots(self.sets.adversary_features.view, self.w)
        return self.sets.adversary_features.view @ self.w

    def reset_psi(self) -> None:
        """After pruning (the HiGHS model, if any, was rebuilt with psi = 0)."""
        self._basis = None                   # indices moved
        if self.sets.lp is not None:
            self.sets.lp.set_psi(self.psi())

    def solve(self):
        sets = self.sets
        J, K = sets.sizes
        if not self.fallbacks and (self.mode == 'compiled' or
                                   (self.mode == 'auto' and J * K <= COMPILED_MAX_ENTRIES)):
            q, r = np.empty(J), np.empty(K)
            # Warm start: the last basis, rebuilt by pivoting its learner columns in on the
            # rows whose slack it had left (strategies only join between solves here).
            rows = np.zeros(K, np.bool_)
            if self._basis is None:
                warm = _NO_WARM
            else:
                old, J0 = self._basis
                warm = old[old < J0]
                rows[: old.size] = True
                rows[old[old >= J0] - J0] = False
            basis = np.empty(K, np.int64)
            # The double oracle's re-solves take a few dozen pivots (at most 178 in the camera
            # suite at J + K = 170); a solve that needs many more is stalling: HiGHS then.
            status, value, self.pivots = _simplex(sets.losses, self.psi(), 4 * (J + K) + 100,
                                                  1e-12, 1e-9, q, r, warm, rows, basis)
            self.status = status
            if status == _OPTIMAL:
                self.compiled_solves += 1
                self._basis = (basis, J)
                return float(value), q, r
            self._basis = None
            self.fallbacks += 1
        if sets.lp is None:
            sets.subgame_lp().set_psi(self.psi())
        self.highs_solves += 1
        return sets.lp.solve()
