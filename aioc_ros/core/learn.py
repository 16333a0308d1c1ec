"""Learning the Lagrange weights w (Algorithm 2), the fitted model, and prediction.

For demonstrations n = 1..N, each with its own processes, loss and features, and empirical
feature counts ``c_n = sum_t phi_t(s_n,t)``, the objective

    F(w) = (1/N) sum_n [ value_n(w) - w . c_n ]  +  (l2 / 2) |w|^2

is convex and piecewise linear in w; ``g = (1/N) sum_n (E_adv_n[sum_t phi] - c_n) + l2 w`` is a
subgradient (Theorem 3 and section 4.2 of the paper). We descend with a diagonal AdaGrad step,
which is invariant to the scale of each feature, keep the best iterate, restart from it with a
halved step when progress stalls, and warm-start each demonstration's strategy sets from the
previous step. :func:`aioc_ros.core.fit_lp` solves the same problem exactly as one LP.
"""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from ._blas import one_blas_thread
from .descent import adagrad_minimize
from .game import GameResult, StrategySets, solve_game
from .process import DecisionProcess
from .structures import Features, StateLoss, as_features, as_loss


@dataclass
class Demonstration:
    """One demonstrated sequence with the processes it is judged under.

    ``feature_counts`` are the empirical ``c_n``; build from a demonstrated state sequence with
    :meth:`from_states`.
    """

    demonstrator: DecisionProcess
    learner: DecisionProcess
    loss: StateLoss
    features: Features
    feature_counts: np.ndarray

    def __post_init__(self):
        self.loss = as_loss(self.loss)
        self.features = as_features(self.features)
        c = np.asarray(self.feature_counts, dtype=float)
        if c.shape != (self.features.n_features,):
            raise ValueError(f'feature_counts: expected shape ({self.features.n_features},), '
                             f'got {c.shape}')
        if not np.all(np.isfinite(c)):
            raise ValueError('feature_counts: contains NaN or inf')
        self.feature_counts = c

    @classmethod
    def from_states(cls, demonstrator: DecisionProcess, learner: DecisionProcess, loss, features,
                    states: Sequence[int]) -> 'Demonstration':
        """From the demonstrated demonstrator-state sequence (T,)."""
        s = np.asarray(states)
        if s.shape != (demonstrator.horizon,):
            raise ValueError(f'states: expected {demonstrator.horizon} states, got shape {s.shape}')
        if not np.issubdtype(s.dtype, np.integer) or s.min() < 0 or s.max() >= demonstrator.n_states:
            raise ValueError(f'states: expected integer states in 0..{demonstrator.n_states - 1}')
        features = as_features(features)
        return cls(demonstrator, learner, loss, features, features.counts(s))


@dataclass
class FitResult:
    """Result of :func:`fit` (fields in the style of scipy.optimize.OptimizeResult)."""

    weights: np.ndarray          # best w found
    objective: float             # F(best w)
    gradient_norm: float         # |g| at the best w
    iterations: int
    converged: bool
    message: str
    feature_gap: np.ndarray      # (1/N) sum_n (E_adv[sum phi] - c_n) at the best w
    history: dict = field(repr=False, default_factory=dict)
    fit_time: float = 0.0
    strategies: Optional[list] = field(repr=False, default=None)   # fit_lp: per-task support sets
    gap: float = np.nan          # fit_lp: certified bound on F(w) - min F over the box (NaN: not priced)
    lp_state: Optional[object] = field(repr=False, default=None)   # fit_lp: continue with resume=


@one_blas_thread
def fit(demonstrations: Sequence[Demonstration], *, l2: float = 0.0, step_size: float = 1.0,
        max_iter: int = 200, gtol: float = 1e-4, ftol: float = 1e-6, patience: int = 8,
        min_step: float = 1e-3,
        solve_tol: float = 1e-6, weights0: Optional[np.ndarray] = None,
        max_strategies: Optional[int] = 40, progress: bool = False,
        callback: Optional[Callable[[int, np.ndarray, float, np.ndarray], None]] = None
        ) -> FitResult:
    """Fit the weights w by warm-started subgradient descent (Algorithm 2).

    Parameters
    ----------
    demonstrations
        Each with its own processes, loss, features and feature counts.
    l2
        L2 regularisation strength on w.
    step_size
        AdaGrad base step: the first step moves every weight by at most this much.
    gtol
        Stop when the subgradient norm falls below this (features matched).
    ftol, patience, min_step
        When the best objective has not improved by ``ftol * max(1, |F|)`` for ``patience``
        iterations, restart from the best w with half the step (a piecewise-linear objective
        makes a plain subgradient method circle its minimum); stop once the step is below
        ``min_step * step_size``.
    solve_tol
        Relative certified-gap tolerance of each equilibrium.
    max_strategies
        Prune each task's warm-started strategy sets beyond this size.
    progress
        Show a tqdm progress bar.
    callback
        ``callback(iteration, w, objective, gradient)`` after each step.
    """
    demos = list(demonstrations)
    if not demos:
        raise ValueError('demonstrations: need at least one')
    K = demos[0].features.n_features
    for i, d in enumerate(demos):
        if d.features.n_features != K:
            raise ValueError(f'demonstrations[{i}]: {d.features.n_features} features, expected {K}')
    if l2 < 0 or not step_size > 0:
        raise ValueError('l2 must be >= 0 and step_size > 0')
    w0 = np.zeros(K) if weights0 is None else np.array(weights0, dtype=float)
    if w0.shape != (K,):
        raise ValueError(f'weights0: expected shape ({K},), got {w0.shape}')
    c_mean = np.mean([d.feature_counts for d in demos], axis=0)
    sets: list = [None] * len(demos)       # warm-start strategy sets, carried between steps

    def objective_and_subgradient(w: np.ndarray):
        values, phis, gaps, iters = evaluate(demos, w, sets, solve_tol, max_strategies)
        gap_vec = np.mean(phis, axis=0) - c_mean
        F = float(np.mean(values) - w @ c_mean + 0.5 * l2 * w @ w)
        return F, gap_vec + l2 * w, {'feature_gap': gap_vec, 'max_gap': max(gaps),
                                     'iterations': sum(iters)}

    bar = _progress(max_iter, progress)
    try:
        res = adagrad_minimize(objective_and_subgradient, w0, step_size=step_size,
                               max_iter=max_iter, gtol=gtol, ftol=ftol, patience=patience,
                               restart_min_step=min_step, progress=bar, callback=callback)
    finally:
        if bar is not None:
            bar.close()
    return FitResult(weights=res.x, objective=res.fun, gradient_norm=res.grad_norm,
                     iterations=res.iterations, converged=res.converged, message=res.message,
                     feature_gap=res.info.get('feature_gap', np.zeros(K)), history=res.history,
                     fit_time=res.time)


@one_blas_thread
def evaluate(demos: Sequence[Demonstration], weights: np.ndarray, sets: Optional[list] = None,
             solve_tol: float = 1e-6, max_strategies: Optional[int] = 40):
    """Solve every demonstration's game at w; returns values, E_adv[phi], gaps, iterations.

    ``sets`` (a list, one entry per demonstration) carries warm-start strategy sets between
    calls and is updated in place.
    """
    values, phis, gaps, iters = [], [], [], []
    for n, d in enumerate(demos):
        res = solve_game(d.demonstrator, d.learner, d.loss, d.features, weights, tol=solve_tol,
                         warm_start=None if sets is None else sets[n],
                         max_strategies=max_strategies, markov_policy=False)
        if sets is not None:
            sets[n] = res.strategies
        values.append(res.value)
        phis.append(res.feature_expectation)
        gaps.append(res.gap)
        iters.append(res.iterations)
    return np.asarray(values), np.asarray(phis), gaps, iters


def objective(demos: Sequence[Demonstration], weights: np.ndarray, l2: float = 0.0,
              solve_tol: float = 1e-9) -> float:
    """F(w) of :func:`fit`, solved from scratch (for checks)."""
    w = np.asarray(weights, dtype=float)
    values, _, _, _ = evaluate(demos, w, None, solve_tol, None)
    c_mean = np.mean([d.feature_counts for d in demos], axis=0)
    return float(np.mean(values) - w @ c_mean + 0.5 * l2 * w @ w)


def predict(weights: np.ndarray, demonstrator: DecisionProcess, learner: DecisionProcess, loss,
            features, *, tol: float = 1e-6, warm_start: Optional[StrategySets] = None) -> GameResult:
    """The learner's equilibrium for a new task under learned weights.

    ``result.learner_policy`` (T, S_l, A_l) is the policy to execute and
    ``result.learner_marginals`` its exact state distribution over time; map them to expected
    coordinates with :func:`aioc_ros.core.expected_trajectory`.
    """
    return solve_game(demonstrator, learner, loss, features, weights, tol=tol,
                      warm_start=warm_start)


@dataclass
class AIOCModel:
    """Learned weights with their feature names and free-form metadata; saved without pickle."""

    weights: np.ndarray
    feature_names: list = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

    def save(self, path: str) -> None:
        """Write ``path`` (.npz) atomically: a temporary file in the same folder, then rename."""
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix='.tmp.npz')
        try:
            with os.fdopen(fd, 'wb') as fh:
                np.savez(fh, weights=np.asarray(self.weights, float),
                         feature_names=np.asarray(self.feature_names, dtype=str),
                         metadata=np.asarray(json.dumps(self.metadata)))
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: str) -> 'AIOCModel':
        try:
            with np.load(os.fspath(path), allow_pickle=False) as z:
                w = np.asarray(z['weights'], float)
                names = [str(n) for n in z['feature_names']]
                meta = json.loads(str(z['metadata']))
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(f'{path}: not a valid aioc_ros model file ({e})') from e
        if w.ndim != 1 or not np.all(np.isfinite(w)):
            raise ValueError(f'{path}: weights must be a finite 1-D array')
        return cls(w, names, meta)


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, desc='fit w', unit='step', leave=False)
