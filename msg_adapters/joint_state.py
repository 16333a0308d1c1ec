"""sensor_msgs/JointState <-> the camera's pan angle and rate (degrees)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from sensor_msgs.msg import JointState

from .errors import AdapterError
from .stamps import seconds_to_stamp, stamp_to_seconds

PAN_JOINT = 'camera_pan'
CAMERA_FRAME = 'camera'


@dataclass(frozen=True)
class PanReading:
    """One pan reading: header stamp (s), pan (deg) and pan rate (deg/s, None when absent)."""

    stamp: float
    pan_deg: float
    velocity_deg_s: Optional[float]


def pan_from_joint_state(msg: JointState, joint: str = PAN_JOINT) -> PanReading:
    """The named joint's pan from a JointState, validated.

    The joint is looked up by name (a JointState may carry other joints, in any order).
    ``position`` must have one entry per name; ``velocity`` may be empty (then None) or must
    also have one entry per name.
    """
    names = list(msg.name)
    if joint not in names:
        raise AdapterError('unknown_joint', f'no joint {joint!r} in {names!r}')
    i = names.index(joint)
    if len(msg.position) != len(names):
        raise AdapterError('wrong_size', f'{len(names)} names but {len(msg.position)} positions')
    if len(msg.velocity) not in (0, len(names)):
        raise AdapterError('wrong_size', f'{len(names)} names but {len(msg.velocity)} velocities')
    position = float(msg.position[i])
    velocity = float(msg.velocity[i]) if len(msg.velocity) else None
    if not math.isfinite(position) or (velocity is not None and not math.isfinite(velocity)):
        raise AdapterError('non_finite', f'{joint}: position {position}, velocity {velocity}')
    return PanReading(stamp_to_seconds(msg.header.stamp), math.degrees(position),
                      None if velocity is None else math.degrees(velocity))


def joint_state_from_pan(pan_deg: float, velocity_deg_s: Optional[float], stamp: float,
                         joint: str = PAN_JOINT, frame_id: str = CAMERA_FRAME) -> JointState:
    """A one-joint JointState (radians on the wire) stamped ``stamp`` seconds."""
    msg = JointState()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.name = [joint]
    msg.position = [math.radians(float(pan_deg))]
    msg.velocity = [] if velocity_deg_s is None else [math.radians(float(velocity_deg_s))]
    return msg
