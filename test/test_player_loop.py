"""The player's ``--loop``: at the end of the bag it plays it again from the start, in order,
until stopped, and exits 0 on SIGINT. Over DDS on loopback, domain 46."""
import signal
import time

import pytest

import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)
pytestmark = pytest.mark.ros

from test_player_dds import ros_node, small_bag, start_player, subscribe_raw  # noqa: E402,F401

from aioc_ros.data.bags import iter_raw  # noqa: E402

DOMAIN_ID = 46


def test_loop_plays_the_bag_again_from_its_start(ros_node, small_bag):  # noqa: F811
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    node, executor = ros_node
    recorded = [deserialize_message(m.data, String).data
                for m in iter_raw(small_bag, topics=['/demonstration/marker'])]
    markers = subscribe_raw(node, '/demonstration/marker', 'std_msgs/msg/String')
    proc = start_player(small_bag, '--loop', '--wait-for-subscribers', '--rate', 20.0,
                        '--topics', '/demonstration/marker', domain_id=DOMAIN_ID)
    try:
        # Two passes and the start of a third: a player without --loop exits after one.
        wanted = 2 * len(recorded) + 1
        deadline = time.monotonic() + 60
        while len(markers) < wanted and proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert proc.poll() is None, proc.communicate(timeout=10)[1]      # still playing
        texts = [deserialize_message(m, String).data for m in markers]
        assert len(texts) >= wanted
        assert texts == (recorded * (len(texts) // len(recorded) + 1))[:len(texts)]
    finally:
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'looping' in err
