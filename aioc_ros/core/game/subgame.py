"""The subgame: the matrix game over the strategy sets at fixed w, solved by HiGHS
(incremental) or by the compiled dense simplex of :mod:`aioc_ros.core.matrix_game`."""

from __future__ import annotations

import numpy as np

from ..kernels import row_dots as _row_dots
from ..matrix_game import OPTIMAL as _OPTIMAL, _simplex
# The HiGHS model of the subgame, below the strategy sets (which keep one up to date).
from .highs_lp import _SubgameLP, new_highs, solve_matrix_game  # noqa: F401
from .strategy_sets import StrategySets
from .tableau import Tableau

_NO_WARM = np.empty(0, np.int64)

SUBGAMES = ('auto', 'compiled', 'highs')
# 'auto': the compiled simplex while the subgame has at most this many payoff entries, HiGHS
# above. Warm-started, the compiled solver beat HiGHS at every subgame size the camera suite
# reaches (0.67 against 1.9 ms at 80 x 80; docs/solver.md); beyond, a dense
# tableau's O(J K) per pivot is left to HiGHS's sparse LU.
COMPILED_MAX_ENTRIES = 160 * 160
# The kept tableau (:mod:`.tableau`) takes a few pivots of O(J K) a solve at any size; up to
# this many payoff entries (a 500 x 1000 tableau, 4 MB) it is used before the rebuilt one.
TABLEAU_MAX_ENTRIES = 500 * 500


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

    def __init__(self, sets: StrategySets, w: np.ndarray, mode: str):
        self.sets, self.w, self.mode = sets, w, mode
        self.fallbacks = 0
        self.compiled_solves = self.highs_solves = 0
        self._basis = None       # the last compiled solve's basis and its J (warm starts)
        self._tableau = None     # the kept tableau, grown as strategies join
        self.tableau_solves = self.refactors = 0
        self.tableau_failed = False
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
        self._tableau = None
        if self.sets.lp is not None:
            self.sets.lp.set_psi(self.psi())

    def solve(self):
        sets = self.sets
        J, K = sets.sizes
        # Not on sets the compiled loop can run (fused): there the Python loop takes the
        # compiled loop's steps to the last bit, rebuilt simplex included.
        if not (self.fallbacks or self.tableau_failed or sets.fused) and self.mode != 'highs' \
                and J * K <= TABLEAU_MAX_ENTRIES:
            out = self._tableau_solve(J, K)
            if out is not None:
                return out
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

    def _tableau_solve(self, J: int, K: int):
        """The subgame from the kept tableau (a new one when a payoff leaves its scale);
        None when its solution fails the check (the rebuilt solve follows)."""
        A, psi = self.sets.losses, self.psi()
        tab = self._tableau
        if tab is None or not tab.grow(A, psi, J, K):
            tab = self._tableau = Tableau(A, psi, J, K)
            if not tab.ok:
                self._tableau = None
                return None
        status, value, q, r, self.pivots = tab.solve(A, psi)
        if status != _OPTIMAL:
            # Rounding of many pivots over near-parallel strategies: the same basis,
            # recomputed, then solved on from there; else a new tableau.
            self.refactors += 1
            if tab.refactor(A, psi):
                status, value, q, r, self.pivots = tab.solve(A, psi)
            if status != _OPTIMAL:
                tab = self._tableau = Tableau(A, psi, J, K)
                if tab.ok:
                    status, value, q, r, self.pivots = tab.solve(A, psi)
        if status != _OPTIMAL:
            # Degenerate enough to stall the dense simplex (the rebuilt one would too): the
            # rest of this game's solves go the rebuilt way, then HiGHS.
            self._tableau = None
            self.tableau_failed = True
            return None
        self.tableau_solves += 1
        return float(value), q, r

