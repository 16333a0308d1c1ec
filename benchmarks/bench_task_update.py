"""A navigation learner's one-LP update as demonstrations accumulate, old vs new in the same
run.

    python benchmarks/bench_task_update.py [--counts 23,100,400] [--step 50] [--rounds 60]
        [--bound 1.0] [--obstacles 20] [--seed 1]

Prints figures, asserts nothing. Demonstrations: a navigation training bag
(``aioc-bags navigation``'s generator: 9x9, ``--obstacles`` learner-only obstacles, seed
``--seed``), read back as the node cuts it, built with the navigation task as the
:class:`~aioc_ros.online.task_learner.TaskLearner` builds them.

* old: the task learner's update before (``task_fit_job`` then): every demonstration built
  again, ``fit_lp`` warm-started from the previous update's support strategies, every task
  priced in every one of ``--rounds`` rounds (plain column generation, as then).
* new: ``task_fit_job`` as the learner calls it: a cold fit of the prefix (the learning
  schedule, aioc_ros/online/schedule.py), ``price_limit=NODE_PRICE_LIMIT``, certified.

Both grow the set as a node would (an update after every ``--step`` demonstrations, "growth"),
and at each count time the update that adds one demonstration; old and new alternate, so load
hits them alike. Columns as ``bench_online_update.py``.
"""
from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aioc_ros.core import fit_lp  # noqa: E402
from aioc_ros.online import update_process  # noqa: E402
from aioc_ros.online.update_process import task_fit_job  # noqa: E402


def _rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def _old_update(task, seqs, keys, bound, rounds, warm: dict):
    """A cold refit: every demonstration built again, warm-started from the last support."""
    demos = [task.demonstration(s) for s in seqs]
    res = fit_lp(demos, bound=bound, max_iter=rounds, warm_start=[warm.get(k) for k in keys],
                 stabilisation=None, smoothing=0.0)
    warm.clear()
    warm.update(zip(keys, res.strategies))
    h = res.history
    lower, upper = (float(b) for b in h['bounds'])
    return res.iterations, dict(lp_time=float(h['lp_time'].sum()), priced=int(h['priced'].sum()),
                                lower=lower, upper=upper, gap=float(res.gap),
                                converged=bool(res.converged))


def _new_update(task, seqs, keys, bound, rounds):
    out = task_fit_job(task, seqs, bound, rounds, 'bench', keys, resume=False,
                       price_limit=update_process.NODE_PRICE_LIMIT, details=True)
    return out[1], out[4]


def _row(label, n, wall, rounds, d):
    print(f'| {label} | {n} | {wall:.2f} | {d["lp_time"]:.2f} | {rounds} | {d["priced"]} | '
          f'{d["lower"]:.5f} | {d["upper"]:.5f} | {d["gap"]:.2e} | {d["converged"]} | '
          f'{_rss_gb():.2f} |', flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--counts', default='23,100,400')
    ap.add_argument('--step', type=int, default=50)
    ap.add_argument('--rounds', type=int, default=60, help="the task learner's lp_max_iter")
    ap.add_argument('--bound', type=float, default=1.0)
    ap.add_argument('--obstacles', type=int, default=20)
    ap.add_argument('--seed', type=int, default=1)
    args = ap.parse_args(argv)
    from aioc_ros.data import navigation_bags as nb
    counts = [int(c) for c in args.counts.split(',')]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        train, _ = nb.generate_navigation_bags(tmp, max(counts), args.obstacles, seed=args.seed)
        bag = nb.read_navigation_bag(train)
    task, pool = bag.task, list(bag.sequences)
    print(f'{len(pool)} navigation sequences ({task.size}x{task.size}, {args.obstacles} '
          f'obstacles), bound {args.bound}, rounds {args.rounds}, price_limit '
          f'{update_process.NODE_PRICE_LIMIT}; '
          f'setup {time.perf_counter() - t0:.0f} s')
    print('| variant | demonstrations | time s | LP s | rounds | priced | lower | upper | gap | '
          'converged | peak RSS GB |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    warm: dict = {}
    have = 0

    def both(n, label):
        seqs, keys = pool[:n], list(range(n))
        t = time.perf_counter()
        rounds, d = _old_update(task, seqs, keys, args.bound, args.rounds, warm)
        _row(f'old, {label}', n, time.perf_counter() - t, rounds, d)
        t = time.perf_counter()
        rounds, d = _new_update(task, seqs, keys, args.bound, args.rounds)
        _row(f'new, {label}', n, time.perf_counter() - t, rounds, d)

    for n in counts:
        while have < n - 1:
            have = min(n - 1, have + args.step) if have else min(n - 1, 23)
            both(have, 'growth update')
        both(n, '**one demonstration joins**')
        have = n
    print(f'\nsuite time {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
