"""diagnostic_msgs/DiagnosticArray building and reading (diagnostic_updater has no wheel)."""
from __future__ import annotations

from typing import Iterable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .stamps import seconds_to_stamp, stamp_to_seconds

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


def _format(value) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def diagnostic_status(name: str, level: str, message: str, values: Mapping[str, object],
                      hardware_id: str = '') -> DiagnosticStatus:
    """One DiagnosticStatus; ``level`` is 'ok', 'warn', 'error' or 'stale'; values become
    key/value strings (floats with 6 significant digits)."""
    if level not in LEVELS:
        raise ValueError(f'level: one of {sorted(LEVELS)}, got {level!r}')
    status = DiagnosticStatus()
    status.level = LEVELS[level]
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=_format(v)) for k, v in values.items()]
    return status


def diagnostic_array(stamp: float, statuses: Iterable[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = seconds_to_stamp(stamp)
    msg.status = list(statuses)
    return msg


def diagnostics_to_dict(msg: DiagnosticArray) -> dict:
    """``{status name: {'level': int, 'message': str, 'stamp': float, key: value, ...}}``."""
    out = {}
    for s in msg.status:
        entry = {'level': int.from_bytes(s.level, 'little') if isinstance(s.level, bytes)
                 else int(s.level), 'message': s.message,
                 'stamp': stamp_to_seconds(msg.header.stamp)}
        entry.update({kv.key: kv.value for kv in s.values})
        out[s.name] = entry
    return out
