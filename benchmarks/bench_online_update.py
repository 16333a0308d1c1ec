"""The node's one-LP update as demonstrations accumulate, old vs new in the same run.

    python benchmarks/bench_online_update.py [--counts 23,100,400] [--old-max 100]
        [--price-limit 32] [--rounds 60]

Prints figures, asserts nothing. Demonstrations: the 23 bundled training bags, then simulated
sequences (``simulate_dataset(seed=3)``, the bundled operator), as the node builds them
(60-frame causal mean of X, Adv_SL, the node's default learner camera); one-LP bound 10.

* old: the update as the node made it before (``fit_lp_job`` cold: every task priced in every
  one of ``--rounds`` rounds, starting from nothing), at each count up to ``--old-max``.
* new: the node's update path now (``fit_lp_job(..., resume=True, price_limit=...)``): the
  run grows the set as a node would (an update after every ``--step`` demonstrations; those
  updates are timed too, as "growth"), and at each count times the update that adds one
  demonstration to a set of count - 1.

For both: seconds, LP seconds, rounds, best-response pairs priced, the certified bounds
(``lower`` <= min F <= F(w) <= ``upper``) and the gap upper - lower, and the peak memory of
the process so far.
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.online import update_process  # noqa: E402
from aioc_ros.online.update_process import fit_lp_job  # noqa: E402

OPTIONS = dict(max_speed=2, max_accel=None, slip=0.0, pan_limits=(-30, 30))
WINDOW, BOUND = 60, 10.0


def _pool(n: int):
    from aioc_ros.data.basketball import simulate_dataset
    from aioc_ros.experiments.camera import ExperimentConfig, load_sequences
    train, _ = load_sequences(ExperimentConfig(n_train=23, n_test=1, progress=False))
    extra = simulate_dataset(n_sequences=n - len(train), seed=3) if n > len(train) else []
    return list(train) + list(extra)


def _rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def _row(label, n, wall, out):
    w, rounds, objective, _, d = out
    print(f'| {label} | {n} | {wall:.2f} | {d["lp_time"]:.2f} | {rounds} | {d["priced"]} | '
          f'{d["lower"]:.5f} | {d["upper"]:.5f} | {d["gap"]:.2e} | {d["converged"]} | '
          f'{_rss_gb():.2f} |', flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--counts', default='23,100,400')
    ap.add_argument('--old-max', type=int, default=100,
                    help='run the old update only up to this many demonstrations (at 400 it '
                         'took 1460 s and more than 6 GB)')
    ap.add_argument('--price-limit', type=int, default=update_process.NODE_PRICE_LIMIT)
    ap.add_argument('--rounds', type=int, default=60, help='the node\'s lp_max_iter')
    ap.add_argument('--time-limit', type=float, default=update_process.NODE_TIME_LIMIT)
    ap.add_argument('--step', type=int, default=50,
                    help='demonstrations added per growth update between the counts')
    ap.add_argument('--after', type=int, default=0,
                    help='then this many more updates, one demonstration joining each (how '
                         'the gap moves over a node\'s updates)')
    args = ap.parse_args(argv)
    counts = [int(c) for c in args.counts.split(',')]
    t0 = time.perf_counter()
    pool = _pool(max(counts) + args.after)
    print(f'{len(pool)} sequences, frames {min(map(len, pool))}..{max(map(len, pool))}; '
          f'price_limit {args.price_limit}, rounds {args.rounds}, time_limit {args.time_limit} s')
    print('| variant | demonstrations | time s | LP s | rounds | priced | lower | upper | gap | '
          'converged | peak RSS GB |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    new = dict(resume=True, price_limit=args.price_limit, time_limit=args.time_limit,
               details=True)
    have = 0
    for n in counts:
        if n <= args.old_max:
            t = time.perf_counter()
            out = fit_lp_job(pool[:n], OPTIONS, WINDOW, BOUND, args.rounds, details=True)
            _row('old (cold, all tasks every round)', n, time.perf_counter() - t, out)
        # Grow to n - 1 as a node would, then time the update that adds the n-th.
        while have < n - 1:
            have = min(n - 1, max(have + args.step, 1) if have else min(n - 1, 23))
            t = time.perf_counter()
            out = fit_lp_job(pool[:have], OPTIONS, WINDOW, BOUND, args.rounds, **new)
            _row('new, growth update', have, time.perf_counter() - t, out)
        t = time.perf_counter()
        out = fit_lp_job(pool[:n], OPTIONS, WINDOW, BOUND, args.rounds, **new)
        _row('**new: one demonstration joins**', n, time.perf_counter() - t, out)
        have = n
    for n in range(have + 1, have + 1 + args.after):
        t = time.perf_counter()
        out = fit_lp_job(pool[:n], OPTIONS, WINDOW, BOUND, args.rounds, **new)
        _row('new: one more joins', n, time.perf_counter() - t, out)
    print(f'\nsuite time {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
