"""The learner camera's current state, and its observed transitions against the plan."""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from ..tasks import camera
from .config import LearnerConfig
from .planner import Plan


class CameraTracker:
    """The learner camera's current state, and observed transitions against the plan."""

    def __init__(self, config: LearnerConfig):
        self.config = config
        self.reading: Optional[Tuple[float, int]] = None     # (recv, state) of /camera/joint_states
        self.anchor: Optional[Tuple[float, int]] = None       # (stamp, state) of a reset
        self.plan: Optional[Plan] = None
        self.executed = 0
        self.slipped = 0
        self._prev_obs: Optional[Tuple[float, int]] = None

    def reset(self, stamp: float, pan_deg: float) -> None:
        """A sequence starts: the camera is placed at ``pan_deg`` at rest (Adv_SL)."""
        lo, hi = self.config.pan_min, self.config.pan_max
        self.anchor = (stamp, int(camera.state_index(np.clip(pan_deg, lo, hi), 0)))
        self.plan = None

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

    def slip_estimate(self) -> Optional[float]:
        n = self.executed + self.slipped
        if n < self.config.model_min_transitions:
            return None
        return float(np.clip((self.slipped + 1) / (n + 2), 0.0, 0.9))

    def superseded(self, plan: Optional[Plan]) -> bool:
        """True for a plan made before the latest reset (it steered the previous sequence)."""
        return plan is not None and self.anchor is not None and plan.stamp < self.anchor[0]

    def current(self, now: float) -> int:
        """State now: a fresh reading (within two frames), else the plan's, else the reset's."""
        fr = self.config.frame_rate
        if self.reading is not None and now - self.reading[0] <= 2.0 / fr:
            return self.reading[1]
        if self.plan is not None and not self.superseded(self.plan):
            return self.plan.state_at(now, fr)
        if self.anchor is not None:
            return self.anchor[1]
        return int(camera.state_index(np.clip(0, self.config.pan_min, self.config.pan_max), 0))
