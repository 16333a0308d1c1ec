"""The learner node's parameters as one frozen value (config/learner.yaml documents each)."""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional

from ..data.sequences import PAN_MAX_DEG, PAN_MIN_DEG
from ..tasks import camera


@dataclass(frozen=True)
class LearnerConfig:
    """Everything the node's parameters set (config/learner.yaml documents each one)."""

    # control
    control_rate: float = 10.0        # Hz of the control timer (commands, plans)
    horizon: int = 30                 # H, frames planned ahead (0.5 s at 60 Hz)
    frame_rate: float = 60.0          # Hz of the learner's decision steps (the data's frames)
    plan_tol: float = 1e-2            # relative certified gap of each plan
    stale_s: float = 0.5              # no plan from a game state older than this
    game_state_window: int = 60       # frames of the causal mean of X the features use (1 = X_t)
    start_at_operator: bool = True    # Adv_SL: each sequence starts at the operator's first pan
    # learner camera dynamics (its embodiment)
    max_speed: int = 2                # velocity levels, deg per frame
    max_accel: int = 0                # levels per frame, 0 = unlimited
    slip: float = 0.0                 # probability the camera keeps its velocity
    pan_min: int = -30
    pan_max: int = 30
    learner_model: str = 'parameters'  # 'parameters' or 'observed' (slip from transitions)
    model_min_transitions: int = 120   # observed transitions before the slip estimate is used
    # demonstrations
    joint_name: str = 'camera_pan'
    gap_s: float = 0.5                # silence that ends a sequence
    marker_grace_s: float = 0.25      # frames still accepted after an 'end' marker
    min_frames: int = 30              # shorter sequences are not demonstrations
    max_demonstrations: int = 200     # the set keeps the newest
    pan_tolerance_deg: float = 0.5    # beyond [-30, 30] by more than this: rejected
    min_stamp_interval: float = 0.002  # s; closer header stamps are a burst (8x 60 Hz)
    # learning (online Algorithm 2)
    learn: bool = True
    steps_per_demonstration: int = 3
    batch_size: int = 6
    step_size: float = 0.5            # AdaGrad base step, as core fit
    l2: float = 0.0
    solve_tol: float = 1e-3
    max_strategies: int = 20
    update_method: str = 'lp'           # or 'subgradient': online Algorithm 2 steps (docs/learner-node.md)
    lp_bound: float = 10.0              # box |w_k| <= C of the one-LP fit
    lp_max_iter: int = 60               # its pricing rounds

    def features_key(self) -> tuple:
        """What a demonstration's features depend on besides its data."""
        return (tuple(sorted(self.learner_options().items())), int(self.game_state_window))

    def learner_options(self) -> dict:
        return dict(max_speed=int(self.max_speed),
                    max_accel=None if self.max_accel <= 0 else int(self.max_accel),
                    slip=float(self.slip), pan_limits=(int(self.pan_min), int(self.pan_max)))

    def model_key(self) -> tuple:
        """What the learner's process depends on: a change rebuilds the model."""
        return (self.max_speed, self.max_accel, self.slip, self.pan_min, self.pan_max,
                self.horizon)

    @classmethod
    def from_dict(cls, values: dict) -> 'LearnerConfig':
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})

    def validate(self) -> Optional[str]:
        """None when consistent, else the reason (for refusing a parameter change)."""
        if not self.pan_min < self.pan_max:
            return f'pan_min ({self.pan_min}) must be below pan_max ({self.pan_max})'
        if not (PAN_MIN_DEG <= self.pan_min and self.pan_max <= PAN_MAX_DEG):
            return 'pan limits must lie within -30..30 deg'
        if self.update_method not in ('subgradient', 'lp'):
            return f"update_method: 'subgradient' or 'lp', got {self.update_method!r}"
        if self.learner_model not in ('parameters', 'observed'):
            return f"learner_model: 'parameters' or 'observed', got {self.learner_model!r}"
        if not 0 <= self.max_speed <= camera.MAX_VELOCITY:
            return f'max_speed: 0..{camera.MAX_VELOCITY}'
        if not 0.0 <= self.slip < 1.0:
            return 'slip: a probability in [0, 1)'
        if self.control_rate > self.frame_rate:
            return (f'control_rate ({self.control_rate} Hz) above frame_rate '
                    f'({self.frame_rate} Hz) plans more often than the camera can move')
        if self.game_state_window < 1:
            return 'game_state_window: at least 1 frame'
        if self.horizon < 2:
            return 'horizon: at least 2 frames'
        if self.marker_grace_s >= self.gap_s:
            return 'marker_grace_s must be shorter than gap_s'
        return None
