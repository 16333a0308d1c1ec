"""Per-call cost of the compiled kernels on a 9x9 (or N x N) grid game.

    python benchmarks/bench_kernel_calls.py [--code DIR] [--size 9]

Times, on one game of ``bench_speed.py``'s grid suite solved once (its strategies as inputs):
a backward pass, a forward pass, one strategy's loss product (``kernels.loss_product``
against the dense BLAS product), its payoff column as J dot products one at a time and four
per pass (``kernels.dots``), and a whole new strategy (``kernels.new_adversary``); BLAS on
one thread, as in solve_game. Kernels
the imported code lacks (``--code`` of an older checkout) are skipped. Best of 5 repeats of
1000 calls, in microseconds; and the cost of the `one_blas_thread` limit around a call. Prints
figures, asserts nothing.
"""
import argparse
import sys
import timeit
from pathlib import Path

ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
ap.add_argument('--code', default=None)
ap.add_argument('--size', type=int, default=9)
args = ap.parse_args()
sys.path.insert(0, str(Path(args.code).resolve() if args.code
                       else Path(__file__).resolve().parents[1]))

import numba  # noqa: E402
import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

import aioc_ros  # noqa: E402
from aioc_ros.core import kernels as K, solve_game  # noqa: E402
from aioc_ros.tasks import gridworld  # noqa: E402

rng = np.random.default_rng(11)
theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
tasks = gridworld.make_tasks(rng, 10, theta, size=args.size, p_demonstrator=0.7, p_learner=0.7)
ws = [rng.normal(size=t.features.n_features) for t in tasks]
t, w = tasks[8], ws[8]                       # a game of 13 iterations at 9x9
res = solve_game(t.demonstrator, t.learner, t.loss, t.features, w)
sets = res.strategies
d = t.demonstrator
T, S = d.horizon, d.n_states
J = sets.sizes[0]
L = t.loss.matrix
print(f'code: {Path(aioc_ros.__file__).parent.parent}, {args.size}x{args.size} grid game '
      f'(T={T}, S={S}, K={d.successors.shape[-1]}), {J} learner strategies')


def us(f):
    with threadpool_limits(limits=1, user_api='blas'):
        f()
        return 1e6 * min(timeit.repeat(f, number=1000, repeat=5)) / 1000


reward = rng.normal(size=(T, S))
policy = np.empty((T, S), np.int8)
values = np.empty(S)
backward = us(lambda: K._backward(*d._kernel_args, reward, 1.0, d._mask_t, policy, values))
print(f'  backward pass: {backward:.1f}')
p = np.ascontiguousarray(sets.adversary_policies.view[-1], dtype=np.int8)
m = np.empty((T, S))
m[0] = d.initial
print(f'  forward pass: {us(lambda: K._forward_deterministic(*d._kernel_args, p, m)):.1f} '
      f'({np.mean(m != 0):.0%} of the marginals nonzero)')
print(f'  loss product, BLAS (m @ L): {us(lambda: m @ L):.1f}')
out = np.empty((T, L.shape[1]))
if hasattr(K, 'loss_product'):
    print(f'  loss product, kernels.loss_product: {us(lambda: K.loss_product(m, L, out)):.1f}')
reduced = np.ascontiguousarray(sets.learner_reduced.view)
part = (m @ L).ravel()
col = np.empty(J)


@numba.njit
def one_at_a_time(A, n, b, out):
    for j in range(n):
        x = 0.0
        for i in range(b.shape[0]):
            x += A[j, i] * b[i]
        out[j] = x


print(f'  payoff column ({J} dot products of {part.size}), BLAS: '
      f'{us(lambda: reduced @ part):.1f}')
print('  payoff column, one running sum per dot: '
      f'{us(lambda: one_at_a_time(reduced, J, part, col)):.1f}')
if hasattr(K, 'dots'):
    print('  payoff column, kernels.dots (four per pass): '
          f'{us(lambda: K.dots(reduced, J, part, col)):.1f}')
if hasattr(K, 'new_adversary') and sets.fused:
    b = sets._buffers(J + 1, sets.sizes[1] + 1)
    phi = t.features.phi[None]
    Kn = sets.sizes[1]
    args_ = (p, *d._kernel_args, d.initial, L, phi, False, w, b[1], J, b[3], b[4], b[5], b[6],
             b[7], Kn)
    print(f'  a new adversary strategy, kernels.new_adversary: '
          f'{us(lambda: K.new_adversary(*args_)):.1f}')

from aioc_ros.core._blas import one_blas_thread  # noqa: E402


@one_blas_thread
def _nothing():
    return None


_nothing()
print(f'  one_blas_thread around a call that does nothing: '
      f'{1e6 * min(timeit.repeat(_nothing, number=2000, repeat=5)) / 2000:.1f}')
