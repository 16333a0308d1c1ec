"""The learner camera's body state: where it is as of a stamp, and its observed transitions
against the plan (the camera task's :meth:`~aioc_ros.tasks.camera.task.CameraTask.body`)."""
from __future__ import annotations

from collections import deque
from typing import Optional, Protocol, Tuple

import numpy as np

from . import model as camera


class FollowedPlan(Protocol):
    """What the tracker needs of a plan: when it was made and the state it puts the camera in
    at a later stamp (the online planner's ``Plan``)."""

    stamp: float

    def state_at(self, t: float, frame_rate: float) -> int: ...


class CameraTracker:
    """The learner camera's state as of a stamp (:meth:`current`), and observed transitions
    against the plan.

    Resets, plans and readings are kept with their stamps, so that a tick answered late (the
    planner lagged, or a sequence started during its solve) plans from the state its own frame
    had: the latest reset at or before it, the plan of the tick before it when that was made
    after the reset, or a reading taken up to two frames before it.

    ``pan_limits``: the learner camera's (deg); ``frame_rate``: its decision steps (Hz);
    ``min_transitions``: observed transitions before :meth:`slip_estimate` gives one."""

    def __init__(self, pan_limits: Tuple[int, int] = (-30, 30), frame_rate: float = 60.0,
                 min_transitions: int = 120):
        self.pan_limits = (int(pan_limits[0]), int(pan_limits[1]))
        self.frame_rate = float(frame_rate)
        self.min_transitions = int(min_transitions)
        self.reading: Optional[Tuple[float, int]] = None     # (recv, state) of /camera/joint_states
        self._readings: deque = deque(maxlen=16)              # the latest ones, oldest first
        self.anchor: Optional[Tuple[float, int]] = None       # (stamp, state) of the latest reset
        self._anchors: deque = deque(maxlen=64)               # resets, in stamp order
        self.plan: Optional[FollowedPlan] = None
        self.executed = 0
        self.slipped = 0
        self._prev_obs: Optional[Tuple[float, int]] = None

    def reset(self, stamp: float, pan_deg) -> None:
        """A sequence starts: the camera is placed at ``pan_deg`` (or the observation
        ``[pan_deg]``) at rest (Adv_SL)."""
        pan_deg = float(np.atleast_1d(np.asarray(pan_deg, float))[0])
        lo, hi = self.pan_limits
        if self._anchors and stamp < self._anchors[-1][0]:
            self._anchors.clear()          # the clock started over (a bag played again)
        self.anchor = (stamp, int(camera.state_index(np.clip(pan_deg, lo, hi), 0)))
        self._anchors.append(self.anchor)

    def observe(self, recv: float, pan_deg, velocity_deg_s: Optional[float] = None) -> None:
        """A reading of the real learner camera: ``pan_deg`` and ``velocity_deg_s``, or the
        observation ``[pan_deg(, velocity_deg_s)]``."""
        if np.ndim(pan_deg) > 0:
            obs = np.asarray(pan_deg, float).ravel()
            pan_deg = float(obs[0])
            velocity_deg_s = float(obs[1]) if obs.size > 1 else velocity_deg_s
        v = 0.0 if velocity_deg_s is None else velocity_deg_s / self.frame_rate
        v = float(np.clip(np.rint(v), -camera.MAX_VELOCITY, camera.MAX_VELOCITY))
        s = int(camera.state_index(pan_deg, v))
        prev, self._prev_obs = self._prev_obs, (recv, s)
        if prev is not None and self.plan is not None and \
                abs((recv - prev[0]) * self.frame_rate - 1.0) < 0.5:
            want = self.plan.state_at(recv, self.frame_rate)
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
        if n < self.min_transitions:
            return None
        return float(np.clip((self.slipped + 1) / (n + 2), 0.0, 0.9))

    def follow(self, plan: FollowedPlan) -> None:
        """``plan`` is the one the camera now executes."""
        self.plan = plan

    def superseded(self, plan: Optional[FollowedPlan]) -> bool:
        """True for a plan made before the latest reset (it steered the previous sequence)."""
        return plan is not None and self.anchor is not None and plan.stamp < self.anchor[0]

    def current(self, stamp: float) -> int:
        """State as of ``stamp``: a reading within two frames before it, else the plan's (made
        at or before it, after the reset it follows), else that reset's."""
        fr = self.frame_rate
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
        return int(camera.state_index(np.clip(0, *self.pan_limits), 0))
