"""The node's settings chosen by validation on its own demonstrations.

The settings -- ``game_state_window`` K (the causal mean of X the features use), the box bound
C of the one-LP fit, and the forecast of X over the horizon (``hold`` or ``ridge``,
:mod:`aioc_ros.online.forecast`) -- are chosen by the loss the node is judged by: w is fitted
on the earlier demonstrations, and the node's control is simulated on the later ones exactly
as ``replay --offline`` runs it (a tick every ``frame_rate / control_rate`` frames from the
sequence's first frame, the camera starting at the operator's first pan at rest, each plan
followed between ticks, the next plan made from where the camera then is); the score is the
squared pan error per frame against the operator.

The search is by coordinates, because a fit costs far more than a simulation: every window
with both forecasts at the middle bound of the grid (one fit per window), then every bound at
the chosen window and forecast (one fit per further bound). The ridge penalty of the forecast
is chosen on the same split by its forecast error of X (no planning needed).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Dict, Sequence

import numpy as np

from ..data.sequences import CameraSequence
from ..tasks import camera
from .config import LearnerConfig
from .forecast import GameForecast, fit_forecast_validated, hold_forecast
from .planner import RecedingHorizonPlanner, game_state_ahead
from .update_process import fit_lp_job


@dataclass(frozen=True)
class SelectionResult:
    """The chosen settings and what they were chosen from."""

    game_state_window: int
    lp_bound: float
    forecast: str                  # 'hold' or 'ridge'
    forecast_ridge: float          # the ridge forecast's penalty (chosen even when not used)
    forecast_lags: tuple
    losses: Dict[str, float]       # candidate label -> validation loss (deg^2 per frame)
    n_train: int
    n_validation: int
    fits: int                      # one-LP fits made
    seconds: float

    @property
    def loss(self) -> float:
        return self.losses[label(self.game_state_window, self.lp_bound, self.forecast)]

    def settings(self, demonstrations: int) -> dict:
        """As JSON for the learner's ``settings`` (the state file keeps it verbatim)."""
        return {'game_state_window': int(self.game_state_window),
                'lp_bound': float(self.lp_bound), 'forecast': self.forecast,
                'forecast_ridge': float(self.forecast_ridge),
                'forecast_lags': [int(l) for l in self.forecast_lags],
                'selected_at': int(demonstrations),
                'validation': {'loss': float(self.loss), 'n_train': int(self.n_train),
                               'n_validation': int(self.n_validation), 'fits': int(self.fits),
                               'seconds': float(self.seconds),
                               'losses': {k: float(v) for k, v in self.losses.items()}}}


def label(window: int, bound: float, forecast: str) -> str:
    return f'K={int(window)} C={float(bound):g} {forecast}'


def split(sequences: Sequence[CameraSequence]):
    """Earlier sequences to fit, the later third (at least one) to score."""
    n = len(sequences)
    if n < 2:
        raise ValueError('selection needs at least 2 demonstrations')
    n_val = max(1, n // 3)
    return list(sequences[:n - n_val]), list(sequences[n - n_val:])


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


def validation_loss(train: Sequence[CameraSequence], validation: Sequence[CameraSequence],
                    config: LearnerConfig, window: int, weights: np.ndarray,
                    forecast: GameForecast) -> float:
    """Squared pan error per frame (deg^2) of the node's control on ``validation``."""
    planner = RecedingHorizonPlanner(config)
    err = np.concatenate([executed_pan(s, planner, weights, window, forecast) - s.pan_deg
                          for s in validation])
    return float(np.mean(err ** 2))


def select_settings(sequences: Sequence[CameraSequence], config: LearnerConfig,
                    windows: Sequence[int], bounds: Sequence[float],
                    forecasts: Sequence[str]) -> SelectionResult:
    """Choose (K, C, forecast) among the candidates (one candidate: that setting is fixed)."""
    start = time.perf_counter()
    windows = [int(k) for k in windows]
    bounds = [float(b) for b in bounds]
    forecasts = list(forecasts)
    if not (windows and bounds and forecasts):
        raise ValueError('selection: every setting needs at least one candidate')
    train, val = split(sequences)
    H = config.horizon
    ridge = fit_forecast_validated([s.game_state for s in train], [s.game_state for s in val], H)
    models = {'hold': hold_forecast(H), 'ridge': ridge}
    weights: dict = {}
    losses: Dict[str, float] = {}

    def score(K: int, C: float, f: str) -> float:
        key = label(K, C, f)
        if key not in losses:
            if (K, C) not in weights:
                weights[K, C] = fit_lp_job(train, config.learner_options(), K, C,
                                           config.lp_max_iter)[0]
            losses[key] = validation_loss(train, val, config, K, weights[K, C], models[f])
        return losses[key]

    middle = bounds[len(bounds) // 2]
    K, f = min(((k, g) for k in windows for g in forecasts),
               key=lambda kg: score(kg[0], middle, kg[1]))
    C = min(bounds, key=lambda b: score(K, b, f))
    return SelectionResult(K, C, f, ridge.ridge, ridge.lags, losses, len(train), len(val),
                           len(weights), time.perf_counter() - start)
