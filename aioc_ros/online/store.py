"""The learner's state (w, AdaGrad accumulator, demonstration set) in one .npz, written
atomically."""
from __future__ import annotations

import json
import os
import tempfile
import time
from typing import Sequence

import numpy as np

from ..data.sequences import CameraSequence, N_GAME_FEATURES
from .learner import OnlineLearner

STATE_FORMAT = 'aioc_ros.online/1'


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
                         rates=np.asarray([s.rate_hz for s in seqs], dtype=float),
                         settings=np.asarray(json.dumps(learner.settings)))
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

    def load_settings(self) -> dict:
        """``OnlineLearner.settings`` as saved ({} in a file from before they existed)."""
        try:
            with np.load(self.path, allow_pickle=False) as z:
                if 'settings' not in z.files:
                    return {}
                settings = json.loads(str(z['settings']))
        except Exception as e:
            raise ValueError(f'settings: {type(e).__name__}: {e}') from e
        if not isinstance(settings, dict):
            raise ValueError('settings: not a JSON object')
        return settings

    def move_aside(self) -> str:
        """Rename an unreadable file out of the way (kept for inspection); returns the new path."""
        dest = f'{self.path}.corrupt-{time.strftime("%Y%m%dT%H%M%S")}'
        n = 1
        while os.path.exists(dest):
            dest = f'{self.path}.corrupt-{time.strftime("%Y%m%dT%H%M%S")}-{n}'
            n += 1
        os.replace(self.path, dest)
        return dest
