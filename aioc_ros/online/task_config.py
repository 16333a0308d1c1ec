"""The task-generic learner's parameters as one frozen value (the camera's are LearnerConfig).

Names and checks are LearnerConfig's where they mean the same; what only a camera has (frame
rate, game-state window, forecast, pan limits, the camera's dynamics) is the task's business
and goes in ``task_parameters``, which :func:`aioc_ros.tasks.make_task` receives.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Dict, Optional, Union

from ..tasks import Task, make_task
from ..tasks import LP_BOUND
from .config import AUTO, _number, bound_reason, bounds_reason


@dataclass(frozen=True)
class TaskLearnerConfig:
    """Everything the generic learner's parameters set."""

    task: str = 'navigation'          # a name get_task resolves (built-in or entry point)
    task_parameters: Dict[str, Any] = field(default_factory=dict)   # the task's own
    # control
    control_rate: float = 10.0        # Hz of the control timer (commands, plans)
    horizon: int = 0                  # steps planned ahead; 0: the task's own horizon
    plan_tol: float = 1e-3            # relative certified gap of each plan
    stale_s: float = 0.5              # no plan from a learner state older than this
    # demonstrations
    gap_s: float = 0.5                # silence that ends a sequence
    marker_grace_s: float = 0.25      # frames still accepted after an 'end' marker
    min_frames: int = 2               # shorter sequences are not demonstrations (a task's
    #                                   demonstration needs at least one move)
    max_frames: int = 1200            # a longer one is cut here (2 min at 10 Hz): a stream
    #                                   without markers or gaps stays a bounded demonstration
    max_sequence_s: float = 120.0     # a sequence whose stamps span longer is cut too (0: off)
    max_demonstrations: int = 200     # the learning set keeps the newest
    min_stamp_interval: float = 0.002  # s; closer header stamps are a burst
    # frames and markers are cut this long after they arrive, so that a setting delivered late
    # still reaches the frames its stamp covers
    join_wait_s: float = 0.25
    # learning (the one-LP fit, in the update process)
    learn: bool = True
    lp_bound: Union[float, str] = AUTO  # box |w_k| <= C, or 'auto' (chosen by validation)
    lp_max_iter: int = 60               # pricing rounds of each fit
    solve_tol: float = 1e-3             # equilibria that score validation candidates
    selection_bounds: tuple = LP_BOUND.candidates      # half-decades, as the camera's
    selection_from: int = 3           # first selection at this many demonstrations, then 2x...
    selection_growth: int = 2         # times the bounds grow beyond an end the choice sits on
    selection_tie_se: float = 1.0     # bounds within this many standard errors tie: the smallest wins

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)   # noqa: E731 (frozen)
        set_('lp_bound', _number(self.lp_bound, float))
        v = self.selection_bounds
        if not isinstance(v, (str, bytes)) and hasattr(v, '__iter__'):
            set_('selection_bounds', tuple(_number(x, float) for x in v))
        set_('task_parameters', dict(self.task_parameters or {}))

    def fixed_bound(self) -> Optional[float]:
        """The box bound when fixed, None when 'auto'."""
        return None if self.lp_bound == AUTO else float(self.lp_bound)

    def bound_candidates(self) -> tuple:
        """What selection tries: the fixed bound alone, else the grid."""
        C = self.fixed_bound()
        return (C,) if C is not None else tuple(float(b) for b in self.selection_bounds)

    def selection_context(self) -> dict:
        """What a selection was made for besides the data (JSON): another makes it due again."""
        return {'candidates': list(self.bound_candidates()), 'task': self.task,
                'task_parameters': {k: repr(v) for k, v in sorted(self.task_parameters.items())},
                'lp_max_iter': int(self.lp_max_iter), 'solve_tol': float(self.solve_tol),
                'growth': int(self.selection_growth), 'tie_se': float(self.selection_tie_se)}

    def make_task(self) -> Task:
        """The configured task (raises ValueError for an unknown task or parameter)."""
        return make_task(self.task, self.task_parameters)

    @classmethod
    def from_dict(cls, values: dict) -> 'TaskLearnerConfig':
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})

    def validate(self) -> Optional[str]:
        """None when consistent, else the reason (for refusing a parameter change)."""
        for k in ('control_rate', 'plan_tol', 'stale_s', 'gap_s', 'solve_tol'):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                return f'{k}: a positive number, got {v!r}'
        if not (isinstance(self.horizon, int) and (self.horizon == 0 or self.horizon >= 2)):
            return f"horizon: 0 (the task's) or at least 2 steps, got {self.horizon!r}"
        if not 0 <= self.marker_grace_s < self.gap_s:
            return 'marker_grace_s must be shorter than gap_s'
        if not (isinstance(self.min_frames, int) and self.min_frames >= 2):
            return f'min_frames: at least 2, got {self.min_frames!r}'
        if not (isinstance(self.max_sequence_s, (int, float)) and self.max_sequence_s >= 0):
            return f'max_sequence_s: seconds >= 0 (0: no limit), got {self.max_sequence_s!r}'
        if not (isinstance(self.max_frames, int) and self.max_frames >= self.min_frames):
            return f'max_frames: at least min_frames ({self.min_frames}), got {self.max_frames!r}'
        if not (isinstance(self.max_demonstrations, int) and self.max_demonstrations >= 1):
            return f'max_demonstrations: at least 1, got {self.max_demonstrations!r}'
        if not (isinstance(self.lp_max_iter, int) and self.lp_max_iter >= 1):
            return f'lp_max_iter: at least 1, got {self.lp_max_iter!r}'
        if self.min_stamp_interval < 0:
            return 'min_stamp_interval: not negative'
        if not (isinstance(self.join_wait_s, (int, float)) and 0 < self.join_wait_s < self.gap_s):
            return 'join_wait_s: positive and shorter than gap_s'
        return bound_reason(self.lp_bound) or bounds_reason(self.selection_bounds,
                                                            self.selection_from)
