"""The learner camera's state as of a stamp, and its observed transitions against the plan."""
from __future__ import annotations

from collections import deque
from typing import Optional, Tuple

import numpy as np

from ..tasks import camera
from .config import LearnerConfig
from .planner import Plan


class CameraTracker:
    """The learner camera's state as of a stamp (:meth:`current`), and observed transitions
    against the plan.

    Resets, plans and readings are kept with their stamps, so that a tick answered late (the
    planner lagged, or a sequence started during its solve) plans from the state its own frame
    had: the latest reset at or before it, the plan of the tick before it when that was made
    after the reset, or a reading taken up to two frames before it."""

    def __init__(self, config: LearnerConfig):
        self.config = config
        self.reading: Optional[Tuple[float, int]] = None     # (recv, state) of /camera/joint_states
        self._readings: deque = deque(maxlen=16)              # the latest ones, oldest first
        self.anchor: Optional[Tuple[float, int]] = None       # (stamp, state) of the latest reset
        self._anchors: deque = deque(maxlen=64)               # resets, in stamp order
        self.plan: Optional[Plan] = None
        self.executed = 0
        self.slipped = 0
        self._prev_obs: Optional[Tuple[float, int]] = None

    def reset(self, stamp: float, pan_deg: float) -> None:
        """A sequence starts: the camera is placed at ``pan_deg`` at rest (Adv_SL)."""
        lo, hi = self.config.pan_min, self.config.pan_max
        if self._anchors and stamp < self._anchors[-1][0]:
            self._anchors.clear()          # the clock started over (a bag played again)
        self.anchor = (stamp, int(camera.state_index(np.clip(pan_deg, lo, hi), 0)))
        self._anchors.append(self.anchor)

    def observe(self, recv: float, pan_deg: float, velocity_deg_s: Optional[float]) -> None:
        """A reading of the real learner camera."""
        v = 0.0 if velocity_deg_s is None else velocity_deg_s / self.config.frame_rate
        v = float(np.clip(np.rint(v), -camera.MAX_VELOCITY, camera.MAX_VELOCITY))
        s = int(camera.state_index(pan_deg, v))
        prev, self._prev_obs = self._prev_obs, (recv, s)
        if prev is not None and self.plan is not None and \
                abs((recv - prev[0]) * self.config.frame_rate - 1.0) < 0.5:
            want = self.plan.state_at(recv, self.config.frame_rate)
            v_obs = camera.state_velocity(np.intp(s))
            if v_obs == camera.state_velocity(np.intp(want)):
                self.executed += 1
            elif v_obs == camera.state_velocity(np.intp(prev[1])):
                self.slipped += 1
        self.reading = (recv, s)
        if self._readings and recv < self._readings[-1][0]:
            self._readings.clear()
        self._readings.append(self.reading)

    def slip_estimate(self) -> Optional[float]:
        n = self.executed + self.slipped
        if n < self.config.model_min_transitions:
            return None
        return float(np.clip((self.slipped + 1) / (n + 2), 0.0, 0.9))

    def superseded(self, plan: Optional[Plan]) -> bool:
        """True for a plan made before the latest reset (it steered the previous sequence)."""
        return plan is not None and self.anchor is not None and plan.stamp < self.anchor[0]

    def current(self, stamp: float) -> int:
        """State as of ``stamp``: a reading within two frames before it, else the plan's (made
        at or before it, after the reset it follows), else that reset's."""
        fr = self.config.frame_rate
        eps = 0.5 / fr
        for t, s in reversed(self._readings):
            if t <= stamp + eps:
                if stamp - t <= 2.0 / fr:
                    return s
                break
        anchor = None
        for a in reversed(self._anchors):
            if a[0] <= stamp + 1e-9:
                anchor = a
                break
        p = self.plan
        if p is not None and p.stamp <= stamp + 1e-9 and (anchor is None or p.stamp >= anchor[0]):
            return p.state_at(stamp, fr)
        if anchor is not None:
            return anchor[1]
        return int(camera.state_index(np.clip(0, self.config.pan_min, self.config.pan_max), 0))
