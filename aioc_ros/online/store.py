"""The learner's model (w, AdaGrad accumulator, update count, the journal entries it has
learned, settings, and the camera's ridge forecast sums) in one .npz written atomically; and
the reader of the old single-file state (``aioc_ros.online/1``), kept to migrate it into the
journal once."""
from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..tasks.camera.forecast import GramSums
from ..tasks.camera.sequences import CameraSequence, N_GAME_FEATURES

STATE_FORMAT = 'aioc_ros.online/1'      # the old single file: model and demonstration set
MODEL_FORMAT = 'aioc_ros.model/1'
# The ridge forecast's sums in a model file (optional: files without them load, and the
# forecast is then summed over the learning set; a reader of MODEL_FORMAT that does not know
# them reads the rest).
SUMS_FORMAT = 'aioc_ros.forecast_sums/1'
_SUMS = 'forecast_sums/'


def fsync_folder(folder: str) -> None:
    """Make a rename in ``folder`` durable (the directory entry itself is data too)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:          # a platform without directory descriptors (Windows)
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_savez(path: str, compress: bool = False, **arrays) -> None:
    """``np.savez`` (``compress``: ``np.savez_compressed``) to ``path`` so that a reader (or a
    restart after a crash) sees the old file or the whole new one: a temporary file in the same
    folder, fsync, rename, fsync of the folder. A failed write (a full disk: OSError ENOSPC)
    removes its temporary file and leaves ``path`` as it was."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix='.' + os.path.basename(path) + '.',
                               suffix='.tmp')
    try:
        with os.fdopen(fd, 'wb') as fh:
            (np.savez_compressed if compress else np.savez)(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    fsync_folder(folder)


class StateFolderError(ValueError):
    """The folder of the state file cannot be written (the node refuses to configure)."""


def check_state_folder(state_file: str) -> None:
    """Raise :class:`StateFolderError` unless the folder of ``state_file`` and its journal can
    be written: made when missing, then a probe file written, fsynced and removed there."""
    folder = os.path.dirname(os.path.abspath(os.fspath(state_file)))
    root, _ = os.path.splitext(os.path.abspath(os.fspath(state_file)))
    for where in (folder, root + '.journal'):
        try:
            if os.path.exists(where) or where == folder:
                os.makedirs(where, exist_ok=True)
                fd, probe = tempfile.mkstemp(dir=where, prefix='.write-check.', suffix='.tmp')
                try:
                    os.write(fd, b'ok')
                    os.fsync(fd)
                finally:
                    os.close(fd)
                    os.unlink(probe)
        except OSError as e:
            raise StateFolderError(
                f'state_file {state_file}: cannot write in {where} ({type(e).__name__}: '
                f'{e.strerror or e}); the node would lose the demonstrations it accepts. Make '
                f"the folder writable, point state_file elsewhere, or set state_file:='' (no "
                f'persistence)') from e


def set_aside(path: str) -> str:
    """Rename an unreadable file to ``<path>.corrupt-<time>`` (kept for inspection)."""
    stamp = time.strftime('%Y%m%dT%H%M%S')
    dest, n = f'{path}.corrupt-{stamp}', 1
    while os.path.exists(dest):
        dest, n = f'{path}.corrupt-{stamp}-{n}', n + 1
    os.replace(path, dest)
    return dest


def read_npz(path: str, keys: Sequence[str]) -> dict:
    """The arrays ``keys`` of an .npz (no pickle); any failure to read is a ValueError."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: np.asarray(z[k]) for k in keys}
    except Exception as e:     # zipfile.BadZipFile, KeyError, OSError, EOFError, ValueError
        raise ValueError(f'{type(e).__name__}: {e}') from e


def file_format(path: str) -> str:
    """The ``format`` string of one of our .npz files; ValueError when it has none."""
    return str(read_npz(path, ['format'])['format'])


class ForeignModel(ValueError):
    """The model file belongs to another task (a state_file meant for another node)."""


@dataclass
class Model:
    """What the learner has learned, without the demonstrations (those are the journal's)."""

    weights: np.ndarray
    accumulator: np.ndarray
    updates: int = 0
    learned_through: int = 0     # every journal entry with an id up to this one was learned
    settings: dict = field(default_factory=dict)


class ModelStore:
    """The model in one small ``.npz`` (no pickle): its save costs the same however many
    demonstrations there are."""

    def __init__(self, path: str):
        self.path = os.fspath(path)

    def remove_temporaries(self) -> int:
        """Delete the temporary files of saves a crash interrupted (the model file itself is
        intact: the rename never happened); returns how many."""
        folder = os.path.dirname(os.path.abspath(self.path))
        prefix = '.' + os.path.basename(self.path) + '.'
        stale = [f for f in os.listdir(folder) if f.startswith(prefix) and f.endswith('.tmp')] \
            if os.path.isdir(folder) else []
        for f in stale:
            os.unlink(os.path.join(folder, f))
        return len(stale)

    def save(self, model: Model, feature_names: Sequence[str],
             task: Optional[str] = None, forecast_sums: Optional[GramSums] = None) -> None:
        """``task``: the task's name, saved so that another task's learner refuses the file
        (the camera node's files have none: 'camera'). ``forecast_sums``: the camera's ridge
        forecast sums (:class:`~aioc_ros.tasks.camera.forecast.GramSums`; their members by
        journal entry id), so that a restart restores them instead of summing the set."""
        extra = {} if task is None else {'task': np.asarray(str(task))}
        if forecast_sums is not None:
            f = forecast_sums
            extra.update({_SUMS + k: v for k, v in dict(
                format=np.asarray(SUMS_FORMAT), horizon=np.asarray(int(f.horizon)),
                lags=np.asarray(f.lags, np.int64), advect=np.asarray(int(f.advect)),
                G=np.asarray(f.G, float), ZY=np.asarray(f.ZY, float),
                N=np.asarray(int(f.N)), labels=np.asarray(f.labels, np.int64)).items()})
        atomic_savez(self.path, format=np.asarray(MODEL_FORMAT), **extra,
                     feature_names=np.asarray(list(feature_names)),
                     weights=np.asarray(model.weights, float),
                     accumulator=np.asarray(model.accumulator, float),
                     updates=np.asarray(int(model.updates)),
                     learned_through=np.asarray(int(model.learned_through)),
                     settings=np.asarray(json.dumps(model.settings, sort_keys=True)))

    def load(self, feature_names: Sequence[str], task: Optional[str] = None) -> Model:
        """The saved model; raises ValueError when the file is not a valid model, and
        :class:`ForeignModel` when it is another task's (``task`` None: the camera's)."""
        z = read_npz(self.path, ['format', 'feature_names', 'weights', 'accumulator', 'updates',
                                 'learned_through', 'settings'])
        if str(z['format']) != MODEL_FORMAT:
            raise ValueError(f'format {str(z["format"])!r}, expected {MODEL_FORMAT!r}')
        try:
            saved = str(read_npz(self.path, ['task'])['task'])
        except ValueError:       # no task entry: a camera node's file
            saved = 'camera'
        if saved != (task or 'camera'):
            raise ForeignModel(f'{self.path} is the model of the {saved!r} task, this learner '
                               f'runs {task or "camera"!r}: point state_file elsewhere (the '
                               f'file is left as it is)')
        _check_features(z['feature_names'], feature_names)
        w, acc = _check_weights(z['weights'], z['accumulator'], len(feature_names))
        try:
            settings = json.loads(str(z['settings']))
        except json.JSONDecodeError as e:
            raise ValueError(f'settings: {e}') from e
        if not isinstance(settings, dict):
            raise ValueError('settings: not a JSON object')
        return Model(w, acc, int(z['updates']), int(z['learned_through']), settings)

    def load_forecast_sums(self) -> Optional[GramSums]:
        """The ridge forecast sums saved with the model; None when the file has none (saved
        by a version without them, or with the hold forecast in force). ValueError when they
        do not read or are of another format (the caller sums afresh)."""
        keys = ['format', 'horizon', 'lags', 'advect', 'G', 'ZY', 'N', 'labels']
        try:
            with np.load(self.path, allow_pickle=False) as z:
                if _SUMS + 'format' not in z.files:
                    return None
        except Exception as e:
            raise ValueError(f'{type(e).__name__}: {e}') from e
        a = read_npz(self.path, [_SUMS + k for k in keys])
        a = {k[len(_SUMS):]: v for k, v in a.items()}
        if str(a['format']) != SUMS_FORMAT:
            raise ValueError(f'format {str(a["format"])!r}, expected {SUMS_FORMAT!r}')
        labels = np.asarray(a['labels'])
        if labels.ndim != 1 or labels.dtype.kind not in 'iu':
            raise ValueError('labels: not a list of entry ids')
        return GramSums(int(a['horizon']), tuple(int(l) for l in np.ravel(a['lags'])),
                        int(a['advect']), np.asarray(a['G'], float),
                        np.asarray(a['ZY'], float), int(a['N']),
                        tuple(int(l) for l in labels))


def _check_features(names: np.ndarray, feature_names: Sequence[str]) -> None:
    if [str(n) for n in names] != list(feature_names):
        raise ValueError('feature names differ from this version\'s features')


def _check_weights(w: np.ndarray, acc: np.ndarray, K: int):
    w, acc = np.asarray(w, float), np.asarray(acc, float)
    if w.shape != (K,) or acc.shape != (K,) or not (np.all(np.isfinite(w))
                                                     and np.all(np.isfinite(acc))):
        raise ValueError('weights/accumulator: wrong shape or not finite')
    return w, acc


class StateStore:
    """Reader of the old single-file state (``aioc_ros.online/1``: weights, accumulator and the
    whole demonstration set), which the node migrates into the journal once."""

    def __init__(self, path: str):
        self.path = os.fspath(path)

    def load(self, feature_names: Sequence[str]):
        """``(weights, accumulator, updates, sequences)``; raises ValueError when invalid."""
        z = read_npz(self.path, ['format', 'feature_names', 'weights', 'accumulator', 'updates',
                                 'lengths', 'game_state', 'pan_deg', 'names', 'rates'])
        if str(z['format']) != STATE_FORMAT:
            raise ValueError(f'format {str(z["format"])!r}, expected {STATE_FORMAT!r}')
        _check_features(z['feature_names'], feature_names)
        w, acc = _check_weights(z['weights'], z['accumulator'], len(feature_names))
        lengths = np.asarray(z['lengths'], np.int64)
        X = np.asarray(z['game_state'], float)
        pan = np.asarray(z['pan_deg'], float)
        seq_names = [str(n) for n in z['names']]
        rates = np.asarray(z['rates'], float)
        if X.ndim != 2 or lengths.sum() != X.shape[0] or X.shape[1:] != (N_GAME_FEATURES,) \
                or pan.shape != (X.shape[0],) or len(seq_names) != lengths.size \
                or rates.shape != lengths.shape:
            raise ValueError('demonstration set: sizes disagree')
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        seqs = [CameraSequence(X[a:b], pan[a:b], rate_hz=r, name=nm)
                for a, b, r, nm in zip(bounds[:-1], bounds[1:], rates, seq_names)]
        return w, acc, int(z['updates']), seqs
