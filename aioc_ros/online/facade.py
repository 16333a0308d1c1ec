"""OnlineAIOC: demonstration set, learner, planner, tracker and store behind the few calls the
node makes."""
from __future__ import annotations

import math
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..data.sequences import CameraSequence, PAN_MAX_DEG, PAN_MIN_DEG
from .config import SELECTABLE, LearnerConfig
from .demonstrations import DemonstrationSet
from .journal import Journal, journal_folder
from .learner import OnlineLearner, UpdateReport
from .planner import Plan, RecedingHorizonPlanner, game_state_ahead
from .rejections import Rejections
from .store import STATE_FORMAT, Model, ModelStore, StateStore, file_format, set_aside
from .tracker import CameraTracker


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
        # The model file (small, rewritten after each update) and the journal next to it (one
        # file per accepted demonstration, written when the demonstration closes).
        self.store = ModelStore(state_file) if state_file else None
        self.journal = Journal(journal_folder(state_file)) if state_file else None
        self.persistence = {'status': 'off' if not state_file else 'new', 'detail': ''}
        # What the start set aside ('error') or migrated ('info'), for the node to log.
        self.load_messages: List[Tuple[str, str]] = []
        self.journal_counts = {'loaded': 0, 'relearned': 0, 'set_aside': 0}
        self.relearn_pending = 0        # loaded demonstrations the saved model had not learned
        self.learned_through = 0        # journal entries up to this id have been learned
        self._journaled: Dict[int, Tuple[CameraSequence, int]] = {}   # id(seq) -> (seq, entry)
        self._journal_lock = threading.Lock()
        self._journal_times: deque = deque(maxlen=600)
        self.model_save_seconds = 0.0
        self.last_plan: Optional[Plan] = None
        self.last_report: Optional[UpdateReport] = None
        self.solver_failures = 0
        self.superseded_plans = 0      # solved across a sequence start, not published
        self.plans = 0
        self._solve_times: deque = deque(maxlen=600)
        self._latencies: deque = deque(maxlen=600)
        if self.store is not None:
            self._load()

    def close(self) -> None:
        """Release the update process and abandon an update in progress (the node calls this
        on shutdown)."""
        self.learner.close()

    # persistence
    def _load(self) -> None:
        """The saved model, then every journaled demonstration (the newest
        ``max_demonstrations`` form the learning set); what does not load is set aside."""
        names = self.learner.feature_names
        model, status = None, 'new'
        stale = self.store.remove_temporaries()
        if stale:
            self.load_messages.append(('info', f'removed {stale} temporary file(s) of model saves '
                                               f'a crash interrupted (the model is intact)'))
        if os.path.exists(self.store.path):
            try:
                if file_format(self.store.path) == STATE_FORMAT:
                    model, status = self._migrate(), 'migrated'
                else:
                    model, status = self.store.load(names), 'loaded'
            except ValueError as e:
                moved = set_aside(self.store.path)
                self.load_messages.append(
                    ('error', f'model file unreadable: {self.store.path}: {e}; moved to {moved}'))
                status = 'corrupt'
        keep: deque = deque(maxlen=self.config.max_demonstrations)
        loaded = set_aside_count = 0
        for kind, item in self.journal.load():
            if kind == 'entry':
                loaded += 1
                keep.append(item)
            else:
                set_aside_count += 1
                self.load_messages.append(('error', f'journal entry set aside: {item}'))
        if model is None:
            K = len(names)
            model = Model(np.zeros(K), np.zeros(K))
        self.learner.set_state(model.weights, model.accumulator, model.updates,
                               [e.sequence for e in keep], entry_ids=[e.id for e in keep],
                               settings=model.settings)
        self.learner.dropped = loaded - len(keep)
        self.learned_through = model.learned_through
        self.relearn_pending = sum(1 for e in keep if e.id > model.learned_through)
        self.journal_counts = {'loaded': loaded, 'relearned': 0, 'set_aside': set_aside_count}
        if status == 'new' and loaded:
            status = 'loaded'
        detail = self._journal_detail()
        if status == 'corrupt':
            detail = f'{self.load_messages[0][1]}; {detail}'
        self.persistence = {'status': status, 'detail': detail}

    def _journal_summary(self) -> str:
        n = self.journal_counts
        pending = f', {self.relearn_pending} to relearn' if self.relearn_pending else ''
        return (f'{n["loaded"]} loaded, {n["relearned"]} relearned, {n["set_aside"]} set '
                f'aside{pending}')

    def _journal_detail(self) -> str:
        return (f'journal: {self._journal_summary()}; {len(self.learner.sequences)} '
                f'demonstrations, {self.learner.updates} updates')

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

    def journal_sequence(self, seq: CameraSequence) -> Optional[int]:
        """Make one accepted demonstration durable (once; later calls return the same entry
        id); None without persistence, or when the write failed (disk full: counted as
        ``demonstration/journal_failed``; the demonstration is still learned)."""
        try:
            return self._journal(seq, learned=False)
        except OSError:
            self.rejections.add('demonstration', 'journal_failed')
            return None

    def _journal(self, seq: CameraSequence, learned: bool) -> Optional[int]:
        if self.journal is None:
            return None
        with self._journal_lock:
            hit = self._journaled.pop(id(seq), None) if learned else self._journaled.get(id(seq))
            if hit is not None and hit[0] is seq:
                return hit[1]
            start = time.perf_counter()
            entry = self.journal.append(seq)
            self._journal_times.append(time.perf_counter() - start)
            if not learned:       # until the learner takes it (bounded by the work queue)
                self._journaled[id(seq)] = (seq, entry)
            return entry

    def save(self) -> None:
        """The model file (the demonstrations are already in the journal)."""
        if self.store is not None:
            start = time.perf_counter()
            self.store.save(Model(self.learner.current_weights(), self.learner.accumulator,
                                  self.learner.updates, self.learned_through,
                                  self.learner.settings), self.learner.feature_names)
            self.model_save_seconds = time.perf_counter() - start
            self.persistence = {'status': 'saved', 'detail': self._journal_detail()}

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
        """Sequences completed up to ``now``, for the worker's queue; while learning, each is
        journaled first (durable before any update uses it)."""
        with self._lock:
            done = self.demonstrations.poll(now)
        if self.config.learn:
            for seq in done:
                self.journal_sequence(seq)
        return done

    # learning (worker thread)
    def learn(self, seq) -> Optional[UpdateReport]:
        """Add one demonstration (or a list of them; each journaled first if it is not yet)
        and update w once; saves the model after it."""
        if not self.config.learn:
            return None
        for s in (seq if isinstance(seq, (list, tuple)) else [seq]):
            self.learner.add(s, self._journal(s, learned=True))
        return self._update()

    def relearn(self) -> Optional[UpdateReport]:
        """One update for the journaled demonstrations the saved model had not learned (the
        node's learning thread calls it first); None when there are none."""
        if not (self.relearn_pending and self.config.learn):
            return None
        report = self._update()
        self.journal_counts['relearned'] += self.relearn_pending
        self.relearn_pending = 0
        self.persistence['detail'] = self._journal_detail()
        return report

    def _update(self) -> Optional[UpdateReport]:
        report = self.learner.update()
        self.last_report = report
        ids = [e for e in self.learner.entry_ids if e is not None]
        if ids:      # the learning set is learned; older entries had been, or left it unlearned
            self.learned_through = max(self.learned_through, max(ids))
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
        # w, the window its features were fitted with and the forecast, as one triple: a
        # selection changes them together.
        w, window, forecast = self.learner.current_model()
        with self._lock:
            recv = self.demonstrations.latest_game_recv
            history = self.demonstrations.recent_game_state(max(window, forecast.history_frames))
            if history is None or recv is None or now - recv > c.stale_s \
                    or self.demonstrations.game_state_is_stale:
                return None
            # The predictor: the learned forecast of X over the horizon (or X held), seen
            # through the window.
            x = game_state_ahead(history, window, forecast)
            frame = self.demonstrations.latest_frame
            # Answer the frame's own stamp when the operator stream is live (exact frame time),
            # else the game state's receive time.
            stamp = frame[0] if frame is not None and abs(frame[1] - recv) <= c.stale_s \
                else self.demonstrations.latest_game_stamp
            state = self.tracker.current(stamp)
            planner = self.planner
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

    def _settings_status(self) -> dict:
        """The settings in force (and whether fixed or chosen), and the last selection's
        validation losses (deg^2 per frame on the held-out demonstrations)."""
        st = self.learner.settings
        out = {}
        for name, key in SELECTABLE.items():
            out[f'settings/{key}'] = self.learner.in_force()[key]
            out[f'settings/{key}/source'] = 'fixed' if self.config.fixed(name) is not None \
                else ('chosen' if key in st else 'not yet chosen')
        v = st.get('validation')
        out['selection/demonstrations'] = int(st.get('selected_at', 0))
        if v:
            out['selection/loss'] = v['loss']
            out['selection/split'] = (f'{v["n_folds"]} folds: {v["n_validation"]} scored, '
                                      f'fits on {v["n_train"]}+')
            out['selection/seconds'] = v['seconds']
            out['selection/fits'] = v['fits']
            out.update({f'selection/loss/{k}': x for k, x in v['losses'].items()})
        return out

    def note_latency(self, seconds: float) -> None:
        self._latencies.append(seconds)

    def status(self) -> dict:
        """Figures for /diagnostics."""
        with self._lock:
            st = np.asarray(self._solve_times) if self._solve_times else np.zeros(1)
            lat = np.asarray(self._latencies) if self._latencies else np.zeros(1)
            r = self.last_report
            p = self.last_plan
            c = self.config
            jt = np.asarray(self._journal_times) if self._journal_times else np.zeros(1)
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
                'max_demonstrations': c.max_demonstrations,
                'demonstrations_dropped': self.learner.dropped,
                'journal': self._journal_summary(),
                'journal_entries': 0 if self.journal is None else self.journal.entries,
                'journal_loaded': self.journal_counts['loaded'],
                'journal_relearned': self.journal_counts['relearned'],
                'journal_set_aside': self.journal_counts['set_aside'],
                'journal_to_relearn': self.relearn_pending,
                'learned_through_entry': self.learned_through,
                'journal_write_ms': 1e3 * float(np.median(jt)),
                'model_save_ms': 1e3 * self.model_save_seconds,
                'updates': self.learner.updates,
                'demonstrations_used': 0 if r is None else r.demonstrations_used,
                'update_seconds': 0.0 if r is None else r.seconds,
                'update_objective': float('nan') if r is None else r.objective,
                'update_gradient_norm': float('nan') if r is None else r.gradient_norm,
                'update_max_gap': float('nan') if r is None else r.max_gap,
                'update_iterations': 0 if r is None else r.iterations,
                **self._settings_status(),
                'learner_slip': self.planner.learner_options['slip'],
                'observed_transitions': self.tracker.executed + self.tracker.slipped,
                'persistence': self.persistence['status'],
                'persistence_detail': self.persistence['detail'],
                'rejected_total': self.rejections.total,
                **{f'rejected/{k}': v for k, v in sorted(self.rejections.snapshot().items())},
            }
