"""Weakly constrained camera games (small w): the double oracle's tail, per game.

    python benchmarks/bench_small_w.py [--sequences 3] [--scales 0.01,0.02,0.05] [--code DIR]

Camera games on the bundled training bags (full length, 305 states), from the sequence's own
first pan and from -20 and +15 degrees, at w = scale * N(0, 1) (seed 10) for each scale: a
small w leaves the adversary barely constrained, and both equilibrium mixtures spread over
many paths. Prints every game's time, iterations and certificate at tol 1e-6 and
``max_iter=400``, then the median, the worst, and the worst over the median of the easy
games of the camera suite (w scales 0.1-1, the same bags). ``--code DIR``: import aioc_ros
from another checkout (e.g. ``git archive REV | tar -x -C DIR``), for old-against-new runs
in turn. Prints figures, asserts nothing.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

_code = sys.argv[sys.argv.index('--code') + 1] if '--code' in sys.argv else None
sys.path.insert(0, str(Path(_code).resolve() if _code else Path(__file__).resolve().parents[1]))
sys.path.insert(1, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import bench_speed  # noqa: E402
from aioc_ros.core import solve_game  # noqa: E402
from aioc_ros.tasks import camera  # noqa: E402


def games(n_seq: int, scales):
    rng = np.random.default_rng(10)
    out = []
    for s0 in bench_speed._training_sequences()[:n_seq]:
        for start in (None, -20.0, 15.0):
            s = s0 if start is None else type(s0)(
                s0.game_state, np.concatenate([[start], s0.pan_deg[1:]]), s0.rate_hz, s0.name)
            dm = camera.demonstration_from_sequence(s, with_start=True)
            g = (dm.demonstrator, dm.learner, dm.loss, dm.features)
            for scale in scales:
                out.append((g, scale * rng.normal(size=dm.features.n_features),
                            (s.name, start, scale)))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--sequences', type=int, default=3)
    ap.add_argument('--scales', default='0.01,0.02,0.05')
    ap.add_argument('--easy-scales', default='0.1,0.3,1')
    ap.add_argument('--max-iter', type=int, default=400)
    ap.add_argument('--code', default=None)
    args = ap.parse_args(argv)
    import aioc_ros
    print('code', Path(aioc_ros.__file__).parent)
    hard = games(args.sequences, [float(x) for x in args.scales.split(',')])
    easy = games(args.sequences, [float(x) for x in args.easy_scales.split(',')])
    solve_game(*hard[0][0], hard[0][1])                  # compilation, caches: not timed
    t_easy = [solve_game(*g, w, tol=1e-6).solve_time for g, w, _ in easy]
    rows = []
    for g, w, label in hard:
        res = solve_game(*g, w, tol=1e-6, max_iter=args.max_iter)
        rows.append((res.solve_time, res.iterations, res.converged))
        print(f'{label}: {res.solve_time * 1e3:.0f} ms, {res.iterations} it, '
              f'certified {res.converged}, value {res.value:.7f}', flush=True)
    t = [r[0] for r in rows]
    med_easy = statistics.median(t_easy)
    print(f'\n{len(rows)} small-w games: median {statistics.median(t) * 1e3:.0f} ms, worst '
          f'{max(t) * 1e3:.0f} ms ({max(r[1] for r in rows)} it), certified '
          f'{sum(r[2] for r in rows)} of {len(rows)}, total {sum(t):.2f} s; easy games '
          f'({len(easy)}, scales {args.easy_scales}) median {med_easy * 1e3:.0f} ms; worst / easy '
          f'median {max(t) / med_easy:.0f}x')


if __name__ == '__main__':
    main()
