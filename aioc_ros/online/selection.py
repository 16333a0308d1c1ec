"""The node's settings chosen by validation on its own demonstrations.

The settings -- ``game_state_window`` K (the causal mean of X the features use), the box bound
C of the one-LP fit, and the forecast of X over the horizon (``hold`` or ``ridge``,
:mod:`aioc_ros.online.forecast`) -- are chosen by the loss the node is judged by: w is fitted
on some demonstrations, and the node's control is simulated on the others exactly as
``replay --offline`` runs it (a tick every ``frame_rate / control_rate`` frames from the
sequence's first frame, the camera starting at the operator's first pan at rest, each plan
followed between ticks, the next plan made from where the camera then is); the score is the
squared pan error per frame against the operator.

Folds and rule: :mod:`aioc_ros.online.validation`, the protocol the offline camera experiment
uses too. The demonstrations in order, cut into three blocks of consecutive sequences; each
block is scored by a fit on the other two, so every demonstration is scored once. A single
split (fit on the first two thirds, score the last) scores 7 of 23 sequences, and a few hard
sequences then decide. The demonstrations of one session are treated as exchangeable (one
operator, one game); consecutive blocks, not shuffled sequences, so that neighbouring
(correlated) sequences stay on one side. A candidate's score is the geometric mean over the
scored demonstrations of each one's loss per frame (``rule='geometric'``): on the bundled
training bag four sequences of the last block, on which long windows lose 2-4 times as much
as X_t, made the per-frame mean choose X_t against every other block's ranking and the test
bag's (docs/main-job.md has the measurement).

The search is by coordinates, because a fit costs far more than a simulation: every window
with both forecasts at the middle bound of the grid (one fit per window and fold), then every
bound at the chosen window and forecast (one fit per further bound and fold). Validation fits
stop at half the final fit's pricing rounds (neither is converged at the cap; measured on three
operators, fits at the full rounds changed the validation losses by up to 3 deg^2 but not which
window the rule chooses on two of them, and on the third chose a worse one: not worth twice the
cost). The ridge forecast's lags, advection and penalty are chosen on the same folds by its
forecast error of X (no planning needed), by the same geometric rule.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Dict, Sequence

import numpy as np

from ..data.sequences import CameraSequence
from ..tasks import camera
from .config import LearnerConfig
from .forecast import LAGS, GameForecast, fit_forecast, hold_forecast, validated_errors
from .planner import RecedingHorizonPlanner, game_state_ahead
from .update_process import fit_lp_job
from .validation import aggregate, block_folds, choose_coordinatewise


@dataclass(frozen=True)
class SelectionResult:
    """The chosen settings and what they were chosen from."""

    game_state_window: int
    lp_bound: float
    forecast: str                  # 'hold' or 'ridge'
    forecast_ridge: float          # the ridge forecast's penalty (chosen even when not used)
    forecast_lags: tuple
    losses: Dict[str, float]       # candidate label -> validation loss (deg^2 per frame)
    n_folds: int
    n_train: int                   # demonstrations per fit (the smallest fold's complement)
    n_validation: int              # demonstrations scored (all of them, once)
    fits: int                      # one-LP fits made
    seconds: float
    rule: str = 'geometric'        # how per-demonstration losses became one (validation.py)
    frame_losses: Dict[str, float] = None   # candidate label -> loss per scored frame
    forecast_advect: int = 0       # the ridge forecast's advection lag (0: none; forecast.py)

    @property
    def loss(self) -> float:
        return self.losses[label(self.game_state_window, self.lp_bound, self.forecast)]

    def settings(self, demonstrations: int) -> dict:
        """As JSON for the learner's ``settings`` (the state file keeps it verbatim)."""
        return {'game_state_window': int(self.game_state_window),
                'lp_bound': float(self.lp_bound), 'forecast': self.forecast,
                'forecast_ridge': float(self.forecast_ridge),
                'forecast_lags': [int(l) for l in self.forecast_lags],
                'forecast_advect': int(self.forecast_advect),
                'selected_at': int(demonstrations),
                'validation': {'loss': float(self.loss), 'n_folds': int(self.n_folds),
                               'n_train': int(self.n_train),
                               'n_validation': int(self.n_validation), 'fits': int(self.fits),
                               'seconds': float(self.seconds), 'rule': self.rule,
                               'losses': {k: float(v) for k, v in self.losses.items()},
                               'frame_losses': {k: float(v) for k, v in
                                                (self.frame_losses or {}).items()}}}


def selection_due(n: int, settings: dict, selection_from: int, context: dict) -> bool:
    """Whether a learner with ``n`` demonstrations and these ``settings`` chooses again: first
    at ``selection_from``, then each time the set has doubled since the last choice (3, 6,
    12, ...), or when what it was chosen for (``context``: candidates, model) changed. The
    camera's learner and the task learner share this cadence."""
    if n < selection_from:
        return False
    done = int(settings.get('selected_at', 0))
    return done == 0 or n >= 2 * done or settings.get('selected_for') != context


def label(window: int, bound: float, forecast: str) -> str:
    return f'K={int(window)} C={float(bound):g} {forecast}'


def folds(n: int, k: int = 3):
    """``k`` blocks of consecutive sequence indices (validation.block_folds)."""
    return [(list(a), list(b)) for a, b in block_folds(n, k)]


def executed_pan(seq: CameraSequence, planner: RecedingHorizonPlanner, weights: np.ndarray,
                 window: int, forecast: GameForecast) -> np.ndarray:
    """The pan per frame (T,) of the camera the node steers through ``seq``, as replay
    --offline runs it: ticks at frames 0, e, 2e, ... (e = frame_rate / control_rate), each
    tick planning from the camera's state at that frame with the history of X up to it;
    frames up to the first plan are the operator's first pan."""
    c = planner.config
    H = c.horizon
    every = max(1, int(round(c.frame_rate / c.control_rate)))
    T = len(seq)
    out = np.full(T, float(np.clip(np.rint(seq.pan_deg[0]), -30, 30)))
    state = int(camera.state_index(np.clip(seq.pan_deg[0], c.pan_min, c.pan_max), 0))
    need = max(int(window), forecast.history_frames)
    plan, made = None, 0
    for j in range(0, T, every):
        if plan is not None:
            state = int(plan.states[min(j - made, H - 1)])
        hist = seq.game_state[max(0, j + 1 - need):j + 1]
        try:
            plan = planner.plan(j / c.frame_rate, state, game_state_ahead(hist, window, forecast),
                                weights)
            made = j
        except Exception:          # the node keeps following its last good plan
            if plan is None:
                continue
        out[j + 1:] = plan.pan_deg[np.minimum(np.arange(j + 1, T) - made, H - 1)]
    return out


def control_errors(validation: Sequence[CameraSequence], config: LearnerConfig, window: int,
                   weights: np.ndarray, forecast: GameForecast) -> np.ndarray:
    """Squared pan error per frame (deg^2) of the node's control on ``validation``."""
    planner = RecedingHorizonPlanner(config)
    return np.concatenate([executed_pan(s, planner, weights, window, forecast) - s.pan_deg
                           for s in validation]) ** 2


def _forecast_structure(games, splits, horizon: int) -> tuple:
    """The ridge forecast's (lags, advect, penalty) of least forecast error of X over the
    folds, by the geometric mean over the scored sequences (the rule the settings are chosen
    by: a block with one erratic sequence does not decide the penalty alone)."""
    per: dict = {}
    for fit_idx, val_idx in splits:
        val = [games[i] for i in val_idx if len(games[i]) >= horizon]
        train = [games[i] for i in fit_idx if len(games[i]) >= horizon]
        if not (val and train):
            continue
        for key, (sums, counts) in validated_errors(train, val, horizon).items():
            s, c = per.setdefault(key, ([], []))
            s.extend(sums)
            c.extend(counts)
    if not per:
        return LAGS, 0, 1e-3
    return min(per, key=lambda k: (aggregate(*per[k], 'geometric'), k[1], len(k[0])))


def select_settings(sequences: Sequence[CameraSequence], config: LearnerConfig,
                    windows: Sequence[int], bounds: Sequence[float],
                    forecasts: Sequence[str], rule: str = 'geometric') -> SelectionResult:
    """Choose (K, C, forecast) among the candidates (one candidate: that setting is fixed)."""
    start = time.perf_counter()
    windows = [int(k) for k in windows]
    bounds = [float(b) for b in bounds]
    forecasts = list(forecasts)
    if not (windows and bounds and forecasts):
        raise ValueError('selection: every setting needs at least one candidate')
    seqs = list(sequences)
    splits = folds(len(seqs))
    H = config.horizon
    games = [s.game_state for s in seqs]
    lags, advect, ridge = (_forecast_structure(games, splits, H) if 'ridge' in forecasts
                           else (LAGS, 0, 1e-3))
    # Per fit set (the sequences' identities): its forecasts, and w per (K, C).
    models = {}
    for fit_idx, _ in splits:
        train = [games[i] for i in fit_idx if len(games[i]) >= H]
        models[tuple(id(seqs[i]) for i in fit_idx)] = {
            'hold': hold_forecast(H),
            'ridge': fit_forecast(train, H, ridge, lags, advect) if train else hold_forecast(H)}
    rounds = max(1, config.lp_max_iter // 2)
    weights: dict = {}

    def score(params, fit, val):
        (K, f), C = params['model'], params['lp_bound']
        key = tuple(id(s) for s in fit)
        if (K, C, key) not in weights:
            weights[K, C, key] = fit_lp_job(fit, config.learner_options(), K, C, rounds)[0]
        planner = RecedingHorizonPlanner(config)
        errors = [(executed_pan(s, planner, weights[K, C, key], K, models[key][f])
                   - s.pan_deg) ** 2 for s in val]
        return [float(e.sum()) for e in errors], [e.size for e in errors]

    sel = choose_coordinatewise(
        {'model': [(k, g) for k in windows for g in forecasts], 'lp_bound': bounds},
        {'model': (windows[0], forecasts[0]), 'lp_bound': bounds[len(bounds) // 2]},
        seqs, score, scheme='blocks', n_folds=3, rule=rule)
    lab = [label(c['model'][0], c['lp_bound'], c['model'][1]) for c in sel.candidates]
    (K, f), C = sel.chosen['model'], sel.chosen['lp_bound']
    return SelectionResult(K, C, f, ridge, tuple(lags),
                           dict(zip(lab, sel.losses)), len(splits),
                           min(len(a) for a, _ in splits), len(seqs), len(weights),
                           time.perf_counter() - start, rule, dict(zip(lab, sel.frame_losses)),
                           int(advect))
