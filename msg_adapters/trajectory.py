"""trajectory_msgs/JointTrajectory <-> a planned pan horizon (degrees, per frame)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .errors import AdapterError
from .joint_state import PAN_JOINT
from .stamps import duration_to_seconds, seconds_to_duration, seconds_to_stamp, stamp_to_seconds


@dataclass(frozen=True)
class PlannedPan:
    """A planned pan horizon: start stamp (s), offsets (H,) s, pan (H,) deg, rate (H,) deg/s."""

    stamp: float
    time_from_start: np.ndarray
    pan_deg: np.ndarray
    velocity_deg_s: np.ndarray


def trajectory_from_plan(stamp: float, pan_deg: np.ndarray, velocity_deg_s: np.ndarray,
                         dt: float, joint: str = PAN_JOINT, frame_id: str = 'camera',
                         first_offset: float = 0.0) -> JointTrajectory:
    """A JointTrajectory whose point k is at ``first_offset + k * dt`` after ``stamp``."""
    pan = np.asarray(pan_deg, dtype=float)
    vel = np.asarray(velocity_deg_s, dtype=float)
    if pan.ndim != 1 or vel.shape != pan.shape:
        raise ValueError(f'pan_deg and velocity_deg_s: equal 1-d shapes, got {pan.shape}, {vel.shape}')
    if not dt > 0:
        raise ValueError(f'dt: must be positive, got {dt}')
    msg = JointTrajectory()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.joint_names = [joint]
    pan_rad, vel_rad = np.radians(pan), np.radians(vel)
    points = []
    for k in range(pan.size):
        pt = JointTrajectoryPoint()
        pt.positions = [float(pan_rad[k])]
        pt.velocities = [float(vel_rad[k])]
        pt.time_from_start = seconds_to_duration(first_offset + k * dt)
        points.append(pt)
    msg.points = points
    return msg


def plan_from_trajectory(msg: JointTrajectory, joint: str = PAN_JOINT) -> PlannedPan:
    """The named joint's planned horizon from a JointTrajectory, validated."""
    names = list(msg.joint_names)
    if joint not in names:
        raise AdapterError('unknown_joint', f'no joint {joint!r} in {names!r}')
    i = names.index(joint)
    n = len(msg.points)
    t = np.empty(n)
    pan = np.empty(n)
    vel = np.full(n, np.nan)
    for k, pt in enumerate(msg.points):
        if len(pt.positions) != len(names):
            raise AdapterError('wrong_size', f'point {k}: {len(pt.positions)} positions for '
                               f'{len(names)} joints')
        t[k] = duration_to_seconds(pt.time_from_start)
        pan[k] = math.degrees(pt.positions[i])
        if len(pt.velocities) == len(names):
            vel[k] = math.degrees(pt.velocities[i])
    if not np.all(np.isfinite(pan)):
        raise AdapterError('non_finite', 'trajectory positions contain NaN or inf')
    return PlannedPan(stamp_to_seconds(msg.header.stamp), t, pan, vel)
