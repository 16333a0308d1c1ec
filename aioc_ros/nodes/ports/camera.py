"""The camera port of the learner node: the pan camera's topics, parameters and messages.

The learner node (:mod:`aioc_ros.nodes.learner`) with ``task: camera`` (the default); glue
only, around :class:`aioc_ros.online.OnlineAIOC`. Parameters: config/learner.yaml.

=============================== ================================ =====================================
subscribed                      type                             QoS
=============================== ================================ =====================================
/game/presence                  sensor_msgs/JointState           reliable, keep last 10000, volatile
/game/state (older publishers)  std_msgs/Float64MultiArray       reliable, keep last 10000, volatile
/operator/joint_states          sensor_msgs/JointState           reliable, keep last 10000, volatile
/demonstration/marker           std_msgs/String                  reliable, keep last 100, volatile
/camera/joint_states (optional) sensor_msgs/JointState           best effort, keep last 5 (sensor)
=============================== ================================ =====================================

Demonstration inputs are reliable with deep queues so that a burst (a bag replayed at 1 kHz)
is buffered rather than dropped; the camera's own reading only matters when fresh.

A game state on ``/game/presence`` (names ``presence/00``.., positions X_t, the frame's header
stamp; :mod:`msg_adapters.game_state`) is joined with the operator frame of the same stamp
(``join_tolerance_s``), whichever arrives first waiting ``join_wait_s``; an unjoined frame is
refused (``rejected/operator/no_game_state``). ``/game/state`` (no header) is the older carrier:
its messages are joined by arrival (sample and hold), and refused once stamped ones arrive.

=============================== ================================ =====================================
published                       type                             QoS
=============================== ================================ =====================================
/camera/pan_command             sensor_msgs/JointState           reliable, keep last 10, volatile
/camera/planned_trajectory      trajectory_msgs/JointTrajectory  reliable, keep last 10, volatile
=============================== ================================ =====================================

(and the node's /learner/policy, /learner/weights, /diagnostics). The command is a JointState
(not a bare Float64) because it then carries the joint name, the stamp of the input it answers,
and a velocity set-point, and a controller or a recorder can read it like any other joint state.
"""
from __future__ import annotations

import time
from dataclasses import asdict
from typing import Optional

from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

import msg_adapters as ma
from aioc_ros.online import LearnerConfig, OnlineAIOC
from ..qos import QOS_INPUT, QOS_MARKER, QOS_OUTPUT

# name: (description, range (lo, hi) or None or 'auto', read_only). Defaults come from
# LearnerConfig. 'auto': a number or the string 'auto' (dynamically typed, so that both
# `-p game_state_window:=60` and `-p game_state_window:=auto` work; validated by LearnerConfig).
PARAMETERS = {
    'control_rate': ('Hz of the control timer: commands and plans', (0.5, 60.0), False),
    'horizon': ('H, frames planned ahead by each receding-horizon solve', (2, 600), False),
    'frame_rate': ('Hz of the learner decision steps (the data frames)', (1.0, 1000.0), True),
    'plan_tol': ('relative certified gap of each plan', (1e-9, 1.0), False),
    'stale_s': ('no plan from a game state older than this (s)', (0.01, 60.0), False),
    'game_state_window': ("frames of the causal moving mean of X the features use (1 = X_t, "
                          "the paper), or 'auto': chosen among selection_windows by validation "
                          "on the demonstrations", 'auto', False),
    'game_forecast': ("X over the horizon: 'hold' (the latest X), 'ridge' (learned from the "
                      "demonstrations), or 'auto' (chosen by validation)", None, False),
    'start_at_operator': ('each sequence starts the camera at the operator pan (Adv_SL)', None, False),
    'max_speed': ('learner camera speed limit, deg per frame', (0, 2), False),
    'max_accel': ('learner camera acceleration limit, deg per frame^2 (0 = none)', (0, 4), False),
    'slip': ('probability the learner camera keeps its velocity instead of the command', (0.0, 0.95), False),
    'pan_min': ('learner camera lower pan limit (deg)', (-30, 29), False),
    'pan_max': ('learner camera upper pan limit (deg)', (-29, 30), False),
    'learner_model': ("'parameters', or 'observed' (slip estimated from /camera/joint_states)", None, False),
    'model_min_transitions': ('observed transitions before the slip estimate is used', (1, 1000000), False),
    'joint_name': ('joint of the pan axis in JointState messages', None, True),
    'gap_s': ('silence (s) that ends a demonstrated sequence', (0.02, 60.0), False),
    'marker_grace_s': ("frames still accepted after an 'end' marker (s)", (0.0, 10.0), False),
    'min_frames': ('shorter sequences are not used as demonstrations', (2, 100000), False),
    'max_frames': ('a longer sequence is cut into parts of this many frames', (2, 10000000), False),
    'max_sequence_s': ('a sequence whose stamps span longer (s) is cut into parts too (0 = no '
                       'limit)', (0.0, 1e7), False),
    'max_demonstrations': ('the demonstration set keeps the newest this many', (1, 100000), False),
    'pan_tolerance_deg': ('pan beyond [-30, 30] deg by more than this is rejected', (0.0, 10.0), False),
    'min_stamp_interval': ('header stamps closer than this (s) are a burst and rejected', (0.0, 1.0), False),
    'join_tolerance_s': ('an operator frame and a /game/presence message stamped at most this '
                         'far apart (s) are one frame', (0.0, 1.0), False),
    'join_wait_s': ('the first of a frame\'s operator pan and game state waits this long (s) '
                    'for the other, then is refused', (0.001, 30.0), False),
    'learn': ('update w from new demonstrations', None, False),
    'steps_per_demonstration': ('Algorithm 2 steps after each new demonstration', (0, 100), False),
    'batch_size': ('demonstrations per step: the newest and a random sample of the rest', (1, 1000), False),
    'step_size': ('AdaGrad base step of the w updates', (1e-6, 100.0), False),
    'l2': ('L2 regularisation of w', (0.0, 1000.0), False),
    'solve_tol': ('relative certified gap of each equilibrium while learning', (1e-9, 1.0), False),
    'max_strategies': ('prune warm-start strategy sets beyond this size', (2, 10000), False),
    'update_method': ("'subgradient' (online Algorithm 2 steps) or 'lp' (w re-solved over the "
                      "set by the one-LP fit)", None, False),
    'lp_bound': ("box bound |w_k| <= C of the one-LP fit, or 'auto': chosen among "
                 "selection_bounds by validation", 'auto', False),
    'lp_max_iter': ('pricing rounds of the one-LP fit', (1, 10000), False),
    'selection_windows': ("candidates of game_state_window: 'auto' (frames)", None, False),
    'selection_bounds': ("candidates of lp_bound: 'auto'", None, False),
    'selection_from': ('first selection of the auto settings at this many demonstrations, '
                       'then at twice the count of the last', (2, 100000), False),
    'selection_forecasts': ('ridge forecast structures re-scored by the executed pan error, each '
                            'at its penalty and x10 either side (0: by forecast error alone)',
                            (0, 12), False),
    'selection_growth': ('times each candidate grid grows beyond an edge the choice sits on',
                         (0, 10), False),
    'selection_tie_se': ('candidates within this many standard errors of the best are tied; '
                         'the more regularised wins (0: the lowest loss wins)', (0.0, 100.0),
                         False),
    'selection_sweeps': ('passes of the coordinatewise search: 2 compares the windows again at '
                         'the box the first pass chose', (1, 10), False),
}


class CameraPort:
    """The pan camera: /game/state and /operator/joint_states in, pan commands out."""

    config_name = 'learner.yaml'
    hardware_id = 'camera'
    received_keys = ('game_state', 'operator', 'marker', 'camera')

    def __init__(self, node):
        self.node = node
        defaults = asdict(LearnerConfig())
        for name, (description, bounds, read_only) in PARAMETERS.items():
            node.declare_described(name, defaults[name], description, bounds, read_only)

    def config(self, overrides: Optional[dict] = None) -> LearnerConfig:
        values = {name: self.node.get_parameter(name).value for name in PARAMETERS}
        values.update({k: v for k, v in (overrides or {}).items() if k in PARAMETERS})
        return LearnerConfig.from_dict(values)

    def check_parameters(self, changes: dict) -> Optional[str]:
        """The reason a change is refused, or None."""
        try:
            return self.config(changes).validate() or None
        except (TypeError, ValueError) as e:
            return str(e)

    def make_online(self, state_file: str) -> OnlineAIOC:
        config = self.config()
        reason = config.validate()
        if reason:
            raise ValueError(f'learner parameters: {reason}')
        self._joint = config.joint_name
        return OnlineAIOC(config, state_file=state_file)

    def reconfigure(self, names: set) -> None:
        self.node.online.reconfigure(self.config())

    def selection_message(self, sel: dict) -> str:
        v = sel['validation']
        return (f'settings chosen on {v["n_validation"]} demonstrations ({v["n_folds"]} folds) '
                f'in {v["seconds"]:.0f} s: game_state_window {sel["game_state_window"]}, '
                f'lp_bound {sel["lp_bound"]:g}, forecast {sel["forecast"]} (validation '
                f'{v["loss"]:.2f} deg^2)')

    # entities
    def create_entities(self) -> None:
        n = self.node
        n.subscription(JointState, '/game/presence', self.on_game_presence, QOS_INPUT)
        n.subscription(Float64MultiArray, '/game/state', self.on_game_state, QOS_INPUT)
        n.subscription(JointState, '/operator/joint_states', self.on_operator, QOS_INPUT,
                       with_arrival=True)
        n.subscription(String, '/demonstration/marker', self.on_marker, QOS_MARKER,
                       with_arrival=True)
        n.subscription(JointState, '/camera/joint_states', self.on_camera,
                       qos_profile_sensor_data)
        self.command_pub = n.publisher(JointState, '/camera/pan_command', QOS_OUTPUT)
        self.plan_pub = n.publisher(JointTrajectory, '/camera/planned_trajectory', QOS_OUTPUT)

    # inputs
    def on_game_presence(self, msg: JointState) -> None:
        g = self.node.received_as('game_state', '/game/presence', msg, ma.game_presence_from_msg)
        if g is not None:
            self._game_state(g.x, g.stamp)

    def on_game_state(self, msg: Float64MultiArray) -> None:
        x = self.node.received_as('game_state', '/game/state', msg, ma.game_state_from_msg)
        if x is not None:
            self._game_state(x, None)

    def _game_state(self, x, header_stamp) -> None:
        recv = time.monotonic()
        online = self.node.online
        if online.on_game_state(x, recv, self.node.now(), header_stamp):
            # While the operator streams, the frames it completes carry the ticks (chosen by
            # stamp: a game state may complete a frame that waited for it); without an operator
            # the game state ticks by its arrival.
            self.node.input_arrived(tick=not online.operator_streaming(recv),
                                    queued=online.pending_ticks() > 0)

    def on_operator(self, msg: JointState, arrival: Optional[float] = None) -> None:
        r = self.node.received_as('operator', '/operator/joint_states', msg, self._pan_reading)
        online = self.node.online
        if r is not None and online.on_operator(r.stamp, r.pan_deg, time.monotonic(), arrival):
            self.node.input_arrived(tick=False, queued=online.pending_ticks() > 0)

    def on_marker(self, msg: String, arrival: Optional[float] = None) -> None:
        self.node.count('marker')
        self.node.record('/demonstration/marker', msg)
        self.node.online.on_marker(msg.data, time.monotonic(), arrival)

    def on_camera(self, msg: JointState) -> None:
        r = self.node.received_as('camera', '/camera/joint_states', msg, self._pan_reading)
        if r is not None:
            self.node.online.on_camera(r.pan_deg, r.velocity_deg_s, self.node.now())

    def _pan_reading(self, msg: JointState):
        return ma.pan_from_joint_state(msg, self._joint)

    # output
    def publish_command(self, cmd) -> bool:
        """The pan set-point and the planned trajectory of a command; False when not sent."""
        n = self.node
        fr = n.online.config.frame_rate
        command = ma.joint_state_from_pan(cmd.pan_deg, cmd.velocity_deg_s, cmd.stamp, self._joint)
        plan = cmd.plan
        out = plan.output
        # Points from the next frame on: states[0] is where the camera is now.
        trajectory = ma.trajectory_from_plan(cmd.stamp, out.positions[1:, 0],
                                             out.extras['velocity_deg_s'][1:], 1.0 / fr,
                                             self._joint, first_offset=1.0 / fr)
        trajectory.header.stamp = ma.seconds_to_stamp(plan.stamp)
        if not (n.publish(self.command_pub, command) and n.publish(self.plan_pub, trajectory)):
            return False
        n.record('/camera/pan_command', command)
        n.record('/camera/planned_trajectory', trajectory)
        return True
