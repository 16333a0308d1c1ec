"""Per-iteration profile of solve_game: wall time in the phases of an iteration.

    python benchmarks/bench_game_profile.py grid|camera-median|camera-max [--code DIR]

Wraps the compiled passes, the subgame solve, the new-strategy bookkeeping, the rewards
against mixtures and the result's mixtures with timers (exclusive time, about 1 us per call)
and prints microseconds per iteration. ``grid``: the 10 9x9 games of ``bench_speed.py``, 20
times; ``camera-median`` / ``camera-max``: the first training bag at w scale 0.03 (17
iterations) / 0.01 (98-99 iterations), 3 times. ``--code DIR`` profiles another checkout
(e.g. ``git archive REV | tar -x -C DIR``). The Python loop is profiled (``loop='python'`` where
the code has the option): the compiled loop of small dense games has no phases to wrap (see
``bench_game_iteration.py`` for its cost per iteration). Prints figures, asserts nothing.
"""
import sys
import time
from pathlib import Path

_code = sys.argv[sys.argv.index('--code') + 1] if '--code' in sys.argv else None
sys.path.insert(0, str(Path(_code).resolve() if _code else Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import aioc_ros.core.game as G  # noqa: E402
import aioc_ros.core.kernels as K  # noqa: E402
from aioc_ros.core import solve_game  # noqa: E402

acc = {}
stack = []
def wrap(owner, name, label):
    """Replace owner.name by a timer that books its exclusive time under label."""
    f = getattr(owner, name)
    def w(*a, **k):
        t = time.perf_counter(); stack.append(0.0)
        try: return f(*a, **k)
        finally:
            dt = time.perf_counter() - t; child = stack.pop()
            acc[label] = acc.get(label, 0.0) + dt - child
            if stack: stack[-1] += dt
    setattr(owner, name, w)
# The pass's kernel: _backward_pass since the low-rank rewards and successor classes.
wrap(K, '_backward_pass' if hasattr(K, '_backward_pass') else '_backward', 'backward pass')
for n in ('_forward_deterministic', '_forward_stochastic'): wrap(K, n, 'forward pass')
wrap(getattr(G, '_Subgame', G._SubgameLP), 'solve', 'subgame solve')
wrap(G.StrategySets, 'add_learner', 'new strategy: payoff row/column, features')
wrap(G.StrategySets, 'add_adversary', 'new strategy: payoff row/column, features')
wrap(G.StrategySets, 'adversary_reward', 'reward against a mixture')
wrap(G.StrategySets, 'learner_cost', 'reward against a mixture')
wrap(K, 'mixture', 'result: mixture marginals, Markov policy')

kind = sys.argv[1]
if kind == 'grid':
    from aioc_ros.tasks import gridworld
    rng = np.random.default_rng(11)
    theta = rng.uniform(0, 1, gridworld.N_COST_FEATURES)
    tasks = gridworld.make_tasks(rng, 10, theta, size=9, p_demonstrator=0.7, p_learner=0.7)
    games = [((t.demonstrator, t.learner, t.loss, t.features), rng.normal(size=t.features.n_features)) for t in tasks]
    reps = 20
else:
    from aioc_ros.tasks import camera
    from aioc_ros.experiments.camera import ExperimentConfig, load_sequences
    train, _ = load_sequences(ExperimentConfig(n_train=3, n_test=1, progress=False))
    rng = np.random.default_rng(10)
    dm = camera.demonstration_from_sequence(train[0], with_start=True)
    g = (dm.demonstrator, dm.learner, dm.loss, dm.features)
    ws = [s * rng.normal(size=dm.features.n_features) for s in [0.0, 0.01, 0.03, 0.1, 0.3, 1.0]]
    pick = {'camera-median': [2], 'camera-max': [1]}[kind]     # scale 0.03 (17 it), 0.01 (99 it)
    games = [(g, ws[i]) for i in pick]
    reps = 3
import inspect  # noqa: E402
loop_kw = {'loop': 'python'} if 'loop' in inspect.signature(solve_game).parameters else {}
for gm, w in games: solve_game(*gm, w, **loop_kw)
acc.clear()
total = 0.0; its = 0
for _ in range(reps):
    for gm, w in games:
        t = time.perf_counter(); r = solve_game(*gm, w, **loop_kw); total += time.perf_counter() - t; its += r.iterations
n = reps * len(games)
print(f'{kind}: {n} solves, {its / n:.1f} iterations per solve, {1e3 * total / n:.2f} ms per solve, {1e6 * total / its:.0f} us per iteration')
for k, v in sorted(acc.items(), key=lambda x: -x[1]):
    print(f'  {k}: {1e6 * v / its:.0f} us per iteration ({100 * v / total:.0f}%)')
print(f'  rest (setup, bounds, mixtures, Python glue): {1e6 * (total - sum(acc.values())) / its:.0f} us per iteration ({100 * (total - sum(acc.values())) / total:.0f}%)')
