"""Choose settings by validation over demonstrated sequences (issue 11, part 1).

Plain functions with no knowledge of any method: a caller supplies ``score(params, fit, val)``
that fits with ``params`` on the sequences ``fit`` and returns ``(loss summed over the frames
of val, number of frames)``. Splits keep the order of the sequences: a setting is fitted on
earlier demonstrations and scored on later ones, as it would be used (the frames inside a
sequence are strongly correlated, so splitting frames would be far too optimistic).

Used by the offline camera experiment (``aioc-camera``) and meant for the learner node as well:
nothing here imports the tasks, the baselines or rclpy.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Sequence, Tuple

Score = Callable[[dict, list, list], Tuple[float, float]]


@dataclass
class Selection:
    """The chosen setting, its validation loss per frame, and every candidate tried."""

    chosen: dict
    loss: float
    candidates: List[dict] = field(default_factory=list)
    losses: List[float] = field(default_factory=list)
    splits: List[Tuple[Tuple[int, ...], Tuple[int, ...]]] = field(default_factory=list)

    def table(self) -> str:
        """One line per candidate: 'key=value ...: loss' with the chosen one marked."""
        return '\n'.join(f'{"*" if c == self.chosen else " "} {format_params(c)}: {l:.4g}'
                         for c, l in zip(self.candidates, self.losses))


def format_params(params: Mapping) -> str:
    return ' '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}'
                    for k, v in params.items())


def forward_splits(n_sequences: int, n_folds: int = 1,
                   validation_fraction: float = 1 / 3) -> List[Tuple[Tuple[int, ...], Tuple[int, ...]]]:
    """Index splits ``(fit, val)`` that fit on earlier sequences and score later ones.

    The last ``validation_fraction`` of the sequences (at least one per fold) is cut into
    ``n_folds`` consecutive blocks; each block is scored by a fit on every sequence before it
    (rolling origin). ``n_folds=1``: fit on the first two thirds, score the last third.
    """
    if int(n_folds) != n_folds or n_folds < 1:
        raise ValueError(f'n_folds: a positive integer, got {n_folds!r}')
    if not 0 < validation_fraction < 1:
        raise ValueError(f'validation_fraction: in (0, 1), got {validation_fraction!r}')
    n_val = max(int(n_folds), int(round(validation_fraction * n_sequences)))
    if n_sequences - n_val < 1:
        raise ValueError(f'validation needs at least {n_folds + 1} sequences (one to fit, '
                         f'{n_folds} to score), got {n_sequences}')
    first = n_sequences - n_val
    bounds = [first + round(k * n_val / n_folds) for k in range(int(n_folds) + 1)]
    return [(tuple(range(a)), tuple(range(a, b))) for a, b in zip(bounds[:-1], bounds[1:])]


def validation_loss(params: dict, sequences: Sequence, score: Score,
                    splits: Sequence[Tuple[Sequence[int], Sequence[int]]]) -> float:
    """Frame-weighted validation loss of ``params`` over ``splits`` (loss per frame)."""
    seqs = list(sequences)
    total, frames = 0.0, 0.0
    for fit_idx, val_idx in splits:
        loss, n = score(dict(params), [seqs[i] for i in fit_idx], [seqs[i] for i in val_idx])
        total, frames = total + float(loss), frames + float(n)
    if not frames > 0:
        raise ValueError('validation_loss: the score returned no frames')
    return total / frames


def grid(**axes: Sequence) -> List[dict]:
    """The cartesian product of the axes as a list of dicts, in order (first axis slowest)."""
    keys = list(axes)
    return [dict(zip(keys, values)) for values in itertools.product(*(axes[k] for k in keys))]


def choose(candidates: Sequence[dict], sequences: Sequence, score: Score, *,
           n_folds: int = 1) -> Selection:
    """Try every candidate; the lowest validation loss wins (ties: the earlier candidate)."""
    candidates = [dict(c) for c in candidates]
    if not candidates:
        raise ValueError('choose: no candidates')
    splits = forward_splits(len(sequences), n_folds)
    losses = [validation_loss(c, sequences, score, splits) for c in candidates]
    best = min(range(len(losses)), key=lambda i: (losses[i], i))
    return Selection(candidates[best], losses[best], candidates, losses, splits)


def choose_coordinatewise(axes: Mapping[str, Sequence], start: Mapping, sequences: Sequence,
                          score: Score, *, n_folds: int = 1, sweeps: int = 1) -> Selection:
    """Choose one axis at a time, the others held at their current best (from ``start``).

    Costs the sum rather than the product of the grid sizes, for fits too slow to try every
    combination. Each setting is scored once; ties keep the current value.
    """
    current = dict(start)
    missing = set(axes) - set(current)
    if missing:
        raise ValueError(f'start: no value for {sorted(missing)}')
    splits = forward_splits(len(sequences), n_folds)
    seen: Dict[tuple, float] = {}
    order: List[dict] = []

    def loss_of(params: dict) -> float:
        key = tuple(sorted(params.items()))
        if key not in seen:
            seen[key] = validation_loss(params, sequences, score, splits)
            order.append(dict(params))
        return seen[key]

    best = loss_of(current)
    for _ in range(int(sweeps)):
        for name, values in axes.items():
            for v in values:
                trial = {**current, name: v}
                loss = loss_of(trial)
                if loss < best:
                    current, best = trial, loss
    return Selection(current, best, order, [seen[tuple(sorted(c.items()))] for c in order],
                     splits)
