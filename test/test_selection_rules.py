"""The rules of benchmarks/selection_rules.py on synthetic validation losses, and the joint
windows hook of benchmarks/joint_windows (issue 11, sixth pass); no simulations here."""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location('selection_rules',
                                               ROOT / 'benchmarks' / 'selection_rules.py')
sr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sr)


def _validation(per_frame: np.ndarray) -> np.ndarray:
    """(windows, sequences, 2) loss sums and frames from per-frame losses, 100 frames each."""
    return np.stack([per_frame * 100.0, np.full_like(per_frame, 100.0)], axis=-1)


def test_one_standard_error_keeps_the_smaller_window_when_the_gain_is_noise():
    rng = np.random.default_rng(0)
    n = 23
    base = np.exp(rng.normal(3.0, 0.3, n))
    m = np.tile(base, (len(sr.WINDOWS), 1)) * 1.5        # windows 30, 60, 120 much worse
    # K=10 is 2% better than X_t on average, with per-sequence ratios spread by 30%.
    m[1] = base * np.exp(rng.normal(0.0, 0.3, n))
    m[1] *= np.exp(np.log(0.98) - np.mean(np.log(m[1] / base)))
    m[0] = base
    r = sr.rules(_validation(m))
    assert sr.WINDOWS[r['geometric']] == 10              # the lowest geometric mean
    assert sr.WINDOWS[r['geometric 1-SE']] == 1          # within one standard error: X_t


def test_one_standard_error_takes_a_consistent_gain():
    rng = np.random.default_rng(1)
    n = 23
    base = np.exp(rng.normal(3.0, 0.3, n))
    m = np.tile(base, (len(sr.WINDOWS), 1))
    m[3] = base * np.exp(rng.normal(np.log(0.8), 0.02, n))   # K=60: 20% better on every one
    r = sr.rules(_validation(m))
    assert sr.WINDOWS[r['geometric 1-SE']] == 60
    assert sr.WINDOWS[r['geometric']] == 60


def _run_with_hook(code: str, **env_vars) -> None:
    env = {**os.environ, **env_vars,
           'PYTHONPATH': os.pathsep.join([str(ROOT / 'benchmarks' / 'joint_windows'), str(ROOT)])}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


_MEAN = ('import numpy as np, aioc_ros.tasks.camera as c, aioc_ros.online.planner as p\n'
         'X = np.random.default_rng(0).random((80, 14))\n'
         'mean = lambda K: np.array([X[max(0, t + 1 - K):t + 1].mean(0) for t in range(80)])\n')


def test_joint_windows_hook_stacks_the_windows_and_sizes_the_features():
    _run_with_hook(_MEAN +
                   'J = c.window_mean(X, 1060)\n'
                   'assert J.shape == (80, 42), J.shape\n'
                   'assert np.allclose(J[:, :14], X) and np.allclose(J[:, 14:28], mean(10))\n'
                   'assert np.allclose(J[:, 28:], mean(60))\n'
                   'assert len(c.FEATURE_NAMES) == 88 and c.camera_features(J).pairs.shape == (88, 2)\n'
                   'assert p.N_GAME_FEATURES == 42\n',
                   AIOC_JOINT='1,10,60')
    # Without the variable the hook changes nothing.
    _run_with_hook('import aioc_ros.tasks.camera as c\nassert len(c.FEATURE_NAMES) == 32')


def test_joint_windows_hook_pads_a_single_window_without_changing_its_rewards():
    # In the layout, window 30 fills its own block and leaves the others zero: with its weights
    # embedded (anything on the other blocks), the rewards are the window's own.
    _run_with_hook(_MEAN +
                   'import sitecustomize as hook\n'
                   'from aioc_ros.data.sequences import CameraSequence\n'
                   'L = c.window_mean(X, 30)\n'
                   'assert L.shape == (80, 70) and np.allclose(L[:, 28:42], mean(30))\n'
                   'assert np.count_nonzero(np.delete(L, np.s_[28:42], axis=1)) == 0\n'
                   'rng = np.random.default_rng(1)\n'
                   'w = rng.normal(size=32)\n'
                   'W = rng.normal(size=144)\n'
                   'W[:4] = w[:4]; W[4 + 28:4 + 42] = w[4:18]; W[74 + 28:74 + 42] = w[18:]\n'
                   # (the window's own 32 features: the hook's sizes set back for one call)
                   'sizes = c.N_GAME_FEATURES, c.FEATURE_NAMES\n'
                   'c.N_GAME_FEATURES, c.FEATURE_NAMES = 14, c.FEATURE_NAMES[:18] + c.FEATURE_NAMES[74:88]\n'
                   'own = hook._features(mean(30)).reward(w, 80)\n'
                   'c.N_GAME_FEATURES, c.FEATURE_NAMES = sizes\n'
                   'assert np.allclose(c.camera_features(L).reward(W, 80), own)\n'
                   # X_t is padded where the node does not window it (window 1)
                   'seq = CameraSequence(X, np.zeros(80))\n'
                   'd = c.demonstration_from_sequence(seq)\n'
                   'assert d.features.n_features == 144\n'
                   'try:\n'
                   '    c.window_mean(X, 7)\n'
                   '    raise SystemExit("window 7 is not in the layout: refused")\n'
                   'except ValueError:\n'
                   '    pass\n',
                   AIOC_JOINT='1,10,60', AIOC_JOINT_LAYOUT='1,10,30,60,120')
