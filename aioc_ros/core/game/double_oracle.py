"""solve_game: the equilibrium of the AIOC game for fixed w by double oracle (Algorithm 1),
with the plain and multi-response variants; the stabilised one is in :mod:`.stabilized`."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from .. import kernels as _k
from .._blas import one_blas_thread
from ..kernels import check_kernels
from ..policy import mixture_policy
from ..process import BestResponse, DecisionProcess
from ..response_threads import both, pass_work, response_threads
from ..structures import Features, StateLoss, as_features, as_loss
from .compiled_loop import reason_not_compiled, small_enough, stabilized_compiled
from .stabilized import _stabilized
from .strategy_sets import StrategySets, _fit_horizon, _frozen, _transfer, q_pad
from .subgame import SUBGAMES, _Subgame


METHODS = ('double_oracle', 'multi_oracle', 'stabilized')
LOOPS = ('auto', 'compiled', 'python')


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
               subgame: str = 'auto', threads='auto', loop: str = 'auto') -> GameResult:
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
    loop
        ``'auto'``: the ``'stabilized'`` iterations as one compiled loop
        (:mod:`aioc_ros.core.game.compiled_loop`) where the solve allows it (compiled
        kernels, a loss over states without groups or factors, dense features, no callback,
        no ``max_strategies``, one thread, a compiled subgame) and the game is small
        (``T S_d S_l <= COMPILED_LOOP_MAX_WORK``), else in Python; ``'compiled'``: the
        compiled loop at any size (``ValueError`` where the solve does not allow it);
        ``'python'``: the Python loop. The same steps either way, values equal to rounding.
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
    if loop not in LOOPS:
        raise ValueError(f'loop: expected one of {LOOPS}, got {loop!r}')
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
    n_threads = response_threads(threads, pass_work(demonstrator, learner))

    sets = warm_start
    if sets is not None and not (sets.demonstrator is demonstrator and sets.learner is learner
                                 and sets.loss is loss and sets.features is features):
        sets = _transfer(sets, demonstrator, learner, loss, features, w, kernels)
    if sets is None:
        sets = StrategySets(demonstrator, learner, loss, features, kernels,
                            subgame=subgame == 'highs', one_solve=True)
        if initial_strategies is not None:
            learners, adversaries = initial_strategies
            for p in adversaries:
                sets.add_adversary(_fit_horizon(np.asarray(p), T, demonstrator), w)
            for p in learners:
                sets.add_learner(_fit_horizon(np.asarray(p), T, learner))
    sets.kernels = kernels
    run = None
    if loop != 'python':
        why_not = reason_not_compiled(sets, method, callback, max_strategies, subgame, n_threads,
                                      max_iter)
        if loop == 'compiled' and why_not is not None:
            raise ValueError(f"loop: 'compiled' cannot run this solve ({why_not})")
        if why_not is None and (loop == 'compiled' or small_enough(sets)):
            # Seeds and iterations compiled; resumed below in Python only where the subgame
            # outgrows the compiled simplex or fails its check.
            run = stabilized_compiled(sets, w, tol, max_iter, smoothing, smooth_after, subgame)
    if run is None or run.result is None:
        feature_reward = _feature_reward(sets, w)             # fixed for this w
    # Best responses in the sets' own compact action type: no conversion on joining them.
    adversary_dtype = sets.adversary_policies.dtype
    learner_dtype = sets.learner_policies.dtype
    if run is None:
        if sets.adversary_policies.n == 0:
            # Seed: the adversary that ignores the loss, then the learner's answer to it.
            sets.add_adversary(demonstrator.best_response(
                feature_reward, kernels=kernels, policy_dtype=adversary_dtype).policy, w)
        if sets.learner_policies.n == 0:
            sets.add_learner(learner.best_response(
                sets.learner_cost(np.array([1.0])), maximize=False, kernels=kernels,
                policy_dtype=learner_dtype).policy)
    sub = None
    if run is None or run.result is None:
        sub = _Subgame(sets, w, subgame)
        if run is not None and run.failed:
            sub.fallbacks = 1           # as after a failed compiled solve: HiGHS from here on

    def adversary_response(q):
        return _loop_sums(sets, demonstrator, demonstrator.best_response(
            sets.adversary_reward(q, plus=feature_reward, low_rank=True), maximize=True,
            kernels=kernels,
            policy_dtype=adversary_dtype))

    def learner_response(r):
        return _loop_sums(sets, learner, learner.best_response(
            sets.learner_cost(r, low_rank=True), maximize=False, kernels=kernels,
            policy_dtype=learner_dtype))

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
        if sub is None:
            value, q, r, lower, upper, it, converged, message = run.result
        else:
            value, q, r, lower, upper, it, converged, message = _stabilized(
                sets, sub, w, adversary_response, learner_response, tol, max_iter,
                max_strategies, smoothing, smooth_after, callback, n_threads,
                start=None if run is None else run.resume)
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


def _feature_reward(sets: StrategySets, w: np.ndarray):
    """``phi . w`` over (T, S_d); on sets the compiled loop can run (``fused``) summed as that
    loop sums it, so that the Python loop takes the same decisions to the last bit; on
    low-rank sets (the camera) as factors (:meth:`StrategySets.feature_reward`)."""
    T = sets.demonstrator.horizon
    if sets.fused:
        phi = sets.features.phi
        return _k.feature_reward(phi if phi.ndim == 3 else phi[None], phi.ndim == 3,
                                 np.ascontiguousarray(w, dtype=np.float64), T)
    return sets.feature_reward(w, low_rank=True)


def _loop_sums(sets: StrategySets, process: DecisionProcess, br: BestResponse) -> BestResponse:
    """The best response with its value summed as the compiled loop sums it, on the sets
    that loop can run (see :func:`_feature_reward`); else as it is."""
    if not sets.fused:
        return br
    return replace(br, value=_k._dot(process.initial, br.values))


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
