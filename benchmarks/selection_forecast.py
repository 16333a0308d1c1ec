"""Where the node loses to LS_C: its forecast of X over the horizon.

For one operator model (23 + 23 sequences, seed 0; ``bundled``: the bundled bags) and one fixed
window K and box C, w is fitted once on the 23 training sequences (``lp_max_iter`` rounds) and
the node's simulated receding-horizon control (``selection.executed_pan``, as ``replay
--offline``) runs on the 23 test sequences with each forecast of X over the horizon:

* ``hold`` -- the latest X held;
* ``true`` -- the true future X of the test sequence (an oracle: what no forecast can beat);
* ``L:A:R`` -- the ridge forecast with lags up to L frames, advection over A frames (0: none)
  and penalty R (``forecast.fit_forecast``), fitted on the training sequences;
* ``chosen`` -- the structure and penalty the node's selection chooses on the training folds.

Prints, per forecast, its mean squared error of X on the test sequences and the test loss
(deg^2 per frame). Test-bag figures: a diagnosis, not a way to choose anything.

    nice python benchmarks/selection_forecast.py anticipator --window 1 --bound 10 \\
        hold true 16:0:0.001 32:0:0.001 32:32:0.001 64:64:0.1 chosen
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aioc_ros.experiments.replay import learner_config  # noqa: E402
from aioc_ros.tasks.camera.forecast import LAG_SETS, fit_forecast, forecast_error, hold_forecast  # noqa: E402,E501
from aioc_ros.online.planner import camera_planner  # noqa: E402
from aioc_ros.online.selection import _forecast_structure, executed_pan, folds  # noqa: E402
from aioc_ros.online.update_process import fit_lp_job  # noqa: E402
from aioc_ros.tasks import camera  # noqa: E402

sys.path.insert(0, str(ROOT / 'benchmarks'))
from selection_diagnostics import operator_data  # noqa: E402


def true_future_pan(seq, planner, w, window: int, c) -> np.ndarray:
    """executed_pan with the sequence's true X over every horizon (clamped at its end); ``c``:
    the LearnerConfig the planner was made from."""
    H = c.horizon
    every = max(1, int(round(c.frame_rate / c.control_rate)))
    T = len(seq)
    X = seq.game_state
    out = np.full(T, float(np.clip(np.rint(seq.pan_deg[0]), -30, 30)))
    state = int(camera.state_index(np.clip(seq.pan_deg[0], c.pan_min, c.pan_max), 0))
    plan, made = None, 0
    for j in range(0, T, every):
        if plan is not None:
            state = int(plan.states[min(j - made, H - 1)])
        future = X[np.minimum(np.arange(j, j + H), T - 1)]
        ahead = camera.forecast_window_mean(X[max(0, j + 1 - window):j + 1], window, H, future)
        plan = planner.plan(None, state, w, ahead, j / c.frame_rate)
        made = j
        pan = plan.output.positions[:, 0]
        out[j + 1:] = pan[np.minimum(np.arange(j + 1, T) - made, H - 1)]
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('operator')
    p.add_argument('forecasts', nargs='+')
    p.add_argument('--window', type=int, default=1)
    p.add_argument('--bound', type=float, default=10.0)
    a = p.parse_args(argv)
    config = learner_config({})
    H = config.horizon
    train, test = operator_data(a.operator)
    games, test_games = [s.game_state for s in train], [s.game_state for s in test]
    planner = camera_planner(config)
    t0 = time.perf_counter()
    w = fit_lp_job(train, config.learner_options(), a.window, a.bound, config.lp_max_iter)[0]
    print(f'[{a.operator}] K={a.window} C={a.bound:g}: w fitted in '
          f'{time.perf_counter() - t0:.0f} s', flush=True)
    for spec in a.forecasts:
        if spec == 'true':
            pans = [true_future_pan(s, planner, w, a.window, config) for s in test]
            mse = 0.0
        else:
            if spec == 'hold':
                model = hold_forecast(H)
            elif spec == 'chosen':
                lags, adv, r = _forecast_structure(games, folds(len(games)), H)
                model = fit_forecast(games, H, r, lags, adv)
            else:
                longest, adv, r = spec.split(':')
                lags = next(ls for ls in LAG_SETS if max(ls) == int(longest))
                model = fit_forecast(games, H, float(r), lags, int(adv))
            pans = [executed_pan(s, planner, w, a.window, model, config.control_rate)
                    for s in test]
            mse = forecast_error(model, test_games)
        loss = float(np.mean(np.concatenate([q - s.pan_deg for q, s in zip(pans, test)]) ** 2))
        desc = spec if spec in ('hold', 'true') or spec != 'chosen' else (
            f'chosen ({max(model.lags)}:{model.advect}:{model.ridge:g})')
        print(f'[{a.operator}] forecast {desc:22s} X error {mse:.6f}  test {loss:6.2f} deg^2',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
