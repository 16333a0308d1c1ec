"""builtin_interfaces Time/Duration <-> float seconds.

A float64 holds epoch seconds to about 0.2 microseconds, far below a 60 Hz frame, so the rest of
the package keeps time as float seconds.
"""
import math
from typing import Mapping, Optional

from builtin_interfaces.msg import Duration, Time


def stamp_to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(seconds: float) -> Time:
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f'seconds: a finite non-negative time, got {seconds!r}')
    sec = int(math.floor(seconds))
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:      # rounding up to the next second
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def duration_to_seconds(duration: Duration) -> float:
    return duration.sec + duration.nanosec * 1e-9


def seconds_to_duration(seconds: float) -> Duration:
    if not math.isfinite(seconds):
        raise ValueError(f'seconds: must be finite, got {seconds!r}')
    sec = int(math.floor(seconds))
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Duration(sec=sec, nanosec=nanosec)


def received_seconds(info: Optional[Mapping]) -> Optional[float]:
    """When the middleware received a message (s on the system clock), from the message info
    rclpy hands a two-argument subscription callback; None when the rmw does not say (0)."""
    ns = 0 if info is None else int(info.get('received_timestamp') or 0)
    return ns * 1e-9 if ns > 0 else None
