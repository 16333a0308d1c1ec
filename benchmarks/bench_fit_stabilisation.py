"""``fit_lp``'s dual stabilisation on several data sets, variants back to back.

    python benchmarks/bench_fit_stabilisation.py [--sets camera,grid,navigation]
        [--variants none,box:0.1,box:0.3] [--camera-rounds 60]

Prints figures, asserts nothing. Each fit is run by every variant back to back in this one
process, so load hits them alike; only the ratios mean anything on a shared machine.

* camera: the camera experiment's fit on the 23 training sequences (``bound=10, tol=1e-4``,
  ``--camera-rounds`` rounds), as ``bench_fit_camera.py``.
* grid: the Adv-LP fits of Figure 4 runs (``aioc-grid``'s tasks for a sweep point, seed 0;
  ``bound=1``, the defaults ``tol=1e-7, max_iter=500``): the base 9x9 setting, 15x15, a
  slippery learner (p_m 0.5) and 40 learner-only obstacles.
* node: the camera node's update over the 23 training bags as ``fit_lp_job`` makes it
  (60-frame window, the node's learner camera, ``bound=10``, 60 rounds, every task priced:
  23 <= its ``price_limit`` 32), without its time limit, so that every variant has its 60
  rounds.
* navigation: the navigation task's demonstrations as the node builds them from bags
  (``aioc-bags navigation``: 9x9, 20 learner-only obstacles, seed 1) at 23 and 100
  demonstrations, ``bound=1`` as the navigation experiment's Adv-LP.

Variants: ``none`` is plain column generation (``stabilisation=None, smoothing=0``, the code
before); ``box:R`` is ``stabilisation='box', trust_radius=R``; ``smooth:A`` is
``smoothing=A`` without the box; ``box:R:A`` both. Columns: seconds, rounds, converged,
the certified gap of the returned w (``F(w) - min F <= gap``) absolute and relative to the
lower bound, the time and round at which the certified gap first fell below 1% and 0.1% of
the lower bound (for ``none``: of its solution then) and below the first variant's final
gap (the same certificate: for the camera fit, which converges in no variant, the time to
certify w as well as plain column generation does in its rounds), and the ratio of the first
variant's time.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[1]), str(Path(__file__).resolve().parent)]

from aioc_ros.core import fit_lp  # noqa: E402


def _variant(name: str) -> dict:
    """``none``, ``box:R``, ``smooth:A`` or ``box:R:A`` (box of radius R, smoothing A)."""
    kind, *args = name.split(':')
    if kind == 'none' and not args:
        return dict(stabilisation=None, smoothing=0.0)
    if kind == 'smooth' and len(args) == 1:
        return dict(stabilisation=None, smoothing=float(args[0]))
    if kind == 'box' and len(args) in (1, 2):
        return dict(stabilisation='box', trust_radius=float(args[0]),
                    smoothing=float(args[1]) if len(args) == 2 else 0.0)
    raise SystemExit(f'--variants: none, box:R, smooth:A or box:R:A, got {name!r}')


def _camera():
    import bench_speed
    demos = bench_speed._camera_fit_demos(bench_speed._training_sequences())
    return [('camera, 23 sequences', demos, 10.0)]


def _grid_demos(sweep: str, value, seed: int = 0):
    from aioc_ros.core import Demonstration
    from aioc_ros.experiments import grid
    from aioc_ros.tasks.gridworld import make_tasks
    st = grid.settings_for(grid.base_settings(False), sweep, value)
    # Seeded as grid.run_point seeds a run, so these are that run's training tasks.
    ss = np.random.SeedSequence([int(seed), grid.SWEEPS.index(sweep), int(round(float(value) * 1000))])
    rng = np.random.default_rng(ss)
    theta = rng.uniform(0.0, 1.0, 7)
    tasks = make_tasks(rng, st.n_train + st.n_test, theta, size=st.size,
                       p_demonstrator=st.p_demonstrator, p_learner=st.p_learner,
                       epsilon=st.epsilon, n_obstacles=st.n_obstacles)
    return [Demonstration.from_states(x.demonstrator, x.learner, x.loss, x.features, x.states)
            for x in tasks[: st.n_train]], st.adv_lp_bound


def _grid():
    out = []
    for label, sweep, value in (('grid 9x9 (base)', 'size', 9), ('grid 15x15', 'size', 15),
                                ('grid learner p_m 0.5', 'learner_p', 0.5),
                                ('grid 40 obstacles', 'obstacles', 40)):
        demos, bound = _grid_demos(sweep, value)
        out.append((f'{label}, {len(demos)} tasks', demos, bound))
    return out


def _navigation():
    from aioc_ros.data import navigation_bags as nb
    from aioc_ros.experiments.grid import Settings
    with tempfile.TemporaryDirectory() as tmp:
        train, _ = nb.generate_navigation_bags(tmp, 100, 20, seed=1)
        bag = nb.read_navigation_bag(train)
    demos = [bag.task.demonstration(s) for s in bag.sequences]
    bound = Settings().adv_lp_bound
    return [(f'navigation, {n} demonstrations', demos[:n], bound) for n in (23, 100)]


def _node():
    import bench_speed
    # The camera node's demonstrations and defaults (60-frame window of X, the operator's
    # camera with max_speed 2 as learner, bound 10): its update over 23 prices every task.
    options = dict(max_speed=2, max_accel=None, slip=0.0, pan_limits=(-30, 30))
    demos = bench_speed._camera_fit_demos(bench_speed._training_sequences(), window=60,
                                          learner_options=options)
    return [('camera node update, 23 demonstrations', demos, 10.0)]


SETS = {'camera': _camera, 'grid': _grid, 'navigation': _navigation, 'node': _node}


def _first_below(res, rel: float = 0.0, gap: float = -1.0):
    """(seconds, round) at which the certified gap first fell below ``rel`` x |lower| (or
    below ``gap``)."""
    h = res.history
    if 'center_upper' in h:
        up, lo = h['center_upper'], h['best_lower']
    else:
        up, lo = h['upper'], h['lower']
    # Only rounds that priced every task carry bounds; map them back to their rounds.
    rounds = np.flatnonzero(np.isfinite(h['lower']))
    for i, (u, l) in enumerate(zip(up, lo)):
        if np.isfinite(l) and u - l <= max(rel * max(1.0, abs(l)), gap):
            r = rounds[i] if 'center_upper' in h else i
            return float(h['time'][r]), int(r + 1)
    return None


def _print_history(res, every: int) -> None:
    h = res.history
    best = 'center_upper' in h
    rounds = np.flatnonzero(np.isfinite(h['lower']))
    print('  round: lower / upper of that solution [best lower / best upper]; mean violation '
          'adversary, learner')
    for i, r in enumerate(rounds):
        if (r + 1) % every and r != rounds[-1]:
            continue
        extra = f' [{h["best_lower"][i]:.4f} / {h["center_upper"][i]:.4f}]' if best else ''
        v = h['violation'][r]
        print(f'  {r + 1}: {h["lower"][r]:.4f} / {h["upper"][r]:.4f}{extra}; '
              f'{v[0]:.4f}, {v[1]:.4f}')


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--sets', default='camera,grid,navigation')
    ap.add_argument('--variants', default='none,box:0.1,smooth:0.5,box:0.1:0.5')
    ap.add_argument('--camera-rounds', type=int, default=60)
    ap.add_argument('--history', type=int, default=0,
                    help='also print every k-th round of each fit: its bounds (lower, upper, '
                         'the best so far) and the mean violation on each side')
    args = ap.parse_args(argv)
    variants = args.variants.split(',')
    cases = [c for s in args.sets.split(',') for c in SETS[s]()]
    fit_lp(cases[0][1][:1], bound=1.0, max_iter=2)               # kernels loaded, not timed
    print('| data set | variant | time s | rounds | converged | gap | gap / lower | '
          'to 1% s (round) | to 0.1% s (round) | to the first variant\'s gap s (round) | '
          'ratio |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    t0 = time.perf_counter()
    for label, demos, bound in cases:
        kw = ({'max_iter': 60} if label.startswith('camera node') else
              dict(tol=1e-4, max_iter=args.camera_rounds) if label.startswith('camera') else {})
        ref = ref_gap = None
        for v in variants:
            res = fit_lp(demos, bound=bound, **kw, **_variant(v))
            lower = res.history['bounds'][0]
            ref = res.fit_time if ref is None else ref
            ref_gap = res.gap if ref_gap is None else ref_gap
            marks = []
            for m in (_first_below(res, 1e-2), _first_below(res, 1e-3),
                      _first_below(res, gap=ref_gap)):
                marks.append('-' if m is None else f'{m[0]:.2f} ({m[1]})')
            print(f'| {label} | {v} | {res.fit_time:.2f} | {res.iterations} | {res.converged} | '
                  f'{res.gap:.2e} | {res.gap / max(1.0, abs(lower)):.2e} | {marks[0]} | '
                  f'{marks[1]} | {marks[2]} | {ref / res.fit_time:.2f}x |', flush=True)
            if args.history:
                _print_history(res, args.history)
    print(f'\nsuite time {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
