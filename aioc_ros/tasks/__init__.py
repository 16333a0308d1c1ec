"""Tasks: the bodies the learner drives (gridworld, camera, navigation) and their protocol."""
# The protocol and the registry: ``get_task('navigation')(parameters)`` (see tasks/base.py).
from .base import (LP_BOUND, Body, DemonstrationFrame, DemonstrationSequence, Game, NoHorizonContext,
                   PlanOutput, Task, TaskInputError, ValidatedSetting, available_tasks,
                   get_task, make_task)

__all__ = ['LP_BOUND', 'Body', 'DemonstrationFrame', 'DemonstrationSequence', 'Game',
           'NoHorizonContext', 'PlanOutput', 'Task', 'TaskInputError', 'ValidatedSetting',
           'available_tasks', 'get_task', 'make_task']
