"""A forecast of the game state X over the receding horizon, learned from the demonstrations.

The planner needs X over the next H frames; the node sees only the past. Two predictors:

* ``hold`` -- the latest X held over the horizon (the game does not react to the camera and
  moves slowly at 60 Hz; the receding horizon re-plans with fresh X at every tick).
* ``ridge`` -- for every horizon step h = 1..H-1, a ridge regression of the change
  ``X_{t+h} - X_t`` on ``[1, X_t, X_t - X_{t-l} for l in lags]``, fitted on the training
  sequences' game states. Regressing the change (not X itself) makes the shrinkage pull towards
  ``hold``: with a large ridge penalty the forecast *is* hold, so the penalty moves the
  forecast continuously between the two. The differences over geometric lags (1, 2, 4, 8, 16
  frames: 1/60 s to 1/4 s; optionally 32 and 64) give the recent drift of play at a few time
  scales with few inputs.
  With ``advect`` > 0 each step h also regresses on ``A_h(X_t) - X_t``: X_t shifted along the
  court's zones by h times the drift per frame of the presence centroid over the last
  ``advect`` frames. Players move along the court, so the presence profile travels; a linear
  model of X cannot move a profile by a distance it has to estimate (that is a product of the
  drift and the profile's slope), and this one regressor per zone gives it that.
  The lags, the advection and the penalty are chosen by the forecast error of X on held-out
  demonstrations (:func:`validated_errors` gives the errors; the choice is the node's,
  :mod:`aioc_ros.online.selection`).

Pure numpy on one BLAS thread (the products are small and many: a multi-threaded OpenBLAS on
the shared 2 cores made them 100-350x slower, measured on the Gram products and 113 x 113
solves); :mod:`aioc_ros.online.selection` chooses between hold and ridge by validation.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ...core._blas import one_blas_thread

LAGS = (1, 2, 4, 8, 16)
KINDS = ('hold', 'ridge')
# The structures the validation chooses from: the lags (longest 16, 32 or 64 frames), each with
# and without the advection over its longest lag.
LAG_SETS = ((1, 2, 4, 8, 16), (1, 2, 4, 8, 16, 32), (1, 2, 4, 8, 16, 32, 64))
STRUCTURES = tuple((lags, a) for lags in LAG_SETS for a in (0, max(lags)))


@dataclass(frozen=True)
class GameForecast:
    """X over the horizon from a short history of X: ``predict(history) -> (H, n)``."""

    kind: str                       # 'hold' or 'ridge'
    horizon: int
    lags: tuple = LAGS
    ridge: float = 0.0              # penalty per training frame (scale-free in the data size)
    coef: Optional[np.ndarray] = None   # (H - 1, q, n) per step; None for hold
    advect: int = 0                 # frames of the centroid drift (0: no advection regressors)

    @property
    def history_frames(self) -> int:
        """Frames of history a prediction uses (fewer at a sequence start: the first is
        repeated, as in the fit)."""
        if self.kind != 'ridge':
            return 1
        return 1 + max(max(self.lags), self.advect)

    @one_blas_thread
    def predict(self, history: np.ndarray) -> np.ndarray:
        """X over the next ``horizon`` frames (H, n) from ``history`` (oldest first, >= 1
        frame); row 0 is the latest X itself."""
        hist = np.asarray(history, dtype=float)
        if hist.ndim != 2 or hist.shape[0] == 0:
            raise ValueError(f'history: expected (frames >= 1, n), got {hist.shape}')
        H = self.horizon
        held = np.repeat(hist[-1:], H, axis=0)
        if self.kind == 'hold':
            return held
        t = np.array([hist.shape[0] - 1])
        z = _step_regressors(hist, t, self.lags, self.advect, H)           # (H-1, 1, q)
        held[1:] += (z @ self.coef)[:, 0]
        # X are presence fractions: keep the forecast where the features were fitted.
        return np.clip(held, 0.0, 1.0)


def _regressors(X: np.ndarray, t: np.ndarray, lags: Sequence[int]) -> np.ndarray:
    """[1, X_t, X_t - X_{t-l} ...] for frames ``t`` of one sequence (before its start: the
    first frame)."""
    cols = [np.ones((t.size, 1)), X[t]]
    for lag in lags:
        cols.append(X[t] - X[np.maximum(t - lag, 0)])
    return np.hstack(cols)


def _centroid(X: np.ndarray) -> np.ndarray:
    """Presence-weighted mean zone index per frame (the middle when nothing is detected)."""
    total = X.sum(axis=1)
    mid = 0.5 * (X.shape[1] - 1)
    return np.where(total > 1e-9, X @ np.arange(X.shape[1]) / np.maximum(total, 1e-9), mid)


def _advected(X: np.ndarray, t: np.ndarray, lag: int, horizon: int) -> np.ndarray:
    """(H-1, N, n): A_h(X_t) - X_t for h = 1..H-1, X_t shifted by h times the centroid's drift
    per frame over the last ``lag`` frames (linear interpolation between zones, the end
    zones held)."""
    c = _centroid(X)
    v = (c[t] - c[np.maximum(t - lag, 0)]) / lag                          # zones per frame
    n = X.shape[1]
    h = np.arange(1, horizon)[:, None, None]
    src = np.clip(np.arange(n)[None, None, :] - h * v[None, :, None], 0.0, n - 1.0)
    lo = np.floor(src).astype(int)
    hi = np.minimum(lo + 1, n - 1)
    a = src - lo
    rows = X[t][None]                                                      # (1, N, n)
    rows = np.broadcast_to(rows, src.shape)
    shifted = (np.take_along_axis(rows, lo, 2) * (1 - a)
               + np.take_along_axis(rows, hi, 2) * a)
    return shifted - X[t][None]


def _step_regressors(X: np.ndarray, t: np.ndarray, lags: Sequence[int], advect: int,
                     horizon: int) -> np.ndarray:
    """(H-1, N, q): the regressors of each step (the same for every step without advection)."""
    base = _regressors(X, t, lags)
    z = np.broadcast_to(base[None], (horizon - 1,) + base.shape)
    if advect:
        z = np.concatenate([z, _advected(X, t, int(advect), horizon)], axis=2)
    return z


def _design(game_states: Sequence[np.ndarray], horizon: int, lags: Sequence[int],
            advect: int = 0):
    """For every frame t with a whole horizon after it: the regressors shared by all steps
    B (N, p), the advection regressors A (H-1, N, n) or None, and the changes
    X_{t+h} - X_t (H-1, N, n). (B is not repeated per step: the Gram matrices are built
    from its blocks.)"""
    B, A, Y = [], [], []
    for X in game_states:
        X = np.asarray(X, dtype=float)
        T = X.shape[0]
        t = np.arange(T - horizon + 1)
        if t.size == 0:
            continue
        B.append(_regressors(X, t, lags))
        if advect:
            A.append(_advected(X, t, int(advect), horizon))
        Y.append(np.stack([X[t + h] - X[t] for h in range(1, horizon)]))
    if not B:
        raise ValueError(f'game_states: no sequence is longer than the horizon ({horizon})')
    return (np.vstack(B), np.concatenate(A, axis=1) if advect else None,
            np.concatenate(Y, axis=1))


def _grams(B: np.ndarray, A: Optional[np.ndarray], Y: np.ndarray):
    """Per step: Z'Z (H-1, q, q) and Z'Y (H-1, q, n) of Z = [B, A_h]."""
    steps = Y.shape[0]
    BB = np.broadcast_to(B.T @ B, (steps,) + (B.shape[1],) * 2)
    BY = B.T[None] @ Y
    if A is None:
        return BB, BY
    At = np.swapaxes(A, 1, 2)
    AB = At @ B
    G = np.concatenate([np.concatenate([BB, np.swapaxes(AB, 1, 2)], axis=2),
                        np.concatenate([AB, At @ A], axis=2)], axis=1)
    return G, np.concatenate([BY, At @ Y], axis=1)


def _predicted_change(coef: np.ndarray, B: np.ndarray, A: Optional[np.ndarray]) -> np.ndarray:
    """(H-1, N, n): the unclipped change of each step."""
    p = B.shape[1]
    out = B[None] @ coef[:, :p]
    if A is not None:
        out += A @ coef[:, p:]
    return out


def hold_forecast(horizon: int) -> GameForecast:
    return GameForecast('hold', int(horizon))


@one_blas_thread
def fit_forecast(game_states: Sequence[np.ndarray], horizon: int, ridge: float,
                 lags: Sequence[int] = LAGS, advect: int = 0) -> GameForecast:
    """The ridge forecast fitted on the sequences' game states (each (T, n))."""
    if not ridge >= 0:
        raise ValueError(f'ridge: must be >= 0, got {ridge}')
    if not (int(advect) == advect and advect >= 0):
        raise ValueError(f'advect: a whole number of frames >= 0, got {advect}')
    B, A, Y = _design(game_states, int(horizon), lags, int(advect))
    G, ZY = _grams(B, A, Y)
    return _model(int(horizon), lags, int(advect), ridge, G, ZY, B.shape[0])


@dataclass(frozen=True)
class GramSums:
    """What :class:`ForecastGrams` holds, to be saved with a model and restored
    (:meth:`ForecastGrams.restored`): its structure, the summed ``G = Z'Z`` (H-1, q, q) and
    ``ZY = Z'Y`` (H-1, q, n) over ``N`` frames, and one label per member sequence (e.g. its
    journal entry id), in the order the sums hold them."""

    horizon: int
    lags: tuple
    advect: int
    G: np.ndarray
    ZY: np.ndarray
    N: int
    labels: tuple

    @property
    def key(self) -> tuple:
        return (int(self.horizon), tuple(int(l) for l in self.lags), int(self.advect))


class ForecastGrams:
    """The ridge forecast's Gram matrices summed over a set of sequences that changes one
    sequence at a time (an online learner's): a fit costs one design per sequence that joins
    or leaves, and one solve, however many sequences the set holds.

    The fit differs from :func:`fit_forecast`'s on the same sequences by the rounding of the
    additions and subtractions only (float64 sums of positive terms: relative 1e-13 after
    thousands of updates in the tests). The sums are a function of the order in which
    sequences joined and left, so a restart restores them (:meth:`sums`,
    :meth:`restored`) rather than summing the set afresh: its forecasts are then the ones
    before it, to the bit.
    """

    def __init__(self, horizon: int, lags: Sequence[int] = LAGS, advect: int = 0):
        self.key = (int(horizon), tuple(int(l) for l in lags), int(advect))
        self._members: dict = {}           # id(X) -> (X, label) (X held: the id stays its own)
        self._G = self._ZY = None
        self._N = 0

    def _part(self, X: np.ndarray):
        H, lags, advect = self.key
        B, A, Y = _design([X], H, lags, advect)
        G, ZY = _grams(B, A, Y)
        return np.array(G), ZY, B.shape[0]

    def _apply(self, X: np.ndarray, sign: int) -> None:
        # New arrays, not in-place sums: the arrays a :meth:`sums` handed out stay as they were.
        G, ZY, N = self._part(X)
        if self._G is None:
            self._G, self._ZY, self._N = G * sign, ZY * sign, N * sign
        else:
            self._G = self._G + sign * G
            self._ZY = self._ZY + sign * ZY
            self._N += sign * N

    @one_blas_thread
    def fit(self, game_states: Sequence[np.ndarray], ridge: float,
            labels: Optional[Sequence] = None) -> GameForecast:
        """:func:`fit_forecast` of ``game_states`` (each longer than the horizon), from the
        sums of the previous call's set updated by the sequences that joined and left (the
        same array objects are the same sequences). ``labels``: one per sequence, kept for
        :meth:`sums` (a restart finds the members by them)."""
        if not ridge >= 0:
            raise ValueError(f'ridge: must be >= 0, got {ridge}')
        labels = [None] * len(game_states) if labels is None else list(labels)
        if len(labels) != len(game_states):
            raise ValueError(f'labels: {len(labels)} for {len(game_states)} sequences')
        now = {id(X): (X, lab) for X, lab in zip(game_states, labels)}
        if not now:
            raise ValueError(f'game_states: no sequence is longer than the horizon '
                             f'({self.key[0]})')
        gone = [k for k in self._members if k not in now]
        new = [k for k in now if k not in self._members]
        if self._G is None or len(gone) + len(new) > len(now):       # cheaper afresh
            self._G, self._N = None, 0
            gone, new, self._members = [], list(now), {}
        for k in gone:
            self._apply(np.asarray(self._members.pop(k)[0], float), -1)
        for k in new:
            self._members[k] = now[k]
            self._apply(np.asarray(now[k][0], float), +1)
        H, lags, advect = self.key
        return _model(H, lags, advect, ridge, self._G, self._ZY, self._N)

    @one_blas_thread
    def solve(self, ridge: float) -> GameForecast:
        """The forecast of the sums as they are (the members of the last :meth:`fit`, or of
        :meth:`restored`): one solve per step, no design."""
        if self._G is None:
            raise ValueError('nothing summed yet')
        H, lags, advect = self.key
        return _model(H, lags, advect, ridge, self._G, self._ZY, self._N)

    def sums(self) -> Optional[GramSums]:
        """The sums and their members' labels (None before a fit, or when a member has no
        label). The arrays are not copied: later fits make new ones."""
        labels = tuple(lab for _, lab in self._members.values())
        if self._G is None or any(lab is None for lab in labels):
            return None
        H, lags, advect = self.key
        return GramSums(H, lags, advect, self._G, self._ZY, int(self._N), labels)

    @classmethod
    def restored(cls, sums: GramSums, game_states: Sequence[np.ndarray]) -> 'ForecastGrams':
        """The sums of ``sums`` with ``game_states`` (one per label, in its order) as their
        members: the next :meth:`fit` removes and adds from there, as the one that made them
        would have. ValueError when the arrays do not fit the structure."""
        H, lags, advect = sums.key
        if len(game_states) != len(sums.labels) or not game_states:
            raise ValueError(f'{len(game_states)} sequences for {len(sums.labels)} labels')
        n = None
        for X in game_states:
            if np.ndim(X) != 2 or X.shape[0] < H:
                raise ValueError('a member is not a (T >= horizon, n) game state')
            n = X.shape[1] if n is None else n
        q = 1 + n * (1 + len(lags)) + (n if advect else 0)
        G, ZY = np.asarray(sums.G, float), np.asarray(sums.ZY, float)
        if G.shape != (H - 1, q, q) or ZY.shape != (H - 1, q, n) or int(sums.N) < 1 \
                or not (np.all(np.isfinite(G)) and np.all(np.isfinite(ZY))):
            raise ValueError(f'sums of shapes {G.shape}, {ZY.shape} over {sums.N} frames do '
                             f'not fit horizon {H}, {len(lags)} lags, advect {advect}, '
                             f'{n} zones')
        out = cls(H, lags, advect)
        out._members = {id(X): (X, lab) for X, lab in zip(game_states, sums.labels)}
        out._G, out._ZY, out._N = G, ZY, int(sums.N)
        return out


def _model(horizon, lags, advect, ridge, G, ZY, N) -> GameForecast:
    coef = np.stack([_ridge_solve(G[h], ZY[h], N, ridge) for h in range(G.shape[0])])
    return GameForecast('ridge', int(horizon), tuple(int(l) for l in lags), float(ridge), coef,
                        int(advect))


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


def _sq_errors(model: GameForecast, game_states: Sequence[np.ndarray]):
    """Per sequence with a whole horizon: (sum of squared forecast errors, values)."""
    sums, counts = [], []
    for X in game_states:
        X = np.asarray(X, dtype=float)
        if X.shape[0] < model.horizon:
            continue
        B, A, Y = _design([X], model.horizon, model.lags, model.advect)
        if model.kind == 'ridge':
            X0 = B[:, 1:1 + Y.shape[2]]                       # X_t
            Y = np.clip(X0[None] + _predicted_change(model.coef, B, A), 0.0, 1.0) \
                - X0[None] - Y
        sums.append(float(np.sum(Y ** 2)))
        counts.append(Y.size)
    if not sums:
        raise ValueError(f'game_states: no sequence is longer than the horizon '
                         f'({model.horizon})')
    return np.array(sums), np.array(counts)


@one_blas_thread
def forecast_error(model: GameForecast, game_states: Sequence[np.ndarray]) -> float:
    """Mean squared error of the forecast X over the horizon (every step, every frame with a
    whole horizon after it) on held-out sequences. (Per sequence, :func:`validated_errors`
    gives the sums and counts a validation rule aggregates.)"""
    sums, counts = _sq_errors(model, game_states)
    return float(np.sum(sums) / np.sum(counts))


RIDGE_GRID = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)


@one_blas_thread
def validated_errors(train: Sequence[np.ndarray], validation: Sequence[np.ndarray],
                     horizon: int, ridges: Sequence[float] = RIDGE_GRID,
                     structures: Sequence[tuple] = STRUCTURES) -> dict:
    """Per (lags, advect, ridge): the per-sequence (error sums, counts) on ``validation`` of
    the model fitted on ``train``; one design per structure, one linear solve per penalty and
    step, no planning."""
    out = {}
    for lags, advect in structures:
        B, A, Y = _design(train, int(horizon), lags, advect)
        G, ZY = _grams(B, A, Y)
        N = B.shape[0]
        del B, A, Y
        for r in ridges:
            m = _model(horizon, lags, advect, r, G, ZY, N)
            out[tuple(lags), int(advect), float(r)] = _sq_errors(m, validation)
    return out
