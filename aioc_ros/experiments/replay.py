"""The main job: the learner node learns from the training bag, then steers on the test bag.

Everything runs as separate processes over DDS on localhost, in a domain of its own:

1. ``learner`` (learn on, state file in the output folder) + ``player bags/basketball_train
   --clock``: the node cuts the 23 demonstrations at their markers and updates w after each
   (the one-LP fit of the set by default); we wait (watching /diagnostics) until every demonstration is learned, then
   stop it with SIGINT; it has saved w and the demonstration set.
2. ``learner`` again (learn off: the same weights for every test sequence, as a fixed model) +
   ``player bags/basketball_test --clock`` (real time by default): the node reloads its state
   and publishes a command and a planned horizon at 10 Hz (sim time); this process records
   them.
3. Evaluation per test frame: the learner camera's pan is the latest plan made before the
   frame in the same sequence, followed to the frame (the camera executes the plan between
   ticks); the first frames of a sequence, before its first plan, are the start pan (Adv_SL and
   LS_MI start from the human's first angle, LS_C too). Squared (deg^2) and absolute (deg) loss
   per frame against the human's recorded pan. LS_C and LS_MI are fitted on the training bag
   and run causally (frame by frame, each prediction from past inputs only) on the same test
   stream, on X_t and, when the node's ``game_state_window`` (fixed, or chosen by the node
   from its demonstrations) is above 1, on the same window.

``--offline`` runs the node's maths in this process without DDS (:func:`run_offline`).

Output (``--out``, default results/replay/): ``summary.csv`` (the losses, then the node's
settings in force and the validation losses it chose them by), ``summary.json`` (the same and
each test sequence's loss per method, ``_sequences``), ``frames.csv`` (per test frame),
``commands.png`` (commands vs the human's pan on three test sequences), ``losses.png`` (per-frame
loss over the test bag), and the learner's MCAP recording of the test phase.

    python -m aioc_ros.experiments.replay [--train-rate 4] [--test-rate 1] [--out DIR]
    python -m aioc_ros.experiments.replay --task navigation [...]   # aioc_ros.experiments.navigation_dds
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..baselines import regression as reg
from ..data.bags import iter_raw, read_demonstrations, read_sequences
from ..tasks.camera.sequences import CameraSequence
from ..online.bag_input import feed_camera_bag
from ..online.journal import journal_folder
from ..tasks import camera
from ..nodes.background import BackgroundNode
# (the main jobs' process helpers; re-exported: tests and benchmarks take them from here)
from .dds import (ROOT, dds_env, parameter_overrides, start_learner, start_player, stop,  # noqa: F401
                  wait_for_log, wait_until)

TRAIN_BAG = ROOT / 'bags' / 'basketball_train'
TEST_BAG = ROOT / 'bags' / 'basketball_test'
FRAME_RATE = 60.0
# Two pans are the same when they differ by less than this (deg): a plan through DDS is sent in
# radians, so the node's pans come back rounded by the conversion (about 1e-14 deg).
PAN_EQUAL_DEG = 1e-9


# -- ground truth from the bag: stamped frames cut at markers ----------------------------------

@dataclass
class StampedSequence:
    name: str
    stamps: np.ndarray       # (T,) header stamps, s
    pan_deg: np.ndarray      # (T,)
    game_state: np.ndarray   # (T, 14)


def stamped_sequences(bag: Path) -> List[StampedSequence]:
    """The bag's sequences with the operator frames' header stamps (what the learner answers)."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    plain = read_sequences(bag)
    stamps, pans = [], []
    for m in iter_raw(bag, ['/operator/joint_states']):
        msg = ts.deserialize_cdr(m.data, m.msgtype)
        stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        pans.append(np.degrees(msg.position[list(msg.name).index('camera_pan')]))
    stamps, pans = np.asarray(stamps), np.asarray(pans)
    out, i = [], 0
    for seq in plain:
        # read_sequences keeps the bag order; match each sequence's frames by its pan values.
        T = len(seq)
        j = i
        while j + T <= pans.size and not np.allclose(pans[j:j + T], seq.pan_deg, atol=1e-6):
            j += 1
        if j + T > pans.size:
            raise RuntimeError(f'{bag}: cannot align sequence {seq.name} with its frames')
        out.append(StampedSequence(seq.name, stamps[j:j + T], seq.pan_deg, seq.game_state))
        i = j + T
    return out


# -- the learner camera's pan per frame from its plans -----------------------------------------

def executed_pan(seq: StampedSequence, plans: Sequence[tuple]) -> np.ndarray:
    """Pan per frame of a camera that follows the latest plan (stamp, offsets, pans).

    Plans are (stamp, time_from_start (H,), pan (H,)) with points from the frame after the stamp.
    """
    start = float(np.clip(np.rint(seq.pan_deg[0]), -30, 30))
    out = np.full(seq.stamps.size, start)
    inside = [p for p in plans if seq.stamps[0] - 1e-6 <= p[0] <= seq.stamps[-1] + 1e-6]
    if not inside:
        return out
    plan_stamps = np.asarray([p[0] for p in inside])
    for k, t in enumerate(seq.stamps):
        j = int(np.searchsorted(plan_stamps, t - 1e-6)) - 1     # latest plan strictly before
        if j < 0:
            continue
        stamp, offsets, pan = inside[j]
        i = int(np.clip(np.searchsorted(offsets, t - stamp - 1e-6), 0, pan.size - 1))
        out[k] = pan[i]
    return out


def learner_camera_limits(config) -> Optional[reg.CameraLimits]:
    """The node's learner camera (a :class:`~aioc_ros.online.LearnerConfig`'s ``max_speed``,
    ``max_accel``, ``pan_min``/``pan_max``) as the regressions' projection limits; None when
    it is the human's camera. (Slip has no counterpart: a projection is deterministic.)"""
    limits = reg.CameraLimits(max_speed=float(config.max_speed),
                              max_accel=float(config.max_accel) if config.max_accel else None,
                              pan_limits=(float(config.pan_min), float(config.pan_max)))
    return None if limits == reg.CameraLimits() else limits


def baselines(train: Sequence[CameraSequence], test: Sequence[StampedSequence],
              window: int = 1, limits: Optional[reg.CameraLimits] = None) -> Dict[str, list]:
    """LS_C and LS_MI fitted on the training bag, run causally on each test sequence.

    With ``window`` > 1 (the node's ``game_state_window``) also on the same causal window mean
    of X the node's features use, so that the node is compared on equal input as well. With
    ``limits`` (the node's learner camera, :func:`learner_camera_limits`) both are projected
    onto that camera, as the camera experiment does for its learner cameras: every method is
    then scored against the human with the body the node has.
    """
    out = {}
    for K in ([1] if window <= 1 else [1, window]):
        tr = [replace(s, game_state=camera.window_mean(s.game_state, K)) for s in train]
        ls, mi = reg.fit_ls(tr), reg.fit_ls_mi(tr)
        tag = '' if K == 1 else f' (window {K})'
        out[f'LS_C{tag}'], out[f'LS_MI{tag}'] = [], []
        for s in test:
            X = camera.window_mean(s.game_state, K)
            out[f'LS_C{tag}'].append(reg.predict_ls_c(ls, X, limits or reg.CameraLimits(),
                                                      start_pan=s.pan_deg[0]))
            out[f'LS_MI{tag}'].append(reg.predict_ls_mi(mi, X, s.pan_deg[0], limits))
    return out


def learner_config(params: Optional[dict] = None):
    """The :class:`aioc_ros.online.LearnerConfig` a learner started with ``params`` (``-p``
    values, strings allowed) runs: config/learner.yaml, overridden by ``params``."""
    from ..online import LearnerConfig
    import yaml
    values = {}
    path = ROOT / 'config' / 'learner.yaml'
    if path.is_file():
        values = dict((yaml.safe_load(path.read_text()) or {}).get('/**', {})
                      .get('ros__parameters', {}))
    from ..online.config import SELECTABLE
    defaults = LearnerConfig()
    for k, v in (params or {}).items():
        # (state_file, record, ... are the node's own: not part of the maths)
        if not hasattr(defaults, k) and k not in _NODE_ONLY_PARAMETERS:
            raise ValueError(f'learner parameter {k!r}: no such parameter')
        values[k] = yaml.safe_load(v) if isinstance(v, str) else v   # '60' -> 60, 'true' -> True
    for k, v in values.items():
        if not hasattr(defaults, k) or k in SELECTABLE or isinstance(getattr(defaults, k), tuple):
            continue     # 'auto' or a number, lists: LearnerConfig converts, validate() refuses
        want = type(getattr(defaults, k))
        if want is float and isinstance(v, int) and not isinstance(v, bool):
            values[k] = v = float(v)
        if not isinstance(v, want) or (want is int and isinstance(v, bool)):
            raise ValueError(f'learner parameter {k!r}: expected {want.__name__}, got {v!r}')
    config = LearnerConfig.from_dict(values)
    reason = config.validate()
    if reason:
        raise ValueError(f'learner parameters: {reason}')
    return config


# Parameters of the node's glue only. The offline path ticks on frames, as the node's
# 'input' trigger does.
_NODE_ONLY_PARAMETERS = {'use_sim_time', 'state_file', 'record', 'policy_period',
                         'diagnostics_period', 'control_trigger', 'settle_after_s'}


# -- processes over DDS ------------------------------------------------------------------------

class Monitor(BackgroundNode):
    """An rclpy node in this process: diagnostics, commands and plans of the learner."""

    def __init__(self, domain_id: int):
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        import msg_adapters as ma
        from ..nodes.learner import QOS_OUTPUT
        super().__init__('replay_monitor', domain_id)
        self._ma = ma
        self.commands: List[tuple] = []      # (wall time, stamp, pan deg)
        self.plans: List[tuple] = []         # (stamp, offsets, pan)
        self.weights: Optional[np.ndarray] = None   # the latest /learner/weights
        self.watch_learner_diagnostics()
        from std_msgs.msg import Float64MultiArray
        from ..nodes.learner import QOS_LATCHED
        self.node.create_subscription(Float64MultiArray, '/learner/weights', self._on_weights,
                                      QOS_LATCHED)
        self.node.create_subscription(JointState, '/camera/pan_command', self._on_cmd, QOS_OUTPUT)
        self.node.create_subscription(JointTrajectory, '/camera/planned_trajectory',
                                      self._on_plan, QOS_OUTPUT)
        self.start()

    def _on_weights(self, msg):
        w = np.asarray(msg.data, float)
        with self._lock:
            self.weights = w

    def _on_cmd(self, msg):
        r = self._ma.pan_from_joint_state(msg)
        with self._lock:
            self.commands.append((time.monotonic(), r.stamp, r.pan_deg))

    def _on_plan(self, msg):
        p = self._ma.plan_from_trajectory(msg)
        with self._lock:
            self.plans.append((p.stamp, p.time_from_start, p.pan_deg))

    def clear(self):
        with self._lock:
            self.commands, self.plans = [], []
        self.forget_diag()


def check_bags(train_bag: Path, test_bag: Path) -> tuple:
    """Both bags' sequences, or a BagError that says what is wrong with one (before any
    process starts)."""
    return (read_demonstrations(train_bag, min_sequences=1, role='the training bag'),
            read_demonstrations(test_bag, min_sequences=1, role='the test bag'))


def run(out: Path, *, train_rate: float = 4.0, test_rate: float = 1.0, domain_id: int = 57,
        learner_params: Optional[dict] = None, train_bag: Path = TRAIN_BAG,
        test_bag: Path = TEST_BAG, log=print) -> dict:
    """Both phases and the evaluation; returns the summary (and writes the files)."""
    out.mkdir(parents=True, exist_ok=True)
    state = out / 'learner_state.npz'
    if state.exists():
        state.unlink()
    # ... and its journal of demonstrations: each run learns from this run's training bag only.
    shutil.rmtree(journal_folder(str(state)), ignore_errors=True)
    train_seqs, _ = check_bags(train_bag, test_bag)
    test_seqs = stamped_sequences(test_bag)
    # The one-LP fit for the w updates: at this data size (23 sequences) it finds a much better
    # w than the same time of subgradient steps (docs/main-job.md); -p update_method:=subgradient
    # runs the online Algorithm 2 steps instead.
    base = {'use_sim_time': True, 'state_file': str(state), 'update_method': 'lp',
            **(learner_params or {})}
    t0 = time.monotonic()
    procs: List[subprocess.Popen] = []
    monitor = None
    try:
        # Phase 1: learning from the training bag.
        learner = start_learner(domain_id, {**base, 'learn': True}, out / 'learner_train.log')
        procs.append(learner)
        # Join the domain after the learner: a subscriber that was there first did not always
        # get its data (observed with Fast DDS from the wheels on this machine).
        wait_for_log(out / 'learner_train.log', 'learner up', 60)
        monitor = Monitor(domain_id)
        if not wait_until(lambda: monitor.diag(), 60):
            raise RuntimeError('learner did not come up (no /diagnostics within 60 s)')
        player = start_player(domain_id, train_bag, train_rate, out / 'player_train.log')
        procs.append(player)
        n_train = len(train_seqs)
        player.wait()

        def settled() -> bool:
            # The node says so: every demonstration learned, the last choice on all of them.
            d = monitor.diag()
            return (int(d.get('demonstrations', 0)) >= n_train
                    and d.get('learning/settled') == 'True')
        done = wait_until(settled, 1800, 0.5)
        d = monitor.diag()
        # The w it settled on (latched, published after the update that settled it).
        wait_until(lambda: monitor.weights is not None, 10)
        with monitor._lock:
            weights = None if monitor.weights is None else monitor.weights.copy()
        log(f'[replay] training: {d.get("demonstrations")} demonstrations, {d.get("updates")} '
            f'updates, {d.get("frames_accepted")} frames, rejected {d.get("rejected_total")}, '
            f'settled {d.get("learning/settled")} ({time.monotonic() - t0:.0f} s)')
        frames = sum(len(s) for s in train_seqs)
        received = int(d.get('received/operator', frames))
        if received < frames:
            log(f'[replay] the node received {received} of the bag\'s {frames} operator frames: '
                f'{frames - received} lost in transport (it fell behind by more than its input '
                f'queues), so its demonstrations and w are not the offline ones')
        settings = settings_of(d)
        rc_train = stop(learner)
        if not done:
            raise RuntimeError(f'training did not settle: {d}')
        # The model file the node saved after that update is the w it published, exactly.
        from ..online.store import ModelStore
        saved = ModelStore(str(state)).load(list(camera.FEATURE_NAMES)).weights
        if weights is not None and not np.array_equal(weights, saved):
            log('[replay] warning: the last /learner/weights differs from the saved model')
        weights = saved
        # Phase 2: the fixed learned model steers on the test bag.
        monitor.close()
        monitor = None
        record = out / 'learner_test.mcap'
        learner = start_learner(domain_id, {**base, 'learn': False, 'record': str(record)},
                                out / 'learner_test.log')
        procs.append(learner)
        wait_for_log(out / 'learner_test.log', 'learner up', 60)
        monitor = Monitor(domain_id)
        if not wait_until(lambda: monitor.diag(), 60):
            raise RuntimeError('learner did not come up for the test phase')
        d = monitor.diag()
        log(f'[replay] test: learner reloaded {d.get("persistence_detail")}')
        t1 = time.monotonic()
        player = start_player(domain_id, test_bag, test_rate, out / 'player_test.log')
        procs.append(player)
        player.wait()
        time.sleep(1.0)
        d = monitor.diag()
        rc_test = stop(learner)
        test_wall = time.monotonic() - t1
        with monitor._lock:
            commands = list(monitor.commands)
            plans = sorted(monitor.plans, key=lambda p: p[0])
    finally:
        for proc in procs:          # never leave a process behind, whatever happened
            stop(proc, 10.0)
        if monitor is not None:
            monitor.close()
    for name, rc in (('training', rc_train), ('test', rc_test)):
        if rc != 0:
            log(f'[replay] warning: learner exit status {rc} after the {name} phase')

    summary, preds = evaluate(train_seqs, test_seqs, plans,
                              int(float(settings['settings/game_state_window'])),
                              learner_camera_limits(learner_config(learner_params)))
    summary['_settings'] = settings
    summary['_weights'] = [float(v) for v in weights] if weights is not None else []
    # Achieved control rate in sim time: commands per second of bag time while frames flowed.
    stamps = np.asarray([c[1] for c in commands])
    gaps = np.diff(stamps) if stamps.size > 1 else np.zeros(0)
    gaps = gaps[(gaps > 0) & (gaps < 0.5)]          # within sequences, in frame (sim) time
    summary['_run'] = {'commands': len(commands), 'plans': len(plans),
                       'control_rate_hz': 1.0 / float(np.mean(gaps)) if gaps.size else 0.0,
                       'test_frames': int(sum(s.stamps.size for s in test_seqs)),
                       'test_sequences': len(test_seqs),
                       'test_wall_s': test_wall,
                       'total_wall_s': time.monotonic() - t0,
                       'solve_time_median_ms': float(d.get('solve_time_median_ms', 'nan')),
                       'solve_time_p99_ms': float(d.get('solve_time_p99_ms', 'nan')),
                       'command_latency_p99_ms': float(d.get('command_latency_p99_ms', 'nan')),
                       'rejected_total': int(d.get('rejected_total', 0))}
    # The same test phase without DDS, on the model this node learned (its state file and
    # journal): the commands are a function of the stamped inputs, so the node's must be these.
    twin = run_test_phase_offline_on(state, learner_config({'update_method': 'lp',
                                                        **(learner_params or {})}), test_bag)
    node_pan = np.concatenate(preds['Adv_SL (online node)'])
    twin_pan = np.concatenate([executed_pan(s, twin) for s in test_seqs])
    human = np.concatenate([s.pan_deg for s in test_seqs])
    summary['_run']['offline_test_phase'] = {
        'squared': float(np.mean((twin_pan - human) ** 2)), 'commands': len(twin),
        'frames_differing': int(np.sum(np.abs(twin_pan - node_pan) > PAN_EQUAL_DEG))}
    _write(out, summary, test_seqs, preds)
    _plot(out, test_seqs, preds)
    return summary


def run_test_phase_offline_on(state: Path, config, test_bag: Path) -> list:
    """The plans of the test phase run without DDS on the model saved in ``state`` (a node's
    state file and its journal; copied, so that they stay as the node left them), with learning
    off: :func:`run_test_phase`."""
    import tempfile
    from ..online import OnlineAIOC
    with tempfile.TemporaryDirectory(prefix='replay_twin_') as tmp:
        copy = Path(tmp) / state.name
        shutil.copy(state, copy)
        if Path(journal_folder(str(state))).is_dir():
            shutil.copytree(journal_folder(str(state)), journal_folder(str(copy)))
        on = OnlineAIOC(replace(config, learn=False), state_file=str(copy))
        try:
            plans, _ = run_test_phase(on, config, test_bag)
        finally:
            on.close()
    return plans


def run_test_phase(on, config, test_bag: Path) -> tuple:
    """The test bag into ``on`` (an :class:`~aioc_ros.online.OnlineAIOC`) as the node's port
    takes it, and after each message every tick it queued answered (:meth:`OnlineAIOC.control`:
    the frames chosen by stamp, each sequence's first and then every
    ``frame_rate / control_rate``-th, each planned from the inputs up to its stamp), as the
    node's planning thread answers them: ``(plans, commands)``, plans as :func:`executed_pan`
    takes them."""
    plans, commands = [], []

    def tick(m, recv):
        while on.pending_ticks():
            cmd = on.control(recv)
            if cmd is None:
                return
            pan = cmd.plan.output.positions[:, 0]
            plans.append((cmd.stamp, np.arange(1, pan.size) / config.frame_rate, pan[1:]))
            commands.append(cmd)
    feed_camera_bag(on, test_bag, tick)
    return plans, commands


def settings_of(status: dict) -> dict:
    """The settings in force and the last selection's validation losses, from the node's
    ``/diagnostics`` values (or :meth:`OnlineAIOC.status`)."""
    return {k: v for k, v in status.items() if k.startswith(('settings/', 'selection/'))}


def evaluate(train: Sequence[CameraSequence], test: Sequence[StampedSequence],
             plans: Sequence[tuple], window: int = 1,
             limits: Optional[reg.CameraLimits] = None):
    """Loss per frame of the camera that follows ``plans`` and of the causal baselines
    (projected onto ``limits``, the node's learner camera, when given):
    ``(summary, predictions)``, summary[method] = {'squared': deg^2, 'absolute': deg}."""
    preds = {'Adv_SL (online node)': [executed_pan(s, plans) for s in test],
             **baselines(train, test, window, limits)}
    human = np.concatenate([s.pan_deg for s in test])
    summary = {}
    for name, p in preds.items():
        e = np.concatenate(p) - human
        summary[name] = {'squared': float(np.mean(e ** 2)), 'absolute': float(np.mean(np.abs(e)))}
    summary['_sequences'] = sequence_losses(test, preds)
    return summary, preds


def sequence_losses(test: Sequence[StampedSequence], preds: dict) -> dict:
    """Each test sequence's loss per frame, per method: what paired comparisons between methods
    need (one bag is one sample of sequences). ``{'names', 'frames', 'squared': {method: [..]},
    'absolute': {..}}``; the frame-weighted mean of a method's list is its summary figure."""
    out = {'names': [s.name for s in test], 'frames': [int(s.stamps.size) for s in test],
           'squared': {}, 'absolute': {}}
    for name, p in preds.items():
        errors = [np.asarray(q) - s.pan_deg for q, s in zip(p, test)]
        out['squared'][name] = [float(np.mean(e ** 2)) for e in errors]
        out['absolute'][name] = [float(np.mean(np.abs(e))) for e in errors]
    return out


# -- the same maths without DDS ----------------------------------------------------------------

def run_offline(out: Path, *, learner_params: Optional[dict] = None,
                train_bag: Path = TRAIN_BAG, test_bag: Path = TEST_BAG, log=print) -> dict:
    """The node's mathematics (:class:`aioc_ros.online.OnlineAIOC`) fed the bags' frames in
    this process: deterministic, no DDS, no timing.

    The bags' messages arrive at their bag times, as the node's camera port takes them
    (:func:`~aioc_ros.online.bag_input.feed_camera_bag`); training learns w once
    over the whole set (what the node's last update does); the test phase is
    :func:`run_test_phase` (every tick queued by stamp answered after each message, as the node's
    planning thread answers them). The evaluation is the DDS run's.
    """
    from ..online import OnlineAIOC
    out.mkdir(parents=True, exist_ok=True)
    config = learner_config({**(learner_params or {}), 'learn': True})
    train_seqs, _ = check_bags(train_bag, test_bag)
    t0 = time.monotonic()
    cutter = OnlineAIOC(config)
    try:
        feed_camera_bag(cutter, train_bag)    # the bag's messages as the node's port takes them
        demonstrations = cutter.finished_sequences(float('inf'))
    finally:
        cutter.close()
    on = train_offline(config, demonstrations)
    log(f'[replay --offline] training: {len(on.learner.sequences)} demonstrations, settled '
        f'({time.monotonic() - t0:.0f} s)')
    # A second node for the test phase, as in the DDS run: it starts from the learned state.
    learned = on.learner
    on.close()
    on = OnlineAIOC(replace(config, learn=False))
    on.learner.set_state(learned.weights, learned.accumulator, learned.updates, learned.sequences,
                         settings=learned.settings)
    weights = on.learner.current_weights()
    window = on.learner.in_force()['game_state_window']
    test_seqs = stamped_sequences(test_bag)
    plans, commands = run_test_phase(on, config, test_bag)
    stamps = np.asarray([c.stamp for c in commands])
    gaps = np.diff(stamps) if stamps.size > 1 else np.zeros(0)
    gaps = gaps[(gaps > 0) & (gaps < 0.5)]          # within sequences, in frame time
    summary, preds = evaluate(train_seqs, test_seqs, plans, window,
                              learner_camera_limits(config))
    summary['_settings'] = settings_of(on.status())
    summary['_weights'] = [float(v) for v in weights]
    solve = np.asarray([c.plan.solve_time for c in commands])
    summary['_run'] = {'commands': len(commands), 'plans': len(plans),
                       'control_rate_hz': 1.0 / float(np.mean(gaps)) if gaps.size else 0.0,
                       'test_frames': int(sum(s.stamps.size for s in test_seqs)),
                       'test_sequences': len(test_seqs),
                       'total_wall_s': time.monotonic() - t0,
                       'solve_time_median_ms': 1e3 * float(np.median(solve)),
                       'solve_time_p99_ms': 1e3 * float(np.percentile(solve, 99)),
                       'rejected_total': on.rejections.total}
    _write(out, summary, test_seqs, preds)
    _plot(out, test_seqs, preds)
    return summary


def train_offline(config, demonstrations: Sequence[CameraSequence]):
    """An :class:`~aioc_ros.online.OnlineAIOC` that has learned ``demonstrations`` as the node
    does: the scheduled update after them (``learn``), then the quiet step (``settle``) -- the
    calls the node's learning thread makes (the schedule, online/schedule.py, makes the result
    the same whatever the batching). The caller closes it."""
    from ..online import OnlineAIOC
    on = OnlineAIOC(config)
    try:
        if demonstrations:
            on.learn(list(demonstrations))
            on.settle()
    except BaseException:
        on.close()
        raise
    return on


def _write(out: Path, summary: dict, test: Sequence[StampedSequence], preds: dict) -> None:
    # Everything in the summary, per-sequence losses included, for scripts (summary.csv is the
    # table people read).
    (out / 'summary.json').write_text(json.dumps(summary, indent=1, default=_plain))
    with open(out / 'summary.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['method', 'squared_loss_deg2', 'absolute_loss_deg'])
        for k, v in summary.items():
            if not k.startswith('_'):
                w.writerow([k, f'{v["squared"]:.3f}', f'{v["absolute"]:.3f}'])
        # The node's settings (fixed or chosen) and the validation losses they were chosen by.
        settings = summary.get('_settings', {})
        if settings:
            w.writerow([])
            w.writerow(['setting', 'value'])
            for k, v in settings.items():
                w.writerow([k, v])
    with open(out / 'frames.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        names = list(preds)
        w.writerow(['sequence', 'stamp', 'human_pan_deg'] + [f'{n} pan_deg' for n in names])
        for i, s in enumerate(test):
            for k in range(s.stamps.size):
                w.writerow([s.name, f'{s.stamps[k]:.4f}', f'{s.pan_deg[k]:.3f}']
                           + [f'{preds[n][i][k]:.3f}' for n in names])


def _plain(value):
    """numpy scalars and arrays (settings, diagnostics) as JSON values."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _plot(out: Path, test: Sequence[StampedSequence], preds: dict) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    colors = {'Adv_SL (online node)': '#2ca02c', 'LS_C': '#888888', 'LS_MI': '#8c564b'}
    colors.update({k: ('#1f77b4' if k.startswith('LS_C') else '#ff7f0e') for k in preds
                   if k.startswith('LS_') and 'window' in k})
    show = [0, len(test) // 2, len(test) - 1]
    fig, axes = plt.subplots(len(show), 1, figsize=(10, 2.6 * len(show)), sharex=False)
    for ax, i in zip(np.atleast_1d(axes), show):
        s = test[i]
        t = s.stamps - s.stamps[0]
        ax.plot(t, s.pan_deg, 'k', lw=2, label='human')
        for n, p in preds.items():
            ax.plot(t, p[i], color=colors.get(n), lw=1.2, label=n)
        ax.set_ylabel('pan (deg)')
        ax.set_title(s.name, fontsize=9)
    np.atleast_1d(axes)[0].legend(fontsize=8, ncol=4)
    np.atleast_1d(axes)[-1].set_xlabel('time in sequence (s)')
    fig.tight_layout()
    fig.savefig(out / 'commands.png', dpi=110)
    plt.close(fig)

    human = np.concatenate([s.pan_deg for s in test])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    for n, p in preds.items():
        e = np.concatenate(p) - human
        a1.plot(e ** 2, color=colors.get(n), lw=0.6,
                label=f'{n}: mean {np.mean(e ** 2):.1f} deg^2')
        a2.plot(np.abs(e), color=colors.get(n), lw=0.6,
                label=f'{n}: mean {np.mean(np.abs(e)):.2f} deg')
    a1.set_ylabel('squared loss (deg^2)')
    a2.set_ylabel('absolute loss (deg)')
    a2.set_xlabel('test frame (23 sequences, concatenated)')
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'losses.png', dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    # `run.sh --task navigation ...`: the navigation main job (its own options).
    for k, a in enumerate(args):
        task = a.partition('=')[2] if a.startswith('--task=') else (
            args[k + 1] if a == '--task' and k + 1 < len(args) else None)
        if task is not None:
            rest = args[:k] + args[k + (1 if a.startswith('--task=') else 2):]
            if task == 'navigation':
                from .navigation_dds import main as navigation_main
                return navigation_main(rest)
            if task != 'camera':
                print(f"replay: error: --task: 'camera' or 'navigation', got {task!r}",
                      file=sys.stderr)
                return 2
            argv = rest
            break
    p = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n\n')[0])
    p.add_argument('--out', type=Path, default=ROOT / 'results' / 'replay')
    p.add_argument('--train-rate', type=float, default=4.0, help='player rate, training bag')
    p.add_argument("--test-rate", type=float, default=1.0,
                   help="player rate, test bag (1 = real time: the 10 Hz control the node is for)")
    p.add_argument('--domain-id', type=int, default=57, help='ROS_DOMAIN_ID of this run')
    p.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                   help='extra learner parameter (repeatable)')
    p.add_argument('--offline', action='store_true',
                   help='the node\'s maths in this process, without DDS (deterministic)')
    p.add_argument('--train-bag', type=Path, default=TRAIN_BAG,
                   help='bag the node learns from (default: the bundled basketball_train)')
    p.add_argument('--test-bag', type=Path, default=TEST_BAG,
                   help='bag the node steers on (default: the bundled basketball_test)')
    a = p.parse_args(argv)
    params = parameter_overrides(a.param, p.error)
    try:
        learner_config(params)
    except ValueError as e:
        p.error(str(e))
    try:
        # Users' own bags: say what is wrong with one before starting anything.
        check_bags(a.train_bag, a.test_bag)
    except ValueError as e:             # BagError
        print(f'replay: error: {e}', file=sys.stderr)
        return 2
    bags = dict(train_bag=a.train_bag, test_bag=a.test_bag)
    if a.offline:
        summary = run_offline(a.out, learner_params=params, **bags)
    else:
        summary = run(a.out, train_rate=a.train_rate, test_rate=a.test_rate,
                      domain_id=a.domain_id, learner_params=params, **bags)
    r = summary.pop('_run')
    settings = summary.pop('_settings', {})
    weights = summary.pop('_weights', [])
    summary.pop('_sequences', None)       # (in summary.json)
    print(f'\nTest bag {a.test_bag} ({r["test_frames"]} frames, {r["test_sequences"]} '
          f'sequences), loss per frame against the human pan:')
    print(f'  {"method":24s} {"squared (deg^2)":>16s} {"absolute (deg)":>15s}')
    for k, v in summary.items():
        print(f'  {k:24s} {v["squared"]:16.2f} {v["absolute"]:15.3f}')
    print(f'  commands: {r["commands"]}, control rate {r["control_rate_hz"]:.2f} Hz (sim time), '
          f'plan solve median {r["solve_time_median_ms"]:.1f} ms / p99 '
          f'{r["solve_time_p99_ms"]:.1f} ms, rejected inputs {r["rejected_total"]}')
    twin = r.get('offline_test_phase')
    if twin is not None:
        print(f'  the test phase without DDS on the model this node learned: '
              f'{twin["squared"]:.2f} deg^2, {twin["commands"]} commands; frames where the '
              f'node\'s pan differs from it: {twin["frames_differing"]} of {r["test_frames"]}')
    print(f'  wall time {r["total_wall_s"]:.0f} s; figures in {a.out}/commands.png, losses.png')
    print('w of the settled model (full precision):')
    print('  ' + ' '.join(repr(float(v)) for v in weights))
    print('The node\'s settings (validation losses: deg^2 per frame on its held-out '
          'demonstrations):')
    for k, v in settings.items():
        print(f'  {k:40s} {v:.3f}' if isinstance(v, float) else f'  {k:40s} {v}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
