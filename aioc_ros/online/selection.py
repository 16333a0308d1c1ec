"""The node's settings chosen by validation on its own demonstrations.

The settings -- ``game_state_window`` K (the causal mean of X the features use), the box bound
C of the one-LP fit, and the forecast of X over the horizon (``hold`` or ``ridge``,
:mod:`aioc_ros.tasks.camera.forecast`) -- are chosen by the loss the node is judged by: w is fitted
on some demonstrations, and the node's control is simulated on the others exactly as
``replay --offline`` runs it (a tick every ``frame_rate / control_rate`` frames from the
sequence's first frame, the camera starting at the operator's first pan at rest, each plan
followed between ticks, the next plan made from where the camera then is); the score is the
squared pan error per frame against the operator.

Folds and rule: :mod:`aioc_ros.online.validation`, the protocol the offline camera experiment
uses too. The demonstrations in order, cut into three blocks of consecutive sequences; each
block is scored by a fit on the other two, so every demonstration is scored once. A single
split (fit on the first two thirds, score the last) scores 7 of 23 sequences, and a few hard
sequences then decide. The demonstrations of one recording are treated as exchangeable (one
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
cost). Rounds are the only budget: a loaded machine takes longer and chooses the same.

A choice on the edge of its grid moves the edge: when the chosen window is the longest
candidate it is tried at twice that, and a chosen bound at either end of the bounds is tried
one grid step (the ratio of the last two candidates) further out, each axis at most
``selection_growth`` times (only the new candidates cost fits). Candidates within validation
noise of the best bound (``selection_tie_se`` standard errors of the paired per-demonstration
log ratios, :func:`aioc_ros.online.validation.paired_difference`) are tied, and the tie goes
to the more regularised, the smaller box -- a rule fixed in advance, the same for every data
set; windows and forecasts have no such order and go by the lowest loss. A grid grows where
the lowest loss (not the tie's choice) sits on its edge. The result keeps the runner-up and
the margin to it (:attr:`SelectionResult.margin`).

The ridge forecast's lags, advection and penalty: the forecast error of X on the same folds
(ridge solves only, no planning) ranks them and is the pre-filter; its best is the forecast
the window and bound are chosen with. With ``selection_forecasts`` > 0 (0 by default) that
many best structures, each at its penalty and a grid step either side, are scored by the
executed pan error too, with the folds' fitted w of the chosen window and bound (a forecast
does not change w's fit, only the planning): simulated replays only, no more fits. Measured on
four operator models and a slow body (docs/main-job.md) that moved the test loss by -0.7% to
+0.3%, two better, two worse, one unchanged, for 14% more selection time: not a default.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Dict, Optional, Sequence

import numpy as np

from ..tasks.camera.sequences import CameraSequence
from ..tasks import camera
from .config import LearnerConfig
from ..tasks.camera.forecast import (LAGS, RIDGE_GRID, STRUCTURES, GameForecast, fit_forecast,
                                    hold_forecast, validated_errors)
from .planner import RecedingHorizonPlanner, camera_planner, game_state_ahead
from .update_process import fit_lp_job
from .validation import Selection, aggregate, block_folds, choose_coordinatewise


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
    chosen_label: str = ''         # the chosen candidate's key in ``losses``
    runner_up: str = ''            # the best other candidate's key in ``losses``
    margin: float = float('nan')   # its loss / the chosen one's - 1 (by ``rule``)
    margin_se: float = float('nan')  # standard error of that (paired per demonstration)
    grown: tuple = ()              # candidates added beyond the grid's edges, by label

    @property
    def loss(self) -> float:
        return self.losses[self.chosen_label or
                           label(self.game_state_window, self.lp_bound, self.forecast)]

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
                               'runner_up': self.runner_up, 'margin': float(self.margin),
                               'margin_se': float(self.margin_se),
                               'grown': list(self.grown),
                               'seconds': float(self.seconds), 'rule': self.rule,
                               'losses': {k: float(v) for k, v in self.losses.items()},
                               'frame_losses': {k: float(v) for k, v in
                                                (self.frame_losses or {}).items()}}}


def select_job(sequences: Sequence[CameraSequence], config: LearnerConfig) -> dict:
    """Settings chosen by validation (run in the update process): the learner's ``settings``."""
    res = select_settings(sequences, config, config.candidates('game_state_window'),
                          config.candidates('lp_bound'), config.candidates('game_forecast'))
    return res.settings(len(sequences))


def fit_forecast_validated(train: Sequence[np.ndarray], validation: Sequence[np.ndarray],
                           horizon: int, ridges: Sequence[float] = RIDGE_GRID,
                           lags: Optional[Sequence[int]] = None,
                           structures: Sequence[tuple] = STRUCTURES,
                           rule: str = 'geometric') -> GameForecast:
    """The ridge forecast fitted on ``train`` with the structure (lags, advection) and penalty
    of least forecast error on ``validation`` (by ``rule`` over its sequences, as the node's
    settings are chosen); ``lags`` given: only those lags, no advection."""
    if lags is not None:
        structures = ((tuple(lags), 0),)
    errors = validated_errors(train, validation, horizon, ridges, structures)
    (lg, a, r) = min(errors, key=lambda k: aggregate(*errors[k], rule))
    return fit_forecast(train, horizon, r, lg, a)


def label(window: int, bound: float, forecast: str) -> str:
    return f'K={int(window)} C={float(bound):g} {forecast}'


def folds(n: int, k: int = 3):
    """``k`` blocks of consecutive sequence indices (validation.block_folds)."""
    return [(list(a), list(b)) for a, b in block_folds(n, k)]


def executed_pan(seq: CameraSequence, planner: RecedingHorizonPlanner, weights: np.ndarray,
                 window: int, forecast: GameForecast, control_rate: float) -> np.ndarray:
    """The pan per frame (T,) of the camera the node steers through ``seq``, as replay
    --offline runs it: ticks at frames 0, e, 2e, ... (e = frame_rate / control_rate, the
    frame rate the planner's camera task's), each tick planning from the camera's state at
    that frame with the history of X up to it; frames up to the first plan are the operator's
    first pan."""
    p = planner.task.parameters
    H = planner.horizon
    frame_rate = float(p['frame_rate'])
    every = max(1, int(round(frame_rate / control_rate)))
    T = len(seq)
    out = np.full(T, float(np.clip(np.rint(seq.pan_deg[0]), -30, 30)))
    state = int(camera.state_index(np.clip(seq.pan_deg[0], p['pan_min'], p['pan_max']), 0))
    need = max(int(window), forecast.history_frames)
    plan, made = None, 0
    for j in range(0, T, every):
        if plan is not None:
            state = int(plan.states[min(j - made, H - 1)])
        hist = seq.game_state[max(0, j + 1 - need):j + 1]
        try:
            plan = planner.plan(None, state, weights, game_state_ahead(hist, window, forecast),
                                j / frame_rate)
            made = j
        except Exception:          # the node keeps following its last good plan
            if plan is None:
                continue
        pan = plan.output.positions[:, 0]
        out[j + 1:] = pan[np.minimum(np.arange(j + 1, T) - made, H - 1)]
    return out


def control_errors(validation: Sequence[CameraSequence], config: LearnerConfig, window: int,
                   weights: np.ndarray, forecast: GameForecast) -> np.ndarray:
    """Squared pan error per frame (deg^2) of the node's control on ``validation``."""
    planner = camera_planner(config)
    return np.concatenate([executed_pan(s, planner, weights, window, forecast,
                                        config.control_rate) - s.pan_deg
                           for s in validation]) ** 2


def _forecast_errors(games, splits, horizon: int) -> dict:
    """Per ridge forecast structure (lags, advect, penalty): its forecast error of X over the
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
    return {k: aggregate(*v, 'geometric') for k, v in per.items()}


def _ranked(errors: dict) -> list:
    # (ties: no advection, then fewer lags: the simpler model)
    return sorted(errors, key=lambda k: (errors[k], k[1], len(k[0])))


def _forecast_structure(games, splits, horizon: int) -> tuple:
    """The ridge forecast's (lags, advect, penalty) of least forecast error of X over the
    folds (the pre-filter of :func:`forecast_candidates`)."""
    errors = _forecast_errors(games, splits, horizon)
    return _ranked(errors)[0] if errors else (LAGS, 0, 1e-3)


def forecast_candidates(errors: dict, structures: int, factor: float = 10.0) -> list:
    """The ridge forecasts worth scoring by the executed pan error: the ``structures`` best
    (lags, advect) by their forecast error of X (``errors``: per (lags, advect, penalty)),
    each at its best penalty and at that penalty divided and multiplied by ``factor`` (the
    penalty grid's step). The first is the best by forecast error alone.

    Why: the forecast error of X weighs every zone and every step of the horizon alike; the
    control needs the few that move the planned pan. On the anticipator the folds' forecast
    error chose the penalty 1, where w and window on the test bag want 0.1 (17.39 against
    16.52 deg^2, benchmarks/selection_forecast.py); the two were within 1% by forecast error.
    (Scored by the pan error the folds keep 1 there too; elsewhere it moved the forecast on
    margins of 0.4-0.5%: docs/main-job.md.)
    """
    if not errors:
        return []
    best: dict = {}
    for k in _ranked(errors):
        best.setdefault((k[0], k[1]), k[2])
    out = []
    for (lags, advect), r in list(best.items())[:max(1, int(structures))]:
        for pen in (r, r / factor, r * factor):
            key = (tuple(lags), int(advect), float(pen))
            if key not in out:
                out.append(key)
    return out


def forecast_label(key) -> str:
    """'lags:advect:penalty' of a ridge forecast structure (the longest lag for the lags)."""
    lags, advect, ridge = key
    return f'{max(lags)}:{int(advect)}:{float(ridge):g}'


def select_settings(sequences: Sequence[CameraSequence], config: LearnerConfig,
                    windows: Sequence[int], bounds: Sequence[float],
                    forecasts: Sequence[str], rule: str = 'geometric') -> SelectionResult:
    """Choose (K, C, forecast) among the candidates (one candidate: that setting is fixed).

    Three coordinates: every window with both forecasts (the ridge one the best by forecast
    error of X) at the middle bound; every bound at the chosen window and forecast; and, when
    the ridge forecast was chosen, the ridge forecasts of :func:`forecast_candidates`
    (``config.selection_forecasts`` structures) at the chosen window and bound. The last
    coordinate reuses the folds' fits of w (a forecast changes the planning, not the fit):
    it costs simulated replays only.
    """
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
    errors = _forecast_errors(games, splits, H) if 'ridge' in forecasts else {}
    first = _ranked(errors)[0] if errors else (LAGS, 0, 1e-3)
    structures = (forecast_candidates(errors, config.selection_forecasts)
                  if config.selection_forecasts > 0 else [])
    # Per fit set (the sequences' identities): its forecasts, fitted when first asked for.
    fit_games = {tuple(id(seqs[i]) for i in fit_idx):
                 [games[i] for i in fit_idx if len(games[i]) >= H] for fit_idx, _ in splits}
    forecasts_of: dict = {}

    def forecast_of(key, struct) -> GameForecast:
        if struct is None:
            return hold_forecast(H)
        if (key, struct) not in forecasts_of:
            train = fit_games[key]
            lags, advect, ridge = struct
            forecasts_of[key, struct] = (fit_forecast(train, H, ridge, lags, advect) if train
                                         else hold_forecast(H))
        return forecasts_of[key, struct]

    rounds = max(1, config.lp_max_iter // 2)
    weights: dict = {}
    scored: dict = {}

    def score(params, fit, val):
        (K, f), C = params['model'], params['lp_bound']
        struct = params.get('ridge', first) if f == 'ridge' else None
        key = tuple(id(s) for s in fit)
        if (K, C, key, struct) not in scored:
            if (K, C, key) not in weights:
                weights[K, C, key] = fit_lp_job(fit, config.learner_options(), K, C, rounds)[0]
            planner = camera_planner(config)
            fc = forecast_of(key, struct)
            errs = [(executed_pan(s, planner, weights[K, C, key], K, fc,
                                  config.control_rate) - s.pan_deg) ** 2 for s in val]
            scored[K, C, key, struct] = ([float(e.sum()) for e in errs], [e.size for e in errs])
        return scored[K, C, key, struct]

    axes = {'model': [(k, g) for k in windows for g in forecasts], 'lp_bound': bounds}
    begin = {'model': (windows[0], forecasts[0]), 'lp_bound': bounds[len(bounds) // 2],
             'ridge': first}
    # The tie rule's order (smaller first): the more regularised box. Windows and forecasts
    # have no such order (a longer window is smoother input but not a simpler model), so
    # their lowest loss wins.
    prefer = {'lp_bound': lambda b: b}
    search = dict(scheme='blocks', n_folds=3, rule=rule, tie_se=float(config.selection_tie_se),
                  prefer=prefer)
    sel = choose_coordinatewise(axes, {k: begin[k] for k in axes}, seqs, score,
                                sweeps=config.selection_sweeps, **search)
    grown = []
    for _ in range(int(config.selection_growth)):
        # The edges the lowest loss sits on move out one step (not those the tie rule chose:
        # it prefers an end of the grid, which would then grow for no better loss); only the
        # new candidates are scored.
        (K, f), C = _lowest(sel, 'model'), _lowest(sel, 'lp_bound')
        more = {}
        if len(windows) > 1 and K == max(windows):
            windows.append(2 * K)
            more['model'] = [(K, f)] + [(2 * K, g) for g in forecasts]
        new_bound = _beyond_edge(bounds, C)
        if new_bound is not None:
            bounds.append(new_bound)
            more['lp_bound'] = [C, new_bound]
        if not more:
            break
        grown += ([label(2 * K, C, g) for g in forecasts] if 'model' in more else []) + \
            ([label(K, new_bound, f)] if new_bound is not None else [])
        sel = _merged(sel, choose_coordinatewise(more, sel.chosen, seqs, score, **search))
    chosen = dict(sel.chosen, ridge=first)
    if sel.chosen['model'][1] == 'ridge' and len(structures) > 1:
        # The forecast coordinate, from the pair chosen so far (its loss is already known).
        more = choose_coordinatewise({'ridge': structures}, chosen, seqs, score, **search)
        sel = _merged(replace(sel, candidates=[dict(c, ridge=first) for c in sel.candidates],
                              chosen=chosen), more)
        chosen = more.chosen

    def name(c):
        lab = label(c['model'][0], c['lp_bound'], c['model'][1])
        s = c.get('ridge', first)
        return lab if c['model'][1] != 'ridge' or s == first else f'{lab} {forecast_label(s)}'

    names = [name(c) for c in sel.candidates]
    j, d, se = sel.runner_up()
    (K, f), C = chosen['model'], chosen['lp_bound']
    lags, advect, ridge = chosen['ridge']
    return SelectionResult(K, C, f, ridge, tuple(lags), dict(zip(names, sel.losses)),
                           len(splits), min(len(a) for a, _ in splits), len(seqs), len(weights),
                           time.perf_counter() - start, rule,
                           dict(zip(names, sel.frame_losses)), int(advect), name(chosen),
                           names[j] if j >= 0 else '',
                           float(np.expm1(d)) if rule == 'geometric' else float(d), float(se),
                           tuple(grown))


def _lowest(sel: Selection, axis: str):
    """The value of ``axis`` of the lowest-loss candidate among those that differ from the
    choice on that axis only (the choice's own value when it is the lowest)."""
    rest = {k: v for k, v in sel.chosen.items() if k != axis}
    line = [(l, i) for i, (c, l) in enumerate(zip(sel.candidates, sel.losses))
            if {k: v for k, v in c.items() if k != axis} == rest]
    return sel.candidates[min(line)[1]][axis] if line else sel.chosen[axis]


def _beyond_edge(grid: Sequence[float], value: float):
    """One step beyond the end of ``grid`` that ``value`` sits on (the ratio of the grid's two
    candidates at that end), or None when it sits inside or the grid has one candidate."""
    g = sorted(grid)
    if len(g) < 2:
        return None
    if value == g[-1]:
        return float(g[-1] * g[-1] / g[-2])
    if value == g[0]:
        return float(g[0] * g[0] / g[1])
    return None


def _merged(a: Selection, b: Selection) -> Selection:
    """``b`` (a search from ``a``'s choice) with ``a``'s candidates first, each once."""
    cands, losses, frames, per = (list(a.candidates), list(a.losses), list(a.frame_losses),
                                  list(a.per_sequence))
    for c, l, fl, p in zip(b.candidates, b.losses, b.frame_losses, b.per_sequence):
        if c not in cands:
            cands.append(c)
            losses.append(l)
            frames.append(fl)
            per.append(p)
    return Selection(b.chosen, b.loss, cands, losses, b.splits, b.rule, frames, per)
