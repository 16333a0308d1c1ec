"""The stabilised double oracle of :mod:`.stabilized` as one compiled loop, for small dense games.

On a 9x9 grid game (17 steps, 81 states a side) an iteration of the Python loop took about
310 us, of which some 130 us were Python around the arithmetic (some 25 calls into numpy,
numba and the strategy stacks per iteration), plus some 600 us per solve of set-up, seeding
and result. Here the seeds and
the iterations run inside one numba call, on the strategy sets' own buffers (reserved in
Python, written in place), with the same steps in the same order as the Python loop: the
compiled subgame simplex with its warm start, the best responses at the (smoothed) subgame
mixtures, the best bounds and their centres, the cuts and the second responses. The values
agree with the Python path to rounding (products and dot products are summed in another
order), and the certificate is the same: the bounds are best-response values.

It runs the solves that need nothing the loop lacks (:func:`reason_not_compiled`): the
``'stabilized'`` method with compiled kernels, a loss over states (no groups, no factors: the
strategies keep their loss products), dense :class:`Features`, no callback, no pruning,
one thread, a compiled subgame. Where the subgame outgrows ``COMPILED_MAX_ENTRIES`` (``'auto'``)
or the compiled simplex fails its check, the loop stops at the start of that iteration and
:func:`.stabilized._stabilized` continues from there with the same state, with HiGHS.

Cache: numba checks a cached function against its own source file only, and ``_iterate``
contains compiled code of :mod:`..kernels` and :mod:`..matrix_game`: after editing those,
touch this file (or delete its ``__pycache__`` entries). A stale cache shows in
``test/test_core_compiled_loop.py`` as the two loops disagreeing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .. import kernels as _k
from ..kernels import jit_cached as _jit
from ..matrix_game import OPTIMAL as _OPTIMAL, _simplex
from ..structures import Features
from .stabilized import centre_value
from .strategy_sets import StrategySets
from .subgame import COMPILED_MAX_ENTRIES

# Status of _iterate: still going (iteration limit of this call), or why it stopped.
RUNNING, CONVERGED, STALLED, OUTGROWN, FAILED = 0, 1, 2, 3, 4

# Largest T * S_d * S_l (one new strategy's loss product) that loop='auto' runs compiled.
# Measured on grids (benchmarks/bench_game_iteration.py): the compiled loop 2x faster than the
# Python loop at 9x9 (T S^2 = 0.11 M), 1.2-1.4x at 15x15 and 21x21 (1.5 M, 8 M), equal at
# 31x31 (56 M, one thread), where the passes are all of the time. Games with two response
# threads (threads='auto' above PARALLEL_MIN_WORK) keep the Python loop anyway.
COMPILED_LOOP_MAX_WORK = 10_000_000


def reason_not_compiled(sets: StrategySets, method: str, callback, max_strategies,
                        subgame: str, n_threads: int, max_iter: int) -> Optional[str]:
    """Why the compiled loop cannot run this solve (None: it can)."""
    loss = sets.loss
    if method != 'stabilized':
        return f"method {method!r} (only 'stabilized')"
    if sets.kernels != 'numba' or not sets._partners:
        return "kernels='numpy' or a factored loss"
    if loss.demonstrator_groups is not None or loss.learner_groups is not None:
        return 'a loss over state groups'
    if type(sets.features) is not Features:
        return f'{type(sets.features).__name__} features (only dense Features)'
    if callback is not None:
        return 'a callback'
    if max_strategies is not None:
        return 'max_strategies (pruning)'
    if subgame == 'highs':
        return "subgame='highs'"
    if n_threads != 1:
        return 'two response threads'
    if max_iter < 1:
        return 'max_iter < 1'
    if sets.learner_policies.dtype != np.int8 or \
            sets.adversary_policies.dtype != np.int8:
        return 'more than 127 actions'
    return None


def small_enough(sets: StrategySets) -> bool:
    """Whether ``loop='auto'`` takes the compiled loop for this game's size."""
    d, l = sets.demonstrator, sets.learner
    return d.horizon * d.n_states * l.n_states <= COMPILED_LOOP_MAX_WORK


@dataclass
class CompiledRun:
    """What :func:`stabilized_compiled` did: the finished solve (``result``, as
    ``_stabilized`` returns it), or the state to continue from in Python (``resume``:
    ``(iteration, best_lower, best_upper, learner_centre, adversary_centre)``, with
    ``failed`` when the compiled subgame failed its check there)."""

    result: Optional[tuple] = None
    resume: Optional[tuple] = None
    failed: bool = False


def stabilized_compiled(sets: StrategySets, w: np.ndarray, tol: float, max_iter: int,
                        smoothing: float, smooth_after: int, subgame: str) -> CompiledRun:
    """Seed the sets if empty and run the stabilised double oracle compiled (see module doc).

    The sets' buffers are reserved for the strategies a run of ``chunk`` iterations can add
    (at most two a side per iteration) and the loop is called again, with twice the
    iterations, until it stops: so capacity follows the iterations actually made.
    """
    d, l = sets.demonstrator, sets.learner
    L = sets.loss.matrix
    LT = sets.loss_transposed()
    phi = sets.features.phi
    tv_phi = phi.ndim == 3
    phi3 = phi if tv_phi else phi[None]
    w = np.ascontiguousarray(w, dtype=np.float64)
    J, K = sets.sizes
    # J, K, clock, next iteration, has learner centre, has adversary centre, has basis, basis J
    ints = np.array([J, K, sets._clock, 1, 0, 0, 0, 0], dtype=np.int64)
    bounds = np.array([-np.inf, np.inf])
    q_c = r_c = np.empty(0)
    basis = np.empty(0, np.int64)
    max_entries = COMPILED_MAX_ENTRIES if subgame == 'auto' else -1
    sets.lp = None                  # the HiGHS model (if any) would miss these strategies
    chunk = 16
    while True:
        it0 = int(ints[3])
        it_end = min(max_iter, it0 + chunk - 1)
        J, K = int(ints[0]), int(ints[1])
        room = 1 + 2 * (it_end - it0 + 1)
        bl = sets.reserve(J + room, K + room)
        status, q_c, r_c, basis = _iterate(
            *d._kernel_args, d._mask_t, d.initial, *l._kernel_args, l._mask_t, l.initial,
            L, LT, phi3, tv_phi, w, *bl, ints, bounds, q_c, r_c, basis,
            float(tol), it_end, float(smoothing), int(smooth_after), max_entries)
        sets.commit(int(ints[0]), int(ints[1]), int(ints[2]), bl)
        if status != RUNNING or ints[3] > max_iter:
            break
        chunk *= 2
    it = int(ints[3])
    best_lo, best_up = float(bounds[0]), float(bounds[1])
    if status in (OUTGROWN, FAILED):
        return CompiledRun(resume=(it, best_lo, best_up, q_c if ints[4] else None,
                                   r_c if ints[5] else None), failed=status == FAILED)
    if status == CONVERGED:
        converged, message = True, 'certified gap below tolerance'
    elif status == STALLED:
        converged, message = False, 'no best response improves the subgame (LP accuracy limit)'
    else:
        converged, message, it = False, f'max_iter={max_iter} reached', max_iter
    value = centre_value(sets, _k.row_dots(sets.adversary_features.view, w), q_c, r_c)
    return CompiledRun(result=(value, q_c, r_c, best_lo, best_up, it, converged, message))


@_jit
def _respond(succ, prob, tv, mask_t, initial, reward, sign, policy, values):
    """Best response (backward pass) into ``policy``; returns its value from the initial
    distribution, in the reward's sign (as DecisionProcess.best_response)."""
    _k._backward(succ, prob, tv, reward, sign, mask_t, policy, values)
    for s in range(values.shape[0]):
        values[s] = sign * values[s]
    return _k._dot(initial, values)


@_jit
def _warm_start(basis, J0, K):
    """The subgame's warm start from the last basis (as _Subgame.solve): its learner columns,
    and the rows whose slack it had left."""
    n = 0
    for b in basis:
        if b < J0:
            n += 1
    warm = np.empty(n, np.int64)
    rows = np.zeros(K, np.bool_)
    i = 0
    for b in basis:
        if b < J0:
            warm[i] = b
            i += 1
    rows[: basis.shape[0]] = True
    for b in basis:
        if b >= J0:
            rows[b - J0] = False
    return warm, rows


@_jit
def _smoothed(centre, x, alpha):
    """``alpha * centre (zero-padded) + (1 - alpha) * x``, elementwise as numpy computes it."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        c = centre[i] if i < centre.shape[0] else 0.0
        out[i] = alpha * c + (1.0 - alpha) * x[i]
    return out


@_jit
def _iterate(succ_d, prob_d, tv_d, mask_d, init_d, succ_l, prob_l, tv_l, mask_l, init_l,
             L, LT, phi, tv_phi, w,
             pol_l, red_l, part_l, age_l, pol_a, red_a, part_a, feat_a, age_a, pay,
             ints, bounds, q_c, r_c, basis, tol, it_end, alpha, smooth_after, max_entries):
    """Seeds (when a set is empty), then iterations ``ints[3] .. it_end`` of the stabilised
    double oracle (the body of :func:`.stabilized._stabilized`, step for step). The buffers
    must have room for ``1 + 2 * iterations`` more strategies a side. Updates ``ints``
    (sizes, clock, the next iteration or the one stopped at, flags) and ``bounds`` in place;
    returns ``(status, learner centre, adversary centre, subgame basis)``."""
    T, Sd = pol_a.shape[1], pol_a.shape[2]
    Sl = pol_l.shape[2]
    J, K, clock, it = ints[0], ints[1], ints[2], ints[3]
    has_qc, has_rc, has_basis, J0 = ints[4] != 0, ints[5] != 0, ints[6] != 0, ints[7]
    best_lo, best_up = bounds[0], bounds[1]
    groups = np.zeros(0, np.intp)
    no_plus = np.zeros((1, 1))
    # The feature reward phi . w over (T, S_d), and psi_k = w . Phi_k of the stored strategies.
    fr = _k.feature_reward(phi, tv_phi, w, T)
    psi = np.empty(feat_a.shape[0])
    for k in range(K):
        psi[k] = _k._dot(feat_a[k], w)
    br_a = np.empty((T, Sd), np.int8)
    br_l = np.empty((T, Sl), np.int8)
    val_d = np.empty(Sd)
    val_l = np.empty(Sl)
    if K == 0:
        # Seed: the adversary that ignores the loss, then the learner's answer to it.
        _respond(succ_d, prob_d, tv_d, mask_d, init_d, fr, 1.0, br_a, val_d)
        psi[0] = _k.new_adversary(br_a, succ_d, prob_d, tv_d, init_d, L, phi, tv_phi, w,
                                  red_l, J, pol_a, red_a, part_a, feat_a, pay, 0)
        clock += 1
        age_a[0] = clock
        K = 1
    if J == 0:
        cost = _k.mix_expand(np.ones(1), part_a, T, groups, False, no_plus, False)
        _respond(succ_l, prob_l, tv_l, mask_l, init_l, cost, -1.0, br_l, val_l)
        _k.new_learner(br_l, succ_l, prob_l, tv_l, init_l, LT, red_a, K, pol_l, red_l, part_l,
                       pay, 0)
        clock += 1
        age_l[0] = clock
        J = 1
    status = RUNNING
    while it <= it_end:
        if max_entries >= 0 and J * K > max_entries:
            status = OUTGROWN
            break
        q_lp = np.empty(J)
        r_lp = np.empty(K)
        if has_basis:
            warm, rows = _warm_start(basis, J0, K)
        else:
            warm, rows = np.empty(0, np.int64), np.zeros(K, np.bool_)
        new_basis = np.empty(K, np.int64)
        sg, v, _ = _simplex(pay[:J, :K], psi[:K], 4 * (J + K) + 100, 1e-12, 1e-9, q_lp, r_lp,
                            warm, rows, new_basis)
        if sg != _OPTIMAL:
            status = FAILED
            break
        basis, J0, has_basis = new_basis, J, True
        scale = max(1.0, abs(v))
        eps = 0.25 * tol * scale
        smooth = has_qc and has_rc and it > smooth_after and alpha > 0
        q_s = _smoothed(q_c, q_lp, alpha) if smooth else q_lp
        r_s = _smoothed(r_c, r_lp, alpha) if smooth else r_lp
        reward = _k.mix_expand(q_s, part_l, T, groups, False, fr, True)
        up = _respond(succ_d, prob_d, tv_d, mask_d, init_d, reward, 1.0, br_a, val_d)
        cost = _k.mix_expand(r_s, part_a, T, groups, False, no_plus, False)
        r_psi = _k._dot(r_s, psi[:K])
        lo = _respond(succ_l, prob_l, tv_l, mask_l, init_l, cost, -1.0, br_l, val_l) + r_psi
        if up < best_up:
            best_up, q_c, has_qc = up, q_s, True
        if lo > best_lo:
            best_lo, r_c, has_rc = lo, r_s, True
        if best_up - best_lo <= tol * scale:
            status = CONVERGED
            break
        added = False
        K_lp = K
        if best_up - v > eps:
            psi[K] = _k.new_adversary(br_a, succ_d, prob_d, tv_d, init_d, L, phi, tv_phi, w,
                                      red_l, J, pol_a, red_a, part_a, feat_a, pay, K)
            clock += 1
            age_a[K] = clock
            K += 1
            # Its payoff against the subgame's learner mixture: does it cut the subgame?
            if _k._dot(pay[:J, K - 1], q_lp) + psi[K - 1] > v + eps:
                added = True
            elif smooth:
                reward = _k.mix_expand(q_lp, part_l, T, groups, False, fr, True)
                up2 = _respond(succ_d, prob_d, tv_d, mask_d, init_d, reward, 1.0, br_a, val_d)
                if up2 < best_up:
                    best_up, q_c = up2, q_lp
                if up2 > v + eps:
                    psi[K] = _k.new_adversary(br_a, succ_d, prob_d, tv_d, init_d, L, phi,
                                              tv_phi, w, red_l, J, pol_a, red_a, part_a,
                                              feat_a, pay, K)
                    clock += 1
                    age_a[K] = clock
                    K += 1
                    added = True
        if v - best_lo > eps:
            _k.new_learner(br_l, succ_l, prob_l, tv_l, init_l, LT, red_a, K, pol_l, red_l,
                           part_l, pay, J)
            clock += 1
            age_l[J] = clock
            J += 1
            r_psi = _k._dot(r_lp, psi[:K_lp])
            if _k._dot(pay[J - 1, :K_lp], r_lp) + r_psi < v - eps:
                added = True
            elif smooth:
                cost = _k.mix_expand(r_lp, part_a, T, groups, False, no_plus, False)
                lo2 = _respond(succ_l, prob_l, tv_l, mask_l, init_l, cost, -1.0, br_l,
                               val_l) + r_psi
                if lo2 > best_lo:
                    best_lo, r_c = lo2, r_lp
                if lo2 < v - eps:
                    _k.new_learner(br_l, succ_l, prob_l, tv_l, init_l, LT, red_a, K, pol_l,
                                   red_l, part_l, pay, J)
                    clock += 1
                    age_l[J] = clock
                    J += 1
                    added = True
        if best_up - best_lo <= tol * scale:
            status = CONVERGED
            break
        if not added:
            status = STALLED
            break
        it += 1
    ints[0], ints[1], ints[2], ints[3] = J, K, clock, it
    ints[4], ints[5], ints[6], ints[7] = has_qc, has_rc, has_basis, J0
    bounds[0], bounds[1] = best_lo, best_up
    return status, q_c, r_c, basis
