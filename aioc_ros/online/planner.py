"""Receding-horizon planning for every task: the learner's equilibrium over the next H steps
from its current state with the current w."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from ..core import GameResult, solve_game
from ..tasks import PlanOutput, Task
from ..tasks.camera.task import game_state_ahead  # noqa: F401  (the camera's horizon context)


@dataclass(frozen=True)
class Plan:
    """One receding-horizon plan, made at ``stamp`` from the learner state ``states[0]``: the
    task's output arrays (:class:`~aioc_ros.tasks.PlanOutput`) and how the solve went."""

    stamp: float                 # the input it answers (s)
    output: PlanOutput
    gap: float                   # certified duality gap of the equilibrium
    iterations: int
    solve_time: float            # the solver's (s)
    value: float

    @property
    def states(self) -> np.ndarray:
        """(H,) mode rollout of the learner's policy, ``states[0]`` = where it was."""
        return self.output.states

    @property
    def state(self) -> int:
        return int(self.output.states[0])

    @property
    def policy(self) -> np.ndarray:
        """(H, S, A) the learner's equilibrium Markov policy."""
        return self.output.policy

    def state_at(self, t: float, step_rate: float) -> int:
        """The rollout's state at time ``t`` (decision steps at ``step_rate`` Hz from
        ``stamp``, clamped to the horizon)."""
        k = int(np.clip(round((t - self.stamp) * step_rate), 0, self.states.size - 1))
        return int(self.states[k])


class RecedingHorizonPlanner:
    """``task.game(setting, state, context, horizon)`` solved with the current w
    (:func:`aioc_ros.core.solve_game`), turned into the task's output arrays.

    The game is the task's: the demonstrator's process (the adversary) and the learner's own
    dynamics from where the learner is, the task's loss, and its features over the horizon
    given ``context`` (:meth:`~aioc_ros.tasks.Task.horizon_context`; the camera: the forecast
    of X through the window). The output's path is the policy's mode rollout.

    ``warm_start``: consecutive plans solve almost the same game (one tick later), so the
    support of the last equilibrium, shifted by the steps since (``step_rate`` Hz), starts the
    next solve's strategy sets.
    """

    def __init__(self, task: Task, horizon: int = 0, plan_tol: float = 1e-3,
                 warm_start: bool = False, step_rate: float = 0.0):
        self.task = task
        self.horizon = int(horizon)        # 0: the task's own
        self.plan_tol = float(plan_tol)
        self.warm_start = bool(warm_start)
        self.step_rate = float(step_rate)
        if self.warm_start and not self.step_rate > 0:
            raise ValueError('warm_start: needs the step_rate of the task\'s decision steps')
        self._previous = None          # (stamp, learner policies, adversary policies)

    def plan(self, setting: Any, state: int, weights: np.ndarray,
             context: Optional[np.ndarray] = None, stamp: float = 0.0) -> Plan:
        """Raises TaskInputError when the setting or the context cannot make a game (no goal
        yet, a context of the wrong shape)."""
        game = self.task.game(setting, int(state), context, self.horizon)
        res: GameResult = solve_game(*game, np.asarray(weights, float), tol=self.plan_tol,
                                     initial_strategies=self._seeds(stamp))
        if self.warm_start:
            self._previous = (float(stamp), res.learner_policies[res.learner_mixture > 0],
                              res.adversary_policies[res.adversary_mixture > 0])
        out = self.task.plan_output(res.learner_policy, res.learner_marginals, int(state),
                                    setting)
        # (the solver's own time, what /diagnostics reports as the plan's solve)
        return Plan(float(stamp), out, float(res.gap), int(res.iterations),
                    float(res.solve_time), float(res.value))

    def _seeds(self, stamp: float) -> Optional[tuple]:
        """The previous plan's support advanced by the steps since it (None: no usable plan)."""
        prev = self._previous
        if not self.warm_start or prev is None:
            return None
        k = int(round((float(stamp) - prev[0]) * self.step_rate))
        H = prev[1].shape[1]
        if not 0 <= k < H:
            return None
        return shift_policies(prev[1], k), shift_policies(prev[2], k)


def camera_planner(config, slip: Optional[float] = None,
                   warm_start: bool = False) -> RecedingHorizonPlanner:
    """The camera's planner from its :class:`~aioc_ros.online.config.LearnerConfig`
    (``slip``: the learner camera's, when estimated from its observed transitions)."""
    task = config.make_task() if slip is None else config.make_task(slip=float(slip))
    return RecedingHorizonPlanner(task, config.horizon, config.plan_tol, warm_start,
                                  config.frame_rate)


def shift_policies(policies: np.ndarray, steps: int) -> np.ndarray:
    """Policies (n, T, S) advanced by ``steps``: step t becomes their step t + steps; the last
    ``steps`` steps repeat their last one."""
    if steps == 0:
        return policies
    return np.concatenate([policies[:, steps:], np.repeat(policies[:, -1:], steps, axis=1)],
                          axis=1)
