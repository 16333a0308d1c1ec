"""The operator's frames cut into demonstrated sequences, and a sequence as the node learns it."""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import List, Optional, Tuple

import numpy as np

from ..core import Demonstration
from ..data.sequences import CameraSequence, N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG
from ..tasks import camera
from .config import LearnerConfig
from .rejections import Rejections


@dataclass
class _OpenSequence:
    name: str
    marked: bool = False               # named by a 'begin' marker
    first_recv: Optional[float] = None
    stamps: list = field(default_factory=list)
    game_state: list = field(default_factory=list)
    pan_deg: list = field(default_factory=list)
    close_at: Optional[float] = None   # receive time after which an 'end' marker closes it


class DemonstrationSet:
    """The operator's frames cut into demonstrated sequences.

    A frame is an operator JointState (it carries the frame's stamp) paired with the latest
    valid game state (sample and hold: ``/game/state`` has no header, and the two topics of one
    frame may arrive in either order; the pairing is then one frame late, which the features of
    a 60 Hz game do not notice, and it never drifts as counting-based pairing would after a
    dropped message).
    """

    def __init__(self, config: LearnerConfig, rejections: Rejections):
        self.config = config
        self.rejections = rejections
        self._open: Optional[_OpenSequence] = None
        self._counter = 0
        self._last_stamp: Optional[float] = None
        self._last_frame_recv: Optional[float] = None
        self.latest_game_state: Optional[np.ndarray] = None
        self.latest_game_recv: Optional[float] = None
        self.latest_game_stamp: Optional[float] = None     # node-clock time of its arrival
        self.latest_frame: Optional[Tuple[float, float]] = None   # (stamp, recv) of last frame
        # (stamp, pan) of the latest sequence starts, to read (bounded: a long run is flat)
        self.started: deque = deque(maxlen=1000)
        self.frames_accepted = 0
        self._stale_frames = 0     # newest frames paired with the previous sequence's game state
        self._finished: List[CameraSequence] = []

    # inputs
    def add_game_state(self, x: np.ndarray, recv: float, stamp: Optional[float] = None) -> bool:
        x = np.asarray(x, dtype=float)
        if x.shape != (N_GAME_FEATURES,):
            self.rejections.add('game_state', 'wrong_size')
            return False
        if not np.all(np.isfinite(x)):
            self.rejections.add('game_state', 'non_finite')
            return False
        self.latest_game_state, self.latest_game_recv = x, recv
        self.latest_game_stamp = recv if stamp is None else stamp
        if self._stale_frames and self._open is not None:
            # The new sequence's first frames were paired with the previous sequence's game
            # state (it arrived first); this is their own.
            for k in range(1, self._stale_frames + 1):
                self._open.game_state[-k] = x
            self._stale_frames = 0
        return True

    def recent_game_state(self, window: int) -> Optional[np.ndarray]:
        """The last ``window`` game states of the open sequence, oldest first, ending with the
        latest one (only the latest when no sequence is open); None before any."""
        if self.latest_game_state is None:
            return None
        rows = self._open.game_state[-window:] if self._open is not None else []
        if not rows or rows[-1] is not self.latest_game_state:
            rows = rows + [self.latest_game_state]       # it came after the last frame
        return np.asarray(rows[-window:])

    @property
    def game_state_is_stale(self) -> bool:
        """The held game state is the previous sequence's (the new one's has not come yet)."""
        return self._stale_frames > 0

    def add_operator(self, stamp: float, pan_deg: float, recv: float) -> Optional[str]:
        """One operator frame. Returns ``'start'`` when it starts a sequence, ``'frame'`` when
        accepted, None when rejected (counted)."""
        c = self.config
        finished = []
        if not (math.isfinite(stamp) and math.isfinite(pan_deg)):
            self.rejections.add('operator', 'non_finite')
            return None
        if not (PAN_MIN_DEG - c.pan_tolerance_deg <= pan_deg <= PAN_MAX_DEG + c.pan_tolerance_deg):
            self.rejections.add('operator', 'angle_out_of_range')
            return None
        # After a silence the stream starts over (a new bag, a loop): its stamps may restart.
        silent = self._last_frame_recv is not None and recv - self._last_frame_recv > c.gap_s
        if silent:
            self._close(finished)
            self._last_stamp = None
        if self._last_stamp is not None:
            if stamp < self._last_stamp:
                self.rejections.add('operator', 'timestamp_backwards')
                return None
            if stamp - self._last_stamp < c.min_stamp_interval:
                self.rejections.add('operator', 'burst')
                return None
            if stamp - self._last_stamp > c.gap_s:
                self._close(finished)
        starting = self._open is None or not self._open.stamps
        if self.latest_game_state is None or self.latest_game_recv is None or (
                recv - self.latest_game_recv > c.gap_s
                and not (starting and self._last_frame_recv is not None)):
            # (A sequence's first frame may overtake its game state: it is paired with the
            # next one, below.)
            self.rejections.add('operator', 'no_game_state')
            return None
        status = 'frame'
        if self._open is None:
            self._counter += 1
            self._open = _OpenSequence(name=f'seq_{self._counter:04d}')
        if not self._open.stamps:
            status = 'start'
            self._open.first_recv = recv
            self.started.append((stamp, pan_deg))
            # After a silence, a game state that came nearer the previous frame than this one
            # is the previous sequence's: pair these frames with the next one instead.
            prev = self._last_frame_recv
            stale_start = prev is not None and recv > prev \
                and recv - self.latest_game_recv > 0.5 * (recv - prev)
        self._open.stamps.append(stamp)
        self._open.game_state.append(self.latest_game_state)
        self._open.pan_deg.append(float(np.clip(pan_deg, PAN_MIN_DEG, PAN_MAX_DEG)))
        if status == 'start':
            self._stale_frames = int(stale_start)
        elif self._stale_frames:
            self._stale_frames += 1
        self._last_stamp = stamp
        self._last_frame_recv = recv
        self.latest_frame = (stamp, recv)
        self.frames_accepted += 1
        self._finished.extend(finished)
        return status

    def add_marker(self, text: str, recv: float) -> bool:
        parts = text.strip().split(maxsplit=1)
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
            self._open = _OpenSequence(name=name or f'seq_{self._counter:04d}', marked=True)
            self._last_stamp = None       # a new sequence may restart its stamps
        elif self._open is not None:
            # Frames of this sequence may still be in flight on the other topics.
            self._open.close_at = recv + self.config.marker_grace_s
        return True

    def poll(self, now: float) -> List[CameraSequence]:
        """Sequences finished by markers, gaps or silence up to ``now`` (receive time)."""
        o = self._open
        if o is not None and o.stamps and (
                (o.close_at is not None and now >= o.close_at)
                or (self._last_frame_recv is not None and now - self._last_frame_recv > self.config.gap_s)):
            self._close(self._finished)
        out, self._finished = self._finished, []
        return out

    def _close(self, finished: list) -> None:
        o, self._open = self._open, None
        self._stale_frames = 0
        if o is None or not o.stamps:
            self._open = o          # a named sequence that has no frames yet stays open
            return
        if len(o.stamps) < self.config.min_frames:
            self.rejections.add('demonstration', 'short_sequence')
            return
        finished.append(CameraSequence(np.asarray(o.game_state), np.asarray(o.pan_deg),
                                       rate_hz=self.config.frame_rate, name=o.name))

    @property
    def open_frames(self) -> int:
        return 0 if self._open is None else len(self._open.stamps)


def node_demonstration(seq: CameraSequence, learner_options: dict, window: int) -> Demonstration:
    """The core demonstration of one sequence as the node learns it: Adv_SL (the game starts at
    the operator's first pan, as the controller does at every sequence start), features on the
    causal ``window`` mean of X that the planner applies too."""
    if window > 1:
        seq = replace(seq, game_state=camera.window_mean(seq.game_state, window))
    return camera.demonstration_from_sequence(seq, learner_options, with_start=True)
