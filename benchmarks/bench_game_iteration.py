"""Fixed and per-iteration cost of solve_game on the 9x9 grid suite.

    python benchmarks/bench_game_iteration.py [--code DIR] [--size 9] [--reps 20]

The ten 9x9 games of ``bench_speed.py --sections grid`` solved with ``max_iter`` 1, 2 and
unlimited, each ``--reps`` times, by every loop the imported code has (``loop='compiled'``
and ``'python'``; older code: its only loop). Prints the median solve time per setting; the
difference between ``max_iter`` 2 and 1 is one iteration, the time at 1 minus that the fixed
cost (validation, seeds, result). ``--size N``: ten other games on an N x N grid (same
settings). Responses on one thread (as ``threads='auto'`` below 31x31). With ``--code DIR`` another checkout is measured (e.g.
``git archive REV | tar -x -C DIR``). Prints figures, asserts nothing.
"""
import argparse
import inspect
import statistics
import sys
import time
from pathlib import Path

ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
ap.add_argument('--code', default=None)
ap.add_argument('--size', type=int, default=9)
ap.add_argument('--reps', type=int, default=20)
args = ap.parse_args()
sys.path.insert(0, str(Path(args.code).resolve() if args.code
                       else Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import aioc_ros  # noqa: E402
from aioc_ros.core import solve_game  # noqa: E402
from aioc_ros.tasks import gridworld  # noqa: E402

rng = np.random.default_rng(11)              # the games of bench_speed.py's grid section
theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
tasks = gridworld.make_tasks(rng, 10, theta, size=9, p_demonstrator=0.7, p_learner=0.7)
games = [((t.demonstrator, t.learner, t.loss, t.features), rng.normal(size=t.features.n_features))
         for t in tasks]
if args.size != 9:
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    tasks = gridworld.make_tasks(rng, 10, theta, size=args.size, p_demonstrator=0.7,
                                 p_learner=0.7)
    games = [((t.demonstrator, t.learner, t.loss, t.features),
              rng.normal(size=t.features.n_features)) for t in tasks]
loops = (['compiled', 'python'] if 'loop' in inspect.signature(solve_game).parameters
         else [None])
print(f'code: {Path(aioc_ros.__file__).parent.parent}, {args.size}x{args.size} grid, '
      f'{len(games)} games x {args.reps}')
for loop in loops:
    kw = {} if loop is None else {'loop': loop}
    if 'threads' in inspect.signature(solve_game).parameters:
        kw['threads'] = 1                # both loops on one thread at any size (31x31: 2)
    for g, w in games:
        solve_game(*g, w, **kw)                  # loads the kernels
    cells = {}
    for max_iter in (1, 2, 1000):
        times, its = [], []
        for _ in range(args.reps):
            for g, w in games:
                t = time.perf_counter()
                res = solve_game(*g, w, max_iter=max_iter, **kw)
                times.append(time.perf_counter() - t)
                its.append(res.iterations)
        cells[max_iter] = (statistics.median(times), statistics.mean(its))
    one, two = cells[1][0], cells[2][0]
    print(f'  loop {loop or "(only)"}: median us at max_iter 1 / 2 / unlimited: '
          f'{1e6 * one:.0f} / {1e6 * two:.0f} / {1e6 * cells[1000][0]:.0f} '
          f'(mean {cells[1000][1]:.1f} iterations); one iteration {1e6 * (two - one):.0f} us, '
          f'fixed {1e6 * (2 * one - two):.0f} us', flush=True)
