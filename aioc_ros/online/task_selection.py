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
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Dict, Sequence

import numpy as np

from ..core import Demonstration, fit_lp, solve_game
from ..tasks import DemonstrationSequence, Task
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

    @property
    def loss(self) -> float:
        return self.losses[label(self.lp_bound)]

    def settings(self, demonstrations: int) -> dict:
        """As JSON for the learner's ``settings`` (saved verbatim with the model)."""
        return {'lp_bound': float(self.lp_bound), 'selected_at': int(demonstrations),
                'validation': {'loss': float(self.loss), 'n_train': int(self.n_train),
                               'n_validation': int(self.n_validation), 'fits': int(self.fits),
                               'seconds': float(self.seconds), 'split': 'forward',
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
                 bounds: Sequence[float], max_iter: int, solve_tol: float) -> BoundSelection:
    """Choose C among ``bounds`` by the forward split (one candidate: that bound)."""
    start = time.perf_counter()
    bounds = [float(b) for b in bounds]
    if not bounds:
        raise ValueError('selection: needs at least one candidate bound')
    seqs = list(sequences)
    if len(seqs) < 2:
        raise ValueError('selection needs at least 2 demonstrations')
    # The shared protocol's forward split: fit on the first two thirds, score the last third.
    ((fit_idx, val_idx),) = forward_splits(len(seqs))
    demos = [task.demonstration(s) for s in seqs]
    train = [demos[i] for i in fit_idx]
    losses: Dict[str, float] = {}
    warm = None
    for C in bounds:
        # Warm-started from the previous candidate's support: the columns stay valid
        # policies whatever the box. Plain column generation, as before the stabilised
        # default: another minimiser of F could change the choice (not checked).
        res = fit_lp(train, bound=C, max_iter=max_iter, warm_start=warm, stabilisation=None,
                     smoothing=0.0, workers=1)     # the node's: leaves a core to its control
        warm = res.strategies
        losses[label(C)] = float(np.mean([validation_loss(task, demos[i], seqs[i], res.weights,
                                                          solve_tol) for i in val_idx]))
    # Ties go to the smaller box (the more regularised w).
    best = min(bounds, key=lambda b: (losses[label(b)], b))
    return BoundSelection(best, losses, len(fit_idx), len(val_idx), len(bounds),
                          time.perf_counter() - start)
