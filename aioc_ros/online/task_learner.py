"""A task's Lagrange weights w, re-fitted by the one-LP fit after each new demonstration.

Every update runs :func:`aioc_ros.core.fit_lp` over the whole learning set (the newest
``max_demonstrations``) in the update process (never the node's), cold, as the camera
learner's update does (the demonstrations built for the last fit are reused), and bounded as
that one is: at most ``NODE_PRICE_LIMIT`` demonstrations priced per round over
``lp_max_iter`` rounds, and one pricing of every demonstration at the returned w (the
report's ``max_gap`` is its certified gap). The box bound is fixed by ``lp_bound`` or, with
``'auto'``, chosen by validation (:mod:`.task_selection`) on the schedule of
:mod:`.schedule`: on the prefixes 3, 6, 12, ... (``selection_from`` and its doublings), and on
everything when the stream goes quiet (:meth:`settle`). Until a choice, the bound is the middle
candidate of the grid (where the camera's selection starts too). The model after n
demonstrations is a function of them.
"""
from __future__ import annotations

import functools
import threading
import time
import uuid
from typing import Dict, List, Optional

import numpy as np

from ..tasks import DemonstrationSequence, Task
from .learner import UpdateReport
from .schedule import ScheduledLearning
from .task_config import TaskLearnerConfig
from .task_selection import offered_settings, task_select_job, task_with
from .update_process import NODE_PRICE_LIMIT, UpdateProcessClient, task_fit_job


class TaskLearner(ScheduledLearning, UpdateProcessClient):
    """w of one task, learned from a growing set of :class:`DemonstrationSequence`s."""

    def __init__(self, task: Task, config: TaskLearnerConfig, seed: int = 0):
        self.task = task
        self.config = config
        K = len(task.feature_names)
        self.weights = np.zeros(K)
        self.accumulator = np.zeros(K)      # the one-LP fit has none; kept for the model file
        self.updates = 0
        self.sequences: List[DemonstrationSequence] = []
        self.entry_ids: List[Optional[int]] = []
        self.settings: Dict = {}
        self.dropped = 0
        # The live fit is kept in the update process, named by this token and a key per
        # sequence; a new task object (new parameters) gets a new token: its games are
        # other games, and its fit starts cold.
        self._token = uuid.uuid4().hex
        self._keys: List[int] = []
        self._next_key = 0
        self._lock = threading.Lock()
        self._in_force: Optional[tuple] = None     # (key, task) of task_in_force
        self.context: dict = {}                    # task.context_model of the fit in force
        self._init_update_process()

    @property
    def feature_names(self) -> list:
        return list(self.task.feature_names)

    def current_weights(self) -> np.ndarray:
        with self._lock:
            return self.weights.copy()

    def current_model(self) -> tuple:
        """``(w, model)`` as one consistent pair for the planner: ``model`` the settings in
        force and what the task's context model fitted with them."""
        with self._lock:
            return self.weights.copy(), {**self.in_force(), **self.context}

    def in_force(self, settings: Optional[dict] = None) -> dict:
        """The bound in use: fixed, else chosen, else the grid's middle candidate; and the
        task's other offered settings: chosen, else their value before a choice (``settings``:
        of these, else the learner's)."""
        c = self.config
        st = self.settings if settings is None else settings
        C = c.fixed_bound()
        if C is None:
            C = st.get('lp_bound')
        if C is None:
            grid = c.bound_candidates()
            C = grid[len(grid) // 2]
        return {'lp_bound': float(C), **{v.key: st.get(v.key, v.initial())
                                         for v in self.offered()}}

    def offered(self) -> list:
        """The task's validated settings besides the box that its parameters leave open."""
        return offered_settings(self.task, self.config.task_parameters)

    def task_in_force(self, settings: Optional[dict] = None) -> Task:
        """The task with the offered settings in force (``settings``: of these, else the
        learner's), the one that fits and plans; the task itself when it offers none."""
        values, key = self._offered_values(settings)
        if not values:
            return self.task
        cached = self._in_force          # (read once: the control thread asks too)
        if cached is None or cached[0] != (id(self.task), key):
            cached = self._in_force = ((id(self.task), key), task_with(self.task, values))
        return cached[1]

    def _offered_values(self, settings: Optional[dict] = None) -> tuple:
        """The offered settings' values in force, by parameter name, and a key naming them."""
        st = self.settings if settings is None else settings
        values = {v.name: st.get(v.key, v.initial()) for v in self.offered()}
        return values, repr(sorted((k, repr(x)) for k, x in values.items()))

    def _restore(self, weights: np.ndarray, accumulator: np.ndarray, updates: int,
                 settings: dict) -> None:
        # (set_state's part for a task: new keys for the live fit, the context model refitted)
        self._keys = self._new_keys(len(self.sequences))
        context = self._context_model(settings)
        with self._lock:
            self.weights = np.asarray(weights, float).copy()
            self.accumulator = np.asarray(accumulator, float).copy()
            self.updates = updates
            self.settings = settings
            self.context = context

    def _context_model(self, settings: dict) -> dict:
        """The task's context model on the learning set under ``settings``."""
        return dict(self.task_in_force(settings).context_model(
            list(self.sequences), {**settings, **self.in_force(settings)},
            int(self.config.horizon)))

    def reconfigure(self, config: TaskLearnerConfig, task: Optional[Task] = None) -> None:
        """New parameters (and a new task object when its parameters changed: the next
        update re-fits with it; warm starts of another model are dropped)."""
        self.config = config
        if task is not None and task is not self.task:
            self.task = task
            self._token = uuid.uuid4().hex

    def add(self, seq: DemonstrationSequence, entry_id: Optional[int] = None) -> None:
        """One more demonstration; beyond ``max_demonstrations`` the oldest leave the learning
        set (they stay in the journal)."""
        self.sequences.append(seq)
        self.entry_ids.append(entry_id)
        self._keys.extend(self._new_keys(1))
        excess = len(self.sequences) - self.config.max_demonstrations
        if excess > 0:
            del self.sequences[:excess], self.entry_ids[:excess], self._keys[:excess]
            self.dropped += excess

    def _new_keys(self, n: int) -> List[int]:
        keys = list(range(self._next_key, self._next_key + n))
        self._next_key += n
        return keys

    # the schedule's hooks (schedule.py)
    def _selects(self) -> bool:
        return self.config.fixed_bound() is None or bool(self.offered())

    def _selection_from(self) -> int:
        return self.config.selection_from

    def _context(self) -> dict:
        context = self.config.selection_context()
        offered = self.offered()
        if offered:
            context['settings'] = {v.name: [repr(x) for x in v.candidates] for v in offered}
        return context

    def _choose(self, sequences: list) -> dict:
        c = self.config
        offered = self.offered()
        extra = (tuple(offered),) if offered else ()
        return self._in_process(task_select_job, self.task, sequences, c.bound_candidates(),
                                c.lp_max_iter, c.solve_tol, c.selection_growth,
                                c.selection_tie_se, *extra)

    def _fit(self, settings: dict, start: float, selection: Optional[dict]) -> UpdateReport:
        """The fit on every demonstration with ``settings``' bound (fixed, else chosen, else
        the grid's middle)."""
        c = self.config
        n = len(self.sequences)
        C = self.in_force(settings)['lp_bound']
        job = functools.partial(task_fit_job, resume=False, price_limit=NODE_PRICE_LIMIT,
                                details=True)
        task = self.task_in_force(settings)
        # (the live fit's demonstrations are the task's: another value of an offered setting
        # builds other ones)
        values, key = self._offered_values(settings)
        token = f'{self._token}:{key}' if values else self._token
        w, rounds, objective, gnorm, info = self._in_process(
            job, task, list(self.sequences), float(C), c.lp_max_iter, token,
            list(self._keys))
        settings = {**settings, 'fitted_on': self.received}
        context = self._context_model(settings)
        with self._lock:
            self.weights = np.asarray(w, float).copy()
            self.settings = settings
            self.context = context
            self.updates += 1
        return UpdateReport(rounds, n, n, objective, gnorm, info['gap'], rounds,
                            time.perf_counter() - start, selection)
