"""The journal of accepted demonstrations: one ``.npz`` per sequence, made durable as soon as the
sequence closes, before any update uses it.

Layout (next to the model file ``learner.npz``)::

    learner.journal/
        00000001.npz              one accepted demonstration (game state, pan, name, rate)
        00000002.npz
        00000003.npz.corrupt-...  an entry that did not load, set aside for inspection

Entry ids count up and are never reused, so "every entry up to id n" names exactly what the
model has learned (:attr:`aioc_ros.online.store.Model.learned_through`).
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Iterator, Tuple

import numpy as np

from ..data.sequences import CameraSequence, N_GAME_FEATURES
from .store import atomic_savez, read_npz, set_aside

JOURNAL_FORMAT = 'aioc_ros.journal/1'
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
    sequence: CameraSequence
    source: str = ''           # '' for the node's own; 'migrated:<k>' from the old state file


class Journal:
    """Append-only folder of demonstrations, one atomically written file each.

    Only counters live in memory (the next id, the number of entries): the sequences the
    learner uses are its own, and :meth:`load` streams the entries from disk.
    """

    def __init__(self, folder: str):
        self.folder = os.fspath(folder)
        os.makedirs(self.folder, exist_ok=True)
        ids = [int(m.group(1)) for m in map(_ANY_ID.match, os.listdir(self.folder)) if m]
        self.next_id = max(ids, default=0) + 1
        self.entries = sum(1 for f in os.listdir(self.folder) if _ENTRY.match(f))

    def path(self, entry_id: int) -> str:
        return os.path.join(self.folder, f'{entry_id:08d}.npz')

    def append(self, seq: CameraSequence, source: str = '') -> int:
        """Write one demonstration durably; returns its entry id (once it is on disk)."""
        entry_id = self.next_id
        atomic_savez(self.path(entry_id), format=np.asarray(JOURNAL_FORMAT),
                     id=np.asarray(entry_id), name=np.asarray(seq.name),
                     rate_hz=np.asarray(float(seq.rate_hz)),
                     game_state=np.asarray(seq.game_state, float),
                     pan_deg=np.asarray(seq.pan_deg, float), source=np.asarray(source))
        self.next_id += 1
        self.entries += 1
        return entry_id

    def read(self, entry_id: int) -> Entry:
        """One entry; raises ValueError when it is not a valid one."""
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

    def load(self) -> Iterator[Tuple[str, object]]:
        """Every entry in id order, as ``('entry', Entry)``; an entry that does not load and a
        temporary file left by a write that never finished are set aside (renamed
        ``.corrupt-<time>``) and yielded as ``('set_aside', message)``."""
        names = sorted(os.listdir(self.folder))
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
