"""Figure 4 of the paper (grid navigation), reproduced against MMP and other peers.

    aioc-grid [--quick] [--out results/grid] [--seeds 1] [--jobs 2] [--backend joblib|dask]

Six sweeps, each varying one setting from the base (9 x 9 grid, cost noise epsilon = 1,
matching probability p_m = 0.7 for demonstrator and learner, 100 training and 100 test tasks):

1. ``p_match``    p_m of both demonstrator and learner, 0.9 .. 0.5
2. ``epsilon``    cost noise 0 .. 4
3. ``size``       N = 5 .. 15
4. ``n_tasks``    number of training (and as many test) tasks
5. ``learner_p``  embodiment (a): demonstrator p_m = 1, learner p_m 0.9 .. 0.5
6. ``obstacles``  embodiment (b): 20 .. 60 cells only the learner cannot enter (p_m = 1 for both)

One *run* is (sweep, value, seed): draw theta, the training and test tasks, fit every method
on the training demonstrations (under the demonstrator's dynamics), execute each under the
learner's dynamics on every test task and record the exact expected loss
``sum_t md_true[t] . L ml[t]`` from state marginals. Runs are independent and go through
:mod:`aioc_ros.experiments.parallel` (joblib by default, dask on request).

Outputs (in ``--out``): ``runs.csv`` (one row per run and method: mean loss, 95% CI over
test tasks, fit and predict times, iterations), ``test_losses.csv`` (every test task's loss),
``grid.png`` (the six panels, mean with 95% confidence bands pooled over test tasks and seeds),
``grid.md`` (the table) and ``config.json``.

Methods: ``Adv`` (the core's Algorithm 2 fit, then the equilibrium learner policy per test task),
``Adv-LP`` (the core's single-LP fit), ``MMP``,
``MaxEnt`` (ours, finite-horizon causal, soft policy), ``MaxEnt-pkg`` (PyPI irl-maxent),
``BC``; references ``Oracle`` (the learner's best response to the true demonstrator marginals:
a lower bound for any method) and ``TrueCost`` (planning the true cost under the learner's
dynamics).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from typing import Optional, Sequence

import numpy as np

SWEEPS = ('p_match', 'epsilon', 'size', 'n_tasks', 'learner_p', 'obstacles')
METHODS = ('Adv', 'Adv-LP', 'MMP', 'MaxEnt', 'MaxEnt-pkg', 'BC')
REFERENCES = ('Oracle', 'TrueCost')
SWEEP_LABELS = {
    'p_match': 'matching probability p_m (both)',
    'epsilon': 'cost noise epsilon',
    'size': 'grid size N',
    'n_tasks': 'training (= test) tasks',
    'learner_p': 'learner p_m (demonstrator p_m = 1)',
    'obstacles': 'learner-only obstacles',
}


@dataclass
class Settings:
    """Everything a run needs; sweeps override one field (or two, for the embodiments)."""

    size: int = 9
    epsilon: float = 1.0
    p_demonstrator: float = 0.7
    p_learner: float = 0.7
    n_obstacles: int = 0
    n_train: int = 100
    n_test: int = 100
    # Method settings (tuned once on the base setting; see docs/grid.md).
    adv_l2: float = 0.0
    adv_step: float = 0.5
    adv_iter: int = 30
    adv_lp_bound: float = 1.0
    mmp_l2: float = 1e-1
    mmp_step: float = 0.5
    mmp_iter: int = 100
    maxent_l2: float = 1e-3
    maxent_step: float = 0.5
    maxent_iter: int = 40
    pkg_lr: float = 0.5
    pkg_iter: int = 20
    solve_tol: float = 1e-6
    methods: tuple = METHODS


def sweep_values(quick: bool) -> dict:
    if quick:
        return {'p_match': [0.9, 0.5], 'epsilon': [0.0, 2.0], 'size': [5, 7],
                'n_tasks': [5, 10], 'learner_p': [0.9, 0.5], 'obstacles': [5, 10]}
    return {'p_match': [0.9, 0.8, 0.7, 0.6, 0.5], 'epsilon': [0.0, 0.5, 1.0, 2.0, 4.0],
            'size': [5, 7, 9, 11, 13, 15], 'n_tasks': [10, 25, 50, 100, 200],
            'learner_p': [0.9, 0.8, 0.7, 0.6, 0.5], 'obstacles': [20, 30, 40, 50, 60]}


def base_settings(quick: bool) -> Settings:
    if quick:
        return Settings(size=5, n_train=10, n_test=10, adv_iter=10, mmp_iter=30, maxent_iter=15,
                        pkg_iter=8)
    return Settings()


def settings_for(base: Settings, sweep: str, value) -> Settings:
    """The settings of one sweep point."""
    if sweep == 'p_match':
        return replace(base, p_demonstrator=float(value), p_learner=float(value))
    if sweep == 'epsilon':
        return replace(base, epsilon=float(value))
    if sweep == 'size':
        return replace(base, size=int(value))
    if sweep == 'n_tasks':
        return replace(base, n_train=int(value), n_test=int(value))
    if sweep == 'learner_p':
        return replace(base, p_demonstrator=1.0, p_learner=float(value))
    if sweep == 'obstacles':
        return replace(base, p_demonstrator=1.0, p_learner=1.0, n_obstacles=int(value))
    raise ValueError(f'sweep: expected one of {SWEEPS}, got {sweep!r}')


def _ci95(x: np.ndarray) -> float:
    return float(1.96 * np.std(x, ddof=1) / np.sqrt(x.size)) if x.size > 1 else float('nan')


def point_cost(settings: dict) -> float:
    """Relative cost of one run, for the dispatch order: tasks x states x horizon.

    Every method's passes are O(S T) per task and pass, the package's dense ones more, which only
    widens the gap between grid sizes: this puts N = 15, 13, 200 tasks and N = 11 first, as
    measured. It ignores the slip (at p_m = 0.5 the package's forward pass needs more sweeps and
    the point costs nearly 2x a base one); with 31 points on 2 workers that costs under 1%."""
    size = int(settings['size'])
    return float((settings['n_train'] + settings['n_test']) * size * size * (2 * size - 1))


def dispatch_order(jobs: Sequence[dict]) -> np.ndarray:
    """Job indices, most expensive first (longest-processing-time order): on a few workers the
    run then does not end with one worker busy on a big grid and the others idle. Each run seeds
    itself, so results do not depend on the order."""
    cost = np.array([point_cost(j['settings']) for j in jobs])
    return np.argsort(-cost, kind='stable')


def run_point(sweep: str, value, seed: int, settings: dict) -> dict:
    """One run: tasks, every method's fit and test losses. Returns plain data (picklable)."""
    from ..baselines.bc import bc_policy, fit_bc
    from ..baselines.maxent import (fit_maxent, fit_maxent_package, maxent_package_policy,
                                    maxent_policy)
    from ..baselines.mmp import fit_mmp, mmp_policy
    from ..core import Demonstration, fit, fit_lp, predict
    from ..tasks.gridworld import make_tasks, relative_keys

    st = Settings(**settings)
    ss = np.random.SeedSequence([int(seed), SWEEPS.index(sweep), int(round(float(value) * 1000))])
    rng = np.random.default_rng(ss)
    theta = rng.uniform(0.0, 1.0, 7)
    tasks = make_tasks(rng, st.n_train + st.n_test, theta, size=st.size,
                       p_demonstrator=st.p_demonstrator, p_learner=st.p_learner,
                       epsilon=st.epsilon, n_obstacles=st.n_obstacles)
    train, test = tasks[: st.n_train], tasks[st.n_train:]
    T, S = train[0].horizon, st.size * st.size
    procs = [x.demonstrator for x in train]
    feats = [x.features for x in train]
    states = [x.states for x in train]

    def expected(x, ml):
        return x.loss.expected(x.demonstrator_marginals, ml)

    results = {}

    def record(name, fit_time, losses, predict_time, **info):
        results[name] = dict(losses=np.asarray(losses, float), fit_time=fit_time,
                             predict_time=predict_time, **info)

    # References: what the best possible learner and the true-cost planner achieve.
    t0 = time.perf_counter()
    record('Oracle', 0.0, [expected(x, x.learner.marginals(x.learner.best_response(
        x.loss.learner_cost(x.demonstrator_marginals), maximize=False).policy)) for x in test],
        time.perf_counter() - t0)
    t0 = time.perf_counter()
    record('TrueCost', 0.0, [expected(x, x.learner.marginals(x.learner.best_response(
        np.broadcast_to(x.cost, (T, S)), maximize=False).policy)) for x in test],
        time.perf_counter() - t0)

    methods = set(st.methods)
    demos = None
    if 'Adv' in methods or 'Adv-LP' in methods:
        demos = [Demonstration.from_states(x.demonstrator, x.learner, x.loss, x.features,
                                           x.states) for x in train]

    def adv_losses(w):
        t0 = time.perf_counter()
        out = [expected(x, predict(w, x.demonstrator, x.learner, x.loss, x.features,
                                   tol=st.solve_tol).learner_marginals) for x in test]
        return out, time.perf_counter() - t0

    if 'Adv' in methods:
        res = fit(demos, l2=st.adv_l2, step_size=st.adv_step, max_iter=st.adv_iter,
                  solve_tol=st.solve_tol)
        losses, pt = adv_losses(res.weights)
        record('Adv', res.fit_time, losses, pt, iterations=res.iterations,
               objective=res.objective, message=res.message, weights=res.weights.tolist())
    if 'Adv-LP' in methods:
        res = fit_lp(demos, bound=st.adv_lp_bound)
        losses, pt = adv_losses(res.weights)
        record('Adv-LP', res.fit_time, losses, pt, iterations=res.iterations,
               objective=res.objective, message=res.message, weights=res.weights.tolist())
    if 'MMP' in methods:
        res = fit_mmp(procs, feats, states, train[0].loss, l2=st.mmp_l2, step_size=st.mmp_step,
                      max_iter=st.mmp_iter)
        t0 = time.perf_counter()
        losses = [expected(x, x.learner.marginals(mmp_policy(res.weights, x.learner,
                                                             x.features).policy)) for x in test]
        record('MMP', res.fit_time, losses, time.perf_counter() - t0, iterations=res.iterations,
               objective=res.objective, message=res.message, weights=res.weights.tolist())
    if 'MaxEnt' in methods:
        res = fit_maxent(procs, feats, states, l2=st.maxent_l2, step_size=st.maxent_step,
                         max_iter=st.maxent_iter)
        t0 = time.perf_counter()
        losses = [expected(x, x.learner.marginals(maxent_policy(res.weights, x.learner,
                                                                x.features).policy)) for x in test]
        record('MaxEnt', res.fit_time, losses, time.perf_counter() - t0,
               iterations=res.iterations, objective=res.objective, message=res.message,
               weights=res.weights.tolist())
    if 'MaxEnt-pkg' in methods:
        res = fit_maxent_package(procs, feats, states, [x.target for x in train], lr0=st.pkg_lr,
                                 max_iter=st.pkg_iter)
        t0 = time.perf_counter()
        losses = [expected(x, x.learner.marginals(maxent_package_policy(
            res.weights, x.learner, x.features, x.target))) for x in test]
        record('MaxEnt-pkg', res.fit_time, losses, time.perf_counter() - t0,
               iterations=res.iterations, objective=float('nan'), message=res.message,
               weights=res.weights.tolist())
    if 'BC' in methods:
        t0 = time.perf_counter()
        model = fit_bc(procs, feats, states, [x.actions for x in train],
                       [relative_keys(st.size, x.target) for x in train])
        ft = time.perf_counter() - t0
        t0 = time.perf_counter()
        losses = [expected(x, x.learner.marginals(bc_policy(
            model, x.learner, x.features, relative_keys(st.size, x.target)))) for x in test]
        record('BC', ft, losses, time.perf_counter() - t0, iterations=1,
               objective=model.info['fallback_nll'], message=f"{model.info['n_keys']} keys",
               weights=model.weights.tolist())
    return dict(sweep=sweep, value=value, seed=int(seed), settings=asdict(st),
                obstacles_placed=float(np.mean([x.obstacles.sum() for x in tasks])),
                methods=results)


# -- outputs ----------------------------------------------------------------------------------

def _rows(runs: list) -> tuple:
    rows, task_rows = [], []
    for r in runs:
        st = r['settings']
        for name, m in r['methods'].items():
            L = m['losses']
            rows.append(dict(
                sweep=r['sweep'], value=r['value'], seed=r['seed'], method=name,
                size=st['size'], epsilon=st['epsilon'], p_demonstrator=st['p_demonstrator'],
                p_learner=st['p_learner'], n_obstacles=st['n_obstacles'],
                obstacles_placed=r['obstacles_placed'], n_train=st['n_train'],
                n_test=st['n_test'], loss_mean=float(L.mean()), loss_ci95=_ci95(L),
                fit_time_s=m['fit_time'], fit_time_per_task_s=m['fit_time'] / st['n_train'],
                predict_time_s=m['predict_time'], iterations=m.get('iterations', ''),
                objective=m.get('objective', ''), message=m.get('message', ''),
                weights=' '.join(f'{w:.4g}' for w in m.get('weights', []))))
            for i, loss in enumerate(L):
                task_rows.append(dict(sweep=r['sweep'], value=r['value'], seed=r['seed'],
                                      method=name, task=i, loss=float(loss)))
    return rows, task_rows


def _write_csv(path: str, rows: list) -> None:
    if not rows:
        return
    with open(path, 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


def aggregate(task_rows: list) -> dict:
    """(sweep, value, method) -> (mean, ci95, n) pooled over test tasks and seeds."""
    groups: dict = {}
    for r in task_rows:
        groups.setdefault((r['sweep'], str(r['value']), r['method']), []).append(float(r['loss']))
    return {k: (float(np.mean(v)), _ci95(np.asarray(v)), len(v)) for k, v in groups.items()}


def paired(task_rows: list, a: str, b: str) -> dict:
    """(sweep, value) -> mean and 95% CI of the per-test-task difference ``loss_a - loss_b``.

    Both methods see the same test tasks, and task difficulty varies far more than the gap
    between methods, so the paired difference is the sharper comparison.
    """
    by: dict = {}
    for r in task_rows:
        if r['method'] in (a, b):
            key = (r['sweep'], str(r['value']), str(r['seed']), str(r['task']))
            by.setdefault(key, {})[r['method']] = float(r['loss'])
    diffs: dict = {}
    for (sweep, value, _, _), d in by.items():
        if a in d and b in d:
            diffs.setdefault((sweep, value), []).append(d[a] - d[b])
    return {k: (float(np.mean(v)), _ci95(np.asarray(v)), len(v)) for k, v in diffs.items()}


def _method_order(agg: dict) -> list:
    present = {k[2] for k in agg}
    return [m for m in METHODS + REFERENCES if m in present]


def plot(agg: dict, sweeps: Sequence[str], path: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    methods = _method_order(agg)
    colors = {'Adv': 'tab:red', 'Adv-LP': 'tab:purple', 'MMP': 'tab:blue',
              'MaxEnt': 'tab:green', 'MaxEnt-pkg': 'tab:olive', 'BC': 'tab:orange',
              'Oracle': 'gray', 'TrueCost': 'black'}
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    for ax, sweep in zip(axes.ravel(), SWEEPS):
        if sweep not in sweeps:
            ax.set_visible(False)
            continue
        for m in methods:
            pts = sorted((float(k[1]), v) for k, v in agg.items() if k[0] == sweep and k[2] == m)
            if not pts:
                continue
            x = np.array([p[0] for p in pts])
            mu = np.array([p[1][0] for p in pts])
            ci = np.nan_to_num(np.array([p[1][1] for p in pts]))
            ref = m in REFERENCES
            # Adv-LP usually lies on top of Adv: draw it dashed and Adv above everything.
            style = '--' if ref else (':s' if m == 'Adv-LP' else '-o')
            ax.plot(x, mu, style, color=colors.get(m), label=m, lw=1.2 if ref else 1.8,
                    ms=4 if m != 'Adv-LP' else 3, zorder=5 if m == 'Adv' else 3)
            if not ref:
                ax.fill_between(x, mu - ci, mu + ci, color=colors.get(m), alpha=0.10, lw=0)
        ax.set_xlabel(SWEEP_LABELS[sweep])
        ax.set_ylabel('expected normalised loss per test task')
        ax.grid(alpha=0.3)
        if sweep in ('p_match', 'learner_p'):
            ax.invert_xaxis()
    handles, labels = next((a.get_legend_handles_labels() for a in axes.ravel()
                            if a.get_visible()), ([], []))
    fig.legend(handles, labels, loc='upper center', ncol=len(labels), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(agg: dict, rows: list, sweeps: Sequence[str], wall: float,
             task_rows: Sequence[dict] = ()) -> str:
    methods = _method_order(agg)
    pairs = [(a, b) for a, b in (('Adv', 'MMP'), ('Adv', 'Adv-LP')) if a in methods and b in methods]
    diffs = {p: paired(list(task_rows), *p) for p in pairs}
    out = ['| sweep | value | ' + ' | '.join(methods)
           + ''.join(f' | {a} − {b} (paired)' for a, b in pairs) + ' |',
           '|---|---|' + '---|' * (len(methods) + len(pairs))]
    for sweep in sweeps:
        for v in sorted({k[1] for k in agg if k[0] == sweep}, key=float):
            best = min((agg[(sweep, v, m)][0], m) for m in methods
                       if m not in REFERENCES and (sweep, v, m) in agg)[1]
            cells = []
            for m in methods:
                if (sweep, v, m) not in agg:
                    cells.append('')
                    continue
                mu, ci, _ = agg[(sweep, v, m)]
                txt = f'{mu:.3f} ± {ci:.3f}'
                cells.append(f'**{txt}**' if m == best else txt)
            for p in pairs:
                d = diffs[p].get((sweep, v))
                cells.append('' if d is None else f'{d[0]:+.3f} ± {d[1]:.3f}')
            out.append(f'| {sweep} | {v} | ' + ' | '.join(cells) + ' |')
    # Training time per task, mean over runs.
    times: dict = {}
    totals: dict = {}
    for r in rows:
        if r['method'] not in REFERENCES:
            times.setdefault(r['method'], []).append(float(r['fit_time_per_task_s']))
            totals[r['method']] = (totals.get(r['method'], 0.0) + float(r['fit_time_s'])
                                   + float(r['predict_time_s']))
    out += ['', '| method | mean fit time per training task (s) | ratio to MMP | '
            'fit + predict time, all runs (s) | share |', '|---|---|---|---|---|']
    mmp = np.mean(times['MMP']) if 'MMP' in times else np.nan
    grand = sum(totals.values()) or 1.0
    for m in methods:
        if m in times:
            out.append(f'| {m} | {np.mean(times[m]):.4f} | {np.mean(times[m]) / mmp:.2f} | '
                       f'{totals[m]:.0f} | {100 * totals[m] / grand:.0f}% |')
    out += ['', f'Wall time of the whole run: {wall:.0f} s.']
    return '\n'.join(out) + '\n'


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='aioc-grid', description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='small settings, two points per sweep')
    ap.add_argument('--out', default=os.path.join('results', 'grid'))
    ap.add_argument('--sweeps', nargs='+', choices=SWEEPS, default=list(SWEEPS))
    ap.add_argument('--methods', nargs='+', choices=METHODS, default=list(METHODS))
    ap.add_argument('--seeds', type=int, default=1, help='seeds per sweep point')
    ap.add_argument('--seed0', type=int, default=0)
    ap.add_argument('--jobs', type=int, default=None, help='worker processes (default: all cores)')
    ap.add_argument('--backend', choices=('joblib', 'dask', 'serial'), default='joblib')
    ap.add_argument('--scheduler', default=None, help='dask scheduler address (with --backend dask)')
    ap.add_argument('--no-progress', action='store_true')
    ap.add_argument('--replot', action='store_true',
                    help='only rebuild grid.png and grid.md from the CSVs already in --out')
    args = ap.parse_args(argv)
    if args.replot:
        return _replot(args.out, args.sweeps)
    if args.seeds < 1:
        ap.error('--seeds must be >= 1')
    if args.scheduler and args.backend != 'dask':
        ap.error('--scheduler needs --backend dask')
    from .parallel import run_jobs

    base = replace(base_settings(args.quick), methods=tuple(args.methods))
    values = sweep_values(args.quick)
    jobs = [dict(sweep=s, value=v, seed=args.seed0 + k,
                 settings=asdict(settings_for(base, s, v)))
            for s in args.sweeps for v in values[s] for k in range(args.seeds)]
    order = dispatch_order(jobs)
    os.makedirs(args.out, exist_ok=True)
    # Load (or compile into numba's cache) the compiled passes here once, rather than in every
    # worker at the same time on a fresh checkout.
    from ..baselines import maxent  # noqa: F401
    t0 = time.perf_counter()
    done = run_jobs(run_point, [jobs[i] for i in order], backend=args.backend,
                    n_jobs=args.jobs, scheduler=args.scheduler, progress=not args.no_progress,
                    desc='grid runs')
    runs = [None] * len(jobs)
    for i, r in zip(order, done):
        runs[i] = r
    wall = time.perf_counter() - t0
    rows, task_rows = _rows(runs)
    _write_csv(os.path.join(args.out, 'runs.csv'), rows)
    _write_csv(os.path.join(args.out, 'test_losses.csv'), task_rows)
    agg = aggregate(task_rows)
    plot(agg, args.sweeps, os.path.join(args.out, 'grid.png'))
    md = markdown(agg, rows, args.sweeps, wall, task_rows)
    with open(os.path.join(args.out, 'grid.md'), 'w') as fh:
        fh.write(md)
    with open(os.path.join(args.out, 'config.json'), 'w') as fh:
        json.dump(dict(argv=list(sys.argv[1:] if argv is None else argv), base=asdict(base),
                       values=values, wall_time_s=wall, backend=args.backend), fh, indent=1)
    print(md)
    print(f'wrote {args.out}/runs.csv, test_losses.csv, grid.png, grid.md ({wall:.0f} s)')
    return 0


def _replot(out: str, sweeps: Sequence[str]) -> int:
    def read(name):
        with open(os.path.join(out, name), newline='') as fh:
            return list(csv.DictReader(fh))
    try:
        rows, task_rows = read('runs.csv'), read('test_losses.csv')
        with open(os.path.join(out, 'config.json')) as fh:
            wall = float(json.load(fh).get('wall_time_s', float('nan')))
    except (OSError, ValueError) as e:
        raise SystemExit(f'aioc-grid --replot: cannot read the results in {out}: {e}')
    sweeps = [s for s in sweeps if any(r['sweep'] == s for r in rows)]
    agg = aggregate(task_rows)
    plot(agg, sweeps, os.path.join(out, 'grid.png'))
    md = markdown(agg, rows, sweeps, wall, task_rows)
    with open(os.path.join(out, 'grid.md'), 'w') as fh:
        fh.write(md)
    print(md)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
