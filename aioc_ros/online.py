"""The learner node's mathematics as plain Python (no rclpy): docs/CONVENTIONS.md, layer online.

What the node does, in the paper's terms (section 5.2 and Algorithm 2):

* :class:`DemonstrationSet` -- collects the human operator's frames (game state X_t, pan
  theta_t) into demonstrated sequences, cut at ``begin``/``end`` markers or after a silence of
  ``gap_s``; validates every input and counts rejections per reason.
* :class:`OnlineLearner` -- online Algorithm 2: after each new demonstration, a few subgradient
  steps on the Lagrange weights w over a batch of demonstrations (the new one and a sample of
  earlier ones), each solved by the warm-started double oracle of the core
  (:func:`aioc_ros.core.evaluate`), with the diagonal AdaGrad step of :func:`aioc_ros.core.fit`
  whose accumulator persists across updates.
* :class:`RecedingHorizonPlanner` -- the learner camera's equilibrium policy over the next H
  frames from its current state with the current w (:func:`aioc_ros.core.solve_game`). The
  future game state is predicted by holding the latest X_t over the horizon (the game is not
  influenced by the camera and moves slowly at 60 Hz; the receding horizon re-plans with fresh
  X at every control tick). With ``game_state_window`` K > 1 the features use the causal mean
  of X over the last K frames, in the demonstrations and in the plans alike; over the horizon
  those windows mix the known past with the held latest X
  (:func:`aioc_ros.tasks.camera.forecast_window_mean`). The executed path is the policy's mode
  rollout: at every step the most likely action of pi[t, s] and its most likely successor, a
  feasible path of the learner's own dynamics.
* :class:`CameraTracker` -- the learner camera's current state: the last
  ``/camera/joint_states`` reading when one is fresh, else where the last plan has taken it
  (the node then is the camera's model). It also counts observed transitions against the plan,
  from which the slip probability of the learner's dynamics can be estimated.
* :class:`StateStore` -- weights, AdaGrad accumulator and the demonstration set in one ``.npz``,
  written atomically (temporary file, then rename) and reloaded on start; a file that does not
  load is moved aside and reported.

:class:`OnlineAIOC` puts them together behind the few calls the node makes; it is thread-safe
(callbacks and the control timer may run on different executor threads, w updates on a worker).
"""
from __future__ import annotations

import math
import multiprocessing
import os
import signal
import tempfile
import threading
import time
from collections import Counter, deque
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, fields, replace
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .core import Demonstration, DecisionProcess, GameResult, evaluate, solve_game
from .data.sequences import CameraSequence, N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG
from .tasks import camera

STATE_FORMAT = 'aioc_ros.online/1'


# -- configuration -----------------------------------------------------------------------------

@dataclass(frozen=True)
class LearnerConfig:
    """Everything the node's parameters set (config/learner.yaml documents each one)."""

    # control
    control_rate: float = 10.0        # Hz of the control timer (commands, plans)
    horizon: int = 30                 # H, frames planned ahead (0.5 s at 60 Hz)
    frame_rate: float = 60.0          # Hz of the learner's decision steps (the data's frames)
    plan_tol: float = 1e-2            # relative certified gap of each plan
    stale_s: float = 0.5              # no plan from a game state older than this
    game_state_window: int = 60       # frames of the causal mean of X the features use (1 = X_t)
    start_at_operator: bool = True    # Adv_SL: each sequence starts at the operator's first pan
    # learner camera dynamics (its embodiment)
    max_speed: int = 2                # velocity levels, deg per frame
    max_accel: int = 0                # levels per frame, 0 = unlimited
    slip: float = 0.0                 # probability the camera keeps its velocity
    pan_min: int = -30
    pan_max: int = 30
    learner_model: str = 'parameters'  # 'parameters' or 'observed' (slip from transitions)
    model_min_transitions: int = 120   # observed transitions before the slip estimate is used
    # demonstrations
    joint_name: str = 'camera_pan'
    gap_s: float = 0.5                # silence that ends a sequence
    marker_grace_s: float = 0.25      # frames still accepted after an 'end' marker
    min_frames: int = 30              # shorter sequences are not demonstrations
    max_demonstrations: int = 200     # the set keeps the newest
    pan_tolerance_deg: float = 0.5    # beyond [-30, 30] by more than this: rejected
    min_stamp_interval: float = 0.002  # s; closer header stamps are a burst (8x 60 Hz)
    # learning (online Algorithm 2)
    learn: bool = True
    steps_per_demonstration: int = 3
    batch_size: int = 6
    step_size: float = 0.5            # AdaGrad base step, as core fit
    l2: float = 0.0
    solve_tol: float = 1e-3
    max_strategies: int = 20
    update_method: str = 'lp'           # or 'subgradient': online Algorithm 2 steps (see README)
    lp_bound: float = 10.0              # box |w_k| <= C of the one-LP fit
    lp_max_iter: int = 60               # its pricing rounds

    def features_key(self) -> tuple:
        """What a demonstration's features depend on besides its data."""
        return (tuple(sorted(self.learner_options().items())), int(self.game_state_window))

    def learner_options(self) -> dict:
        return dict(max_speed=int(self.max_speed),
                    max_accel=None if self.max_accel <= 0 else int(self.max_accel),
                    slip=float(self.slip), pan_limits=(int(self.pan_min), int(self.pan_max)))

    def model_key(self) -> tuple:
        """What the learner's process depends on: a change rebuilds the model."""
        return (self.max_speed, self.max_accel, self.slip, self.pan_min, self.pan_max,
                self.horizon)

    @classmethod
    def from_dict(cls, values: dict) -> 'LearnerConfig':
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in values.items() if k in names})

    def validate(self) -> Optional[str]:
        """None when consistent, else the reason (for refusing a parameter change)."""
        if not self.pan_min < self.pan_max:
            return f'pan_min ({self.pan_min}) must be below pan_max ({self.pan_max})'
        if not (PAN_MIN_DEG <= self.pan_min and self.pan_max <= PAN_MAX_DEG):
            return 'pan limits must lie within -30..30 deg'
        if self.update_method not in ('subgradient', 'lp'):
            return f"update_method: 'subgradient' or 'lp', got {self.update_method!r}"
        if self.learner_model not in ('parameters', 'observed'):
            return f"learner_model: 'parameters' or 'observed', got {self.learner_model!r}"
        if not 0 <= self.max_speed <= camera.MAX_VELOCITY:
            return f'max_speed: 0..{camera.MAX_VELOCITY}'
        if not 0.0 <= self.slip < 1.0:
            return 'slip: a probability in [0, 1)'
        if self.control_rate > self.frame_rate:
            return (f'control_rate ({self.control_rate} Hz) above frame_rate '
                    f'({self.frame_rate} Hz) plans more often than the camera can move')
        if self.game_state_window < 1:
            return 'game_state_window: at least 1 frame'
        if self.horizon < 2:
            return 'horizon: at least 2 frames'
        if self.marker_grace_s >= self.gap_s:
            return 'marker_grace_s must be shorter than gap_s'
        return None


class Rejections:
    """Counts of dropped inputs per ``topic/reason`` (thread-safe)."""

    def __init__(self):
        self._lock = threading.Lock()
        self.counts: Counter = Counter()

    def add(self, topic: str, reason: str) -> None:
        with self._lock:
            self.counts[f'{topic}/{reason}'] += 1

    def snapshot(self) -> dict:
        with self._lock:
            return dict(self.counts)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())


# -- demonstrations ----------------------------------------------------------------------------

@dataclass
class _OpenSequence:
    name: str
    marked: bool = False               # named by a 'begin' marker
    first_recv: Optional[float] = None
    stamps: list = field(default_factory=list)
    game_state: list = field(default_factory=list)
    pan_deg: list = field(default_factory=list)
    close_at: Optional[float] = None   # receive time after which an 'end' marker closes it


class DemonstrationSet:
    """The operator's frames cut into demonstrated sequences.

    A frame is an operator JointState (it carries the frame's stamp) paired with the latest
    valid game state (sample and hold: ``/game/state`` has no header, and the two topics of one
    frame may arrive in either order; the pairing is then one frame late, which the features of
    a 60 Hz game do not notice, and it never drifts as counting-based pairing would after a
    dropped message).
    """

    def __init__(self, config: LearnerConfig, rejections: Rejections):
        self.config = config
        self.rejections = rejections
        self._open: Optional[_OpenSequence] = None
        self._counter = 0
        self._last_stamp: Optional[float] = None
        self._last_frame_recv: Optional[float] = None
        self.latest_game_state: Optional[np.ndarray] = None
        self.latest_game_recv: Optional[float] = None
        self.latest_game_stamp: Optional[float] = None     # node-clock time of its arrival
        self.latest_frame: Optional[Tuple[float, float]] = None   # (stamp, recv) of last frame
        self.started: List[Tuple[float, float]] = []   # (stamp, pan) of sequence starts, to read
        self.frames_accepted = 0
        self._stale_frames = 0     # newest frames paired with the previous sequence's game state
        self._finished: List[CameraSequence] = []

    # inputs
    def add_game_state(self, x: np.ndarray, recv: float, stamp: Optional[float] = None) -> bool:
        x = np.asarray(x, dtype=float)
        if x.shape != (N_GAME_FEATURES,):
            self.rejections.add('game_state', 'wrong_size')
            return False
        if not np.all(np.isfinite(x)):
            self.rejections.add('game_state', 'non_finite')
            return False
        self.latest_game_state, self.latest_game_recv = x, recv
        self.latest_game_stamp = recv if stamp is None else stamp
        if self._stale_frames and self._open is not None:
            # The new sequence's first frames were paired with the previous sequence's game
            # state (it arrived first); this is their own.
            for k in range(1, self._stale_frames + 1):
                self._open.game_state[-k] = x
            self._stale_frames = 0
        return True

    def recent_game_state(self, window: int) -> Optional[np.ndarray]:
        """The last ``window`` game states of the open sequence, oldest first, ending with the
        latest one (only the latest when no sequence is open); None before any."""
        if self.latest_game_state is None:
            return None
        rows = self._open.game_state[-window:] if self._open is not None else []
        if not rows or rows[-1] is not self.latest_game_state:
            rows = rows + [self.latest_game_state]       # it came after the last frame
        return np.asarray(rows[-window:])

    @property
    def game_state_is_stale(self) -> bool:
        """The held game state is the previous sequence's (the new one's has not come yet)."""
        return self._stale_frames > 0

    def add_operator(self, stamp: float, pan_deg: float, recv: float) -> Optional[str]:
        """One operator frame. Returns ``'start'`` when it starts a sequence, ``'frame'`` when
        accepted, None when rejected (counted)."""
        c = self.config
        finished = []
        if not (math.isfinite(stamp) and math.isfinite(pan_deg)):
            self.rejections.add('operator', 'non_finite')
            return None
        if not (PAN_MIN_DEG - c.pan_tolerance_deg <= pan_deg <= PAN_MAX_DEG + c.pan_tolerance_deg):
            self.rejections.add('operator', 'angle_out_of_range')
            return None
        # After a silence the stream starts over (a new bag, a loop): its stamps may restart.
        silent = self._last_frame_recv is not None and recv - self._last_frame_recv > c.gap_s
        if silent:
            self._close(finished)
            self._last_stamp = None
        if self._last_stamp is not None:
            if stamp < self._last_stamp:
                self.rejections.add('operator', 'timestamp_backwards')
                return None
            if stamp - self._last_stamp < c.min_stamp_interval:
                self.rejections.add('operator', 'burst')
                return None
            if stamp - self._last_stamp > c.gap_s:
                self._close(finished)
        starting = self._open is None or not self._open.stamps
        if self.latest_game_state is None or self.latest_game_recv is None or (
                recv - self.latest_game_recv > c.gap_s
                and not (starting and self._last_frame_recv is not None)):
            # (A sequence's first frame may overtake its game state: it is paired with the
            # next one, below.)
            self.rejections.add('operator', 'no_game_state')
            return None
        status = 'frame'
        if self._open is None:
            self._counter += 1
            self._open = _OpenSequence(name=f'seq_{self._counter:04d}')
        if not self._open.stamps:
            status = 'start'
            self._open.first_recv = recv
            self.started.append((stamp, pan_deg))
            # After a silence, a game state that came nearer the previous frame than this one
            # is the previous sequence's: pair these frames with the next one instead.
            prev = self._last_frame_recv
            stale_start = prev is not None and recv > prev \
                and recv - self.latest_game_recv > 0.5 * (recv - prev)
        self._open.stamps.append(stamp)
        self._open.game_state.append(self.latest_game_state)
        self._open.pan_deg.append(float(np.clip(pan_deg, PAN_MIN_DEG, PAN_MAX_DEG)))
        if status == 'start':
            self._stale_frames = int(stale_start)
        elif self._stale_frames:
            self._stale_frames += 1
        self._last_stamp = stamp
        self._last_frame_recv = recv
        self.latest_frame = (stamp, recv)
        self.frames_accepted += 1
        self._finished.extend(finished)
        return status

    def add_marker(self, text: str, recv: float) -> bool:
        parts = text.strip().split(maxsplit=1)
        if not parts or parts[0] not in ('begin', 'end'):
            self.rejections.add('marker', 'unknown_marker')
            return False
        name = parts[1] if len(parts) > 1 else ''
        if parts[0] == 'begin':
            o = self._open
            if o is not None and not o.marked and o.first_recv is not None \
                    and recv - o.first_recv <= self.config.marker_grace_s:
                # The marker came after the sequence's first frames (topics are not ordered
                # with each other): they belong to it.
                o.name, o.marked = name or o.name, True
                return True
            self._close(self._finished)
            self._counter += 1
            self._open = _OpenSequence(name=name or f'seq_{self._counter:04d}', marked=True)
            self._last_stamp = None       # a new sequence may restart its stamps
        elif self._open is not None:
            # Frames of this sequence may still be in flight on the other topics.
            self._open.close_at = recv + self.config.marker_grace_s
        return True

    def poll(self, now: float) -> List[CameraSequence]:
        """Sequences finished by markers, gaps or silence up to ``now`` (receive time)."""
        o = self._open
        if o is not None and o.stamps and (
                (o.close_at is not None and now >= o.close_at)
                or (self._last_frame_recv is not None and now - self._last_frame_recv > self.config.gap_s)):
            self._close(self._finished)
        out, self._finished = self._finished, []
        return out

    def _close(self, finished: list) -> None:
        o, self._open = self._open, None
        self._stale_frames = 0
        if o is None or not o.stamps:
            self._open = o          # a named sequence that has no frames yet stays open
            return
        if len(o.stamps) < self.config.min_frames:
            self.rejections.add('demonstration', 'short_sequence')
            return
        finished.append(CameraSequence(np.asarray(o.game_state), np.asarray(o.pan_deg),
                                       rate_hz=self.config.frame_rate, name=o.name))

    @property
    def open_frames(self) -> int:
        return 0 if self._open is None else len(self._open.stamps)


# -- online Algorithm 2 ------------------------------------------------------------------------

@dataclass(frozen=True)
class UpdateReport:
    """What one online update did (published on /diagnostics)."""

    steps: int
    demonstrations_used: int          # distinct demonstrations in this update's batches
    demonstrations_total: int
    objective: float                  # batch F(w) at the last step (before it)
    gradient_norm: float
    max_gap: float                    # largest certified gap of the batch's equilibria
    iterations: int                   # double-oracle iterations, summed
    seconds: float


class OnlineLearner:
    """Lagrange weights w learned online from a growing demonstration set.

    Each update takes ``steps_per_demonstration`` AdaGrad subgradient steps. A step's batch is
    the newest demonstration and up to ``batch_size - 1`` earlier ones drawn at random, so an
    update costs the same however many demonstrations the set holds (the stochastic subgradient
    of the mean objective; AdaGrad's accumulator keeps steps shrinking across updates). Each
    demonstration keeps its warm-start strategy sets between steps, pruned beyond
    ``max_strategies`` (solver-math.md: warm starts grow).
    """

    def __init__(self, config: LearnerConfig, seed: int = 0):
        self.config = config
        K = len(camera.FEATURE_NAMES)
        self.weights = np.zeros(K)
        self.accumulator = np.zeros(K)
        self.updates = 0
        self.sequences: List[CameraSequence] = []
        self._demos: List[Optional[Demonstration]] = []
        self._sets: list = []
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()      # guards weights for readers on other threads
        self._pool = None       # (executor, pid) of the one-LP updates' process, on first use

    @property
    def feature_names(self) -> list:
        return list(camera.FEATURE_NAMES)

    def current_weights(self) -> np.ndarray:
        with self._lock:
            return self.weights.copy()

    def set_state(self, weights: np.ndarray, accumulator: np.ndarray, updates: int,
                  sequences: Sequence[CameraSequence]) -> None:
        with self._lock:
            self.weights = np.asarray(weights, float).copy()
            self.accumulator = np.asarray(accumulator, float).copy()
            self.updates = int(updates)
        self.sequences = list(sequences)
        self._demos = [None] * len(self.sequences)
        self._sets = [None] * len(self.sequences)

    def reconfigure(self, config: LearnerConfig) -> None:
        """New parameters; a new learner embodiment invalidates the built demonstrations."""
        if config.features_key() != self.config.features_key():
            self._demos = [None] * len(self.sequences)
            self._sets = [None] * len(self.sequences)
        self.config = config

    def add(self, seq: CameraSequence) -> None:
        self.sequences.append(seq)
        self._demos.append(None)
        self._sets.append(None)
        excess = len(self.sequences) - self.config.max_demonstrations
        if excess > 0:
            del self.sequences[:excess], self._demos[:excess], self._sets[:excess]

    def _demo(self, i: int) -> Demonstration:
        if self._demos[i] is None:
            self._demos[i] = node_demonstration(self.sequences[i], self.config.learner_options(),
                                                self.config.game_state_window)
        return self._demos[i]

    def close(self) -> None:
        """Stop the process of the one-LP updates (an update in progress is abandoned)."""
        pool, self._pool = self._pool, None
        if pool is not None:
            executor, pid = pool
            executor.shutdown(wait=False, cancel_futures=True)
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:         # already gone
                pass

    def update(self, steps: Optional[int] = None) -> Optional[UpdateReport]:
        """Subgradient steps with the newest demonstration in every batch (or, with
        ``update_method='lp'``, w re-solved over the whole set by the core's one-LP fit)."""
        c = self.config
        n = len(self.sequences)
        if n and c.update_method == 'lp':
            return self._update_lp()
        steps = c.steps_per_demonstration if steps is None else steps
        if n == 0 or steps <= 0:
            return None
        start = time.perf_counter()
        used = set()
        F = gnorm = max_gap = 0.0
        iterations = 0
        w = self.current_weights()
        for _ in range(steps):
            others = np.arange(n - 1)
            k = min(c.batch_size - 1, others.size)
            batch = [n - 1] + (list(self._rng.choice(others, size=k, replace=False)) if k else [])
            used.update(batch)
            demos = [self._demo(i) for i in batch]
            sets = [self._sets[i] for i in batch]
            values, phis, gaps, iters = evaluate(demos, w, sets, c.solve_tol, c.max_strategies)
            for i, s in zip(batch, sets):
                self._sets[i] = s
            counts = np.mean([d.feature_counts for d in demos], axis=0)
            g = np.mean(phis, axis=0) - counts + c.l2 * w
            F = float(np.mean(values) - w @ counts + 0.5 * c.l2 * w @ w)
            gnorm = float(np.linalg.norm(g))
            max_gap = max(max_gap, float(max(gaps)))
            iterations += int(sum(iters))
            self.accumulator += g * g
            w = w - c.step_size * g / (np.sqrt(self.accumulator) + 1e-12)
            with self._lock:
                self.weights = w.copy()
        self.updates += 1
        return UpdateReport(steps, len(used), n, F, gnorm, max_gap, iterations,
                            time.perf_counter() - start)


    def _update_lp(self) -> UpdateReport:
        """w = argmin F over the box |w| <= lp_bound, by column/row generation (learn_lp).

        Costs about one equilibrium per demonstration and pricing round, so it grows with the
        set; the subgradient steps cost the same however large the set is.
        """
        c = self.config
        start = time.perf_counter()
        n = len(self.sequences)
        try:
            if self._pool is None:
                # A process of its own: in a thread, the fit's Python work would hold the GIL
                # against the planner (p99 command latency 85 ms instead of under 50). 'spawn',
                # because forking a process that runs DDS threads is not safe. Its pid, so
                # that close() can stop an update in progress.
                executor = ProcessPoolExecutor(
                    1, mp_context=multiprocessing.get_context('spawn'),
                    initializer=_update_process_init)
                self._pool = (executor, executor.submit(os.getpid).result())
            w, iterations, objective, gradient_norm = self._pool[0].submit(
                fit_lp_job, list(self.sequences), c.learner_options(), c.game_state_window,
                c.lp_bound, c.lp_max_iter).result()
        except BrokenProcessPool:
            # The process died (killed, out of memory): the next update starts a new one.
            self.close()
            raise RuntimeError('the w-update process died; w kept') from None
        with self._lock:
            self.weights = np.asarray(w, float).copy()
        self.updates += 1
        return UpdateReport(iterations, n, n, objective, gradient_norm, float('nan'), iterations,
                            time.perf_counter() - start)


def node_demonstration(seq: CameraSequence, learner_options: dict, window: int) -> Demonstration:
    """The core demonstration of one sequence as the node learns it: Adv_SL (the game starts at
    the operator's first pan, as the controller does at every sequence start), features on the
    causal ``window`` mean of X that the planner applies too."""
    if window > 1:
        seq = replace(seq, game_state=camera.window_mean(seq.game_state, window))
    return camera.demonstration_from_sequence(seq, learner_options, with_start=True)


def fit_lp_job(sequences: Sequence[CameraSequence], learner_options: dict, window: int,
               bound: float, max_iter: int) -> Tuple[np.ndarray, int, float, float]:
    """One one-LP update (run in the update process): ``(w, rounds, objective, |g|)``."""
    from .core.learn_lp import fit_lp
    demos = [node_demonstration(s, learner_options, window) for s in sequences]
    res = fit_lp(demos, bound=bound, max_iter=max_iter)
    return (np.asarray(res.weights, float), int(res.iterations), float(res.objective),
            float(res.gradient_norm))


def _update_process_init() -> None:
    # The update process shares the node's process group: Ctrl-C is the node's to handle.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Below the node in priority: on a busy machine a plan is due every tick, an update is not.
    try:
        os.nice(10)
    except OSError:
        pass


# -- receding-horizon planning -----------------------------------------------------------------

@dataclass(frozen=True)
class Plan:
    """One receding-horizon plan, made at ``stamp`` from the camera state ``states[0]``."""

    stamp: float                 # the input it answers (frame stamp, s)
    states: np.ndarray           # (H,) mode rollout of the learner's policy, states[0] = now
    pan_deg: np.ndarray          # (H,)
    velocity_deg_s: np.ndarray   # (H,)
    expected_pan_deg: np.ndarray  # (H,) under the equilibrium marginals
    policy: np.ndarray           # (H, 305, 5) the learner's equilibrium Markov policy
    gap: float
    iterations: int
    solve_time: float
    value: float

    def state_at(self, t: float, frame_rate: float) -> int:
        k = int(np.clip(round((t - self.stamp) * frame_rate), 0, self.states.size - 1))
        return int(self.states[k])


class RecedingHorizonPlanner:
    """The learner camera's equilibrium over the next H frames with the current w.

    Demonstrator (the adversary's process): the human's camera, starting where the learner
    camera is (the operator's current pan is what is being predicted, so it is not used).
    Learner: its own dynamics from the parameters. Features: the predicted X over the horizon
    (the caller's forecast; :meth:`OnlineAIOC.control` holds the latest X and applies the
    window). Loss: the normalised squared pan loss of the fit.
    """

    def __init__(self, config: LearnerConfig, slip: Optional[float] = None):
        self.config = config
        H = config.horizon
        opts = config.learner_options()
        if slip is not None:
            opts['slip'] = float(slip)
        self.learner_options = opts
        s0 = int(camera.state_index(0, 0))
        self._demonstrator = camera.camera_process(H, s0, **camera.HUMAN_OPTIONS)
        self._learner = camera.camera_process(H, s0, **opts)
        self._loss = camera.camera_loss()
        self._likely = np.argmax(self._learner.probabilities, axis=-1)   # (A, S)

    def plan(self, stamp: float, state: int, game_state: np.ndarray,
             weights: np.ndarray) -> Plan:
        """``game_state``: the predicted X over the horizon (H, 14), or one X (14,) held."""
        c = self.config
        H = c.horizon
        # A camera outside the learner's range is pulled into it by the dynamics anyway.
        demonstrator = self._demonstrator.with_initial(state)
        learner = self._learner.with_initial(state)
        X = np.asarray(game_state, float)
        if X.ndim == 1:
            X = np.repeat(X[None], H, 0)
        if X.shape != (H, N_GAME_FEATURES):
            raise ValueError(f'game_state: expected ({N_GAME_FEATURES},) or ({H}, '
                             f'{N_GAME_FEATURES}), got {X.shape}')
        features = camera.camera_features(X)
        res: GameResult = solve_game(demonstrator, learner, self._loss, features, weights,
                                     tol=c.plan_tol)
        pi = res.learner_policy
        states = np.empty(H, dtype=np.intp)
        states[0] = state
        s = int(state)
        for t in range(H - 1):
            a = int(np.argmax(pi[t, s]))
            s = int(learner.successors[a, s, self._likely[a, s]])
            states[t + 1] = s
        pan = camera.state_pan_deg(states)
        vel = camera.state_velocity(states) * c.frame_rate
        return Plan(stamp, states, pan, vel, camera.expected_pan(res.learner_marginals), pi,
                    float(res.gap), int(res.iterations), float(res.solve_time), float(res.value))


class CameraTracker:
    """The learner camera's current state, and observed transitions against the plan."""

    def __init__(self, config: LearnerConfig):
        self.config = config
        self.reading: Optional[Tuple[float, int]] = None     # (recv, state) of /camera/joint_states
        self.anchor: Optional[Tuple[float, int]] = None       # (stamp, state) of a reset
        self.plan: Optional[Plan] = None
        self.executed = 0
        self.slipped = 0
        self._prev_obs: Optional[Tuple[float, int]] = None

    def reset(self, stamp: float, pan_deg: float) -> None:
        """A sequence starts: the camera is placed at ``pan_deg`` at rest (Adv_SL)."""
        lo, hi = self.config.pan_min, self.config.pan_max
        self.anchor = (stamp, int(camera.state_index(np.clip(pan_deg, lo, hi), 0)))
        self.plan = None

    def observe(self, recv: float, pan_deg: float, velocity_deg_s: Optional[float]) -> None:
        """A reading of the real learner camera."""
        v = 0.0 if velocity_deg_s is None else velocity_deg_s / self.config.frame_rate
        v = float(np.clip(np.rint(v), -camera.MAX_VELOCITY, camera.MAX_VELOCITY))
        s = int(camera.state_index(pan_deg, v))
        prev, self._prev_obs = self._prev_obs, (recv, s)
        if prev is not None and self.plan is not None and \
                abs((recv - prev[0]) * self.config.frame_rate - 1.0) < 0.5:
            want = self.plan.state_at(recv, self.config.frame_rate)
            v_obs = camera.state_velocity(np.intp(s))
            if v_obs == camera.state_velocity(np.intp(want)):
                self.executed += 1
            elif v_obs == camera.state_velocity(np.intp(prev[1])):
                self.slipped += 1
        self.reading = (recv, s)

    def slip_estimate(self) -> Optional[float]:
        n = self.executed + self.slipped
        if n < self.config.model_min_transitions:
            return None
        return float(np.clip((self.slipped + 1) / (n + 2), 0.0, 0.9))

    def superseded(self, plan: Optional[Plan]) -> bool:
        """True for a plan made before the latest reset (it steered the previous sequence)."""
        return plan is not None and self.anchor is not None and plan.stamp < self.anchor[0]

    def current(self, now: float) -> int:
        """State now: a fresh reading (within two frames), else the plan's, else the reset's."""
        fr = self.config.frame_rate
        if self.reading is not None and now - self.reading[0] <= 2.0 / fr:
            return self.reading[1]
        if self.plan is not None and not self.superseded(self.plan):
            return self.plan.state_at(now, fr)
        if self.anchor is not None:
            return self.anchor[1]
        return int(camera.state_index(np.clip(0, self.config.pan_min, self.config.pan_max), 0))


# -- persistence -------------------------------------------------------------------------------

class StateStore:
    """Weights, AdaGrad accumulator and the demonstration set in one ``.npz`` (no pickle)."""

    def __init__(self, path: str):
        self.path = os.fspath(path)

    def save(self, learner: OnlineLearner) -> None:
        seqs = learner.sequences
        lengths = np.asarray([len(s) for s in seqs], dtype=np.int64)
        X = np.concatenate([s.game_state for s in seqs]) if seqs else np.zeros((0, N_GAME_FEATURES))
        pan = np.concatenate([s.pan_deg for s in seqs]) if seqs else np.zeros(0)
        folder = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix='.learner-', suffix='.tmp.npz')
        try:
            with os.fdopen(fd, 'wb') as fh:
                np.savez(fh, format=np.asarray(STATE_FORMAT),
                         feature_names=np.asarray(learner.feature_names),
                         weights=learner.current_weights(), accumulator=learner.accumulator,
                         updates=np.asarray(learner.updates), lengths=lengths, game_state=X,
                         pan_deg=pan, names=np.asarray([s.name for s in seqs], dtype=str),
                         rates=np.asarray([s.rate_hz for s in seqs], dtype=float))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)     # atomic: a reader sees the old file or the new one
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def load(self, feature_names: Sequence[str]):
        """``(weights, accumulator, updates, sequences)``; raises ValueError when invalid."""
        try:
            with np.load(self.path, allow_pickle=False) as z:
                if str(z['format']) != STATE_FORMAT:
                    raise ValueError(f'format {str(z["format"])!r}, expected {STATE_FORMAT!r}')
                names = [str(n) for n in z['feature_names']]
                w = np.asarray(z['weights'], float)
                acc = np.asarray(z['accumulator'], float)
                updates = int(z['updates'])
                lengths = np.asarray(z['lengths'], np.int64)
                X = np.asarray(z['game_state'], float)
                pan = np.asarray(z['pan_deg'], float)
                seq_names = [str(n) for n in z['names']]
                rates = np.asarray(z['rates'], float)
        except ValueError:
            raise
        except Exception as e:     # zipfile.BadZipFile, KeyError, OSError, EOFError, ...
            raise ValueError(f'{type(e).__name__}: {e}') from e
        K = len(feature_names)
        if names != list(feature_names):
            raise ValueError('feature names differ from this version\'s features')
        if w.shape != (K,) or acc.shape != (K,) or not (np.all(np.isfinite(w))
                                                         and np.all(np.isfinite(acc))):
            raise ValueError('weights/accumulator: wrong shape or not finite')
        if lengths.sum() != X.shape[0] or X.shape[1:] != (N_GAME_FEATURES,) \
                or pan.shape != (X.shape[0],) or len(seq_names) != lengths.size \
                or rates.shape != lengths.shape:
            raise ValueError('demonstration set: sizes disagree')
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        seqs = [CameraSequence(X[a:b], pan[a:b], rate_hz=r, name=nm)
                for a, b, r, nm in zip(bounds[:-1], bounds[1:], rates, seq_names)]
        return w, acc, updates, seqs

    def move_aside(self) -> str:
        """Rename an unreadable file out of the way (kept for inspection); returns the new path."""
        dest = f'{self.path}.corrupt-{time.strftime("%Y%m%dT%H%M%S")}'
        n = 1
        while os.path.exists(dest):
            dest = f'{self.path}.corrupt-{time.strftime("%Y%m%dT%H%M%S")}-{n}'
            n += 1
        os.replace(self.path, dest)
        return dest


# -- the node's maths behind a few calls -------------------------------------------------------

@dataclass(frozen=True)
class Command:
    """What the control timer publishes: the pan set-point for the next frame and the plan."""

    stamp: float               # the input it answers
    pan_deg: float             # set-point for stamp + 1 frame
    velocity_deg_s: float
    plan: Plan
    fresh: bool                # False when the solver failed and the last good plan is reused


class OnlineAIOC:
    """Demonstration set + online learner + planner + tracker + persistence, thread-safe."""

    def __init__(self, config: LearnerConfig, state_file: str = '', seed: int = 0):
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config
        self.rejections = Rejections()
        self._lock = threading.RLock()
        self.demonstrations = DemonstrationSet(config, self.rejections)
        self.learner = OnlineLearner(config, seed)
        self.tracker = CameraTracker(config)
        self.planner = RecedingHorizonPlanner(config)
        self.store = StateStore(state_file) if state_file else None
        self.persistence = {'status': 'off' if not state_file else 'new', 'detail': ''}
        self.last_plan: Optional[Plan] = None
        self.last_report: Optional[UpdateReport] = None
        self.solver_failures = 0
        self.superseded_plans = 0      # solved across a sequence start, not published
        self.plans = 0
        self._solve_times: deque = deque(maxlen=600)
        self._latencies: deque = deque(maxlen=600)
        if self.store is not None and os.path.exists(self.store.path):
            self._load()

    def close(self) -> None:
        """Release the update process (the node calls this on shutdown)."""
        self.learner.close()

    # persistence
    def _load(self) -> None:
        try:
            w, acc, updates, seqs = self.store.load(self.learner.feature_names)
        except ValueError as e:
            moved = self.store.move_aside()
            self.persistence = {'status': 'corrupt', 'detail': f'{e}; moved to {moved}'}
            return
        self.learner.set_state(w, acc, updates, seqs)
        self.persistence = {'status': 'loaded',
                            'detail': f'{len(seqs)} demonstrations, {updates} updates'}

    def save(self) -> None:
        if self.store is not None:
            self.store.save(self.learner)
            self.persistence = {'status': 'saved',
                                'detail': f'{len(self.learner.sequences)} demonstrations, '
                                          f'{self.learner.updates} updates'}

    # configuration
    def reconfigure(self, config: LearnerConfig) -> None:
        """Rebuild the learner model from new parameters (the post-set-parameters hook)."""
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        with self._lock:
            self.config = config
            self.demonstrations.config = config
            self.tracker.config = config
            self.learner.reconfigure(config)
            self.planner = RecedingHorizonPlanner(config, self._observed_slip(config))

    def _observed_slip(self, config: LearnerConfig) -> Optional[float]:
        return self.tracker.slip_estimate() if config.learner_model == 'observed' else None

    # inputs (each returns False when the input was dropped; reasons are counted)
    def on_game_state(self, x: np.ndarray, recv: float, stamp: Optional[float] = None) -> bool:
        """``recv``: arrival on the steady clock (freshness, silences); ``stamp``: arrival on
        the node clock (what a command answers when no operator frame carries a stamp)."""
        with self._lock:
            return self.demonstrations.add_game_state(x, recv, stamp)

    def on_operator(self, stamp: float, pan_deg: float, recv: float) -> bool:
        with self._lock:
            status = self.demonstrations.add_operator(stamp, pan_deg, recv)
            if status == 'start' and self.config.start_at_operator:
                self.tracker.reset(stamp, pan_deg)
            return status is not None

    def on_marker(self, text: str, recv: float) -> bool:
        with self._lock:
            return self.demonstrations.add_marker(text, recv)

    def on_camera(self, pan_deg: float, velocity_deg_s: Optional[float], recv: float) -> bool:
        c = self.config
        if not (math.isfinite(pan_deg) and
                PAN_MIN_DEG - c.pan_tolerance_deg <= pan_deg <= PAN_MAX_DEG + c.pan_tolerance_deg):
            self.rejections.add('camera', 'angle_out_of_range')
            return False
        with self._lock:
            before = self.tracker.slip_estimate()
            self.tracker.observe(recv, pan_deg, velocity_deg_s)
            after = self.tracker.slip_estimate()
            if c.learner_model == 'observed' and after is not None and (
                    before is None or abs(after - before) > 0.02):
                self.planner = RecedingHorizonPlanner(c, after)
        return True

    def reject(self, topic: str, reason: str) -> None:
        self.rejections.add(topic, reason)

    def finished_sequences(self, now: float) -> List[CameraSequence]:
        """Sequences completed up to ``now``, for the worker's queue."""
        with self._lock:
            return self.demonstrations.poll(now)

    # learning (worker thread)
    def learn(self, seq) -> Optional[UpdateReport]:
        """Add one demonstration (or a list of them) and update w once; saves after it."""
        if not self.config.learn:
            return None
        for s in (seq if isinstance(seq, (list, tuple)) else [seq]):
            self.learner.add(s)
        report = self.learner.update()
        self.last_report = report
        self.save()
        return report

    # control (timer)
    def control(self, now: float) -> Optional[Command]:
        """The command for the latest input, or None when there is no fresh input.

        ``now`` is on the clock of the inputs' ``recv`` (the node uses the steady clock, so that
        silences and freshness are judged in real time whether or not sim time runs).

        The plan is solved outside the lock so that inputs keep flowing during a solve.
        """
        c = self.config
        with self._lock:
            recv = self.demonstrations.latest_game_recv
            history = self.demonstrations.recent_game_state(c.game_state_window)
            if history is None or recv is None or now - recv > c.stale_s \
                    or self.demonstrations.game_state_is_stale:
                return None
            # The predictor: the latest X held over the horizon, seen through the window.
            x = camera.forecast_window_mean(history, c.game_state_window, c.horizon)
            frame = self.demonstrations.latest_frame
            # Answer the frame's own stamp when the operator stream is live (exact frame time),
            # else the game state's receive time.
            stamp = frame[0] if frame is not None and abs(frame[1] - recv) <= c.stale_s \
                else self.demonstrations.latest_game_stamp
            state = self.tracker.current(stamp)
            planner = self.planner
        w = self.learner.current_weights()
        try:
            plan = planner.plan(stamp, state, x, w)
            fresh = True
        except Exception:          # keep the last good policy; the failure is counted
            self.solver_failures += 1
            plan = self.last_plan
            fresh = False
            if plan is None:
                return None
        with self._lock:
            if self.tracker.superseded(plan):
                # A sequence started while this plan was being solved: it would steer the new
                # sequence from where the previous one ended (and move the camera there).
                self.superseded_plans += 1
                return None
            if fresh:
                self.tracker.plan = plan
                self.last_plan = plan
                self.plans += 1
                self._solve_times.append(plan.solve_time)
        k = 1 if fresh else int(np.clip(round((stamp - plan.stamp) * c.frame_rate) + 1, 1,
                                        plan.states.size - 1))
        return Command(stamp, float(plan.pan_deg[k]), float(plan.velocity_deg_s[k]), plan, fresh)

    def note_latency(self, seconds: float) -> None:
        self._latencies.append(seconds)

    def status(self) -> dict:
        """Figures for /diagnostics."""
        with self._lock:
            st = np.asarray(self._solve_times) if self._solve_times else np.zeros(1)
            lat = np.asarray(self._latencies) if self._latencies else np.zeros(1)
            r = self.last_report
            p = self.last_plan
            return {
                'plans': self.plans,
                'solve_time_median_ms': 1e3 * float(np.median(st)),
                'solve_time_p99_ms': 1e3 * float(np.percentile(st, 99)),
                'command_latency_median_ms': 1e3 * float(np.median(lat)),
                'command_latency_p99_ms': 1e3 * float(np.percentile(lat, 99)),
                'plan_gap': float('nan') if p is None else p.gap,
                'plan_iterations': 0 if p is None else p.iterations,
                'solver_failures': self.solver_failures,
                'superseded_plans': self.superseded_plans,
                'frames_accepted': self.demonstrations.frames_accepted,
                'open_sequence_frames': self.demonstrations.open_frames,
                'demonstrations': len(self.learner.sequences),
                'updates': self.learner.updates,
                'demonstrations_used': 0 if r is None else r.demonstrations_used,
                'update_seconds': 0.0 if r is None else r.seconds,
                'update_objective': float('nan') if r is None else r.objective,
                'update_gradient_norm': float('nan') if r is None else r.gradient_norm,
                'update_max_gap': float('nan') if r is None else r.max_gap,
                'update_iterations': 0 if r is None else r.iterations,
                'learner_slip': self.planner.learner_options['slip'],
                'observed_transitions': self.tracker.executed + self.tracker.slipped,
                'persistence': self.persistence['status'],
                'persistence_detail': self.persistence['detail'],
                'rejected_total': self.rejections.total,
                **{f'rejected/{k}': v for k, v in sorted(self.rejections.snapshot().items())},
            }
