"""Control ticks: which frames a tick answers (by stamp) and when an input starts one (the
node's control_trigger 'input'; online/ticks.py)."""
import numpy as np
import pytest

from aioc_ros.online.ticks import InputTicks, StampTicks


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


# -- the frames a tick answers, by stamp (StampTicks) -------------------------------------------

def _stamp_ticks(stamps, period=0.1, frame=1 / 60.0):
    ticks = StampTicks()
    return np.flatnonzero([ticks.due(s, period, frame) for s in stamps])


def test_stamp_ticks_are_every_sixth_frame_from_the_sequences_first():
    # Stamps as a bag holds them (ns) and as the node reads them (sec + nanosec 1e-9).
    ns = 1_700_000_000_123_456_789 + np.round(np.arange(600) * 1e9 / 60).astype(np.int64)
    stamps = [int(n) // 1_000_000_000 + (int(n) % 1_000_000_000) * 1e-9 for n in ns]
    idx = _stamp_ticks(stamps)
    assert idx[0] == 0 and idx.size == 100 and np.all(np.diff(idx) == 6)
    # Another first frame, another phase: the schedule is the sequence's.
    assert np.array_equal(_stamp_ticks(stamps[3:]) + 3, np.arange(3, 600, 6))


def test_a_stamp_gap_skips_the_ticks_it_passed_and_keeps_the_phase():
    k = np.r_[np.arange(0, 20), np.arange(27, 60)]       # frames 20-26 lost
    idx = k[_stamp_ticks(50.0 + k / 60.0)]
    # 0, 6, 12, 18; 24 was lost so 27 (the first after it) answers it; then 30, 36, ...
    assert list(idx) == [0, 6, 12, 18, 27, 30, 36, 42, 48, 54]


def test_stamp_ticks_do_not_depend_on_the_arrival_of_the_frames():
    """The same stamps give the same ticks; receive times are not an input at all, and a
    slower control rate than the frames' gives one tick per period."""
    stamps = 7.0 + np.arange(300) / 60.0
    assert np.array_equal(_stamp_ticks(stamps, period=0.25), np.arange(0, 300, 15))
    with pytest.raises(ValueError, match='period'):
        StampTicks().due(0.0, 0.0, 1 / 60.0)
