"""Receding-horizon planning for any task: its game from the learner's state, solved, and
turned into the task's output arrays."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from ..core import solve_game
from ..tasks import PlanOutput, Task


@dataclass(frozen=True)
class TaskPlan:
    """One plan: the task's output arrays and how the solve went."""

    output: PlanOutput
    state: int                 # the learner state it was made from
    gap: float                 # certified duality gap of the equilibrium
    iterations: int
    solve_time: float
    value: float


class TaskPlanner:
    """``task.game(setting, state, context, horizon)`` -> :func:`aioc_ros.core.solve_game`
    with the current w -> ``task.plan_output``."""

    def __init__(self, task: Task, horizon: int = 0, plan_tol: float = 1e-3):
        self.task = task
        self.horizon = int(horizon)        # 0: the task's own
        self.plan_tol = float(plan_tol)

    def plan(self, setting: Any, state: int, weights: np.ndarray,
             context: Optional[np.ndarray] = None) -> TaskPlan:
        """Raises TaskInputError when the setting cannot make a game (no goal yet, say)."""
        start = time.perf_counter()
        game = self.task.game(setting, int(state), context, self.horizon)
        res = solve_game(*game, np.asarray(weights, float), tol=self.plan_tol)
        out = self.task.plan_output(res.learner_policy, res.learner_marginals, int(state),
                                    setting)
        return TaskPlan(out, int(state), float(res.gap), int(res.iterations),
                        time.perf_counter() - start, float(res.value))
