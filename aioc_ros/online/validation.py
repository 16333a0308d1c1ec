"""Choosing settings by validation over demonstrated sequences: the one protocol of the
learner node (:mod:`aioc_ros.online.selection`) and the offline camera experiment
(``aioc-camera``, :mod:`aioc_ros.experiments.camera`).

Plain functions with no knowledge of any method: a caller supplies
``score(params, fit, val) -> (loss sums, frames)``, one entry per sequence of ``val``, that
fits with ``params`` on the sequences ``fit`` and scores each held-out sequence (squared pan
error summed over its frames, and its frame count). Sequences, not frames, are the unit: the
frames inside a sequence are strongly correlated.

Splits (``scheme``):

* ``'blocks'`` (default): the sequences in order, cut into ``n_folds`` blocks of consecutive
  sequences; each block is scored by a fit on the others, so every sequence is scored once.
* ``'forward'``: fit on earlier sequences, score later ones (rolling origin over the last
  third); for an operator who drifts. ``n_folds=1`` is the camera experiment's earlier protocol.

Rules (``rule``), how a candidate's per-sequence losses become one number:

* ``'geometric'`` (default): the geometric mean over scored sequences of each sequence's loss
  per frame (deg^2). Every demonstration counts once whatever its difficulty, and a few
  sequences on which one candidate's loss explodes do not decide alone: the comparison of two
  candidates is the mean of their per-sequence log ratios. Measured (docs/main-job.md): on the
  bundled training bag four of the 23 sequences (all in the last block) gave the 60-frame
  window 2-4 times the loss of X_t and the per-frame mean chose X_t (test 23.98 deg^2 against
  15.93 for the 60-frame window); over 20 fresh simulated training sets per operator model
  (LS_C's window, three operators, three blocks) this rule was never worse in expectation than
  the per-frame mean (benchmarks/selection_rules.py).
* ``'frames'``: the mean loss per frame over all scored frames (the loss the test reports).

Ties within validation noise (``tie_se`` > 0 in :func:`choose_coordinatewise`): a candidate
whose loss exceeds the best one's by at most ``tie_se`` standard errors of their paired
per-sequence differences (:func:`paired_difference`) is tied with it, and among the tied
values of an axis the caller's ``prefer`` order decides (the more regularised first, e.g. the
smaller box): the one-standard-error rule of cross-validation, stated in advance and the same
for every data set. Without ``tie_se`` the lowest loss wins.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

Score = Callable[[dict, list, list], Tuple[Sequence[float], Sequence[int]]]
Splits = List[Tuple[Tuple[int, ...], Tuple[int, ...]]]
SCHEMES = ('blocks', 'forward')
RULES = ('geometric', 'frames')


@dataclass
class Selection:
    """The chosen setting, its validation loss, and every candidate tried.

    ``losses`` are by ``rule`` (what the choice was made by); ``frame_losses`` the same
    candidates' mean loss per scored frame."""

    chosen: dict
    loss: float
    candidates: List[dict] = field(default_factory=list)
    losses: List[float] = field(default_factory=list)
    splits: Splits = field(default_factory=list)
    rule: str = 'geometric'
    frame_losses: List[float] = field(default_factory=list)
    # per candidate: (loss sums, frames) of each scored sequence, in split order
    per_sequence: List[Tuple[np.ndarray, np.ndarray]] = field(default_factory=list)

    def runner_up(self) -> Tuple[int, float, float]:
        """The best candidate other than the chosen one: ``(index, margin, standard error)``,
        the margin its loss minus the chosen one's on the rule's scale (:func:`paired_difference`:
        the mean log ratio for 'geometric'); ``(-1, nan, nan)`` with one candidate."""
        me = [i for i, c in enumerate(self.candidates) if c == self.chosen]
        others = [i for i, c in enumerate(self.candidates) if c != self.chosen]
        if not (me and others and self.per_sequence):
            return -1, float('nan'), float('nan')
        j = min(others, key=lambda i: (self.losses[i], i))
        d, se = paired_difference(self.per_sequence[j], self.per_sequence[me[0]], self.rule)
        return j, d, se

    def table(self) -> str:
        """One line per candidate: 'key=value ...: loss' with the chosen one marked."""
        return '\n'.join(f'{"*" if c == self.chosen else " "} {format_params(c)}: {l:.4g}'
                         for c, l in zip(self.candidates, self.losses))


def format_params(params: Mapping) -> str:
    return ' '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}'
                    for k, v in params.items())


def block_folds(n_sequences: int, n_folds: int = 3) -> Splits:
    """``n_folds`` blocks of consecutive sequences (fewer for fewer sequences), each scored by
    a fit on all the others: ``[(fit indices, scored indices), ...]``."""
    if n_sequences < 2:
        raise ValueError(f'validation needs at least 2 sequences (one to fit, one to score), '
                         f'got {n_sequences}')
    if int(n_folds) != n_folds or n_folds < 2:
        raise ValueError(f'n_folds: an integer >= 2 for blocks, got {n_folds!r}')
    k = min(int(n_folds), n_sequences)
    edges = [round(i * n_sequences / k) for i in range(k + 1)]
    return [(tuple(j for j in range(n_sequences) if not a <= j < b), tuple(range(a, b)))
            for a, b in zip(edges[:-1], edges[1:])]


def forward_splits(n_sequences: int, n_folds: int = 1,
                   validation_fraction: float = 1 / 3) -> Splits:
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


def make_splits(n_sequences: int, scheme: str = 'blocks', n_folds: int = 3) -> Splits:
    """The splits of ``scheme`` ('blocks' or 'forward')."""
    if scheme == 'blocks':
        return block_folds(n_sequences, n_folds)
    if scheme == 'forward':
        return forward_splits(n_sequences, n_folds)
    raise ValueError(f"scheme: one of {', '.join(SCHEMES)}, got {scheme!r}")


def aggregate(sums: Sequence[float], frames: Sequence[int], rule: str = 'geometric') -> float:
    """One candidate's validation loss from its per-sequence loss sums and frame counts."""
    s, f = np.asarray(sums, float), np.asarray(frames, float)
    if s.shape != f.shape or s.size == 0 or not np.all(f > 0):
        raise ValueError('aggregate: one loss sum and a positive frame count per sequence')
    if rule == 'frames':
        return float(s.sum() / f.sum())
    if rule == 'geometric':
        # (a sequence followed exactly has loss 0: floored so that the log stays finite)
        return float(np.exp(np.mean(np.log(np.maximum(s / f, 1e-12)))))
    raise ValueError(f"rule: one of {', '.join(RULES)}, got {rule!r}")


def paired_difference(a: Tuple[Sequence[float], Sequence[int]],
                      b: Tuple[Sequence[float], Sequence[int]],
                      rule: str = 'geometric') -> Tuple[float, float]:
    """Candidate ``a``'s validation loss minus ``b``'s on the same scored sequences, on the
    rule's scale, and the standard error of that difference from its per-sequence paired
    differences: for 'geometric' the mean over sequences of log(loss_a / loss_b) per frame (the
    log of the ratio of the two geometric means); for 'frames' the difference of the mean
    losses per frame. ``a``, ``b``: (loss sums, frames) as :func:`sequence_losses` gives them."""
    sa, f = (np.asarray(x, float) for x in a)
    sb, fb = (np.asarray(x, float) for x in b)
    if sa.shape != sb.shape or not np.array_equal(f, fb) or sa.size == 0:
        raise ValueError('paired_difference: the same scored sequences for both candidates')
    m = sa.size
    if rule == 'geometric':
        d = np.log(np.maximum(sa / f, 1e-12)) - np.log(np.maximum(sb / f, 1e-12))
        return float(d.mean()), float(d.std(ddof=1) / np.sqrt(m)) if m > 1 else float('inf')
    if rule == 'frames':
        d = sa - sb
        return (float(d.sum() / f.sum()),
                float(np.sqrt(m) * d.std(ddof=1) / f.sum()) if m > 1 else float('inf'))
    raise ValueError(f"rule: one of {', '.join(RULES)}, got {rule!r}")


def sequence_losses(params: dict, sequences: Sequence, score: Score,
                    splits: Splits) -> Tuple[np.ndarray, np.ndarray]:
    """Per scored sequence, over all ``splits``: (loss sums, frames), in split order."""
    seqs = list(sequences)
    sums, frames = [], []
    for fit_idx, val_idx in splits:
        s, f = score(dict(params), [seqs[i] for i in fit_idx], [seqs[i] for i in val_idx])
        s, f = np.atleast_1d(np.asarray(s, float)), np.atleast_1d(np.asarray(f, float))
        if s.shape != f.shape:
            raise ValueError('score: one loss sum per frame count')
        sums.append(s)
        frames.append(f)
    return np.concatenate(sums), np.concatenate(frames)


def validation_loss(params: dict, sequences: Sequence, score: Score, splits: Splits,
                    rule: str = 'geometric') -> float:
    """The validation loss of ``params`` over ``splits`` by ``rule``."""
    return aggregate(*sequence_losses(params, sequences, score, splits), rule)


def grid(**axes: Sequence) -> List[dict]:
    """The cartesian product of the axes as a list of dicts, in order (first axis slowest)."""
    keys = list(axes)
    return [dict(zip(keys, values)) for values in itertools.product(*(axes[k] for k in keys))]


def choose(candidates: Sequence[dict], sequences: Sequence, score: Score, *,
           scheme: str = 'blocks', n_folds: int = 3, rule: str = 'geometric') -> Selection:
    """Try every candidate; the lowest validation loss wins (ties: the earlier candidate)."""
    candidates = [dict(c) for c in candidates]
    if not candidates:
        raise ValueError('choose: no candidates')
    splits = make_splits(len(sequences), scheme, n_folds)
    per = [sequence_losses(c, sequences, score, splits) for c in candidates]
    losses = [aggregate(s, f, rule) for s, f in per]
    best = min(range(len(losses)), key=lambda i: (losses[i], i))
    return Selection(candidates[best], losses[best], candidates, losses, splits, rule,
                     [aggregate(s, f, 'frames') for s, f in per], per)


def choose_coordinatewise(axes: Mapping[str, Sequence], start: Mapping, sequences: Sequence,
                          score: Score, *, scheme: str = 'blocks', n_folds: int = 3,
                          rule: str = 'geometric', sweeps: int = 1, tie_se: float = 0.0,
                          prefer: Optional[Mapping[str, Callable]] = None) -> Selection:
    """Choose one axis at a time, the others held at their current best (from ``start``).

    Costs the sum rather than the product of the grid sizes, for fits too slow to try every
    combination. Each setting is scored once. On an axis the lowest loss wins (ties: the
    current value, then the earlier); with ``tie_se`` > 0 every value within ``tie_se``
    standard errors of it (:func:`paired_difference`) is tied, and the first of the tied by
    ``prefer[axis]`` (a sort key of the axis's values) wins instead.
    """
    current = dict(start)
    missing = set(axes) - set(current)
    if missing:
        raise ValueError(f'start: no value for {sorted(missing)}')
    splits = make_splits(len(sequences), scheme, n_folds)
    seen: Dict[tuple, tuple] = {}
    order: List[dict] = []
    prefer = dict(prefer or {})

    def scored(params: dict) -> tuple:
        key = tuple(sorted(params.items()))
        if key not in seen:
            s, f = sequence_losses(params, sequences, score, splits)
            seen[key] = (aggregate(s, f, rule), aggregate(s, f, 'frames'), (s, f))
            order.append(dict(params))
        return seen[key]

    best = scored(current)[0]
    for _ in range(int(sweeps)):
        for name, values in axes.items():
            values = list(values)
            if current[name] not in values:
                values = [current[name]] + values
            trials = [{**current, name: v} for v in values]
            losses = [scored(t)[0] for t in trials]
            low = min(losses)
            kept = [i for i, v in enumerate(values) if losses[i] == low and v == current[name]]
            win = kept[0] if kept else losses.index(low)
            if tie_se > 0 and name in prefer:
                ref = scored(trials[win])[2]
                tied = [i for i in range(len(values)) if i == win or
                        _within(scored(trials[i])[2], ref, rule, tie_se)]
                win = min(tied, key=lambda i: (prefer[name](values[i]), i))
            current, best = trials[win], losses[win]
    keys = [tuple(sorted(c.items())) for c in order]
    return Selection(current, best, order, [seen[k][0] for k in keys], splits, rule,
                     [seen[k][1] for k in keys], [seen[k][2] for k in keys])


def _within(a, b, rule: str, k: float) -> bool:
    d, se = paired_difference(a, b, rule)
    return d <= k * se
