"""The AIOC game for fixed weights: payoffs from marginals, subgame LP, double oracle.

Rows are learner policies j (the learner minimises), columns adversary policies k (the
adversary maximises)::

    M[j, k] = l[j, k] + psi_k,   l[j, k] = sum_t ml_j[t] . (L^T md_k[t]),   psi_k = w . Phi_k

with ``Phi_k = E[sum_t phi(S_t) | adversary policy k]``. Only ``psi`` depends on w, and with
``sum_j q_j = 1`` the LP row of column k, ``sum_j M[j, k] q_j <= v``, is
``sum_j l[j, k] q_j - v <= -psi_k``: a new w changes only row bounds, so HiGHS re-solves from
the previous basis and the strategy sets carry over between w steps (Algorithm 2).
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import highspy
import numpy as np

from . import kernels as _k
from ._blas import one_blas_thread
from .kernels import check_kernels
from .matrix_game import OPTIMAL as _OPTIMAL, _simplex
from .policy import mixture_policy
from .process import DecisionProcess
from .response_threads import both, response_threads
from .structures import Features, StateLoss, as_features, as_loss

_INF = highspy.kHighsInf
_NO_WARM = np.empty(0, np.int64)
_NO_BASE = np.zeros((1, 1))


class _Stack:
    """A growable stack of equally shaped arrays (amortised O(1) append, O(1) view)."""

    def __init__(self, shape: tuple, dtype=float):
        self._data = np.empty((4,) + tuple(shape), dtype=dtype)
        self.n = 0

    def append(self, x: np.ndarray) -> None:
        if self.n == self._data.shape[0]:
            # 1.5x, not 2x: a camera fit holds hundreds of these stacks of 100-300 kB rows,
            # and the unused half of doubled capacity was most of its memory.
            grown = np.empty((self.n + max(4, self.n // 2),) + self._data.shape[1:],
                             dtype=self._data.dtype)
            grown[: self.n] = self._data[: self.n]
            self._data = grown
        self._data[self.n] = x
        self.n += 1

    @property
    def view(self) -> np.ndarray:
        return self._data[: self.n]

    def keep(self, idx: np.ndarray) -> None:
        k = len(idx)
        data = np.empty((k + max(4, k // 2),) + self._data.shape[1:], dtype=self._data.dtype)
        data[:k] = self._data[idx]
        self._data = data
        self.n = k


class _Payoffs:
    """The growable (J, K) payoff matrix ``l[j, k]``: rows and columns are written in place
    into a buffer grown geometrically in each dimension, instead of a ``vstack``/``hstack``
    copy of the whole matrix per new strategy."""

    def __init__(self):
        self._data = np.zeros((8, 8))
        self.J = self.K = 0

    def _fit(self, J: int, K: int) -> None:
        cj, ck = self._data.shape
        if J > cj or K > ck:
            grown = np.zeros((max(J, cj + cj // 2), max(K, ck + ck // 2)))
            grown[: self.J, : self.K] = self._data[: self.J, : self.K]
            self._data = grown

    def add_row(self, row: np.ndarray) -> None:
        self._fit(self.J + 1, self.K)
        self._data[self.J, : self.K] = row
        self.J += 1

    def add_column(self, col: np.ndarray) -> None:
        self._fit(self.J, self.K + 1)
        self._data[: self.J, self.K] = col
        self.K += 1

    def keep(self, keep_j: np.ndarray, keep_k: np.ndarray) -> None:
        kept = self._data[np.ix_(keep_j, keep_k)]
        self._data = np.zeros((max(8, kept.shape[0] + kept.shape[0] // 2),
                               max(8, kept.shape[1] + kept.shape[1] // 2)))
        self.J, self.K = kept.shape
        self._data[: self.J, : self.K] = kept

    @property
    def view(self) -> np.ndarray:
        return self._data[: self.J, : self.K]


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
# reaches (0.67 against 1.9 ms at 80 x 80; docs/solver.md, fourth session); beyond, a dense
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


class StrategySets:
    """The deterministic policies found so far for one (demonstrator, learner, loss, features).

    Holds everything the payoff needs, so that a later :func:`solve_game` with other weights
    (or after pruning) starts from them: pass it as ``warm_start``.
    """

    def __init__(self, demonstrator: DecisionProcess, learner: DecisionProcess, loss: StateLoss,
                 features: Features, kernels: str = 'numba', subgame: bool = True):
        self.demonstrator, self.learner, self.loss, self.features = demonstrator, learner, loss, features
        self.kernels = check_kernels(kernels)
        T = demonstrator.horizon
        Gd, Gl = loss.matrix.shape
        # Only what the payoffs need is kept per strategy: the policy (compact integers) and
        # its "moments": the marginals reduced to loss groups or, when the loss has a low-rank
        # factorisation L = U V^T (StateLoss.factors), to the r columns of U or V. Full (T, S)
        # marginals are recomputed at the end for the few strategies in the support; keeping
        # them cost 0.6-1.3 GB per camera fit.
        # The numpy reference keeps the arithmetic of the code before issue 10 (group sums).
        factors = loss.factors() if self.kernels == 'numba' else None
        if factors is not None:
            U, V = factors
            # Per-state factors, so that moments and rewards are one product with the (T, S)
            # marginals or the (T, r) mixture moments, without a group sum or expansion.
            self._u = U if loss.demonstrator_groups is None else U[loss.demonstrator_groups]
            self._v = V if loss.learner_groups is None else V[loss.learner_groups]
            rd = rl = U.shape[1]
        else:
            self._u = self._v = None
            rd, rl = Gd, Gl
        self.learner_policies = _Stack((T, learner.n_states), _action_dtype(learner.n_actions))
        self.learner_reduced = _Stack((T * rl,))
        self.adversary_policies = _Stack((T, demonstrator.n_states),
                                         _action_dtype(demonstrator.n_actions))
        self.adversary_reduced = _Stack((T * rd,))
        self.adversary_features = _Stack((features.n_features,))
        # Without factors (a full-rank loss, e.g. the grid's cell distance) each strategy also
        # keeps its loss product in group space, ``L mlg_j`` or ``L^T mdg_k`` (computed anyway
        # for its payoff row or column): a best response's reward against a mixture is then a
        # weighted sum of stored rows (one compiled call) instead of a mixture and a (T, G) x
        # (G, G) product per iteration and side. Twice the per-strategy memory of the reduced
        # marginals; the numpy reference keeps the old arithmetic.
        self._partners = self.kernels == 'numba' and self._u is None
        if self._partners:
            self.learner_partner = _Stack((T * Gd,))
            self.adversary_partner = _Stack((T * Gl,))
            self._groups_d = _groups_arg(loss.demonstrator_groups)
            self._groups_l = _groups_arg(loss.learner_groups)
        self._payoffs = _Payoffs()           # l[j, k]
        self.age_learner: list = []          # insertion counter, to keep the newest on pruning
        self.age_adversary: list = []
        self._clock = 0
        # The subgame LP of solve_game, kept up to date as strategies join. fit_lp has its own
        # LP (subgame=False): this one is then built only if solve_game is called with the sets.
        self.lp: Optional[_SubgameLP] = _SubgameLP() if subgame else None

    @property
    def sizes(self) -> tuple:
        return self.learner_policies.n, self.adversary_policies.n

    @property
    def losses(self) -> np.ndarray:
        """The (J, K) loss part of the payoffs, ``l[j, k]`` (a view: copy to keep it)."""
        return self._payoffs.view

    @property
    def factored(self) -> bool:
        return self._u is not None

    def stored_marginals(self) -> tuple:
        """(learner, adversary) stacks of the strategies' full (T * S) marginals where the
        reduced ones are the marginals themselves (no groups, no factors), else None."""
        if self._u is not None:
            return None, None
        return (self.learner_reduced.view if self.loss.learner_groups is None else None,
                self.adversary_reduced.view if self.loss.demonstrator_groups is None else None)

    def adversary_reward(self, learner_mixture: np.ndarray,
                         plus: Optional[np.ndarray] = None) -> np.ndarray:
        """Expected loss of each demonstrator state against a learner mixture: (T, S_d).

        ``plus`` (T, S_d) is added (the feature reward), fused with the expansion to states.
        """
        T = self.demonstrator.horizon
        if self._partners:
            g = self._groups_d
            return _k.mix_expand(np.asarray(learner_mixture, float), self.learner_partner.view,
                                 T, g, g.size > 0, _NO_BASE if plus is None else plus,
                                 plus is not None)
        mix = _mix(learner_mixture, self.learner_reduced.view)
        if self._u is not None:
            x = mix.reshape(T, -1) @ self._u.T
            return x if plus is None else x + plus
        mlg = mix.reshape(T, self.loss.matrix.shape[1])
        return self._expand(mlg @ self.loss.matrix.T, self.loss.demonstrator_groups, plus)

    def learner_cost(self, adversary_mixture: np.ndarray) -> np.ndarray:
        """Expected loss of each learner state against an adversary mixture: (T, S_l)."""
        T = self.demonstrator.horizon
        if self._partners:
            g = self._groups_l
            return _k.mix_expand(np.asarray(adversary_mixture, float),
                                 self.adversary_partner.view, T, g, g.size > 0, _NO_BASE, False)
        mix = _mix(adversary_mixture, self.adversary_reduced.view)
        if self._v is not None:
            return mix.reshape(T, -1) @ self._v.T
        mdg = mix.reshape(T, self.loss.matrix.shape[0])
        return self._expand(mdg @ self.loss.matrix, self.loss.learner_groups, None)

    def _expand(self, x: np.ndarray, groups: Optional[np.ndarray],
                plus: Optional[np.ndarray]) -> np.ndarray:
        """(T, G) per-group values -> (T, S) per-state values (+ plus)."""
        if groups is not None and self.kernels == 'numba':
            return _k.expand_add(x, groups, _NO_BASE if plus is None else plus, plus is not None)
        x = x if groups is None else x[:, groups]
        return x if plus is None else x + plus

    def _reduce(self, m: np.ndarray, learner_side: bool) -> np.ndarray:
        """(T, S) marginals of one side -> (T, G) loss-group marginals, or (T, r) moments."""
        if self._u is not None:
            return m @ (self._v if learner_side else self._u)
        loss = self.loss
        groups = loss.learner_groups if learner_side else loss.demonstrator_groups
        if groups is not None and self.kernels == 'numba':
            return _k.group_sum(m, groups, loss.matrix.shape[1 if learner_side else 0])
        return loss.reduce_learner(m) if learner_side else loss.reduce_demonstrator(m)

    def add_learner(self, policy: np.ndarray) -> None:
        m = _marginals(self.learner, policy, self.kernels)
        mlg = self._reduce(m, True)
        # l[j, k] for the new row: <Lg^T mdg_k, mlg_j> (or <U^T mdg_k, V^T mlg_j>) over all
        # columns at once.
        partner = mlg if self._u is not None else mlg @ self.loss.matrix.T
        row = self.adversary_reduced.view @ partner.ravel()
        self.learner_policies.append(policy)
        self.learner_reduced.append(mlg.ravel())
        if self._partners:
            self.learner_partner.append(partner.ravel())
        self._payoffs.add_row(row)
        if self.lp is not None:
            self.lp.add_learner(row)
        self.age_learner.append(self._tick())

    def add_adversary(self, policy: np.ndarray, weights: np.ndarray) -> None:
        m = _marginals(self.demonstrator, policy, self.kernels)
        mdg = self._reduce(m, False)
        partner = mdg if self._u is not None else mdg @ self.loss.matrix
        col = self.learner_reduced.view @ partner.ravel()
        phi = self.features.expectation(m)
        self.adversary_policies.append(policy)
        self.adversary_reduced.append(mdg.ravel())
        if self._partners:
            self.adversary_partner.append(partner.ravel())
        self.adversary_features.append(phi)
        self._payoffs.add_column(col)
        if self.lp is not None:
            self.lp.add_adversary(col, float(phi @ weights))
        self.age_adversary.append(self._tick())

    def _tick(self) -> int:
        self._clock += 1
        return self._clock

    def prune(self, learner_weights: np.ndarray, adversary_weights: np.ndarray,
              max_strategies: int, keep_recent: int = 2, rebuild_lp: bool = True) -> bool:
        """Drop zero-weight strategies when a set is larger than ``max_strategies``.

        The newest ``keep_recent`` of each set always stay (they are the freshest best
        responses and likely to matter at the next w). Returns True when anything was dropped;
        the LP is then rebuilt (cheap: the payoff entries are kept) unless ``rebuild_lp`` is
        False (the one-LP fit keeps its own LP). ``kept`` then holds the indices that stayed.
        """
        J, K = self.sizes
        if J <= max_strategies and K <= max_strategies:
            return False
        keep_j = _keep(learner_weights, self.age_learner, keep_recent)
        keep_k = _keep(adversary_weights, self.age_adversary, keep_recent)
        if keep_j.size == J and keep_k.size == K:
            return False
        self.kept = (keep_j, keep_k)
        partners = ((self.learner_partner,), (self.adversary_partner,)) if self._partners \
            else ((), ())
        for s in (self.learner_policies, self.learner_reduced) + partners[0]:
            s.keep(keep_j)
        for s in (self.adversary_policies, self.adversary_reduced,
                  self.adversary_features) + partners[1]:
            s.keep(keep_k)
        self._payoffs.keep(keep_j, keep_k)
        self.age_learner = [self.age_learner[i] for i in keep_j]
        self.age_adversary = [self.age_adversary[i] for i in keep_k]
        if rebuild_lp and self.lp is not None:
            self.lp = None
            self.subgame_lp()
        return True

    def subgame_lp(self) -> _SubgameLP:
        """The subgame LP over the current sets (built from the stored payoffs if missing;
        psi is then 0 until ``set_psi``)."""
        if self.lp is None:
            lp = _SubgameLP()
            for k in range(self.sizes[1]):
                lp.add_adversary(np.empty(0), 0.0)
            for j in range(self.sizes[0]):
                lp.add_learner(self.losses[j])
            self.lp = lp
        return self.lp


def _mix(weights: np.ndarray, stack: np.ndarray) -> np.ndarray:
    """``weights @ stack`` over the support only: a mixture has a few strategies with weight,
    and reading every stored row (tens of MB in a camera fit) dominated the product."""
    support = np.flatnonzero(weights)
    if 2 * support.size > weights.size:
        return weights @ stack
    return weights[support] @ stack[support]


def _marginals(process: DecisionProcess, policy: np.ndarray, kernels: str) -> np.ndarray:
    """A strategy's marginals; a (T, S) integer policy (a best response, or one fitted to the
    horizon) goes to the compiled pass without the public method's checks."""
    if kernels == 'numba' and policy.shape == (process.horizon, process.n_states) \
            and policy.dtype.kind in 'iu':
        return _k.marginals(*process._kernel_args, process.initial, policy)
    return process.marginals(policy, kernels=kernels)


def _groups_arg(groups: Optional[np.ndarray]) -> np.ndarray:
    """Groups for the compiled kernels: an empty array stands for 'no groups'."""
    return np.zeros(0, dtype=np.intp) if groups is None else groups


def _action_dtype(n_actions: int):
    return np.int8 if n_actions <= 127 else np.int16 if n_actions <= 32767 else np.intp


def _keep(weights: np.ndarray, ages: list, keep_recent: int) -> np.ndarray:
    ages = np.asarray(ages)
    recent = np.argsort(ages)[-keep_recent:]
    mask = weights > 1e-12
    mask[recent] = True
    return np.flatnonzero(mask)


METHODS = ('double_oracle', 'multi_oracle', 'stabilized')


@dataclass
class GameResult:
    """The certified equilibrium of one AIOC game (see :func:`solve_game`)."""

    value: float                     # value of the final subgame (learner's guaranteed loss + w.Phi)
    lower: float                     # learner best response against the adversary's mixture
    upper: float                     # adversary best response against the learner's mixture
    gap: float                       # upper - lower >= 0: certifies how far from equilibrium
    iterations: int
    converged: bool
    learner_mixture: np.ndarray      # (J,) weights over learner_policies
    adversary_mixture: np.ndarray    # (K,) weights over adversary_policies
    learner_policies: np.ndarray     # (J, T, S_l) deterministic policies
    adversary_policies: np.ndarray   # (K, T, S_d)
    learner_marginals: np.ndarray    # (T, S_l) of the learner's mixture
    adversary_marginals: np.ndarray  # (T, S_d) of the adversary's mixture
    learner_policy: np.ndarray       # (T, S_l, A_l) Markov policy with the mixture's marginals
    feature_expectation: np.ndarray  # (K_phi,) adversary's E[sum_t phi]
    expected_loss: float             # E[sum_t loss] at the equilibrium pair
    strategies: StrategySets = field(repr=False)
    solve_time: float = 0.0
    message: str = ''


@one_blas_thread
def solve_game(demonstrator: DecisionProcess, learner: DecisionProcess, loss, features,
               weights, *, tol: float = 1e-6, max_iter: int = 1000,
               warm_start: Optional[StrategySets] = None, max_strategies: Optional[int] = None,
               markov_policy: bool = True,
               callback: Optional[Callable[[int, float, float, float], None]] = None,
               method: str = 'stabilized', kernels: str = 'numba',
               responses: int = 3, smoothing: float = 0.5, smooth_after: int = 20,
               initial_strategies: Optional[tuple] = None,
               subgame: str = 'auto', threads='auto') -> GameResult:
    """Equilibrium of the AIOC game for fixed Lagrange weights, by double oracle (Algorithm 1).

    The learner (rows) minimises and the adversary (columns) maximises
    ``E[sum_t L(S_demo_t, S_learner_t)] + w . E[sum_t phi_t(S_demo_t)]``.

    Each iteration solves the subgame LP once, then adds the adversary's best response to the
    learner's mixture and the learner's best response to the adversary's mixture (the standard
    double oracle; the paper's Algorithm 1 interleaves two LP solves per iteration and reaches
    the same fixed point). The two best-response values bracket the game value, so the result
    is certified: ``lower <= value <= upper``, stopping when
    ``upper - lower <= tol * max(1, |value|)``.

    Parameters
    ----------
    demonstrator, learner
        The two decision processes (same horizon; state and action sets may differ).
    loss
        :class:`StateLoss` or a dense (S_demo, S_learner) matrix.
    features
        :class:`Features`, :class:`ProductFeatures` or a dense (S, K) / (T, S, K) array over
        demonstrator states.
    weights
        (K,) Lagrange weights w.
    tol
        Relative tolerance on the certified gap.
    warm_start
        ``result.strategies`` of an earlier solve of the same task (any weights).
    max_strategies
        Prune zero-weight strategies when a set grows beyond this size (None: never).
    markov_policy
        Compute ``learner_policy`` (T, S_l, A_l); switch off when only values are needed.
    callback
        Called as ``callback(iteration, lower, value, upper)`` after each iteration.
    method
        ``'double_oracle'``: one best response per side and iteration (above).
        ``'multi_oracle'``: also the best responses to the mixtures of the ``responses - 1``
        previous subgame solutions (each one compiled backward and forward pass), which adds
        several strategies per LP solve when the subgame support keeps moving (small w).
        ``'stabilized'``: the double oracle that keeps the best bound of each side found so
        far (with the mixture that gave it) and, after ``smooth_after`` iterations, computes
        best responses at ``smoothing * best-bound mixture + (1 - smoothing) * subgame
        mixture`` (Wentges' smoothing), which damps the tail in which the plain double
        oracle's bounds creep together for hundreds of iterations (small w). Before that it
        follows the plain double oracle, so easy games cost the same.
        Every method certifies with the same bounds.
    kernels
        ``'numba'``: the compiled passes of :mod:`aioc_ros.core.kernels`; ``'numpy'``: the
        reference implementation (same values to rounding; kept to test and benchmark against).
    responses
        ``'multi_oracle'`` only: best responses per side and iteration (>= 1).
    smoothing, smooth_after
        ``'stabilized'`` only: weight in [0, 1) of the best-bound mixtures (0: never smooth),
        and the iterations of plain double oracle before smoothing starts.
    initial_strategies
        ``(learner_policies, adversary_policies)``: deterministic policies, arrays (n, T', S)
        of any length T' (cut or extended by their last step, infeasible actions replaced),
        that join the strategy sets before the first iteration, e.g. the support of the
        previous receding-horizon plan shifted by the steps since. Not with ``warm_start``.
    subgame
        How the subgame (the matrix game over the strategy sets) is solved: ``'highs'``
        (HiGHS, incremental), ``'compiled'`` (the compiled dense simplex of
        :mod:`aioc_ros.core.matrix_game`, from scratch each iteration; HiGHS when its check
        fails) or ``'auto'`` (compiled up to ``COMPILED_MAX_ENTRIES`` payoff entries, HiGHS
        above). The certificate does not depend on it: the bounds come from best responses.
    threads
        ``'auto'``, 1 or 2: whether the two sides' best responses of an iteration run on two
        threads (:mod:`aioc_ros.core.response_threads`; ``'auto'``: on games as large as the
        camera's, when the process has two cores). The same responses either way.
    """
    start = time.perf_counter()
    if method not in METHODS:
        raise ValueError(f'method: expected one of {METHODS}, got {method!r}')
    check_kernels(kernels)
    if int(responses) != responses or responses < 1:
        raise ValueError(f'responses: must be a positive integer, got {responses!r}')
    if not 0.0 <= smoothing < 1.0:
        raise ValueError(f'smoothing: must be in [0, 1), got {smoothing!r}')
    if int(smooth_after) != smooth_after or smooth_after < 0:
        raise ValueError(f'smooth_after: must be a non-negative integer, got {smooth_after!r}')
    if subgame not in SUBGAMES:
        raise ValueError(f'subgame: expected one of {SUBGAMES}, got {subgame!r}')
    if initial_strategies is not None and warm_start is not None:
        raise ValueError('initial_strategies: not together with warm_start')
    loss = as_loss(loss)
    features = as_features(features)
    _check_game(demonstrator, learner, loss, features)
    w = np.asarray(weights, dtype=float)
    if w.shape != (features.n_features,):
        raise ValueError(f'weights: expected shape ({features.n_features},), got {w.shape}')
    if not np.all(np.isfinite(w)):
        raise ValueError('weights: contains NaN or inf')
    if not tol > 0:
        raise ValueError(f'tol: must be positive, got {tol}')
    T = demonstrator.horizon
    n_threads = response_threads(threads, T * min(demonstrator.n_states * demonstrator.n_actions,
                                                   learner.n_states * learner.n_actions))
    feature_reward = features.reward(w, T)                       # (T, S_d), fixed for this w

    sets = warm_start
    if sets is not None and not (sets.demonstrator is demonstrator and sets.learner is learner
                                 and sets.loss is loss and sets.features is features):
        sets = _transfer(sets, demonstrator, learner, loss, features, w, kernels)
    if sets is None:
        sets = StrategySets(demonstrator, learner, loss, features, kernels,
                            subgame=subgame == 'highs')
        if initial_strategies is not None:
            learners, adversaries = initial_strategies
            for p in adversaries:
                sets.add_adversary(_fit_horizon(np.asarray(p), T, demonstrator), w)
            for p in learners:
                sets.add_learner(_fit_horizon(np.asarray(p), T, learner))
    sets.kernels = kernels
    if sets.adversary_policies.n == 0:
        # Seed: the adversary that ignores the loss, then the learner's answer to it.
        sets.add_adversary(demonstrator.best_response(feature_reward, kernels=kernels).policy, w)
    if sets.learner_policies.n == 0:
        sets.add_learner(learner.best_response(sets.learner_cost(np.array([1.0])),
                                               maximize=False, kernels=kernels).policy)
    sub = _Subgame(sets, w, subgame)

    def adversary_response(q):
        return demonstrator.best_response(sets.adversary_reward(q, plus=feature_reward),
                                          maximize=True, kernels=kernels)

    def learner_response(r):
        return learner.best_response(sets.learner_cost(r), maximize=False, kernels=kernels)

    def certify():
        """Solve the subgame; both best responses and the bounds they give."""
        out = sub.solve()
        if out is None:
            return None
        value, q, r = out
        br_adv, br_learner = both(adversary_response, q, learner_response, r, n_threads)
        lower = br_learner.value + float(r @ (sets.adversary_features.view @ w))
        return value, q, r, br_adv, br_learner, br_adv.value, lower

    recent: list = []          # multi_oracle: earlier subgame mixtures (q, r)

    converged, message = False, ''
    value = lower = upper = np.nan
    q = r = None
    pruned_since_solve = False
    it = 0
    if method == 'stabilized':
        value, q, r, lower, upper, it, converged, message = _stabilized(
            sets, sub, w, adversary_response, learner_response, tol, max_iter, max_strategies,
            smoothing, smooth_after, callback, n_threads)
        out = True
    for it in range(it + 1, max_iter + 1) if method != 'stabilized' else ():
        out = certify()
        pruned_since_solve = False
        if out is None:
            message = 'subgame LP failed'
            break
        value, q, r, br_adv, br_learner, upper, lower = out
        scale = max(1.0, abs(value))
        if callback is not None:
            callback(it, lower, value, upper)
        if upper - lower <= tol * scale:
            converged, message = True, 'certified gap below tolerance'
            break
        added = False
        if upper - value > 0.25 * tol * scale:
            sets.add_adversary(br_adv.policy, w)
            added = True
        if value - lower > 0.25 * tol * scale:
            sets.add_learner(br_learner.policy)
            added = True
        if not added:
            message = 'no best response improves the subgame (LP accuracy limit)'
            break
        if method == 'multi_oracle':
            # Responses to the averages of this and the i most recent subgame mixtures: when the
            # support keeps moving (small w), the strategies the subgame needs next, found now
            # instead of one LP solve each. A duplicate costs a column, never correctness.
            J, K = sets.sizes
            sum_q, sum_r = q_pad(q, J), q_pad(r, K)
            for i, (q_old, r_old) in enumerate(recent, start=2):
                sum_q += q_pad(q_old, J)
                sum_r += q_pad(r_old, K)
                br_a, br_l = both(adversary_response, q_pad(sum_q / i, sets.sizes[0]),
                                  learner_response, q_pad(sum_r / i, sets.sizes[1]), n_threads)
                sets.add_adversary(br_a.policy, w)
                sets.add_learner(br_l.policy)
            recent = ([(q, r)] + recent)[: responses - 1]
        if max_strategies is not None and sets.prune(q_pad(q, sets.sizes[0]),
                                                     q_pad(r, sets.sizes[1]), max_strategies):
            sub.reset_psi()
            pruned_since_solve = True
            recent = []                # their indices no longer match the sets
    else:
        message = f'max_iter={max_iter} reached'
        if pruned_since_solve:
            # q and r index the sets as they were before the last pruning: certify again.
            out = certify()
            if out is not None:
                value, q, r, _, _, upper, lower = out

    if q is None or pruned_since_solve and out is None:
        raise RuntimeError(f'solve_game: {message}')
    # The strategies the certificate speaks of are those of the last LP solve.
    J, K = q.size, r.size
    lp_ = sets.learner_policies.view[:J]
    if kernels == 'numba':
        # One (T, S, A) accumulator instead of the support's stacked (J, T, S) marginals.
        stored_l, stored_d = sets.stored_marginals()
        learner_marginals, learner_policy = _k.mixture(
            *learner._kernel_args, learner.initial, lp_, q, learner.n_actions, markov_policy,
            stored_l)
        adversary_marginals, _ = _k.mixture(
            *demonstrator._kernel_args, demonstrator.initial, sets.adversary_policies.view[:K], r,
            demonstrator.n_actions, False, stored_d)
    else:
        support_j, support_k = np.flatnonzero(q > 0), np.flatnonzero(r > 0)
        lm = np.array([learner.marginals(lp_[j], kernels=kernels) for j in support_j])
        am = np.array([demonstrator.marginals(sets.adversary_policies.view[k], kernels=kernels)
                       for k in support_k])
        learner_marginals = np.tensordot(q[support_j], lm, axes=1)
        adversary_marginals = np.tensordot(r[support_k], am, axes=1)
        learner_policy = (mixture_policy(lp_[support_j], lm, q[support_j], learner.n_actions)
                          if markov_policy else None)
    result = GameResult(
        value=float(value), lower=float(lower), upper=float(upper),
        gap=float(max(upper - lower, 0.0)), iterations=it, converged=converged,
        learner_mixture=q, adversary_mixture=r,
        learner_policies=_frozen(lp_), adversary_policies=_frozen(sets.adversary_policies.view[:K]),
        learner_marginals=learner_marginals, adversary_marginals=adversary_marginals,
        learner_policy=learner_policy,
        feature_expectation=r @ sets.adversary_features.view[:K],
        expected_loss=float(q @ sets.losses[:J, :K] @ r),
        strategies=sets, solve_time=time.perf_counter() - start, message=message)
    return result


def _stabilized(sets: StrategySets, sub: _Subgame, w: np.ndarray, adversary_response, learner_response,
                tol: float, max_iter: int, max_strategies: Optional[int], smoothing: float,
                smooth_after: int, callback, n_threads: int = 1) -> tuple:
    """The double oracle with smoothed separation points and the best bounds kept.

    Every best response certifies: the adversary's response to ANY learner mixture bounds
    the game value from above, the learner's to any adversary mixture from below. So the
    best bound of either side found so far holds, with the mixture that gave it (the
    "centre"). Responses are computed not at the subgame's mixtures but between them and the
    centres (Wentges' smoothing of column generation's duals: ``alpha centre + (1 - alpha)
    subgame``), which damps the subgame mixtures' oscillation that makes the plain double
    oracle's bounds creep together for hundreds of iterations. A response that does not
    improve the subgame at its own mixture (a mispricing) is followed by the plain response
    there, so the method cannot stall before the gap closes. Returns the centres: the
    learner mixture is certified to lose at most ``upper``, the adversary's to gain at least
    ``lower``, and ``value`` is their payoff (inside the bracket).
    """
    alpha = smoothing
    best_lo, best_up = -np.inf, np.inf
    q_c = r_c = None
    converged, message = False, ''
    it = 0

    def psi():
        return sets.adversary_features.view @ w

    for it in range(1, max_iter + 1):
        out = sub.solve()
        if out is None:
            message = 'subgame LP failed'
            break
        v, q_lp, r_lp = out
        J, K = q_lp.size, r_lp.size
        scale = max(1.0, abs(v))
        eps = 0.25 * tol * scale
        smooth = q_c is not None and r_c is not None and it > smooth_after and alpha > 0
        q_s = alpha * q_pad(q_c, J) + (1.0 - alpha) * q_lp if smooth else q_lp
        r_s = alpha * q_pad(r_c, K) + (1.0 - alpha) * r_lp if smooth else r_lp
        br_adv, br_learner = both(adversary_response, q_s, learner_response, r_s, n_threads)
        p = psi()
        lo = br_learner.value + float(r_s @ p)
        if br_adv.value < best_up:
            best_up, q_c = br_adv.value, q_s
        if lo > best_lo:
            best_lo, r_c = lo, r_s
        if callback is not None:
            callback(it, best_lo, v, best_up)
        if best_up - best_lo <= tol * scale:
            converged, message = True, 'certified gap below tolerance'
            break
        added = False
        if best_up - v > eps:
            sets.add_adversary(br_adv.policy, w)
            # Its payoff against the subgame's learner mixture: does it cut the subgame?
            cut = float(sets.losses[:J, -1] @ q_lp) + float(sets.adversary_features.view[-1] @ w)
            if cut > v + eps:
                added = True
            elif q_s is not q_lp:
                br = adversary_response(q_pad(q_lp, sets.sizes[0]))
                if br.value < best_up:
                    best_up, q_c = br.value, q_lp
                if br.value > v + eps:
                    sets.add_adversary(br.policy, w)
                    added = True
        if v - best_lo > eps:
            sets.add_learner(br_learner.policy)
            if float(sets.losses[-1, :K] @ r_lp) + float(r_lp @ p[:K]) < v - eps:
                added = True
            elif r_s is not r_lp:
                br = learner_response(q_pad(r_lp, sets.sizes[1]))
                lo = br.value + float(r_lp @ p[:K])
                if lo > best_lo:
                    best_lo, r_c = lo, r_lp
                if lo < v - eps:
                    sets.add_learner(br.policy)
                    added = True
        if best_up - best_lo <= tol * scale:
            converged, message = True, 'certified gap below tolerance'
            break
        if not added:
            message = 'no best response improves the subgame (LP accuracy limit)'
            break
        if max_strategies is not None:
            Jn, Kn = sets.sizes
            if sets.prune(q_pad(q_lp, Jn) + q_pad(q_c, Jn), q_pad(r_lp, Kn) + q_pad(r_c, Kn),
                          max_strategies):
                keep_j, keep_k = sets.kept
                q_c, r_c = q_pad(q_c, Jn)[keep_j], q_pad(r_c, Kn)[keep_k]
                sub.reset_psi()
    else:
        message = f'max_iter={max_iter} reached'
    if q_c is None:
        return np.nan, None, None, np.nan, np.nan, it, False, message
    p = psi()
    value = float(q_c @ sets.losses[: q_c.size, : r_c.size] @ r_c + r_c @ p[: r_c.size])
    return value, q_c, r_c, best_lo, best_up, it, converged, message


def _frozen(view: np.ndarray) -> np.ndarray:
    """A read-only view of stored policies: the stacks only ever append behind it or move to
    a new buffer, so it stays valid, and it saves copying up to J x T x S (tens of MB for a
    hard camera game) per solve."""
    out = view.view()
    out.flags.writeable = False
    return out


def q_pad(x: np.ndarray, n: int) -> np.ndarray:
    """Mixture weights padded with zeros for strategies added after the LP solve."""
    out = np.zeros(n)
    out[: x.size] = x
    return out


def _check_game(demonstrator: DecisionProcess, learner: DecisionProcess, loss: StateLoss,
                features: Features) -> None:
    if not isinstance(demonstrator, DecisionProcess):
        raise ValueError('demonstrator: expected a DecisionProcess')
    if not isinstance(learner, DecisionProcess):
        raise ValueError('learner: expected a DecisionProcess')
    if demonstrator.horizon != learner.horizon:
        raise ValueError(f'learner: horizon {learner.horizon} differs from the demonstrator\'s '
                         f'{demonstrator.horizon}')
    if loss.shape != (demonstrator.n_states, learner.n_states):
        raise ValueError(f'loss: shape {loss.shape} does not match (S_demonstrator, S_learner) '
                         f'= {(demonstrator.n_states, learner.n_states)}')
    features.check(demonstrator.horizon, demonstrator.n_states)


def _transfer(old: StrategySets, demonstrator, learner, loss, features, w,
              kernels: str = 'numba') -> StrategySets:
    """Re-evaluate an earlier task's policies on new processes (same state sets).

    Policies from a task of another horizon are cut to the new horizon, or extended by
    repeating their last step: they are only candidate strategies, so any choice is sound.
    """
    if (old.demonstrator.n_states, old.learner.n_states) != (demonstrator.n_states, learner.n_states):
        raise ValueError('warm_start: strategy sets come from processes with other state sets')
    T = demonstrator.horizon
    new = StrategySets(demonstrator, learner, loss, features, kernels, subgame=False)
    for p in old.adversary_policies.view:
        new.add_adversary(_fit_horizon(p, T, demonstrator), w)
    for p in old.learner_policies.view:
        new.add_learner(_fit_horizon(p, T, learner))
    return new


def _fit_horizon(policy: np.ndarray, T: int, process: DecisionProcess) -> np.ndarray:
    if policy.shape[0] >= T:
        p = policy[:T]
    else:
        p = np.concatenate([policy, np.repeat(policy[-1:], T - policy.shape[0], axis=0)])
    # A policy from other dynamics may pick actions masked here: replace them by a feasible one.
    feasible = process.mask[np.arange(process.n_states)[None, :], p]
    return np.where(feasible, p, np.argmax(process.mask, axis=1)[None, :]).astype(p.dtype)
