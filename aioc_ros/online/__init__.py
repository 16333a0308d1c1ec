"""The learner node's mathematics as plain Python (no rclpy): docs/CONVENTIONS.md, layer online.

One module each: ``config`` (LearnerConfig), ``rejections``, ``demonstrations``, ``learner``,
``update_process``, ``selection`` (settings by validation),
``ticks`` (when an input starts a control tick),
``planner``, ``journal``, ``store``, and ``facade`` (OnlineAIOC).

What the node does, in the paper's terms (section 5.2 and Algorithm 2):

* :class:`DemonstrationSet` -- collects the human operator's frames (game state X_t, pan
  theta_t) into demonstrated sequences, cut at ``begin``/``end`` markers or after a silence of
  ``gap_s``; validates every input and counts rejections per reason.
* :class:`OnlineLearner` -- online Algorithm 2: after each new demonstration, a few subgradient
  steps on the Lagrange weights w over a batch of demonstrations (the new one and a sample of
  earlier ones), each solved by the warm-started double oracle of the core
  (:func:`aioc_ros.core.evaluate`), with the diagonal AdaGrad step of :func:`aioc_ros.core.fit`
  whose accumulator persists across updates.
* :class:`RecedingHorizonPlanner` -- every task's planner (:func:`camera_planner` builds the
  camera's): the learner's equilibrium policy over the next H steps from its current state
  with the current w (:func:`aioc_ros.core.solve_game` of the task's game). The camera's
  future game state is the learned forecast (:mod:`aioc_ros.tasks.camera.forecast`: the latest X held, or a ridge
  regression on a short history of X; the receding horizon re-plans with fresh X at every
  control tick). With ``game_state_window`` K > 1 the features use the causal mean of X over
  the last K frames, in the demonstrations and in the plans alike; over the horizon those
  windows mix the known past with the forecast (the camera task's ``horizon_context``). K, the
  LP box and the forecast are chosen by validation on the demonstrations by default
  (:mod:`.selection`). The executed path is the policy's mode
  rollout: at every step the most likely action of pi[t, s] and its most likely successor, a
  feasible path of the learner's own dynamics.
* :class:`CameraTracker` (the camera task's body, ``tasks/camera/tracker.py``) -- the learner
  camera's current state: the last
  ``/camera/joint_states`` reading when one is fresh, else where the last plan has taken it
  (the node then is the camera's model). It also counts observed transitions against the plan,
  from which the slip probability of the learner's dynamics can be estimated.
* :class:`Journal` -- every accepted demonstration in a file of its own, written atomically
  (temporary file, fsync, rename, fsync of the folder) as soon as the sequence closes and before
  any update uses it; reloaded on start, an entry that does not load is set aside.
* :class:`ModelStore` -- w, the AdaGrad accumulator, the update count, the journal entries
  learned and the learner's settings in one small ``.npz``, saved after each update;
  :class:`StateStore` reads the old single-file state once, to migrate it into the journal.

The task-generic path, for any task behind the protocol of ``aioc_ros/tasks/base.py``
(navigation, third parties): ``task_config`` (TaskLearnerConfig), ``task_demonstrations``,
``task_learner`` (the one-LP fit, warm-started), ``task_selection`` (its box bound by
validation), ``persistence`` (journal and model file, shared with the
camera's facade) and ``task_facade`` (OnlineTaskAIOC, the same node-facing shape).

:class:`OnlineAIOC` puts them together behind the few calls the node makes; it is thread-safe
(callbacks and the control timer may run on different executor threads, w updates on a worker).
"""
from .config import LearnerConfig
from .demonstrations import DemonstrationSet, node_demonstration
from .facade import Command, OnlineAIOC
from .learner import OnlineLearner, UpdateAbandoned, UpdateReport
from .planner import Plan, RecedingHorizonPlanner, camera_planner
from .rejections import Rejections
from .journal import JOURNAL_FORMAT, Journal, journal_folder
from .store import MODEL_FORMAT, STATE_FORMAT, Model, ModelStore, StateStore
from ..tasks.camera.tracker import CameraTracker
from .update_process import fit_lp_job
# The task-generic path (any task behind aioc_ros/tasks/base.py: navigation, third parties).
from .task_config import TaskLearnerConfig
from .task_demonstrations import TaskDemonstrationSet
from .task_facade import OnlineTaskAIOC, TaskCommand
from .task_learner import TaskLearner

__all__ = ['CameraTracker', 'Command', 'DemonstrationSet', 'JOURNAL_FORMAT', 'Journal',
           'LearnerConfig', 'MODEL_FORMAT', 'Model', 'ModelStore', 'OnlineAIOC', 'OnlineLearner',
           'Plan', 'RecedingHorizonPlanner', 'Rejections', 'STATE_FORMAT', 'StateStore',
           'UpdateAbandoned', 'UpdateReport', 'fit_lp_job', 'journal_folder',
           'node_demonstration', 'OnlineTaskAIOC', 'TaskCommand', 'TaskDemonstrationSet',
           'TaskLearner', 'TaskLearnerConfig', 'camera_planner']
