"""Solver speed suite: prints figures, asserts nothing (speed targets are not tests).

    python benchmarks/bench_speed.py [--sections camera,grid,fit,online,planner] [--quick]

Every figure is measured against the numpy reference IN THE SAME RUN (the machine's
speed varies by 50% with load; only same-run ratios mean anything): each case is solved by
every variant back to back, so load changes hit all of them alike.

* camera: 305-state camera games (the bundled training bags' game state and start pans, full
  sequence length) at w scales 0, 0.01, 0.03, 0.1, 0.3, 1 (w = scale * N(0, 1), 32 features),
  from several start states; tol 1e-6.
* grid: ten 9x9 and ten 15x15 grid games (the grid experiment's processes, loss and features)
  with w ~ N(0, 1); tol 1e-6.
* fit: the camera fit (``fit_lp``, the camera experiment's settings) on the 23 training
  sequences.
* online: the node's one-LP update (``fit_lp`` as ``fit_lp_job`` calls it) over 23, 100 and
  400 demonstrations (the training bags, then simulated sequences).

* planner: the node's receding-horizon plans replayed on bags, cold and warm-started.

Variants: ``reference`` is the plain numpy double oracle (``method='double_oracle',
kernels='numpy'``); the others are the methods of :func:`aioc_ros.core.solve_game`.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

# --code DIR: benchmark another checkout's code (e.g. `git archive REV | tar -x -C DIR`), for
# old-vs-new figures of sections the old benchmark does not have.
_code = sys.argv[sys.argv.index('--code') + 1] if '--code' in sys.argv else None
sys.path.insert(0, str(Path(_code).resolve() if _code else Path(__file__).resolve().parents[1]))

from aioc_ros.core import fit_lp, solve_game  # noqa: E402
from aioc_ros.tasks import camera, gridworld  # noqa: E402

GAME_VARIANTS = {
    'reference': dict(method='double_oracle', kernels='numpy', subgame='highs'),
    'double_oracle': dict(method='double_oracle'),
    'multi_oracle': dict(method='multi_oracle'),
    'stabilized': dict(method='stabilized'),
    # Smoothing from the first iteration: why the default waits 20 iterations.
    'stabilized_from_1': dict(method='stabilized', smooth_after=0),
    # The subgame solvers (the default is subgame='auto').
    'double_oracle_highs': dict(method='double_oracle', subgame='highs'),
    'stabilized_highs': dict(method='stabilized', subgame='highs'),
    'stabilized_compiled': dict(method='stabilized', subgame='compiled'),
    # Both sides' best responses on one thread (the default is threads='auto').
    'stabilized_1thread': dict(method='stabilized', threads=1),
    # The iterations in Python instead of the compiled loop (the default is
    # loop='auto': compiled for small dense games such as the grids).
    'stabilized_python': dict(method='stabilized', loop='python'),
}


_IMPLICIT = {'subgame': 'highs', 'threads': 1}       # what code before an option did


def _game_variants(args) -> dict:
    """The variants asked for (--variants) that the imported code's solve_game accepts (an
    older checkout under --code lacks the newer options)."""
    import inspect
    params = inspect.signature(solve_game).parameters
    names = args.variants.split(',') if args.variants else list(GAME_VARIANTS)
    out = {}
    for name in names:
        # An option the code lacks is dropped where its value is what that code does anyway.
        kw = {k: v for k, v in GAME_VARIANTS[name].items()
              if k in params or _IMPLICIT.get(k, object()) != v}
        if all(k in params for k in kw):
            out[name] = kw
        else:
            print(f'(variant {name} skipped: this code has no {sorted(set(kw) - set(params))})')
    return out


def _p95(x):
    return float(np.percentile(x, 95))


def _table(title: str, rows: dict, reference: str = 'reference') -> None:
    """rows: variant -> list of (seconds, iterations, value)."""
    print(f'\n## {title}')
    print('| variant | n | median ms | p95 ms | max ms | total s | median it | max it | '
          'ratio median | ratio total | max |dvalue| |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    ref = rows.get(reference)
    for name, r in rows.items():
        t = [x[0] for x in r]
        it = [x[1] for x in r]
        v = np.array([x[2] for x in r])
        if ref is not None:
            tr = [x[0] for x in ref]
            ratio_med = statistics.median(tr) / statistics.median(t)
            ratio_tot = sum(tr) / sum(t)
            dv = float(np.max(np.abs(v - np.array([x[2] for x in ref]))
                              / np.maximum(1.0, np.abs(v))))
            extra = f'{ratio_med:.1f}x | {ratio_tot:.1f}x | {dv:.1e}'
        else:
            extra = '- | - | -'
        print(f'| {name} | {len(t)} | {statistics.median(t) * 1e3:.1f} | {_p95(t) * 1e3:.1f} | '
              f'{max(t) * 1e3:.1f} | {sum(t):.2f} | {statistics.median(it):.0f} | {max(it)} | '
              f'{extra} |', flush=True)


_VALUES: dict = {}         # 'section|case|variant' -> value, for --save-values / --compare-values


def _solve_all(games, variants, tol=1e-6, detail=None, repeat=1, section=''):
    """Each game by every variant back to back; also counts the best responses (backward
    passes) each solve computed, the unit of work the methods trade against LP solves."""
    import aioc_ros.core.game as game_module
    from aioc_ros.core.process import DecisionProcess
    rows = {name: [] for name in variants}
    passes = {name: 0 for name in variants}
    sub_time = {name: 0.0 for name in variants}
    sub_calls = {name: 0 for name in variants}
    original = DecisionProcess.best_response
    # The subgame solves: _Subgame.solve (HiGHS or compiled) where it exists, else HiGHS.
    sub_cls = getattr(game_module, '_Subgame', game_module._SubgameLP)
    original_solve = sub_cls.solve
    count = [0]
    clock = [0.0, 0]

    def counted(self, *a, **k):
        count[0] += 1
        return original(self, *a, **k)

    def timed_solve(self):
        t = time.perf_counter()
        out = original_solve(self)
        clock[0] += time.perf_counter() - t
        clock[1] += 1
        return out

    DecisionProcess.best_response = counted
    sub_cls.solve = timed_solve
    try:
        for g, w, label in games:
            for name, kw in variants.items():
                times = []
                for _ in range(repeat):     # the median of repeats: robust to load spikes
                    count[0] = 0
                    clock[:] = [0.0, 0]
                    res = solve_game(*g, w, tol=tol, **kw)
                    times.append(res.solve_time)
                passes[name] += count[0]
                sub_time[name] += clock[0]
                sub_calls[name] += clock[1]
                rows[name].append((statistics.median(times), res.iterations, res.value))
                _VALUES[f'{section}|{label}|{name}'] = (float(res.value), int(res.iterations))
                if detail is not None:
                    detail.setdefault(label, {})[name] = (res.solve_time, res.iterations)
    finally:
        DecisionProcess.best_response = original
        sub_cls.solve = original_solve
    print('backward passes (best responses) in total: '
          + ', '.join(f'{n} {p}' for n, p in passes.items()))
    print('subgame solves, total s (calls, mean us): '
          + ', '.join(f'{n} {sub_time[n]:.3f} ({sub_calls[n]}, '
                      f'{1e6 * sub_time[n] / max(sub_calls[n], 1):.0f})' for n in variants))
    return rows


def _training_sequences(n: int = 23):
    from aioc_ros.experiments.camera import ExperimentConfig, load_sequences
    train, _ = load_sequences(ExperimentConfig(n_train=n, n_test=1, progress=False))
    return train


def bench_camera(args) -> None:
    seqs = _training_sequences()
    rng = np.random.default_rng(10)
    n_seq = 2 if args.quick else 3
    starts = [None, -20.0, 15.0]          # None: the sequence's own first pan (Adv_SL)
    scales = [0.0, 0.01, 0.03, 0.1, 0.3, 1.0]
    games = []
    for s in seqs[:n_seq]:
        for start in starts[: 2 if args.quick else 3]:
            if start is not None:
                s = type(s)(s.game_state, np.concatenate([[start], s.pan_deg[1:]]), s.rate_hz,
                            s.name)
            dm = camera.demonstration_from_sequence(s, with_start=True)
            g = (dm.demonstrator, dm.learner, dm.loss, dm.features)
            for scale in scales:
                w = scale * rng.normal(size=dm.features.n_features)
                games.append((g, w, (s.name, start, scale)))
    variants = _game_variants(args)
    # The first call of each variant pays compilation / cache loading: not part of a solve.
    for kw in variants.values():
        solve_game(*games[0][0], games[0][1], **kw)
    print(f'camera games: {len(games)} (S=305, A=5, T={games[0][0][0].horizon}..), '
          f'scales {scales}')
    detail: dict = {}
    rows = _solve_all(games, variants, detail=detail, section='camera')
    _table(f'camera games ({len(games)}: {n_seq} sequences x starts x 6 w scales), tol 1e-6', rows)
    print('\nper w scale, median ms / max iterations:')
    for scale in scales:
        keys = [k for k in detail if k[2] == scale]
        cells = []
        for name in variants:
            t = [detail[k][name][0] for k in keys]
            it = [detail[k][name][1] for k in keys]
            cells.append(f'{name} {statistics.median(t) * 1e3:.0f} ms / {max(it)} it')
        print(f'  scale {scale}: ' + ', '.join(cells))
    print('slowest games (the max and p95), per variant:')
    for name in variants:
        worst = sorted(detail, key=lambda k: -detail[k][name][0])[:3]
        print(f'  {name}: ' + ', '.join(
            f'{k[0]} start {k[1]} scale {k[2]}: {detail[k][name][0] * 1e3:.0f} ms / '
            f'{detail[k][name][1]} it' for k in worst))


def bench_grid(args) -> None:
    rng = np.random.default_rng(11)
    for size in (9, 15):
        theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
        tasks = gridworld.make_tasks(rng, 10, theta, size=size, p_demonstrator=0.7,
                                     p_learner=0.7)
        games = [((t.demonstrator, t.learner, t.loss, t.features),
                  rng.normal(size=t.features.n_features), i) for i, t in enumerate(tasks)]
        variants = _game_variants(args)
        for kw in variants.values():
            solve_game(*games[0][0], games[0][1], **kw)
        rows = _solve_all(games, variants, repeat=args.repeat, section=f'grid{size}')
        _table(f'{size}x{size} grid games, w ~ N(0, 1), T={games[0][0][0].horizon}, tol 1e-6'
               + (f', median of {args.repeat} solves per game' if args.repeat > 1 else ''),
               rows)


def _camera_fit_demos(seqs, window: int = 1, learner_options=None):
    out = []
    for s in seqs:
        if window > 1:
            s = type(s)(camera.window_mean(s.game_state, window), s.pan_deg, s.rate_hz, s.name)
        out.append(camera.demonstration_from_sequence(s, learner_options, with_start=True))
    return out


_PLAIN = dict(stabilisation=None, smoothing=0.0)    # plain column generation
FIT_VARIANTS = {
    'reference': dict(kernels='numpy', max_strategies=None, **_PLAIN),   # numpy passes, no deletion
    'compiled': dict(max_strategies=None, **_PLAIN),                     # kernels only
    'plain': dict(_PLAIN),                          # kernels + column deletion
    'default': dict(),                              # + box step and smoothing
    'default_2_threads': dict(workers=2),           # + pricing on 2 threads
}


def _fit_table(title, rows):
    print(f'\n## {title}')
    print('| variant | time s | LP s | rounds | objective | converged | certified gap | '
          'ratio to reference |')
    print('|---|---|---|---|---|---|---|---|')
    ref = rows.get('reference')
    for name, res in rows.items():
        ratio = f'{ref.fit_time / res.fit_time:.1f}x' if ref is not None else '-'
        print(f'| {name} | {res.fit_time:.2f} | {sum(res.history["lp_time"]):.2f} | '
              f'{res.iterations} | {res.objective:.6f} | '
              f'{res.converged} | {res.gap:.3g} | {ratio} |', flush=True)


def bench_fit(args) -> None:
    seqs = _training_sequences()
    demos = _camera_fit_demos(seqs)
    rows = {}
    for name, kw in FIT_VARIANTS.items():
        # The camera experiment's settings (experiments/camera.py run_adv, fitter 'lp').
        rows[name] = fit_lp(demos, bound=10.0, tol=1e-4, max_iter=60, **kw)
        rows[name].strategies = None
    _fit_table(f'camera fit_lp, {len(demos)} training sequences (bound 10, tol 1e-4, '
               f'max_iter 60)', rows)


def bench_online(args) -> None:
    from aioc_ros.data.basketball import simulate_dataset
    seqs = _training_sequences()
    counts = [int(c) for c in args.online_counts.split(',')]
    extra = simulate_dataset(n_sequences=max(counts) - len(seqs), seed=3)
    pool = list(seqs) + list(extra)
    # The node's defaults (online.LearnerConfig): learner = the operator's camera with
    # max_speed 2, no acceleration limit, no slip, window 60; one-LP bound 10, 60 rounds.
    options = dict(max_speed=2, max_accel=None, slip=0.0, pan_limits=(-30, 30))
    variants = dict(FIT_VARIANTS)
    for n in counts:
        demos = _camera_fit_demos(pool[:n], window=60, learner_options=options)
        rows = {}
        for name, kw in variants.items():
            if kw.get('max_strategies', 16) is None and n > args.reference_max_demos:
                continue
            if name == 'default_2_threads' and n > 23:
                continue        # the node calls fit_lp with the defaults (one thread)
            rows[name] = fit_lp(demos, bound=10.0, max_iter=60, **kw)
            rows[name].strategies = None      # hundreds of MB at 100+ demonstrations
        _fit_table(f'online update (fit_lp_job), {n} demonstrations (bound 10, max_iter 60)',
                   rows)


def bench_planner(args) -> None:
    """The node's receding-horizon plans (``RecedingHorizonPlanner.plan``) replayed as the node
    makes them on bags (``online.selection.executed_pan``: a plan per control tick from the
    state the last plan reached), with w from a short one-LP fit of node demonstrations;
    cold (every plan from scratch, as before) and warm (the last plan's support shifted)."""
    import inspect

    from aioc_ros.online import LearnerConfig
    from aioc_ros.tasks.camera.forecast import GameForecast
    from aioc_ros.online.planner import RecedingHorizonPlanner
    from aioc_ros.online.update_process import fit_lp_job
    seqs = _training_sequences()
    config = LearnerConfig()
    opts = config.learner_options()
    window = 60                       # the node's usual selected window (docs/learner-node.md)
    w = np.asarray(fit_lp_job(seqs[:6], opts, window, 10.0, 10)[0], float)
    forecast = GameForecast('hold', config.horizon)
    n_seq = 2 if args.quick else 6
    test = seqs[6: 6 + n_seq]
    variants = {'cold': False, 'warm': True}
    from aioc_ros.online import planner as planner_module
    if not hasattr(planner_module, 'camera_planner') and \
            'warm_start' not in inspect.signature(RecedingHorizonPlanner).parameters:
        variants = {'cold': None}                     # older code: cold only
    import aioc_ros
    print(f'\ncode: {Path(aioc_ros.__file__).parent.parent}')
    for scale in (float(x) for x in args.planner_scales.split(',')):
        _replay_plans(config, w * scale, window, forecast, test, variants,
                      f'{scale:g} x fitted w' if scale != 1 else 'fitted w')


def _replay_plans(config, w, window, forecast, test, variants, label) -> None:
    from aioc_ros.online import planner as planner_module
    from aioc_ros.online.selection import executed_pan
    rows = {}
    one_planner = hasattr(planner_module, 'camera_planner')   # (older code: the camera's own)
    if one_planner:
        run = lambda s, p: executed_pan(s, p, w, window, forecast, config.control_rate)  # noqa: E731
    else:
        run = lambda s, p: executed_pan(s, p, w, window, forecast)  # noqa: E731
    for name, warm in variants.items():
        if one_planner:
            planner = planner_module.camera_planner(config, warm_start=bool(warm))
        else:
            make = planner_module.RecedingHorizonPlanner
            planner = make(config) if warm is None else make(config, warm_start=warm)
        times, its = [], []
        original = planner.plan

        def timed(*a, **k):
            t = time.perf_counter()
            plan = original(*a, **k)
            times.append(time.perf_counter() - t)
            its.append(plan.iterations)
            return plan

        planner.plan = timed
        run(test[0], planner)  # warm-up
        times.clear(), its.clear()
        pans = [run(s, planner) for s in test]
        rows[name] = (times, its, np.concatenate(pans))
    print(f'\n## planner.plan replayed on {len(test)} bags (H={config.horizon}, '
          f'tol {config.plan_tol}, a plan every {config.frame_rate / config.control_rate:g} '
          f'frames), {label}, |w| = {np.linalg.norm(w):.3g}')
    print('| variant | plans | median ms | p95 ms | p99 ms | max ms | median it | p99 it | '
          'max it | total s |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for name, (t, it, _) in rows.items():
        t = np.asarray(t) * 1e3
        print(f'| {name} | {t.size} | {np.median(t):.2f} | {np.percentile(t, 95):.2f} | '
              f'{np.percentile(t, 99):.2f} | {t.max():.2f} | {np.median(it):.0f} | '
              f'{np.percentile(it, 99):.0f} | {max(it)} | {t.sum() / 1e3:.2f} |', flush=True)
    if 'warm' in rows:
        d = np.abs(rows['warm'][2] - rows['cold'][2])
        print(f'executed pan, warm vs cold: {np.mean(d > 0):.1%} of frames differ, '
              f'max {d.max():.1f} deg (both plans are certified to tol; the equilibria differ '
              f'where the game has several)')


def _compare_values(path: str) -> None:
    """Per section and variant: the largest |value - other| / max(1, |value|) and the solves
    whose iteration counts differ, against the values in ``path`` (same cases)."""
    import json
    other = json.loads(Path(path).read_text())
    groups: dict = {}
    for key, (v, it) in _VALUES.items():
        if key in other:
            section, _, name = key.split('|')
            ov, oit = other[key]
            g = groups.setdefault((section, name), [0.0, 0, 0])
            g[0] = max(g[0], abs(v - ov) / max(1.0, abs(v)))
            g[1] += it != oit
            g[2] += 1
    print(f'\nvalues against {path}:')
    for (section, name), (dv, n_it, n) in groups.items():
        print(f'  {section} {name}: max relative |dvalue| {dv:.1e} over {n} solves, '
              f'{n_it} with other iterations')


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--sections', default='camera,grid,fit,online')
    ap.add_argument('--quick', action='store_true', help='fewer cases (a smoke run)')
    ap.add_argument('--repeat', type=int, default=1,
                    help='grid section: solves per game and variant, the median counted')
    ap.add_argument('--variants', default=None,
                    help='camera and grid sections: comma-separated game variants '
                         f'(default all: {",".join(GAME_VARIANTS)})')
    ap.add_argument('--code', default=None,
                    help='import aioc_ros from this directory instead of this checkout')
    ap.add_argument('--planner-scales', default='1',
                    help='planner section: factors applied to the fitted w (small: early '
                         'learning)')
    ap.add_argument('--online-counts', default='23,100,400',
                    help='demonstration counts of the online section')
    ap.add_argument('--reference-max-demos', type=int, default=23,
                    help='run the variants without column deletion only up to this many '
                         'demonstrations (their memory grows with rounds x demonstrations: '
                         'about 4 GB at 100, 16 GB at 400)')
    ap.add_argument('--save-values', default=None,
                    help='camera and grid sections: write every solve\'s value and iterations '
                         'to this JSON file (e.g. from a run of the old code under --code)')
    ap.add_argument('--compare-values', default=None,
                    help='camera and grid sections: print the largest relative value '
                         'difference and the iteration differences against such a file')
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    for section in args.sections.split(','):
        {'camera': bench_camera, 'grid': bench_grid, 'fit': bench_fit,
         'online': bench_online, 'planner': bench_planner}[section](args)
    if args.save_values:
        import json
        Path(args.save_values).write_text(json.dumps(_VALUES))
    if args.compare_values:
        _compare_values(args.compare_values)
    print(f'\nsuite time {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
