"""The navigation main job through the node's maths (``OnlineTaskAIOC``), without DDS.

    python -m aioc_ros.experiments.navigation_replay --offline [--train-bag B --test-bag B]
        [--out DIR] [--tasks 100 --obstacles 40 --seed 0]

The training bag's messages, converted to arrays as the node's adapters convert them
(:func:`aioc_ros.data.navigation_bags.navigation_messages`), go into
:class:`~aioc_ros.online.OnlineTaskAIOC` in bag order with the bag's receive stamps as the
receive times; finished demonstrations are learned as they close (the node's learning thread,
run inline), so w is learned online. Then, for every test task, its setting (terrain, map,
goal) is sent, the learner is placed at the task's start, and the plan of ``control()`` is
scored exactly as :func:`aioc_ros.experiments.navigation.score` scores the offline methods.
MMP and BC are fitted on the sequences the facade accepted (not on the bag's truth), and so
is the offline Adv (Algorithm 2) the node is compared with.

Without bags, ``--tasks`` training and test tasks with ``--obstacles`` learner-only obstacles
are generated into ``OUT/bags`` with the grid experiment's ``obstacles`` sweep settings (p_m =
1 for demonstrator and learner, 9 x 9, the sweep's seeding: ``aioc-bags navigation``).

The scoring and the table (:func:`compare`, :func:`markdown`, :func:`write_outputs`) take
per-task losses, so the DDS run scores its published plans with the same functions.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..tasks import gridworld as gw
from ..tasks import navigation as nav
from .grid import _ci95
from .navigation import METHODS, REFERENCES, OfflineReference, offline_reference, score_tasks

NODE = 'Node'
BASELINES = ('MMP', 'BC')
REFERENCE_METHODS = ('Adv', 'Adv-LP', 'MMP', 'BC')
WITHIN_ADV = 0.10        # the bar: the node's mean loss within 10% of the offline Adv's


@dataclass
class ReplayResult:
    """The node's per-test-task losses, what it learned, and the offline reference."""

    node_losses: np.ndarray
    weights: np.ndarray
    reference: OfflineReference
    status: dict                       # the facade's status() after the test tasks
    accepted: int                      # demonstrations the facade accepted
    updates: int
    seconds: Dict[str, float] = field(default_factory=dict)


# -- feeding the facade ----------------------------------------------------------------------

def feed_training(online, path: os.PathLike | str) -> List:
    """Every message of a training bag into ``online`` (an OnlineTaskAIOC) in bag order, the
    receive time being the bag's stamp; each finished demonstration is journaled and learned
    before the next message is delivered. Returns the update reports."""
    from ..online.bag_input import feed_navigation_bag

    reports = []
    recv = 0.0

    def learn_finished(now):
        done = online.finished_sequences(now)
        if done:
            reports.append(online.learn(done))

    def after(m, at):
        nonlocal recv
        recv = at
        learn_finished(at)

    feed_navigation_bag(online, path, after)     # as the node's port hands them over
    # The silence after the last message closes the last sequence.
    c = online.config
    learn_finished(recv + c.gap_s + c.marker_grace_s + 1.0)
    return [r for r in reports if r is not None]


def plan_test_tasks(online, path: os.PathLike | str, tasks: Sequence[gw.GridTask]
                    ) -> List[np.ndarray]:
    """The learner marginals (T, S) the facade plans for each test task: the task's setting
    messages from the test bag (its demonstrator poses are not sent), the learner placed at the
    task's start, one ``control()``."""
    from ..data.navigation_bags import MARKER_TOPIC, POSE_TOPIC, navigation_messages

    settings: List[list] = []
    for m in navigation_messages(path):
        if m.topic == MARKER_TOPIC and str(m.value).startswith('begin'):
            settings.append([])
        elif m.topic not in (MARKER_TOPIC, POSE_TOPIC) and settings:
            settings[-1].append(m)
    if len(settings) != len(tasks):
        raise ValueError(f'{path}: {len(settings)} tasks on the topics, {len(tasks)} in '
                         f'the sidecar')
    out = []
    for msgs, x in zip(settings, tasks):
        recv = 0.0
        for m in msgs:
            recv = m.timestamp_ns * 1e-9
            if not online.on_setting(m.input, m.value, recv):
                raise ValueError(f'{path}: test setting {m.input} refused: '
                                 f'{online.rejections.snapshot()}')
        geometry = online.demonstrations.setting.geometry
        start = nav.cell_to_world(geometry, np.array([x.start]))[0]
        online.on_learner_pose(start, recv)
        cmd = online.control(recv)
        if cmd is None:
            raise RuntimeError(f'no plan for a test task (status {online.status()})')
        out.append(np.asarray(cmd.plan.marginals))
    return out


def replay_offline(train_bag: os.PathLike | str, test_bag: os.PathLike | str, *,
                   config=None, state_file: str = '', seed: int = 0) -> ReplayResult:
    """The whole job: online learning from the training bag, plans on the test bag's tasks,
    and the offline reference (Adv, Adv-LP, MMP, BC) on the accepted sequences."""
    from ..data.navigation_bags import read_navigation_bag
    from ..online import OnlineTaskAIOC, TaskLearnerConfig

    test = read_navigation_bag(test_bag)
    if test.tasks is None:
        raise ValueError(f'{test_bag}: no tasks.npz sidecar, so no truth to score against')
    task = test.task
    if config is None:
        config = TaskLearnerConfig(task='navigation', task_parameters=dict(
            size=task.size, p_demonstrator=task.parameters['p_demonstrator'],
            p_learner=task.parameters['p_learner']))
    seconds = {}
    online = OnlineTaskAIOC(None, config, state_file=state_file, seed=seed)
    try:
        t0 = time.perf_counter()
        reports = feed_training(online, train_bag)
        seconds['online learning'] = time.perf_counter() - t0
        if reports:
            took = np.array([r.seconds for r in reports])
            seconds.update({'update median': float(np.median(took)),
                            'update max': float(took.max()),
                            'last update': float(took[-1])})
        t0 = time.perf_counter()
        marginals = plan_test_tasks(online, test_bag, test.tasks)
        seconds['plans'] = time.perf_counter() - t0
        node = score_tasks(test.tasks, marginals)
        accepted = list(online.learner.sequences)
        weights = online.learner.current_weights()
        status = online.status()
    finally:
        online.close()
    t0 = time.perf_counter()
    ref = offline_reference(accepted, test.tasks, online.task, methods=REFERENCE_METHODS)
    seconds['offline reference'] = time.perf_counter() - t0
    return ReplayResult(node, weights, ref, status, len(accepted), int(status['updates']),
                        seconds)


# -- scoring, table, outputs (shared with the DDS run) ---------------------------------------

def compare(node_losses: np.ndarray, reference: OfflineReference) -> dict:
    """The node's losses against the reference's, as plain data (summary.json): mean ± 95% CI
    of every method, paired differences node - MMP and node - BC, and the node against the
    offline Adv, with the bar's verdicts."""
    node = np.asarray(node_losses, float)
    order = [m for m in METHODS + REFERENCES if m in reference.losses] + \
        [m for m in reference.losses if m not in METHODS + REFERENCES]
    methods = {NODE: node, **{m: np.asarray(reference.losses[m], float) for m in order}}
    n = node.size
    for m, v in methods.items():
        if v.shape != (n,):
            raise ValueError(f'{m}: {v.shape[0]} losses, the node has {n}')
    out = {'n_test': int(n),
           'methods': {m: {'mean': float(v.mean()), 'ci95': _ci95(v)} for m, v in
                       methods.items()},
           'paired': {}}
    for b in BASELINES + ('Adv', 'Adv-LP'):
        if b in methods:
            d = node - methods[b]
            out['paired'][f'{NODE} - {b}'] = {'mean': float(d.mean()), 'ci95': _ci95(d)}
    bar = {}
    for b in BASELINES:
        p = out['paired'].get(f'{NODE} - {b}')
        if p is not None:
            bar[f'beats {b}'] = bool(p['mean'] + p['ci95'] < 0)
    if 'Adv' in methods:
        adv = float(methods['Adv'].mean())
        rel = float(node.mean() / adv - 1.0)
        out['node_vs_adv'] = {'adv_mean': adv, 'relative': rel}
        bar[f'within {WITHIN_ADV:.0%} of Adv'] = bool(rel <= WITHIN_ADV)
    out['bar'] = bar
    return out


def markdown(summary: dict) -> str:
    """The table: mean ± 95% CI per method, paired differences, node vs offline Adv."""
    lines = ['| method | mean loss ± 95% CI |', '|---|---|']
    for m, v in summary['methods'].items():
        lines.append(f'| {m} | {v["mean"]:.3f} ± {v["ci95"]:.3f} |')
    lines.append('')
    lines.append(f'| paired over {summary["n_test"]} test tasks | mean ± 95% CI |')
    lines.append('|---|---|')
    for k, v in summary['paired'].items():
        lines.append(f'| {k} | {v["mean"]:+.3f} ± {v["ci95"]:.3f} |')
    if 'node_vs_adv' in summary:
        a = summary['node_vs_adv']
        lines.append('')
        lines.append(f'{NODE} vs offline Adv: {summary["methods"][NODE]["mean"]:.3f} vs '
                     f'{a["adv_mean"]:.3f} ({a["relative"]:+.1%})')
    lines.append('Bar: ' + ', '.join(f'{k}: {"yes" if ok else "NO"}'
                                     for k, ok in summary['bar'].items()))
    return '\n'.join(lines) + '\n'


def figure(summary: dict, path: os.PathLike | str, title: str = '') -> None:
    """Bars of every method's mean loss with its 95% CI (the node's first)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = list(summary['methods'])
    mu = [summary['methods'][m]['mean'] for m in names]
    ci = [summary['methods'][m]['ci95'] for m in names]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.bar(names, mu, yerr=ci, capsize=4,
           color=['tab:red' if m == NODE else 'tab:gray' for m in names])
    ax.set_ylabel('expected loss per test task')
    ax.set_title(title or f'navigation, {summary["n_test"]} test tasks (mean ± 95% CI)',
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(out: os.PathLike | str, summary: dict, node_losses: np.ndarray,
                  reference: OfflineReference, command: str, extra: Optional[dict] = None
                  ) -> None:
    """``summary.json`` (the summary, per-task losses, the command), ``table.md`` and
    ``navigation_replay.png`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = {**summary, 'command': command, **(extra or {}),
            'losses': {NODE: [float(v) for v in node_losses],
                       **{m: [float(v) for v in L] for m, L in reference.losses.items()}}}
    (out / 'summary.json').write_text(json.dumps(data, indent=1, sort_keys=False) + '\n')
    (out / 'table.md').write_text(markdown(summary))
    figure(summary, out / 'navigation_replay.png', f'`{command}`')


def main(argv: Optional[Sequence[str]] = None) -> int:
    import shlex
    import sys

    from ..data.navigation_bags import generate_navigation_bags

    ap = argparse.ArgumentParser(prog='python -m aioc_ros.experiments.navigation_replay',
                                 description=__doc__.split('\n')[0])
    ap.add_argument('--offline', action='store_true', required=True,
                    help='feed the bags straight into OnlineTaskAIOC (no DDS)')
    ap.add_argument('--train-bag')
    ap.add_argument('--test-bag')
    ap.add_argument('--out', default='results/navigation_replay')
    ap.add_argument('--tasks', type=int, default=100, help='generated: tasks per bag')
    ap.add_argument('--obstacles', type=int, default=40, help='generated: learner-only ones')
    ap.add_argument('--seed', type=int, default=0, help='generated: the bags\' seed')
    args = ap.parse_args(argv)
    if bool(args.train_bag) != bool(args.test_bag):
        ap.error('--train-bag and --test-bag go together')
    command = 'python -m aioc_ros.experiments.navigation_replay ' + shlex.join(
        sys.argv[1:] if argv is None else list(argv))
    t0 = time.perf_counter()
    if args.train_bag:
        train_bag, test_bag = args.train_bag, args.test_bag
    else:
        train_bag, test_bag = generate_navigation_bags(Path(args.out) / 'bags', args.tasks,
                                                       args.obstacles, args.seed)
    res = replay_offline(train_bag, test_bag)
    summary = compare(res.node_losses, res.reference)
    seconds = {**res.seconds, 'total': time.perf_counter() - t0}
    print(f'{res.accepted} demonstrations accepted, {res.updates} online updates, '
          f'box bound {res.status["settings/lp_bound"]:g} '
          f'({res.status["settings/lp_bound/source"]}); rejected {res.status["rejected_total"]}; '
          + ', '.join(f'{k} {v:.2g} s' for k, v in seconds.items()))
    print(markdown(summary))
    write_outputs(args.out, summary, res.node_losses, res.reference, command,
                  {'weights': [float(v) for v in res.weights], 'accepted': res.accepted,
                   'updates': res.updates, 'seconds': seconds,
                   'lp_bound': res.status['settings/lp_bound'],
                   'selection': {k: v for k, v in res.status.items()
                                 if k.startswith('selection/')}})
    print(f'wrote {args.out}/summary.json, table.md, navigation_replay.png')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
