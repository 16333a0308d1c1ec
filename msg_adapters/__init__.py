"""Pure functions between ROS 2 messages and numpy arrays (no spinning, no maths).

In the style of nav2_simple_commander: a message is converted to numpy once, at the edge, and
everything after stays in numpy. Structural problems of an incoming message (wrong sizes, NaN,
unknown joint names, a layout that does not say what it holds) raise :class:`AdapterError`,
whose ``reason`` is a short stable word that callers count per reason.

Angles on topics are radians (REP 103); these functions speak degrees to the rest of the
package, as docs/CONVENTIONS.md asks.
"""
from .errors import AdapterError
from .stamps import (duration_to_seconds, received_seconds, seconds_to_duration, seconds_to_stamp,
                     stamp_to_seconds)
from .joint_state import PanReading, joint_state_from_pan, pan_from_joint_state
from .game_state import (StampedGameState, game_presence_from_msg, game_presence_to_msg,
                         presence_names)
from .multiarray import (array_from_multiarray, game_state_from_msg, game_state_to_msg,
                         multiarray_from_array, policy_to_msg, terrain_from_msg, terrain_to_msg,
                         weights_to_msg)
from .trajectory import PlannedPan, plan_from_trajectory, trajectory_from_plan
from .diagnostics import diagnostic_array, diagnostic_status, diagnostics_to_dict
# Navigation: poses, maps, paths, expected-occupancy markers (the reasons are listed in each).
from .pose import PlanarPose, pose_from_msg, pose_to_msg, quaternion_from_yaw, yaw_from_quaternion
from .nav import (OccupancyMap, map_from_occupancy_grid, occupancy_grid_from_map,
                  path_from_poses, poses_from_path)
from .markers import occupancy_markers
from .types import type_name

__all__ = [
    'AdapterError', 'PanReading', 'PlannedPan', 'array_from_multiarray', 'diagnostic_array',
    'diagnostic_status', 'diagnostics_to_dict', 'duration_to_seconds', 'game_presence_from_msg',
    'game_presence_to_msg', 'game_state_from_msg', 'presence_names', 'StampedGameState',
    'game_state_to_msg', 'joint_state_from_pan', 'multiarray_from_array', 'pan_from_joint_state',
    'plan_from_trajectory', 'policy_to_msg', 'seconds_to_duration', 'seconds_to_stamp',
    'stamp_to_seconds', 'trajectory_from_plan', 'weights_to_msg',
    'OccupancyMap', 'PlanarPose', 'map_from_occupancy_grid', 'occupancy_grid_from_map',
    'occupancy_markers', 'path_from_poses', 'pose_from_msg', 'pose_to_msg', 'poses_from_path',
    'quaternion_from_yaw', 'terrain_from_msg', 'terrain_to_msg', 'type_name',
    'yaw_from_quaternion',
]
