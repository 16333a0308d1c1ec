"""Player pieces without DDS: argument handling, message classes, the playback clock."""
import time

import pytest

import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)

from aioc_ros.nodes.player import (PlaybackClock, message_class, parse_options,  # noqa: E402
                                   split_ros_args)


def test_split_ros_args_keeps_our_remaps():
    argv = ['player', 'bag', '--remap', '/a:=/b', '--ros-args', '-r', '__node:=p', '--',
            '--rate', '2', '--ros-args', '--log-level', 'warn']
    ours, ros = split_ros_args(argv)
    assert ours == ['player', 'bag', '--remap', '/a:=/b', '--rate', '2']
    assert ros == ['player', '--ros-args', '-r', '__node:=p', '--', '--ros-args',
                   '--log-level', 'warn']


def test_parse_options():
    o = parse_options(['b', '--rate', '2', '--loop', '--topics', '/x', '/y', '--remap',
                       '/x:=/z', '--start-offset', '1.5', '--clock', '--delay', '0.5',
                       '--start-paused'])
    assert (o.bag, o.rate, o.loop, o.topics, o.remap) == ('b', 2.0, True, ['/x', '/y'],
                                                          {'/x': '/z'})
    assert (o.start_offset, o.clock_hz, o.delay, o.start_paused) == (1.5, 40.0, 0.5, True)
    assert parse_options(['b', '--clock', '100']).clock_hz == 100.0
    assert parse_options(['b']).clock_hz is None


@pytest.mark.parametrize('bad', [['b', '--rate', '0'], ['b', '--remap', '/x'],
                                 ['b', '--start-offset', '-1'], ['b', '--qos-depth', '0'],
                                 []])
def test_bad_options_exit_2(bad, capsys):
    with pytest.raises(SystemExit) as e:
        parse_options(bad)
    assert e.value.code == 2


def test_message_class():
    from std_msgs.msg import String
    assert message_class('std_msgs/msg/String') is String
    with pytest.raises(ImportError):
        message_class('no_such_pkg/msg/X')


def test_playback_clock_rate_and_pause():
    clock = PlaybackClock(1_000, rate=2.0, paused=False)
    time.sleep(0.05)
    t = clock.now_ns()
    assert 1_000 + 0.09e9 <= t <= 1_000 + 0.5e9
    clock.set_paused(True)
    frozen = clock.now_ns()
    assert clock.wait_s(frozen + 10) is None
    time.sleep(0.02)
    assert clock.now_ns() == frozen
    clock.set_paused(False)
    assert 0 < clock.wait_s(frozen + int(1e9)) <= 0.5  # 1 s of bag time at rate 2
    clock.restart(5)
    assert clock.now_ns() < 5 + 0.05e9
