"""A forecast of the game state X over the receding horizon, learned from the demonstrations.

The planner needs X over the next H frames; the node sees only the past. Two predictors:

* ``hold`` -- the latest X held over the horizon (the game does not react to the camera and
  moves slowly at 60 Hz; the receding horizon re-plans with fresh X at every tick).
* ``ridge`` -- for every horizon step h = 1..H-1, a ridge regression of the change
  ``X_{t+h} - X_t`` on ``[1, X_t, X_t - X_{t-l} for l in lags]``, fitted on the training
  sequences' game states. Regressing the change (not X itself) makes the shrinkage pull towards
  ``hold``: with a large ridge penalty the forecast *is* hold, so the penalty moves the
  forecast continuously between the two. The differences over geometric lags (1, 2, 4, 8, 16
  frames: 1/60 s to 1/4 s) give the recent drift of play at a few time scales with few inputs.

Pure numpy; :mod:`aioc_ros.online.selection` chooses between them by validation.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

LAGS = (1, 2, 4, 8, 16)
KINDS = ('hold', 'ridge')


@dataclass(frozen=True)
class GameForecast:
    """X over the horizon from a short history of X: ``predict(history) -> (H, n)``."""

    kind: str                       # 'hold' or 'ridge'
    horizon: int
    lags: tuple = LAGS
    ridge: float = 0.0              # penalty per training frame (scale-free in the data size)
    coef: Optional[np.ndarray] = None   # (1 + n (1 + len(lags)), (H - 1) n); None for hold

    @property
    def history_frames(self) -> int:
        """Frames of history a prediction uses (fewer at a sequence start: the first is
        repeated, as in the fit)."""
        return 1 + (max(self.lags) if self.kind == 'ridge' else 0)

    def predict(self, history: np.ndarray) -> np.ndarray:
        """X over the next ``horizon`` frames (H, n) from ``history`` (oldest first, >= 1
        frame); row 0 is the latest X itself."""
        hist = np.asarray(history, dtype=float)
        if hist.ndim != 2 or hist.shape[0] == 0:
            raise ValueError(f'history: expected (frames >= 1, n), got {hist.shape}')
        H, n = self.horizon, hist.shape[1]
        held = np.repeat(hist[-1:], H, axis=0)
        if self.kind == 'hold':
            return held
        z = _regressors(hist, np.array([hist.shape[0] - 1]), self.lags)      # (1, p)
        change = (z @ self.coef).reshape(H - 1, n)
        held[1:] += change
        # X are presence fractions: keep the forecast where the features were fitted.
        return np.clip(held, 0.0, 1.0)


def _regressors(X: np.ndarray, t: np.ndarray, lags: Sequence[int]) -> np.ndarray:
    """[1, X_t, X_t - X_{t-l} ...] for frames ``t`` of one sequence (before its start: the
    first frame)."""
    cols = [np.ones((t.size, 1)), X[t]]
    for lag in lags:
        cols.append(X[t] - X[np.maximum(t - lag, 0)])
    return np.hstack(cols)


def _design(game_states: Sequence[np.ndarray], horizon: int, lags: Sequence[int]):
    """Regressors (N, p) and the changes X_{t+h} - X_t (N, (H-1) n) of every frame t with a
    whole horizon after it."""
    Z, Y = [], []
    for X in game_states:
        X = np.asarray(X, dtype=float)
        T = X.shape[0]
        t = np.arange(T - horizon + 1)
        if t.size == 0:
            continue
        Z.append(_regressors(X, t, lags))
        ahead = np.stack([X[t + h] - X[t] for h in range(1, horizon)], axis=1)   # (N, H-1, n)
        Y.append(ahead.reshape(t.size, -1))
    if not Z:
        raise ValueError(f'game_states: no sequence is longer than the horizon ({horizon})')
    return np.vstack(Z), np.vstack(Y)


def hold_forecast(horizon: int) -> GameForecast:
    return GameForecast('hold', int(horizon))


def fit_forecast(game_states: Sequence[np.ndarray], horizon: int, ridge: float,
                 lags: Sequence[int] = LAGS) -> GameForecast:
    """The ridge forecast fitted on the sequences' game states (each (T, n))."""
    if not ridge >= 0:
        raise ValueError(f'ridge: must be >= 0, got {ridge}')
    Z, Y = _design(game_states, int(horizon), lags)
    return GameForecast('ridge', int(horizon), tuple(int(l) for l in lags), float(ridge),
                        _ridge_solve(Z.T @ Z, Z.T @ Y, Z.shape[0], ridge))


def _ridge_solve(G: np.ndarray, ZY: np.ndarray, N: int, ridge: float) -> np.ndarray:
    """Ridge coefficients from ``G = Z'Z`` and ``Z'Y``: every regressor is penalised by
    ``ridge * N`` on its root-mean-square scale, so the penalty means the same for X (about
    0.1) and its one-frame differences (about 0.01). The intercept too: a mean drift of
    presence fractions is an accident of the sample, and a large penalty is then exactly
    'hold'."""
    scale = np.sqrt(np.maximum(np.diag(G) / N, 1e-24))
    Gs = G / np.outer(scale, scale)
    P = np.full(G.shape[0], ridge * N)
    coef = np.linalg.solve(Gs + np.diag(P) + 1e-9 * np.eye(G.shape[0]), ZY / scale[:, None])
    return coef / scale[:, None]


def forecast_error(model: GameForecast, game_states: Sequence[np.ndarray]) -> float:
    """Mean squared error of the forecast X over the horizon (every step, every frame with a
    whole horizon after it) on held-out sequences."""
    lags = model.lags
    Z, Y = _design(game_states, model.horizon, lags)
    if model.kind == 'hold':
        return float(np.mean(Y ** 2))
    n = Y.shape[1] // (model.horizon - 1)
    X0 = np.tile(Z[:, 1:1 + n], model.horizon - 1)          # X_t for every step
    pred = np.clip(X0 + Z @ model.coef, 0.0, 1.0) - X0       # the change predict() makes
    return float(np.mean((pred - Y) ** 2))


RIDGE_GRID = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def fit_forecast_validated(train: Sequence[np.ndarray], validation: Sequence[np.ndarray],
                           horizon: int, ridges: Sequence[float] = RIDGE_GRID,
                           lags: Sequence[int] = LAGS) -> GameForecast:
    """The ridge forecast fitted on ``train`` with the penalty of least forecast error on
    ``validation`` (cheap: one linear solve per penalty, no planning)."""
    Z, Y = _design(train, int(horizon), lags)
    G, ZY = Z.T @ Z, Z.T @ Y
    best = None
    for r in ridges:
        m = GameForecast('ridge', int(horizon), tuple(int(l) for l in lags), float(r),
                         _ridge_solve(G, ZY, Z.shape[0], r))
        e = forecast_error(m, validation)
        if best is None or e < best[0]:
            best = (e, m)
    return best[1]
