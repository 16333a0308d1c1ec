"""The stabilised double oracle: best bounds kept, smoothed separation points."""

from __future__ import annotations

from typing import Optional

import numpy as np

from .. import kernels as _k
from ..response_threads import both
from .strategy_sets import StrategySets, q_pad
from .subgame import _Subgame


def _stabilized(sets: StrategySets, sub: _Subgame, w: np.ndarray, adversary_response, learner_response,
                tol: float, max_iter: int, max_strategies: Optional[int], smoothing: float,
                smooth_after: int, callback, n_threads: int = 1,
                start: Optional[tuple] = None) -> tuple:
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

    ``start``: ``(iteration, best_lower, best_upper, learner_centre, adversary_centre)``, to
    continue a run of :mod:`.compiled_loop` from that iteration on.
    """
    alpha = smoothing
    best_lo, best_up = -np.inf, np.inf
    q_c = r_c = None
    converged, message = False, ''
    it = 0
    first = 1
    if start is not None:
        first, best_lo, best_up, q_c, r_c = start

    # Where the compiled loop can run this game (fused sets), the small reductions are summed
    # as it sums them (kernels._dot), so that both loops take the same decisions to the last
    # bit; elsewhere by numpy, as before.
    dot = _k._dot if sets.fused else _np_dot
    psi = sub.psi                     # the subgame's psi: summed the same way

    for it in range(first, max_iter + 1):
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
        lo = br_learner.value + dot(r_s, p)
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
            cut = dot(sets.losses[:J, -1], q_lp) + dot(sets.adversary_features.view[-1], w)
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
            if dot(sets.losses[-1, :K], r_lp) + dot(r_lp, p[:K]) < v - eps:
                added = True
            elif r_s is not r_lp:
                br = learner_response(q_pad(r_lp, sets.sizes[1]))
                lo = br.value + dot(r_lp, p[:K])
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
    return centre_value(sets, psi(), q_c, r_c), q_c, r_c, best_lo, best_up, it, converged, message


def centre_value(sets: StrategySets, psi: np.ndarray, q_c: np.ndarray, r_c: np.ndarray) -> float:
    """The payoff of the two centres (the value a stabilised run returns, inside its bracket)."""
    return float(q_c @ sets.losses[: q_c.size, : r_c.size] @ r_c + r_c @ psi[: r_c.size])


def _np_dot(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b)
