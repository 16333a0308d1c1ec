"""Tasks: the bodies the learner drives (gridworld, camera, navigation) and their protocol."""
# The protocol and the registry: ``get_task('navigation')(parameters)`` (see tasks/base.py).
from .base import (DemonstrationFrame, DemonstrationSequence, Game, PlanOutput, Task,
                   TaskInputError, available_tasks, get_task, make_task)

__all__ = ['DemonstrationFrame', 'DemonstrationSequence', 'Game', 'PlanOutput', 'Task',
           'TaskInputError', 'available_tasks', 'get_task', 'make_task']
