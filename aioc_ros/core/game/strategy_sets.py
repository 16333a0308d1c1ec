"""The strategy sets of one game: the deterministic policies found so far, the moments the
payoffs need, and the payoff matrix; carried between solves (warm starts) and fits."""

from __future__ import annotations

from typing import Optional

import numpy as np

from .. import kernels as _k
from ..kernels import check_kernels
from ..low_rank import LowRankReward, Reward
from ..process import DecisionProcess
from ..structures import Features, StateLoss
from .stacks import _Payoffs, _Stack, solve_rows
from .highs_lp import _SubgameLP


_NO_BASE = np.zeros((1, 1))


class StrategySets:
    """The deterministic policies found so far for one (demonstrator, learner, loss, features).

    Holds everything the payoff needs, so that a later :func:`solve_game` with other weights
    (or after pruning) starts from them: pass it as ``warm_start``.
    """

    def __init__(self, demonstrator: DecisionProcess, learner: DecisionProcess, loss: StateLoss,
                 features: Features, kernels: str = 'numba', subgame: bool = True,
                 one_solve: bool = False):
        self.demonstrator, self.learner, self.loss, self.features = demonstrator, learner, loss, features
        self.kernels = check_kernels(kernels)
        T = demonstrator.horizon
        Gd, Gl = loss.matrix.shape
        # Only what the payoffs need is kept per strategy: the policy (compact integers) and
        # its "moments": the marginals reduced to loss groups or, when the loss has a low-rank
        # factorisation L = U V^T (StateLoss.factors), to the r columns of U or V. Full (T, S)
        # marginals are recomputed at the end for the few strategies in the support; keeping
        # them cost 0.6-1.3 GB per camera fit.
        # The numpy reference keeps the plain arithmetic of group sums.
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
        # State factors of the best responses' rewards (LowRankReward): the loss's U and the
        # features' state factors stacked, and V.
        self._reward_state = self._cost_state = None
        if self._u is not None:
            self._cost_state = np.ascontiguousarray(self._v.T, dtype=np.float64)
            feature_states = features.state_factors()
            if feature_states is not None and feature_states.shape[0] == demonstrator.n_states:
                self._reward_state = np.ascontiguousarray(
                    np.vstack([self._u.T, np.asarray(feature_states, float).T]))
        # one_solve: the sets of one game (solve_game), not of one task among many (fits):
        # their policy stacks start with room in 2 MB pages (see stacks.py).
        shape_l, dtype_l = (T, learner.n_states), _action_dtype(learner.n_actions)
        shape_d, dtype_d = (T, demonstrator.n_states), _action_dtype(demonstrator.n_actions)
        self.learner_policies = _Stack(shape_l, dtype_l,
                                       solve_rows(shape_l, dtype_l) if one_solve else 4)
        self.learner_reduced = _Stack((T * rl,))
        self.adversary_policies = _Stack(shape_d, dtype_d,
                                         solve_rows(shape_d, dtype_d) if one_solve else 4)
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
        # A loss over states and dense features (the grids): each new strategy's marginals,
        # loss product, payoff row or column and feature expectation are one compiled call
        # (kernels.new_learner / new_adversary), as in the compiled loop (compiled_loop.py).
        self.fused = (self._partners and loss.demonstrator_groups is None
                       and loss.learner_groups is None and type(features) is Features
                       and self.learner_policies.dtype == np.int8
                       and self.adversary_policies.dtype == np.int8)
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

    @property
    def low_rank(self) -> bool:
        """Whether :meth:`feature_reward`, :meth:`adversary_reward` and :meth:`learner_cost`
        can give :class:`LowRankReward` factors (``low_rank=True``): a factored loss and
        features with state factors (the camera)."""
        return self._u is not None and self._reward_state is not None

    def feature_reward(self, weights: np.ndarray, low_rank: bool = False) -> Reward:
        """The feature reward ``w . phi`` (T, S_d); with ``low_rank`` (and :attr:`low_rank`
        sets) as factors over the same state factors as :meth:`adversary_reward`'s, with
        zeros for the loss's."""
        T = self.demonstrator.horizon
        if not (low_rank and self.low_rank):
            return self.features.reward(weights, T)
        time_f, _ = self.features.reward_factors(weights, T)
        r = self._u.shape[1]
        time = np.zeros((T, r + time_f.shape[1]))
        time[:, r:] = time_f
        return LowRankReward(time, self._reward_state)

    def adversary_reward(self, learner_mixture: np.ndarray, plus: Optional[Reward] = None,
                         low_rank: bool = False) -> Reward:
        """Expected loss of each demonstrator state against a learner mixture: (T, S_d).

        ``plus`` (T, S_d) is added (the feature reward), fused with the expansion to states.
        With ``low_rank`` (and :attr:`low_rank` sets): a :class:`LowRankReward`, ``plus``
        then None, a dense (T, S_d) part, or this sets' :meth:`feature_reward` factors.
        """
        T = self.demonstrator.horizon
        if isinstance(plus, LowRankReward) and not (low_rank and self.low_rank):
            raise ValueError('plus: low-rank factors, but no low-rank reward asked for')
        if low_rank and self.low_rank:
            mix = _mix(learner_mixture, self.learner_reduced.view).reshape(T, -1)
            r = mix.shape[1]
            if isinstance(plus, LowRankReward):
                if plus.state is not self._reward_state:
                    raise ValueError("plus: factors not of this sets' feature_reward")
                time = plus.time.copy()
                time[:, :r] += mix
                return LowRankReward(time, self._reward_state)
            time = np.zeros((T, self._reward_state.shape[0]))
            time[:, :r] = mix
            return LowRankReward(time, self._reward_state, plus)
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

    def learner_cost(self, adversary_mixture: np.ndarray, low_rank: bool = False) -> Reward:
        """Expected loss of each learner state against an adversary mixture: (T, S_l); with
        ``low_rank`` and a factored loss, as :class:`LowRankReward` factors."""
        T = self.demonstrator.horizon
        if low_rank and self._v is not None:
            mix = _mix(adversary_mixture, self.adversary_reduced.view).reshape(T, -1)
            return LowRankReward(mix, self._cost_state)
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
            f = self._v if learner_side else self._u
            return _k.reached_product(m, f) if self.kernels == 'numba' else m @ f
        loss = self.loss
        groups = loss.learner_groups if learner_side else loss.demonstrator_groups
        if groups is not None and self.kernels == 'numba':
            return _k.group_sum(m, groups, loss.matrix.shape[1 if learner_side else 0])
        return loss.reduce_learner(m) if learner_side else loss.reduce_demonstrator(m)

    def loss_transposed(self) -> np.ndarray:
        """The (S_l, S_d) transposed loss matrix, contiguous (for the fused kernels)."""
        return self.loss.transposed()

    def _buffers(self, n_learner: int, n_adversary: int) -> tuple:
        return (self.learner_policies.reserve(n_learner), self.learner_reduced.reserve(n_learner),
                self.learner_partner.reserve(n_learner),
                self.adversary_policies.reserve(n_adversary),
                self.adversary_reduced.reserve(n_adversary),
                self.adversary_partner.reserve(n_adversary),
                self.adversary_features.reserve(n_adversary),
                self._payoffs.reserve(n_learner, n_adversary))

    def _set_sizes(self, J: int, K: int) -> None:
        for s in (self.learner_policies, self.learner_reduced, self.learner_partner):
            s.n = J
        for s in (self.adversary_policies, self.adversary_reduced, self.adversary_partner,
                  self.adversary_features):
            s.n = K
        self._payoffs.J, self._payoffs.K = J, K

    def reserve(self, n_learner: int, n_adversary: int) -> tuple:
        """Room for ``n_learner`` and ``n_adversary`` strategies; returns the buffers a
        compiled loop writes in place: learner policies, marginals, loss products, ages;
        adversary policies, marginals, loss products, feature expectations, ages; payoffs.
        :meth:`commit` then records how many were written. Only for ``fused`` sets."""
        ages = []
        for n, old in ((n_learner, self.age_learner), (n_adversary, self.age_adversary)):
            a = np.zeros(n, np.int64)
            a[: len(old)] = old
            ages.append(a)
        b = self._buffers(n_learner, n_adversary)
        return b[:3] + (ages[0],) + b[3:7] + (ages[1], b[7])

    def commit(self, J: int, K: int, clock: int, buffers: tuple) -> None:
        """Record the strategies a compiled loop wrote into ``buffers`` (from :meth:`reserve`):
        the first J and K are valid, and ``clock`` is the last insertion counter."""
        self._set_sizes(J, K)
        self.age_learner = buffers[3][:J].tolist()
        self.age_adversary = buffers[8][:K].tolist()
        self._clock = clock

    def _fused_policy(self, policy: np.ndarray, process: DecisionProcess):
        """The policy as the fused kernels take it (int8 (T, S)), or None for the general path."""
        if self.fused and policy.shape == (process.horizon, process.n_states) \
                and policy.dtype.kind in 'iu':
            return np.ascontiguousarray(policy, dtype=np.int8)
        return None

    def add_learner(self, policy: np.ndarray) -> None:
        fused = self._fused_policy(policy, self.learner)
        if fused is not None:
            J, K = self.sizes
            b = self._buffers(J + 1, K)
            _k.new_learner(fused, *self.learner._kernel_args, self.learner.initial,
                           self.loss_transposed(), b[4], K, b[0], b[1], b[2], b[7], J)
            self._set_sizes(J + 1, K)
            if self.lp is not None:
                self.lp.add_learner(self._payoffs.view[J])
            self.age_learner.append(self._tick())
            return
        sparse = self._reached_moments(policy, True)
        mlg = sparse[0] if sparse is not None else \
            self._reduce(_marginals(self.learner, policy, self.kernels), True)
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
        fused = self._fused_policy(policy, self.demonstrator)
        if fused is not None:
            J, K = self.sizes
            b = self._buffers(J, K + 1)
            phi = self.features.phi
            psi = _k.new_adversary(fused, *self.demonstrator._kernel_args,
                                   self.demonstrator.initial, self.loss.matrix,
                                   phi if phi.ndim == 3 else phi[None], phi.ndim == 3,
                                   np.ascontiguousarray(weights, dtype=np.float64),
                                   b[1], J, b[3], b[4], b[5], b[6], b[7], K)
            self._set_sizes(J, K + 1)
            if self.lp is not None:
                self.lp.add_adversary(self._payoffs.view[:, K], psi)
            self.age_adversary.append(self._tick())
            return
        sparse = self._reached_moments(policy, False)
        if sparse is not None:
            mdg, phi = sparse
        else:
            m = _marginals(self.demonstrator, policy, self.kernels)
            mdg = self._reduce(m, False)
            phi = self.features.expectation(m)
        partner = mdg if self._u is not None else mdg @ self.loss.matrix
        col = self.learner_reduced.view @ partner.ravel()
        self.adversary_policies.append(policy)
        self.adversary_reduced.append(mdg.ravel())
        if self._partners:
            self.adversary_partner.append(partner.ravel())
        self.adversary_features.append(phi)
        self._payoffs.add_column(col)
        if self.lp is not None:
            self.lp.add_adversary(col, float(phi @ weights))
        self.age_adversary.append(self._tick())

    def _reached_moments(self, policy: np.ndarray, learner_side: bool) -> Optional[tuple]:
        """``(loss moments, feature expectation or None)`` of a new deterministic strategy
        from one forward pass over its reached states (:func:`kernels.reached_moments`),
        where the payoffs need only moments: a factored loss and, on the adversary's side,
        features with state factors (the camera's product features). Else None."""
        process = self.learner if learner_side else self.demonstrator
        if self._u is None or self.kernels != 'numba' \
                or policy.shape != (process.horizon, process.n_states) \
                or policy.dtype.kind not in 'iu':
            return None
        F = None if learner_side else self.features.state_factors()
        if F is None and not learner_side:
            return None
        mom, fm, _ = _k.reached_moments(*process._kernel_args, process.initial, policy,
                                        self._v if learner_side else self._u,
                                        _k._NO_FACTORS if F is None else F, _k._NO_REWARD,
                                        False)
        return mom, None if F is None else self.features.expectation_from_moments(fm)

    def _tick(self) -> int:
        self._clock += 1
        return self._clock

    def prune(self, learner_weights: np.ndarray, adversary_weights: np.ndarray,
              max_strategies: int, keep_recent: int = 2, rebuild_lp: bool = True,
              in_place: bool = False) -> bool:
        """Drop zero-weight strategies when a set is larger than ``max_strategies``.

        The newest ``keep_recent`` of each set always stay (they are the freshest best
        responses and likely to matter at the next w). Returns True when anything was dropped;
        the LP is then rebuilt (cheap: the payoff entries are kept) unless ``rebuild_lp`` is
        False (the one-LP fit keeps its own LP). ``kept`` then holds the indices that stayed.

        ``in_place``: the kept strategies move to the front of the stacks' own buffers instead
        of new ones, whose first touch page-faults (a camera fit prunes some 200 times). Views
        of the stacks taken before (a solve's result holds some) would then change, so only
        for sets nobody else reads (fit_lp's); ``dropped`` then holds copies of the dropped
        (learner, adversary) policies.
        """
        J, K = self.sizes
        if J <= max_strategies and K <= max_strategies:
            return False
        keep_j = _keep(learner_weights, self.age_learner, keep_recent)
        keep_k = _keep(adversary_weights, self.age_adversary, keep_recent)
        if keep_j.size == J and keep_k.size == K:
            return False
        self.kept = (keep_j, keep_k)
        if in_place:
            self.dropped = (np.delete(self.learner_policies.view, keep_j, axis=0),
                            np.delete(self.adversary_policies.view, keep_k, axis=0))
        partners = ((self.learner_partner,), (self.adversary_partner,)) if self._partners \
            else ((), ())
        for s in (self.learner_policies, self.learner_reduced) + partners[0]:
            s.keep(keep_j, in_place)
        for s in (self.adversary_policies, self.adversary_reduced,
                  self.adversary_features) + partners[1]:
            s.keep(keep_k, in_place)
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
