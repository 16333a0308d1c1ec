"""Subscribers of an in-process test, in the test's own rclpy context (conftest ``context``),
spun here until what the test waits for has arrived: what a node under test really publishes.

    def test_x(learner_node, listener):
        node = learner_node(...)
        plans = listener.subscribe(Path, '/learner/plan', QOS_OUTPUT)
        assert listener.matched(node.port.plan_pub)
        ...publish...
        assert listener.spin_until(lambda: plans)
"""
import time

import pytest


class Listener:
    def __init__(self, context):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.node = rclpy.create_node('test_listener', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def subscribe(self, msg_type, topic: str, qos) -> list:
        """The list the messages of ``topic`` are appended to, as they are taken."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def spin_until(self, predicate, timeout: float = 30.0) -> bool:
        end = time.monotonic() + timeout
        while not predicate() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def matched(self, *publishers, timeout: float = 30.0) -> bool:
        """Each publisher has discovered a subscriber (so a volatile message is not lost)."""
        return self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers),
                               timeout)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


@pytest.fixture
def listener(context):
    made = Listener(context)
    yield made
    made.close()
