"""Inputs joined by stamp: a camera frame with its game state, a navigation pose with its setting,
whatever the interleaving of the topics (within join_wait_s); unjoined inputs refused and counted."""
from dataclasses import replace

import numpy as np
import pytest

from aioc_ros.data import navigation_bags as nb
from aioc_ros.data.bags import (GAME_STATE_TOPIC, OPERATOR_TOPIC, camera_inputs,
                                read_sequences, write_sequences)
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.online import LearnerConfig, OnlineAIOC, OnlineTaskAIOC, TaskLearnerConfig
from aioc_ros.online.bag_input import demonstrations_from_bag, feed_camera_message
from aioc_ros.online.bag_input import feed_navigation_bag


@pytest.fixture(scope='module')
def camera_bag(tmp_path_factory):
    seqs = simulate_dataset(n_sequences=3, seed=4, mean_length=80, min_length=70, max_length=90)
    return write_sequences(tmp_path_factory.mktemp('cam') / 'b', seqs)


def assert_same_sequences(a, b):
    assert [s.name for s in a] == [s.name for s in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.game_state, y.game_state)
        np.testing.assert_array_equal(x.pan_deg, y.pan_deg)


def feed(online, inputs):
    """(recv, CameraInput) pairs into the facade as the node's port hands them over."""
    for recv, m in inputs:
        feed_camera_message(online, m, recv)
    return online.finished_sequences(float('inf'))


def reorder(inputs, seed, max_delay_s=0.1):
    """The same messages with the game states (even seeds) or the operator frames (odd ones)
    delivered up to max_delay_s late (six frames), each topic still in its own order (as DDS
    delivers one topic): the interleaving of the two topics changes, the receive times too."""
    rng = np.random.default_rng(seed)
    late = GAME_STATE_TOPIC if seed % 2 == 0 else OPERATOR_TOPIC
    timed, floor = [], -np.inf
    for k, m in enumerate(inputs):
        t = m.timestamp_ns * 1e-9 + rng.uniform(0, 0.002)
        if m.topic == late:
            t = floor = max(floor + 1e-6, t + rng.uniform(0, max_delay_s))
        timed.append((t, k, m))
    timed.sort(key=lambda r: (r[0], r[1]))
    return [(t, m) for t, _, m in timed]


def test_camera_frames_join_by_stamp_whatever_the_interleaving(camera_bag):
    offline = demonstrations_from_bag(camera_bag)
    assert_same_sequences(offline, read_sequences(camera_bag))
    inputs = list(camera_inputs(camera_bag))
    # Keep each topic in its own order (DDS delivers one topic in order).
    for seed in range(4):
        timed = reorder(inputs, seed)
        for topic in (GAME_STATE_TOPIC, OPERATOR_TOPIC):
            assert [m for _, m in timed if m.topic == topic] == \
                [m for m in inputs if m.topic == topic]
        online = OnlineAIOC(LearnerConfig(learn=False))
        assert_same_sequences(feed(online, timed), offline)
        assert online.rejections.total == 0
        assert online.demonstrations.joined == sum(len(s) for s in offline)


def test_a_frame_without_its_game_state_is_refused(camera_bag):
    inputs = list(camera_inputs(camera_bag))
    states = [k for k, m in enumerate(inputs) if m.topic == GAME_STATE_TOPIC]
    lost = inputs[states[10]]             # lost in transit: the next game state tells
    timed = [(m.timestamp_ns * 1e-9, m) for m in inputs if m is not lost]
    online = OnlineAIOC(LearnerConfig(learn=False))
    got = feed(online, timed)
    assert online.rejections.snapshot() == {'operator/no_game_state': 1}
    want = read_sequences(camera_bag)
    assert len(got[0]) == len(want[0]) - 1
    keep = np.arange(len(want[0])) != 10
    np.testing.assert_array_equal(got[0].pan_deg, want[0].pan_deg[keep])
    np.testing.assert_array_equal(got[0].game_state, want[0].game_state[keep])


def test_a_frame_waits_join_wait_s_then_is_refused():
    c = LearnerConfig(learn=False, min_frames=2)
    online = OnlineAIOC(c)
    x = np.full(14, 0.1)
    online.on_marker('begin a', 10.0)
    for k in range(5):
        t = 10.0 + k / 60
        online.on_game_state(x, t, t, t)
        assert online.on_operator(t, 1.0, t)
    # The next frame's game state never comes: the frame waits, the sequence stays open...
    t = 10.0 + 5 / 60
    assert online.on_operator(t, 1.0, t)
    assert online.demonstrations.open_frames == 5
    assert online.finished_sequences(t + c.join_wait_s / 2) == []
    assert online.rejections.total == 0
    # ... and after join_wait_s it is refused, and the sequence closes without it.
    online.on_marker('end a', t + 0.01)
    done = online.finished_sequences(t + c.join_wait_s + c.gap_s + 0.1)
    assert online.rejections.snapshot() == {'operator/no_game_state': 1}
    assert [len(s) for s in done] == [5]


def test_a_game_state_may_arrive_after_its_frame():
    online = OnlineAIOC(LearnerConfig(learn=False, min_frames=2))
    xs = [np.full(14, 0.01 * k) for k in range(6)]
    online.on_marker('begin a', 1.0)
    for k in range(6):
        t = 1.0 + k / 60
        assert online.on_operator(t, float(k), t)       # the frame first
        online.on_game_state(xs[k], t + 0.001, t + 0.001, t)
    (seq,) = online.finished_sequences(10.0)
    np.testing.assert_array_equal(seq.game_state, np.stack(xs))
    np.testing.assert_array_equal(seq.pan_deg, np.arange(6.0))


def test_unstamped_game_states_pair_by_arrival_until_stamped_ones_come():
    online = OnlineAIOC(LearnerConfig(learn=False, min_frames=2))
    online.on_marker('begin a', 1.0)
    for k in range(4):
        t = 1.0 + k / 60
        online.on_game_state(np.full(14, 0.1 * k), t, t)          # /game/state: no header
        online.on_operator(t, float(k), t)
    (seq,) = online.finished_sequences(10.0)
    np.testing.assert_array_equal(seq.game_state[:, 0], 0.1 * np.arange(4))
    assert online.on_game_state(np.zeros(14), 11.0, 11.0, 11.0)   # stamped
    assert not online.on_game_state(np.zeros(14), 11.01, 11.01)    # unstamped, refused
    assert online.rejections.snapshot() == {'game_state/unstamped': 1}


# -- navigation ------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def nav_bags(tmp_path_factory):
    return nb.generate_navigation_bags(tmp_path_factory.mktemp('nav'), 5, 3, seed=3, size=5)


def nav_online():
    return OnlineTaskAIOC(None, TaskLearnerConfig(task='navigation', learn=False,
                                                  task_parameters={'size': 5}))


def assert_same_tasks(online, got, want):
    assert [s.name for s in got] == [s.name for s in want]
    for x, y in zip(got, want):
        np.testing.assert_array_equal(x.stamps, y.stamps)
        np.testing.assert_array_equal(x.observations, y.observations)
        a, b = online.task.setting_arrays(x.setting), online.task.setting_arrays(y.setting)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_navigation_poses_take_the_setting_their_stamp_falls_in(nav_bags):
    train, _ = nav_bags
    want = nb.read_navigation_bag(train).sequences
    # In bag order.
    online = nav_online()
    feed_navigation_bag(online, train)
    assert_same_tasks(online, online.finished_sequences(float('inf')), want)
    assert online.rejections.total == 0
    # Each task's setting delivered 0.15 s late (its first poses come first), and each task's
    # last poses after the next task's setting: still every pose in its own task's setting.
    messages = list(nb.navigation_messages(train))
    timed, first = [], messages[0].timestamp_ns + 5 * 10**8
    for m in messages:
        t = m.timestamp_ns * 1e-9
        if m.input and m.timestamp_ns > first:
            t += 0.15                   # the setting overtaken by the first poses
        timed.append((t, m))
    timed.sort(key=lambda r: r[0])
    assert [m.topic for _, m in timed] != [m.topic for m in messages]
    online = nav_online()
    for recv, m in timed:
        if m.topic == nb.MARKER_TOPIC:
            online.on_marker(m.value, recv)
        elif m.topic == nb.POSE_TOPIC:
            online.on_frame(m.value[0], np.asarray(m.value[1], float), recv)
        else:
            online.on_setting(m.input, m.value, recv, m.stamp)
    assert_same_tasks(online, online.finished_sequences(float('inf')), want)
    assert online.rejections.total == 0


def test_a_goal_arriving_before_its_map_still_follows_it(nav_bags):
    """Settings fold in stamp order: a new map drops the goal it blocks, so a goal stamped
    after its map must not be dropped by that map when it arrives first."""
    train, _ = nav_bags
    messages = list(nb.navigation_messages(train))
    swapped = list(messages)
    for k in range(len(swapped) - 1):
        if swapped[k].topic == nb.MAP_TOPIC and swapped[k + 1].topic == nb.GOAL_TOPIC:
            swapped[k], swapped[k + 1] = swapped[k + 1], swapped[k]
    assert swapped != messages
    online = nav_online()
    for m in swapped:
        recv = m.timestamp_ns * 1e-9
        if m.topic == nb.MARKER_TOPIC:
            online.on_marker(m.value, recv)
        elif m.topic == nb.POSE_TOPIC:
            online.on_frame(m.value[0], np.asarray(m.value[1], float), recv)
        else:      # a goal is checked against the map stamped before it, not the newest one
            assert online.on_setting(m.input, m.value, recv, m.stamp)
    assert_same_tasks(online, online.finished_sequences(float('inf')),
                      nb.read_navigation_bag(train).sequences)
    assert online.rejections.total == 0


def test_settings_of_a_second_bag_on_an_earlier_time_base_replace_the_first(nav_bags):
    """A second bag's settings stamped long before the first bag's newest (another time base,
    as the navigation job's test phase sends after its training bag): the node plans in the
    new task's setting, not in the first bag's last one, which is newest by stamp."""
    train, test = nav_bags
    online = nav_online()
    feed_navigation_bag(online, train)
    assert online.demonstrations.setting is not None
    newest = max(m.stamp for m in nb.navigation_messages(train) if m.input and m.stamp)
    shift = newest - min(m.stamp for m in nb.navigation_messages(test) if m.input and m.stamp) \
        + 10 * 60.0                 # the second bag's stamps ten minutes before the first's
    recv = 1e6
    tasks = 0
    alone = nav_online()
    for m in nb.navigation_messages(test):
        if not m.input:
            continue
        recv += 0.01
        stamp = m.stamp - shift if m.stamp else None
        assert online.on_setting(m.input, m.value, recv, stamp)
        alone.on_setting(m.input, m.value, recv, stamp)
        if m.topic == nb.GOAL_TOPIC:            # a task's setting is complete with its goal
            tasks += 1
            a = online.task.setting_arrays(online.demonstrations.setting)
            b = alone.task.setting_arrays(alone.demonstrations.setting)
            assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert tasks >= 2 and online.demonstrations.setting_restarts == 1


@pytest.mark.parametrize('stall_s', [0.7, 1.5])
def test_stalls_of_the_node_longer_than_gap_s_cut_no_demonstration_in_two(camera_bag, stall_s):
    """The node's executor stalls (a loaded machine): for ``stall_s`` s every 3 s nothing is
    handled; when it resumes, the timer that closes sequences on silence runs first, then the
    queued messages in order. A sequence a 'begin' opened waits for its 'end' (or a stamp
    gap), not for ``gap_s`` of silence: the node cuts what the offline path cuts."""
    want = demonstrations_from_bag(camera_bag)
    online = OnlineAIOC(replace(LearnerConfig(), learn=False))
    inputs = list(camera_inputs(camera_bag))
    got, polled = [], inputs[0].timestamp_ns * 1e-9
    try:
        for m in inputs:
            arrive = m.timestamp_ns * 1e-9
            phase = arrive % 3.0
            recv = arrive if phase >= stall_s else arrive - phase + stall_s
            while polled + 0.1 <= recv:           # the timer, ahead of the queued messages
                polled += 0.1
                got += online.finished_sequences(polled)
            feed_camera_message(online, m, recv)
        got += online.finished_sequences(float('inf'))
    finally:
        online.close()
    assert stall_s > LearnerConfig().gap_s
    assert_same_sequences(got, want)
