"""A node spun on a daemon thread in its own context, and the environment of local DDS runs.

Used by the commands and tests that talk to the learner and the player over DDS from a
process of their own (the replay job, the learner benchmark, the end-to-end tests): create
entities on ``.node``, call :meth:`BackgroundNode.start`, and :meth:`BackgroundNode.close` at
the end.
"""
from __future__ import annotations

import os
import threading
from typing import Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

# Localhost-only discovery (a LOCALHOST participant and a SUBNET one discover each other but
# exchange no data), over loopback UDP only: on a shared machine, shared-memory segments left
# in /dev/shm by killed Fast DDS processes made delivery between new processes fail silently
# (participants discovered, no data); UDP over loopback does not depend on them.
LOCAL_DDS = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def local_dds_env(domain_id: int, base: Optional[dict] = None) -> dict:
    """Environment of a process in its own localhost-only DDS domain."""
    env = dict(os.environ if base is None else base)
    env.update(LOCAL_DDS)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.pop('ROS_LOCALHOST_ONLY', None)         # deprecated in Jazzy, warns
    return env


class BackgroundNode:
    """An rclpy node in a private context, spun by a single-threaded executor on a thread.

    Single-threaded: rclpy's multi-threaded executor costs more per message than these
    callbacks and lost frames at 1 kHz.
    """

    def __init__(self, name: str, domain_id: int):
        # Read by the RMW when the context starts, so it must be in this process's environment.
        for key, value in local_dds_env(domain_id).items():
            if key.startswith(('ROS_', 'FASTDDS_')):
                os.environ[key] = value
        os.environ.pop('ROS_LOCALHOST_ONLY', None)
        self.context = Context()
        # args=[]: without it rcl parses this process's own argv (a benchmark's
        # ``-p name:=value`` made it warn about remap rules meant for the learner node).
        rclpy.init(args=[], context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)
        self._lock = threading.Lock()       # callbacks run on the spin thread
        self._learner_status: dict = {}

    def watch_learner_diagnostics(self) -> None:
        """Keep the learner's latest status from ``/diagnostics`` (read with :meth:`diag`)."""
        from diagnostic_msgs.msg import DiagnosticArray
        import msg_adapters as ma
        from .learner import STATUS_NAME
        from .qos import QOS_OUTPUT

        def on_diagnostics(msg) -> None:
            values = ma.diagnostics_to_dict(msg).get(STATUS_NAME)
            if values is not None:          # another node's status
                with self._lock:
                    self._learner_status = values
        self.node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, QOS_OUTPUT)

    def diag(self) -> dict:
        """A copy of the learner's latest status values (empty before the first)."""
        with self._lock:
            return dict(self._learner_status)

    def forget_diag(self) -> None:
        """Forget the status seen so far (:meth:`diag` is empty until the next one)."""
        with self._lock:
            self._learner_status = {}

    def start(self) -> 'BackgroundNode':
        self._thread.start()
        return self

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:       # noqa: BLE001 - the context was shut down under spin(): done
            pass

    def close(self) -> None:
        rclpy.try_shutdown(context=self.context)     # ends spin() in the thread
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)      # before interpreter exit tears rclpy down
        self.node.destroy_node()
