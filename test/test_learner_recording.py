"""The learner's recording (``record:=FILE.mcap``): one time base, every message decodable by
rosbags (strict CDR) and mcap_ros2, replayable by the project's player.

A process test over DDS on localhost (domain 76; learner node tests use 50-69 and 71-79): the player
replays a short bag with ``--clock`` to a learner with ``use_sim_time``; in-process tests check
the time bases without DDS.
"""
import subprocess
import sys
import time

import numpy as np
import pytest

from aioc_ros.data.bags import bag_info, iter_raw, read_sequences, write_sequences

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)

DOMAIN = 76
ROOT = __import__('pathlib').Path(__file__).resolve().parents[1]


def strictly_decoded(path):
    """Every message of the recording decoded by rosbags (which refuses a CDR message with
    bytes past its end) and by mcap_ros2: {topic: count}."""
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    counts = {}
    for m in iter_raw(path):
        ts.deserialize_cdr(m.data, m.msgtype)           # raises on a malformed message
        counts[m.topic] = counts.get(m.topic, 0) + 1
    assert sum(1 for _ in read_ros2_messages(str(path))) == sum(counts.values())
    return counts


def test_cdr_length_is_where_rosbags_ends_the_message():
    """rclpy's bytes of a JointState with empty sequences run past the message (the estimated
    size); cut to cdr_length they decode strictly, to the same values."""
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore
    import msg_adapters as ma
    from aioc_ros.data.recording import cdr_length
    from rosbags.serde import SerdeError
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = [ma.joint_state_from_pan(3.0, 1.0, 5.5), ma.joint_state_from_pan(3.0, None, 5.5),
            ma.game_presence_to_msg(np.linspace(0, 1, 14), 7.25),
            ma.trajectory_from_plan(1.0, np.arange(29.0), np.zeros(29), 1 / 60),
            ma.weights_to_msg(np.ones(5)), ma.policy_to_msg(np.ones((3, 4, 5))),
            ma.diagnostic_array(3.0, [ma.diagnostic_status('a', 'ok', 'm', {'x': 1.0})]),
            ma.occupancy_grid_from_map(np.zeros((9, 9), int), 1.0),
            ma.path_from_poses(1.0, np.ones((4, 2))),
            ma.occupancy_markers(np.full((3, 4), 0.5), np.ones((4, 2)), 1.0, 2.0, 0.1),
            ma.pose_to_msg(1, 2, 0.3, 4.0)]
    too_long = 0
    for m in msgs:
        name = ma.type_name(m)
        raw = serialize_message(m)
        n = cdr_length(ts, name, raw)
        try:
            ts.deserialize_cdr(raw, name)
        except SerdeError:
            too_long += 1
            assert len(raw) - n >= 4            # more than the 3 bytes of padding allowed
        a = ts.deserialize_cdr(raw[:n], name)
        md = ts.get_msgdef(name)
        _, end = md.deserialize_cdr_le(memoryview(raw)[4:], 0, md.cls, ts)
        assert n == 4 + end
        if name == 'sensor_msgs/msg/JointState':
            np.testing.assert_array_equal(a.position, np.asarray(m.position))
    assert too_long >= 4     # the JointStates and the trajectory, as rclpy serializes them


def test_record_clock_system_and_nothing_before_the_sim_clock(learner_node, feed_camera_sequence,
                                                              tmp_path):
    # The node's clock with use_sim_time and no /clock yet stands at 0: nothing is written;
    # the messages are held and written at the first clock time.
    from rclpy.time import Time
    rec = tmp_path / 'sim.mcap'
    node = learner_node(record=str(rec), use_sim_time=True)
    feed_camera_sequence(node.port, 20)
    node._on_diagnostics()
    held = len(node._record_held)
    assert node.recorder.count == 0 and node.recording_skipped == 0 and held >= 20 + 20 + 2
    first_clock = 1_767_225_600 * 10**9
    node.get_clock().set_ros_time_override(Time(nanoseconds=first_clock))
    node._on_diagnostics()                  # the first message on the clock: all written
    written = node.recorder.count
    assert written >= held
    node.destroy_node()
    info = bag_info(rec)
    assert info.start_ns == info.end_ns == first_clock and info.message_count >= written
    assert strictly_decoded(rec)['/demonstration/marker'] == 2
    # 'system': everything, at its receive time on the system clock (ros2 bag record's default).
    rec = tmp_path / 'system.mcap'
    before = time.time_ns()
    node = learner_node(record=str(rec), use_sim_time=True, record_clock='system')
    feed_camera_sequence(node.port, 20)
    node.destroy_node()
    after = time.time_ns()
    info = bag_info(rec)
    assert info.message_count >= 42 and before <= info.start_ns <= info.end_ns <= after
    assert strictly_decoded(rec)['/operator/joint_states'] == 20


def test_a_recorded_replay_decodes_spans_its_run_and_replays(tmp_path):
    from aioc_ros.nodes.background import local_dds_env
    from aioc_ros.experiments.replay import start_learner, stop, wait_for_log
    bag = write_sequences(tmp_path / 'short', read_sequences(ROOT / 'bags' / 'basketball_test')[:3])
    played = bag_info(bag)
    rec = tmp_path / 'rec.mcap'
    log = tmp_path / 'learner.log'
    learner = start_learner(DOMAIN, {'use_sim_time': True, 'record': str(rec), 'learn': False,
                                     'diagnostics_period': 0.2}, log)
    try:
        assert wait_for_log(log, 'learner up', 60), log.read_text()
        player = subprocess.run(
            [sys.executable, '-m', 'aioc_ros.nodes.player', str(bag), '--clock', '--rate', '4',
             '--wait-for-subscribers', '--delay', '1'], env=local_dds_env(DOMAIN),
            capture_output=True, text=True, timeout=300)
        assert player.returncode == 0, player.stderr
        time.sleep(1.0)
    finally:
        assert stop(learner) == 0, log.read_text()
    counts = strictly_decoded(rec)
    for topic in ('/game/presence', '/operator/joint_states', '/camera/pan_command',
                  '/camera/planned_trajectory', '/diagnostics', '/demonstration/marker'):
        assert counts.get(topic), (topic, counts)
    # One time base, the bag's: the recording lies within the time the player's clock ran
    # (nothing at 0 from before the first /clock), and covers most of it.
    info = bag_info(rec)
    assert played.start_ns <= info.start_ns and info.end_ns <= played.end_ns + 10**9
    assert info.duration_s > 0.8 * played.duration_s
    print(f'\nrecording: {info.message_count} messages over {info.duration_s:.1f} s of bag '
          f'time ({played.duration_s:.1f} s played), topics {counts}')
    # The project's tools read it: aioc-bags info, and the player at rate 10.
    from aioc_ros.data.cli import main
    assert main(['info', str(rec)]) == 0
    t0 = time.monotonic()
    again = subprocess.run([sys.executable, '-m', 'aioc_ros.nodes.player', str(rec), '--rate',
                            '10'], env=local_dds_env(DOMAIN + 0), capture_output=True,
                           text=True, timeout=600)
    wall = time.monotonic() - t0
    assert again.returncode == 0, again.stderr
    assert f'published {info.message_count} messages' in again.stderr + again.stdout
    print(f'player {rec.name} --rate 10: {wall:.1f} s wall for {info.duration_s:.1f} s recorded')
