"""The operator's frames cut into demonstrated sequences, and a sequence as the node learns it."""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Optional, Tuple

import numpy as np

from ..core import Demonstration
from ..tasks.camera.sequences import CameraSequence, N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG
from ..tasks import camera
from .config import LearnerConfig
from .cutting import OpenSequence, SequenceCutter
from .rejections import Rejections
from .ticks import MAX_PENDING_TICKS, ControlInput, StampTicks


class DemonstrationSet(SequenceCutter):
    """The operator's frames cut into demonstrated sequences (:mod:`aioc_ros.online.cutting`).

    A frame is an operator JointState (it carries the frame's stamp) joined with its game state;
    a frame's row is ``[stamp, game_state, pan_deg]``.

    *Stamped game states* (``/game/presence``, a JointState with the frame's header stamp) are
    joined by stamp: an operator frame takes the game state whose stamp is nearest to its own
    within ``join_tolerance_s``. Either may arrive first: an operator frame waits for its game
    state, and a game state for its frame, at most ``join_wait_s`` (receive time). A frame
    whose game state has not come by then, or whose game state can no longer come (one stamped
    after it has arrived: each topic arrives in order), is refused (``operator/no_game_state``);
    a game state that the operator's frames have passed without taking it is counted
    (``game_state/no_operator_frame``; without an operator stream, game states only steer).
    Frames are cut in stamp order whatever the interleaving of the two topics, so the same
    bag gives the same demonstrations through DDS and offline. A stamp more than ``gap_s``
    before the newest of its topic starts that stream over (a new bag, a loop): partners still
    waiting from before it are dropped.

    *Unstamped game states* (``/game/state``, Float64MultiArray, older bags and publishers):
    sample and hold, by arrival. An operator frame takes the latest game state; a sequence's
    first frames, when they overtake their game state after a silence, take the next one. Once
    a stamped game state has arrived, unstamped ones are refused (``game_state/unstamped``).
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
        self.starts: list = []     # (stamp, pan) of starts since the facade last took them
        self._stale_frames = 0     # newest frames paired with the previous sequence's game state
        self.stamped = False       # stamped game states arrived: frames are joined by stamp
        self._states: deque = deque()     # (stamp, x, recv): stamped game states not yet joined
        self._waiting: deque = deque()    # (stamp, pan, recv, arrival): frames waiting for a game state
        self._newest_state: Optional[float] = None     # stamp of the newest stamped game state
        self._newest_frame: Optional[float] = None     # stamp of the newest operator frame
        self.joined = 0
        # Frames a control tick answers (chosen by stamp, per sequence), not yet planned.
        self.ticks: deque = deque()
        self.ticks_dropped = 0             # pushed out of a full queue (the planner lagged)
        self._tick_sequence: Optional[OpenSequence] = None
        self._schedule = StampTicks()

    # inputs
    def add_game_state(self, x: np.ndarray, recv: float, stamp: Optional[float] = None,
                       header_stamp: Optional[float] = None) -> bool:
        """One game state; ``header_stamp`` (s) when it came on the stamped carrier, None for
        an unstamped one. ``stamp``: its arrival on the node clock (what a command answers when
        no operator frame carries a stamp)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (N_GAME_FEATURES,):
            self.rejections.add('game_state', 'wrong_size')
            return False
        if not np.all(np.isfinite(x)):
            self.rejections.add('game_state', 'non_finite')
            return False
        if header_stamp is None and self.stamped:
            self.rejections.add('game_state', 'unstamped')
            return False
        if header_stamp is not None and not math.isfinite(header_stamp):
            self.rejections.add('game_state', 'non_finite')
            return False
        self.latest_game_state, self.latest_game_recv = x, recv
        self.latest_game_stamp = recv if stamp is None else stamp
        if header_stamp is not None:
            self.stamped = True
            self._expire(recv)
            if self._newest_state is not None and header_stamp < self._newest_state - self.config.gap_s:
                self._restart(header_stamp)
            self._newest_state = header_stamp
            self._states.append((float(header_stamp), x, recv))
            self._resolve()
            return True
        while self._waiting:           # frames that waited for a stamped one: none comes
            self._waiting.popleft()
            self.rejections.add('operator', 'no_game_state')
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

    def add_operator(self, stamp: float, pan_deg: float, recv: float,
                     arrival: Optional[float] = None) -> Optional[str]:
        """One operator frame (``arrival``: its receipt by the middleware, which places the
        markers among the frames, :mod:`aioc_ros.online.cutting`). Returns ``'start'`` when it starts a sequence, ``'frame'`` when
        accepted, ``'waiting'`` when it waits for its game state (stamped game states), None
        when rejected (counted)."""
        c = self.config
        if not (math.isfinite(stamp) and math.isfinite(pan_deg)):
            self.rejections.add('operator', 'non_finite')
            return None
        if not (PAN_MIN_DEG - c.pan_tolerance_deg <= pan_deg <= PAN_MAX_DEG + c.pan_tolerance_deg):
            self.rejections.add('operator', 'angle_out_of_range')
            return None
        if self.stamped or self.latest_game_state is None:
            # (Before any game state, the carrier is not known yet: the frame waits.)
            self._expire(recv)
            if self._newest_frame is not None and stamp < self._newest_frame - c.gap_s:
                self._restart(stamp)
            self._newest_frame = stamp
            self._waiting.append((float(stamp), float(pan_deg), recv, arrival))
            before = self.frames_accepted, len(self.starts)
            self._resolve()
            if (self.frames_accepted, len(self.starts)) == before:
                return 'waiting' if self._waiting and self._waiting[-1][0] == stamp else None
            return 'start' if len(self.starts) > before[1] else 'frame'
        finished: list = []
        if not self._admit(stamp, recv, finished, arrival):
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
        status = self._frame(stamp, self.latest_game_state, pan_deg, recv, finished)
        if status == 'start':
            self._stale_frames = int(stale_start)
        elif status is not None and self._stale_frames:
            self._stale_frames += 1
        return status

    def _frame(self, stamp: float, x: np.ndarray, pan_deg: float, recv: float,
               finished: list) -> str:
        """Append an admitted frame with its game state."""
        status = self._append(stamp, recv, [stamp, x, float(np.clip(pan_deg, PAN_MIN_DEG,
                                                                     PAN_MAX_DEG))], finished)
        if status == 'start':
            self.started.append((stamp, pan_deg))
            self.starts.append((stamp, pan_deg))
        self.latest_frame = (stamp, recv)
        return status

    # the join by stamp
    def _resolve(self) -> None:
        """Join waiting frames, oldest first, with their game states; refuse those whose game
        state can no longer come; stop at the first that must still wait."""
        tol = self.config.join_tolerance_s
        while self._waiting:
            stamp, pan, recv, arrival = self._waiting[0]
            # Game states the frames have passed: no later frame can take them.
            while self._states and self._states[0][0] < stamp - tol:
                self._states.popleft()
                self.rejections.add('game_state', 'no_operator_frame')
            match = None
            for k, (s, _, _) in enumerate(self._states):
                if s > stamp + tol:
                    break
                if match is None or abs(s - stamp) < abs(self._states[match][0] - stamp):
                    match = k
            if match is None:
                if self._newest_state is not None and self._newest_state > stamp + tol:
                    self._waiting.popleft()        # its game state was lost: it cannot come
                    self.rejections.add('operator', 'no_game_state')
                    continue
                return                              # wait for it
            self._waiting.popleft()
            for _ in range(match):                  # nearer ones of a burst: not this frame's
                self._states.popleft()
                self.rejections.add('game_state', 'no_operator_frame')
            _, x, state_recv = self._states.popleft()
            finished: list = []
            # The frame is complete when its second part arrived: that is its receive time.
            at = max(recv, state_recv)
            if self._admit(stamp, at, finished, arrival):
                self._frame(stamp, x, pan, at, finished)
                self.joined += 1
            else:
                self._finished.extend(finished)

    def _appended(self, o: OpenSequence, stamp: float, recv: float) -> None:
        """Queue the frame for a control tick when its stamp is due in its sequence's
        schedule (:class:`~aioc_ros.online.ticks.StampTicks`, phase from its first frame)."""
        if o is not self._tick_sequence:
            self._tick_sequence, self._schedule = o, StampTicks()
        c = self.config
        if self._schedule.due(stamp, 1.0 / c.control_rate, 1.0 / c.frame_rate):
            if len(self.ticks) >= MAX_PENDING_TICKS:
                self.ticks.popleft()
                self.ticks_dropped += 1
            self.ticks.append(ControlInput(float(stamp), float(recv), o.frames,
                                           len(o.frames) - 1))

    def tick_ready(self, tick: ControlInput) -> bool:
        """False while the frame's game state is the previous sequence's (unstamped game
        states, a first frame that overtook its own): it is repaired when that comes."""
        if not self._stale_frames or self._open is None or tick.rows is not self._open.frames:
            return True
        return tick.index < len(tick.rows) - self._stale_frames

    def _expire(self, now: float) -> None:
        """Refuse frames that waited ``join_wait_s`` for their game state; forget game states
        that waited as long for a frame (with no operator, game states only steer)."""
        wait = self.config.join_wait_s
        while self._waiting and now - self._waiting[0][2] > wait:
            self._waiting.popleft()
            self.rejections.add('operator', 'no_game_state')
            self._resolve()
        while self._states and now - self._states[0][2] > wait:
            self._states.popleft()

    def _restart(self, stamp: float) -> None:
        """A stream started over at ``stamp``: what waits from before it will find no partner."""
        horizon = stamp + self.config.gap_s
        for k in range(len(self._waiting)):
            w = self._waiting.popleft()
            if w[0] > horizon:
                self.rejections.add('operator', 'no_game_state')
            else:
                self._waiting.append(w)
        self._states = deque(s for s in self._states if s[0] <= horizon)
        self._newest_state = max((s[0] for s in self._states), default=None)
        self._newest_frame = max((w[0] for w in self._waiting), default=None)

    def poll(self, now: float) -> list:
        """Sequences finished up to ``now`` (receive time); frames still waiting for their game
        state keep the open sequence open until they are joined or refused."""
        if self.stamped or self._waiting:
            self._expire(now)
            if self._waiting:
                out, self._finished = self._finished, []
                return out
        return super().poll(now)

    def add_marker(self, text: str, recv: float, arrival: Optional[float] = None) -> bool:
        if self.stamped or self._waiting:
            self._expire(recv)        # frames still waiting from before it are settled first
        return super().add_marker(text, recv, arrival)

    def take_starts(self) -> list:
        """(stamp, pan) of the sequences started since the last call."""
        out, self.starts = self.starts, []
        return out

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
