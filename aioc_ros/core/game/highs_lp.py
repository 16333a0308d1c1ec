"""The subgame LP in HiGHS: ``min v`` over the learner's mixture against every adversary row,
kept incrementally (strategies join as rows and columns, re-solves start from the last basis)."""

from __future__ import annotations

import os
import sys

import highspy
import numpy as np


_INF = highspy.kHighsInf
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
