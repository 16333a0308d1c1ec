"""The journal of accepted demonstrations: one ``.npz`` per sequence, made durable as soon as the
sequence closes, before any update uses it.

Layout (next to the model file ``learner.npz``)::

    learner.journal/
        00000001.npz              one accepted demonstration (game state, pan, name, rate)
        00000002.npz
        00000003.npz.corrupt-...  an entry that did not load, set aside for inspection

Entry ids count up and are never reused, so "every entry up to id n" names exactly what the
model has learned (:attr:`aioc_ros.online.store.Model.learned_through`).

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
from dataclasses import dataclass
from typing import Iterator, Optional, Tuple, Union

import numpy as np

from ..data.sequences import CameraSequence, N_GAME_FEATURES
from ..tasks import DemonstrationSequence, Task, TaskInputError
from .store import atomic_savez, read_npz, set_aside

JOURNAL_FORMAT = 'aioc_ros.journal/1'
TASK_JOURNAL_FORMAT = 'aioc_ros.task_journal/1'
_SETTING = 'setting/'


class ForeignJournal(ValueError):
    """The journal holds another task's demonstrations (a state_file meant for another node)."""
_ENTRY = re.compile(r'^(\d{8})\.npz$')
_ANY_ID = re.compile(r'^\.?(\d{8})\.npz')      # entries, their temporary and set-aside files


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
    """Append-only folder of demonstrations, one atomically written file each.

    Only counters live in memory (the next id, the number of entries): the sequences the
    learner uses are its own, and :meth:`load` streams the entries from disk.
    """

    def __init__(self, folder: str, task: Optional[Task] = None):
        """``task``: the task whose sequences this journal holds (None: the camera node's
        own format)."""
        self.folder = os.fspath(folder)
        self.task = task
        os.makedirs(self.folder, exist_ok=True)
        ids = [int(m.group(1)) for m in map(_ANY_ID.match, os.listdir(self.folder)) if m]
        self.next_id = max(ids, default=0) + 1
        self.entries = sum(1 for f in os.listdir(self.folder) if _ENTRY.match(f))

    def path(self, entry_id: int) -> str:
        return os.path.join(self.folder, f'{entry_id:08d}.npz')

    def append(self, seq, source: str = '') -> int:
        """Write one demonstration durably; returns its entry id (once it is on disk)."""
        entry_id = self.next_id
        if isinstance(seq, DemonstrationSequence):
            if self.task is None:
                raise TypeError('a task sequence needs a journal made with its task')
            setting = {_SETTING + k: np.asarray(v)
                       for k, v in self.task.setting_arrays(seq.setting).items()}
            atomic_savez(self.path(entry_id), format=np.asarray(TASK_JOURNAL_FORMAT),
                         task=np.asarray(self.task.name), id=np.asarray(entry_id),
                         name=np.asarray(seq.name), rate_hz=np.asarray(float(seq.rate_hz)),
                         stamps=np.asarray(seq.stamps, float),
                         observations=np.asarray(seq.observations, float),
                         context=np.asarray(seq.context, float), source=np.asarray(source),
                         **setting)
            self.next_id += 1
            self.entries += 1
            return entry_id
        atomic_savez(self.path(entry_id), format=np.asarray(JOURNAL_FORMAT),
                     id=np.asarray(entry_id), name=np.asarray(seq.name),
                     rate_hz=np.asarray(float(seq.rate_hz)),
                     game_state=np.asarray(seq.game_state, float),
                     pan_deg=np.asarray(seq.pan_deg, float), source=np.asarray(source))
        self.next_id += 1
        self.entries += 1
        return entry_id

    def _owner(self, entry_id: int) -> Optional[Tuple[str, str]]:
        """``(format, task)`` of an entry (the camera format's task is 'camera'); None when
        unreadable (then :meth:`read` says why and it is set aside)."""
        try:
            fmt = str(read_npz(self.path(entry_id), ['format'])['format'])
            if fmt == JOURNAL_FORMAT:
                return fmt, 'camera'
            if fmt == TASK_JOURNAL_FORMAT:
                return fmt, str(read_npz(self.path(entry_id), ['task'])['task'])
        except ValueError:
            pass
        return None

    def _check_owner(self, entry_id: int) -> None:
        owner = self._owner(entry_id)
        mine = (JOURNAL_FORMAT, 'camera') if self.task is None else \
            (TASK_JOURNAL_FORMAT, self.task.name)
        if owner is not None and owner != mine:
            raise ForeignJournal(
                f'{self.folder}: entry {entry_id:08d} holds a demonstration of the '
                f'{owner[1]!r} task ({owner[0]}), this learner runs {mine[1]!r} ({mine[0]}): '
                f'point state_file elsewhere (the journal is left as it is)')

    def read(self, entry_id: int) -> Entry:
        """One entry; raises ValueError when it is not a valid one."""
        if self.task is not None:
            return self._read_task(entry_id)
        z = read_npz(self.path(entry_id), ['format', 'id', 'name', 'rate_hz', 'game_state',
                                           'pan_deg', 'source'])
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

    def _read_task(self, entry_id: int) -> Entry:
        path = self.path(entry_id)
        z = read_npz(path, ['format', 'task', 'id', 'name', 'rate_hz', 'stamps', 'observations',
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
            with np.load(path, allow_pickle=False) as f:
                arrays = {k[len(_SETTING):]: np.asarray(f[k]) for k in f.files
                          if k.startswith(_SETTING)}
            setting = self.task.setting_from_arrays(arrays)
        except TaskInputError as e:
            raise ValueError(f'setting: {e}') from e
        except Exception as e:      # a damaged archive member, a setting that does not build
            raise ValueError(f'setting: {type(e).__name__}: {e}') from e
        seq = DemonstrationSequence(str(z['name']), stamps, obs, ctx, setting,
                                    float(z['rate_hz']))
        return Entry(entry_id, seq, str(z['source']))

    def load(self) -> Iterator[Tuple[str, object]]:
        """Every entry in id order, as ``('entry', Entry)``; an entry that does not load and a
        temporary file left by a write that never finished are set aside (renamed
        ``.corrupt-<time>``) and yielded as ``('set_aside', message)``."""
        names = sorted(os.listdir(self.folder))
        # Another task's journal is refused whole, before anything is moved.
        for name in names:
            m = _ENTRY.match(name)
            if m:
                self._check_owner(int(m.group(1)))
        for name in names:
            if name.startswith('.') and name.endswith('.tmp'):
                moved = set_aside(os.path.join(self.folder, name))
                yield 'set_aside', f'{name}: a write that did not finish; moved to {moved}'
        for name in names:
            m = _ENTRY.match(name)
            if not m:
                continue
            entry_id = int(m.group(1))
            try:
                entry = self.read(entry_id)
            except ValueError as e:
                moved = set_aside(self.path(entry_id))
                self.entries -= 1
                yield 'set_aside', f'{name}: {e}; moved to {moved}'
                continue
            yield 'entry', entry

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
