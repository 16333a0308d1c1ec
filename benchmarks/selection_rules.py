"""Which validation rule chooses the window best?  A study with LS_C as a cheap stand-in.

The node's fits take minutes, LS_C's milliseconds, and LS_C's loss depends on the window K
much as the node's does (docs/main-job.md). So for each operator model, 20 fresh simulated
training sets of 23 sequences (seeds 100-119, none of them the bundled bags) are validated by
blocks of consecutive sequences (3 and 6 folds, the node's protocol) under several rules, and
the window each rule chooses is scored on 46 fresh test sequences (seed 999). Printed per
model: the mean test loss (deg^2 per frame; lower is better) of

* each fixed window, and of 'joint 1+10+60' (no choice: LS_C on X_t and both windows side by
  side, 42 regressors; does weighting windows in one fit replace choosing one?);
* each rule's choices ('oracle' is the best window of each training set), with the windows
  chosen and on how many of the 20 training sets the choice is worse on the test sequences than
  LS_C on X_t (the bar "never worse than LS_C", read per draw).

Rules: 'geometric' (the node's), 'per frame', 'median', 'trimmed 10%', and 'geometric 1-SE'
(the smallest window whose geometric validation loss is within one paired standard error of
the best one's: the mean per-sequence log ratio against the best, over its standard error).

    nice python benchmarks/selection_rules.py [bundled ball_watcher anticipator held_out]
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
    logs = np.log(np.maximum(m, 1e-12))
    best = int(np.argmin(logs.mean(1)))
    d = logs - logs[best]               # per-sequence log ratios against the best candidate
    se = d.std(1, ddof=1) / np.sqrt(d.shape[1])
    # one standard error: the smallest window within one paired standard error of the best
    one_se = int(np.flatnonzero(d.mean(1) <= se + 1e-15)[0])
    return {'geometric 1-SE': one_se,
            'per frame': np.argmin([aggregate(s[c], f[c], 'frames') for c in range(len(s))]),
            'geometric': np.argmin([aggregate(s[c], f[c], 'geometric') for c in range(len(s))]),
            'median': int(np.argmin(np.median(m, 1))),
            'trimmed 10%': int(np.argmin(trimmed))}


JOINT = (1, 10, 60)


def joint_test_loss(train, test) -> float:
    """LS_C on X_t and the windows of JOINT side by side, per test frame."""
    def stack(X):
        return np.hstack([camera.window_mean(X, K) for K in JOINT])
    m = reg.fit_ls([replace(s, game_state=stack(s.game_state)) for s in train])
    P = np.array([(float(((reg.predict_ls_c(m, stack(s.game_state), start_pan=s.pan_deg[0])
                           - s.pan_deg) ** 2).sum()), len(s)) for s in test])
    return P[:, 0].sum() / P[:, 1].sum()


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or ['bundled', 'ball_watcher',
                                                             'anticipator', 'held_out']
    for name in names:
        model = get_operator(name)
        t0 = time.time()
        fresh = model.simulate(46, 999)
        chosen, truths, joint = {}, [], []
        for bag in range(20):
            train = model.simulate(23, 100 + bag)
            truth = [(lambda P: P[:, 0].sum() / P[:, 1].sum())(losses(fit(train, K), fresh, K))
                     for K in WINDOWS]
            truths.append(truth)
            joint.append(joint_test_loss(train, fresh))
            chosen.setdefault('oracle', []).append((min(truth), WINDOWS[int(np.argmin(truth))],
                                                    truth[0]))
            for n_folds in (3, 6):
                for rule, c in rules(validation(train, n_folds)).items():
                    chosen.setdefault(f'{n_folds} blocks, {rule}', []).append(
                        (truth[c], WINDOWS[c], truth[0]))
        T = np.array(truths)
        print(f'{name} ({time.time() - t0:.0f} s): fixed windows '
              + ', '.join(f'{K}: {v:.2f}' for K, v in zip(WINDOWS, T.mean(0)))
              + f'; joint {"+".join(map(str, JOINT))}: {np.mean(joint):.2f} (worse than X_t on '
              f'{int(np.sum(np.array(joint) > T[:, 0] + 1e-9))} / 20)')
        for k, v in chosen.items():
            worse = sum(x[0] > x[2] + 1e-9 for x in v)
            print(f'  {k:26s} mean test loss {np.mean([x[0] for x in v]):6.2f}  worse than X_t '
                  f'on {worse:2d} / 20  windows {[x[1] for x in v]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
