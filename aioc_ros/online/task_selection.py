"""The box bound C of a task's one-LP fit, chosen by validation on its own demonstrations.

Forward split, in the order the demonstrations came: the earlier ones fit w (one one-LP fit
per candidate bound), the later third is scored. A held-out demonstration's score is the
task's loss between its empirical state marginals (one-hot of the demonstrated states) and the
marginals of the learner's equilibrium under the fitted w, in the demonstration's own game
(its processes from its start, its features): exactly how a plan is judged, on demonstrations
the fit has not seen. Earlier-fit-later-scored, unlike the camera's three folds
(:mod:`aioc_ros.online.selection`; both split with :mod:`aioc_ros.online.validation`), because a task's demonstrations come from different
settings (maps, goals) in no particular order, and a forward split is what the node faces:
learn from the past, act on what comes next.

The selection costs one fit per candidate on two thirds of the set, plus one equilibrium per
held-out demonstration and candidate; it runs in the update process (update_process.py).

As the camera's: a bound chosen at an end of the grid is tried one grid step further out (at
most ``growth`` times), and bounds within ``tie_se`` standard errors of the best (paired over
the held-out demonstrations) are tied, the tie going to the smaller box.

A task that offers settings besides the box (:attr:`~aioc_ros.tasks.Task.validated_settings`;
each a parameter of the task) has them chosen first, one after the other in the order it
declares them, each candidate scored by the same forward split with one fit at the grid's
middle bound (the camera's search is by coordinates too); then the bound, at the values chosen
(:func:`select_task_settings`). An ordered setting's ties within ``tie_se`` go to its smallest
candidate, an unordered one's to the lowest loss.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Sequence

import numpy as np

from ..core import Demonstration, fit_lp, solve_game
from ..tasks import DemonstrationSequence, Task, ValidatedSetting
from .validation import forward_splits


@dataclass(frozen=True)
class BoundSelection:
    """The chosen bound and what it was chosen from."""

    lp_bound: float
    losses: Dict[str, float]       # 'C=<bound>' -> mean validation loss per demonstration
    n_train: int
    n_validation: int
    fits: int
    seconds: float
    runner_up: str = ''            # the best other bound's key in ``losses``
    margin: float = float('nan')   # its loss minus the chosen one's
    margin_se: float = float('nan')  # standard error of that (paired per demonstration)
    grown: tuple = ()              # bounds added beyond the grid's ends, by label

    @property
    def loss(self) -> float:
        return self.losses[label(self.lp_bound)]

    def settings(self, demonstrations: int) -> dict:
        """As JSON for the learner's ``settings`` (saved verbatim with the model)."""
        return {'lp_bound': float(self.lp_bound), 'selected_at': int(demonstrations),
                'validation': {'loss': float(self.loss), 'n_train': int(self.n_train),
                               'n_validation': int(self.n_validation), 'fits': int(self.fits),
                               'seconds': float(self.seconds), 'split': 'forward',
                               'runner_up': self.runner_up, 'margin': float(self.margin),
                               'margin_se': float(self.margin_se), 'grown': list(self.grown),
                               'losses': {k: float(v) for k, v in self.losses.items()}}}


def label(bound: float) -> str:
    return f'C={float(bound):g}'


def empirical_marginals(task: Task, sequence: DemonstrationSequence,
                        n_states: int) -> np.ndarray:
    """(T, S) one-hot marginals of a sequence's demonstrated states (``task.state`` of each
    observed pose in the sequence's setting)."""
    states = [task.state(sequence.setting, o) for o in sequence.observations]
    out = np.zeros((len(states), n_states))
    out[np.arange(len(states)), states] = 1.0
    return out


def validation_loss(task: Task, demonstration: Demonstration, sequence: DemonstrationSequence,
                    weights: np.ndarray, tol: float) -> float:
    """The task's loss of the learner's equilibrium under ``weights`` against the held-out
    demonstration's empirical marginals."""
    d = demonstration
    res = solve_game(d.demonstrator, d.learner, d.loss, d.features, weights, tol=tol)
    md = empirical_marginals(task, sequence, d.demonstrator.n_states)
    return task.loss().expected(md, res.learner_marginals)


def select_bound(task: Task, sequences: Sequence[DemonstrationSequence],
                 bounds: Sequence[float], max_iter: int, solve_tol: float, growth: int = 0,
                 tie_se: float = 0.0) -> BoundSelection:
    """Choose C among ``bounds`` by the forward split (one candidate: that bound); a choice at
    an end of the grid tries one grid step further (``growth`` times at most); bounds within
    ``tie_se`` standard errors of the best are tied and the smallest of them wins."""
    start = time.perf_counter()
    bounds = sorted(float(b) for b in bounds)
    if not bounds:
        raise ValueError('selection: needs at least one candidate bound')
    seqs = list(sequences)
    if len(seqs) < 2:
        raise ValueError('selection needs at least 2 demonstrations')
    # The shared protocol's forward split: fit on the first two thirds, score the last third.
    ((fit_idx, val_idx),) = forward_splits(len(seqs))
    demos = [task.demonstration(s) for s in seqs]
    train = [demos[i] for i in fit_idx]
    per: Dict[float, np.ndarray] = {}
    warm: dict = {}

    def score(C: float) -> None:
        # Warm-started from the next smaller candidate's support (the columns stay valid
        # policies whatever the box; the order is the grid's, whatever was scored before).
        # Plain column generation, as before the stabilised default: another minimiser of F
        # could change the choice (not checked).
        below = max((b for b in warm if b < C), default=None)
        res = fit_lp(train, bound=C, max_iter=max_iter,
                     warm_start=warm[below] if below is not None else None,
                     stabilisation=None, smoothing=0.0, workers=1)
        warm[C] = res.strategies
        per[C] = np.asarray([validation_loss(task, demos[i], seqs[i], res.weights, solve_tol)
                             for i in val_idx])

    def choice() -> float:
        low = min(per, key=lambda b: (per[b].mean(), b))
        if tie_se > 0 and len(per[low]) > 1:
            # Ties go to the smaller box (the more regularised w).
            tied = [b for b in per if b == low or _paired(per[b], per[low]) <= tie_se]
            return min(tied)
        return low

    for C in bounds:
        score(C)
    grown = []
    for _ in range(int(growth)):
        # (the lowest loss's end, not the tie's choice: that prefers an end of the grid)
        best = min(per, key=lambda b: (per[b].mean(), b))
        g = sorted(per)
        if len(g) < 2 or best not in (g[0], g[-1]):
            break
        C = g[-1] * g[-1] / g[-2] if best == g[-1] else g[0] * g[0] / g[1]
        score(float(C))
        grown.append(label(C))
    best = choice()
    losses = {label(b): float(per[b].mean()) for b in sorted(per)}
    others = [b for b in per if b != best]
    if others:
        r = min(others, key=lambda b: (per[b].mean(), b))
        d = per[r] - per[best]
        margin = float(d.mean())
        se = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float('inf')
        runner = label(r)
    else:
        runner, margin, se = '', float('nan'), float('nan')
    return BoundSelection(best, losses, len(fit_idx), len(val_idx), len(per),
                          time.perf_counter() - start, runner, margin, se, tuple(grown))


def _paired(a: np.ndarray, b: np.ndarray) -> float:
    """How many standard errors of the paired differences a's mean loss is above b's."""
    d = a - b
    se = d.std(ddof=1) / np.sqrt(d.size)
    return float('inf') if se == 0 and d.mean() > 0 else (0.0 if se == 0 else d.mean() / se)


def task_with(task: Task, values: Mapping[str, Any]) -> Task:
    """``task`` with some of its parameters replaced: a new object of its class (a task that
    offers a validated setting other than the box takes it as a parameter)."""
    if not values:
        return task
    return type(task)({**dict(task.parameters), **dict(values)})


def offered_settings(task: Task, fixed: Mapping[str, Any]) -> list:
    """The task's validated settings besides the box that ``fixed`` (the node's task
    parameters) leaves to validation."""
    return [v for v in getattr(task, 'validated_settings', ())
            if v.name != 'lp_bound' and v.name not in fixed]


def _value_label(v) -> str:
    return f'{float(v):g}' if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def select_task_settings(task: Task, sequences: Sequence[DemonstrationSequence],
                         bounds: Sequence[float], max_iter: int, solve_tol: float,
                         growth: int = 0, tie_se: float = 0.0,
                         settings: Sequence[ValidatedSetting] = ()) -> dict:
    """The task's ``settings`` (each among its candidates, in order), then the bound at them
    (:func:`select_bound`): the learner's ``settings`` JSON, the other settings under their
    keys and their candidates' losses (at the middle bound) among the bound's."""
    start = time.perf_counter()
    seqs = list(sequences)
    if len(seqs) < 2:
        raise ValueError('selection needs at least 2 demonstrations')
    ((fit_idx, val_idx),) = forward_splits(len(seqs))
    grid = sorted(float(b) for b in bounds)
    middle = grid[len(grid) // 2]
    chosen: Dict[str, Any] = {}
    losses: Dict[str, float] = {}
    for s in settings:
        if not s.candidates:
            raise ValueError(f'selection: {s.name} has no candidates')
        per = []
        for v in s.candidates:
            t = task_with(task, {**chosen, s.name: v})
            demos = [t.demonstration(q) for q in seqs]
            res = fit_lp([demos[i] for i in fit_idx], bound=middle, max_iter=max_iter,
                         stabilisation=None, smoothing=0.0, workers=1)
            per.append(np.asarray([validation_loss(t, demos[i], seqs[i], res.weights,
                                                   solve_tol) for i in val_idx]))
            losses[f'{s.name}={_value_label(v)} {label(middle)}'] = float(per[-1].mean())
        best = min(range(len(per)), key=lambda i: (per[i].mean(), i))
        if s.ordered and tie_se > 0 and len(val_idx) > 1:
            tied = [i for i in range(len(per))
                    if i == best or _paired(per[i], per[best]) <= tie_se]
            best = min(tied, key=lambda i: (s.candidates[i], i))
        chosen[s.name] = s.candidates[best]
    out = select_bound(task_with(task, chosen), seqs, bounds, max_iter, solve_tol, growth,
                       tie_se).settings(len(seqs))
    for s in settings:
        out[s.key] = chosen[s.name]
    v = out['validation']
    v['losses'] = {**losses, **v['losses']}
    v['fits'] = int(v['fits']) + len(losses)
    v['seconds'] = time.perf_counter() - start
    return out


def task_select_job(task, sequences: Sequence, bounds: Sequence[float], max_iter: int,
                    solve_tol: float, growth: int = 0, tie_se: float = 0.0,
                    settings: Sequence[ValidatedSetting] = ()) -> dict:
    """The task learner's settings chosen by validation (run in the update process): the box
    bound, and first the task's other offered ``settings`` when there are any."""
    if settings:
        return select_task_settings(task, sequences, bounds, max_iter, solve_tol, growth,
                                    tie_se, settings)
    return select_bound(task, sequences, bounds, max_iter, solve_tol, growth,
                        tie_se).settings(len(sequences))
