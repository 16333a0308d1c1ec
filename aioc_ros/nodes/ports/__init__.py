"""Per-task ports of the learner node: the topics, parameters and conversions of one task.

The learner node (:mod:`aioc_ros.nodes.learner`) is task-independent: lifecycle, threads,
diagnostics, weights, policy, persistence. A *port* is the glue between it and one task: it
declares the task's parameters, makes the facade of :mod:`aioc_ros.online`, creates the task's
subscriptions and publishers and turns a command into messages (with :mod:`msg_adapters`).
Ports hold no maths.

Built-in ports: ``camera`` and ``navigation``. A third-party task registered in the
``aioc_ros.tasks`` entry-point group gets the node through a port registered under the same
name in the ``aioc_ros.node_ports`` group (``factory(node) -> port``).
"""
from __future__ import annotations

import importlib
from importlib.metadata import entry_points

ENTRY_POINT_GROUP = 'aioc_ros.node_ports'
BUILTIN_PORTS = {
    'camera': 'aioc_ros.nodes.ports.camera:CameraPort',
    'navigation': 'aioc_ros.nodes.ports.navigation:NavigationPort',
}


def get_port(task: str):
    """The port factory of ``task``: built-ins first, then the ``aioc_ros.node_ports`` entry
    points. A task without a port raises ValueError naming what to register."""
    if task in BUILTIN_PORTS:
        module, _, attr = BUILTIN_PORTS[task].partition(':')
        return getattr(importlib.import_module(module), attr)
    eps = {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}
    if task in eps:
        return eps[task].load()
    from ...tasks import available_tasks
    known = sorted(set(BUILTIN_PORTS) | set(eps))
    hint = (f"; the task {task!r} is registered but has no node port: register one in the "
            f"{ENTRY_POINT_GROUP!r} entry-point group") if task in available_tasks() else ''
    raise ValueError(f'task: no learner-node port for {task!r}; ports: {", ".join(known)}{hint}')
