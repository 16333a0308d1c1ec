"""nav_msgs: OccupancyGrid <-> (grid, resolution, origin) and Path from planned poses.

An OccupancyGrid's ``data`` is row-major from the cell at the origin: row ``y`` (``height``
rows), column ``x`` (``width`` columns), values 0..100 (occupancy probability in percent) or -1
(unknown). ``info.origin`` is the pose of that cell's outer corner in the map frame; only a
rotation about z makes sense for a 2-D map.
"""
from __future__ import annotations

import array
import math
from typing import NamedTuple, Optional

import numpy as np
from nav_msgs.msg import OccupancyGrid, Path

from .errors import AdapterError
from .pose import MAP_FRAME, planar_pose, pose_to_msg, quaternion_from_yaw
from .stamps import seconds_to_stamp, stamp_to_seconds


class OccupancyMap(NamedTuple):
    """grid (height, width) int8, resolution (m/cell), origin (x, y, yaw), stamp (s), frame."""

    grid: np.ndarray
    resolution: float
    origin: tuple
    stamp: float = 0.0
    frame_id: str = MAP_FRAME


def map_from_occupancy_grid(msg: OccupancyGrid) -> OccupancyMap:
    """The map of an OccupancyGrid, validated: ``wrong_size`` (data does not fill width x
    height), ``non_finite`` (resolution or origin), ``bad_resolution`` (<= 0),
    ``bad_quaternion`` (an origin tilted out of the plane), ``bad_value`` (below -1 or above
    100)."""
    info = msg.info
    w, h = int(info.width), int(info.height)
    data = np.frombuffer(msg.data, dtype=np.int8) if len(msg.data) else np.zeros(0, np.int8)
    if data.size != w * h or w == 0 or h == 0:
        raise AdapterError('wrong_size', f'{w} x {h} map with {data.size} values')
    r = float(info.resolution)
    if not math.isfinite(r):
        raise AdapterError('non_finite', f'resolution {r}')
    if not r > 0:
        raise AdapterError('bad_resolution', f'resolution must be > 0 m/cell, got {r}')
    x, y, yaw = planar_pose(info.origin)
    q = info.origin.orientation
    n = math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2)
    if math.hypot(q.x, q.y) > 1e-6 * n:
        raise AdapterError('bad_quaternion', 'map origin rotated out of the plane')
    if np.any(data < -1) or np.any(data > 100):
        raise AdapterError('bad_value', 'occupancy values lie in 0..100, or -1 for unknown')
    return OccupancyMap(data.reshape(h, w).copy(), r, (x, y, yaw),
                        stamp_to_seconds(msg.header.stamp), msg.header.frame_id)


def occupancy_grid_from_map(grid: np.ndarray, resolution: float, origin=(0.0, 0.0, 0.0),
                            stamp: float = 0.0, frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """An OccupancyGrid of a (height, width) grid of -1..100."""
    g = np.asarray(grid)
    if g.ndim != 2 or np.any((g < -1) | (g > 100)):
        raise ValueError('grid: a 2-d array of -1..100')
    ox, oy, *rest = [float(v) for v in origin]
    msg = OccupancyGrid()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = int(g.shape[0]), int(g.shape[1])
    msg.info.origin.position.x, msg.info.origin.position.y = ox, oy
    msg.info.origin.orientation = quaternion_from_yaw(rest[0] if rest else 0.0)
    msg.data = array.array('b', np.ascontiguousarray(g, dtype=np.int8).tobytes())
    return msg


def path_from_poses(stamp: float, xy: np.ndarray, yaw: Optional[np.ndarray] = None,
                    dt: float = 0.0, frame_id: str = MAP_FRAME) -> Path:
    """A Path through (H, 2) positions; pose k is stamped ``stamp + k dt`` (a plan's steps)."""
    p = np.asarray(xy, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f'xy: expected (H, 2), got {p.shape}')
    yaws = np.zeros(p.shape[0]) if yaw is None else np.asarray(yaw, dtype=float)
    if yaws.shape != (p.shape[0],):
        raise ValueError(f'yaw: expected ({p.shape[0]},), got {yaws.shape}')
    msg = Path()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.poses = [pose_to_msg(p[k, 0], p[k, 1], yaws[k], stamp + k * dt, frame_id)
                 for k in range(p.shape[0])]
    return msg


def poses_from_path(msg: Path) -> np.ndarray:
    """(H, 4) rows ``[stamp, x, y, yaw]`` of a Path, validated."""
    rows = [(stamp_to_seconds(ps.header.stamp),) + planar_pose(ps.pose) for ps in msg.poses]
    return np.asarray(rows, dtype=float).reshape(-1, 4)
