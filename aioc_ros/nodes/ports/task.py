"""The parameters and facade of a port around :class:`aioc_ros.online.OnlineTaskAIOC`.

Every task but the camera runs on the task-generic facade; what a port of such a task shares
is here: node parameters from :class:`aioc_ros.online.TaskLearnerConfig` (the learner's, under
their own names) and from the task's own defaults, under the task's prefix (``navigation.p_learner``).
A subclass adds the topics (see :mod:`.navigation`).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Dict, Optional

from aioc_ros.tasks import make_task

# Descriptions and ranges of the generic learner's parameters: name: (description, range).
# A field of TaskLearnerConfig not listed here is still declared (description: its name).
DESCRIPTIONS = {
    'control_rate': ('Hz of the control timer: plans and waypoints', (0.1, 100.0)),
    'horizon': ("steps planned ahead by each receding-horizon solve; 0 = the task's own",
                (0, 10000)),
    'plan_tol': ('relative certified gap of each plan', (1e-9, 1.0)),
    'stale_s': ('no plan from a learner pose older than this (s)', (0.01, 3600.0)),
    'gap_s': ('silence (s) that ends a demonstrated sequence', (0.02, 60.0)),
    'marker_grace_s': ("frames still accepted after an 'end' marker (s)", (0.0, 10.0)),
    'min_frames': ('shorter sequences are not used as demonstrations', (2, 100000)),
    'max_frames': ('a longer sequence is cut into parts of this many frames', (2, 10000000)),
    'max_sequence_s': ('a sequence whose stamps span longer (s) is cut into parts too (0 = no '
                       'limit)', (0.0, 1e7)),
    'max_demonstrations': ('the demonstration set keeps the newest this many', (1, 100000)),
    'min_stamp_interval': ('header stamps closer than this (s) are a burst and rejected',
                           (0.0, 1.0)),
    'join_wait_s': ('frames are cut this long (s) after they arrive: a setting (map, goal) '
                    'arriving late still reaches the frames its stamp covers', (0.001, 30.0)),
    'learn': ('update w from new demonstrations', None),
    'lp_bound': ("box bound |w_k| <= C of the one-LP fit, or 'auto': chosen among "
                 "selection_bounds by validation", 'auto'),
    'lp_max_iter': ('pricing rounds of the one-LP fit', (1, 10000)),
    'solve_tol': ('relative certified gap of the equilibria that score validation candidates',
                  (1e-9, 1.0)),
    'selection_bounds': ("candidates of lp_bound: 'auto' (write them as floats)", None),
    'selection_from': ('first selection of lp_bound at this many demonstrations, then at '
                       'twice the count of the last', (2, 100000)),
}
_NOT_PARAMETERS = ('task', 'task_parameters')


def _config_class():
    from aioc_ros.online import TaskLearnerConfig
    return TaskLearnerConfig


class TaskPort:
    """Parameters, configuration and facade of a task on the generic facade; topics in
    subclasses (``create_entities``, ``publish_command``)."""

    config_name = ''            # config/<name> loaded before the command line
    hardware_id = ''
    received_keys: tuple = ()

    def __init__(self, node):
        self.node = node
        self.task_name = node.get_parameter('task').value
        self.prefix = f'{self.task_name}.'
        defaults = {f.name: (f.default if f.default is not dataclasses.MISSING
                             else f.default_factory())
                    for f in dataclasses.fields(_config_class()) if f.name not in _NOT_PARAMETERS}
        self.learner_parameters = list(defaults)
        for name, default in defaults.items():
            description, bounds = DESCRIPTIONS.get(name, (name, None))
            node.declare_described(name, default, description, bounds, False)
        # The task's parameters with their defaults as the task fills them in.
        self.task_parameters = dict(make_task(self.task_name, {}).parameters)
        for name, default in self.task_parameters.items():
            node.declare_described(self.prefix + name, default,
                                   f'{self.task_name} task parameter {name} (rebuilds the '
                                   f'learner model when changed)', None, name == 'size')

    def config(self, overrides: Optional[dict] = None) -> Any:
        o = overrides or {}
        get = lambda n: o[n] if n in o else self.node.get_parameter(n).value   # noqa: E731
        values: Dict[str, Any] = {n: get(n) for n in self.learner_parameters}
        values['task'] = self.task_name
        values['task_parameters'] = {k: get(self.prefix + k) for k in self.task_parameters}
        if 'selection_bounds' in values:
            values['selection_bounds'] = tuple(values['selection_bounds'])
        return _config_class().from_dict(values)

    def check_parameters(self, changes: dict) -> Optional[str]:
        """The reason a change is refused, or None (the task itself checks its parameters)."""
        try:
            config = self.config(changes)
            reason = config.validate()
            if reason:
                return reason
            if any(k.startswith(self.prefix) for k in changes):
                config.make_task()
        except (TypeError, ValueError) as e:
            return str(e)
        return None

    def make_online(self, state_file: str):
        from aioc_ros.online import OnlineTaskAIOC
        config = self.config()
        reason = config.validate()
        if reason:
            raise ValueError(f'learner parameters: {reason}')
        return OnlineTaskAIOC(config.make_task(), config, state_file=state_file)

    def reconfigure(self, names: set) -> None:
        self.node.online.reconfigure(self.config())

    def selection_message(self, sel: dict) -> str:
        return f'settings chosen: {sel}'
