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
from aioc_ros.experiments.replay import dds_env, wait_for_log, wait_until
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
        self.diagnostics = []
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.diagnostics.append(
                (time.monotonic(), ma.diagnostics_to_dict(m).get(STATUS_NAME, {}))),
            QOS_OUTPUT)
        self.start()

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
        return [d for (tr, d) in list(self.diagnostics) if tr >= t]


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
        time.sleep(1.0)
        assert not client.diagnostics                   # nothing configured, nothing published
        assert client.transition(Transition.TRANSITION_CONFIGURE)
        assert client.state() == 'inactive'
        t = time.monotonic()
        assert wait_until(lambda: client.diagnostics_since(t), 20), log.read_text()
        assert client.diagnostics_since(t)[-1]['active'] == 'False'
        assert client.transition(Transition.TRANSITION_ACTIVATE)
        assert client.state() == 'active'
        t = time.monotonic()
        assert wait_until(lambda: any(d['active'] == 'True' for d in client.diagnostics_since(t)),
                          20)
        assert client.transition(Transition.TRANSITION_DEACTIVATE)
        assert client.state() == 'inactive'
        assert client.transition(Transition.TRANSITION_CLEANUP)
        assert client.state() == 'unconfigured'
        time.sleep(0.5)                                  # in flight before the cleanup
        t = time.monotonic()
        time.sleep(1.5)
        assert not client.diagnostics_since(t)          # entities destroyed
        assert not client.transition(Transition.TRANSITION_ACTIVATE)   # not from unconfigured
        assert client.transition(Transition.TRANSITION_CONFIGURE)       # configures again
        assert client.state() == 'inactive'
        assert client.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
        assert client.state() == 'finalized'
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0, log.read_text()
        assert 'Traceback' not in log.read_text()
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()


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
