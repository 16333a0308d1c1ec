"""The camera fit on the 23 training sequences, one process per code version.

    python benchmarks/bench_fit_camera.py [--code DIR] [--rounds 60] [--workers 1,2]

Prints the figure, asserts nothing. ``fit_lp(demos, bound=10, tol=1e-4, max_iter=rounds)`` as
the camera experiment calls it. ``--code``: a checkout (e.g. ``git archive <commit> | tar -x
-C DIR``) whose ``aioc_ros`` is imported instead of this tree's, to compare versions back to
back (run once with each). ``--workers``: the pricing threads to time, one fit each, in turn
(``auto``: ``fit_lp``'s default, two threads on two cores).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--code', default=str(Path(__file__).resolve().parents[1]))
    ap.add_argument('--rounds', type=int, default=60)
    ap.add_argument('--workers', default='auto',
                    help="comma-separated pricing thread counts or 'auto' (fit_lp's default), "
                         "one fit each (fit_lp workers=)")
    args = ap.parse_args(argv)
    sys.path[:0] = [args.code, str(Path(args.code) / 'benchmarks')]
    import aioc_ros
    import bench_speed
    from aioc_ros.core import fit_lp
    print('code', Path(aioc_ros.__file__).parent)
    demos = bench_speed._camera_fit_demos(bench_speed._training_sequences())
    fit_lp(demos[:1], bound=10.0, tol=1e-4, max_iter=2)        # kernels loaded, not timed
    for workers in [n.strip() for n in args.workers.split(',')]:
        # 'auto': the code's default (older code: one thread)
        extra = {} if workers == 'auto' else {'workers': int(workers)}
        res = fit_lp(demos, bound=10.0, tol=1e-4, max_iter=args.rounds, **extra)
        gap = getattr(res, 'gap', float('nan'))
        print(f'{len(demos)} sequences, workers {workers}: {res.fit_time:.2f} s '
              f'(LP {res.history["lp_time"].sum():.2f} s), {res.iterations} rounds, '
              f'objective {res.objective:.6f}, converged {res.converged}, certified gap {gap:.3e}')


if __name__ == '__main__':
    main()
