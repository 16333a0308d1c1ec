"""Maximum margin planning (Ratliff, Bagnell and Zinkevich, 2006), generic over core processes.

For demonstrations n = 1..N with demonstrated demonstrator-state sequences ``s_n`` (T,),
feature counts ``c_n = sum_t phi_t(s_n,t)`` and a state loss ``L``, MMP minimises the
regularised structured hinge loss

    F(w) = (l2 / 2) |w|^2 + (1/N) sum_n [ w . c_n - min_pi ( w . Phi_n(pi) - Loss_n(pi) ) ]

where ``Loss_n(pi) = sum_t sum_s m_pi[t, s] L(s_n,t, s)`` is the expected loss of the planned
states against the demonstrated ones. The inner minimisation is loss-augmented planning: a best
response of the demonstrator process to the cost ``phi_t(s) . w - L(s_n,t, s)``. A subgradient is
``l2 w + (1/N) sum_n (c_n - Phi_n(pi*_n))`` (solver-math.md, "Baselines").

We descend with diagonal AdaGrad (invariant to per-feature scale, no oscillation of a fixed
step on a piecewise-linear objective), project onto ``w >= 0`` after each step so that the
learned cost ``phi . w`` of non-negative features stays non-negative (planning with negative
costs is degenerate: the trivial w = 0 or loops that rack up reward), and keep the best iterate.

MMP predicts with the optimal policy of cost ``phi . w`` under the *learner's* dynamics
(:func:`mmp_policy`): it learns under the demonstrator's dynamics and is executed under the
learner's.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np

from ._common import checked_demonstrations, per_task
from ..core import BestResponse, DecisionProcess, Features, StateLoss, as_features, as_loss
from ..core.descent import adagrad_minimize


@dataclass
class MMPResult:
    """Result of :func:`fit_mmp`."""

    weights: np.ndarray        # best w found (>= 0 when nonnegative)
    objective: float           # F(best w)
    iterations: int
    converged: bool
    message: str
    margin_violation: float    # mean hinge term at the best w (>= 0 means demos not yet optimal by the margin)
    history: dict = field(repr=False, default_factory=dict)
    fit_time: float = 0.0


def augmented_loss(loss: StateLoss, states: np.ndarray, n_states: int) -> np.ndarray:
    """``L(s_n,t, s)`` as a (T, S) array: the loss of planned state s against the demonstration.

    Uses the loss's group structure (one-hot demonstrated marginals times the loss), so a
    factored camera loss costs O(T G) rather than O(T S^2).
    """
    states = np.asarray(states)
    T = states.size
    onehot = np.zeros((T, n_states))
    onehot[np.arange(T), states] = 1.0
    return loss.learner_cost(onehot)


def mmp_objective_terms(weights: np.ndarray, process: DecisionProcess, features: Features,
                        counts: np.ndarray, aug: np.ndarray) -> tuple:
    """Hinge term ``w . c - min_pi (w . Phi - Loss)`` and ``Phi(pi*)`` for one demonstration."""
    T = process.horizon
    cost = features.reward(weights, T) - aug
    br = process.best_response(cost, maximize=False)
    phi = features.expectation(process.marginals(br.policy))
    return float(weights @ counts - br.value), phi


def fit_mmp(processes: Sequence[DecisionProcess], features: Union[Features, Sequence[Features]],
            states: Sequence[np.ndarray], losses: Union[StateLoss, Sequence[StateLoss]], *,
            l2: float = 1e-2, step_size: float = 0.5, max_iter: int = 100,
            nonnegative: bool = True, weights0: Optional[np.ndarray] = None,
            gtol: float = 1e-5, ftol: float = 1e-6, patience: int = 20,
            progress: bool = False) -> MMPResult:
    """Fit MMP weights by projected AdaGrad subgradient descent on the structured hinge loss.

    Parameters
    ----------
    processes
        The demonstrator process of each demonstration (its dynamics, initial state, horizon).
    features
        One :class:`Features` / :class:`ProductFeatures` per demonstration, or one shared;
        time-varying features are fine (only ``reward`` / ``expectation`` / ``counts`` are used).
    states
        Demonstrated demonstrator-state sequences, (T_n,) each.
    losses
        :class:`StateLoss` between demonstrator states (square), per demonstration or shared.
    l2
        Regularisation strength; it sets the scale of w against the unit margin.
    step_size
        AdaGrad base step (the first step moves each weight by at most this much).
    nonnegative
        Project onto w >= 0 (requires non-negative features for non-negative costs).
    gtol, ftol, patience
        Stop on a small projected subgradient or when the best objective has stalled.
    """
    procs, feats, seqs, K = checked_demonstrations('fit_mmp', processes, features, states,
                                                   l2, step_size, max_iter)
    loss_list = [as_loss(l) for l in per_task('losses', losses, len(procs))]
    counts, augs = [], []
    for n, (p, f, L, s) in enumerate(zip(procs, feats, loss_list, seqs)):
        if L.shape != (p.n_states, p.n_states):
            raise ValueError(f'losses[{n}]: shape {L.shape}; MMP needs a loss between '
                             f'demonstrator states ({p.n_states}, {p.n_states})')
        counts.append(f.counts(s))
        augs.append(augmented_loss(L, s, p.n_states))
    w0 = np.zeros(K) if weights0 is None else np.array(weights0, dtype=float)
    if w0.shape != (K,):
        raise ValueError(f'weights0: expected shape ({K},), got {w0.shape}')
    if nonnegative:
        w0 = np.maximum(w0, 0.0)
    c_mean = np.mean(counts, axis=0)

    def hinge_and_subgradient(w: np.ndarray):
        hinge, phis = zip(*(mmp_objective_terms(w, p, f, c, a)
                            for p, f, c, a in zip(procs, feats, counts, augs)))
        g = c_mean - np.mean(phis, axis=0) + l2 * w
        # The projected subgradient: components pushing a zero weight below zero do not count.
        g_proj = np.where(nonnegative & (w <= 0) & (g > 0), 0.0, g)
        return (float(np.mean(hinge) + 0.5 * l2 * w @ w), g_proj,
                {'margin_violation': float(np.mean(hinge))})

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_iter, desc='fit MMP', unit='step', leave=False)
    try:
        res = adagrad_minimize(hinge_and_subgradient, w0, step_size=step_size,
                               max_iter=max_iter, gtol=gtol, ftol=ftol, patience=patience,
                               project=(lambda w: np.maximum(w, 0.0)) if nonnegative else None,
                               progress=bar)
    finally:
        if bar is not None:
            bar.close()
    return MMPResult(weights=res.x, objective=res.fun, iterations=res.iterations,
                     converged=res.converged, message=res.message,
                     margin_violation=res.info.get('margin_violation', np.nan),
                     history={k: v for k, v in res.history.items() if k != 'margin_violation'},
                     fit_time=res.time)


def mmp_policy(weights: np.ndarray, process: DecisionProcess, features) -> BestResponse:
    """The optimal policy of the learned cost ``phi . w`` under ``process`` (the learner's).

    ``features`` must be defined over this process's states (for the grid the learner and the
    demonstrator share cells).
    """
    features = as_features(features)
    w = np.asarray(weights, dtype=float)
    if w.shape != (features.n_features,):
        raise ValueError(f'weights: expected shape ({features.n_features},), got {w.shape}')
    features.check(process.horizon, process.n_states)
    return process.best_response(features.reward(w, process.horizon), maximize=False)
