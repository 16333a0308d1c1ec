"""When an input starts a control tick (online/ticks.py: the node's control_trigger 'input')."""
import numpy as np
import pytest

from aioc_ros.online.ticks import InputTicks


def _ticks(times, period):
    ticks = InputTicks()
    return np.asarray([ticks.due(t, period) for t in times])


def test_jittered_60_hz_frames_tick_at_every_sixth_frame_at_10_hz():
    rng = np.random.default_rng(0)
    k = np.arange(600)
    times = 100.0 + k / 60.0 + rng.uniform(-0.004, 0.004, k.size)   # +-4 ms of jitter
    due = _ticks(times, 0.1)
    idx = np.flatnonzero(due)
    assert idx[0] == 0                                   # the first input ticks at once
    assert np.all(np.diff(idx) == 6), np.diff(idx)       # never the 5th or the 7th
    assert idx.size == 100


def test_fast_input_ticks_at_the_control_rate_and_slow_input_at_every_input():
    fast = 10.0 + np.arange(3000) * 1e-3                 # 1 kHz for 3 s
    idx = np.flatnonzero(_ticks(fast, 0.1))
    assert idx.size == 30 and np.all(np.diff(idx) == 100)
    slow = 10.0 + np.arange(20) * 0.25                   # 4 Hz input, 10 Hz control
    assert _ticks(slow, 0.1).all()


def test_a_silence_or_a_clock_jump_back_ticks_at_the_next_input_with_a_new_phase():
    times = list(100.0 + np.arange(60) / 60.0)           # 1 s of frames
    times += list(105.0 + np.arange(60) / 60.0)          # after a 4 s silence
    times += list(3.0 + np.arange(60) / 60.0)            # the bag played again from 3 s
    due = _ticks(np.asarray(times), 0.1)
    assert due[60] and due[120]                          # the first input after each
    for block in (due[:60], due[60:120], due[120:]):
        idx = np.flatnonzero(block)
        assert idx[0] == 0 and np.all(np.diff(idx) == 6)


def test_the_period_must_be_positive():
    with pytest.raises(ValueError, match='period'):
        InputTicks().due(0.0, 0.0)
