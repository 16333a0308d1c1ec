"""The task protocol: what the learner node needs from a body, and the registry of tasks.

A *task* is one body the node can drive (the pan camera, a navigating robot, a third party's
arm). The node, the demonstration set, the persistence, the diagnostics, the receding horizon
and the online w updates are task-independent; everything that knows what a state, an action,
a feature or a loss means for a body sits behind :class:`Task`.

Messages never reach a task: the node converts them with :mod:`msg_adapters` into plain
arrays first (a task must not import rclpy), and turns the task's :class:`PlanOutput` arrays
back into messages with the same adapters.

Vocabulary (the paper's):

* :class:`DemonstrationFrame` -- what one demonstrator message contributes: its stamp, the
  demonstrator's observed pose (``observation``) and the per-frame context it is paired with
  (the camera: the game state X_t; navigation: nothing).
* :class:`DemonstrationSequence` -- consecutive frames cut by begin/end markers or silence, plus
  the task's *setting* that held while they were recorded (navigation: terrain, goal and the
  learner's map; the camera has none). Arrays only, so the node can persist it task-independently.
* the *setting* -- latched inputs that define one task instance; changing it rebuilds the
  learner's model (:meth:`Task.update_setting`).

What a task adds to the node beyond its game, each declared here so that the online layer
needs no knowledge of a body:

* :attr:`Task.validated_settings` -- the settings it offers for validation
  (:class:`ValidatedSetting`: camera, the game-state window K, the forecast of X and the box
  bound C of the one-LP fit; navigation, the box bound);
* :meth:`Task.horizon_context` -- its context over the planning horizon from the recent
  per-frame context (camera: the forecast of X seen through the window; navigation: none),
  with what :meth:`Task.context_model` fitted on the demonstrations (camera: that forecast);
* :meth:`Task.body` -- its body state (camera: :class:`~aioc_ros.tasks.camera.tracker.CameraTracker`,
  the learner camera's state as of a stamp; navigation: none, its latest reported pose is its
  state).

Tasks are found by name (:func:`get_task`): the built-ins ``camera`` and ``navigation`` and any
third-party task registered in the ``aioc_ros.tasks`` entry-point group::

    entry_points={'aioc_ros.tasks': ['arm = my_package.arm:ArmTask']}

The entry point names a factory: ``factory(parameters: dict) -> Task``.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import (Any, Callable, Dict, Mapping, NamedTuple, Optional, Protocol, Sequence,
                    Tuple, runtime_checkable)

import numpy as np

from ..core import DecisionProcess, Demonstration, Features, StateLoss

ENTRY_POINT_GROUP = 'aioc_ros.tasks'
# Built-ins resolve without an installed distribution (a source checkout, colcon's build dir).
BUILTIN_TASKS = {
    'camera': 'aioc_ros.tasks.camera.task:CameraTask',
    'navigation': 'aioc_ros.tasks.navigation:NavigationTask',
}


class TaskInputError(ValueError):
    """Input a task refuses; ``reason`` is a short stable word the node counts rejections by
    (the same shape as :class:`msg_adapters.AdapterError`)."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason
        self.detail = detail


# -- what flows between the node and a task --------------------------------------------------

@dataclass(frozen=True)
class DemonstrationFrame:
    """One demonstrator message, validated by :meth:`Task.frame`.

    stamp       : header stamp of the message (s)
    observation : (D,) the demonstrator's pose in the task's units (camera: [pan_deg];
                  navigation: [x_m, y_m])
    context     : (C,) what the frame is paired with (camera: X_t (14,); navigation: (0,))
    """

    stamp: float
    observation: np.ndarray
    context: np.ndarray


@dataclass(frozen=True)
class DemonstrationSequence:
    """Consecutive frames of one demonstration and the setting they were recorded in.

    stamps (T,), observations (T, D), context (T, C); ``setting`` is the task's setting object
    (None for the camera). Build it with :meth:`from_frames`.
    """

    name: str
    stamps: np.ndarray
    observations: np.ndarray
    context: np.ndarray
    setting: Any = None
    rate_hz: float = 0.0

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    @classmethod
    def from_frames(cls, frames: Sequence[DemonstrationFrame], setting: Any = None,
                    name: str = '', rate_hz: Optional[float] = None) -> 'DemonstrationSequence':
        """Stack frames; ``rate_hz`` defaults to the one their stamps show."""
        frames = list(frames)
        if not frames:
            raise TaskInputError('empty_sequence', f'{name or "sequence"}: no frames')
        stamps = np.array([f.stamp for f in frames], dtype=float)
        obs = np.stack([np.atleast_1d(np.asarray(f.observation, float)) for f in frames])
        ctx = np.stack([np.atleast_1d(np.asarray(f.context, float)) for f in frames]) \
            if frames[0].context.size else np.zeros((len(frames), 0))
        if rate_hz is None:
            span = stamps[-1] - stamps[0]
            rate_hz = (len(frames) - 1) / span if len(frames) > 1 and span > 0 else 0.0
        return cls(name, stamps, obs, ctx, setting, float(rate_hz))


@dataclass(frozen=True)
class ValidatedSetting:
    """A setting a task offers for validation: the node fixes it through the parameter
    ``name`` or, with ``'auto'``, chooses it among ``candidates`` on its own demonstrations.

    name       : the node parameter that fixes it
    key        : its key in the learner's chosen settings (what the model file keeps)
    candidates : the default grid the parameter ``selection_<grid>`` can replace
    unselected : in force until the first selection (None: the grid's middle candidate)
    ordered    : candidates within validation noise of the best are tied, and the tie goes
                 to the smallest (the more regularised: a smaller box); unordered settings
                 go by the lowest loss
    """

    name: str
    key: str
    candidates: tuple
    unselected: Any = None
    ordered: bool = False

    def initial(self, candidates: Optional[Sequence[Any]] = None) -> Any:
        """What is in force before a choice, given the grid in use (default: the declared)."""
        if self.unselected is not None:
            return self.unselected
        grid = tuple(self.candidates if candidates is None else candidates)
        return grid[len(grid) // 2]


# The box |w_k| <= C of the one-LP fit: every task's w is fitted in one, so every task offers it.
LP_BOUND = ValidatedSetting('lp_bound', 'lp_bound', (1.0, 3.0, 10.0, 30.0), ordered=True)


class Game(NamedTuple):
    """The four inputs of :func:`aioc_ros.core.solve_game` besides w, in its argument order."""

    demonstrator: DecisionProcess
    learner: DecisionProcess
    loss: StateLoss
    features: Features


@dataclass(frozen=True)
class PlanOutput:
    """A plan as arrays the adapters turn into messages (path, waypoint, markers, commands).

    states            : (H,) the learner's mode rollout, ``states[0]`` = where it is now
    positions         : (H, D) those states in the task's units (camera: pan deg; navigation:
                        cell centres x, y in metres)
    expected_positions: (H, D) the same under the equilibrium marginals
    marginals         : (H, S) the learner's state marginals (navigation: expected occupancy)
    policy            : (H, S, A) the learner's equilibrium Markov policy
    extras            : task-specific arrays (camera: ``velocity_deg_s`` (H,); navigation:
                        ``yaw`` (H,), the heading of each path pose)
    """

    states: np.ndarray
    positions: np.ndarray
    expected_positions: np.ndarray
    marginals: np.ndarray
    policy: np.ndarray
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def next_waypoint(self) -> np.ndarray:
        """(D,) where the learner should be one step from now."""
        return self.positions[min(1, self.positions.shape[0] - 1)]


# -- the protocol ----------------------------------------------------------------------------

@runtime_checkable
class Body(Protocol):
    """A learner's body state, for a task whose state is more than its latest reported pose
    (the camera: :class:`~aioc_ros.tasks.camera.tracker.CameraTracker`, which follows the plan
    between readings). What :meth:`Task.body` returns when not None."""

    def observe(self, recv: float, observation: np.ndarray) -> None:
        """A reading of the learner's own pose (task units), received at ``recv``."""

    def reset(self, stamp: float, observation: np.ndarray) -> None:
        """A demonstration starts: the learner is placed at the demonstrator's ``observation``
        (Adv_SL)."""

    def current(self, stamp: float) -> int:
        """The learner's state as of ``stamp``."""

    def follow(self, plan: Any) -> None:
        """``plan`` (with ``stamp`` and ``state_at(t, step_rate)``) is now executed."""


@runtime_checkable
class Task(Protocol):
    """What the node needs from a task. A task object is immutable: new parameters (a slip, a
    speed limit) make a new one through the factory, which is how the learner model is rebuilt.
    """

    name: str
    feature_names: Tuple[str, ...]           # what w weighs; persisted with w
    parameters: Mapping[str, Any]            # the effective parameters, defaults filled in
    setting_inputs: Tuple[str, ...]          # names :meth:`update_setting` accepts
    validated_settings: Tuple[ValidatedSetting, ...]   # what validation may choose

    def demonstrator_process(self, setting: Any, initial: Any, horizon: int) -> DecisionProcess:
        """The adversary's process: the demonstrator's dynamics from ``initial`` (a state
        index or a distribution) over ``horizon`` time steps."""

    def learner_process(self, setting: Any, initial: Any, horizon: int) -> DecisionProcess:
        """The learner's own dynamics (its embodiment: slip, limits, obstacles)."""

    def features(self, setting: Any, context: np.ndarray, horizon: int) -> Features:
        """Features over demonstrator states for ``horizon`` steps, given the (T, C) context."""

    def loss(self) -> StateLoss:
        """The imitation loss between demonstrator and learner states."""

    def update_setting(self, setting: Any, name: str, value: Any) -> Any:
        """A new setting with one latched input replaced (validated; raises TaskInputError)."""

    def setting_arrays(self, setting: Any) -> Dict[str, np.ndarray]:
        """The setting as named plain arrays, so that the journal can persist sequences
        without knowing the task (``{}`` for no setting)."""

    def setting_from_arrays(self, arrays: Mapping[str, np.ndarray]) -> Any:
        """The inverse of :meth:`setting_arrays` (raises TaskInputError when invalid)."""

    def state(self, setting: Any, observation: np.ndarray) -> int:
        """The learner state of one observed pose (its own, or the demonstrator's at a start)."""

    def frame(self, stamp: float, observation: np.ndarray, context: Optional[np.ndarray],
              setting: Any) -> DemonstrationFrame:
        """One validated demonstration frame (raises TaskInputError, counted by reason)."""

    def demonstration(self, sequence: DemonstrationSequence) -> Demonstration:
        """The core demonstration (processes, loss, features, empirical counts) of a sequence."""

    def game(self, setting: Any, state: int, context: Optional[np.ndarray],
             horizon: int) -> Game:
        """The receding-horizon game from the learner's current ``state``; ``context`` is
        the context over the horizon :meth:`horizon_context` made (None for a task without;
        the camera: its forecast of X through the window)."""

    def plan_output(self, policy: np.ndarray, marginals: np.ndarray, state: int,
                    setting: Any) -> PlanOutput:
        """The plan's output arrays from the learner's equilibrium policy and marginals."""

    def context_model(self, sequences: Sequence[DemonstrationSequence],
                      settings: Mapping[str, Any], horizon: int) -> Dict[str, Any]:
        """What :meth:`horizon_context` needs fitted on the learning set under the settings
        in force (the camera: its forecast of X over ``horizon`` steps; ``{}``: nothing).
        The online learner refits it with every fit of w and puts both in force together."""

    def context_frames(self, model: Mapping[str, Any]) -> int:
        """How many recent frames of context :meth:`horizon_context` needs under ``model``
        (0: none)."""

    def horizon_context(self, setting: Any, history: Optional[np.ndarray], horizon: int,
                        model: Mapping[str, Any]) -> Optional[np.ndarray]:
        """The context a plan's features see over ``horizon`` steps, from ``history``, the
        recent per-frame context oldest first; ``model`` holds the validated settings in
        force and what was fitted with them (camera: ``game_state_window`` and ``forecast``).
        None: the task's :meth:`game` takes no context."""

    def body(self, previous: Any = None) -> Optional[Body]:
        """The learner's body state for this task (None: its latest reported pose is its
        state). ``previous``: the body of the task object this one replaces (new
        parameters), whose observations carry over."""


TaskFactory = Callable[[Mapping[str, Any]], Task]


# -- shared helpers --------------------------------------------------------------------------

class NoHorizonContext:
    """The context and body of a task whose game needs no context over the horizon and whose
    state is its latest reported pose (navigation, the gridworld): mixed into such a task."""

    def context_model(self, sequences: Sequence[DemonstrationSequence],
                      settings: Mapping[str, Any], horizon: int) -> Dict[str, Any]:
        return {}

    def context_frames(self, model: Mapping[str, Any]) -> int:
        return 0

    def horizon_context(self, setting: Any, history: Optional[np.ndarray], horizon: int,
                        model: Mapping[str, Any]) -> Optional[np.ndarray]:
        return None

    def body(self, previous: Any = None) -> Any:
        return None


def resolve_parameters(task: str, defaults: Mapping[str, Any],
                       parameters: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """Defaults overridden by ``parameters``; an unknown name is refused with the known ones
    (a typo must not silently leave a default in force)."""
    given = dict(parameters or {})
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise ValueError(f'{task} task: unknown parameters {unknown}; known: {sorted(defaults)}')
    return {**defaults, **given}


def mode_rollout(policy: np.ndarray, process: DecisionProcess, state: int) -> np.ndarray:
    """(H,) states of the policy's mode rollout from ``state``: at every step the most likely
    action of ``policy[t, s]`` and its most likely successor -- a feasible path of the
    learner's own dynamics, which is what a path or a set-point can show."""
    pi = np.asarray(policy)
    H = pi.shape[0]
    out = np.empty(H, dtype=np.intp)
    out[0] = s = int(state)
    for t in range(H - 1):
        a = int(np.argmax(pi[t, s]))
        succ = process.successors[t] if process.time_varying else process.successors
        prob = process.probabilities[t] if process.time_varying else process.probabilities
        s = int(succ[a, s, int(np.argmax(prob[a, s]))])
        out[t + 1] = s
    return out


# -- registry --------------------------------------------------------------------------------

def _load(spec: str) -> TaskFactory:
    module, _, attr = spec.partition(':')
    return getattr(importlib.import_module(module), attr)


def _entry_points() -> dict:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available_tasks() -> list:
    """Names :func:`get_task` resolves: the built-ins and the registered entry points."""
    return sorted(set(BUILTIN_TASKS) | set(_entry_points()))


def get_task(name: str) -> TaskFactory:
    """The factory of the task called ``name`` (``factory(parameters) -> Task``).

    Built-ins first (they must not be shadowed by a third party's entry point of the same
    name), then the ``aioc_ros.tasks`` entry points. An unknown name raises ValueError listing
    the available ones.
    """
    if name in BUILTIN_TASKS:
        return _load(BUILTIN_TASKS[name])
    eps = _entry_points()
    if name in eps:
        return eps[name].load()
    raise ValueError(f'task: unknown task {name!r}; available: {", ".join(available_tasks())}')


def make_task(name: str, parameters: Optional[Mapping[str, Any]] = None) -> Task:
    """``get_task(name)(parameters)``: the configured task."""
    return get_task(name)(dict(parameters or {}))
