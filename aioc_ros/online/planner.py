"""Receding-horizon planning: the learner camera's equilibrium over the next H frames."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core import GameResult, solve_game
from ..tasks.camera.sequences import N_GAME_FEATURES
from ..tasks import camera
from ..tasks.camera.task import game_state_ahead  # noqa: F401  (the camera's horizon context)
from .config import LearnerConfig


@dataclass(frozen=True)
class Plan:
    """One receding-horizon plan, made at ``stamp`` from the camera state ``states[0]``."""

    stamp: float                 # the input it answers (frame stamp, s)
    states: np.ndarray           # (H,) mode rollout of the learner's policy, states[0] = now
    pan_deg: np.ndarray          # (H,)
    velocity_deg_s: np.ndarray   # (H,)
    expected_pan_deg: np.ndarray  # (H,) under the equilibrium marginals
    policy: np.ndarray           # (H, 305, 5) the learner's equilibrium Markov policy
    gap: float
    iterations: int
    solve_time: float
    value: float

    def state_at(self, t: float, frame_rate: float) -> int:
        k = int(np.clip(round((t - self.stamp) * frame_rate), 0, self.states.size - 1))
        return int(self.states[k])


class RecedingHorizonPlanner:
    """The learner camera's equilibrium over the next H frames with the current w.

    Demonstrator (the adversary's process): the human's camera, starting where the learner
    camera is (the operator's current pan is what is being predicted, so it is not used).
    Learner: its own dynamics from the parameters. Features: the predicted X over the horizon
    (the caller's: :func:`game_state_ahead` of the learned forecast through the window).
    Loss: the normalised squared pan loss of the fit.
    """

    def __init__(self, config: LearnerConfig, slip: Optional[float] = None,
                 warm_start: bool = False):
        self.config = config
        # Consecutive plans solve almost the same game (one tick later): the support of the
        # last equilibrium, shifted by the frames since, starts the next solve's strategy sets.
        self.warm_start = bool(warm_start)
        self._previous = None          # (stamp, learner policies, adversary policies)
        H = config.horizon
        opts = config.learner_options()
        if slip is not None:
            opts['slip'] = float(slip)
        self.learner_options = opts
        s0 = int(camera.state_index(0, 0))
        self._demonstrator = camera.camera_process(H, s0, **camera.HUMAN_OPTIONS)
        self._learner = camera.camera_process(H, s0, **opts)
        self._loss = camera.camera_loss()
        self._likely = np.argmax(self._learner.probabilities, axis=-1)   # (A, S)

    def plan(self, stamp: float, state: int, game_state: np.ndarray,
             weights: np.ndarray) -> Plan:
        """``game_state``: the predicted X over the horizon (H, 14), or one X (14,) held."""
        c = self.config
        H = c.horizon
        # A camera outside the learner's range is pulled into it by the dynamics anyway.
        demonstrator = self._demonstrator.with_initial(state)
        learner = self._learner.with_initial(state)
        X = np.asarray(game_state, float)
        if X.ndim == 1:
            X = np.repeat(X[None], H, 0)
        if X.shape != (H, N_GAME_FEATURES):
            raise ValueError(f'game_state: expected ({N_GAME_FEATURES},) or ({H}, '
                             f'{N_GAME_FEATURES}), got {X.shape}')
        features = camera.camera_features(X)
        res: GameResult = solve_game(demonstrator, learner, self._loss, features, weights,
                                     tol=c.plan_tol,
                                     initial_strategies=self._seeds(stamp, c.frame_rate, H))
        if self.warm_start:
            self._previous = (float(stamp), res.learner_policies[res.learner_mixture > 0],
                              res.adversary_policies[res.adversary_mixture > 0])
        pi = res.learner_policy
        states = np.empty(H, dtype=np.intp)
        states[0] = state
        s = int(state)
        for t in range(H - 1):
            a = int(np.argmax(pi[t, s]))
            s = int(learner.successors[a, s, self._likely[a, s]])
            states[t + 1] = s
        pan = camera.state_pan_deg(states)
        vel = camera.state_velocity(states) * c.frame_rate
        return Plan(stamp, states, pan, vel, camera.expected_pan(res.learner_marginals), pi,
                    float(res.gap), int(res.iterations), float(res.solve_time), float(res.value))

    def _seeds(self, stamp: float, frame_rate: float, horizon: int) -> Optional[tuple]:
        """The previous plan's support advanced by the frames since it (None: no usable plan)."""
        prev = self._previous
        if not self.warm_start or prev is None:
            return None
        k = int(round((float(stamp) - prev[0]) * frame_rate))
        if not 0 <= k < horizon:
            return None
        return shift_policies(prev[1], k), shift_policies(prev[2], k)


def shift_policies(policies: np.ndarray, steps: int) -> np.ndarray:
    """Policies (n, T, S) advanced by ``steps``: step t becomes their step t + steps; the last
    ``steps`` steps repeat their last one."""
    if steps == 0:
        return policies
    return np.concatenate([policies[:, steps:], np.repeat(policies[:, -1:], steps, axis=1)],
                          axis=1)
