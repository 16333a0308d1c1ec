"""The learner node: bad inputs, parameters, persistence, recording, signals, DDS end to end.

In-process tests call the node's callbacks directly (no spinning needed for what they check);
process tests run ``python -m aioc_ros.nodes.learner`` over DDS on localhost in domains 51-54.
"""
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)

import msg_adapters as ma  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

from aioc_ros.experiments.replay import dds_env, stop, wait_for_log, wait_until  # noqa: E402
from aioc_ros.nodes import learner as learner_mod  # noqa: E402
from aioc_ros.nodes.background import BackgroundNode  # noqa: E402
from aioc_ros.nodes.learner import find_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.ros


DOMAIN = 50               # the in-process tests' context (conftest)


def test_bad_inputs_are_counted_dropped_and_the_node_survives(learner_node):
    node = learner_node()
    bad_game = [Float64MultiArray(data=[0.0] * 3),
                Float64MultiArray(data=[float('nan')] * 14)]
    wrong_layout = ma.game_state_to_msg(np.zeros(14))
    wrong_layout.layout.dim[0].label = 'rgb'
    bad_game.append(wrong_layout)
    for m in bad_game:
        node.port.on_game_state(m)
    node.port.on_game_state(ma.game_state_to_msg(np.full(14, 0.5)))
    bad_joint = [JointState(name=['tilt'], position=[0.0]),
                 JointState(name=['camera_pan'], position=[]),
                 JointState(name=['camera_pan'], position=[float('inf')]),
                 ma.joint_state_from_pan(50.0, 0.0, 10.0)]
    for m in bad_joint:
        node.port.on_operator(m)
    node.port.on_operator(ma.joint_state_from_pan(1.0, 0.0, 10.0))
    node.port.on_operator(ma.joint_state_from_pan(1.0, 0.0, 9.0))          # backwards
    node.port.on_operator(ma.joint_state_from_pan(1.0, 0.0, 10.0001))      # burst
    node.port.on_marker(String(data='rewind'))
    node.port.on_camera(JointState(name=['camera_pan'], position=[0.0, 1.0]))
    counts = node.online.rejections.snapshot()
    assert counts == {'game_state/wrong_size': 1, 'game_state/non_finite': 1,
                      'game_state/bad_layout': 1, 'operator/unknown_joint': 1,
                      'operator/wrong_size': 1, 'operator/non_finite': 1,
                      'operator/angle_out_of_range': 1, 'operator/timestamp_backwards': 1,
                      'operator/burst': 1, 'marker/unknown_marker': 1,
                      'camera/wrong_size': 1}
    # Still alive: good frames are accepted and a command comes out.
    node.port.on_operator(ma.joint_state_from_pan(1.0, 0.0, 10.0 + 1 / 60))
    assert node.online.demonstrations.frames_accepted == 2
    # The sequence's first frame queued a tick: the node's planning thread or this call
    # answers it.
    start = time.monotonic()
    while node.online.plans == 0 and time.monotonic() - start < 30.0:
        if node.online.pending_ticks():
            node.online.control(time.monotonic())
        time.sleep(0.01)
    assert node.online.plans >= 1
    status = node.online.status()
    assert status['rejected_total'] == 11
    assert status['rejected/operator/burst'] == 1


def test_parameters_bad_values_refused_with_reason_good_ones_rebuild_the_model(learner_node):
    node = learner_node()
    r = node.set_parameters_atomically([Parameter('pan_min', value=10),
                                        Parameter('pan_max', value=5)])  # crossed limits
    assert not r.successful and 'pan_min' in r.reason
    r = node.set_parameters([Parameter('control_rate', value=55.0),
                             Parameter('frame_rate', value=30.0)])[1]
    assert not r.successful                                          # read-only
    r = node.set_parameters([Parameter('max_speed', value=7)])[0]   # outside its range
    assert not r.successful
    r = node.set_parameters([Parameter('learner_model', value='magic')])[0]
    assert not r.successful and 'learner_model' in r.reason
    r = node.set_parameters([Parameter('state_file', value='/tmp/x.npz')])[0]  # read-only
    assert not r.successful
    assert node.online.planner.task.learner_options['max_speed'] == 2
    r = node.set_parameters([Parameter('max_speed', value=1), Parameter('slip', value=0.1),
                             Parameter('pan_min', value=-20)])
    assert all(x.successful for x in r)
    opts = node.online.planner.task.learner_options
    assert opts['max_speed'] == 1 and opts['slip'] == 0.1 and opts['pan_limits'] == (-20, 30)
    r = node.set_parameters([Parameter('control_rate', value=20.0)])[0]
    assert r.successful and node.control_timer.timer_period_ns == int(1e9 / 20.0)


def test_control_ticks_on_the_due_input_or_on_the_timer_as_configured(learner_node, monkeypatch):
    """control_trigger 'input' (default): the operator frame that queues a tick (chosen by
    stamp: the sequence's first frame, then every sixth) starts it and its latency is measured
    from it; the timer does not tick. 'timer': inputs do not tick, the timer does. Anything
    else is refused with the reason."""
    node = learner_node()
    assert node.get_parameter('control_trigger').value == 'input'
    requests = []

    def request(now, wall):          # the planning thread: every queued tick answered
        requests.append(wall)
        while node.online.pending_ticks():
            node.online.control(time.monotonic())
    monkeypatch.setattr(node, '_request_tick', request)
    clock = {'t': 200.0}
    monkeypatch.setattr(node, 'now', lambda: clock['t'])
    ticked = []
    for k in range(60):                                   # 1 s of frames at 60 Hz
        clock['t'] = 200.0 + k / 60
        node.port.on_game_state(ma.game_state_to_msg(np.full(14, 0.2)))
        n = len(requests)
        node.port.on_operator(ma.joint_state_from_pan(1.0, 0.0, clock['t']))
        if len(requests) > n:
            ticked.append(k)
            assert requests[-1] == node._last_input_wall  # latency from the triggering frame
    # The first game state ticks (no operator yet); then the sequence's first operator frame
    # and every 6th after it.
    assert len(requests) == 11, len(requests)
    assert ticked == list(range(0, 60, 6)), ticked
    node._on_control()
    assert len(requests) == 11                            # the timer only closes sequences
    r = node.set_parameters([Parameter('control_trigger', value='sometimes')])[0]
    assert not r.successful and 'control_trigger' in r.reason
    assert node.set_parameters([Parameter('control_trigger', value='timer')])[0].successful
    node.port.on_game_state(ma.game_state_to_msg(np.full(14, 0.2)))
    node.port.on_operator(ma.joint_state_from_pan(1.0, 0.0, 202.0))
    assert len(requests) == 11
    node._on_control()
    assert len(requests) == 12


def test_settings_take_auto_or_a_number_and_refuse_anything_else_with_the_reason(learner_node):
    node = learner_node(game_state_window=60)         # -p game_state_window:=60
    assert node.online.config.game_state_window == 60
    assert node.online.learner.in_force()['game_state_window'] == 60
    for name, value, message in [('game_state_window', 'often', "'auto' or a whole number"),
                                 ('game_state_window', 2.5, "'auto' or a whole number"),
                                 ('lp_bound', -3.0, "'auto' or a positive number"),
                                 ('game_forecast', 'linear', "'auto', 'hold' or 'ridge'"),
                                 ('selection_from', 1, None)]:
        r = node.set_parameters([Parameter(name, value=value)])[0]
        assert not r.successful and (message is None or message in r.reason), (name, r)
    r = node.set_parameters([Parameter('game_state_window', value='auto'),
                             Parameter('lp_bound', value=3),
                             Parameter('game_forecast', value='ridge'),
                             Parameter('selection_windows', value=[1, 30])])
    assert all(x.successful for x in r), r
    c = node.online.config
    assert (c.game_state_window, c.lp_bound, c.game_forecast) == ('auto', 3.0, 'ridge')
    assert c.candidates('game_state_window') == (1, 30)
    values = node.online.status()
    assert values['settings/game_state_window/source'] == 'not yet chosen'
    assert values['settings/lp_bound'] == 3.0
    assert values['settings/lp_bound/source'] == 'fixed'


def test_restart_reloads_persisted_state_and_sets_a_corrupt_file_aside(learner_node,
                                                                       feed_camera_sequence,
                                                                       tmp_path):
    state = tmp_path / 'learner.npz'
    node = learner_node(state_file=str(state), min_frames=20, steps_per_demonstration=1)
    feed_camera_sequence(node.port, 40)
    node._on_control()            # the tick hands finished sequences to the worker
    for s in node.online.finished_sequences(time.monotonic() + 10.0):
        node._work.put(s)
    assert wait_until(lambda: node.online.learner.updates >= 1 and state.exists(), 60)
    w = node.online.learner.current_weights()
    node.destroy_node()
    again = learner_node(state_file=str(state))
    assert again.online.persistence['status'] == 'loaded'
    np.testing.assert_array_equal(again.online.learner.current_weights(), w)
    assert len(again.online.learner.sequences) == 1
    assert again.online.status()['journal'] == '1 loaded, 0 relearned, 0 set aside'
    again.destroy_node()
    state.write_bytes(b'\x00garbage')
    third = learner_node(state_file=str(state))
    assert third.online.persistence['status'] == 'corrupt'
    assert list(tmp_path.glob('learner.npz.corrupt-*'))
    # The demonstration is in the journal: back, to be relearned from w = 0.
    assert len(third.online.learner.sequences) == 1 and third.online.relearn_pending == 1
    third._on_diagnostics()       # reported as a warning, not a crash


def test_recording_is_readable_back(learner_node, feed_camera_sequence, tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    rec = tmp_path / 'rec.mcap'
    node = learner_node(record=str(rec))
    feed_camera_sequence(node.port, 20)
    node._control(time.monotonic(), None)
    node._on_diagnostics()
    node.destroy_node()
    assert rec.exists() and not Path(str(rec) + '.partial').exists()
    topics = {}
    for m in read_ros2_messages(str(rec)):
        topics.setdefault(m.channel.topic, []).append(m.ros_msg)
    assert len(topics['/game/state']) == 20 and len(topics['/operator/joint_states']) == 20
    assert [m.data for m in topics['/demonstration/marker']] == ['begin s1', 'end s1']
    cmd = topics['/camera/pan_command'][0]
    assert list(cmd.name) == ['camera_pan'] and len(cmd.position) == 1
    assert len(topics['/camera/planned_trajectory'][0].points) == 29
    assert topics['/diagnostics'][0].status[0].name == 'learner: aioc'
    assert [d.label for d in topics['/learner/policy'][0].layout.dim] == ['time', 'state', 'action']


def test_config_found_in_source_tree_and_in_an_install(tmp_path, monkeypatch):
    assert find_config() == str(ROOT / 'config' / 'learner.yaml')
    prefix = tmp_path / 'install'
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'aioc_ros').touch()
    cfg = prefix / 'share' / 'aioc_ros' / 'config'
    cfg.mkdir(parents=True)
    (cfg / 'learner.yaml').write_text('/**:\n  ros__parameters: {}\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert find_config() == str(cfg / 'learner.yaml')
    argv = learner_mod._argv_with_config(['learner', '--ros-args', '-p', 'horizon:=9'])
    assert argv[:4] == ['learner', '--ros-args', '--params-file', str(cfg / 'learner.yaml')]
    assert argv[-2:] == ['-p', 'horizon:=9']


def _start(domain, log, *params):
    args = [sys.executable, '-m', 'aioc_ros.nodes.learner', '--ros-args']
    for p in params:
        args += ['-p', p]
    proc = subprocess.Popen(args, env=dds_env(domain), stdout=open(log, 'w'),
                            stderr=subprocess.STDOUT, cwd=str(ROOT))
    assert wait_for_log(log, 'learner up', 60), Path(log).read_text()
    return proc


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_exit_cleanly(tmp_path, sig):
    log = tmp_path / 'learner.log'
    rec = tmp_path / 'rec.mcap'
    proc = _start(51 if sig == signal.SIGINT else 52, log, f'record:={rec}')
    time.sleep(1.0)
    proc.send_signal(sig)
    try:
        rc = proc.wait(20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 0, log.read_text()
    assert rec.exists()                          # the recording was closed properly
    assert 'Traceback' not in log.read_text()


class _Listener(BackgroundNode):
    def __init__(self, domain):
        from aioc_ros.nodes.learner import QOS_OUTPUT
        super().__init__('test_listener', domain)
        self.commands = []
        self.node.create_subscription(JointState, '/camera/pan_command',
                                      lambda m: self.commands.append(ma.pan_from_joint_state(m)),
                                      QOS_OUTPUT)
        self.start()


def test_player_to_learner_over_dds_commands_at_the_configured_rate(tmp_path):
    """player (test bag, --clock) -> learner (use_sim_time) -> this process: ~10 Hz commands
    stamped with the frames they answer, for ~12 s of bag time."""
    domain = 53
    learner = _start(domain, tmp_path / 'learner.log', 'use_sim_time:=true')
    listener = _Listener(domain)
    player = None
    try:
        time.sleep(2.0)
        player = subprocess.Popen(
            [sys.executable, '-m', 'aioc_ros.nodes.player', str(ROOT / 'bags' / 'basketball_test'),
             '--clock', '--wait-for-subscribers', '--qos-depth', '1000'],
            env=dds_env(domain), stdout=open(tmp_path / 'player.log', 'w'),
            stderr=subprocess.STDOUT, cwd=str(ROOT))
        assert wait_until(lambda: len(listener.commands) >= 120, 60), \
            (tmp_path / 'learner.log').read_text()
    finally:
        if player is not None:
            stop(player)
        rc = stop(learner)
        listener.close()
    assert rc == 0
    assert 'Traceback' not in (tmp_path / 'learner.log').read_text()
    stamps = np.asarray([c.stamp for c in listener.commands])
    assert np.all(np.diff(stamps) >= 0)                     # in order, answering frames
    d = np.diff(stamps)
    within = d[d < 0.5]                                     # not across a sequence gap
    rate = 1.0 / np.median(within)
    assert 8.0 <= rate <= 12.5, rate
    pans = np.asarray([c.pan_deg for c in listener.commands])
    assert np.all(np.abs(pans) <= 30)
    # The camera follows the plan between commands, at most max_speed (2 deg) per frame, and a
    # command is one frame ahead of the state it answers: two commands k frames of stamps apart
    # differ by at most 2 (1 + |k - 1|). Not 2 x 6: under load ticks are missed (a slow solve,
    # /clock arriving late) and consecutive commands were seen 15 and 24 frames apart, 13 and
    # 22 deg along their plan. Beyond the horizon (29 frames) the plan's last state holds.
    frames = np.minimum(np.rint(d * 60.0), 29)
    step = np.abs(np.diff(pans))
    assert np.all((step <= 2 * (1 + np.abs(frames - 1)) + 1e-6)[d < 0.5]), \
        [(s, p) for s, p in zip(stamps, pans)]


@pytest.mark.slow
# The whole job through DDS: training settles when the schedule's choices and fits are done,
# 8-13 minutes on two cores; the suite's 600 s per test is for everything else.
@pytest.mark.timeout(2400)
def test_main_job_online_learner_against_ls_c_and_ls_mi(tmp_path):
    """The whole main job (both bags, ~3 min): the node's commands vs LS_C and LS_MI online."""
    from aioc_ros.experiments.replay import run
    summary = run(tmp_path / 'replay', domain_id=54)
    adv = summary['Adv_SL (online node)']['squared']
    assert summary['_run']['control_rate_hz'] > 8.0
    # docs/main-job.md: about 16 deg^2 against LS_C's 30.94 and LS_MI's 29.55 on X_t, and on
    # par with LS_C on the same 60-frame window of X (15.75); the offline replay asserts the
    # same without DDS timing (test_replay_offline.py).
    assert adv < 0.95 * summary['LS_C']['squared'], summary
    assert adv < 0.95 * summary['LS_MI']['squared'], summary
    window = int(float(summary['_settings']['settings/game_state_window']))
    if window > 1:
        assert adv < 1.1 * summary[f'LS_C (window {window})']['squared'], summary
