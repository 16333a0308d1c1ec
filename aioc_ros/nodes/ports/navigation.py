"""The navigation port of the learner node: a grid map, a goal, learner-only obstacles.

The learner node (:mod:`aioc_ros.nodes.learner`) with ``task: navigation``; glue only, around
:class:`aioc_ros.online.OnlineTaskAIOC` and :class:`aioc_ros.tasks.navigation.NavigationTask`.
Parameters: config/navigation.yaml (the task's own under ``navigation.``, e.g.
``navigation.p_learner``). All poses are in the frame ``map``; a pose or map in another frame
is refused (``wrong_frame``: no tf here).

=============================== ================================ =====================================
subscribed                      type                             QoS
=============================== ================================ =====================================
/demonstrator/pose              geometry_msgs/PoseStamped        reliable, keep last 10000, volatile
/demonstration/marker           std_msgs/String                  reliable, keep last 100, volatile
/navigation/terrain             std_msgs/Float64MultiArray       reliable, keep last 1, transient local
/learner/map                    nav_msgs/OccupancyGrid           reliable, keep last 1, transient local
/navigation/goal                geometry_msgs/PoseStamped        reliable, keep last 10, volatile
/learner/pose (optional)        geometry_msgs/PoseStamped        best effort, keep last 5 (sensor)
=============================== ================================ =====================================

Terrain and map are latched, as ROS does it for a map (nav2's map_server publishes /map
TRANSIENT_LOCAL): the bags record them with TRANSIENT_LOCAL offered QoS, the ``player``
republishes them so, and the node subscribes TRANSIENT_LOCAL, keep last 1 -- so a node that
starts (or is configured) after the map was published still gets the current map and terrain.
Only the current one matters: a new one replaces it. A subscription that asks for
TRANSIENT_LOCAL does not match a VOLATILE publisher (DDS request-offered rule), so a map or
terrain publisher must latch (``ros2 topic pub --qos-durability transient_local``). The goal
stays VOLATILE (the bags record it so).

=============================== ================================ =====================================
published                       type                             QoS
=============================== ================================ =====================================
/learner/plan                   nav_msgs/Path                    reliable, keep last 10, volatile
/learner/next_waypoint          geometry_msgs/PoseStamped        reliable, keep last 10, volatile
/learner/expected_occupancy     visualization_msgs/MarkerArray   reliable, keep last 1, transient local
=============================== ================================ =====================================

(and the node's /learner/policy, /learner/weights, /diagnostics). The plan is the mode rollout
of the learner's equilibrium policy (cell centres, stamped one step apart), the waypoint its
next pose, the markers the expected occupancy of each step (only for fresh plans).

Each demonstrator pose is joined with the setting its header stamp falls in: a map or goal holds
from its header stamp on, the terrain (no header) from the next map's or goal's; poses and
markers are cut ``join_wait_s`` after they arrive, so a setting delivered late still reaches
the poses it covers (:class:`aioc_ros.online.task_demonstrations.TaskDemonstrationSet`).

Rejections (``rejected/<input>/<reason>`` on /diagnostics): inputs ``demonstrator``, ``goal``,
``terrain``, ``map``, ``learner_pose``, ``marker``; reasons from the adapters (``non_finite``,
``wrong_frame``, ``wrong_size``, ``bad_layout``, ``bad_quaternion``, ``bad_resolution``,
``bad_value``), from the task (``pose_off_map``, ``goal_off_map``, ``goal_in_obstacle``...), from
the demonstration set (``timestamp_backwards``, ``burst``, ``no_setting``), and here
``timestamp_backwards`` for a setting or learner pose stamped before the last accepted one of
the same input (stamp 0, unset, is always taken; after a silence of every input for ``gap_s``
the stream may start over, as a new bag does).
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import MarkerArray

import msg_adapters as ma
from aioc_ros.tasks.navigation import cell_to_world
from ..qos import QOS_INPUT, QOS_LATCHED, QOS_MARKER, QOS_OUTPUT, QOS_SETTING
from .task import TaskPort

MAP_FRAME = 'map'
# Map and terrain are latched (only the current one matters: see the module docstring), and
# so is the expected occupancy, for a visualiser that joins late.
QOS_LATCHED_SETTING = QOS_MARKERS = QOS_LATCHED

class NavigationPort(TaskPort):
    """Poses, goal, terrain and map in; path, waypoint and expected occupancy out."""

    config_name = 'navigation.yaml'
    hardware_id = 'navigation'
    received_keys = ('demonstrator', 'goal', 'terrain', 'map', 'learner_pose', 'marker')

    def __init__(self, node):
        super().__init__(node)
        node.declare_described('step_rate', 10.0, 'Hz of the task steps (the demonstration '
                               'poses): stamps of the plan poses and markers', (0.01, 1000.0),
                               True)
        self._last_stamp: dict = {}
        self._last_input = -1e18
        self._pose_stamps: dict = {}

    # entities
    def create_entities(self) -> None:
        n = self.node
        n.subscription(PoseStamped, '/demonstrator/pose', self.on_demonstrator, QOS_INPUT,
                       with_arrival=True)
        n.subscription(String, '/demonstration/marker', self.on_marker, QOS_MARKER,
                       with_arrival=True)
        n.subscription(Float64MultiArray, '/navigation/terrain', self.on_terrain,
                       QOS_LATCHED_SETTING)
        n.subscription(OccupancyGrid, '/learner/map', self.on_map, QOS_LATCHED_SETTING)
        n.subscription(PoseStamped, '/navigation/goal', self.on_goal, QOS_SETTING)
        n.subscription(PoseStamped, '/learner/pose', self.on_learner_pose,
                       qos_profile_sensor_data)
        self.plan_pub = n.publisher(Path, '/learner/plan', QOS_OUTPUT)
        self.waypoint_pub = n.publisher(PoseStamped, '/learner/next_waypoint', QOS_OUTPUT)
        self.markers_pub = n.publisher(MarkerArray, '/learner/expected_occupancy', QOS_MARKERS)
        self._last_stamp = {}
        # The facade stamps a plan from a learner pose with the pose's receive time: the
        # header stamp of that pose goes on the messages instead.
        self._pose_stamps: dict = {}
        self._dt = 1.0 / float(n.get_parameter('step_rate').value)

    # inputs
    def _pose(self, msg: PoseStamped) -> ma.PlanarPose:
        return ma.pose_from_msg(msg, MAP_FRAME)

    def _map(self, msg: OccupancyGrid) -> ma.OccupancyMap:
        if msg.header.frame_id != MAP_FRAME:
            raise ma.AdapterError('wrong_frame', f'expected frame {MAP_FRAME!r}, got '
                                  f'{msg.header.frame_id!r}')
        return ma.map_from_occupancy_grid(msg)

    def _arrived(self) -> float:
        """Receive time of an input; after a silence of every input for ``gap_s`` the stream
        may start over (a new bag, a restarted robot), so stamps are compared afresh."""
        now = time.monotonic()
        if now - self._last_input > self.node.online.config.gap_s:
            self._last_stamp.clear()
        self._last_input = now
        return now

    def _in_order(self, key: str, stamp: float) -> bool:
        """False (counted) for a stamp before the last accepted one of this input."""
        last = self._last_stamp.get(key)
        if stamp > 0 and last is not None and stamp < last:
            self.node.online.reject(key, 'timestamp_backwards')
            return False
        return True

    def _accepted(self, key: str, stamp: float) -> None:
        if stamp > 0:
            self._last_stamp[key] = stamp

    def on_demonstrator(self, msg: PoseStamped, arrival: Optional[float] = None) -> None:
        recv = self._arrived()
        p = self.node.received_as('demonstrator', '/demonstrator/pose', msg, self._pose)
        if p is not None:
            self.node.online.on_frame(p.stamp, np.array([p.x, p.y]), recv, arrival=arrival)

    def on_marker(self, msg: String, arrival: Optional[float] = None) -> None:
        self.node.count('marker')
        self.node.record('/demonstration/marker', msg)
        self.node.online.on_marker(msg.data, self._arrived(), arrival)

    def _setting(self, key: str, stamp: float, value, recv: float) -> None:
        if self._in_order(key, stamp) and self.node.online.on_setting(key, value, recv,
                                                                       stamp or None):
            self._accepted(key, stamp)
            self.node.input_arrived()

    def on_terrain(self, msg: Float64MultiArray) -> None:
        recv = self._arrived()
        terrain = self.node.received_as('terrain', '/navigation/terrain', msg,
                                        ma.terrain_from_msg)
        if terrain is not None:
            self._setting('terrain', 0.0, terrain, recv)  # a MultiArray has no stamp: it
            #                                                 takes the next map's or goal's

    def on_map(self, msg: OccupancyGrid) -> None:
        recv = self._arrived()
        m = self.node.received_as('map', '/learner/map', msg, self._map)
        if m is not None:
            self._setting('map', m.stamp, (m.grid, m.resolution, m.origin), recv)

    def on_goal(self, msg: PoseStamped) -> None:
        recv = self._arrived()
        p = self.node.received_as('goal', '/navigation/goal', msg, self._pose)
        if p is not None:
            self._setting('goal', p.stamp, np.array([p.x, p.y]), recv)

    def on_learner_pose(self, msg: PoseStamped) -> None:
        recv = self._arrived()
        p = self.node.received_as('learner_pose', '/learner/pose', msg, self._pose)
        if p is not None and self._in_order('learner_pose', p.stamp) \
                and self.node.online.on_learner_pose(np.array([p.x, p.y, p.yaw]), recv):
            self._accepted('learner_pose', p.stamp)
            self._pose_stamps[recv] = p.stamp
            while len(self._pose_stamps) > 64:
                self._pose_stamps.pop(next(iter(self._pose_stamps)))
            self.node.input_arrived()

    # output
    def publish_command(self, cmd) -> bool:
        """Path, next waypoint and (fresh plans) expected occupancy; False when not sent."""
        n, plan, dt = self.node, cmd.plan, self._dt
        # The stamp of the input the plan answers: the learner pose's header stamp (or, with
        # no learner pose, the demonstration frame's); an unstamped pose: the node's time.
        stamp = self._pose_stamps.get(cmd.stamp, float(cmd.stamp)) or n.now()
        yaw = np.asarray(plan.extras.get('yaw', np.zeros(plan.positions.shape[0])))
        path = ma.path_from_poses(stamp, plan.positions, yaw, dt, MAP_FRAME)
        k = min(1, plan.positions.shape[0] - 1)
        waypoint = ma.pose_to_msg(plan.next_waypoint[0], plan.next_waypoint[1], yaw[k],
                                  stamp + k * dt, MAP_FRAME)
        if not (n.publish(self.plan_pub, path) and n.publish(self.waypoint_pub, waypoint)):
            return False
        n.record('/learner/plan', path)
        n.record('/learner/next_waypoint', waypoint)
        if cmd.fresh and cmd.setting is not None:
            g = cmd.setting.geometry
            centres = cell_to_world(g, np.arange(plan.marginals.shape[1]))
            markers = ma.occupancy_markers(plan.marginals, centres, g.resolution, stamp, dt,
                                           MAP_FRAME)
            if n.publish(self.markers_pub, markers):
                n.record('/learner/expected_occupancy', markers)
        return True

    def selection_message(self, sel: dict) -> str:
        return f'lp_bound chosen by validation: {sel}'
