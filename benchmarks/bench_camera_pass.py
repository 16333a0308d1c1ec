"""One camera best response as the solver asks for it, in four ways.

    python benchmarks/bench_camera_pass.py [--repeat 5] [--calls 300]

On the first training bag's camera game (305 states, 5 actions, T = 422), an adversary
reward against a learner mixture of 20 strategies with the feature reward of a random w,
then its best response:

* ``dense``: the reward expanded to a (T, S) array, then the pass over every state;
* ``dense + classes``: the same array, the pass over the 61 successor classes;
* ``low rank``: the reward as factors (``LowRankReward``), expanded step by step in the pass;
* ``low rank + classes``: both (what the solver does now).

Each variant's time includes building its reward from the mixture. The four give the same
policy (checked, printed). Best of ``--repeat`` rounds of ``--calls`` calls, the variants
alternating within each round; microseconds per call. Prints figures, asserts nothing.
"""
import argparse
import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1]),
                str(Path(__file__).resolve().parent)]

import numpy as np  # noqa: E402

import bench_speed  # noqa: E402
from aioc_ros.core import StrategySets, kernels as _k  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--calls', type=int, default=300)
    args = ap.parse_args(argv)
    d = bench_speed._camera_fit_demos(bench_speed._training_sequences()[:1])[0]
    p = d.demonstrator
    rng = np.random.default_rng(0)
    w = 0.1 * rng.normal(size=d.features.n_features)
    sets = StrategySets(p, d.learner, d.loss, d.features)
    for _ in range(20):
        sets.add_learner(d.learner.best_response(rng.normal(size=(p.horizon, p.n_states)),
                                                 policy_dtype=np.int8).policy)
        sets.add_adversary(p.best_response(rng.normal(size=(p.horizon, p.n_states)),
                                           policy_dtype=np.int8).policy, w)
    q = rng.dirichlet(np.ones(20))
    dtype = sets.adversary_policies.dtype
    plus_dense = sets.feature_reward(w)
    plus_low = sets.feature_reward(w, low_rank=True)
    classes = p._response_classes()
    print(f'camera game: S={p.n_states}, A={p.n_actions}, T={p.horizon}, '
          f'{"no" if classes is None else len(classes[2][0, 0])} successor classes, '
          f'reward factors {plus_low.time.shape[1]}')

    def dense(cls):
        r = sets.adversary_reward(q, plus=plus_dense)
        return _k.best_response(*p._kernel_args, r, True, p._mask_t, dtype, cls)

    def low(cls):
        r = sets.adversary_reward(q, plus=plus_low, low_rank=True)
        return _k.best_response(*p._kernel_args, r, True, p._mask_t, dtype, cls)

    variants = {'dense': lambda: dense(None), 'dense + classes': lambda: dense(classes),
                'low rank': lambda: low(None), 'low rank + classes': lambda: low(classes)}
    ref = variants['dense']()
    for name, f in variants.items():
        out = f()
        same = np.array_equal(out[0], ref[0])
        print(f'  {name}: same policy as dense {same}, '
              f'max |value - dense| {np.max(np.abs(out[1] - ref[1])):.1e}')
    best = {name: np.inf for name in variants}
    for _ in range(args.repeat):
        for name, f in variants.items():
            t = time.perf_counter()
            for _ in range(args.calls):
                f()
            best[name] = min(best[name], (time.perf_counter() - t) / args.calls)
    base = best['dense']
    print('| variant | us per response | ratio to dense |')
    print('|---|---|---|')
    for name, t in best.items():
        print(f'| {name} | {1e6 * t:.0f} | {t / base:.2f} |')


if __name__ == '__main__':
    main()
