"""Persistence of an online learner, the camera's (OnlineAIOC) and any task's
(OnlineTaskAIOC): the journal of accepted demonstrations, the model file, and the restart that
reloads both and relearns what the model had not learned.

Guarantees: every accepted demonstration is journaled durably before any update uses
it; the model file (w, accumulator, updates, the journal entries learned, the settings, for a
task its name, and for the camera the ridge forecast's sums with their members' entry ids) is
rewritten atomically after each update; on start the journal is reloaded, the newest
``max_demonstrations`` form the learning set, what the model had not learned is relearned
(:meth:`JournaledLearning.relearn`), and entries that do not load are set aside and counted.
The forecast sums are restored, not recomputed (no design per demonstration at start-up, and
the forecast in force is the one before the restart, to the bit, as w is, until the update
that learns what was not learned); members that left the learning set since the save are read
back from the journal for that update to subtract, and sums that cannot be restored (a file
without them, a member gone) are summed afresh over the learning set. A model file or
journal of another task is refused (ForeignModel, ForeignJournal) and left as it is.
"""
from __future__ import annotations

import errno
import os
import threading
import time
from collections import deque
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..tasks.camera.forecast import ForecastGrams
from .journal import Journal, journal_folder
from .learner import UpdateReport
from .store import STATE_FORMAT, ForeignModel, Model, ModelStore, file_format, set_aside

# The journal's default budget (MB on disk: live entries and archive segments). A 6 s camera
# demonstration takes about 43 kB live; 200 in the learning set take under 10 MB.
JOURNAL_MAX_MB = 256.0


class JournaledLearning:
    """What both facades share: persistence, the hand-over of finished sequences, and the
    /diagnostics figures they have in common. The facade provides ``self.learner`` (with
    ``feature_names``, ``set_state``, ``add``, ``update``, ``close``, ``sequences``,
    ``entry_ids``, ``settings``, ``accumulator``, ``updates``, ``dropped``; the camera's also
    ``forecast_sums``, saved with the model, and ``set_state(forecast_grams=)``), ``self.config``
    (``learn``, ``max_demonstrations``), ``self.rejections``, ``self.demonstrations`` (a
    :class:`~aioc_ros.online.cutting.SequenceCutter`), ``self._lock`` and :meth:`_migrate`."""

    # The task name saved in the model file and checked on load (None: the camera node's).
    model_task: Optional[str] = None

    def _init_persistence(self, state_file: str, task=None,
                          journal_max_mb: float = JOURNAL_MAX_MB) -> None:
        # The model file (small, rewritten after each update) and the journal next to it (one
        # file per accepted demonstration, written when the demonstration closes; compacted
        # and pruned to journal_max_mb after each save).
        self.store = ModelStore(state_file) if state_file else None
        self.journal = Journal(journal_folder(state_file), task,
                               int(journal_max_mb * 1e6)) if state_file else None
        self.persistence = {'status': 'off' if not state_file else 'new', 'detail': ''}
        # What the start set aside ('error') or migrated ('info'), for the node to log.
        self.load_messages: List[Tuple[str, str]] = []
        self.journal_counts = {'loaded': 0, 'relearned': 0, 'set_aside': 0}
        self.relearn_pending = 0        # loaded demonstrations the saved model had not learned
        self.learned_through = 0        # journal entries up to this id have been learned
        self._journaled: Dict[int, Tuple[object, int]] = {}   # id(seq) -> (seq, entry)
        self._journal_lock = threading.Lock()
        self._journal_times: deque = deque(maxlen=600)
        self.model_save_seconds = 0.0
        self.last_report: Optional[UpdateReport] = None
        # Accepted demonstrations a full disk kept from the journal, oldest first: learned from
        # memory, written (in order, before any newer one) when space returns.
        self._unwritten: deque = deque()
        # Entry ids written late (the learner took them without one): protected from the
        # retention policy while they may still be in the learning set.
        self._late_ids: deque = deque(maxlen=max(1, int(self.config.max_demonstrations)))
        self._save_lock = threading.Lock()     # the learning thread's and a retry's saves
        self.disk_error = ''           # the last failed write, '' once everything is written
        self.save_pending = False      # the model file is older than the model in memory
        self.compaction = {'archived': 0, 'removed': 0, 'seconds': 0.0}

    def set_journal_budget(self, max_mb: float) -> None:
        """The journal's budget in MB (0: no limit); applied after the next model save."""
        if self.journal is not None:
            self.journal.max_bytes = int(max_mb * 1e6)

    def _migrate(self) -> Model:
        raise ValueError('the old single-file state (aioc_ros.online/1) is the camera\'s')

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
                    model, status = self.store.load(names, self.model_task), 'loaded'
            except ForeignModel:
                raise                 # another node's file: refused, and left as it is
            except ValueError as e:
                moved = set_aside(self.store.path)
                self.load_messages.append(
                    ('error', f'model file unreadable: {self.store.path}: {e}; moved to {moved}'))
                status = 'corrupt'
        learned = 0 if model is None else model.learned_through
        loaded = set_aside_count = 0
        entries = []
        # Only the learning set and what the model has not learned are read (the index).
        for kind, item in self.journal.load(self.config.max_demonstrations, learned):
            if kind == 'entry':
                loaded += 1
                entries.append(item)
            else:
                set_aside_count += 1
                self.load_messages.append(('error', f'journal entry set aside: {item}'))
        keep = entries[-self.config.max_demonstrations:]
        grams = self._restored_forecast(keep) if status == 'loaded' else None
        if model is None:
            K = len(names)
            model = Model(np.zeros(K), np.zeros(K))
        # (only a camera model file holds forecast sums: a task's learner never gets them)
        extra = {} if grams is None else {'forecast_grams': grams}
        self.learner.set_state(model.weights, model.accumulator, model.updates,
                               [e.sequence for e in keep], entry_ids=[e.id for e in keep],
                               settings=model.settings, **extra)
        self.learner.dropped = self.journal.entries - len(keep)
        self.learned_through = model.learned_through
        self.relearn_pending = sum(1 for e in keep if e.id > model.learned_through)
        self.journal_counts = {'loaded': loaded, 'relearned': 0, 'set_aside': set_aside_count}
        if status == 'new' and loaded:
            status = 'loaded'
        detail = self._journal_detail()
        if status == 'corrupt':
            detail = f'{self.load_messages[0][1]}; {detail}'
        self.persistence = {'status': status, 'detail': detail}

    def _restored_forecast(self, keep) -> Optional[ForecastGrams]:
        """The forecast sums saved with the model over their members: the loaded learning
        set's sequences, and (read from the journal) those that left it since the save; None
        when the file has none or they cannot be restored (then they are summed afresh)."""
        try:
            sums = self.store.load_forecast_sums()
            if sums is None:
                return None
            by_id = {e.id: e.sequence for e in keep}
            games = []
            for label in sums.labels:
                seq = by_id.get(label)
                if seq is None:          # left the learning set after the save
                    seq = self.journal.read(int(label)).sequence
                games.append(seq.game_state)
            return ForecastGrams.restored(sums, games)
        except ValueError as e:
            self.load_messages.append(('info', f'forecast sums not restored ({e}): summed '
                                               f'over the learning set'))
            return None

    def _journal_summary(self) -> str:
        n = self.journal_counts
        pending = f', {self.relearn_pending} to relearn' if self.relearn_pending else ''
        return (f'{n["loaded"]} loaded, {n["relearned"]} relearned, {n["set_aside"]} set '
                f'aside{pending}')

    def _journal_detail(self) -> str:
        return (f'journal: {self._journal_summary()}; {len(self.learner.sequences)} '
                f'demonstrations, {self.learner.updates} updates')

    def reject(self, topic: str, reason: str) -> None:
        self.rejections.add(topic, reason)

    def finished_sequences(self, now: float) -> list:
        """Sequences completed up to ``now``, for the worker's queue; while learning, each is
        journaled first (durable before any update uses it)."""
        with self._lock:
            done = self.demonstrations.poll(now)
        if self.config.learn:
            for seq in done:
                self.journal_sequence(seq)
        return done

    def journal_sequence(self, seq) -> Optional[int]:
        """Make one accepted demonstration durable (once; later calls return the same entry
        id); None without persistence, or when the write failed (a full disk: counted as
        ``demonstration/journal_failed``, reported in :attr:`disk_error`; the demonstration is
        kept in memory, still learned, and written by :meth:`retry_writes` when space
        returns)."""
        return self._journal(seq, learned=False)

    def _journal(self, seq, learned: bool) -> Optional[int]:
        if self.journal is None:
            return None
        with self._journal_lock:
            hit = self._journaled.pop(id(seq), None) if learned else self._journaled.get(id(seq))
            if hit is not None and hit[0] is seq:
                return hit[1]
            if any(s is seq for s in self._unwritten):
                return None
            # Older demonstrations waiting for disk space go first: ids keep their order.
            if self._unwritten and not self._write_unwritten():
                self._unwritten.append(seq)
                self.rejections.add('demonstration', 'journal_failed')
                return None
            start = time.perf_counter()
            try:
                entry = self.journal.append(seq)
            except OSError as e:
                self._disk_failed('journal write', e)
                self._unwritten.append(seq)
                self.rejections.add('demonstration', 'journal_failed')
                return None
            self._journal_times.append(time.perf_counter() - start)
            self.compaction['removed'] += self.journal.trim()
            if not learned:       # until the learner takes it (bounded by the work queue)
                self._journaled[id(seq)] = (seq, entry)
            return entry

    def _disk_failed(self, what: str, e: OSError) -> None:
        name = errno.errorcode.get(e.errno, str(e.errno)) if e.errno else type(e).__name__
        self.disk_error = f'{what} failed ({name}: {e.strerror or e}) at {time.strftime("%H:%M:%S")}'

    def _write_unwritten(self) -> bool:
        """Write the demonstrations a full disk kept in memory, oldest first (under
        _journal_lock); True when none is left."""
        while self._unwritten:
            seq = self._unwritten[0]
            try:
                entry = self.journal.append(seq)
            except OSError as e:
                self._disk_failed('journal write', e)
                return False
            self._unwritten.popleft()
            self._late_ids.append(entry)
            self._journaled[id(seq)] = (seq, entry)
        return True

    def retry_writes(self) -> bool:
        """Write what a full disk held back (journal entries first, then the model file);
        True when everything is on disk. The node calls it with each diagnostics tick."""
        if self.journal is None:
            return True
        with self._journal_lock:
            written = self._write_unwritten()
        if written and self.save_pending:
            self.save()
        if written and not self.save_pending:
            self.disk_error = ''
        return written and not self.save_pending

    @property
    def unwritten(self) -> int:
        """Accepted demonstrations in memory only (the disk was full)."""
        return len(self._unwritten)

    def save(self) -> None:
        """The model file (the demonstrations are already in the journal), then the journal's
        retention policy (:meth:`Journal.compact`). A full disk keeps the previous model file
        intact (atomic write) and the model in memory: :attr:`save_pending`, saved again by
        the next update or :meth:`retry_writes`."""
        if self.store is None:
            return
        with self._save_lock:
            self._save()

    def _save(self) -> None:
        start = time.perf_counter()
        try:
            self.store.save(Model(self.learner.current_weights(), self.learner.accumulator,
                                  self.learner.updates, self.learned_through,
                                  self.learner.settings), self.learner.feature_names,
                            self.model_task, getattr(self.learner, 'forecast_sums', None))
        except OSError as e:
            self._disk_failed('model save', e)
            self.save_pending = True
            self.persistence = {'status': 'save_failed',
                                'detail': f'{self.disk_error}; {self._journal_detail()}'}
            return
        self.save_pending = False
        self.model_save_seconds = time.perf_counter() - start
        self.persistence = {'status': 'saved', 'detail': self._journal_detail()}
        self.compact_journal()

    def compact_journal(self) -> None:
        """The journal's retention policy, after the model file that says what is learned:
        the learning set and unlearned entries are protected."""
        in_set = [e for e in list(self.learner.entry_ids) if e is not None]
        in_set += list(self._late_ids)
        protected_from = min(in_set) if in_set else self.learned_through + 1
        start = time.perf_counter()
        try:
            done = self.journal.compact(protected_from, self.learned_through)
        except OSError as e:
            self._disk_failed('journal compaction', e)
            return
        for message in done['set_aside']:
            self.journal_counts['set_aside'] += 1
            self.load_messages.append(('error', f'journal entry set aside: {message}'))
        if done['archived'] or done['removed']:
            self.compaction['archived'] += done['archived']
            self.compaction['removed'] += done['removed']
            self.compaction['seconds'] = time.perf_counter() - start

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

    def settle(self) -> Optional[UpdateReport]:
        """The quiet step of the schedule (:mod:`aioc_ros.online.schedule`): a last choice of
        settings on every demonstration and the fit on all of them with it; None when the
        model is settled already (or not learning). The node calls it when no demonstration
        has come for ``settle_after_s``; the offline replay after its last one."""
        if not self.config.learn or self.learner.settled:
            return None
        return self._update(self.learner.settle)

    @property
    def settled(self) -> bool:
        """Everything the learner received is learned and the last choice covers all of it."""
        return self.learner.settled

    def _update(self, step=None) -> Optional[UpdateReport]:
        report = (step or self.learner.update)()
        if report is None:
            return None
        self.last_report = report
        ids = [e for e in self.learner.entry_ids if e is not None]
        if ids:      # the learning set is learned; older entries had been, or left it unlearned
            self.learned_through = max(self.learned_through, max(ids))
        self.save()
        return report

    # /diagnostics figures both facades report (they keep ``plans``, ``_solve_times``,
    # ``_latencies``, ``last_plan`` with ``gap``/``iterations``, ``solver_failures`` and
    # ``demonstrations`` with ``frames_accepted``/``open_frames``)
    def note_latency(self, seconds: float) -> None:
        self._latencies.append(seconds)

    def _planning_status(self) -> dict:
        st = np.asarray(self._solve_times) if self._solve_times else np.zeros(1)
        lat = np.asarray(self._latencies) if self._latencies else np.zeros(1)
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
            'frames_accepted': self.demonstrations.frames_accepted,
            'open_sequence_frames': self.demonstrations.open_frames,
            'long_sequences_cut': self.demonstrations.long_sequences_cut,
            'clock_jumps_cut': self.demonstrations.clock_jumps_cut,
        }

    def _learning_status(self) -> dict:
        """The demonstration set, the journal and the last w update."""
        jt = np.asarray(self._journal_times) if self._journal_times else np.zeros(1)
        r = self.last_report
        return {
            'demonstrations': len(self.learner.sequences),
            'max_demonstrations': self.config.max_demonstrations,
            'demonstrations_dropped': self.learner.dropped,
            'journal': self._journal_summary(),
            'journal_entries': 0 if self.journal is None else self.journal.entries,
            'journal_archived': 0 if self.journal is None else self.journal.archived_entries,
            'journal_removed': self.compaction['removed'],
            'journal_mb': 0.0 if self.journal is None else self.journal.bytes / 1e6,
            'journal_max_mb': 0.0 if self.journal is None else self.journal.max_bytes / 1e6,
            'journal_over_budget': bool(self.journal is not None and self.journal.over_budget),
            'journal_unwritten': len(self._unwritten),
            'disk_error': self.disk_error,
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
            # that gap over max(1, |F|): how far the fit in force is from converged
            'update_relative_gap': float('nan') if r is None
            else r.max_gap / max(1.0, abs(r.objective)),
            'update_iterations': 0 if r is None else r.iterations,
            # the schedule (schedule.py): what the model in force is a function of
            'learning/settled': bool(self.learner.settled),
            'learning/received_demonstrations': int(self.learner.received),
            'learning/learned_demonstrations': int(self.learner.learned),
        }

    def _input_status(self) -> dict:
        """Persistence and the rejections of input, last on /diagnostics."""
        return {
            'persistence': self.persistence['status'],
            'persistence_detail': self.persistence['detail'],
            'rejected_total': self.rejections.total,
            **{f'rejected/{k}': v for k, v in sorted(self.rejections.snapshot().items())},
        }


def selection_status(validation: dict, split: str) -> dict:
    """The last choice of settings for /diagnostics: its validation loss, how the
    demonstrations were split (``split``), its cost, the runner-up and every candidate's
    loss."""
    return {'selection/loss': validation['loss'], 'selection/split': split,
            'selection/seconds': validation['seconds'], 'selection/fits': validation['fits'],
            **margin_status(validation),
            **{f'selection/loss/{k}': x for k, x in validation['losses'].items()}}


def margin_status(validation: dict) -> dict:
    """The runner-up of a choice and the margin to it, for /diagnostics (choices saved before
    they were kept have none)."""
    if not validation.get('runner_up'):
        return {}
    return {'selection/runner_up': validation['runner_up'],
            'selection/margin': float(validation['margin']),
            'selection/margin_se': float(validation['margin_se']),
            'selection/grown': ' '.join(validation.get('grown', [])) or 'none'}
