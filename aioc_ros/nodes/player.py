"""Bag player: replays a rosbag2 (MCAP) bag onto live topics with the recorded timing.

A stand-in for `ros2 bag play` (rosbag2 has no PyPI wheels). It publishes the recorded CDR
bytes unchanged, so any message type that has a Python package installed can be replayed.

    player BAG [--rate R] [--loop] [--topics T ...] [--remap OLD:=NEW ...]
               [--start-offset S] [--clock [HZ]] [--delay S] [--start-paused]
               [--wait-for-subscribers] [--qos-depth N] [--progress-period S]
               [--ros-args ...]

QoS, chosen on purpose:
- recorded topics: RELIABLE, KEEP_LAST depth 100 (--qos-depth), and the durability the bag
  recorded as offered (metadata.yaml ``offered_qos_profiles``; TRANSIENT_LOCAL only when every
  recorded publisher offered it, as ``ros2 bag play`` decides). Reliable so that a learner sees
  every demonstration frame; depth 100 (1.7 s at 60 Hz per topic) absorbs the bursts of a slow
  subscriber or of --rate > 1 without blocking or dropping. Frames are recorded VOLATILE: a
  late joiner must not get stale frames out of time. Latched topics (the navigation bags'
  /navigation/terrain and /learner/map, nav2's /map) stay latched, so a subscriber that asks
  for TRANSIENT_LOCAL (the learner node's navigation port) gets the current one when it joins
  late; a VOLATILE subscriber still matches them.
- /clock: BEST_EFFORT, KEEP_LAST 1, like rosbag2 and rclcpp::ClockQoS: only the newest time
  matters, a lost sample is superseded by the next one; rclpy's time source subscribes with
  best effort too, and a reliable subscriber would not match (which is the intended signal
  that it should not wait for old clock samples).

Exit status: 0 at the end of playback or on SIGINT/SIGTERM; 2 (with a one-line message) for a
missing or corrupt bag or bad options.

The bag is read into memory when the node starts (the camera bags are ~35k messages), which
also means a corrupt bag is reported before anything is published.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import threading
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from aioc_ros.data.bags import BagError, RawMessage, bag_info, iter_raw

DEFAULT_CLOCK_HZ = 40.0  # as `ros2 bag play --clock`


class PlayerError(Exception):
    """A problem that ends the player with a one-line message and exit status 2."""


@dataclass
class PlayerOptions:
    bag: str
    rate: float = 1.0
    loop: bool = False
    topics: list[str] | None = None
    remap: dict[str, str] = field(default_factory=dict)
    start_offset: float = 0.0
    clock_hz: float | None = None
    delay: float = 0.0
    start_paused: bool = False
    wait_for_subscribers: bool = False
    qos_depth: int = 100
    progress_period: float = 5.0


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text}')
    return value


def _remap(text: str) -> tuple[str, str]:
    old, sep, new = text.partition(':=')
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f'expected OLD:=NEW, got {text!r}')
    return old, new


def parse_options(argv: list[str]) -> PlayerOptions:
    """Options from non-ROS command-line arguments (program name excluded)."""
    p = argparse.ArgumentParser(prog='player', description='Replay a rosbag2 bag onto live '
                                'topics with the recorded timing.')
    p.add_argument('bag', help='rosbag2 directory (or bare .mcap file)')
    p.add_argument('--rate', type=_positive, default=1.0, help='playback speed factor')
    p.add_argument('--loop', action='store_true', help='start again at the end')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', help='replay only these topics')
    p.add_argument('--remap', nargs='+', type=_remap, default=[], metavar='OLD:=NEW',
                   help='publish recorded topic OLD on NEW')
    p.add_argument('--start-offset', type=_non_negative, default=0.0, metavar='S',
                   help='start S seconds into the bag')
    p.add_argument('--clock', type=_positive, nargs='?', const=DEFAULT_CLOCK_HZ, default=None,
                   metavar='HZ', help=f'publish /clock in bag time at HZ (default '
                   f'{DEFAULT_CLOCK_HZ:g}) for nodes with use_sim_time')
    p.add_argument('--delay', type=_non_negative, default=0.0, metavar='S',
                   help='wait S seconds before playing (e.g. for discovery)')
    p.add_argument('--start-paused', action='store_true',
                   help='wait for ~/set_paused (std_srvs/SetBool, data=false) before playing')
    p.add_argument('--wait-for-subscribers', action='store_true',
                   help='before the delay, wait until every topic has a matched subscriber '
                   '(deterministic start for tests and pipelines)')
    p.add_argument('--qos-depth', type=int, default=100, help='keep-last depth of publishers')
    p.add_argument('--progress-period', type=_non_negative, default=5.0, metavar='S',
                   help='log progress every S seconds (0: never)')
    a = p.parse_args(argv)
    if a.qos_depth < 1:
        p.error('--qos-depth must be >= 1')
    return PlayerOptions(bag=a.bag, rate=a.rate, loop=a.loop, topics=a.topics,
                         remap=dict(a.remap), start_offset=a.start_offset, clock_hz=a.clock,
                         delay=a.delay, start_paused=a.start_paused,
                         wait_for_subscribers=a.wait_for_subscribers, qos_depth=a.qos_depth,
                         progress_period=a.progress_period)


def message_class(msgtype: str):
    """The rosidl Python class of 'pkg/msg/Name' (e.g. std_msgs.msg.String)."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class PlaybackClock:
    """Maps wall time to bag time: bag = anchor_bag + (wall - anchor_wall) * rate, frozen
    while paused. Thread-safe; wall time is time.monotonic()."""

    def __init__(self, start_ns: int, rate: float, paused: bool):
        self._lock = threading.Lock()
        self.rate = rate
        self._bag_ns = start_ns
        self._wall = time.monotonic()
        self._paused = paused

    def restart(self, start_ns: int):
        with self._lock:
            self._bag_ns, self._wall = start_ns, time.monotonic()

    def set_paused(self, paused: bool):
        with self._lock:
            if paused and not self._paused:
                self._bag_ns = self._now_locked()
            self._wall = time.monotonic()
            self._paused = paused

    @property
    def paused(self) -> bool:
        return self._paused

    def _now_locked(self) -> int:
        if self._paused:
            return self._bag_ns
        return self._bag_ns + int((time.monotonic() - self._wall) * self.rate * 1e9)

    def now_ns(self) -> int:
        with self._lock:
            return self._now_locked()

    def wait_s(self, stamp_ns: int) -> float | None:
        """Wall seconds until bag time reaches stamp_ns (<= 0: due); None while paused."""
        with self._lock:
            if self._paused:
                return None
            return (stamp_ns - self._now_locked()) / 1e9 / self.rate


class BagPlayer(Node):
    """Publishes a bag's messages at their recorded times (scaled by --rate)."""

    def __init__(self, options: PlayerOptions):
        # Read the bag before creating the node: a missing or corrupt bag leaves nothing to
        # clean up.
        try:
            info = bag_info(options.bag)
            start_ns = info.start_ns + int(round(options.start_offset * 1e9))
            wanted = set(options.topics) if options.topics else None
            messages = list(iter_raw(options.bag, topics=wanted, start_ns=start_ns))
        except BagError as exc:
            raise PlayerError(str(exc)) from exc
        super().__init__('bag_player')
        try:
            self.options = options
            self.finished = False
            self.published = 0
            self._stop = threading.Event()
            self._thread = None
            self._messages: list[RawMessage] = messages
            if wanted:
                missing = wanted - {t.topic for t in info.topics}
                if missing:
                    self.get_logger().warning(f'topics not in the bag: {sorted(missing)}')
            self._start_ns, self._end_ns = start_ns, info.end_ns

            # Durability as the bag recorded it offered (ros2 bag play's rule): latched
            # topics (a map) stay latched for a late joiner, the rest are volatile.
            durability = {t.topic: t.durability for t in info.topics}
            self._pubs = {}
            types = {m.topic: m.msgtype for m in self._messages}
            for topic, msgtype in sorted(types.items()):
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=options.qos_depth,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL
                                 if durability.get(topic) == 'transient_local'
                                 else DurabilityPolicy.VOLATILE)
                try:
                    cls = message_class(msgtype)
                except (ImportError, AttributeError, ValueError):
                    self.get_logger().warning(f'skipping {topic}: no Python package for {msgtype}')
                    continue
                out = options.remap.get(topic, topic)
                try:
                    self._pubs[topic] = self.create_publisher(cls, out, qos)
                except Exception as exc:  # invalid remapped name
                    reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                    raise PlayerError(f'cannot publish {topic} as {out!r}: {reason}') from exc
            self._messages = [m for m in self._messages if m.topic in self._pubs]
            if not self._messages:
                raise PlayerError(f'{options.bag}: nothing to play (no messages on playable topics'
                                  f'{" " + str(sorted(wanted)) if wanted else ""} after the start '
                                  f'offset)')

            self.clock = PlaybackClock(self._start_ns, options.rate, paused=True)
            self._clock_pub = None
            if options.clock_hz:
                clock_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                       reliability=ReliabilityPolicy.BEST_EFFORT,
                                       durability=DurabilityPolicy.VOLATILE)
                self._clock_pub = self.create_publisher(Clock, '/clock', clock_qos)
                self.create_timer(1.0 / options.clock_hz, self._publish_clock)
            if options.progress_period > 0:
                self.create_timer(options.progress_period, self._report)
            self.create_service(SetBool, '~/set_paused', self._on_set_paused)
            self._playing = False
            self._want_paused = options.start_paused
            self.get_logger().info(
                f'playing {len(self._messages)} messages on {len(self._pubs)} topics from '
                f'{options.bag} at rate {options.rate:g}'
                f'{", looping" if options.loop else ""}'
                f'{", paused (call ~/set_paused false)" if options.start_paused else ""}')
            self._thread = threading.Thread(target=self._play, name='bag_player', daemon=True)
            self._thread.start()
        except Exception:
            # Invalid remap or nothing to play: release what was created so far.
            super().destroy_node()
            raise

    # Playback runs in a worker thread so that timing does not depend on the executor.
    def _play(self):
        try:
            if self.options.wait_for_subscribers and not self._wait_for_subscribers():
                return
            if self._stop.wait(self.options.delay):
                return
            while True:
                self.clock.restart(self._start_ns)
                self._playing = True
                self.clock.set_paused(self._want_paused)
                for msg in self._messages:
                    if not self._wait_until(msg.timestamp_ns):
                        return
                    self._pubs[msg.topic].publish(msg.data)
                    self.published += 1
                if not self.options.loop:
                    break
                if self._stop.wait(self.options.delay):
                    return
        except Exception as exc:  # publishing after shutdown (SIGINT) ends playback quietly
            if rclpy.ok(context=self.context) and not self._stop.is_set():
                self.get_logger().error(f'playback failed: {exc}')
        finally:
            self.finished = True

    def _wait_for_subscribers(self) -> bool:
        waiting = [t for t, pub in self._pubs.items() if pub.get_subscription_count() == 0]
        if waiting:
            self.get_logger().info(f'waiting for subscribers on {waiting}')
        while waiting:
            if self._stop.wait(0.05):
                return False
            waiting = [t for t in waiting if self._pubs[t].get_subscription_count() == 0]
        return True

    def _wait_until(self, stamp_ns: int) -> bool:
        while not self._stop.is_set():
            wait = self.clock.wait_s(stamp_ns)
            if wait is not None and wait <= 0:
                return True
            # Wake at least every 0.1 s to notice pause, resume and stop.
            self._stop.wait(0.1 if wait is None else min(wait, 0.1))
        return False

    def _publish_clock(self):
        if self._playing:
            stamp = min(max(self.clock.now_ns(), self._start_ns), self._end_ns)
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(stamp, 1_000_000_000)
            self._clock_pub.publish(msg)

    def _report(self):
        bag_s = (min(self.clock.now_ns(), self._end_ns) - self._start_ns) / 1e9
        self.get_logger().info(f'published {self.published} messages, bag time {bag_s:.1f} s '
                               f'of {(self._end_ns - self._start_ns) / 1e9:.1f} s'
                               f'{" (paused)" if self.clock.paused else ""}')

    def _on_set_paused(self, request, response):
        self._want_paused = bool(request.data)
        self.clock.set_paused(self._want_paused)
        response.success = True
        response.message = 'paused' if request.data else 'playing'
        return response

    def wait_for_delivery(self, timeout_s: float = 2.0):
        """Give reliable subscribers time to acknowledge the last messages."""
        for pub in self._pubs.values():
            pub.wait_for_all_acked(Duration(seconds=timeout_s))

    def destroy_node(self):
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(timeout=2.0)
        super().destroy_node()


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """(ours, ros): argv without / with only its `--ros-args ... [--]` sections, both
    keeping argv[0].

    Not rclpy.utilities.remove_ros_args: that also takes any bare `OLD:=NEW` token as a
    (deprecated) ROS remap rule, which would swallow the values of our `--remap OLD:=NEW`.
    """
    ours, ros = list(argv[:1]), list(argv[:1])
    in_ros = False
    for token in argv[1:]:
        if token == '--ros-args':
            in_ros = True
            ros.append(token)
        elif in_ros and token == '--':
            in_ros = False
            ros.append(token)
        else:
            (ros if in_ros else ours).append(token)
    return ours, ros


def main(args=None):
    """`args` is a full argv (program name first), like sys.argv, its default."""
    ours, ros_args = split_ros_args(list(args if args is not None else sys.argv))
    options = parse_options(ours[1:])  # argparse reports bad options, exit status 2
    rclpy.init(args=ros_args)
    node = None
    status = 0
    try:
        node = BagPlayer(options)
        while rclpy.ok() and not node.finished:
            rclpy.spin_once(node, timeout_sec=0.1)
        if rclpy.ok():
            node.wait_for_delivery()
            node.get_logger().info(f'done: published {node.published} messages')
    except PlayerError as exc:
        print(f'player: error: {exc}', file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
