"""Which validation rule chooses the window best?  A study with LS_C as a cheap stand-in.

The node's fits take minutes, LS_C's milliseconds, and LS_C's loss depends on the window K
much as the node's does (docs/main-job.md). So for each operator model, 20 fresh simulated
training sets of 23 sequences (seeds 100-119, none of them the bundled bags) are validated by
blocks of consecutive sequences (3 and 6 folds, the node's protocol) under several rules, and
the window each rule chooses is scored on 46 fresh test sequences (seed 999). Printed: the
mean test loss of each rule's choices (deg^2 per frame; lower is better; 'oracle' is the best
window of each training set) and the windows chosen.

    nice python benchmarks/selection_rules.py [bundled ball_watcher anticipator]
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.baselines import regression as reg  # noqa: E402
from aioc_ros.data.operators import get_operator  # noqa: E402
from aioc_ros.online.validation import aggregate, block_folds  # noqa: E402
from aioc_ros.tasks import camera  # noqa: E402

WINDOWS = (1, 10, 30, 60, 120)


def fit(train, K):
    return reg.fit_ls([replace(s, game_state=camera.window_mean(s.game_state, K)) for s in train])


def losses(model, seqs, K):
    """(sum of squared error, frames) per sequence of LS_C run causally from the first pan."""
    out = []
    for s in seqs:
        p = reg.predict_ls_c(model, camera.window_mean(s.game_state, K), start_pan=s.pan_deg[0])
        out.append((float(((p - s.pan_deg) ** 2).sum()), len(s)))
    return np.array(out)


def validation(train, n_folds):
    """(windows, sequences, 2): every sequence scored once by a fit on the other blocks."""
    V = np.zeros((len(WINDOWS), len(train), 2))
    for c, K in enumerate(WINDOWS):
        for a, b in block_folds(len(train), n_folds):
            V[c, list(b)] = losses(fit([train[i] for i in a], K), [train[i] for i in b], K)
    return V


def rules(V):
    s, f = V[..., 0], V[..., 1]
    m = s / f
    trimmed = []
    for c in range(len(WINDOWS)):    # the worst 10% of sequences of each candidate dropped
        keep = np.argsort(m[c])[:int(np.ceil(0.9 * m.shape[1]))]
        trimmed.append(s[c, keep].sum() / f[c, keep].sum())
    return {'per frame': np.argmin([aggregate(s[c], f[c], 'frames') for c in range(len(s))]),
            'geometric': np.argmin([aggregate(s[c], f[c], 'geometric') for c in range(len(s))]),
            'median': int(np.argmin(np.median(m, 1))),
            'trimmed 10%': int(np.argmin(trimmed))}


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or ['bundled', 'ball_watcher',
                                                             'anticipator']
    for name in names:
        model = get_operator(name)
        t0 = time.time()
        fresh = model.simulate(46, 999)
        chosen, oracle = {}, []
        for bag in range(20):
            train = model.simulate(23, 100 + bag)
            truth = [(lambda P: P[:, 0].sum() / P[:, 1].sum())(losses(fit(train, K), fresh, K))
                     for K in WINDOWS]
            oracle.append(min(truth))
            for n_folds in (3, 6):
                for rule, c in rules(validation(train, n_folds)).items():
                    chosen.setdefault(f'{n_folds} blocks, {rule}', []).append(
                        (truth[c], WINDOWS[c]))
        print(f'{name}: oracle {np.mean(oracle):.2f} deg^2 ({time.time() - t0:.0f} s)')
        for k, v in chosen.items():
            print(f'  {k:24s} mean test loss {np.mean([x[0] for x in v]):6.2f}  windows '
                  f'{[x[1] for x in v]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
