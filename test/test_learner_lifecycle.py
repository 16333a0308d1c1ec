"""The learner node's lifecycle: transitions through the standard lifecycle services, and what
each state does (inactive: demonstrations journaled, no commands, no updates).

Process tests run ``python -m aioc_ros.nodes.learner`` over DDS on localhost (domains 55-58).
"""
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

import msg_adapters as ma
from aioc_ros.experiments.dds import cleanup, dds_env, wait_for_log, wait_until
from aioc_ros.nodes.background import BackgroundNode
from aioc_ros.nodes.learner import QOS_OUTPUT, STATUS_NAME

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.ros


class _Client(BackgroundNode):
    """Lifecycle service client and /diagnostics listener."""

    def __init__(self, domain):
        super().__init__('lifecycle_client', domain)
        self.get_state = self.node.create_client(GetState, '/learner/get_state')
        self.change_state = self.node.create_client(ChangeState, '/learner/change_state')
        self.diagnostics = []           # (receive time, header stamp, the learner's values)
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.diagnostics.append(
                (time.monotonic(), m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                 ma.diagnostics_to_dict(m).get(STATUS_NAME, {}))),
            QOS_OUTPUT)
        self.start()

    def publishers(self, topic: str) -> int:
        """Publishers of ``topic`` in the ROS graph as this process has discovered it."""
        return self.node.count_publishers(topic)

    def _call(self, client, request, timeout=30.0):
        assert client.wait_for_service(timeout_sec=timeout), client.srv_name
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            time.sleep(0.02)
        assert future.done(), f'{client.srv_name}: no answer in {timeout} s'
        return future.result()

    def state(self) -> str:
        return self._call(self.get_state, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        req = ChangeState.Request()
        req.transition.id = transition_id
        return self._call(self.change_state, req).success

    def diagnostics_since(self, t: float) -> list:
        return [d for (tr, _, d) in list(self.diagnostics) if tr >= t]

    def stamped_between(self, t0: float, t1: float) -> list:
        """Diagnostics stamped (the learner's clock, wall time here) within [t0, t1]."""
        return [d for (_, ts, d) in list(self.diagnostics) if t0 <= ts <= t1]


def test_transitions_through_the_lifecycle_services(tmp_path):
    domain = 55
    log = tmp_path / 'learner.log'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'aioc_ros.nodes.learner', '--ros-args', '-p', 'autostart:=false',
         '-p', 'diagnostics_period:=0.2'],
        env=dds_env(domain), stdout=open(log, 'w'), stderr=subprocess.STDOUT, cwd=str(ROOT))
    client = None
    try:
        assert wait_for_log(log, 'learner waiting', 60), log.read_text()
        client = _Client(domain)
        assert client.state() == 'unconfigured'
        # Unconfigured, it publishes no diagnostics: once this process has discovered the
        # learner's lifecycle publisher, it sees no /diagnostics publisher and no message.
        assert wait_until(lambda: client.publishers('/learner/transition_event') == 1, 30)
        assert client.publishers('/diagnostics') == 0
        configure_sent = time.time()
        assert client.transition(Transition.TRANSITION_CONFIGURE)
        assert client.state() == 'inactive'
        t = time.monotonic()
        assert wait_until(lambda: client.diagnostics_since(t), 20), log.read_text()
        assert client.publishers('/diagnostics') == 1
        assert client.diagnostics_since(t)[-1]['active'] == 'False'
        assert not client.stamped_between(0.0, configure_sent)   # none from before configure
        assert client.transition(Transition.TRANSITION_ACTIVATE)
        assert client.state() == 'active'
        t = time.monotonic()
        assert wait_until(lambda: any(d['active'] == 'True' for d in client.diagnostics_since(t)),
                          20)
        assert client.transition(Transition.TRANSITION_DEACTIVATE)
        assert client.state() == 'inactive'
        assert client.transition(Transition.TRANSITION_CLEANUP)
        cleaned_up = time.time()
        assert client.state() == 'unconfigured'
        # Entities destroyed: the /diagnostics publisher leaves the graph.
        assert wait_until(lambda: client.publishers('/diagnostics') == 0, 30)
        assert not client.transition(Transition.TRANSITION_ACTIVATE)   # not from unconfigured
        assert client.state() == 'unconfigured'                         # ... and still up
        configure_sent = time.time()
        assert client.transition(Transition.TRANSITION_CONFIGURE)       # configures again
        assert client.state() == 'inactive'
        assert wait_until(lambda: client.stamped_between(configure_sent, float('inf')), 20)
        # Nothing was published between the cleanup and the new configure.
        assert not client.stamped_between(cleaned_up, configure_sent)
        assert client.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
        assert client.state() == 'finalized'
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0, log.read_text()
        assert 'Traceback' not in log.read_text()
    finally:
        cleanup(proc, client)


DOMAIN = 56               # the in-process tests' context (conftest)


def test_inactive_journals_demonstrations_without_commands_or_updates(learner_node,
                                                                     feed_camera_sequence,
                                                                     tmp_path):
    state = tmp_path / 'learner.npz'
    node = learner_node(autostart=False, state_file=str(state), min_frames=20,
                        selection_from=100)
    assert node.online is None                        # unconfigured: nothing made yet
    assert node.trigger_configure() == rclpy.lifecycle.TransitionCallbackReturn.SUCCESS
    assert not node.active
    feed_camera_sequence(node.port)
    time.sleep(0.4)                                   # past marker_grace_s
    node._on_control()                                # closes the sequence, no tick
    node.input_arrived()
    assert node._tick is None
    assert node.online.status()['journal_entries'] == 1     # journaled while inactive
    time.sleep(1.0)
    assert node.online.learner.updates == 0                 # ... but not learned
    node.trigger_activate()
    assert node.active
    assert wait_until(lambda: node.online.learner.updates == 1, 120)
    node.input_arrived()
    assert node._tick is not None                     # control ticks again
    node.trigger_deactivate()
    node.trigger_cleanup()
    assert node.online is None
    assert node.trigger_configure() == rclpy.lifecycle.TransitionCallbackReturn.SUCCESS
    assert len(node.online.learner.sequences) == 1    # reloaded from the journal


def test_a_configure_that_fails_leaves_the_node_unconfigured(learner_node):
    node = learner_node(autostart=False, pan_min=10, pan_max=5)
    assert node.trigger_configure() == rclpy.lifecycle.TransitionCallbackReturn.FAILURE
    assert node.online is None
    assert 'pan_min' in str(node._configure_error)
    with pytest.raises(ValueError, match='pan_min'):
        learner_node(pan_min=10, pan_max=5)


def _change_state_handler(node):
    """The callback of the node's lifecycle change_state service (what the executor calls)."""
    (service,) = [s for s in node.services if s.srv_type is ChangeState]
    return service.callback


def _request(transition_id: int) -> ChangeState.Request:
    req = ChangeState.Request()
    req.transition.id = transition_id
    return req


def test_a_transition_the_state_does_not_have_is_answered_failure(learner_node):
    """rclpy 7.1's change_state handler raises (RCLError out of the executor: the node would
    die) for a transition id the current state does not have; the node answers failure and
    stays where it is, and a valid transition through the same handler still works."""
    node = learner_node(autostart=False)
    handle = _change_state_handler(node)
    for transition in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE,
                       Transition.TRANSITION_CLEANUP, 200):
        assert not handle(_request(transition), ChangeState.Response()).success
    assert node.online is None                                  # still unconfigured
    assert handle(_request(Transition.TRANSITION_CONFIGURE), ChangeState.Response()).success
    assert node.online is not None and not node.active
    assert not handle(_request(Transition.TRANSITION_CONFIGURE), ChangeState.Response()).success
    assert handle(_request(Transition.TRANSITION_ACTIVATE), ChangeState.Response()).success
    assert node.active


def test_rclpys_own_change_state_handler_raises_for_an_unavailable_transition(context):
    """The rclpy behaviour the guard above answers (rclpy 7.1.6, ROS 2 Jazzy): on a plain
    LifecycleNode the handler raises. When rclpy answers failure itself, this test fails and
    the guard (LearnerNode._refuse_unavailable_transitions) is no longer needed."""
    from rclpy.lifecycle import LifecycleNode
    node = LifecycleNode('plain_lifecycle', context=context)
    try:
        handle = _change_state_handler(node)
        with pytest.raises(RuntimeError, match='[Tt]ransition'):
            handle(_request(Transition.TRANSITION_ACTIVATE), ChangeState.Response())
        assert handle(_request(Transition.TRANSITION_CONFIGURE), ChangeState.Response()).success
    finally:
        node.destroy_node()
