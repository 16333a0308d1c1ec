"""A state reward held as low-rank factors, expanded one step at a time by the backward pass.

With a factored loss (:meth:`StateLoss.factors`, the camera's squared angle) and product
features (:class:`ProductFeatures`), the reward of every best response is
``reward[t, s] = time[t] @ state[:, s]`` with few factors (the camera: 3 for the loss and 4
for the features, against 305 states). The compiled backward pass computes each step's row
from the factors (:func:`aioc_ros.core.kernels.best_response`), so the (T, S) reward is never
written and read back: the camera's expansion and its blends were a quarter of a fit's
pricing (docs/solver.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import numpy as np


@dataclass(frozen=True, eq=False)
class LowRankReward:
    """``reward[t, s] = time[t] @ state[:, s]`` (``+ dense[t, s]`` when given).

    ``time`` (T, R), ``state`` (R, S) with R >= 1, ``dense`` None or (T, S). Rewards that share
    their ``state`` factors blend in factor space (:func:`blend`).
    """

    time: np.ndarray
    state: np.ndarray
    dense: Optional[np.ndarray] = None

    def __post_init__(self):
        time = np.ascontiguousarray(self.time, dtype=np.float64)
        state = np.ascontiguousarray(self.state, dtype=np.float64)
        if time.ndim != 2 or state.ndim != 2 or time.shape[1] != state.shape[0] \
                or time.shape[1] < 1:
            raise ValueError(f'LowRankReward: time (T, R) and state (R, S) with R >= 1, got '
                             f'{time.shape} and {state.shape}')
        object.__setattr__(self, 'time', time)
        object.__setattr__(self, 'state', state)
        if self.dense is not None:
            dense = np.ascontiguousarray(self.dense, dtype=np.float64)
            if dense.shape != (time.shape[0], state.shape[1]):
                raise ValueError(f'LowRankReward: dense part {dense.shape}, expected '
                                 f'{(time.shape[0], state.shape[1])}')
            object.__setattr__(self, 'dense', dense)

    @property
    def shape(self) -> tuple:
        return self.time.shape[0], self.state.shape[1]

    def toarray(self) -> np.ndarray:
        """The (T, S) reward."""
        x = self.time @ self.state
        return x if self.dense is None else x + self.dense


Reward = Union[np.ndarray, LowRankReward]


def blend(weight: float, x: Reward, y: Reward) -> Reward:
    """``weight * x + (1 - weight) * y`` of two dense rewards, or of two low-rank ones with the
    same state factors (then in factor space: T x R numbers, not T x S)."""
    if isinstance(x, LowRankReward) != isinstance(y, LowRankReward):
        raise ValueError('blend: a low-rank and a dense reward')
    if not isinstance(x, LowRankReward):
        return weight * x + (1.0 - weight) * y
    if x.state is not y.state and not np.array_equal(x.state, y.state):
        raise ValueError('blend: low-rank rewards with different state factors')
    if (x.dense is None) != (y.dense is None):
        raise ValueError('blend: one low-rank reward has a dense part, the other not')
    dense = None if x.dense is None else weight * x.dense + (1.0 - weight) * y.dense
    return LowRankReward(weight * x.time + (1.0 - weight) * y.time, x.state, dense)
