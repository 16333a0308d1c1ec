"""A task's demonstrator frames cut into demonstrated sequences, each with its setting.

The cutting is the camera's (:mod:`aioc_ros.online.cutting`, shared):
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

from typing import Any, Optional

import numpy as np

from ..tasks import DemonstrationFrame, DemonstrationSequence, Task, TaskInputError
from .cutting import OpenSequence, SequenceCutter
from .rejections import Rejections
from .task_config import TaskLearnerConfig


class TaskDemonstrationSet(SequenceCutter):
    """Frames and latched settings in; :class:`DemonstrationSequence`s out (:meth:`poll`)."""

    frame_topic = 'demonstrator'

    def __init__(self, task: Task, config: TaskLearnerConfig, rejections: Rejections):
        super().__init__(config, rejections)
        self.task = task
        self.setting: Any = None
        self.setting_received: dict = {}     # input name -> receive time of its latest value
        self.setting_changes = 0
        self.latest_frame: Optional[tuple] = None     # (stamp, recv, observation)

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
        if not self._admit(frame.stamp, recv, finished):
            return None
        status = self._append(frame.stamp, recv, frame, finished, self.setting)
        self.latest_frame = (frame.stamp, recv, frame.observation)
        return status

    def _build(self, o: OpenSequence) -> Optional[DemonstrationSequence]:
        seq = DemonstrationSequence.from_frames(o.frames, o.setting, o.name)
        try:
            # Refused here, not in the update process: a sequence the task cannot learn from
            # (no goal yet, say) must not reach the journal or the learner.
            self.task.demonstration(seq)
        except TaskInputError as e:
            self.rejections.add('demonstration', e.reason)
            return None
        except ValueError:
            self.rejections.add('demonstration', 'invalid')
            return None
        return seq
