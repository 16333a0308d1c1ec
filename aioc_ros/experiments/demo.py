"""A short solver demo on grid navigation: fit w, then a certified equilibrium on new tasks.

    aioc-demo [--tasks 20] [--size 9] [--seed 0] [--learner-slip 0.7]

Fits the Lagrange weights on training tasks with the single-LP fit and with Algorithm 2,
then solves the game on held-out tasks and prints the game value, its certified bounds and
gap, iterations, time, and the learner's exact expected loss against the true demonstrator.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from aioc_ros.core import Demonstration, fit, fit_lp, predict
from aioc_ros.tasks import gridworld


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='aioc-demo', description=__doc__.split('\n')[0])
    ap.add_argument('--tasks', type=int, default=20, help='training tasks (and as many test tasks)')
    ap.add_argument('--size', type=int, default=9, help='grid size N (N x N cells)')
    ap.add_argument('--learner-match', type=float, default=0.7,
                    help="learner's matching probability p_m (the demonstrator's is 1.0)")
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    if args.tasks < 1 or args.size < 2 or not 0 < args.learner_match <= 1:
        ap.error('need --tasks >= 1, --size >= 2 and 0 < --learner-match <= 1')

    rng = np.random.default_rng(args.seed)
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    tasks = gridworld.make_tasks(rng, 2 * args.tasks, theta, size=args.size,
                                 p_demonstrator=1.0, p_learner=args.learner_match)
    train, test = tasks[: args.tasks], tasks[args.tasks:]
    demos = [Demonstration.from_states(t.demonstrator, t.learner, t.loss, t.features, t.states)
             for t in train]
    print(f'{args.size}x{args.size} grid, T={train[0].horizon}: deterministic demonstrator, '
          f'learner p_m={args.learner_match}, {len(train)} training tasks')
    lp = fit_lp(demos, bound=20.0)
    print(f'  single-LP fit : F={lp.objective:.5f} in {lp.fit_time:.2f} s ({lp.message})')
    sg = fit(demos, max_iter=150, step_size=0.5, l2=1e-3)
    print(f'  Algorithm 2   : F={sg.objective:.5f} in {sg.fit_time:.2f} s, {sg.iterations} steps '
          f'({sg.message})')
    print('  test task  value      lower      upper      gap       iters  time    loss vs true')
    losses = []
    for i, t in enumerate(test):
        start = time.perf_counter()
        res = predict(lp.weights, t.demonstrator, t.learner, t.loss, t.features)
        elapsed = time.perf_counter() - start
        loss = t.loss.expected(t.demonstrator_marginals, res.learner_marginals)
        losses.append(loss)
        if i < 8:
            print(f'  {i:9d}  {res.value:9.5f}  {res.lower:9.5f}  {res.upper:9.5f}  {res.gap:8.1e}'
                  f'  {res.iterations:5d}  {elapsed * 1e3:5.1f}ms  {loss:8.4f}')
    print(f'  mean expected loss over {len(test)} test tasks: {np.mean(losses):.4f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
