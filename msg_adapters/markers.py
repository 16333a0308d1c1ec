"""visualization_msgs/MarkerArray of a plan's expected occupancy (for Foxglove and RViz).

One CUBE_LIST marker per planned step t (namespace ``expected_occupancy``, id t): a flat cube
on every cell the learner occupies at t with probability at least ``min_probability``, its
alpha that probability. A leading DELETEALL clears the markers of the previous plan, whose
horizon may have been longer.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .pose import MAP_FRAME
from .stamps import seconds_to_duration, seconds_to_stamp

NAMESPACE = 'expected_occupancy'


def occupancy_markers(occupancy: np.ndarray, centres: np.ndarray, cell_size: float,
                      stamp: float, dt: float = 0.0, frame_id: str = MAP_FRAME,
                      min_probability: float = 0.01, rgb=(0.1, 0.4, 1.0)) -> MarkerArray:
    """Markers of an expected occupancy (T, S) over cells with (S, 2) centres in metres.

    Marker t is drawn ``t dt`` seconds after ``stamp`` (its header stamp), lasts ``dt`` (0:
    until replaced) and sits ``t`` millimetres up so later steps draw over earlier ones.
    """
    m = np.asarray(occupancy, dtype=float)
    c = np.asarray(centres, dtype=float)
    if m.ndim != 2 or c.shape != (m.shape[1], 2):
        raise ValueError(f'occupancy (T, S) and centres (S, 2) must agree, got {m.shape}, '
                         f'{c.shape}')
    if not np.all(np.isfinite(m)) or not np.all(np.isfinite(c)):
        raise ValueError('occupancy and centres must be finite')
    out = MarkerArray()
    clear = Marker()
    clear.header.stamp = seconds_to_stamp(stamp)
    clear.header.frame_id = frame_id
    clear.ns = NAMESPACE
    clear.action = Marker.DELETEALL
    markers = [clear]
    for t in range(m.shape[0]):
        mk = Marker()
        mk.header.stamp = seconds_to_stamp(stamp + t * dt)
        mk.header.frame_id = frame_id
        mk.ns, mk.id = NAMESPACE, t
        mk.type, mk.action = Marker.CUBE_LIST, Marker.ADD
        mk.pose.orientation.w = 1.0
        mk.scale.x = mk.scale.y = float(cell_size)
        mk.scale.z = 0.01 * float(cell_size)
        mk.lifetime = seconds_to_duration(dt)
        keep = np.flatnonzero(m[t] >= min_probability)
        mk.points = [Point(x=float(c[s, 0]), y=float(c[s, 1]), z=0.001 * t) for s in keep]
        mk.colors = [ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]),
                               a=float(min(1.0, m[t, s]))) for s in keep]
        markers.append(mk)
    out.markers = markers
    return out
