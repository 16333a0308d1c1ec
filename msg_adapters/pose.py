"""geometry_msgs/PoseStamped <-> (stamp, x, y, yaw) on a plane, validated.

Poses of a ground robot: the position's x and y and the heading (yaw about z, REP 103); z and
roll/pitch are carried but not used. A quaternion is normalised before its yaw is read, so a
slightly denormalised one (float rounding on the way) is fine; a zero or non-finite one is not.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

from geometry_msgs.msg import Pose, PoseStamped, Quaternion

from .errors import AdapterError
from .stamps import seconds_to_stamp, stamp_to_seconds

MAP_FRAME = 'map'


class PlanarPose(NamedTuple):
    """stamp (s), x and y (m) and yaw (rad) of a pose in its frame."""

    stamp: float
    x: float
    y: float
    yaw: float


def yaw_from_quaternion(q: Quaternion) -> float:
    """The heading of an orientation; raises AdapterError for a zero or non-finite one."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        raise AdapterError('non_finite', f'orientation ({x}, {y}, {z}, {w})')
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n < 1e-9:
        raise AdapterError('bad_quaternion', 'orientation has zero length')
    x, y, z, w = x / n, y / n, z / n, w / n
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def planar_pose(pose: Pose) -> tuple:
    """``(x, y, yaw)`` of a Pose, validated (finite position, usable orientation)."""
    p = pose.position
    x, y, z = float(p.x), float(p.y), float(p.z)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise AdapterError('non_finite', f'position ({x}, {y}, {z})')
    return x, y, yaw_from_quaternion(pose.orientation)


def pose_from_msg(msg: PoseStamped, frame_id: Optional[str] = None) -> PlanarPose:
    """The planar pose of a PoseStamped; with ``frame_id``, a pose in another frame is refused
    (``wrong_frame``: no tf here to transform it)."""
    if frame_id is not None and msg.header.frame_id != frame_id:
        raise AdapterError('wrong_frame', f'expected frame {frame_id!r}, got '
                           f'{msg.header.frame_id!r}')
    x, y, yaw = planar_pose(msg.pose)
    return PlanarPose(stamp_to_seconds(msg.header.stamp), x, y, yaw)


def pose_to_msg(x: float, y: float, yaw: float, stamp: float,
                frame_id: str = MAP_FRAME) -> PoseStamped:
    """A PoseStamped at (x, y, 0) heading ``yaw``, stamped ``stamp`` seconds."""
    msg = PoseStamped()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation = quaternion_from_yaw(float(yaw))
    return msg
