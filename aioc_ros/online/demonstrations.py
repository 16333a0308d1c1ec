"""The operator's frames cut into demonstrated sequences, and a sequence as the node learns it."""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Optional, Tuple

import numpy as np

from ..core import Demonstration
from ..data.sequences import CameraSequence, N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG
from ..tasks import camera
from .config import LearnerConfig
from .cutting import OpenSequence, SequenceCutter
from .rejections import Rejections


class DemonstrationSet(SequenceCutter):
    """The operator's frames cut into demonstrated sequences (:mod:`aioc_ros.online.cutting`).

    A frame is an operator JointState (it carries the frame's stamp) paired with the latest
    valid game state (sample and hold: ``/game/state`` has no header, and the two topics of one
    frame may arrive in either order; the pairing is then one frame late, which the features of
    a 60 Hz game do not notice, and it never drifts as counting-based pairing would after a
    dropped message). A frame's row is ``[stamp, game_state, pan_deg]``.
    """

    frame_topic = 'operator'

    def __init__(self, config: LearnerConfig, rejections: Rejections):
        super().__init__(config, rejections)
        self.latest_game_state: Optional[np.ndarray] = None
        self.latest_game_recv: Optional[float] = None
        self.latest_game_stamp: Optional[float] = None     # node-clock time of its arrival
        self.latest_frame: Optional[Tuple[float, float]] = None   # (stamp, recv) of last frame
        # (stamp, pan) of the latest sequence starts, to read (bounded: a long run is flat)
        self.started: deque = deque(maxlen=1000)
        self._stale_frames = 0     # newest frames paired with the previous sequence's game state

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
                self._open.frames[-k][1] = x
            self._stale_frames = 0
        return True

    def recent_game_state(self, window: int) -> Optional[np.ndarray]:
        """The last ``window`` game states of the open sequence, oldest first, ending with the
        latest one (only the latest when no sequence is open); None before any."""
        if self.latest_game_state is None:
            return None
        rows = [r[1] for r in self._open_rows()[-window:]]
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
        finished: list = []
        if not (math.isfinite(stamp) and math.isfinite(pan_deg)):
            self.rejections.add('operator', 'non_finite')
            return None
        if not (PAN_MIN_DEG - c.pan_tolerance_deg <= pan_deg <= PAN_MAX_DEG + c.pan_tolerance_deg):
            self.rejections.add('operator', 'angle_out_of_range')
            return None
        if not self._admit(stamp, recv, finished):
            return None
        starting = self._starting
        if self.latest_game_state is None or self.latest_game_recv is None or (
                recv - self.latest_game_recv > c.gap_s
                and not (starting and self._last_frame_recv is not None)):
            # (A sequence's first frame may overtake its game state: it is paired with the
            # next one, below.)
            self.rejections.add('operator', 'no_game_state')
            return None
        # After a silence, a game state that came nearer the previous frame than this one
        # is the previous sequence's: pair these frames with the next one instead.
        prev = self._last_frame_recv
        stale_start = starting and prev is not None and recv > prev \
            and recv - self.latest_game_recv > 0.5 * (recv - prev)
        status = self._append(stamp, recv, [stamp, self.latest_game_state,
                                            float(np.clip(pan_deg, PAN_MIN_DEG, PAN_MAX_DEG))],
                              finished)
        if status == 'start':
            self.started.append((stamp, pan_deg))
            self._stale_frames = int(stale_start)
        elif self._stale_frames:
            self._stale_frames += 1
        self.latest_frame = (stamp, recv)
        return status

    def _closing(self) -> None:
        self._stale_frames = 0

    def _build(self, o: OpenSequence) -> CameraSequence:
        return CameraSequence(np.asarray([r[1] for r in o.frames]),
                              np.asarray([r[2] for r in o.frames]),
                              rate_hz=self.config.frame_rate, name=o.name)


def node_demonstration(seq: CameraSequence, learner_options: dict, window: int) -> Demonstration:
    """The core demonstration of one sequence as the node learns it: Adv_SL (the game starts at
    the operator's first pan, as the controller does at every sequence start), features on the
    causal ``window`` mean of X that the planner applies too."""
    if window > 1:
        seq = replace(seq, game_state=camera.window_mean(seq.game_state, window))
    return camera.demonstration_from_sequence(seq, learner_options, with_start=True)
