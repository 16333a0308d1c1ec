"""When a control input starts a control tick (the node's ``control_trigger`` 'input').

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

from typing import Optional


class InputTicks:
    """Decides, input by input, whether the input starts a tick (node clock, seconds)."""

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
