"""The offline reference of the navigation task: AIOC, MMP and BC on navigation bags.

    python -m aioc_ros.experiments.navigation TRAIN_BAG TEST_BAG [--methods Adv MMP BC]

What the node-based main job compares against: w fitted with the core on the
training bag's demonstrations *as the node cuts them* (poses -> cells through the navigation
task, the setting from the latched topics), then every method executed under the learner's
dynamics (its slip and its own obstacles) on the test bag's tasks and scored exactly as the
grid experiment scores (:mod:`aioc_ros.experiments.grid`): ``sum_t md_true[t] . L ml[t]`` with
the demonstrator's true marginals from the bag's sidecar and L the normalised Euclidean cell
distance. Method settings are the grid experiment's (:class:`grid.Settings`), so on bags from
``aioc-bags navigation`` the figures are comparable with ``aioc-grid``'s obstacles sweep.

BC learns from the pose stream's actions (the direction of each move), all a stream shows;
with the default p_m = 1 they are the demonstrator's true actions.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from typing import Dict, Optional, Sequence

import numpy as np

from ..tasks import gridworld as gw
from ..tasks.base import DemonstrationSequence
from ..tasks.navigation import NavigationTask, actions_from_states
from .grid import Settings, _ci95, aggregate, paired

METHODS = ('Adv', 'Adv-LP', 'MMP', 'BC')
REFERENCES = ('Oracle', 'TrueCost')


def score(task: gw.GridTask, learner_marginals: np.ndarray) -> float:
    """The grid experiment's exact expected loss of learner marginals on a task."""
    return task.loss.expected(task.demonstrator_marginals, learner_marginals)


def score_tasks(test: Sequence[gw.GridTask], learner_marginals) -> np.ndarray:
    """(n,) :func:`score` of each test task's learner marginals -- every method's scoring, the
    offline ones' and the node's (``learner_marginals``: one (T, S) array per task, or a
    function of the task that returns it)."""
    if callable(learner_marginals):
        return np.array([score(x, learner_marginals(x)) for x in test])
    out = [score(x, m) for x, m in zip(test, learner_marginals)]
    if len(out) != len(test):
        raise ValueError(f'score_tasks: {len(out)} marginals for {len(test)} test tasks')
    return np.array(out)


@dataclass
class OfflineReference:
    """Per-test-task exact losses of each method (and references), fitted weights, times."""

    losses: Dict[str, np.ndarray]
    weights: Dict[str, np.ndarray] = field(default_factory=dict)
    fit_time: Dict[str, float] = field(default_factory=dict)
    info: Dict[str, dict] = field(default_factory=dict)

    def mean(self, method: str) -> float:
        return float(np.mean(self.losses[method]))

    def ci95(self, method: str) -> float:
        return _ci95(self.losses[method])

    def task_rows(self, value='navigation') -> list:
        """Rows in the grid experiment's ``test_losses.csv`` shape (for its aggregate/paired)."""
        return [dict(sweep='navigation', value=value, seed=0, method=m, task=i, loss=float(v))
                for m, L in self.losses.items() for i, v in enumerate(L)]

    def paired(self, a: str, b: str) -> tuple:
        """(mean, 95% CI, n) of the per-task difference ``loss_a - loss_b``."""
        return next(iter(paired(self.task_rows(), a, b).values()))


def offline_reference(train: Sequence[DemonstrationSequence], test: Sequence[gw.GridTask],
                      task: NavigationTask, settings: Optional[Settings] = None,
                      methods: Sequence[str] = ('Adv', 'MMP', 'BC')) -> OfflineReference:
    """Fit on ``train`` (sequences with their settings), score on ``test`` (tasks with truth).

    ``Adv`` is the core's Algorithm 2 fit (:func:`aioc_ros.core.fit`), ``Adv-LP`` its one-LP
    fit (what the node's ``update_method: lp`` runs); both predict with the learner's
    equilibrium per test task. References: ``Oracle`` (the learner's best response to the
    true demonstrator marginals, a lower bound) and ``TrueCost`` (planning the true cost).
    """
    from ..baselines.bc import bc_policy, fit_bc
    from ..baselines.mmp import fit_mmp, mmp_policy
    from ..core import fit, fit_lp, predict

    st = settings or Settings()
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f'methods: unknown {sorted(unknown)}; known: {METHODS}')
    if not train or not test:
        raise ValueError('offline_reference: needs training sequences and test tasks')
    N = task.size
    demos = [task.demonstration(s) for s in train]
    states = [task.states(s) for s in train]
    procs = [d.demonstrator for d in demos]
    feats = [d.features for d in demos]
    out = OfflineReference({})
    T, S = test[0].horizon, N * N
    out.losses['Oracle'] = score_tasks(test, lambda x: x.learner.marginals(
        x.learner.best_response(x.loss.learner_cost(x.demonstrator_marginals),
                                maximize=False).policy))
    out.losses['TrueCost'] = score_tasks(test, lambda x: x.learner.marginals(
        x.learner.best_response(np.broadcast_to(x.cost, (T, S)), maximize=False).policy))

    def adv(name, res):
        out.weights[name], out.fit_time[name] = res.weights, res.fit_time
        out.info[name] = dict(iterations=res.iterations, objective=res.objective,
                              message=res.message)
        out.losses[name] = score_tasks(test, lambda x: predict(
            res.weights, x.demonstrator, x.learner, x.loss, x.features,
            tol=st.solve_tol).learner_marginals)

    if 'Adv' in methods:
        adv('Adv', fit(demos, l2=st.adv_l2, step_size=st.adv_step, max_iter=st.adv_iter,
                       solve_tol=st.solve_tol))
    if 'Adv-LP' in methods:
        adv('Adv-LP', fit_lp(demos, bound=st.adv_lp_bound))
    if 'MMP' in methods:
        res = fit_mmp(procs, feats, states, task.loss(), l2=st.mmp_l2, step_size=st.mmp_step,
                      max_iter=st.mmp_iter)
        out.weights['MMP'], out.fit_time['MMP'] = res.weights, res.fit_time
        out.losses['MMP'] = score_tasks(test, lambda x: x.learner.marginals(mmp_policy(
            res.weights, x.learner, x.features).policy))
    if 'BC' in methods:
        t0 = time.perf_counter()
        model = fit_bc(procs, feats, states, [actions_from_states(N, s) for s in states],
                       [gw.relative_keys(N, s.setting.target) for s in train])
        out.weights['BC'], out.fit_time['BC'] = model.weights, time.perf_counter() - t0
        out.losses['BC'] = score_tasks(test, lambda x: x.learner.marginals(bc_policy(
            model, x.learner, x.features, gw.relative_keys(N, x.target))))
    return out


def markdown(ref: OfflineReference, value='') -> str:
    """One table: mean ± 95% CI per method, and paired Adv differences."""
    agg = aggregate(ref.task_rows(value))
    names = [m for m in METHODS + REFERENCES if m in ref.losses]
    lines = ['| method | mean loss ± 95% CI | fit time (s) |', '|---|---|---|']
    for m in names:
        mu, ci, _ = agg[('navigation', str(value), m)]
        ft = ref.fit_time.get(m)
        lines.append(f'| {m} | {mu:.4f} ± {ci:.4f} | {"" if ft is None else f"{ft:.2f}"} |')
    adv = next((m for m in ('Adv', 'Adv-LP') if m in ref.losses), None)
    for other in ('MMP', 'BC'):
        if adv and other in ref.losses:
            d, ci, n = ref.paired(adv, other)
            lines.append(f'\n{adv} − {other} (paired over {n} test tasks): {d:+.4f} ± {ci:.4f}')
    return '\n'.join(lines) + '\n'


def main(argv: Optional[Sequence[str]] = None) -> int:
    from ..data.navigation_bags import read_navigation_bag

    ap = argparse.ArgumentParser(prog='python -m aioc_ros.experiments.navigation',
                                 description=__doc__.split('\n')[0])
    ap.add_argument('train', help='training bag (aioc-bags navigation ... navigation_train)')
    ap.add_argument('test', help='test bag with its tasks.npz sidecar')
    ap.add_argument('--methods', nargs='+', choices=METHODS, default=['Adv', 'MMP', 'BC'])
    args = ap.parse_args(argv)
    train, test = read_navigation_bag(args.train), read_navigation_bag(args.test)
    if test.tasks is None:
        raise SystemExit(f'{args.test}: no tasks.npz sidecar, so no truth to score against')
    t0 = time.perf_counter()
    ref = offline_reference(train.sequences, test.tasks, train.task, methods=args.methods)
    obstacles = float(np.mean([t.obstacles.sum() for t in test.tasks]))
    print(f'{len(train.sequences)} training, {len(test.tasks)} test tasks, '
          f'{train.task.size} x {train.task.size}, {obstacles:g} learner-only obstacles, '
          f'p_m {train.task.parameters["p_demonstrator"]:g} (demonstrator), '
          f'{train.task.parameters["p_learner"]:g} (learner); {time.perf_counter() - t0:.0f} s')
    print(markdown(ref, obstacles))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
