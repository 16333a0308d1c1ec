"""The journal of accepted demonstrations: one ``.npz`` per sequence, made durable as soon as the
sequence closes, before any update uses it; older ones compacted into compressed archive
segments, and the oldest segments removed when the journal exceeds its budget.

Layout (next to the model file ``learner.npz``)::

    learner.journal/
        00000201.npz              one accepted demonstration (game state, pan, name, rate)
        00000202.npz
        00000203.npz.corrupt-...  an entry that did not load, set aside for inspection
        archive/
            00000001-00000100_100.npz   entries 1..100 (100 of them), compressed, one file

Entry ids count up and are never reused, so "every entry up to id n" names exactly what the
model has learned (:attr:`aioc_ros.online.store.Model.learned_through`).

The index is the folder listing: entry ids are in the file names and a segment's name holds
the range and count of the ids it archives, so start-up lists two folders and reads only the
entries it needs (the learning set and what the model has not learned), however long the
journal is.

Retention (:meth:`Journal.compact`): an entry in the learning set (the newest ``keep``) or
not yet learned (id above ``learned_through``) is *protected*: never archived, never removed.
Once :data:`SEGMENT_ENTRIES` unprotected entries are live they are written into one
compressed segment, then their files are deleted. While the journal (live entries and
segments) is larger than its budget, the oldest segment is removed; when the protected
entries alone exceed it nothing is removed and :attr:`Journal.over_budget` says so.

Two entry formats: the camera's (:data:`JOURNAL_FORMAT`: game state and pan) and any task's
(:data:`TASK_JOURNAL_FORMAT`: a :class:`DemonstrationSequence` -- stamps, observations,
context -- with the task's name and its setting as the task's ``setting_arrays``, stored as
``setting/<key>``). A journal serves one task: an entry of another task (or of the other
format) is refused with :class:`ForeignJournal` before anything is set aside, since it is not
damaged, only in the wrong place.
"""
from __future__ import annotations

import os
import re
import threading
from dataclasses import dataclass
from typing import Dict, Iterator, List, Optional, Tuple, Union

import numpy as np

from ..tasks.camera.sequences import CameraSequence, N_GAME_FEATURES
from ..tasks import DemonstrationSequence, Task, TaskInputError
from .store import atomic_savez, fsync_folder, read_npz, set_aside

JOURNAL_FORMAT = 'aioc_ros.journal/1'
TASK_JOURNAL_FORMAT = 'aioc_ros.task_journal/1'
SEGMENT_FORMAT = 'aioc_ros.journal_segment/1'
ARCHIVE = 'archive'
# Entries per archive segment: one compressed write per this many demonstrations that left
# the learning set (a few MB), and few segments for the start-up to list.
SEGMENT_ENTRIES = 100
_SETTING = 'setting/'


class ForeignJournal(ValueError):
    """The journal holds another task's demonstrations (a state_file meant for another node)."""
_ENTRY = re.compile(r'^(\d{8})\.npz$')
_ANY_ID = re.compile(r'^\.?(\d{8})\.npz')      # entries, their temporary and set-aside files
_SEGMENT = re.compile(r'^(\d{8})-(\d{8})_(\d+)\.npz$')


def _size(path: str) -> int:
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


def _remove(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def _require(z: dict, keys) -> None:
    missing = [k for k in keys if k not in z]
    if missing:
        raise ValueError(f'KeyError: {missing[0]!r} is not in the entry')


def journal_folder(model_path: str) -> str:
    """The journal that goes with a model file: ``learner.npz`` -> ``learner.journal/``."""
    root, _ = os.path.splitext(os.fspath(model_path))
    return root + '.journal'


@dataclass(frozen=True)
class Entry:
    """One journaled demonstration."""

    id: int
    sequence: Union[CameraSequence, DemonstrationSequence]
    source: str = ''           # '' for the node's own; 'migrated:<k>' from the old state file


class Journal:
    """Folder of demonstrations, one atomically written file each, older ones in compressed
    archive segments.

    Only the index lives in memory (ids and file sizes): the sequences the learner uses are
    its own, and :meth:`load` reads the entries it needs from disk. ``max_bytes``: the budget
    of :meth:`compact` (0: no limit, nothing archived or removed).
    """

    def __init__(self, folder: str, task: Optional[Task] = None, max_bytes: int = 0,
                 segment_entries: int = SEGMENT_ENTRIES):
        """``task``: the task whose sequences this journal holds (None: the camera node's
        own format); ``segment_entries``: entries archived per segment."""
        self.folder = os.fspath(folder)
        self.archive = os.path.join(self.folder, ARCHIVE)
        self.task = task
        self.max_bytes = int(max_bytes)
        self.segment_entries = max(1, int(segment_entries))
        self.removed = 0            # entries removed by the retention policy since start
        self.over_budget = False    # the protected entries alone exceed the budget
        self._lock = threading.Lock()       # the index: appends and compaction on two threads
        os.makedirs(self.folder, exist_ok=True)
        names = os.listdir(self.folder)
        self._live: Dict[int, int] = {}     # live entry id -> bytes on disk
        for name in names:
            m = _ENTRY.match(name)
            if m:
                self._live[int(m.group(1))] = _size(os.path.join(self.folder, name))
        # (first id, last id, entries, bytes, file name), oldest first
        self._segments: List[Tuple[int, int, int, int, str]] = []
        if os.path.isdir(self.archive):
            for name in sorted(os.listdir(self.archive)):
                if name.startswith('.') and name.endswith('.tmp'):
                    _remove(os.path.join(self.archive, name))    # a compaction never renamed
                m = _SEGMENT.match(name)
                if m:
                    first, last, count = (int(g) for g in m.groups())
                    self._segments.append((first, last, count, _size(
                        os.path.join(self.archive, name)), name))
        # A compaction a crash interrupted after the segment's rename: its live copies go.
        for first, last, _c, _b, _n in self._segments:
            for entry_id in [e for e in self._live if first <= e <= last]:
                _remove(self.path(entry_id))
                del self._live[entry_id]
        ids = [int(m.group(1)) for m in map(_ANY_ID.match, names) if m]
        ids += [seg[1] for seg in self._segments]
        self.next_id = max(ids, default=0) + 1

    @property
    def entries(self) -> int:
        """Entries kept: live and archived."""
        return len(self._live) + sum(seg[2] for seg in self._segments)

    @property
    def live_entries(self) -> int:
        return len(self._live)

    @property
    def archived_entries(self) -> int:
        return sum(seg[2] for seg in self._segments)

    @property
    def bytes(self) -> int:
        """Bytes on disk: live entries and archive segments."""
        return sum(self._live.values()) + sum(seg[3] for seg in self._segments)

    def ids(self) -> List[int]:
        """Every kept entry id, oldest first (from the index: no file is read, except the id
        list of a segment with gaps, i.e. entries set aside before it was written)."""
        out: List[int] = []
        for seg in self._segments:
            full = seg[2] == seg[1] - seg[0] + 1
            out += list(range(seg[0], seg[1] + 1)) if full else self._segment_ids(seg)
        return out + sorted(self._live)

    def path(self, entry_id: int) -> str:
        return os.path.join(self.folder, f'{entry_id:08d}.npz')

    def _arrays(self, seq, source: str, entry_id: int) -> dict:
        if isinstance(seq, DemonstrationSequence):
            if self.task is None:
                raise TypeError('a task sequence needs a journal made with its task')
            setting = {_SETTING + k: np.asarray(v)
                       for k, v in self.task.setting_arrays(seq.setting).items()}
            return dict(format=np.asarray(TASK_JOURNAL_FORMAT),
                        task=np.asarray(self.task.name), id=np.asarray(entry_id),
                        name=np.asarray(seq.name), rate_hz=np.asarray(float(seq.rate_hz)),
                        stamps=np.asarray(seq.stamps, float),
                        observations=np.asarray(seq.observations, float),
                        context=np.asarray(seq.context, float), source=np.asarray(source),
                        **setting)
        return dict(format=np.asarray(JOURNAL_FORMAT), id=np.asarray(entry_id),
                    name=np.asarray(seq.name), rate_hz=np.asarray(float(seq.rate_hz)),
                    game_state=np.asarray(seq.game_state, float),
                    pan_deg=np.asarray(seq.pan_deg, float), source=np.asarray(source))

    def append(self, seq, source: str = '') -> int:
        """Write one demonstration durably; returns its entry id (once it is on disk). A
        failed write (OSError: the disk is full) leaves no file and uses no id."""
        with self._lock:
            entry_id = self.next_id
            atomic_savez(self.path(entry_id), **self._arrays(seq, source, entry_id))
            self.next_id += 1
            self._live[entry_id] = _size(self.path(entry_id))
            return entry_id

    # reading
    def _owner(self, z: dict) -> Optional[Tuple[str, str]]:
        """``(format, task)`` of an entry's arrays (the camera format's task is 'camera');
        None when it has neither format (then :meth:`read` says why and it is set aside)."""
        fmt = str(z['format']) if 'format' in z else ''
        if fmt == JOURNAL_FORMAT:
            return fmt, 'camera'
        if fmt == TASK_JOURNAL_FORMAT and 'task' in z:
            return fmt, str(z['task'])
        return None

    def _check_owner(self, entry_id: int, z: dict) -> None:
        owner = self._owner(z)
        mine = (JOURNAL_FORMAT, 'camera') if self.task is None else \
            (TASK_JOURNAL_FORMAT, self.task.name)
        if owner is not None and owner != mine:
            raise ForeignJournal(
                f'{self.folder}: entry {entry_id:08d} holds a demonstration of the '
                f'{owner[1]!r} task ({owner[0]}), this learner runs {mine[1]!r} ({mine[0]}): '
                f'point state_file elsewhere (the journal is left as it is)')

    def _live_arrays(self, entry_id: int) -> dict:
        """Every array of a live entry; ValueError when the file does not read."""
        try:
            with np.load(self.path(entry_id), allow_pickle=False) as z:
                return {k: np.asarray(z[k]) for k in z.files}
        except Exception as e:     # zipfile.BadZipFile, OSError, EOFError, ValueError
            raise ValueError(f'{type(e).__name__}: {e}') from e

    def read(self, entry_id: int) -> Entry:
        """One entry (live or archived); raises ValueError when it is not a valid one."""
        if entry_id in self._live:
            return self._parse(entry_id, self._live_arrays(entry_id))
        for seg in self._segments:
            if seg[0] <= entry_id <= seg[1]:
                return self._parse(entry_id, self._segment_arrays(seg, [entry_id])[entry_id])
        raise ValueError(f'entry {entry_id:08d} is not in the journal')

    def _parse(self, entry_id: int, z: dict) -> Entry:
        if self.task is not None:
            return self._parse_task(entry_id, z)
        _require(z, ['format', 'id', 'name', 'rate_hz', 'game_state', 'pan_deg', 'source'])
        if str(z['format']) != JOURNAL_FORMAT:
            raise ValueError(f'format {str(z["format"])!r}, expected {JOURNAL_FORMAT!r}')
        if int(z['id']) != entry_id:
            raise ValueError(f'holds entry {int(z["id"])}, not {entry_id}')
        X, pan = np.asarray(z['game_state'], float), np.asarray(z['pan_deg'], float)
        if X.ndim != 2 or X.shape[1] != N_GAME_FEATURES or pan.shape != (X.shape[0],) \
                or not (np.all(np.isfinite(X)) and np.all(np.isfinite(pan))):
            raise ValueError('game state and pan: wrong shapes or not finite')
        seq = CameraSequence(X, pan, rate_hz=float(z['rate_hz']), name=str(z['name']))
        return Entry(entry_id, seq, str(z['source']))

    def _parse_task(self, entry_id: int, z: dict) -> Entry:
        _require(z, ['format', 'task', 'id', 'name', 'rate_hz', 'stamps', 'observations',
                     'context', 'source'])
        if str(z['format']) != TASK_JOURNAL_FORMAT:
            raise ValueError(f'format {str(z["format"])!r}, expected {TASK_JOURNAL_FORMAT!r}')
        if int(z['id']) != entry_id:
            raise ValueError(f'holds entry {int(z["id"])}, not {entry_id}')
        stamps, obs, ctx = (np.asarray(z[k], float) for k in ('stamps', 'observations',
                                                              'context'))
        T = stamps.shape[0] if stamps.ndim == 1 else -1
        if T < 1 or obs.ndim != 2 or obs.shape[0] != T or ctx.ndim != 2 or ctx.shape[0] != T \
                or not all(np.all(np.isfinite(a)) for a in (stamps, obs, ctx)):
            raise ValueError('stamps, observations and context: wrong shapes or not finite')
        try:
            arrays = {k[len(_SETTING):]: v for k, v in z.items() if k.startswith(_SETTING)}
            setting = self.task.setting_from_arrays(arrays)
        except TaskInputError as e:
            raise ValueError(f'setting: {e}') from e
        except Exception as e:      # a setting that does not build
            raise ValueError(f'setting: {type(e).__name__}: {e}') from e
        seq = DemonstrationSequence(str(z['name']), stamps, obs, ctx, setting,
                                    float(z['rate_hz']))
        return Entry(entry_id, seq, str(z['source']))

    def load(self, newest: Optional[int] = None,
             learned_through: int = 0) -> Iterator[Tuple[str, object]]:
        """The entries a learner starts from, in id order, as ``('entry', Entry)``: the
        ``newest`` ones (None: every one) and every live one above ``learned_through``. An
        entry that does not load and a temporary file left by a write that never finished are
        set aside (renamed ``.corrupt-<time>``) and yielded as ``('set_aside', message)``;
        then the next older entry is read in its place. Older entries are not read."""
        names = sorted(os.listdir(self.folder))
        ids = self.ids()
        first = 0 if newest is None else max(0, len(ids) - int(newest))
        older = ids[:first]
        wanted = sorted(set(ids[first:]) | {e for e in self._live if e > learned_through})
        # Another task's journal is refused whole, before anything is moved.
        live: Dict[int, Union[dict, ValueError]] = {}
        for entry_id in wanted:
            if entry_id in self._live:
                try:
                    live[entry_id] = self._live_arrays(entry_id)
                    self._check_owner(entry_id, live[entry_id])
                except ForeignJournal:
                    raise
                except ValueError as e:
                    live[entry_id] = e
        for name in names:
            if name.startswith('.') and name.endswith('.tmp'):
                moved = set_aside(os.path.join(self.folder, name))
                yield 'set_aside', f'{name}: a write that did not finish; moved to {moved}'
        out: List[Entry] = []
        while wanted:
            entry_id = wanted.pop()
            try:
                z = live.pop(entry_id, None)
                if isinstance(z, ValueError):
                    raise z
                if z is None and entry_id in self._live:
                    z = self._live_arrays(entry_id)
                    self._check_owner(entry_id, z)
                out.append(self._parse(entry_id, z) if z is not None else self.read(entry_id))
            except ForeignJournal:
                raise
            except ValueError as e:
                yield 'set_aside', f'{entry_id:08d}: {e}; moved to {self._set_aside(entry_id)}'
                if older:        # the learning set keeps its size: the next older one
                    wanted.insert(0, older.pop())
        for entry in sorted(out, key=lambda e: e.id):
            yield 'entry', entry

    def _set_aside(self, entry_id: int) -> str:
        """Move a live entry (or the segment holding an archived one) out of the index."""
        with self._lock:
            if entry_id in self._live:
                del self._live[entry_id]
                return set_aside(self.path(entry_id))
            for k, seg in enumerate(self._segments):
                if seg[0] <= entry_id <= seg[1]:
                    del self._segments[k]
                    return set_aside(os.path.join(self.archive, seg[4]))
        return '(gone)'

    # archive segments
    def _segment_arrays(self, seg, entry_ids) -> Dict[int, dict]:
        path = os.path.join(self.archive, seg[4])
        try:
            with np.load(path, allow_pickle=False) as z:
                out: Dict[int, dict] = {}
                for entry_id in entry_ids:
                    prefix = f'{entry_id:08d}/'
                    out[entry_id] = {k[len(prefix):]: np.asarray(z[k]) for k in z.files
                                     if k.startswith(prefix)}
                return out
        except Exception as e:
            raise ValueError(f'{seg[4]}: {type(e).__name__}: {e}') from e

    def _segment_ids(self, seg) -> List[int]:
        try:
            return [int(i) for i in read_npz(os.path.join(self.archive, seg[4]), ['ids'])['ids']]
        except ValueError:
            return []

    def compact(self, protected_from: int, learned_through: int) -> dict:
        """Apply the retention policy: live entries older than id ``protected_from`` (the
        oldest of the learning set) and learned (id up to ``learned_through``) are archived
        ``segment_entries`` at a time; then, over the budget, the oldest segments are
        removed. Without a budget nothing is done. Returns what it did (``archived``,
        ``removed``, ``set_aside`` messages); an OSError (a full disk) leaves every file as it
        was and propagates."""
        done = {'archived': 0, 'removed': 0, 'set_aside': []}
        if self.max_bytes <= 0:
            return done
        limit = min(int(protected_from), int(learned_through) + 1)
        while True:
            with self._lock:
                old = sorted(e for e in self._live if e < limit)
            if not old or (len(old) < self.segment_entries and self.bytes <= self.max_bytes):
                break
            batch = old[:self.segment_entries]
            arrays, ok = {'format': np.asarray(SEGMENT_FORMAT)}, []
            for entry_id in batch:
                try:
                    z = self._live_arrays(entry_id)
                    self._parse(entry_id, z)
                except ValueError as e:
                    done['set_aside'].append(
                        f'{entry_id:08d}: {e}; moved to {self._set_aside(entry_id)}')
                    continue
                arrays.update({f'{entry_id:08d}/{k}': v for k, v in z.items()})
                ok.append(entry_id)
            if not ok:
                continue
            arrays['ids'] = np.asarray(ok, np.int64)
            name = f'{ok[0]:08d}-{ok[-1]:08d}_{len(ok)}.npz'
            path = os.path.join(self.archive, name)
            atomic_savez(path, compress=True, **arrays)
            with self._lock:
                self._segments.append((ok[0], ok[-1], len(ok), _size(path), name))
                self._segments.sort()
                for entry_id in ok:
                    _remove(self.path(entry_id))
                    del self._live[entry_id]
            fsync_folder(self.folder)
            done['archived'] += len(ok)
        with self._lock:
            done['removed'] = self._trim()
            self.over_budget = self.bytes > self.max_bytes
        return done

    def trim(self) -> int:
        """The budget between compactions (after an append): while the journal is larger
        than its budget its oldest segments go, as :meth:`compact` removes them (nothing is
        written, so it is cheap enough for the thread that journals). Without it the entries
        accepted while an update runs (protected: not yet learned) took the journal over its
        budget by their size until the next compaction. Returns the entries removed."""
        if self.max_bytes <= 0:
            return 0
        with self._lock:
            return self._trim()

    def _trim(self) -> int:
        removed = 0
        while self._segments and self.bytes > self.max_bytes:
            first, last, count, _b, name = self._segments.pop(0)
            _remove(os.path.join(self.archive, name))
            self.removed += count
            removed += count
        return removed

    def migrated_sources(self) -> dict:
        """``{source: id}`` of the entries migrated from the old state file (so that a
        migration interrupted by a crash resumes instead of journaling twice)."""
        out = {}
        for name in sorted(os.listdir(self.folder)):
            m = _ENTRY.match(name)
            if m:
                try:
                    source = str(read_npz(os.path.join(self.folder, name), ['source'])['source'])
                except ValueError:
                    continue
                if source:
                    out[source] = int(m.group(1))
        return out
