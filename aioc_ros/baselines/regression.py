"""Least-squares regression baselines of the camera experiment (section 5.2 of the paper).

* LS    -- ``theta_t = a . X_t + b``, fitted on every training frame; frames are independent,
  so the prediction jumps with the game state.
* LS_C  -- the LS prediction, each frame projected to the closest angle the camera can reach
  from the previous (projected) prediction (:func:`project_trajectory`).
* LS_MI -- the Markovian model ``theta_t = a . X_t + c theta_{t-1} + b``, fitted with the human's
  previous angle; at test time it feeds back its own previous prediction (as in the paper) from
  the human's first angle.

For a learner camera with another embodiment (slower, limited acceleration, narrower range)
these methods cannot be retrained for it -- they imitate the human's angles -- so the only
change is the projection onto the learner's dynamics (``limits``). Projection is deterministic
and continuous in angle; a slipping learner is not modelled here (open-loop commands).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ..tasks.camera.sequences import PAN_MAX_DEG, PAN_MIN_DEG, CameraSequence


@dataclass(frozen=True)
class CameraLimits:
    """What a camera can do per frame: speed (deg/frame), speed change, and pan range (deg).

    The human's camera of the paper's quantisation: ``CameraLimits(max_speed=2)``.
    """

    max_speed: float = 2.0
    max_accel: Optional[float] = None
    pan_limits: tuple = (PAN_MIN_DEG, PAN_MAX_DEG)

    def __post_init__(self):
        if not self.max_speed > 0:
            raise ValueError(f'max_speed: must be positive, got {self.max_speed}')
        if self.max_accel is not None and not self.max_accel > 0:
            raise ValueError(f'max_accel: must be positive or None, got {self.max_accel}')
        lo, hi = self.pan_limits
        if not lo < hi:
            raise ValueError(f'pan_limits: need low < high, got {self.pan_limits}')


@dataclass
class LinearRegression:
    """``theta = X @ coef + intercept`` (LS) or with a last coefficient on theta_{t-1} (LS_MI)."""

    coef: np.ndarray
    intercept: float
    markov: bool = False
    residual_rms: float = float('nan')   # training RMS error in degrees (one-step for LS_MI)


def _stack(sequences: Sequence[CameraSequence]):
    seqs = list(sequences)
    if not seqs:
        raise ValueError('sequences: need at least one training sequence')
    for s in seqs:
        if not isinstance(s, CameraSequence):
            raise ValueError('sequences: expected CameraSequence objects')
    F = seqs[0].game_state.shape[1]
    if any(s.game_state.shape[1] != F for s in seqs):
        raise ValueError('sequences: game_state widths differ')
    return seqs


def _lstsq(A: np.ndarray, y: np.ndarray, ridge: float = 0.0):
    """Least squares with an intercept; ``ridge`` > 0 adds ``ridge * n * |coef|^2`` (per frame,
    so a value means the same for any amount of data; the intercept is not penalised)."""
    if not (np.isfinite(ridge) and ridge >= 0):
        raise ValueError(f'ridge: a finite value >= 0, got {ridge!r}')
    A1 = np.hstack([A, np.ones((A.shape[0], 1))])
    if ridge > 0:
        penalty = np.full(A1.shape[1], ridge * A1.shape[0])
        penalty[-1] = 0.0
        sol = np.linalg.solve(A1.T @ A1 + np.diag(penalty), A1.T @ y)
    else:
        sol, *_ = np.linalg.lstsq(A1, y, rcond=None)
    rms = float(np.sqrt(np.mean((A1 @ sol - y) ** 2)))
    return sol[:-1], float(sol[-1]), rms


def fit_ls(sequences: Sequence[CameraSequence], ridge: float = 0.0) -> LinearRegression:
    """LS: regress the pan angle on X_t over all training frames (``ridge``: see _lstsq)."""
    seqs = _stack(sequences)
    X = np.vstack([s.game_state for s in seqs])
    y = np.concatenate([s.pan_deg for s in seqs])
    coef, b, rms = _lstsq(X, y, ridge)
    return LinearRegression(coef, b, markov=False, residual_rms=rms)


def fit_ls_mi(sequences: Sequence[CameraSequence], ridge: float = 0.0) -> LinearRegression:
    """LS_MI: regress theta_t on [X_t, theta_{t-1}] (frames 1..T-1 of every sequence)."""
    seqs = _stack(sequences)
    if any(len(s) < 2 for s in seqs):
        raise ValueError('sequences: LS_MI needs at least 2 frames per sequence')
    A = np.vstack([np.hstack([s.game_state[1:], s.pan_deg[:-1, None]]) for s in seqs])
    y = np.concatenate([s.pan_deg[1:] for s in seqs])
    coef, b, rms = _lstsq(A, y, ridge)
    return LinearRegression(coef, b, markov=True, residual_rms=rms)


def predict_ls(model: LinearRegression, game_state: np.ndarray,
               pan_limits: Sequence[float] = (PAN_MIN_DEG, PAN_MAX_DEG)) -> np.ndarray:
    """LS prediction per frame (T,), clipped to the pan range (the only limit it respects)."""
    if model.markov:
        raise ValueError('predict_ls: model is Markovian; use predict_ls_mi')
    X = _game_state(game_state, model.coef.size)
    return np.clip(X @ model.coef + model.intercept, *pan_limits)


def predict_ls_c(model: LinearRegression, game_state: np.ndarray,
                 limits: CameraLimits = CameraLimits(), start_pan: Optional[float] = None
                 ) -> np.ndarray:
    """LS_C: the LS prediction projected frame by frame onto the camera's ``limits``."""
    return project_trajectory(predict_ls(model, game_state, limits.pan_limits), limits,
                              start_pan=start_pan)


def predict_ls_mi(model: LinearRegression, game_state: np.ndarray, start_pan: float,
                  limits: Optional[CameraLimits] = None) -> np.ndarray:
    """LS_MI rolled out from ``start_pan``, feeding back its own previous prediction.

    With ``limits`` each prediction is projected onto them before it is fed back (the
    embodiment variant: the camera is where the projection put it).
    """
    if not model.markov:
        raise ValueError('predict_ls_mi: model is not Markovian; use fit_ls_mi')
    X = _game_state(game_state, model.coef.size - 1)
    if not np.isfinite(start_pan):
        raise ValueError('start_pan: must be finite')
    a, c, b = model.coef[:-1], float(model.coef[-1]), model.intercept
    drive = X @ a + b                      # the part that does not depend on the feedback
    lo, hi = (PAN_MIN_DEG, PAN_MAX_DEG) if limits is None else limits.pan_limits
    out = np.empty(X.shape[0])
    prev = float(np.clip(start_pan, lo, hi))
    out[0] = prev
    v_prev = 0.0
    # Sequential by nature: each prediction is the next step's input.
    for t in range(1, X.shape[0]):
        p = min(max(drive[t] + c * prev, lo), hi)
        if limits is not None:
            p, v_prev = _project_step(p, prev, v_prev, limits)
        out[t] = prev = p
    return out


def project_trajectory(target: np.ndarray, limits: CameraLimits = CameraLimits(),
                       start_pan: Optional[float] = None) -> np.ndarray:
    """Project each frame's target to the closest angle reachable from the previous projection.

    Reachable: within the pan range, speed ``|p_t - p_{t-1}| <= max_speed`` and, with
    ``max_accel``, ``|v_t - v_{t-1}| <= max_accel``. The first frame is ``start_pan`` (clipped
    into the range) or the first target; the camera starts at rest.
    """
    y = np.asarray(target, dtype=float)
    if y.ndim != 1 or y.size == 0:
        raise ValueError(f'target: expected a non-empty 1-D array, got shape {y.shape}')
    if not np.all(np.isfinite(y)):
        raise ValueError('target: contains NaN or inf')
    lo, hi = limits.pan_limits
    out = np.empty_like(y)
    prev = float(np.clip(y[0] if start_pan is None else start_pan, lo, hi))
    out[0] = prev
    v_prev = 0.0
    for t in range(1, y.size):
        prev, v_prev = _project_step(y[t], prev, v_prev, limits)
        out[t] = prev
    return out


def _project_step(target: float, prev: float, v_prev: float, limits: CameraLimits):
    lo, hi = limits.pan_limits
    v_lo, v_hi = -limits.max_speed, limits.max_speed
    if limits.max_accel is not None:
        v_lo = max(v_lo, v_prev - limits.max_accel)
        v_hi = min(v_hi, v_prev + limits.max_accel)
        if v_lo > v_hi:            # faster than max_speed already: brake as hard as allowed
            v_lo = v_hi = v_prev - np.sign(v_prev) * limits.max_accel
    # The range limit wins over the velocity window (the camera stops at its end stops).
    p = min(max(min(max(target, prev + v_lo), prev + v_hi), lo), hi)
    return p, p - prev


def _game_state(game_state: np.ndarray, width: int) -> np.ndarray:
    X = np.asarray(game_state, dtype=float)
    if X.ndim != 2 or X.shape[1] != width:
        raise ValueError(f'game_state: expected (T, {width}), got {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ValueError('game_state: contains NaN or inf')
    return X
