"""MaxEnt baselines of the grid experiment: prints figures, asserts nothing (speed targets are not
tests).

    python benchmarks/bench_maxent.py [--tasks 100] [--iters 40] [--repeats 3] [--sizes 9 15]

For each grid size (the grid experiment's tasks, slip 0.7):
* our finite-horizon MaxEnt fit (``fit_maxent``, the experiment's settings) with the compiled
  soft backward pass against the numpy reference (``kernels='numpy'``, no compiled
  kernel), in the same run, repeats interleaved: median times, the ratio, and the largest
  difference of the fitted weights;
* the irl-maxent package's pass (``compute_expected_svf``, one task, w = 0.1) on 1 and on 2 BLAS
  threads, interleaved, and its split into the backward and the forward pass.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

from aioc_ros.baselines.maxent import _package_transitions, fit_maxent
from aioc_ros.tasks import gridworld


def _tasks(size: int, n: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    return gridworld.make_tasks(rng, n, theta, size=size, p_demonstrator=0.7, p_learner=0.7)


def _ours(tasks, iters: int, repeats: int) -> None:
    args = ([x.demonstrator for x in tasks], [x.features for x in tasks], [x.states for x in tasks])
    times = {'numba': [], 'numpy': []}
    weights = {}
    for _ in range(repeats):
        for kernels in times:
            t0 = time.perf_counter()
            res = fit_maxent(*args, l2=1e-3, step_size=0.5, max_iter=iters, kernels=kernels)
            times[kernels].append(time.perf_counter() - t0)
            weights[kernels] = res.weights
    new, old = statistics.median(times['numba']), statistics.median(times['numpy'])
    diff = float(np.max(np.abs(weights['numba'] - weights['numpy'])))
    print(f'  MaxEnt fit, {len(tasks)} tasks x {iters} steps: compiled {new:.2f} s, numpy '
          f'reference {old:.2f} s, ratio {old / new:.1f}x; max |w difference| {diff:.1e}')


def _package(task, repeats: int) -> None:
    from irl_maxent import maxent as M
    P = _package_transitions(task.demonstrator, task.target)
    p0 = np.zeros(task.demonstrator.n_states)
    p0[task.states[0]] = 1.0
    reward = -task.features.phi @ np.full(task.features.n_features, 0.1)
    times = {1: [], 2: []}
    split = []
    for _ in range(repeats):
        for n in times:
            with threadpool_limits(n, user_api='blas'):
                t0 = time.perf_counter()
                pa = M.local_action_probabilities(P, [task.target], reward)
                t1 = time.perf_counter()
                M.expected_svf_from_policy(P, p0, [task.target], pa, 1e-5)
                t2 = time.perf_counter()
            times[n].append(t2 - t0)
            if n == 1:
                split.append((t1 - t0, t2 - t1))
    b, f = (statistics.median(x) * 1e3 for x in zip(*split))
    print(f'  irl-maxent compute_expected_svf (one task): 1 BLAS thread '
          f'{statistics.median(times[1]) * 1e3:.1f} ms, 2 threads '
          f'{statistics.median(times[2]) * 1e3:.1f} ms; backward {b:.1f} ms, forward {f:.1f} ms '
          f'(1 thread)')


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--tasks', type=int, default=100)
    ap.add_argument('--iters', type=int, default=40)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--sizes', type=int, nargs='+', default=[9, 15])
    args = ap.parse_args(argv)
    for size in args.sizes:
        tasks = _tasks(size, args.tasks)
        print(f'N = {size} ({size * size} states, T = {tasks[0].horizon}):')
        _ours(tasks, args.iters, args.repeats)
        _package(tasks[0], max(args.repeats, 5))


if __name__ == '__main__':
    main()
