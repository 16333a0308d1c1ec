"""The camera's game state X_t on a stamped carrier: sensor_msgs/JointState.

``/game/presence`` carries one game state per frame: ``name = ['presence/00', ...,
'presence/13']`` (zone k of the court along its length), ``position`` = the presence values,
``velocity`` and ``effort`` empty, ``header.stamp`` = the frame time (the stamp of the operator's
``/operator/joint_states`` frame it goes with), ``header.frame_id`` = ``court``.

Why JointState: among the standard messages it is the one that carries float64 values with a
header *and* a name per value, so the message says what each entry is and every ROS tool
(``ros2 topic echo``, Foxglove's plots, rosbag2) reads it; the values are exact float64 (a
bag round trip is lossless). std_msgs/Float64MultiArray (the unstamped ``/game/state``) has no
header; the stamped float arrays of sensor_msgs (ChannelFloat32, LaserScan) are float32.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from sensor_msgs.msg import JointState

from .errors import AdapterError
from .multiarray import N_PRESENCE
from .stamps import seconds_to_stamp, stamp_to_seconds

PRESENCE_PREFIX = 'presence/'
COURT_FRAME = 'court'


def presence_names(n: int = N_PRESENCE) -> list:
    """``['presence/00', ...]``: the entry names of an n-zone game state."""
    return [f'{PRESENCE_PREFIX}{k:02d}' for k in range(n)]


class StampedGameState(NamedTuple):
    """header stamp (s) and X_t (n,)."""

    stamp: float
    x: np.ndarray


def game_presence_to_msg(x: np.ndarray, stamp: float, frame_id: str = COURT_FRAME) -> JointState:
    """``/game/presence`` message of one game state stamped ``stamp`` seconds."""
    v = np.asarray(x, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f'x: expected a 1-d game state, got shape {v.shape}')
    msg = JointState()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.name = presence_names(v.size)
    msg.position = v.tolist()
    return msg


def game_presence_from_msg(msg, n_features: int = N_PRESENCE) -> StampedGameState:
    """(stamp, X_t) from a ``/game/presence`` JointState (an rclpy or a rosbags message),
    validated: the names must be ``presence/00``.. in order (``bad_layout``: a reordered or
    renamed state is refused rather than guessed at), one position each (``wrong_size``),
    finite (``non_finite``)."""
    names = list(msg.name)
    if names != presence_names(len(names)):
        raise AdapterError('bad_layout', f'expected names {PRESENCE_PREFIX}00.. in order, got '
                           f'{names[:3]}{"..." if len(names) > 3 else ""}')
    x = np.asarray(msg.position, dtype=np.float64)
    if len(names) != n_features or x.size != n_features:
        raise AdapterError('wrong_size', f'expected {n_features} zones, got {len(names)} names '
                           f'and {x.size} positions')
    if not np.all(np.isfinite(x)):
        raise AdapterError('non_finite', 'game state contains NaN or inf')
    return StampedGameState(stamp_to_seconds(msg.header.stamp), x.copy())
