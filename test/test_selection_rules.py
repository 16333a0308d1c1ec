"""The rules of benchmarks/selection_rules.py on synthetic validation losses; no simulations here."""
import importlib.util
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
