"""A task's demonstrator frames cut into demonstrated sequences, each with its setting.

The cutting is the camera's (:class:`aioc_ros.online.demonstrations.DemonstrationSet`):
``begin``/``end`` markers (with ``marker_grace_s`` for frames still in flight after an
``end``, and for a ``begin`` that arrives after its sequence's first frames), a silence of
``gap_s`` in receive time or a jump of ``gap_s`` in header stamps, sequences shorter than
``min_frames`` dropped; stamps going backwards and bursts rejected. What is new is the
*setting*: latched inputs (navigation: terrain, map, goal) that define the task instance. A
sequence is recorded in one setting, so a change of setting closes the open sequence (the
same value sent again is no change).

Rejections are counted under ``demonstrator/<reason>`` (frames), ``marker/<reason>``,
``<setting input>/<reason>`` and ``demonstration/<reason>`` (a closed sequence the task cannot
turn into a demonstration, e.g. ``no_goal``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Optional

import numpy as np

from ..tasks import DemonstrationFrame, DemonstrationSequence, Task, TaskInputError
from .rejections import Rejections
from .task_config import TaskLearnerConfig


@dataclass
class _Open:
    name: str
    marked: bool = False               # named by a 'begin' marker
    first_recv: Optional[float] = None
    frames: list = field(default_factory=list)
    setting: Any = None                # the setting of its first frame
    close_at: Optional[float] = None   # receive time after which an 'end' marker closes it


class TaskDemonstrationSet:
    """Frames and latched settings in; :class:`DemonstrationSequence`s out (:meth:`poll`)."""

    def __init__(self, task: Task, config: TaskLearnerConfig, rejections: Rejections):
        self.task = task
        self.config = config
        self.rejections = rejections
        self.setting: Any = None
        self.setting_received: dict = {}     # input name -> receive time of its latest value
        self.setting_changes = 0
        self._open: Optional[_Open] = None
        self._counter = 0
        self._last_stamp: Optional[float] = None
        self._last_frame_recv: Optional[float] = None
        self.latest_frame: Optional[tuple] = None     # (stamp, recv, observation)
        self.frames_accepted = 0
        self._finished: List[DemonstrationSequence] = []

    # inputs
    def add_setting(self, name: str, value: Any, recv: float) -> bool:
        """One latched input; a change closes the open sequence (it was another setting's)."""
        try:
            new = self.task.update_setting(self.setting, name, value)
        except TaskInputError as e:
            self.rejections.add(str(name), e.reason)
            return False
        except (TypeError, ValueError, IndexError, KeyError):   # a value of the wrong kind
            self.rejections.add(str(name), 'bad_value')
            return False
        self.setting_received[name] = recv
        if self._same(new, self.setting):
            return True        # a latched input sent again (a late joiner, a player loop)
        self._close(self._finished)
        self.setting = new
        self.setting_changes += 1
        return True

    def _same(self, a: Any, b: Any) -> bool:
        """The two settings hold the same arrays (the task's ``setting_arrays``)."""
        if a is None or b is None:
            return a is b
        x, y = self.task.setting_arrays(a), self.task.setting_arrays(b)
        return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)

    def add_frame(self, stamp: float, observation: np.ndarray, recv: float,
                  context: Optional[np.ndarray] = None) -> Optional[str]:
        """One demonstrator frame: ``'start'`` when it starts a sequence, ``'frame'`` when
        accepted, None when rejected (counted)."""
        c = self.config
        try:
            frame: DemonstrationFrame = self.task.frame(float(stamp), np.asarray(observation),
                                                        context, self.setting)
        except TaskInputError as e:
            self.rejections.add('demonstrator', e.reason)
            return None
        except (TypeError, ValueError, IndexError, KeyError):
            self.rejections.add('demonstrator', 'bad_value')
            return None
        if self.task.setting_inputs and self.setting is None:
            self.rejections.add('demonstrator', 'no_setting')
            return None
        finished: list = []
        # After a silence the stream starts over (a new bag, a loop): its stamps may restart.
        if self._last_frame_recv is not None and recv - self._last_frame_recv > c.gap_s:
            self._close(finished)
            self._last_stamp = None
        if self._last_stamp is not None:
            if frame.stamp < self._last_stamp:
                self.rejections.add('demonstrator', 'timestamp_backwards')
                return None
            if frame.stamp - self._last_stamp < c.min_stamp_interval:
                self.rejections.add('demonstrator', 'burst')
                return None
            if frame.stamp - self._last_stamp > c.gap_s:
                self._close(finished)
        status = 'frame'
        if self._open is None:
            self._counter += 1
            self._open = _Open(name=f'seq_{self._counter:04d}')
        if not self._open.frames:
            status = 'start'
            self._open.first_recv = recv
            self._open.setting = self.setting
        self._open.frames.append(frame)
        self._last_stamp = frame.stamp
        self._last_frame_recv = recv
        self.latest_frame = (frame.stamp, recv, frame.observation)
        self.frames_accepted += 1
        self._finished.extend(finished)
        return status

    def add_marker(self, text: str, recv: float) -> bool:
        parts = str(text).strip().split(maxsplit=1)
        if not parts or parts[0] not in ('begin', 'end'):
            self.rejections.add('marker', 'unknown_marker')
            return False
        name = parts[1] if len(parts) > 1 else ''
        if parts[0] == 'begin':
            o = self._open
            if o is not None and not o.marked and o.first_recv is not None \
                    and recv - o.first_recv <= self.config.marker_grace_s:
                # The marker came after the sequence's first frames (topics are not ordered
                # with each other): they belong to it.
                o.name, o.marked = name or o.name, True
                return True
            self._close(self._finished)
            self._counter += 1
            self._open = _Open(name=name or f'seq_{self._counter:04d}', marked=True)
            self._last_stamp = None       # a new sequence may restart its stamps
        elif self._open is not None:
            # Frames of this sequence may still be in flight.
            self._open.close_at = recv + self.config.marker_grace_s
        return True

    def poll(self, now: float) -> List[DemonstrationSequence]:
        """Sequences finished by markers, gaps, silence or a new setting up to ``now``."""
        o = self._open
        if o is not None and o.frames and (
                (o.close_at is not None and now >= o.close_at)
                or (self._last_frame_recv is not None
                    and now - self._last_frame_recv > self.config.gap_s)):
            self._close(self._finished)
        out, self._finished = self._finished, []
        return out

    def _close(self, finished: list) -> None:
        o, self._open = self._open, None
        if o is None or not o.frames:
            self._open = o          # a named sequence that has no frames yet stays open
            return
        if len(o.frames) < self.config.min_frames:
            self.rejections.add('demonstration', 'short_sequence')
            return
        seq = DemonstrationSequence.from_frames(o.frames, o.setting, o.name)
        try:
            # Refused here, not in the update process: a sequence the task cannot learn from
            # (no goal yet, say) must not reach the journal or the learner.
            self.task.demonstration(seq)
        except TaskInputError as e:
            self.rejections.add('demonstration', e.reason)
            return
        except ValueError:
            self.rejections.add('demonstration', 'invalid')
            return
        finished.append(seq)

    @property
    def open_frames(self) -> int:
        return 0 if self._open is None else len(self._open.frames)
