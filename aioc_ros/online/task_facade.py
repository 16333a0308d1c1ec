"""OnlineTaskAIOC: the learner node's maths for any task behind the protocol of
aioc_ros/tasks/base.py (navigation, a third party's), with the node-facing shape of the
camera's OnlineAIOC.

Inputs, each returning False when dropped (the reason is counted in ``rejections``):
``on_setting`` (latched task inputs; a change closes the open sequence), ``on_frame``
(demonstrator poses), ``on_marker`` (begin/end), ``on_learner_pose`` (where the learner is;
before any, the latest demonstration frame's pose stands in). Learning and persistence are
:class:`~aioc_ros.online.persistence.JournaledLearning`'s (the camera's guarantees);
:meth:`control` plans from the learner's state with the current w.

What the task declares beyond its game is used as declared: the plan's context over the
horizon is ``task.horizon_context`` of the recent frames' context (the newest
``task.context_frames`` of them, whatever sequence they came in), and a task with a body
(``task.body()`` not None) has its state from the body, which sees the learner's poses and
follows each plan.
"""
from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from ..tasks import DemonstrationSequence, PlanOutput, Task, TaskInputError
from .persistence import JournaledLearning, selection_status
from .rejections import Rejections
from .task_config import TaskLearnerConfig
from .task_demonstrations import TaskDemonstrationSet
from .task_learner import TaskLearner
from .planner import Plan, RecedingHorizonPlanner


@dataclass(frozen=True)
class TaskCommand:
    """What the control timer publishes: the plan (path, next waypoint, occupancy, policy)."""

    stamp: float               # the input it answers (the learner pose's receive time, or the
    #                            demonstration frame's stamp)
    plan: PlanOutput
    setting: Any               # the setting it was planned in
    fresh: bool                # False when the solver failed and the last good plan is reused
    solve_time: float
    gap: float
    iterations: int


class OnlineTaskAIOC(JournaledLearning):
    """Demonstration set + learner + planner + persistence for one task, thread-safe."""

    def __init__(self, task: Optional[Task], config: TaskLearnerConfig, state_file: str = '',
                 seed: int = 0):
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.task = config.make_task() if task is None else task
        self.model_task = self.task.name
        self.config = config
        self.rejections = Rejections()
        self._lock = threading.RLock()
        self.demonstrations = TaskDemonstrationSet(self.task, config, self.rejections)
        self.learner = TaskLearner(self.task, config, seed)
        self.planner = RecedingHorizonPlanner(self.task, config.horizon, config.plan_tol)
        self._pose: Optional[tuple] = None      # (observation, recv) of the learner's pose
        self.body = self.task.body()
        # The accepted frames' context, newest last (what horizon_context sees).
        self._contexts: deque = deque(maxlen=max(1, int(config.max_frames)))
        self._init_persistence(state_file, self.task)
        self.last_plan: Optional[Plan] = None
        self._last_key: Optional[tuple] = None
        self.solver_failures = 0
        self.plans = 0
        self.plans_reused = 0          # same setting, state and w as the last plan: not re-solved
        self._solve_times: deque = deque(maxlen=600)
        self._latencies: deque = deque(maxlen=600)
        if self.store is not None:
            self._load()

    # configuration
    def reconfigure(self, config: TaskLearnerConfig) -> None:
        """New parameters. New task parameters make a new task object (the learner model is
        rebuilt); the settings held are carried over through their arrays, and dropped when
        the new task refuses them. The task itself cannot change: its journal is its own."""
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        if config.task != self.config.task:
            raise ValueError(f'task: cannot change from {self.config.task!r} to '
                             f'{config.task!r} while running (the journal is the task\'s)')
        with self._lock:
            task = self.task
            if config.task_parameters != self.config.task_parameters:
                task = config.make_task()
            if task is not self.task:
                old = self.task
                self.demonstrations.setting = _carry(old, task, self.demonstrations.setting)
                self.learner.sequences = [
                    DemonstrationSequence(s.name, s.stamps, s.observations, s.context,
                                          _carry(old, task, s.setting), s.rate_hz)
                    for s in self.learner.sequences]
                self.demonstrations.task = task
                self.task = task
                self.body = task.body(self.body)
                if self.journal is not None:
                    self.journal.task = task
            self.config = config
            self.demonstrations.config = config
            self.learner.reconfigure(config, task)
            self.planner = RecedingHorizonPlanner(task, config.horizon, config.plan_tol)
            self._last_key = None

    # inputs (each returns False when the input was dropped; reasons are counted)
    def on_setting(self, name: str, value: Any, recv: float,
                   stamp: Optional[float] = None) -> bool:
        """A latched input; ``stamp``: its header stamp (None or 0: unstamped), which decides
        the frames it holds for (:class:`~aioc_ros.online.task_demonstrations.TaskDemonstrationSet`)."""
        with self._lock:
            return self.demonstrations.add_setting(name, value, recv, stamp)

    def on_frame(self, stamp: float, observation: np.ndarray, recv: float,
                 context: Optional[np.ndarray] = None, arrival: Optional[float] = None) -> bool:
        """One demonstrator frame; ``context``: what the task pairs it with (navigation: none;
        a task whose frames need context gets it here); ``arrival``: its receipt by the
        middleware (the order markers are placed in)."""
        with self._lock:
            ok = self.demonstrations.add_frame(stamp, observation, recv, context,
                                               arrival) is not None
            if ok and context is not None:
                self._contexts.append(np.asarray(context, dtype=float))
            return ok

    def on_marker(self, text: str, recv: float, arrival: Optional[float] = None) -> bool:
        """A begin/end marker handed over at ``recv``; ``arrival``: its receipt by the
        middleware, which places it among the frames that carry theirs (None: placed now)."""
        with self._lock:
            return self.demonstrations.add_marker(text, recv, arrival)

    def on_learner_pose(self, observation: np.ndarray, recv: float) -> bool:
        """The learner's own pose (task units). Checked against the current setting when
        there is one (on the map, finite); kept as a pose, so a later map places it anew."""
        try:
            obs = np.atleast_1d(np.asarray(observation, dtype=float))
        except (TypeError, ValueError):
            self.rejections.add('learner_pose', 'bad_value')
            return False
        if not np.all(np.isfinite(obs)):
            self.rejections.add('learner_pose', 'non_finite')
            return False
        with self._lock:
            setting = self.demonstrations.setting
            if setting is not None:
                try:
                    self.task.state(setting, obs)
                except TaskInputError as e:
                    self.rejections.add('learner_pose', e.reason)
                    return False
            self._pose = (obs.copy(), float(recv))
            if self.body is not None:
                self.body.observe(float(recv), obs.copy())
        return True

    # control (timer)
    def control(self, now: float) -> Optional[TaskCommand]:
        """The plan from where the learner is, or None without a fresh state or a complete
        setting. ``now`` is on the clock of the inputs' ``recv``. Solved outside the lock."""
        c = self.config
        w, model = self.learner.current_model()
        with self._lock:
            # (with the settings validation chose for it: the task that was fitted)
            task = self.learner.task_in_force()
            setting = self.demonstrations.setting
            if self._pose is not None:
                obs, recv = self._pose
                stamp = recv
            elif self.demonstrations.latest_frame is not None:
                stamp, recv, obs = self.demonstrations.latest_frame
            else:
                return None
            if now - recv > c.stale_s:
                return None
            try:
                state = (self.task.state(setting, obs) if self.body is None
                         else self.body.current(stamp))
            except (TaskInputError, AttributeError, TypeError):   # no setting to place it in
                return None
            need = task.context_frames(model)
            history = np.stack(list(self._contexts)[-need:]) if need and self._contexts \
                else None
            try:
                context = task.horizon_context(setting, history, c.horizon, model)
            except TaskInputError:
                return None
            key = (self.demonstrations.setting_changes, id(task), int(state), w.tobytes(),
                   None if context is None else np.asarray(context).tobytes())
            if self.planner.task is not task:
                self.planner = RecedingHorizonPlanner(task, c.horizon, c.plan_tol)
            planner, last = self.planner, self.last_plan
            if key == self._last_key and last is not None:
                self.plans_reused += 1
                return TaskCommand(stamp, last.output, setting, True, last.solve_time,
                                   last.gap, last.iterations)
        try:
            plan = planner.plan(setting, state, w, context, stamp)
        except TaskInputError:       # the setting is incomplete (no goal yet): nothing to plan
            return None
        except Exception:            # keep the last good plan of this setting; counted
            self.solver_failures += 1
            if last is None or self._last_key is None or self._last_key[:2] != key[:2]:
                return None
            return TaskCommand(stamp, last.output, setting, False, last.solve_time, last.gap,
                               last.iterations)
        with self._lock:
            self.last_plan, self._last_key = plan, key
            if self.body is not None:
                self.body.follow(plan)
            self.plans += 1
            self._solve_times.append(plan.solve_time)
        return TaskCommand(stamp, plan.output, setting, True, plan.solve_time, plan.gap,
                           plan.iterations)

    def status(self) -> dict:
        """Figures for /diagnostics (OnlineAIOC's keys where they mean the same)."""
        with self._lock:
            c = self.config
            sel = self.learner.settings
            v = sel.get('validation')
            out = {
                'task': self.task.name,
                **self._planning_status(),
                'plans_reused': self.plans_reused,
                'setting_inputs': ', '.join(sorted(self.demonstrations.setting_received)),
                'setting_changes': self.demonstrations.setting_changes,
                **self._learning_status(),
                'settings/lp_bound': self.learner.in_force()['lp_bound'],
                'settings/lp_bound/source': 'fixed' if c.fixed_bound() is not None
                else ('chosen' if 'lp_bound' in sel else 'not yet chosen'),
                **self._offered_status(),
                'selection/demonstrations': int(sel.get('selected_at', 0)),
                **self._input_status(),
            }
            if v:
                out.update(selection_status(v, f'forward: fit on {v["n_train"]}, '
                                               f'{v["n_validation"]} scored'))
            return out

    def _offered_status(self) -> dict:
        """The task's validated settings besides the box: in force, and fixed or chosen."""
        out = {}
        force = self.learner.in_force()
        for v in getattr(self.task, 'validated_settings', ()):
            if v.name == 'lp_bound':
                continue
            if v.name in self.config.task_parameters:
                out[f'settings/{v.key}'] = self.config.task_parameters[v.name]
                out[f'settings/{v.key}/source'] = 'fixed'
            else:
                out[f'settings/{v.key}'] = force[v.key]
                out[f'settings/{v.key}/source'] = ('chosen' if v.key in self.learner.settings
                                                   else 'not yet chosen')
        return out


def _carry(old: Task, new: Task, setting: Any) -> Any:
    """A setting of ``old`` as the same inputs give it under ``new`` (None when refused)."""
    if setting is None:
        return None
    try:
        return new.setting_from_arrays(old.setting_arrays(setting))
    except (TaskInputError, ValueError, KeyError):
        return None
