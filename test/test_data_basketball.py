"""The synthetic basketball data has the paper's statistics (section 5.2) and is seeded."""
import numpy as np
import pytest

from aioc_ros.data.basketball import (OperatorParams, operator_pan, presence_features,
                                      sequence_lengths, simulate_dataset, simulate_sequence)


@pytest.fixture(scope='module')
def dataset():
    return simulate_dataset()


def test_counts_lengths_and_rate(dataset):
    assert len(dataset) == 46
    lengths = np.array([len(s) for s in dataset])
    assert lengths.mean() == pytest.approx(376, abs=0.5)
    assert lengths.min() >= 300 and lengths.max() <= 450
    assert lengths.std() > 20  # lengths vary
    assert all(s.rate_hz == 60.0 for s in dataset)
    assert [s.name for s in dataset[:2]] == ['seq_000', 'seq_001']


def test_features_and_pan_ranges(dataset):
    for s in dataset:
        assert s.game_state.shape == (len(s), 14)
        assert np.all(s.game_state >= 0)
        assert np.all((s.pan_deg >= -30) & (s.pan_deg <= 30))
    x = np.concatenate([s.game_state for s in dataset])
    # About 10 players / 10 (detector misses some, adds a few false positives).
    assert 0.85 < x.sum(axis=1).mean() < 1.05
    pan = np.concatenate([s.pan_deg for s in dataset])
    assert pan.min() < -25 and pan.max() > 25  # the whole court gets filmed


def test_pan_velocity_mostly_within_camera_levels(dataset):
    v = np.concatenate([s.pan_velocity_deg[1:] for s in dataset])
    assert np.mean(np.abs(v) <= 2.0) > 0.99
    levels = np.clip(np.round(v), -2, 2)
    assert np.mean(levels == 0) > 0.6       # the operator holds still most of the time
    assert np.mean(np.abs(levels) == 1) > 0.01 and np.mean(np.abs(levels) == 2) > 0.0005


def test_linear_regression_is_a_reasonable_but_noisy_predictor(dataset):
    def stack(seqs):
        x = np.concatenate([s.game_state for s in seqs])
        return np.c_[x, np.ones(len(x))], np.concatenate([s.pan_deg for s in seqs])
    a_tr, y_tr = stack(dataset[:23])
    a_te, y_te = stack(dataset[23:])
    w = np.linalg.lstsq(a_tr, y_tr, rcond=None)[0]
    pred = a_te @ w
    r2 = 1 - np.mean((pred - y_te) ** 2) / y_te.var()
    assert 0.6 < r2 < 0.98
    # Regression jumps around far more than the human (the paper's Figure 5 observation).
    assert np.abs(np.diff(pred)).mean() > 3 * np.abs(np.diff(y_te)).mean()


def test_seeded():
    a = simulate_dataset(n_sequences=3, seed=5)
    b = simulate_dataset(n_sequences=3, seed=5)
    c = simulate_dataset(n_sequences=3, seed=6)
    assert all(np.array_equal(x.pan_deg, y.pan_deg) for x, y in zip(a, b))
    assert not np.array_equal(a[0].game_state[:50], c[0].game_state[:50])


def test_building_blocks_and_bad_input():
    rng = np.random.default_rng(0)
    s = simulate_sequence(rng, 120, name='x')
    assert len(s) == 120 and s.name == 'x'
    exact = presence_features(np.array([[0.5, 27.9, 14.1]]))
    assert exact[0, 0] == exact[0, 13] == exact[0, 7] == pytest.approx(0.1)
    # Operator follows a step with lag and bounded speed.
    pan = operator_pan(np.r_[np.zeros(30), np.full(150, 20.0)], np.random.default_rng(1),
                       OperatorParams(offset_sd_deg=0.0, jitter_sd_deg=0.0), lag_frames=12)
    assert np.all(pan[:42] == 0) and abs(pan[-1] - 20) < 1.0
    assert np.abs(np.diff(pan)).max() <= 2.0 + 1e-9
    lengths = sequence_lengths(10, np.random.default_rng(0), 376, 300, 450)
    assert lengths.mean() == 376
    with pytest.raises(ValueError):
        simulate_sequence(rng, 1)
    with pytest.raises(ValueError):
        simulate_dataset(n_sequences=0)
    with pytest.raises(ValueError):
        sequence_lengths(3, rng, 500, 300, 450)
    with pytest.raises(ValueError):
        presence_features(np.zeros(5))
