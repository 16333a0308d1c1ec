"""The one-LP w update as it runs in the node's update process (spawned, below the node in
priority)."""
from __future__ import annotations

import os
import signal
from typing import Sequence, Tuple

import numpy as np

from ..data.sequences import CameraSequence
from .demonstrations import node_demonstration


def fit_lp_job(sequences: Sequence[CameraSequence], learner_options: dict, window: int,
               bound: float, max_iter: int) -> Tuple[np.ndarray, int, float, float]:
    """One one-LP update (run in the update process): ``(w, rounds, objective, |g|)``."""
    from ..core.learn_lp import fit_lp
    demos = [node_demonstration(s, learner_options, window) for s in sequences]
    res = fit_lp(demos, bound=bound, max_iter=max_iter)
    return (np.asarray(res.weights, float), int(res.iterations), float(res.objective),
            float(res.gradient_norm))


def select_job(sequences: Sequence[CameraSequence], config) -> dict:
    """Settings chosen by validation (run in the update process): the learner's ``settings``."""
    from .selection import select_settings
    res = select_settings(sequences, config, config.candidates('game_state_window'),
                          config.candidates('lp_bound'), config.candidates('game_forecast'))
    return res.settings(len(sequences))


def update_process_init() -> None:
    # The update process shares the node's process group: Ctrl-C is the node's to handle.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Below the node in priority: on a busy machine a plan is due every tick, an update is not.
    try:
        os.nice(10)
    except OSError:
        pass
