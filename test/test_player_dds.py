"""The bag player end to end: a subprocess publishes a small bag over DDS (loopback), this
process subscribes and checks that every message arrives, in order, byte for byte."""
import os
import signal
import subprocess
import sys
import time

import pytest

from aioc_ros.data.bags import iter_raw, write_sequences
from aioc_ros.data.basketball import simulate_dataset

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)
pytestmark = pytest.mark.ros

from aioc_ros.nodes.background import LOCAL_DDS, local_dds_env  # noqa: E402

DOMAIN_ID = 43  # player tests use 40-49 (docs/CONVENTIONS.md)


def player_env(domain_id=DOMAIN_ID):
    return dict(local_dds_env(domain_id), PYTHONUNBUFFERED='1')


def start_player(*args, domain_id=DOMAIN_ID):
    return subprocess.Popen([sys.executable, '-m', 'aioc_ros.nodes.player', *map(str, args)],
                            env=player_env(domain_id), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    seqs = simulate_dataset(n_sequences=2, seed=4, mean_length=45, min_length=40,
                            max_length=50)
    return write_sequences(tmp_path_factory.mktemp('bag') / 'small', seqs)


@pytest.fixture
def ros_node(monkeypatch, request):
    """A node in this process in its module's ``DOMAIN_ID`` (each player test module has its
    own), loopback discovery only."""
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    for key, value in LOCAL_DDS.items():        # the same transport as the player process
        monkeypatch.setenv(key, value)
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
    context = Context()
    rclpy.init(context=context, domain_id=request.module.DOMAIN_ID)
    node = rclpy.create_node('player_test_listener', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def reliable(depth=1000):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def subscribe_raw(node, topic, msgtype, qos=None):
    from aioc_ros.nodes.player import message_class
    received = []
    node.create_subscription(message_class(msgtype), topic, received.append,
                             qos or reliable(), raw=True)
    return received


def spin_until_exit(executor, proc, timeout_s, linger_s=0.5):
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + linger_s
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    if proc.poll() is None:
        proc.kill()
    out, err = proc.communicate(timeout=10)
    return proc.returncode, out, err


def test_every_message_arrives_in_order(ros_node, small_bag):
    from rclpy.serialization import deserialize_message

    from aioc_ros.nodes.player import message_class
    node, executor = ros_node
    recorded = list(iter_raw(small_bag))
    topics = {m.topic: m.msgtype for m in recorded}
    received = {t: subscribe_raw(node, t, ty) for t, ty in topics.items()}
    t0 = time.monotonic()
    # Wait for matched subscribers, then give the subscriber side a moment to match too.
    proc = start_player(small_bag, '--wait-for-subscribers', '--delay', 1.0, '--rate', 2.0,
                        '--progress-period', 0.5)
    rc, _out, err = spin_until_exit(executor, proc, timeout_s=20)
    elapsed = time.monotonic() - t0
    assert rc == 0, err
    assert 'Traceback' not in err and 'published' in err
    for topic, msgtype in topics.items():
        # DDS pads payloads to 4 bytes, so compare decoded messages: all, in order, equal.
        cls = message_class(msgtype)
        expected = [deserialize_message(m.data, cls) for m in recorded if m.topic == topic]
        assert [deserialize_message(m, cls) for m in received[topic]] == expected, topic
    # Recorded timing at rate 2: the bag lasts ~2.6 s, so playback takes >= 1.3 s after the delay.
    duration_s = (recorded[-1].timestamp_ns - recorded[0].timestamp_ns) / 1e9
    assert elapsed >= 1.0 + duration_s / 2 - 0.1


def test_topics_remap_start_offset_and_clock(ros_node, small_bag):
    node, executor = ros_node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    recorded = list(iter_raw(small_bag, topics=['/demonstration/marker']))
    markers = subscribe_raw(node, '/renamed', 'std_msgs/msg/String')
    states = subscribe_raw(node, '/game/presence', 'sensor_msgs/msg/JointState')
    clocks = subscribe_raw(node, '/clock', 'rosgraph_msgs/msg/Clock',
                           QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    offset_ns = recorded[1].timestamp_ns - recorded[0].timestamp_ns + 1  # after the first 'end'
    proc = start_player(small_bag, '--wait-for-subscribers', '--delay', 1.0, '--rate', 4.0,
                        '--topics', '/demonstration/marker',
                        '--remap', '/demonstration/marker:=/renamed',
                        '--start-offset', offset_ns / 1e9, '--clock', 50)
    rc, _out, err = spin_until_exit(executor, proc, timeout_s=20)
    assert rc == 0, err
    texts = [deserialize_message(m, String).data for m in markers]
    assert texts == [deserialize_message(m.data, String).data for m in recorded[2:]]
    assert states == []  # not selected
    stamps = [(c.clock.sec * 10**9 + c.clock.nanosec)
              for c in (deserialize_message(m, Clock) for m in clocks)]
    assert len(stamps) >= 5
    assert stamps == sorted(stamps)
    assert recorded[0].timestamp_ns + offset_ns <= stamps[0] and \
        stamps[-1] <= recorded[-1].timestamp_ns


def test_start_paused_until_set_paused_false(ros_node, small_bag):
    from std_srvs.srv import SetBool
    node, executor = ros_node
    states = subscribe_raw(node, '/game/presence', 'sensor_msgs/msg/JointState')
    client = node.create_client(SetBool, '/bag_player/set_paused')
    proc = start_player(small_bag, '--start-paused', '--wait-for-subscribers', '--rate', 4.0,
                        '--topics', '/game/presence')
    deadline = time.monotonic() + 20
    while not client.service_is_ready() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert client.service_is_ready()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    assert states == [] and proc.poll() is None  # paused: nothing published, still running
    future = client.call_async(SetBool.Request(data=False))
    executor.spin_until_future_complete(future, timeout_sec=10)
    assert future.result().success
    rc, _out, err = spin_until_exit(executor, proc, timeout_s=20)
    assert rc == 0, err
    assert len(states) == sum(m.topic == '/game/presence' for m in iter_raw(small_bag))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_playback_cleanly(small_bag, sig):
    proc = start_player(small_bag, '--loop', domain_id=DOMAIN_ID + 1)
    deadline = time.monotonic() + 15
    # Wait for the node to be up: it logs 'playing ...' once its entities exist.
    line = ''
    while 'playing' not in line and time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            break
    time.sleep(0.5)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err


def test_missing_and_corrupt_bags_exit_2_without_traceback(tmp_path, small_bag):
    corrupt = tmp_path / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    for bag in (tmp_path / 'missing', corrupt):
        proc = start_player(bag)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 2
        assert 'Traceback' not in err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('player: error: ') and str(bag) in lines[0]
    proc = start_player(small_bag, '--rate', '-1')
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and 'Traceback' not in err
