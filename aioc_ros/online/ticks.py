"""Which inputs a control tick answers, and when an input starts one.

:class:`StampTicks` chooses the frames of a sequence that a control tick answers, by their
header stamps alone: the sequence's first frame, then the first frame at or after each further
``1 / control_rate`` s of stamps (every sixth frame at 60 Hz frames and 10 Hz control). The
node and the offline replay queue those frames (:class:`ControlInput`) and plan each from the
inputs up to its stamp, so the commands are a function of the stamped inputs, not of when they
arrived or when a solve ran.

:class:`InputTicks` is for inputs without a frame stream (a camera steered by game states
alone, navigation's poses): there a tick starts on an input by the node clock of its arrival.

A free-running control timer answers the latest input, which has waited for it anywhere between
0 and one input period: at 60 Hz frames and 10 Hz control, up to 16.7 ms of a command's latency
that no solver can remove. Started by the input instead, the plan answers that input at once.

Ticks keep their phase (one due every ``period`` of the node clock), and an input up to half an
input period early still takes the tick, so that jittered 60 Hz frames give exactly every sixth
frame at 10 Hz rather than alternately the sixth and the seventh. After a silence of more than a
period, or when the clock jumps back (a bag played again), the next input ticks and sets a new
phase. Inputs slower than the control rate tick at every input.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

# Ticks waiting for the planner, at most (the oldest is dropped beyond: counted). At 10 Hz
# control, 2 s of ticks: a stall of the node or a burst of queued frames is answered late but
# frame by frame; a planner that stays slower than the control rate lags by at most this many.
MAX_PENDING_TICKS = 20


@dataclass(frozen=True)
class ControlInput:
    """A frame a control tick answers: its stamp, its receive time (steady clock, when the
    frame was complete) and its sequence's rows up to it (``rows[:index + 1]``; the rows of the
    open sequence, which only grows, so nothing after the frame is read)."""

    stamp: float
    recv: float
    rows: list
    index: int

    def game_state_history(self, frames: int) -> np.ndarray:
        """X of the last ``frames`` frames up to this one, oldest first (fewer at a sequence's
        start)."""
        lo = max(0, self.index + 1 - int(frames))
        return np.asarray([r[1] for r in self.rows[lo:self.index + 1]])


class StampTicks:
    """The frames of one sequence a control tick answers, chosen by header stamp: the first
    frame, then the first frame at or after each ``period`` of stamps from it (half a frame
    early still counts, so that stamps a rounding apart do not move a tick by a frame). A
    stamp gap skips the ticks it passed; the phase stays the sequence's."""

    def __init__(self) -> None:
        self.first: Optional[float] = None
        self.k = 0                       # the next tick is due at first + k * period

    def due(self, stamp: float, period: float, frame_period: float) -> bool:
        """Whether the frame stamped ``stamp`` (s; frames in stamp order) answers a tick."""
        if not period > 0:
            raise ValueError(f'period: expected > 0 s, got {period}')
        if self.first is None:
            self.first, self.k = stamp, 1
            return True
        early = 0.5 * frame_period
        if stamp < self.first + self.k * period - early:
            return False
        self.k = int(math.floor((stamp + early - self.first) / period)) + 1
        return True


class InputTicks:
    """Decides, input by input, whether the input starts a tick (node clock, seconds): for
    inputs that no :class:`StampTicks` schedule covers."""

    def __init__(self) -> None:
        self.next_due: Optional[float] = None
        self.input_period: Optional[float] = None    # the inputs' spacing, smoothed
        self._last_input: Optional[float] = None

    def due(self, t: float, period: float) -> bool:
        """Whether the input at node-clock time ``t`` starts a tick of ``period`` seconds."""
        if not period > 0:
            raise ValueError(f'period: expected > 0 s, got {period}')
        last, self._last_input = self._last_input, t
        if last is not None and 0.0 < t - last < period:
            dt = t - last
            self.input_period = dt if self.input_period is None \
                else 0.9 * self.input_period + 0.1 * dt
        early = 0.5 * min(self.input_period or 0.0, period)
        due = self.next_due
        if due is None or t < due - 2.0 * period or t >= due + period:
            self.next_due = t + period
            return True
        if t >= due - early:
            self.next_due = due + period
            return True
        return False
