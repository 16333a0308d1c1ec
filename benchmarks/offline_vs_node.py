"""Offline Adv_SL (``aioc-camera``) against the learner node's maths on the same data.

Two questions, one run (the bundled bags, or an operator model's simulated 23 + 23 sequences):

1. **The choice.** ``aioc-camera``'s validation of Adv_SL (its default protocol: three blocks,
   geometric rule, one axis at a time) on two grids: the node's (``LearnerConfig``
   ``selection_windows`` and ``selection_bounds``, ``aioc-camera``'s default) and the grid
   ``--old-grid`` names; the chosen window and box, every candidate's validation loss, and the
   test loss of the choice.
2. **The execution.** One w (the one-LP fit of the training sequences at the node's chosen
   window and box, or ``--window``/``--bound``), executed on the test sequences five ways:
   the offline protocol's expected loss under the marginals of one game over the whole
   sequence (the true X throughout; what ``aioc-camera`` reports), the loss of the expected
   pan of those marginals, the open-loop mode rollout of that policy, and the node's
   receding horizon (H frames, a plan every frame_rate / control_rate frames from where the
   camera is, its mode path) with the true future X and with the forecast the node's
   selection chooses (``replay --offline``'s control).

Test-bag figures: a diagnosis, not a way to choose anything.

    nice python benchmarks/offline_vs_node.py [bundled|OPERATOR] [--old-grid 1,15,60:3,10,30]
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'benchmarks'))

from aioc_ros.core import fit_lp, predict  # noqa: E402
from aioc_ros.experiments import camera as exp  # noqa: E402
from aioc_ros.experiments.replay import learner_config  # noqa: E402
from aioc_ros.tasks.camera.forecast import fit_forecast  # noqa: E402
from aioc_ros.online.planner import camera_planner  # noqa: E402
from aioc_ros.online.selection import _forecast_structure, executed_pan, folds  # noqa: E402
from aioc_ros.tasks import camera  # noqa: E402
from selection_diagnostics import operator_data  # noqa: E402
from selection_forecast import true_future_pan  # noqa: E402


def _grid(text: str) -> tuple:
    windows, bounds = text.split(':')
    return (tuple(int(x) for x in windows.split(',')),
            tuple(float(x) for x in bounds.split(',')))


def mode_rollout(policy: np.ndarray, learner, start: int) -> np.ndarray:
    """The open-loop mode path (T,) of a Markov policy (T, S, A): the most likely action and
    its most likely successor at every step."""
    likely = np.argmax(learner.probabilities, axis=-1)
    states = np.empty(policy.shape[0], dtype=np.intp)
    s = states[0] = int(start)
    for t in range(policy.shape[0] - 1):
        a = int(np.argmax(policy[t, s]))
        s = states[t + 1] = int(learner.successors[a, s, likely[a, s]])
    return states


def per_frame(pans, test) -> float:
    return float(np.mean(np.concatenate([p - s.pan_deg for p, s in zip(pans, test)]) ** 2))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('operator', nargs='?', default='bundled')
    p.add_argument('--old-grid', default='1,15,60:3,10,30',
                   help='a second grid WINDOWS:BOUNDS to validate on (empty: none)')
    p.add_argument('--window', type=int, default=None, help='part 2 at this window '
                   '(default: the choice on the node\'s grid)')
    p.add_argument('--bound', type=float, default=None)
    a = p.parse_args(argv)
    train, test = operator_data(a.operator)
    config = learner_config({})
    base = exp.ExperimentConfig(progress=False)
    emb = exp.get_embodiment('same', base)
    grids = {'node grid': (tuple(config.selection_windows), tuple(config.selection_bounds))}
    if a.old_grid:
        grids['grid ' + a.old_grid] = _grid(a.old_grid)
    chosen = None
    for name, (windows, bounds) in grids.items():
        cfg = replace(base, windows=windows, adv_bounds=bounds)
        t0 = time.process_time()
        sel = exp.select_params('Adv_SL', train, emb, cfg)
        params = {**exp.default_params('Adv_SL', cfg), **sel.chosen}
        r, _ = exp.run_method('Adv_SL', train, test, emb, params, cfg)
        n = sum(x.size for x in r.squared)
        print(f'[{a.operator}] Adv_SL on the {name} (windows {windows}, boxes {bounds}): chose '
              f'window {sel.chosen["window"]}, box {sel.chosen["bound"]:g} (validation '
              f'{sel.loss:.2f}); test {sum(float(np.sum(x)) for x in r.squared) / n:.2f} '
              f'deg^2; {time.process_time() - t0:.0f} s CPU', flush=True)
        for c, loss in zip(sel.candidates, sel.losses):
            print(f'    window {c["window"]:4d}, box {c["bound"]:4g}: validation {loss:.2f}')
        chosen = chosen or sel.chosen
    window = a.window or int(chosen['window'])
    bound = a.bound or float(chosen['bound'])

    # Part 2: one w, five executions.
    tr, te = exp.prepare(train, emb, window), exp.prepare(test, emb, window)
    res = fit_lp(exp._demos(tr, emb.options, True, None), bound=bound, tol=base.solve_tol,
                 max_iter=base.adv_iter)
    w = res.weights
    expected, mean_pans, mode_pans = [], [], []
    for d, s in zip(exp._demos(te, emb.options, True, None), test):
        g = predict(w, d.demonstrator, d.learner, d.loss, d.features, tol=base.solve_tol)
        expected.append(camera.expected_losses(g.learner_marginals, s.pan_deg)[0])
        mean_pans.append(camera.expected_pan(g.learner_marginals))
        start = int(camera.sequence_states(s.pan_deg)[0])
        mode_pans.append(camera.state_pan_deg(mode_rollout(g.learner_policy, d.learner, start)))
    planner = camera_planner(config)
    true_pans = [true_future_pan(s, planner, w, window, config) for s in test]
    games = [s.game_state for s in train]
    lags, advect, ridge = _forecast_structure(games, folds(len(games)), config.horizon)
    forecast = fit_forecast(games, config.horizon, ridge, lags, advect)
    node_pans = [executed_pan(s, planner, w, window, forecast, config.control_rate)
                 for s in test]
    H, every = config.horizon, int(round(config.frame_rate / config.control_rate))
    print(f'[{a.operator}] one w (window {window}, box {bound:g}, {res.iterations} rounds, '
          f'{res.message}) on {sum(len(s) for s in test)} test frames, deg^2 per frame:')
    rows = [('expected loss under one game over the whole sequence (aioc-camera)',
             float(np.sum(np.concatenate(expected))) / sum(len(s) for s in test)),
            ('the expected pan of those marginals', per_frame(mean_pans, test)),
            ('their open-loop mode rollout', per_frame(mode_pans, test)),
            (f'receding horizon H={H}, a plan every {every} frames, true future X',
             per_frame(true_pans, test)),
            ('the same with the chosen forecast (the node, replay --offline)',
             per_frame(node_pans, test))]
    for label, value in rows:
        print(f'    {label:72s} {value:6.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
