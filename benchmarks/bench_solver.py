"""Solver benchmark: prints figures, asserts nothing (speed targets are not tests).

    python benchmarks/bench_solver.py [--repeats 15] [--fit-demos 100]

Measures, on this machine:
* the median equilibrium time, iterations and certified gap of a 9x9 grid game (16 moves,
  so T = 17 states in time, 4 actions, slip 0.7, the grid experiment's features and loss, at the
  weights Algorithm 2 learns there);
* the same for the 305-state, 5-action camera process over T = 376 frames with the camera's
  product features and factored squared loss, with weights from a short fit (so the game is
  the one Algorithm 2 meets, not a trivial one);
* one full Algorithm 2 fit (`fit`) and one single-LP fit (`fit_lp`) on 100 grid demonstrations,
  with the grid experiment's settings.
Targets: 9x9 under 10 ms median; 305-state T = 376 under 200 ms median.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from aioc_ros.core import Demonstration, fit, fit_lp, solve_game
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.tasks import camera, gridworld


def _grid_tasks(n: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    return gridworld.make_tasks(rng, n, theta, size=9, p_demonstrator=0.7, p_learner=0.7)


def _time_solves(games, weights, repeats: int):
    times, iters, gaps = [], [], []
    for r in range(repeats):
        d, l, loss, feats = games[r % len(games)]
        res = solve_game(d, l, loss, feats, weights, tol=1e-6)
        times.append(res.solve_time)
        iters.append(res.iterations)
        gaps.append(res.gap / max(1.0, abs(res.value)))
    return times, iters, gaps


def _report(name: str, times, iters, gaps, target_ms: float) -> None:
    med = statistics.median(times) * 1e3
    print(f'{name}: median {med:.1f} ms (min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f}), '
          f'median iterations {statistics.median(iters):.0f}, max relative gap {max(gaps):.1e}; '
          f'target < {target_ms:g} ms: {"met" if med < target_ms else "NOT met"}')


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeats', type=int, default=15)
    ap.add_argument('--fit-demos', type=int, default=100)
    args = ap.parse_args(argv)

    tasks = _grid_tasks(max(args.fit_demos, args.repeats))
    demos = [Demonstration.from_states(t.demonstrator, t.learner, t.loss, t.features, t.states)
             for t in tasks[: args.fit_demos]]
    # The grid experiment's settings (aioc_ros/experiments/grid.py): Algorithm 2 with 30
    # AdaGrad steps of 0.5 (early stopping regularises), the single-LP fit with |w| <= 1.
    sg = fit(demos, max_iter=30, step_size=0.5)
    print(f'Algorithm 2 fit on {len(demos)} grid demonstrations (30 steps): {sg.fit_time:.2f} s, '
          f'F = {sg.objective:.6f}, {sg.fit_time / len(demos) * 1e3:.0f} ms per demonstration')
    lp = fit_lp(demos, bound=1.0)
    print(f'single-LP fit on {len(demos)} grid demonstrations (|w| <= 1): {lp.fit_time:.2f} s, '
          f'{lp.iterations} rounds, F = {lp.objective:.6f} ({lp.message}); '
          f'|w_fit - w_lp|_inf = {np.abs(sg.weights - lp.weights).max():.3g}')
    grid_games = [(t.demonstrator, t.learner, t.loss, t.features) for t in tasks]
    solve_game(*grid_games[0], sg.weights)                 # first call pays imports and caches
    _report('9x9 grid, T=17 (16 moves), 4 actions', *_time_solves(grid_games, sg.weights, args.repeats), 10)

    seqs = simulate_dataset(n_sequences=4, seed=0)
    games, cam_demos = [], []
    for s in seqs:
        T = 376
        s = type(s)(s.game_state[:T], s.pan_deg[:T], s.rate_hz, s.name)
        dm = camera.demonstration_from_sequence(s, with_start=True)
        cam_demos.append(dm)
        games.append((dm.demonstrator, dm.learner, dm.loss, dm.features))
    w = fit(cam_demos, max_iter=10, step_size=0.5).weights
    solve_game(*games[0], w)
    print(f'camera games: S={games[0][0].n_states}, A={games[0][0].n_actions}, '
          f'T={games[0][0].horizon}, {games[0][2].matrix.shape[0]} pan groups in the loss')
    _report('305 states, T=376, 5 actions', *_time_solves(games, w, args.repeats), 200)


if __name__ == '__main__':
    main()
