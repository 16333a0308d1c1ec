"""Kills that come more often than one fit takes: the learner node's fits resume from their
checkpoints (online/update_process.py, FitCheckpoint), so learning still progresses.

A process test over DDS on localhost (domain 76). The operator of test_learner_crash.py streams
bursts of demonstrations; the node is SIGKILLed PERIOD_S seconds after it is up (its learning
thread starts then) and restarted at once, for RUN_S seconds. The model file's update count grows all the same.
"""
import json
import os
import signal
import threading
import time

import numpy as np
import pytest

import psutil  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)

from test_learner_crash import _Operator, _our_output  # noqa: E402

from aioc_ros.experiments.dds import cleanup, start_learner, wait_for_log, wait_until  # noqa: E402
from aioc_ros.online import ModelStore  # noqa: E402
from aioc_ros.online.update_process import checkpoint_file  # noqa: E402
from aioc_ros.tasks import camera  # noqa: E402

pytestmark = pytest.mark.ros
DOMAIN = 76
PERIOD_S = 5.0           # a SIGKILL this long after each start is up
RUN_S = 120.0
BURST_EVERY = 4          # cycles between bursts of new demonstrations
BURST_S = 0.5            # how long each burst streams


def _updates(state) -> int:
    return ModelStore(str(state)).load(camera.FEATURE_NAMES).updates if state.exists() else 0


def _checkpoint(state) -> dict:
    """What the fit checkpoint says: rounds saved, or the finished fit's restored rounds."""
    path = checkpoint_file(str(state))
    try:
        with np.load(path, allow_pickle=False) as z:
            if bool(z['done']):
                return {'done': True, 'rounds': int(z['rounds']),
                        'restored': json.loads(str(z['info']))['restored']}
            return {'done': False, 'rounds': int(z['rounds'])}
    except (OSError, KeyError, ValueError):
        return {}


@pytest.mark.slow
def test_sigkill_every_5_s_for_2_minutes_while_learning_the_update_count_grows(tmp_path):
    state = tmp_path / 'learner.npz'
    # Fixed settings (no selection: that is another budget) and a fit of many rounds, so that
    # one fit takes longer than a node lives here.
    params = {'state_file': str(state), 'min_frames': 10, 'max_demonstrations': 40,
              'horizon': 12, 'diagnostics_period': 0.5, 'lp_max_iter': 50,
              'game_state_window': 1, 'lp_bound': 10.0, 'game_forecast': 'hold'}
    operator = _Operator(DOMAIN)
    rng = np.random.default_rng(5)
    timeline = []            # (seconds, updates, checkpoint) after each kill
    logs = []
    dead = frozenset()
    proc = None
    t0 = time.monotonic()
    try:
        cycle = 0
        while time.monotonic() - t0 < RUN_S:
            log = tmp_path / f'learner-{cycle:03d}.log'
            logs.append(log)
            proc = start_learner(DOMAIN, params, log)
            assert wait_for_log(log, 'learner up', 60), log.read_text()
            started = time.monotonic()
            if cycle % BURST_EVERY == 0:
                assert wait_until(lambda: operator.matched(dead), 30)
                stop_stream = threading.Event()
                streamer = threading.Thread(target=operator.stream,
                                            args=(f'b{cycle:03d}', stop_stream, rng))
                streamer.start()
                time.sleep(BURST_S)
                stop_stream.set()
                streamer.join()
                # Its demonstrations journaled before the kill (the last one closes on its
                # end marker).
                time.sleep(0.5)
            time.sleep(max(0.0, started + PERIOD_S - time.monotonic()))
            dead |= operator.subscribers()
            children = psutil.Process(proc.pid).children(recursive=True)
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            psutil.wait_procs(children, timeout=15)
            timeline.append((round(time.monotonic() - t0, 1), _updates(state),
                             _checkpoint(state)))
            cycle += 1
    finally:
        cleanup(proc, operator)
    print(f'\n{len(timeline)} SIGKILLs every {PERIOD_S} s: (s, updates, checkpoint) after each:'
          + ''.join(f'\n  {t}' for t in timeline))
    counts = [u for _t, u, _c in timeline]
    # Never backwards, and it grows over the run: kills every few seconds do not stop
    # learning. (That a fit cut by a kill resumes from its checkpoint with the rounds left,
    # rather than from round 0, is checked without timing in test_online_fit_checkpoint.py:
    # whether a fit here outlives one life of the node depends on the machine's speed.)
    assert all(b >= a for a, b in zip(counts, counts[1:])), counts
    assert counts[-1] > counts[0], timeline
    for log in logs:
        assert 'Traceback' not in _our_output(log.read_text()), log.read_text()
