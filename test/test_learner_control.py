"""The learner node's control and learning threads, in-process (callbacks called directly): the
command latency it reports, overruns of the control tick, a w update that fails, the bounds of
an update, and ``policy_period``. What it publishes is checked as a subscriber in the test's
own context receives it (``listening``)."""
import threading
import time

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

import msg_adapters as ma
from aioc_ros.tasks.camera.sequences import CameraSequence
from aioc_ros.experiments.replay import wait_until
from aioc_ros.nodes.learner import QOS_LATCHED, QOS_OUTPUT, STATUS_NAME

from listening import listener  # noqa: F401  (fixture)

pytestmark = pytest.mark.ros
DOMAIN = 71               # the in-process tests' context (conftest)
# Settings fixed (no selection by validation, which would make each update slow).
FIXED = dict(game_state_window=1, lp_bound=10.0, game_forecast='hold')
DEEP_LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _configured(learner_node, **parameters):
    """A configured node that is not active: its own control ticks do nothing, so only what a
    test calls runs."""
    node = learner_node(autostart=False, **parameters)
    assert node.trigger_configure() == rclpy.lifecycle.TransitionCallbackReturn.SUCCESS
    return node


def _published_status(node, listener):  # noqa: F811
    """The learner's status values in the next /diagnostics message a subscriber receives."""
    got = listener.subscribe(DiagnosticArray, '/diagnostics', QOS_OUTPUT)
    assert listener.matched(node.diagnostics_pub)
    node._on_diagnostics()
    assert listener.spin_until(lambda: got)
    return ma.diagnostics_to_dict(got[-1])[STATUS_NAME]


def _sequence(T, seed, name):
    rng = np.random.default_rng(seed)
    X = np.clip(0.5 + np.cumsum(rng.normal(0, 0.03, (T, 14)), axis=0), 0, 1)
    pan = np.clip(np.cumsum(rng.normal(0, 0.6, T)), -25, 25)
    return CameraSequence(X, pan, name=name)


def test_command_latency_is_measured_from_the_input_the_command_answers(
        learner_node, feed_camera_sequence, listener):  # noqa: F811
    node = _configured(learner_node, stale_s=60.0)
    start = time.monotonic()
    feed_camera_sequence(node.port, 20)                  # ticks queued: frames 0, 6, 12, 18
    fed = time.monotonic()
    assert node.online.pending_ticks() == 4
    first = node.online.demonstrations.ticks[0].recv      # the first frame's arrival
    while node.online.pending_ticks():                  # (inactive: one command per call)
        node._control(time.monotonic(), None)            # all four, oldest first
    after = time.monotonic()
    node._control(time.monotonic(), None)                # nothing queued: no command
    status = node.online.status()
    assert status['plans'] == 4
    # Each latency runs from the arrival of the frame its command answers.
    median, p99 = status['command_latency_median_ms'], status['command_latency_p99_ms']
    assert 0.0 < median <= p99 <= 1e3 * (after - start)
    assert p99 >= 1e3 * (fed - first)                     # the first frame's command came after
    values = _published_status(node, listener)
    assert float(values['command_latency_median_ms']) == pytest.approx(median, abs=1e-3)
    assert float(values['command_latency_p99_ms']) == pytest.approx(p99, abs=1e-3)


def test_a_tick_that_finds_the_plan_still_solving_is_skipped_and_counted(
        learner_node, monkeypatch, listener):  # noqa: F811
    node = learner_node()                                 # active; nothing spins its timers
    solving, release = threading.Event(), threading.Event()
    solved = []

    def control(now):
        solved.append(now)
        solving.set()
        release.wait(30)
        return None
    monkeypatch.setattr(node.online, 'control', control)
    node._request_tick(1.0, None)
    assert solving.wait(30)                               # the planning thread is on tick 1
    for now in (2.0, 3.0, 4.0):
        node._request_tick(now, None)                     # 3 replaces 2, 4 replaces 3
    release.set()
    assert wait_until(lambda: len(solved) == 2, 30)
    assert solved == [1.0, 4.0]                           # the latest waiting tick is solved
    assert node._overruns == 2
    assert int(_published_status(node, listener)['control_overruns']) == 2


def test_a_failed_update_is_counted_keeps_w_and_learning_goes_on(
        learner_node, feed_camera_sequence, monkeypatch, listener):  # noqa: F811
    node = learner_node(min_frames=20, update_method='subgradient', steps_per_demonstration=1,
                        **FIXED)
    # (latched as the node offers it, but a queue of 10 here: every w, not only the last)
    weights = listener.subscribe(Float64MultiArray, '/learner/weights', DEEP_LATCHED)
    assert listener.spin_until(lambda: weights)          # the start w, latched
    learn = node.online.learn

    def broken(batch):
        raise RuntimeError('the solver broke')
    monkeypatch.setattr(node.online, 'learn', broken)
    feed_camera_sequence(node.port, 40, name='s1')
    node._queue_finished(time.monotonic() + 10.0)         # closed and handed to learning
    rejected = lambda: node.online.rejections.snapshot().get('demonstration/update_failed')  # noqa: E731
    assert wait_until(lambda: rejected() == 1, 60)
    assert node.online.learner.updates == 0
    assert not np.any(node.online.learner.current_weights())
    # The learning thread lives on: the next demonstration is learned and its w published.
    monkeypatch.setattr(node.online, 'learn', learn)
    feed_camera_sequence(node.port, 40, t0=200.0, name='s2')
    node._queue_finished(time.monotonic() + 20.0)
    assert wait_until(lambda: node.online.learner.updates == 1, 120)
    feed_camera_sequence(node.port, 40, t0=300.0, name='s3')       # ... and the one after
    node._queue_finished(time.monotonic() + 30.0)
    assert wait_until(lambda: node.online.learner.updates == 2, 120)
    assert listener.spin_until(lambda: len(weights) == 3)
    np.testing.assert_array_equal(ma.array_from_multiarray(weights[-1]),
                                  node.online.learner.current_weights())
    assert np.any(ma.array_from_multiarray(weights[-1]))
    values = _published_status(node, listener)
    assert int(values['rejected/demonstration/update_failed']) == 1
    assert len(weights) == 3                              # none published for the failure


def test_an_lp_update_is_bounded_by_lp_max_iter_and_the_price_limit(learner_node, monkeypatch):
    """The node's one-LP update runs at most ``lp_max_iter`` rounds, each pricing at most
    NODE_PRICE_LIMIT demonstrations, then prices every one once (the certificate): with three
    times that many demonstrations, an unbounded round would price them all."""
    from aioc_ros.online.update_process import NODE_PRICE_LIMIT
    node = _configured(learner_node, update_method='lp', lp_max_iter=3, min_frames=10, **FIXED)
    jobs = []

    def here(fn, *args):                  # the update process's job, run here to see it
        out = fn(*args)
        jobs.append(out)
        return out
    monkeypatch.setattr(node.online.learner, '_in_process', here)
    n = 3 * NODE_PRICE_LIMIT
    report = node.online.learn([_sequence(12, 100 + i, f'b{i}') for i in range(n)])
    (w, rounds, _, _, details), = jobs
    assert report.iterations == rounds <= 3
    assert n < details['priced'] <= NODE_PRICE_LIMIT * rounds + n     # measured: 160 (288 unbounded)
    assert np.isfinite(details['gap']) and report.max_gap == details['gap']
    np.testing.assert_array_equal(node.online.learner.current_weights(), w)


def test_policy_published_every_policy_period_of_control_time(learner_node, feed_camera_sequence,
                                                             listener):  # noqa: F811
    node = _configured(learner_node, stale_s=60.0, policy_period=1.0)
    policies = listener.subscribe(Float64MultiArray, '/learner/policy', QOS_LATCHED)
    commands = []
    publish = node.port.command_pub.publish
    node.port.command_pub.publish = lambda msg: (commands.append(msg), publish(msg))[1]
    sent = []
    publish_policy = node.policy_pub.publish
    node.policy_pub.publish = lambda msg: (sent.append(msg), publish_policy(msg))[1]
    assert listener.matched(node.policy_pub)
    t0 = time.monotonic()
    due = []
    for k, dt in enumerate((0.0, 0.5, 0.99, 1.0, 1.6, 2.1)):   # ticks' times, control clock
        # One tick queued (a short sequence's first frame), answered by this tick.
        feed_camera_sequence(node.port, 3, t0=100.0 + 10 * k, name=f's{k}')
        node._control(t0 + dt, None)
        due.append(len(sent))
    assert len(commands) == 6                             # every tick commands ...
    assert due == [1, 1, 1, 2, 2, 3]                      # ... a policy once a second
    assert listener.spin_until(lambda: policies)          # a subscriber gets it
    assert [d.label for d in policies[-1].layout.dim] == ['time', 'state', 'action']
    # policy_period 0: commands go on, no policy.
    assert node.set_parameters([Parameter('policy_period', value=0.0)])[0].successful
    for k, dt in enumerate((5.0, 7.0)):
        feed_camera_sequence(node.port, 3, t0=200.0 + 10 * k, name=f'p{k}')
        node._control(t0 + dt, None)
    assert len(commands) == 8 and len(sent) == 3
