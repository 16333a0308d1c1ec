"""The commands are a function of the stamped inputs, not of their timing: the facade fed the
same bag with other arrival times, topic interleavings, stalls of the node and a planner that
lags behind gives the same commands, bit for bit, as the offline replay's feed (every queued
tick answered after each message)."""

import numpy as np
import pytest

from aioc_ros.data.bags import GAME_STATE_TOPIC, OPERATOR_TOPIC, camera_inputs, write_sequences
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.online import LearnerConfig, OnlineAIOC
from aioc_ros.online.bag_input import feed_camera_bag, feed_camera_message
from aioc_ros.tasks import camera


@pytest.fixture(scope='module')
def camera_bag(tmp_path_factory):
    seqs = simulate_dataset(n_sequences=3, seed=7, mean_length=100, min_length=90, max_length=110)
    return write_sequences(tmp_path_factory.mktemp('cam') / 'b', seqs)


def _online():
    # A fixed model that moves the camera (random w), a window of X: the plans depend on the
    # history, the camera state and the plan before, all of which timing could change.
    on = OnlineAIOC(LearnerConfig(learn=False, game_state_window=8, lp_bound=1.0,
                                  game_forecast='hold'))
    w = np.random.default_rng(3).normal(0.0, 1.0, len(camera.FEATURE_NAMES))
    on.learner.set_state(w, np.zeros_like(w), 1, [])
    return on


def _key(cmds):
    return [(c.stamp, c.pan_deg, c.velocity_deg_s, c.plan.states.tobytes()) for c in cmds]


def offline_commands(bag):
    """The offline replay's loop (replay.run_offline): every queued tick after each message."""
    on, cmds = _online(), []

    def after(m, recv):
        while on.pending_ticks():
            cmds.append(on.control(recv))
    try:
        feed_camera_bag(on, bag, after)
    finally:
        on.close()
    return cmds


def timed_commands(bag, seed, stall_s, solve_s, delay_s):
    """The node's timing, simulated: each topic in its own order, one of them up to
    ``delay_s`` late (the interleaving changes), the executor stalled for ``stall_s`` every 2 s
    (then the timer that closes sequences runs first and the queued messages come in a burst),
    and a planner that is busy ``solve_s`` (and a random extra, up to 1 s now and then) per
    tick, so that ticks queue and are answered late, sometimes after the next sequence
    started."""
    rng = np.random.default_rng(seed)
    late = GAME_STATE_TOPIC if seed % 2 == 0 else OPERATOR_TOPIC
    timed, floor = [], -np.inf
    for k, m in enumerate(camera_inputs(bag)):
        t = m.timestamp_ns * 1e-9 + rng.uniform(0, 0.002)
        if m.topic == late:
            t = floor = max(floor + 1e-6, t + rng.uniform(0, delay_s))
        phase = t % 2.0
        if phase < stall_s:
            t += stall_s - phase
        timed.append((t, k, m))
    timed.sort(key=lambda r: (r[0], r[1]))
    on, cmds, free_at, polled = _online(), [], -np.inf, timed[0][0]
    try:
        for t, _, m in timed:
            while polled + 0.1 <= t:
                polled += 0.1
                on.finished_sequences(polled)
            feed_camera_message(on, m, t)
            while on.pending_ticks() and free_at <= t:
                cmds.append(on.control(t))
                extra = rng.uniform(0.3, 1.0) if rng.uniform() < 0.05 else 0.0
                free_at = max(free_at, t) + solve_s + extra
        while on.pending_ticks():
            cmds.append(on.control(free_at))
        # The same frames were joined and cut (a frame that waits for its game state across a
        # stall longer than join_wait_s is refused: then the inputs differ, not their timing).
        assert on.rejections.total == 0 and on.demonstrations.ticks_dropped == 0
        lagged = on.superseded_plans
    finally:
        on.close()
    return cmds, lagged


def test_the_offline_feed_answers_every_sixth_frame_of_each_sequence(camera_bag):
    cmds = offline_commands(camera_bag)
    assert all(c is not None and c.fresh for c in cmds)
    stamps = np.asarray([c.stamp for c in cmds])
    starts = np.r_[0, np.flatnonzero(np.diff(stamps) > 0.5) + 1]
    assert starts.size == 3
    for a, b in zip(starts, np.r_[starts[1:], stamps.size]):
        assert np.allclose(np.diff(stamps[a:b]) * 60.0, 6.0)
    # The camera moves: the commands are not all the start pan.
    assert np.ptp([c.pan_deg for c in cmds]) > 2.0


@pytest.mark.parametrize('seed,stall_s,solve_s,delay_s', [
    (0, 0.0, 0.0, 0.1), (1, 0.0, 0.05, 0.1), (2, 0.7, 0.02, 0.01), (3, 1.5, 0.01, 0.01)])
def test_the_same_stamped_inputs_give_the_same_commands_whatever_their_timing(
        camera_bag, seed, stall_s, solve_s, delay_s):
    want = offline_commands(camera_bag)
    got, lagged = timed_commands(camera_bag, seed, stall_s, solve_s, delay_s)
    assert _key(got) == _key(want)
    if stall_s > 1.0:
        # Ticks were answered after their sequence had ended (the planner still working
        # through a burst), and still gave the commands of an idle planner.
        assert lagged > 0


def test_a_planner_further_behind_than_the_queue_drops_the_oldest_ticks(camera_bag):
    """Beyond MAX_PENDING_TICKS the oldest queued tick is dropped (counted): the lag stays
    bounded, and every command still answers a frame of its own sequence's schedule."""
    from aioc_ros.online.ticks import MAX_PENDING_TICKS
    want = {c.stamp for c in offline_commands(camera_bag)}
    on = _online()
    try:
        feed_camera_bag(on, camera_bag)
        assert on.pending_ticks() == MAX_PENDING_TICKS
        assert on.demonstrations.ticks_dropped == len(want) - MAX_PENDING_TICKS
        got = [on.control(1e9) for _ in range(MAX_PENDING_TICKS)]
        assert {c.stamp for c in got} <= want and on.control(1e9) is None
    finally:
        on.close()
