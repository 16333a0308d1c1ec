"""The learner node's parameters as one frozen value (config/learner.yaml documents each)."""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional, Union

from ..tasks.camera.sequences import PAN_MAX_DEG, PAN_MIN_DEG
from ..tasks import camera
from ..tasks.camera.task import CAMERA_SETTINGS, CameraTask

AUTO = 'auto'
# What the camera task offers for validation (tasks/camera/task.py), by parameter name.
_OFFERED = {v.name: v for v in CAMERA_SETTINGS}
FORECASTS = _OFFERED['game_forecast'].candidates
# The settings the node can choose itself (parameter name -> key in OnlineLearner.settings).
SELECTABLE = {v.name: v.key for v in CAMERA_SETTINGS}
# In force until the first selection (fewer than selection_from demonstrations).
UNSELECTED = {v.key: v.unselected for v in CAMERA_SETTINGS}


def _number(value, kind):
    """'60' -> 60, 60 -> 60, 'auto' -> 'auto'; anything else is returned as it is (validate()
    then says why it is refused)."""
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        v = value.strip().lower()
        if v == AUTO:
            return AUTO
        try:
            value = float(v)
        except ValueError:
            return value
    if isinstance(value, (int, float)) and kind is int and float(value).is_integer():
        return int(value)
    if isinstance(value, (int, float)) and kind is float:
        return float(value)
    return value


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0


def bound_reason(C) -> Optional[str]:
    """Why ``lp_bound`` is refused (None when valid): shared by the camera's and the
    task-generic learner's configs."""
    if C != AUTO and not _positive(C):
        return f"lp_bound: 'auto' or a positive number, got {C!r}"
    return None


def bounds_reason(bounds, selection_from) -> Optional[str]:
    """Why the candidate bounds or the first selection's size are refused (None when valid)."""
    if not (isinstance(bounds, tuple) and bounds and all(_positive(b) for b in bounds)):
        return f'selection_bounds: a non-empty list of positive numbers, got {bounds!r}'
    if not (isinstance(selection_from, int) and selection_from >= 2):
        return (f'selection_from: at least 2 demonstrations (one to fit, one to score), '
                f'got {selection_from!r}')
    return None


@dataclass(frozen=True)
class LearnerConfig:
    """Everything the node's parameters set (config/learner.yaml documents each one)."""

    # control
    control_rate: float = 10.0        # Hz of the control timer (commands, plans)
    horizon: int = 30                 # H, frames planned ahead (0.5 s at 60 Hz)
    frame_rate: float = 60.0          # Hz of the learner's decision steps (the data's frames)
    plan_tol: float = 1e-2            # relative certified gap of each plan
    stale_s: float = 0.5              # no plan from a game state older than this
    # frames of the causal mean of X the features use (1 = X_t), or 'auto' (chosen by selection)
    game_state_window: Union[int, str] = AUTO
    game_forecast: str = AUTO         # X over the horizon: 'hold', 'ridge', or 'auto'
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
    max_frames: int = 7200            # a longer one is cut here (2 min at 60 Hz): a stream
    #                                   without markers or gaps stays a bounded demonstration
    max_sequence_s: float = 120.0     # a sequence whose stamps span longer is cut too (0: off)
    max_demonstrations: int = 200     # the set keeps the newest
    pan_tolerance_deg: float = 0.5    # beyond [-30, 30] by more than this: rejected
    min_stamp_interval: float = 0.002  # s; closer header stamps are a burst (8x 60 Hz)
    # an operator frame and a stamped game state are one frame when their stamps differ by at
    # most join_tolerance_s; the first to arrive waits join_wait_s (receive time) for the other
    join_tolerance_s: float = 0.008   # half a 60 Hz frame
    join_wait_s: float = 0.25
    # learning (online Algorithm 2)
    learn: bool = True
    steps_per_demonstration: int = 3
    batch_size: int = 6
    step_size: float = 0.5            # AdaGrad base step, as core fit
    l2: float = 0.0
    solve_tol: float = 1e-3
    max_strategies: int = 20
    update_method: str = 'lp'           # or 'subgradient': online Algorithm 2 steps (docs/learner-node.md)
    lp_bound: Union[float, str] = AUTO  # box |w_k| <= C of the one-LP fit, or 'auto'
    lp_max_iter: int = 60               # its pricing rounds
    # settings by validation (online/selection.py): the candidates of each 'auto' setting
    selection_windows: tuple = _OFFERED['game_state_window'].candidates  # frames
    selection_bounds: tuple = _OFFERED['lp_bound'].candidates
    selection_from: int = 3           # first selection at this many demonstrations, then 2x, 4x...
    # ridge forecast structures (the best by forecast error of X first) re-scored by the executed
    # pan error on the folds, each at its penalty and one grid step (x10) either side; 0 (the
    # default): chosen by forecast error alone. Measured on five operator/body cases (2) moved
    # the test loss by -0.7%..+0.3%, none consistently, for 14% more selection time.
    selection_forecasts: int = 0
    # times each axis's grid grows beyond an edge the choice sits on (selection.py)
    selection_growth: int = 2
    # candidates within this many standard errors of the best are tied; the tie goes to the
    # more regularised (selection.py); 0: the lowest validation loss wins
    selection_tie_se: float = 1.0
    # passes of the coordinatewise search over (window, forecast) then box: with 2 the windows
    # are compared again at the box the first pass chose (the first pass compares them at the
    # middle box only)
    selection_sweeps: int = 1

    def __post_init__(self):
        # Values as a ROS parameter or the command line gives them ('60', 'auto', lists).
        set_ = lambda k, v: object.__setattr__(self, k, v)   # noqa: E731 (frozen)
        set_('game_state_window', _number(self.game_state_window, int))
        set_('lp_bound', _number(self.lp_bound, float))
        if isinstance(self.game_forecast, str):
            set_('game_forecast', self.game_forecast.strip().lower())
        for k, kind in (('selection_windows', int), ('selection_bounds', float)):
            v = getattr(self, k)
            if not isinstance(v, (str, bytes)) and hasattr(v, '__iter__'):   # list, array
                set_(k, tuple(_number(x, kind) for x in v))

    def fixed(self, name: str):
        """The parameter's number (or forecast name), None when it is 'auto'."""
        v = getattr(self, name)
        return None if v == AUTO else v

    def candidates(self, name: str) -> tuple:
        """What selection tries for ``name``: the fixed value alone, else the grid."""
        v = self.fixed(name)
        if v is not None:
            return (v,)
        return {'game_state_window': self.selection_windows, 'lp_bound': self.selection_bounds,
                'game_forecast': FORECASTS}[name]

    @property
    def selects(self) -> bool:
        """True when some setting is 'auto'."""
        return any(self.fixed(n) is None for n in SELECTABLE)

    def selection_key(self) -> tuple:
        """What a selection depends on besides the data: a change makes the next one due."""
        return (tuple(self.candidates(n) for n in SELECTABLE), self.model_key(),
                self.control_rate, self.frame_rate, self.plan_tol, self.lp_max_iter,
                self.selection_forecasts, self.selection_growth, self.selection_tie_se,
                self.selection_sweeps)

    def resolve(self, settings: dict) -> dict:
        """The settings in force: a fixed parameter wins, else the chosen value in
        ``settings`` (OnlineLearner.settings), else :data:`UNSELECTED`."""
        out = {}
        for name, key in SELECTABLE.items():
            v = self.fixed(name)
            out[key] = v if v is not None else settings.get(key, UNSELECTED[key])
        return out

    def features_key(self, window: int) -> tuple:
        """What a demonstration's features depend on besides its data (and the window K)."""
        return (tuple(sorted(self.learner_options().items())), int(window))

    def learner_options(self) -> dict:
        return dict(max_speed=int(self.max_speed),
                    max_accel=None if self.max_accel <= 0 else int(self.max_accel),
                    slip=float(self.slip), pan_limits=(int(self.pan_min), int(self.pan_max)))

    def task_parameters(self) -> dict:
        """The camera task's parameters these set (the window: the fixed one, else X_t)."""
        K, f = self.fixed('game_state_window'), self.fixed('game_forecast')
        return dict(max_speed=self.max_speed, max_accel=self.max_accel, slip=self.slip,
                    pan_min=self.pan_min, pan_max=self.pan_max,
                    game_state_window=1 if K is None else K,
                    start_at_operator=self.start_at_operator, frame_rate=self.frame_rate,
                    pan_tolerance_deg=self.pan_tolerance_deg,
                    model_min_transitions=self.model_min_transitions, horizon=self.horizon,
                    game_forecast='hold' if f is None else f)

    def make_task(self, **overrides) -> CameraTask:
        """The camera task of these parameters, ``overrides`` replacing some (the slip
        estimated from observed transitions); validate() first: it raises on bad ones."""
        return CameraTask({**self.task_parameters(), **overrides})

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
        reason = self._selectable_reason()
        if reason:
            return reason
        if self.horizon < 2:
            return 'horizon: at least 2 frames'
        if self.marker_grace_s >= self.gap_s:
            return 'marker_grace_s must be shorter than gap_s'
        if not 0 < self.join_wait_s < self.gap_s:
            return 'join_wait_s: positive and shorter than gap_s'
        if not 0 <= self.join_tolerance_s < 0.5 * self.gap_s:
            return 'join_tolerance_s: not negative, below half of gap_s'
        if not self.max_sequence_s >= 0:
            return f'max_sequence_s: seconds >= 0 (0: no limit), got {self.max_sequence_s!r}'
        if self.max_frames < self.min_frames:
            return f'max_frames ({self.max_frames}) below min_frames ({self.min_frames})'
        return None

    def _selectable_reason(self) -> Optional[str]:
        def whole(v):
            return isinstance(v, int) and not isinstance(v, bool) and v >= 1

        K, C, f = self.game_state_window, self.lp_bound, self.game_forecast
        if K != AUTO and not whole(K):
            return f"game_state_window: 'auto' or a whole number of frames >= 1, got {K!r}"
        reason = bound_reason(C)
        if reason:
            return reason
        if f != AUTO and f not in FORECASTS:
            return f"game_forecast: 'auto', 'hold' or 'ridge', got {f!r}"
        if not (isinstance(self.selection_windows, tuple) and self.selection_windows
                and all(whole(k) for k in self.selection_windows)):
            return (f'selection_windows: a non-empty list of whole numbers of frames >= 1, got '
                    f'{self.selection_windows!r}')
        n = self.selection_forecasts
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 0):
            return f'selection_forecasts: a whole number >= 0, got {n!r}'
        n = self.selection_growth
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 0):
            return f'selection_growth: a whole number >= 0, got {n!r}'
        t = self.selection_tie_se
        if not (isinstance(t, (int, float)) and not isinstance(t, bool) and t >= 0):
            return f'selection_tie_se: standard errors >= 0 (0: no ties), got {t!r}'
        n = self.selection_sweeps
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
            return f'selection_sweeps: a whole number >= 1, got {n!r}'
        return bounds_reason(self.selection_bounds, self.selection_from)
