"""Argument handling shared by the baselines."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..core import as_features


def per_task(name: str, x, n: int) -> list:
    """One value per demonstration: a list of n, or one value shared by all."""
    if isinstance(x, (list, tuple)):
        if len(x) != n:
            raise ValueError(f'{name}: expected {n} entries (one per demonstration), got {len(x)}')
        return list(x)
    return [x] * n


def checked_demonstrations(fit: str, processes: Sequence, features, states: Sequence,
                           l2: float, step_size: float, max_iter: int) -> tuple:
    """The inputs every feature-matching baseline takes, checked once:
    ``(processes, features, states, K)`` as lists (features one per demonstration) and the
    feature count. ``fit`` names the caller in the error on the step parameters."""
    procs = list(processes)
    N = len(procs)
    if N == 0:
        raise ValueError('processes: need at least one demonstration')
    feats = [as_features(f) for f in per_task('features', features, N)]
    seqs = [np.asarray(s) for s in states]
    if len(seqs) != N:
        raise ValueError(f'states: expected {N} sequences, got {len(seqs)}')
    K = feats[0].n_features
    if l2 < 0 or not step_size > 0 or max_iter < 1:
        raise ValueError(f'{fit}: need l2 >= 0, step_size > 0, max_iter >= 1')
    for n, (p, f, s) in enumerate(zip(procs, feats, seqs)):
        if f.n_features != K:
            raise ValueError(f'features[{n}]: {f.n_features} features, expected {K}')
        f.check(p.horizon, p.n_states)
        if s.shape != (p.horizon,) or not np.issubdtype(s.dtype, np.integer) \
                or s.min() < 0 or s.max() >= p.n_states:
            raise ValueError(f'states[{n}]: expected {p.horizon} integer states in '
                             f'0..{p.n_states - 1}')
    return procs, feats, seqs, K
