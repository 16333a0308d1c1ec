"""The node's one-LP update as demonstrations accumulate.

    python benchmarks/bench_online_update.py [--counts 23,100,400] [--price-limit 32]
        [--rounds 60] [--stabilised 1]

Prints figures, asserts nothing. Demonstrations: the 23 bundled training bags, then simulated
sequences (``simulate_dataset(seed=3)``, the bundled operator), as the node builds them
(60-frame causal mean of X, Adv_SL, the node's default learner camera); one-LP bound 10.
At each count, the update as the node makes it (``online.learner``'s ``_update_lp``): a cold
``fit_lp_job(..., stabilised=True, price_limit=NODE_PRICE_LIMIT)`` of ``--rounds`` rounds
(``LearnerConfig.lp_max_iter``), then one pricing of every demonstration for the
certificate. Prints seconds, LP seconds, rounds, best-response pairs priced, the certified
bounds (``lower`` <= min F <= F(w) <= ``upper``), the gap upper - lower and its ratio to
max(1, |F|), and the process's peak memory.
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
          f'{d["lower"]:.5f} | {d["upper"]:.5f} | {d["gap"]:.2e} | '
          f'{d["gap"] / max(1.0, abs(d["upper"])):.2e} | {d["converged"]} | '
          f'{_rss_gb():.2f} |', flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--counts', default='23,100,400')
    ap.add_argument('--price-limit', type=int, default=update_process.NODE_PRICE_LIMIT)
    ap.add_argument('--rounds', type=int, default=60, help="the node's lp_max_iter")
    ap.add_argument('--stabilised', type=int, default=1,
                    help="fit_lp_job's stabilised= (the node passes True)")
    args = ap.parse_args(argv)
    counts = [int(c) for c in args.counts.split(',')]
    t0 = time.perf_counter()
    pool = _pool(max(counts))
    print(f'{len(pool)} sequences, frames {min(map(len, pool))}..{max(map(len, pool))}; '
          f'price_limit {args.price_limit}, rounds {args.rounds}')
    print('| variant | demonstrations | time s | LP s | rounds | priced | lower | upper | gap | '
          'gap / max(1, |upper|) | converged | peak RSS GB |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for n in counts:
        t = time.perf_counter()
        out = fit_lp_job(pool[:n], OPTIONS, WINDOW, BOUND, args.rounds,
                         stabilised=bool(args.stabilised), price_limit=args.price_limit,
                         details=True)
        _row('node update (cold)', n, time.perf_counter() - t, out)
    print(f'\nsuite time {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
