"""The one-LP w update as it runs in the node's update process (spawned, below the node in
priority)."""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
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



PR_SET_PDEATHSIG = 1            # <linux/prctl.h>
PARENT_POLL_S = 0.5


def update_process_init(parent_pid: int) -> None:
    """Initializer of the update process. ``parent_pid``: the node's pid, as the node saw it."""
    # The update process shares the node's process group: Ctrl-C is the node's to handle.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid)
    # Below the node in priority: on a busy machine a plan is due every tick, an update is not.
    try:
        os.nice(10)
    except OSError:
        pass


def die_with_parent(parent_pid: int) -> None:
    """End this process when the node ends, however it ends (a SIGKILL runs no clean-up).

    On Linux the kernel sends SIGKILL when the parent goes (PR_SET_PDEATHSIG; strictly, when the
    parent *thread* that started this process ends: the learner starts it from its learning
    thread, which lives as long as the node). A watchdog thread exits when the parent changes:
    the portable fallback, and it covers a parent that died before prctl took effect.
    """
    if sys.platform.startswith('linux'):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:       # already an orphan
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name='aioc-parent-watch',
                     daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)                          # no clean-up: the node that wanted the result is gone
