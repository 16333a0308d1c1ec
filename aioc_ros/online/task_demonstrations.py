"""A task's demonstrator frames cut into demonstrated sequences, each with its setting.

The cutting is the camera's (:mod:`aioc_ros.online.cutting`, shared):
``begin``/``end`` markers (with ``marker_grace_s`` for frames still in flight after an
``end``, and for a ``begin`` that arrives after its sequence's first frames), a silence of
``gap_s`` in receive time or a jump of ``gap_s`` in header stamps, sequences shorter than
``min_frames`` dropped; stamps going backwards and bursts rejected. What is new is the
*setting*: latched inputs (navigation: terrain, map, goal) that define the task instance. Each
frame is joined with the setting its stamp falls in (see :class:`TaskDemonstrationSet`), and a
sequence is recorded in one setting: a frame in another setting closes the open sequence (the
same value sent again is no change).

Rejections are counted under ``demonstrator/<reason>`` (frames), ``marker/<reason>``,
``<setting input>/<reason>`` and ``demonstration/<reason>`` (a closed sequence the task cannot
turn into a demonstration, e.g. ``no_goal``).
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from typing import Any, Optional

import numpy as np

from ..tasks import DemonstrationFrame, DemonstrationSequence, Task, TaskInputError
from .cutting import OpenSequence, SequenceCutter
from .rejections import Rejections
from .task_config import TaskLearnerConfig


# A setting stamped this far (s) before the newest one, and changing what it holds in, is a
# stream started over on another time base (a second bag after the first), not a late input.
RESTART_S = 60.0


class TaskDemonstrationSet(SequenceCutter):
    """Frames and latched settings in; :class:`DemonstrationSequence`s out (:meth:`poll`).

    **Frames are joined with their setting by stamp.** A setting input with a header stamp (a
    map, a goal) holds from its stamp on; a frame takes the setting that the inputs stamped at
    or before it make, folded in stamp order (so a goal sent after its map, but arriving
    first, still comes after it). An input without a stamp (the terrain, a Float64MultiArray;
    a header stamped 0) takes the stamp of the next stamped input that arrives, or, when none
    comes within ``join_wait_s``, holds for the frames stamped after the newest one received
    before it.
    Frames and markers are cut ``join_wait_s`` after their arrival (in arrival order, so the
    cut is the same), which lets a setting delivered late still reach the frames it covers:
    the frames of one task are then never joined with the next task's setting, nor the first
    frames of a task with the previous one, whatever the interleaving of the topics within
    that bound. A frame whose setting differs from its open sequence's closes it.
    """

    frame_topic = 'demonstrator'

    def __init__(self, task: Task, config: TaskLearnerConfig, rejections: Rejections):
        super().__init__(config, rejections)
        self.task = task
        self.setting: Any = None             # the newest setting (what the learner plans in)
        self.setting_received: dict = {}     # input name -> receive time of its latest value
        self.setting_changes = 0
        self.setting_restarts = 0            # setting stamps that started over (RESTART_S)
        self.latest_frame: Optional[tuple] = None     # (stamp, recv, observation)
        # (stamp, arrival, name, value) of setting inputs, in stamp order; unstamped ones
        # waiting for a stamp: (recv, stamp after the newest frame at arrival, name, value)
        self._inputs: list = []
        self._unstamped: deque = deque()
        self._arrivals = 0
        self._line: deque = deque()          # (recv, 'frame' | 'marker', payload)
        self._newest_frame: Optional[float] = None
        self._arrived: Optional[tuple] = None          # (stamp, recv) of the last frame taken

    # inputs
    def add_setting(self, name: str, value: Any, recv: float,
                    stamp: Optional[float] = None) -> bool:
        """One latched input, stamped ``stamp`` s (None or 0: unstamped, see the class)."""
        self._release(recv)
        try:
            # Checked in the setting it holds in: the inputs stamped before it (the newest
            # setting for an unstamped one).
            base = self.setting_at(float(stamp)) if stamp else self._newest()
            self.task.update_setting(base, name, value)
        except TaskInputError as e:
            self.rejections.add(str(name), e.reason)
            return False
        except (TypeError, ValueError, IndexError, KeyError):   # a value of the wrong kind
            self.rejections.add(str(name), 'bad_value')
            return False
        self.setting_received[name] = recv
        if stamp and self._restarts(float(stamp), name, value):
            # The setting stamps started over (another bag, a restarted simulation): nothing
            # stamped on the old time base joins what comes after the jump.
            self._inputs = []
            self.setting_restarts += 1
        if stamp:
            while self._unstamped:
                _, _, n, v = self._unstamped.popleft()
                self._insert(float(stamp), n, v)
            self._insert(float(stamp), name, value)
        else:
            # Without a stamped input to follow, it holds for the frames received after it.
            after = -math.inf if self._newest_frame is None \
                else math.nextafter(self._newest_frame, math.inf)
            self._unstamped.append((recv, after, name, value))
        new = self._newest()
        if not self._same(new, self.setting):
            self.setting = new
            self.setting_changes += 1
        return True

    def _restarts(self, stamp: float, name: str, value: Any) -> bool:
        """A stamped input far behind the newest one (more than ``RESTART_S``) that changes
        the setting it would hold in: its stream started over on another time base. (A
        latched input re-sent with its old stamp changes nothing, so it is no restart.)"""
        if not self._inputs or stamp >= self._inputs[-1][0] - RESTART_S:
            return False
        base = self.setting_at(stamp)
        try:
            changed = self.task.update_setting(base, name, value)
        except (TaskInputError, TypeError, ValueError, IndexError, KeyError):
            return False
        return not self._same(changed, base)

    def _insert(self, stamp: float, name: str, value: Any) -> None:
        self._arrivals += 1
        bisect.insort(self._inputs, (stamp, self._arrivals, name, value),
                      key=lambda r: (r[0], r[1]))

    def _newest(self) -> Any:
        """The setting of every input received, stamped ones in stamp order, then the rest."""
        return self._fold([(n, v) for _, _, n, v in self._inputs]
                          + [(n, v) for _, _, n, v in self._unstamped])

    def setting_at(self, stamp: float) -> Any:
        """The setting the inputs stamped at or before ``stamp`` make (None before any)."""
        k = bisect.bisect_right([r[0] for r in self._inputs], stamp)
        return self._fold([(n, v) for _, _, n, v in self._inputs[:k]])

    def _fold(self, inputs: list) -> Any:
        setting = None
        for name, value in inputs:
            try:
                setting = self.task.update_setting(setting, name, value)
            except (TaskInputError, TypeError, ValueError, IndexError, KeyError):
                pass                 # refused on arrival already, or made moot by a later map
        return setting

    def _same(self, a: Any, b: Any) -> bool:
        """The two settings hold the same arrays (the task's ``setting_arrays``)."""
        if a is None or b is None:
            return a is b
        x, y = self.task.setting_arrays(a), self.task.setting_arrays(b)
        return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)

    def add_frame(self, stamp: float, observation: np.ndarray, recv: float,
                  context: Optional[np.ndarray] = None,
                  arrival: Optional[float] = None) -> Optional[str]:
        """One demonstrator frame (``arrival``: its receipt by the middleware, which places
        the markers among the frames, :mod:`aioc_ros.online.cutting`): ``'waiting'`` (it is cut ``join_wait_s`` later, or at
        :meth:`poll`), None when refused at once (counted): before any setting input
        (``no_setting``), or invalid in the newest setting."""
        self._release(recv)
        try:
            # What is wrong with the frame in the newest setting is refused at once; it is
            # checked again in its own setting when it is cut.
            stamp = float(stamp)
            obs = np.asarray(observation)
            f = self.task.frame(stamp, obs, context, self.setting)
        except TaskInputError as e:
            self.rejections.add('demonstrator', e.reason)
            return None
        except (TypeError, ValueError, IndexError, KeyError):
            self.rejections.add('demonstrator', 'bad_value')
            return None
        if self.task.setting_inputs and self.setting is None:
            self.rejections.add('demonstrator', 'no_setting')     # nothing to join it with
            return None
        if not self._in_order(f.stamp, recv):
            return None
        self.latest_frame = (f.stamp, recv, f.observation)   # for planning without a learner pose
        self._newest_frame = stamp if self._newest_frame is None else max(self._newest_frame,
                                                                          stamp)
        self._line.append((recv, 'frame', (stamp, obs, context, arrival)))
        self._release(recv)
        return 'waiting'

    def _in_order(self, stamp: float, recv: float) -> bool:
        """The cutter's refusals that arrival order decides, made at once: stamps backwards
        and bursts (a silence of ``gap_s`` or a ``begin`` lets the stamps start over)."""
        c, last = self.config, self._arrived
        if last is not None and recv - last[1] <= c.gap_s:
            if stamp < last[0]:
                self.rejections.add(self.frame_topic, 'timestamp_backwards')
                return False
            if stamp - last[0] < c.min_stamp_interval:
                self.rejections.add(self.frame_topic, 'burst')
                return False
        self._arrived = (stamp, recv)
        return True

    def add_marker(self, text: str, recv: float, arrival: Optional[float] = None) -> bool:
        """A begin/end marker, cut ``join_wait_s`` later, in its place among the frames
        (by its ``arrival`` at the middleware when given, :mod:`aioc_ros.online.cutting`)."""
        self._release(recv)
        parts = str(text).strip().split(maxsplit=1)
        if not parts or parts[0] not in ('begin', 'end'):
            self.rejections.add('marker', 'unknown_marker')
            return False
        if parts[0] == 'begin':
            self._arrived = None          # a new sequence may restart its stamps
        self._line.append((recv, 'marker', (text, arrival)))
        return True

    def _release(self, now: float) -> None:
        """Cut what arrived ``join_wait_s`` before ``now``; unstamped inputs that waited as
        long for a stamped one hold from the newest frame on."""
        wait = self.config.join_wait_s
        while self._unstamped and now - self._unstamped[0][0] >= wait:
            _, after, n, v = self._unstamped.popleft()
            self._insert(after, n, v)
        while self._line and now - self._line[0][0] >= wait:
            recv, kind, payload = self._line.popleft()
            if kind == 'marker':
                SequenceCutter.add_marker(self, payload[0], recv, payload[1])
            else:
                self._cut_frame(*payload, recv)
        self._forget()

    def _forget(self) -> None:
        """Drop inputs no frame still to be cut can need: per input name, those older than
        the newest one stamped at or before the oldest frame in line (or the newest frame)."""
        frames = [p[0] for _, kind, p in self._line if kind == 'frame']
        oldest = min(frames) if frames else self._newest_frame
        if oldest is None or len(self._inputs) < 16:
            return
        keep, seen = [], set()
        for r in reversed(self._inputs):
            if r[0] > oldest or r[2] not in seen:
                keep.append(r)
                if r[0] <= oldest:
                    seen.add(r[2])
        self._inputs = keep[::-1]

    def _cut_frame(self, stamp: float, observation, context, arrival: Optional[float],
                   recv: float) -> None:
        setting = self.setting_at(stamp)
        if self.task.setting_inputs and setting is None:
            self.rejections.add('demonstrator', 'no_setting')
            return
        try:
            frame: DemonstrationFrame = self.task.frame(stamp, observation, context, setting)
        except TaskInputError as e:
            self.rejections.add('demonstrator', e.reason)
            return
        except (TypeError, ValueError, IndexError, KeyError):
            self.rejections.add('demonstrator', 'bad_value')
            return
        finished: list = []
        if self._open is not None and self._open.frames \
                and not self._same(setting, self._open.setting):
            self._close(finished)          # a sequence is recorded in one setting
            self._last_stamp = None
        if not self._admit(frame.stamp, recv, finished, arrival):
            self._finished.extend(finished)
            return
        self._append(frame.stamp, recv, frame, finished, setting)

    @property
    def open_frames(self) -> int:
        """Frames of the open sequence, with those still to be cut."""
        return super().open_frames + sum(kind == 'frame' for _, kind, _ in self._line)

    def poll(self, now: float) -> list:
        """Sequences finished up to ``now`` (receive time): what arrived ``join_wait_s``
        before it is cut first, and silences are judged on that delayed time."""
        self._release(now)
        return super().poll(now - self.config.join_wait_s)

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
