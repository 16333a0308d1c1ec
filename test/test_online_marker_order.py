"""Markers are placed among the frames in the order the middleware received them, not the order
a loaded node's executor hands them over: rclpy's executor takes one message from each ready
subscription per round, so after a stall a lone ``begin`` is handed over ahead of the previous
sequence's frames still queued. With each input's arrival the demonstrations are the bag's;
placed on handover (the negative control) the same schedule cuts them differently."""

from collections import deque

import numpy as np
import pytest

from aioc_ros.data import navigation_bags as nb
from aioc_ros.data.bags import (GAME_STATE_TOPIC, MARKER_TOPIC, OPERATOR_TOPIC, camera_inputs,
                                write_sequences)
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.online import LearnerConfig, OnlineAIOC, OnlineTaskAIOC, TaskLearnerConfig
from aioc_ros.online.bag_input import demonstrations_from_bag, feed_camera_message


@pytest.fixture(scope='module')
def camera_bag(tmp_path_factory):
    seqs = simulate_dataset(n_sequences=4, seed=5, mean_length=120, min_length=100,
                            max_length=140)
    return write_sequences(tmp_path_factory.mktemp('cam') / 'b', seqs)


def executor_handover(messages, topics, stalls, cost_s=0.001, poll_s=0.1):
    """What a single-threaded executor hands over, and when: each message reaches its topic's
    queue at its bag time (its arrival at the middleware, plus a little jitter); the executor is
    stalled during each (start, end) of ``stalls``; out of them it runs rounds that take one
    message per non-empty queue in subscription order (``topics``), ``cost_s`` per callback,
    and the timer that closes sequences every ``poll_s``. Yields ('poll', t) and
    ('message', recv, arrival, message)."""
    rng = np.random.default_rng(0)
    arriving = deque(sorted(((m.timestamp_ns * 1e-9 + rng.uniform(0, 1e-4), k, m)
                             for k, m in enumerate(messages)), key=lambda r: (r[0], r[1])))
    queues = {topic: deque() for topic in topics}
    t, polled = arriving[0][0], arriving[0][0]
    while arriving or any(queues.values()):
        for start, end in stalls:
            if start <= t < end:
                t = end
        while arriving and arriving[0][0] <= t:
            arrival, _, m = arriving.popleft()
            queues[m.topic].append((arrival, m))
        if not any(queues.values()):
            t = arriving[0][0]
            continue
        if t - polled >= poll_s:
            polled = t
            yield ('poll', t)
        for topic in topics:
            if queues[topic]:
                arrival, m = queues[topic].popleft()
                yield ('message', t, arrival, m)
                t += cost_s


def stalls_across_boundaries(messages, frame_topic, frames_s=0.4, after_s=0.05):
    """A stall of the executor from ``frames_s`` before the last frame of each sequence but the
    last to ``after_s`` after the next ``begin``: the end of the sequence, its ``end`` and the
    next ``begin`` queue up together."""
    times = [(m.timestamp_ns * 1e-9, m) for m in messages]
    begins = [t for t, m in times if isinstance(m.value, str) and m.value.startswith('begin')]
    stalls = []
    for b in begins[1:]:
        last = max(t for t, m in times if m.topic == frame_topic and t < b)
        stalls.append((last - frames_s, b + after_s))
    return stalls


def camera_sequences(bag, by_arrival: bool):
    inputs = list(camera_inputs(bag))
    stalls = stalls_across_boundaries(inputs, OPERATOR_TOPIC)
    online = OnlineAIOC(LearnerConfig(learn=False))
    got = []
    try:
        for event in executor_handover(inputs, (GAME_STATE_TOPIC, OPERATOR_TOPIC, MARKER_TOPIC),
                                       stalls):
            if event[0] == 'poll':
                got += online.finished_sequences(event[1])
                continue
            _, recv, arrival, m = event
            feed_camera_message(online, m, recv, arrival if by_arrival else recv)
        got += online.finished_sequences(float('inf'))
        rejected = online.rejections.snapshot()
    finally:
        online.close()
    return got, rejected, stalls


def _handed_before_frames(inputs, stalls):
    """How many frames of the previous sequence each later ``begin`` is handed over ahead of."""
    order = [e for e in executor_handover(inputs, (GAME_STATE_TOPIC, OPERATOR_TOPIC,
                                                   MARKER_TOPIC), stalls) if e[0] == 'message']
    out = []
    for k, (_, _, arrival, m) in enumerate(order):
        if m.topic == MARKER_TOPIC and m.value.startswith('begin'):
            out.append(sum(1 for _, _, a, f in order[k + 1:]
                           if f.topic == OPERATOR_TOPIC and a < arrival))
    return out[1:]


def assert_same_sequences(a, b):
    assert [s.name for s in a] == [s.name for s in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.game_state, y.game_state)
        np.testing.assert_array_equal(x.pan_deg, y.pan_deg)


def test_a_begin_handed_over_before_queued_frames_still_starts_its_sequence(camera_bag):
    offline = demonstrations_from_bag(camera_bag)
    assert len(offline) == 4
    inputs = list(camera_inputs(camera_bag))
    got, rejected, stalls = camera_sequences(camera_bag, by_arrival=True)
    # The schedule does make every later begin overtake frames of the sequence before it.
    overtaken = _handed_before_frames(inputs, stalls)
    assert len(overtaken) == 3 and min(overtaken) >= 10
    assert_same_sequences(got, offline)
    assert rejected == {}


def test_placed_on_handover_the_same_schedule_cuts_the_sequences_wrong(camera_bag):
    offline = demonstrations_from_bag(camera_bag)
    got, _, _ = camera_sequences(camera_bag, by_arrival=False)
    assert [len(s) for s in got] != [len(s) for s in offline]


# navigation: the same rule through the task's demonstration set (join_wait_s in between)

@pytest.fixture(scope='module')
def nav_bag(tmp_path_factory):
    train, _ = nb.generate_navigation_bags(tmp_path_factory.mktemp('nav'), 4, 2, seed=8, size=5)
    return train


def navigation_sequences(bag, by_arrival: bool):
    messages = list(nb.navigation_messages(bag))
    stalls = stalls_across_boundaries(messages, nb.POSE_TOPIC)
    online = OnlineTaskAIOC(None, TaskLearnerConfig(task='navigation', learn=False,
                                                    task_parameters={'size': 5}))
    got = []
    try:
        topics = (nb.POSE_TOPIC, nb.MARKER_TOPIC, nb.TERRAIN_TOPIC, nb.MAP_TOPIC, nb.GOAL_TOPIC)
        for event in executor_handover(messages, topics, stalls):
            if event[0] == 'poll':
                got += online.finished_sequences(event[1])
                continue
            _, recv, arrival, m = event
            arrival = arrival if by_arrival else recv
            if m.topic == nb.MARKER_TOPIC:
                online.on_marker(m.value, recv, arrival)
            elif m.topic == nb.POSE_TOPIC:
                stamp, xy = m.value
                online.on_frame(stamp, np.asarray(xy, float), recv, arrival=arrival)
            else:
                online.on_setting(m.input, m.value, recv, m.stamp or None)
        got += online.finished_sequences(float('inf'))
        rejected = online.rejections.snapshot()
    finally:
        online.close()
    return got, rejected


def test_navigation_markers_are_placed_by_arrival_too(nav_bag):
    want = nb.read_navigation_bag(nav_bag).sequences
    got, rejected = navigation_sequences(nav_bag, by_arrival=True)
    assert [s.name for s in got] == [s.name for s in want]
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.stamps, b.stamps)
        np.testing.assert_array_equal(a.observations, b.observations)
    assert rejected == {}
    wrong, _ = navigation_sequences(nav_bag, by_arrival=False)
    assert [len(s.observations) for s in wrong] != [len(s.observations) for s in want]


def test_an_end_closes_its_own_sequence_not_the_next_one_begun_within_its_grace():
    """At 4x a bag's next sequence starts one grace after the previous one's end (1 s of bag
    time): its first frame, handed over with the begin's stamp but arriving a hair before the
    begin, must stay in it when the end (still within its grace) takes effect."""
    c = LearnerConfig(learn=False, min_frames=2)
    on = OnlineAIOC(c)
    x = np.full(14, 0.1)

    def frame(stamp, arrival):
        on.on_game_state(x, arrival, arrival, stamp)
        assert on.on_operator(stamp, 1.0, arrival, arrival)
    try:
        on.on_marker('begin a', 0.0, 0.0)
        for k in range(10):
            frame(k / 60, k / 240)
        end = 10 / 240
        on.on_marker('end a', end, end)
        first = end + 0.6 * c.marker_grace_s      # within the end's grace, after a stamp gap
        frame(2.0, first)                         # b's first frame, a hair before its begin
        on.on_marker('begin b', first + 1e-5, first + 1e-5)
        for k in range(1, 10):
            frame(2.0 + k / 60, first + k / 240)
        done = on.finished_sequences(float('inf'))
        assert [(s.name, len(s)) for s in done] == [('a', 10), ('b', 10)]
        assert on.rejections.total == 0
    finally:
        on.close()
