"""Does the node's validation predict its test loss?  (Why a window choice can flip.)

For each operator model (the bundled bags and the simulated ``ball_watcher`` and
``anticipator``, 23 + 23 sequences, seed 0) and each candidate window K x forecast at one box
bound, this prints:

* the validation loss per fold (the node's folds, its simulated receding-horizon control) with
  the fits stopped at ``--val-rounds`` pricing rounds and at the final fit's ``lp_max_iter``;
* the test loss of that candidate fixed (w fitted on all 23 training sequences with
  ``lp_max_iter`` rounds, the same simulated control on the 23 test sequences);
* the rounds and LP objective of each fit (does the cap bind?);
* the Spearman/Pearson correlation of validation and test loss over the candidates, and a
  bootstrap over sequences of how often each candidate would win the validation.

Per-sequence losses go to ``--out`` (JSON) for further analysis.

    nice python benchmarks/selection_diagnostics.py [--operators bundled,ball_watcher,anticipator]
        [-p max_speed:=1 -p max_accel:=1]     # another learner body
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aioc_ros.data.bags import read_sequences  # noqa: E402
from aioc_ros.data.operators import get_operator  # noqa: E402
from aioc_ros.experiments.replay import learner_config  # noqa: E402
from aioc_ros.tasks.camera.forecast import fit_forecast, hold_forecast  # noqa: E402
from aioc_ros.online.planner import camera_planner  # noqa: E402
from aioc_ros.online.selection import _forecast_structure, executed_pan, folds  # noqa: E402
from aioc_ros.online.update_process import fit_lp_job  # noqa: E402
from aioc_ros.online.validation import aggregate  # noqa: E402


def operator_data(name: str):
    if name == 'bundled':
        return (read_sequences(ROOT / 'bags' / 'basketball_train'),
                read_sequences(ROOT / 'bags' / 'basketball_test'))
    seqs = get_operator(name).simulate(46, 0)
    return seqs[:23], seqs[23:]


def per_sequence(seqs, planner, w, K, forecast, control_rate):
    """(sum of squared pan error, frames) per sequence."""
    out = []
    for s in seqs:
        e = executed_pan(s, planner, w, K, forecast, control_rate) - s.pan_deg
        out.append((float(np.sum(e ** 2)), int(e.size)))
    return out


def diagnose(name: str, windows, bound: float, val_rounds, log=print, params=None) -> dict:
    config = learner_config(params or {})
    train, test = operator_data(name)
    H = config.horizon
    planner = camera_planner(config)
    splits = folds(len(train))
    games = [s.game_state for s in train]
    lags, advect, ridge = _forecast_structure(games, splits, H)
    fold_fc = [{'hold': hold_forecast(H),
                'ridge': fit_forecast([games[i] for i in a], H, ridge, lags, advect)}
               for a, _ in splits]
    final_fc = {'hold': hold_forecast(H), 'ridge': fit_forecast(games, H, ridge, lags, advect)}
    opts = config.learner_options()
    res = {'operator': name, 'bound': bound, 'ridge': ridge, 'splits': splits,
           'lp_max_iter': config.lp_max_iter, 'candidates': {}}
    for K in windows:
        t0 = time.perf_counter()
        fits = {}
        for rounds in sorted(set(val_rounds) | {config.lp_max_iter}):
            fits[rounds] = [fit_lp_job([train[j] for j in a], opts, K, bound, rounds)
                            for a, _ in splits]
        final = fit_lp_job(train, opts, K, bound, config.lp_max_iter)
        for f in ('hold', 'ridge'):
            c = {'fits': {r: [(int(x[1]), float(x[2])) for x in v] for r, v in fits.items()},
                 'final_fit': (int(final[1]), float(final[2]))}
            c['validation'] = {}
            for rounds, fl in fits.items():
                per = [None] * len(train)
                for i, (_, b) in enumerate(splits):
                    for j, v in zip(b, per_sequence([train[j] for j in b], planner, fl[i][0], K,
                                                    fold_fc[i][f], config.control_rate)):
                        per[j] = v
                c['validation'][rounds] = per
            c['test'] = per_sequence(test, planner, final[0], K, final_fc[f], config.control_rate)
            res['candidates'][f'K={K} {f}'] = c
            v = {r: sum(x[0] for x in p) / sum(x[1] for x in p) for r, p in c['validation'].items()}
            t = sum(x[0] for x in c['test']) / sum(x[1] for x in c['test'])
            log(f'[{name}] K={K:3d} {f:5s} validation ' +
                ' '.join(f'{r} rounds {l:7.2f}' for r, l in v.items()) +
                f' | test {t:7.2f} | rounds used ' +
                ' '.join(f'{r}:{[x[0] for x in fl]}' for r, fl in c['fits'].items()) +
                f' final {final[1]} | {time.perf_counter() - t0:.0f} s')
    return res


def _rank(x):
    return np.argsort(np.argsort(x)).astype(float)


def summarise(res: dict, n_boot: int = 2000, log=print) -> None:
    names = list(res['candidates'])
    splits = res['splits']
    for rounds in sorted({r for c in res['candidates'].values() for r in c['validation']}):
        V = np.array([[x[0] for x in res['candidates'][n]['validation'][rounds]] for n in names])
        F = np.array([[x[1] for x in res['candidates'][n]['validation'][rounds]] for n in names])
        T = np.array([[x[0] for x in res['candidates'][n]['test']] for n in names])
        TF = np.array([[x[1] for x in res['candidates'][n]['test']] for n in names])
        val = V.sum(1) / F.sum(1)
        geo = np.array([aggregate(V[i], F[i], 'geometric') for i in range(len(names))])
        tst = T.sum(1) / TF.sum(1)
        fold = np.array([[V[:, b].sum(1)[i] / F[:, b].sum(1)[i] for _, b in splits]
                         for i in range(len(names))])
        rng = np.random.default_rng(0)
        wins = np.zeros(len(names))
        twins = np.zeros(len(names))
        n, m = V.shape[1], T.shape[1]
        for _ in range(n_boot):
            idx = rng.integers(0, n, n)
            wins[np.argmin(V[:, idx].sum(1) / F[:, idx].sum(1))] += 1
            idx = rng.integers(0, m, m)
            twins[np.argmin(T[:, idx].sum(1) / TF[:, idx].sum(1))] += 1
        pear = float(np.corrcoef(val, tst)[0, 1])
        spear = float(np.corrcoef(_rank(val), _rank(tst))[0, 1])
        log(f'\n[{res["operator"]}] validation fits at {rounds} rounds (C={res["bound"]:g}, '
            f'forecast ridge {res["ridge"]:g}): Pearson {pear:.2f}, Spearman {spear:.2f} '
            f'(validation vs test over {len(names)} candidates)')
        log(f'  {"candidate":14s} {"per frame":>10s} {"folds (per frame)":>24s} {"val wins":>8s} '
            f'{"geometric":>9s} {"test":>7s} {"test wins":>9s}')
        for i, nm in enumerate(names):
            log(f'  {nm:14s} {val[i]:10.2f} {" ".join(f"{x:7.2f}" for x in fold[i]):>24s} '
                f'{wins[i] / n_boot:8.2f} {geo[i]:9.2f} {tst[i]:7.2f} {twins[i] / n_boot:9.2f}')
        spear_geo = float(np.corrcoef(_rank(geo), _rank(tst))[0, 1])
        log(f'  chosen per frame: {names[int(np.argmin(val))]} (test '
            f'{tst[int(np.argmin(val))]:.2f}); chosen by the geometric mean: '
            f'{names[int(np.argmin(geo))]} (test {tst[int(np.argmin(geo))]:.2f}, Spearman '
            f'{spear_geo:.2f}); best on test: {names[int(np.argmin(tst))]} ({tst.min():.2f})')


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--operators', default='bundled,ball_watcher,anticipator')
    p.add_argument('--windows', default='1,10,30,60,120')
    p.add_argument('--bound', type=float, default=10.0)
    p.add_argument('--val-rounds', default='30', help='pricing rounds of the validation fits '
                   '(the final fit\'s lp_max_iter is always added)')
    p.add_argument('--out', type=Path, default=ROOT / 'results' / 'selection_diagnostics')
    p.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='a learner parameter, as the main job takes it (e.g. the body: '
                   '-p max_speed:=1 -p max_accel:=1); the JSON is then NAME-PARAMS.json')
    p.add_argument('--summarise-only', action='store_true',
                   help='print the summary of the JSON files in --out (no fits)')
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    params = dict(item.split(':=', 1) for item in a.param)
    tag = ''.join(f'-{k}={v}' for k, v in sorted(params.items()))
    if a.summarise_only:        # from the JSON of an earlier run
        for name in a.operators.split(','):
            res = json.loads((a.out / f'{name}{tag}.json').read_text())
            for c in res['candidates'].values():
                c['validation'] = {int(k): v for k, v in c['validation'].items()}
            summarise(res)
        return 0
    for name in a.operators.split(','):
        res = diagnose(name, [int(k) for k in a.windows.split(',')], a.bound,
                       [int(r) for r in a.val_rounds.split(',')], params=params)
        res['params'] = params
        (a.out / f'{name}{tag}.json').write_text(json.dumps(res))
        summarise(res)
    return 0


if __name__ == '__main__':
    sys.exit(main())
