"""Shared fixtures: small random decision processes and full policy enumeration."""
import itertools

import numpy as np
import pytest

from aioc_ros.core import DecisionProcess


def random_process(rng, S, A, T, K=2, initial=None, mask=None):
    succ = rng.integers(0, S, (A, S, K))
    prob = rng.random((A, S, K))
    prob /= prob.sum(axis=-1, keepdims=True)
    if initial is None:
        initial = rng.dirichlet(np.ones(S))
    return DecisionProcess.from_successors(succ, prob, initial, T, mask=mask)


def all_policies(S, A, T, mask=None):
    """Every deterministic time-varying policy (T, S), respecting a mask."""
    choices = [[a for a in range(A) if mask is None or mask[s, a]] for s in range(S)] * T
    for flat in itertools.product(*choices):
        yield np.array(flat).reshape(T, S)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# -- the learner node in-process (ROS imported only by the tests that use these) -------------

@pytest.fixture
def context(request):
    """An rclpy context of the test's own, in its module's ``DOMAIN`` (node tests use 50-69 and 71-79,
    one domain per module, so that process tests of different modules cannot cross-talk)."""
    import rclpy
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=request.module.DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def learner_node(context):
    """``learner_node(name=value, ...)``: an in-process learner node with those parameters (its
    callbacks are called directly; nothing spins). Every node made is destroyed when the test
    ends, also when it fails; a test may destroy one earlier (destroying twice is harmless)."""
    from rclpy.parameter import Parameter
    from aioc_ros.nodes.learner import LearnerNode
    made = []

    def make(**parameters):
        node = LearnerNode(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in parameters.items()])
        made.append(node)
        return node
    yield make
    for node in made:
        node.destroy_node()


@pytest.fixture
def feed_camera_sequence():
    """``feed(port, n=40, t0=100.0, pan=..., name='s1')``: one marked camera demonstration of
    ``n`` frames at 60 Hz through a learner's port callbacks."""
    import math
    from std_msgs.msg import String
    import msg_adapters as ma

    def feed(port, n=40, t0=100.0, pan=lambda k: 5 * math.sin(k / 20), name='s1'):
        port.on_marker(String(data=f'begin {name}'))
        for k in range(n):
            port.on_game_state(ma.game_state_to_msg(np.full(14, 0.2 + 0.01 * (k % 10))))
            port.on_operator(ma.joint_state_from_pan(pan(k), 0.0, t0 + k / 60))
        port.on_marker(String(data=f'end {name}'))
    return feed
