"""The navigation main job through DDS: the learner node learns w online from a training bag,
then plans the test tasks it is sent, scored as the grid experiment scores.

    bash run.sh --task navigation [--tasks 100 --obstacles 40 --seed 0] [--train-rate 4]
                                  [--out results/navigation] [--domain-id 58]

(``run.sh`` runs ``python -m aioc_ros.experiments.replay``, which hands ``--task navigation``
here.) Everything runs as separate processes over DDS on localhost, in a domain of its own:

1. Bags: ``--tasks`` training and test tasks with ``--obstacles`` learner-only obstacles,
   generated with the fixed ``--seed`` as the offline job generates them
   (:func:`aioc_ros.data.navigation_bags.generate_navigation_bags`: the grid experiment's
   obstacles sweep, so the offline Adv here is ``aioc-grid``'s figure for the setting).
2. ``learner -p task:=navigation`` and ``player navigation_train``: the node cuts the
   demonstrations at their markers and settings and re-fits w after each (the one-LP fit);
   we wait, watching /diagnostics, until every one is learned.
3. Test tasks, one at a time, from this process: the test bag's terrain, map and goal messages
   (its recorded CDR bytes), then the learner's start pose on /learner/pose (re-sent at 10 Hz:
   a pose older than ``stale_s`` is not planned from), until a /learner/plan made after them
   starts at the start cell; the /learner/policy that follows it is the node's plan. Its state
   marginals under the learner's dynamics (exactly what the node solved for) are scored with
   :func:`aioc_ros.experiments.navigation.score_tasks`.
4. The node is stopped (SIGINT); the demonstrations it accepted are read back from its journal,
   and the offline reference (Adv, Adv-LP, MMP, BC) is fitted on them --
   :func:`aioc_ros.experiments.navigation.offline_reference`, the offline job's -- so MMP and
   BC see the same stream the node received.

Output (``--out``): ``summary.json`` (table, paired differences, the bar's verdicts, per-task
losses, timings, the command), ``table.md``, ``navigation_replay.png``, and the logs.
"""
from __future__ import annotations

import argparse
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from ..nodes.background import BackgroundNode
from ..online.journal import journal_folder
from ..tasks import navigation as nav
from .navigation_replay import REFERENCE_METHODS, compare, markdown, write_outputs
from .dds import (ROOT, parameter_overrides, start_learner, start_player, stop, wait_for_log,
                  wait_until)

DEFAULT_OUT = ROOT / 'results' / 'navigation'


class NavigationClient(BackgroundNode):
    """This process's node: sends test settings and poses, receives plans, policies, w and
    diagnostics of the learner."""

    def __init__(self, domain_id: int):
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import OccupancyGrid, Path as PathMsg
        from std_msgs.msg import Float64MultiArray
        import msg_adapters as ma
        from ..nodes.learner import QOS_LATCHED, QOS_OUTPUT
        from ..nodes.ports.navigation import QOS_SETTING
        super().__init__('navigation_main_job', domain_id)
        self._ma = ma
        self.plans: List[tuple] = []       # (receive time, stamp, (H, 4) poses)
        self.policies: List[tuple] = []    # (receive time, (H, S, A))
        self.weights: Optional[np.ndarray] = None
        n = self.node
        self.watch_learner_diagnostics()
        n.create_subscription(PathMsg, '/learner/plan', self._on_plan, QOS_OUTPUT)
        n.create_subscription(Float64MultiArray, '/learner/policy', self._on_policy, QOS_LATCHED)
        n.create_subscription(Float64MultiArray, '/learner/weights', self._on_weights,
                              QOS_LATCHED)
        # Latched, as the node subscribes to them (transient local: a volatile publisher
        # would not match).
        self.pubs = {'/navigation/terrain': n.create_publisher(Float64MultiArray,
                                                               '/navigation/terrain', QOS_LATCHED),
                     '/learner/map': n.create_publisher(OccupancyGrid, '/learner/map',
                                                        QOS_LATCHED),
                     '/navigation/goal': n.create_publisher(PoseStamped, '/navigation/goal',
                                                            QOS_SETTING),
                     '/learner/pose': n.create_publisher(PoseStamped, '/learner/pose',
                                                         QOS_SETTING)}
        self.start()

    def _on_plan(self, msg):
        poses = self._ma.poses_from_path(msg)
        with self._lock:
            self.plans.append((time.monotonic(), self._ma.stamp_to_seconds(msg.header.stamp),
                               poses))

    def _on_policy(self, msg):
        p = self._ma.array_from_multiarray(msg)
        with self._lock:
            self.policies.append((time.monotonic(), p))

    def _on_weights(self, msg):
        w = self._ma.array_from_multiarray(msg)
        with self._lock:
            self.weights = w

    def publish(self, topic: str, msg) -> None:
        self.pubs[topic].publish(msg)

    def plan_for(self, start_xy: np.ndarray, after_stamp: float, horizon: int,
                 pose_msg, timeout: float = 60.0) -> Optional[np.ndarray]:
        """The policy of the first plan stamped after ``after_stamp`` that starts at
        ``start_xy`` and spans ``horizon`` steps (re-sending the learner pose meanwhile)."""
        end = time.monotonic() + timeout
        found_at = None
        while time.monotonic() < end:
            with self._lock:
                if found_at is None:
                    for recv, stamp, poses in self.plans:
                        if stamp >= after_stamp and poses.shape[0] == horizon \
                                and np.allclose(poses[0, 1:3], start_xy, atol=1e-6):
                            found_at = recv
                            break
                if found_at is not None:
                    # The policy of that plan is published right after it, from the same tick.
                    later = [p for (r, p) in self.policies if r >= found_at
                             and p.shape[0] == horizon]
                    if later:
                        return later[0]
            pose_msg.header.stamp = self._ma.seconds_to_stamp(time.time())
            self.publish('/learner/pose', pose_msg)
            time.sleep(0.1)
        return None


def _test_settings(test_bag: Path) -> list:
    """Per test task, the (topic, CDR bytes) of its terrain, map and goal, in bag order."""
    from ..data.bags import iter_raw
    from ..data.navigation_bags import GOAL_TOPIC, MAP_TOPIC, MARKER_TOPIC, TERRAIN_TOPIC
    from ..data.navigation_bags import _deserialize, _typestore
    ts = _typestore()
    out: list = []
    for m in iter_raw(test_bag, topics=[MARKER_TOPIC, TERRAIN_TOPIC, MAP_TOPIC, GOAL_TOPIC]):
        if m.topic == MARKER_TOPIC:
            if str(_deserialize(ts, test_bag, m).data).startswith('begin'):
                out.append([])
        elif out:
            out[-1].append((m.topic, bytes(m.data)))
    return out


def run(out: Path, *, n_tasks: int = 100, n_obstacles: int = 40, seed: int = 0,
        train_rate: float = 4.0, domain_id: int = 58, learner_params: Optional[dict] = None,
        command: str = 'bash run.sh --task navigation', log=print) -> dict:
    """The whole job; returns the summary (with ``_extra``: counts, timings) and writes the
    files."""
    from rclpy.serialization import deserialize_message
    from nav_msgs.msg import OccupancyGrid
    import msg_adapters as ma
    from ..data.navigation_bags import read_navigation_bag, generate_navigation_bags
    from ..online import OnlineTaskAIOC

    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    train_bag, test_bag = generate_navigation_bags(out / 'bags', n_tasks, n_obstacles, seed)
    test = read_navigation_bag(test_bag)
    train = read_navigation_bag(train_bag)
    task = test.task
    horizon = task.horizon
    settings = _test_settings(Path(test_bag))
    if len(settings) != len(test.tasks):
        raise RuntimeError(f'{test_bag}: {len(settings)} tasks on the topics, '
                           f'{len(test.tasks)} in the sidecar')
    state = out / 'learner_state.npz'
    if state.exists():
        state.unlink()
    shutil.rmtree(journal_folder(str(state)), ignore_errors=True)    # this run's stream only
    params = {'task': 'navigation', 'state_file': str(state), 'policy_period': 0.01,
              'navigation.p_learner': float(task.parameters['p_learner']),
              'navigation.p_demonstrator': float(task.parameters['p_demonstrator']),
              **(learner_params or {})}
    procs, client = [], None
    node_losses, rc = None, None
    seconds = {}
    try:
        learner = start_learner(domain_id, params, out / 'learner.log')
        procs.append(learner)
        if not wait_for_log(out / 'learner.log', 'learner up', 60):
            raise RuntimeError(f'learner did not start: {(out / "learner.log").read_text()}')
        client = NavigationClient(domain_id)
        if not wait_until(lambda: client.diag(), 60):
            raise RuntimeError('learner did not come up (no /diagnostics within 60 s)')
        # Phase 1: online learning from the training bag.
        player = start_player(domain_id, Path(train_bag), train_rate, out / 'player_train.log')
        procs.append(player)
        player.wait()

        def learned() -> bool:
            d = client.diag()
            return (int(d.get('open_sequence_frames', 1)) == 0
                    and int(d.get('pending_updates', 1)) == 0
                    and int(d.get('demonstrations', 0)) > 0
                    and int(d.get('journal_entries', -1)) == int(d.get('demonstrations', 0)))
        done = wait_until(learned, 1200, 0.5)
        time.sleep(2.0)                    # a diagnostics period: nothing more arrives
        done = done and learned()
        d = client.diag()
        seconds['training'] = time.monotonic() - t0
        log(f'[navigation] training: {d.get("demonstrations")} demonstrations of '
            f'{len(train.sequences)} in the bag, {d.get("updates")} updates, '
            f'{d.get("frames_accepted")} poses, rejected {d.get("rejected_total")}, lp_bound '
            f'{d.get("settings/lp_bound")} ({seconds["training"]:.0f} s)')
        if not done:
            raise RuntimeError(f'training did not finish: {d}')
        # Phase 2: the test tasks, one at a time.
        t1 = time.monotonic()
        marginals = []
        for k, (msgs, x) in enumerate(zip(settings, test.tasks)):
            geometry = None
            for topic, data in msgs:
                client.publish(topic, data)
                if topic == '/learner/map':
                    m = ma.map_from_occupancy_grid(deserialize_message(data, OccupancyGrid))
                    geometry = nav.map_geometry(task.size, m.resolution, m.origin)
                time.sleep(0.01)           # in order: the goal after the map (bag docstring)
            start = nav.cell_to_world(geometry, np.array([x.start]))[0]
            pose = ma.pose_to_msg(start[0], start[1], 0.0, time.time())
            sent = time.time()
            policy = client.plan_for(start, sent, horizon, pose)
            if policy is None:
                raise RuntimeError(f'test task {k}: no plan from the node ({client.diag()})')
            # The marginals the node solved for: its policy under the learner's dynamics.
            marginals.append(x.learner.marginals(policy))
        seconds['test'] = time.monotonic() - t1
        d = client.diag()
        node_weights = client.weights
        rc = stop(learner)
    finally:
        for proc in procs:                 # never leave a process behind
            stop(proc, 10.0)
        if client is not None:
            client.close()
    from .navigation import offline_reference, score_tasks
    node_losses = score_tasks(test.tasks, marginals)
    # The stream the node received, as it accepted it: its journal (and its w).
    from ..online import TaskLearnerConfig
    config = TaskLearnerConfig(task='navigation', task_parameters=dict(
        p_learner=float(task.parameters['p_learner']),
        p_demonstrator=float(task.parameters['p_demonstrator'])), learn=False)
    online = OnlineTaskAIOC(None, config, state_file=str(state))
    try:
        accepted = list(online.learner.sequences)
        saved_w = online.learner.current_weights()
    finally:
        online.close()
    t2 = time.monotonic()
    ref = offline_reference(accepted, test.tasks, task, methods=REFERENCE_METHODS)
    seconds['offline reference'] = time.monotonic() - t2
    seconds['total'] = time.monotonic() - t0
    summary = compare(node_losses, ref)
    extra = {'weights': [float(v) for v in (node_weights if node_weights is not None
                                             else saved_w)],
             'weights_match_journal_model': bool(node_weights is not None
                                                 and np.allclose(node_weights, saved_w)),
             'accepted': len(accepted), 'bag_demonstrations': len(train.sequences),
             'updates': int(d.get('updates', 0)), 'rejected_total': int(d.get('rejected_total', 0)),
             'rejected': {k: int(v) for k, v in d.items() if k.startswith('rejected/')},
             'lp_bound': d.get('settings/lp_bound'), 'learner_exit_status': rc,
             'solve_time_median_ms': float(d.get('solve_time_median_ms', 'nan')),
             'seconds': seconds, 'train_rate': train_rate,
             'bags': {'train': str(train_bag), 'test': str(test_bag), 'tasks': n_tasks,
                      'obstacles': n_obstacles, 'seed': seed}}
    write_outputs(out, summary, node_losses, ref, command, extra)
    summary['_extra'] = extra
    return summary


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='run.sh --task navigation',
                                 description=__doc__.split('\n')[0])
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    ap.add_argument('--tasks', type=int, default=100, help='training and test tasks (each)')
    ap.add_argument('--obstacles', type=int, default=40, help='learner-only obstacles')
    ap.add_argument('--seed', type=int, default=0, help="the bags' seed")
    ap.add_argument('--train-rate', type=float, default=4.0, help='player rate, training bag')
    ap.add_argument('--domain-id', type=int, default=58, help='ROS_DOMAIN_ID of this run')
    ap.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                    help='extra learner parameter (repeatable)')
    a = ap.parse_args(argv)
    params = parameter_overrides(a.param, ap.error)
    command = 'bash run.sh --task navigation ' + shlex.join(
        sys.argv[1:] if argv is None else list(argv))
    summary = run(a.out, n_tasks=a.tasks, n_obstacles=a.obstacles, seed=a.seed,
                  train_rate=a.train_rate, domain_id=a.domain_id, learner_params=params,
                  command=command)
    extra = summary.pop('_extra')
    print(f'\n{extra["accepted"]} demonstrations accepted by the node (of '
          f'{extra["bag_demonstrations"]} in the bag), {extra["updates"]} online updates, '
          f'lp_bound {extra["lp_bound"]}, rejected inputs {extra["rejected_total"]} '
          f'{extra["rejected"]}; '
          + ', '.join(f'{k} {v:.0f} s' for k, v in extra['seconds'].items()))
    print(markdown(summary))
    print(f'published w equals the model saved with the journal: '
          f'{extra["weights_match_journal_model"]}; learner exit status '
          f'{extra["learner_exit_status"]}')
    print(f'wrote {a.out}/summary.json, table.md, navigation_replay.png')
    return 0 if extra['learner_exit_status'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
