"""OnlineAIOC: demonstration set, learner, planner, tracker and store behind the few calls the
node makes."""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..tasks.camera.sequences import PAN_MAX_DEG, PAN_MIN_DEG
from .config import SELECTABLE, LearnerConfig
from .demonstrations import DemonstrationSet
from .learner import OnlineLearner
from .planner import Plan, camera_planner
from .rejections import Rejections
from .persistence import JournaledLearning, selection_status
from .store import Model, StateStore
from .update_process import checkpoint_file


@dataclass(frozen=True)
class Command:
    """What the control timer publishes: the pan set-point for the next frame and the plan."""

    stamp: float               # the input it answers
    pan_deg: float             # set-point for stamp + 1 frame
    velocity_deg_s: float
    plan: Plan
    fresh: bool                # False when the solver failed and the last good plan is reused
    recv: Optional[float] = None   # steady-clock arrival of the input it answers (latency)


class OnlineAIOC(JournaledLearning):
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
        # The camera task holds what only the camera has: its context over the horizon (the
        # forecast of X through the window) and its body state (the tracker).
        self.task = config.make_task()
        self.tracker = self.task.body()
        self.planner = camera_planner(config)
        self._init_persistence(state_file)
        self.learner.fit_checkpoint = checkpoint_file(state_file) if state_file else None
        self.last_plan: Optional[Plan] = None
        self.solver_failures = 0
        self.superseded_plans = 0      # answered a frame before the latest sequence start
        self.plans = 0
        self._solve_times: deque = deque(maxlen=600)
        self._latencies: deque = deque(maxlen=600)
        if self.store is not None:
            self._load()

    def _migrate(self) -> Model:
        """The old single file (``aioc_ros.online/1``) into the journal and a model file, once.
        Resumable: the entries of a migration a crash interrupted are found by their source."""
        w, acc, updates, seqs = StateStore(self.store.path).load(self.learner.feature_names)
        done = self.journal.migrated_sources()
        last = 0
        for k, seq in enumerate(seqs):
            source = f'migrated:{k}'
            last = done[source] if source in done else self.journal.append(seq, source=source)
        model = Model(w, acc, updates, learned_through=last)
        # Replaces the old file: from here on it is a model file.
        self.store.save(model, self.learner.feature_names)
        self.load_messages.append(('info', f'{self.store.path}: {len(seqs)} demonstrations of '
                                           f'the old state format migrated into '
                                           f'{self.journal.folder}'))
        return model

    # configuration
    def reconfigure(self, config: LearnerConfig) -> None:
        """Rebuild the learner model from new parameters (the post-set-parameters hook)."""
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        with self._lock:
            self.config = config
            self.demonstrations.config = config
            self.task = config.make_task()
            self.tracker = self.task.body(self.tracker)
            self.learner.reconfigure(config)
            self.planner = camera_planner(config, self._observed_slip(config))

    def _observed_slip(self, config: LearnerConfig) -> Optional[float]:
        return self.tracker.slip_estimate() if config.learner_model == 'observed' else None

    # inputs (each returns False when the input was dropped; reasons are counted)
    def on_game_state(self, x: np.ndarray, recv: float, stamp: Optional[float] = None,
                      header_stamp: Optional[float] = None) -> bool:
        """``recv``: arrival on the steady clock (freshness, silences); ``stamp``: arrival on
        the node clock (what a command answers when no operator frame carries a stamp);
        ``header_stamp``: the frame time a stamped game state carries (None: unstamped, joined
        by arrival; see :class:`~aioc_ros.online.demonstrations.DemonstrationSet`)."""
        with self._lock:
            ok = self.demonstrations.add_game_state(x, recv, stamp, header_stamp)
            self._sequence_starts()
            return ok

    def on_operator(self, stamp: float, pan_deg: float, recv: float,
                    arrival: Optional[float] = None) -> bool:
        """One operator frame; True when accepted or waiting for its game state. ``arrival``:
        its receipt by the middleware (the order markers are placed in)."""
        with self._lock:
            status = self.demonstrations.add_operator(stamp, pan_deg, recv, arrival)
            self._sequence_starts()
            return status is not None

    def _sequence_starts(self) -> None:
        # A sequence starts when its first frame is joined with its game state, which may be
        # on the game state's arrival: Adv_SL starts the camera at the operator's pan there.
        starts = self.demonstrations.take_starts()
        if starts and self.config.start_at_operator:
            self.tracker.reset(*starts[-1])

    def operator_streaming(self, now: float, within_s: float = 5.0) -> bool:
        """Whether an operator is streaming frames (the latest within ``within_s`` of ``now``,
        on the steady clock of ``recv``): then an instant is complete with its operator frame,
        which follows its game state. Seconds rather than ``stale_s``: between two sequences
        the operator pauses (the bags: 1 s), and the next sequence's first game state must
        still wait for its frame, or its command answers the game state's arrival time
        instead of the frame's stamp."""
        with self._lock:
            frame = self.demonstrations.latest_frame
        return frame is not None and now - frame[1] <= max(within_s, self.config.stale_s)

    def on_marker(self, text: str, recv: float, arrival: Optional[float] = None) -> bool:
        """A begin/end marker handed over at ``recv``; ``arrival``: its receipt by the
        middleware, which places it among the frames that carry theirs (None: placed now)."""
        with self._lock:
            return self.demonstrations.add_marker(text, recv, arrival)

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
                self.planner = camera_planner(c, after)
        return True

    # control (ticks)
    def pending_ticks(self) -> int:
        """Frames queued for a control tick (chosen by stamp) and not yet answered."""
        with self._lock:
            return len(self.demonstrations.ticks)

    def discard_ticks(self) -> None:
        """Forget the queued ticks (the node is not controlling: nothing answers them)."""
        with self._lock:
            self.demonstrations.ticks.clear()

    def control(self, now: float) -> Optional[Command]:
        """The command for the oldest queued tick, or None when there is nothing to answer.

        While operator frames stream, a tick answers a frame chosen by its header stamp
        (:class:`~aioc_ros.online.ticks.StampTicks`: each sequence's first frame, then one
        every ``1 / control_rate`` s of stamps), and its plan sees exactly the inputs up to that
        stamp: the game states of its sequence up to its frame, the camera state as of its
        stamp (:meth:`CameraTracker.current`), the plan of the tick before it. Ticks are queued
        and answered in stamp order, so a tick that runs late (a stall, a burst of frames)
        still answers its own frame, and the commands are the same whenever they are solved.
        Without an operator stream the latest game state is answered (its arrival on the node
        clock is the stamp), when it is not older than ``stale_s``.

        ``now`` is on the clock of the inputs' ``recv`` (the node uses the steady clock, so that
        silences and freshness are judged in real time whether or not sim time runs).

        The plan is solved outside the lock so that inputs keep flowing during a solve.
        """
        c = self.config
        # w, the window its features were fitted with and the forecast, as one triple: a
        # selection changes them together.
        w, window, forecast = self.learner.current_model()
        model = {'game_state_window': window, 'forecast': forecast}
        task = self.task
        frames = task.context_frames(model)
        with self._lock:
            d = self.demonstrations
            if d.ticks:
                tick = d.ticks[0]
                if not d.tick_ready(tick):
                    return None
                d.ticks.popleft()
                history, stamp, recv = tick.game_state_history(frames), tick.stamp, tick.recv
            else:
                recv = d.latest_game_recv
                frame = d.latest_frame
                if recv is None or now - recv > c.stale_s or d.game_state_is_stale or (
                        frame is not None and abs(frame[1] - recv) <= c.stale_s):
                    return None      # (while frames stream, their ticks are the commands)
                history = d.recent_game_state(frames)
                stamp = d.latest_game_stamp
            # The predictor: the learned forecast of X over the horizon (or X held), seen
            # through the window.
            x = task.horizon_context(None, history, c.horizon, model)
            state = self.tracker.current(stamp)
            planner = self.planner
        try:
            plan = planner.plan(None, state, w, x, stamp)
            fresh = True
        except Exception:          # keep the last good policy; the failure is counted
            self.solver_failures += 1
            plan = self.last_plan
            fresh = False
            if plan is None:
                return None
        with self._lock:
            if fresh:
                if self.tracker.superseded(plan):
                    # Its sequence ended while it waited or solved: it answers its own frame,
                    # and the next sequence's ticks plan from that sequence's reset.
                    self.superseded_plans += 1
                self.tracker.follow(plan)
                self.last_plan = plan
                self.plans += 1
                self._solve_times.append(plan.solve_time)
        k = 1 if fresh else int(np.clip(round((stamp - plan.stamp) * c.frame_rate) + 1, 1,
                                        plan.states.size - 1))
        out = plan.output
        return Command(stamp, float(out.positions[k, 0]), float(out.extras['velocity_deg_s'][k]),
                       plan, fresh, recv)

    def _settings_status(self) -> dict:
        """The settings in force (and whether fixed or chosen), and the last selection's
        validation losses (deg^2 per frame on the held-out demonstrations)."""
        st = self.learner.settings
        out = {}
        for name, key in SELECTABLE.items():
            out[f'settings/{key}'] = self.learner.in_force()[key]
            out[f'settings/{key}/source'] = 'fixed' if self.config.fixed(name) is not None \
                else ('chosen' if key in st else 'not yet chosen')
        if self.learner.in_force()['forecast'] == 'ridge' and 'forecast_lags' in st:
            # The structure validation chose for the ridge forecast of X (forecast.py).
            out['settings/forecast/lags'] = ' '.join(str(int(l)) for l in st['forecast_lags'])
            out['settings/forecast/advect'] = int(st.get('forecast_advect', 0))
            out['settings/forecast/ridge'] = float(st.get('forecast_ridge', float('nan')))
        v = st.get('validation')
        out['selection/demonstrations'] = int(st.get('selected_at', 0))
        if v:
            out.update(selection_status(v, f'{v["n_folds"]} folds: {v["n_validation"]} '
                                           f'scored, fits on {v["n_train"]}+'))
        return out

    def status(self) -> dict:
        """Figures for /diagnostics (``learning/settled``: everything received is learned and
        the last choice covers it all; ``selection/margin``: the runner-up's validation loss
        relative to the chosen one's, with its standard error)."""
        with self._lock:
            return {
                **self._planning_status(),
                'superseded_plans': self.superseded_plans,
                'ticks_pending': len(self.demonstrations.ticks),
                'ticks_dropped': self.demonstrations.ticks_dropped,
                **self._learning_status(),
                **self._settings_status(),
                'learner_slip': self.planner.task.learner_options['slip'],
                'observed_transitions': self.tracker.executed + self.tracker.slipped,
                **self._input_status(),
            }

