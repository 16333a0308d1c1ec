"""Player pieces without DDS: argument handling, message classes, the playback clock."""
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


class _Wall:
    """A wall clock that moves only when the test moves it (the player's time.monotonic)."""

    def __init__(self, t: float = 100.0):
        self.t = t

    def monotonic(self) -> float:
        return self.t


def test_playback_clock_rate_and_pause(monkeypatch):
    from aioc_ros.nodes import player
    wall = _Wall()
    monkeypatch.setattr(player, 'time', wall)
    clock = PlaybackClock(1_000, rate=2.0, paused=False)
    wall.t += 0.25
    assert clock.now_ns() == 1_000 + 500_000_000            # 0.25 s of wall time at rate 2
    clock.set_paused(True)
    frozen = clock.now_ns()
    assert frozen == 1_000 + 500_000_000 and clock.paused
    assert clock.wait_s(frozen + 10) is None
    wall.t += 5.0
    assert clock.now_ns() == frozen                         # paused: bag time stands
    clock.set_paused(False)
    assert clock.wait_s(frozen + int(1e9)) == pytest.approx(0.5)   # 1 s of bag time at rate 2
    wall.t += 0.25
    assert clock.wait_s(frozen + int(1e9)) == pytest.approx(0.25)
    assert clock.wait_s(frozen) <= 0                        # due
    clock.restart(5)
    assert clock.now_ns() == 5
    wall.t += 1.0
    assert clock.now_ns() == 5 + 2_000_000_000
