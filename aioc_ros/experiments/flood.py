"""Malformed input for the learner node, for its robustness test and ``benchmarks/bench_flood.py``.

:func:`malformed` lists, per input of a task's port, messages that must each be refused with a
named reason (``rejected/<input>/<reason>`` on /diagnostics); :func:`valid_setting` the valid
messages that put the node in a state where it plans (so that "keeps publishing" can be
checked); :class:`Flooder` is the client node that sends them over DDS and listens to the
learner's diagnostics, weights and plans.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Dict, List, Tuple

import numpy as np

from ..nodes.background import BackgroundNode

# input key -> topic, per task (the keys are the node's rejection keys).
TOPICS = {
    'navigation': {'demonstrator': '/demonstrator/pose', 'goal': '/navigation/goal',
                   'terrain': '/navigation/terrain', 'map': '/learner/map',
                   'learner_pose': '/learner/pose', 'marker': '/demonstration/marker'},
    'camera': {'game_state': '/game/state', 'operator': '/operator/joint_states',
               'camera': '/camera/joint_states', 'marker': '/demonstration/marker'},
}
OUTPUT = {'navigation': '/learner/plan', 'camera': '/camera/pan_command'}
SIZE = 9            # the navigation task's default map
T0 = 1000.0         # stamps of the valid messages; malformed ones go back before it


def _pose(x, y, stamp, frame='map', yaw=0.0):
    import msg_adapters as ma
    msg = ma.pose_to_msg(0.0, 0.0, yaw, stamp, frame)
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    return msg


def _obstacle_map(stamp=0.0):
    """A valid 9 x 9 map with one learner obstacle at cell (4, 4) (x 4.5 m, y 4.5 m)."""
    import msg_adapters as ma
    grid = np.zeros((SIZE, SIZE), np.int8)
    grid[4, 4] = 100
    return ma.occupancy_grid_from_map(grid, 1.0, (0.0, 0.0, 0.0), stamp)


def valid_setting(task: str) -> List[Tuple[str, object]]:
    """(topic, message) in order: what makes the node plan (navigation: terrain, map, goal,
    then the learner pose, which is re-sent to keep it fresh; the camera: nothing, its commands
    need a live game state)."""
    if task != 'navigation':
        return []
    import msg_adapters as ma
    rng = np.random.default_rng(0)
    return [('/navigation/terrain', ma.terrain_to_msg(rng.uniform(0, 1, (7, SIZE, SIZE)))),
            ('/learner/map', _obstacle_map(T0)),
            ('/navigation/goal', _pose(8.5, 8.5, T0)),
            ('/learner/pose', _pose(0.5, 0.5, T0))]


def malformed(task: str) -> Dict[str, List[Tuple[str, object]]]:
    """Per input key, ``(expected reason, message)``: each must be refused, and refused for
    that reason. Time going backwards comes after the valid stamp ``T0`` (valid_setting)."""
    import msg_adapters as ma
    from std_msgs.msg import Float64MultiArray, String
    nan, inf = float('nan'), float('inf')
    marker = [('unknown_marker', String(data='rewind')), ('unknown_marker', String(data=''))]
    if task == 'navigation':
        from geometry_msgs.msg import Quaternion
        zero_q = _pose(1.5, 1.5, T0 + 1)
        zero_q.pose.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
        poses = [('non_finite', _pose(nan, 1.0, T0 + 1)), ('non_finite', _pose(1.0, inf, T0 + 1)),
                 ('wrong_frame', _pose(1.5, 1.5, T0 + 1, frame='odom')),
                 ('bad_quaternion', zero_q)]
        wrong_size = _obstacle_map(T0 + 1)
        wrong_size.info.width = 8                      # data no longer fills width x height
        nan_origin = _obstacle_map(T0 + 1)
        nan_origin.info.origin.position.x = nan
        bad_res = _obstacle_map(T0 + 1)
        bad_res.info.resolution = 0.0
        bigger = ma.occupancy_grid_from_map(np.zeros((SIZE + 1, SIZE + 1), np.int8), 1.0,
                                            (0.0, 0.0, 0.0), T0 + 1)
        bad_value = _obstacle_map(T0 + 1)
        data = np.frombuffer(bad_value.data, np.int8).copy()
        data[0] = -5
        import array
        bad_value.data = array.array('b', data.tobytes())
        other_frame = _obstacle_map(T0 + 1)
        other_frame.header.frame_id = 'odom'
        rng = np.random.default_rng(1)
        t_nan = rng.uniform(0, 1, (7, SIZE, SIZE))
        t_nan[3, 2, 1] = nan
        t_layout = ma.terrain_to_msg(rng.uniform(0, 1, (7, SIZE, SIZE)))
        t_layout.layout.dim[1].label = 'column'
        t_layout.layout.dim[2].label = 'row'           # a transposed map is refused
        return {
            'demonstrator': poses + [('pose_off_map', _pose(-3.0, 2.0, T0 + 1)),
                                     ('pose_off_map', _pose(2.0, 9.5, T0 + 1))],
            'goal': poses + [('goal_off_map', _pose(12.0, 1.0, T0 + 1)),
                             ('goal_in_obstacle', _pose(4.5, 4.5, T0 + 1)),
                             ('timestamp_backwards', _pose(7.5, 7.5, T0 - 1))],
            'map': [('wrong_size', wrong_size), ('non_finite', nan_origin),
                    ('bad_resolution', bad_res), ('wrong_size', bigger),
                    ('bad_value', bad_value), ('wrong_frame', other_frame),
                    ('timestamp_backwards', _obstacle_map(T0 - 1))],
            'terrain': [('wrong_size', ma.terrain_to_msg(np.zeros((7, SIZE, SIZE - 1)))),
                        ('wrong_size', ma.terrain_to_msg(np.zeros((6, SIZE, SIZE)))),
                        ('non_finite', ma.terrain_to_msg(t_nan)), ('bad_layout', t_layout),
                        ('bad_layout', Float64MultiArray(data=[0.0] * (7 * SIZE * SIZE)))],
            'learner_pose': poses + [('pose_off_map', _pose(20.0, 20.0, T0 + 1)),
                                     ('timestamp_backwards', _pose(1.5, 1.5, T0 - 1))],
            'marker': marker,
        }
    if task == 'camera':
        from sensor_msgs.msg import JointState
        bad_layout = ma.game_state_to_msg(np.zeros(14))
        bad_layout.layout.dim[0].label = 'rgb'
        joints = [('unknown_joint', JointState(name=['tilt'], position=[0.0])),
                  ('wrong_size', JointState(name=['camera_pan'], position=[])),
                  ('non_finite', JointState(name=['camera_pan'], position=[math.nan]))]
        return {
            'game_state': [('wrong_size', Float64MultiArray(data=[0.0] * 3)),
                           ('non_finite', ma.game_state_to_msg(np.full(14, nan))),
                           ('bad_layout', bad_layout)],
            'operator': joints + [('angle_out_of_range', ma.joint_state_from_pan(50.0, 0.0, T0)),
                                  ('angle_out_of_range', ma.joint_state_from_pan(-80.0, 0.0, T0))],
            'camera': joints,
            'marker': marker,
        }
    raise ValueError(f'flood: no malformed messages for task {task!r}')


class Flooder(BackgroundNode):
    """Publishers on every input of a task (the node's QoS), and the learner's diagnostics,
    weights and command/plan topic."""

    def __init__(self, task: str, domain_id: int):
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                               qos_profile_sensor_data)
        from std_msgs.msg import Float64MultiArray
        import msg_adapters as ma
        from ..nodes.learner import QOS_INPUT, QOS_LATCHED, QOS_OUTPUT
        super().__init__(f'flood_{task}', domain_id)
        self.task, self._ma = task, ma
        self.weights: List[np.ndarray] = []
        self.outputs = 0
        self.last_output = 0.0
        sample = {k: v[0][1] for k, v in malformed(task).items()}   # a message of each type
        sensor = {'/learner/pose', '/camera/joint_states'}
        # Map and terrain latched, as the node asks for them (a volatile publisher would not
        # match); the input queue's depth, so the flood is not thinned at this end.
        latched = {'/navigation/terrain', '/learner/map'}
        latched_input = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_INPUT.depth,
                                   reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pubs = {}
        for key, topic in TOPICS[task].items():
            qos = qos_profile_sensor_data if topic in sensor else \
                latched_input if topic in latched else QOS_INPUT
            self.pubs[topic] = self.node.create_publisher(type(sample[key]), topic, qos)
        n = self.node
        self.watch_learner_diagnostics()
        n.create_subscription(Float64MultiArray, '/learner/weights', self._on_weights,
                              QOS_LATCHED)
        out_type = type(self._output_sample())
        n.create_subscription(out_type, OUTPUT[task], self._on_output, QOS_OUTPUT)
        self.start()

    def _output_sample(self):
        if self.task == 'navigation':
            from nav_msgs.msg import Path
            return Path()
        from sensor_msgs.msg import JointState
        return JointState()

    def _on_weights(self, msg):
        w = self._ma.array_from_multiarray(msg)
        with self._lock:
            self.weights.append(w)

    def _on_output(self, msg):
        with self._lock:
            self.outputs += 1
            self.last_output = time.monotonic()

    def publish(self, topic: str, msg) -> None:
        self.pubs[topic].publish(msg)

    def stream_learner_pose(self, rate_hz: float = 10.0) -> None:
        """Navigation: the learner's pose at ``rate_hz`` from a thread until :meth:`close`, as
        a robot streams it (a pose older than stale_s is not planned from, and a stream that
        never falls silent keeps the node comparing stamps)."""
        if self.task != 'navigation':
            return
        self._streaming = threading.Event()
        pose = _pose(0.5, 0.5, T0 + 0.5)

        def loop():
            while not self._streaming.wait(1.0 / rate_hz):
                try:
                    self.publish('/learner/pose', pose)
                except Exception:        # noqa: BLE001 - the context ended: done
                    return
        self._stream_thread = threading.Thread(target=loop, daemon=True)
        self._stream_thread.start()

    def close(self) -> None:
        if getattr(self, '_streaming', None) is not None:
            self._streaming.set()
            self._stream_thread.join(timeout=2.0)
        super().close()

    def flood(self, per_input: int, pause_every: int = 0, pause_s: float = 0.0) -> dict:
        """``per_input`` malformed messages on every input, round-robin over inputs and over
        each input's kinds, as fast as the publishers go (``pause_every`` messages, a pause
        of ``pause_s``). Returns counts sent per input and the wall time."""
        catalogue = {TOPICS[self.task][k]: [m for _, m in v]
                     for k, v in malformed(self.task).items()}
        # Serialised once: publishing CDR bytes measures the node, not this process's
        # message construction.
        from rclpy.serialization import serialize_message
        raw = {t: [serialize_message(m) for m in ms] for t, ms in catalogue.items()}
        sent = {t: 0 for t in raw}
        t0 = time.perf_counter()
        k = 0
        for i in range(per_input):
            for topic, msgs in raw.items():
                self.pubs[topic].publish(msgs[i % len(msgs)])
                sent[topic] += 1
                k += 1
                if pause_every and k % pause_every == 0:
                    time.sleep(pause_s)
        seconds = time.perf_counter() - t0
        return {'sent': sent, 'seconds': seconds,
                'rate_per_s': sum(sent.values()) / seconds if seconds > 0 else float('inf')}
