"""LS, LS_C and LS_MI baselines on tiny synthetic sequences (aioc_ros.baselines.regression)."""
import numpy as np
import pytest

from aioc_ros.baselines import regression as reg
from aioc_ros.tasks.camera.sequences import CameraSequence


def _linear_sequences(n=4, T=60, seed=0, noise=0.0):
    """pan = a . X + b exactly (plus optional noise): LS must recover a and b."""
    rng = np.random.default_rng(seed)
    a = np.linspace(-20, 20, 14)
    seqs = []
    for k in range(n):
        X = rng.dirichlet(np.ones(14), T)
        pan = np.clip(X @ a + 1.5 + noise * rng.normal(size=T), -30, 30)
        seqs.append(CameraSequence(X, pan, name=f'lin{k}'))
    return seqs, a


def _markov_sequences(n=3, T=80, seed=1):
    rng = np.random.default_rng(seed)
    w = np.linspace(-3, 3, 14)
    seqs = []
    for k in range(n):
        X = rng.dirichlet(np.ones(14), T)
        pan = np.empty(T)
        pan[0] = rng.uniform(-10, 10)
        for t in range(1, T):
            pan[t] = 0.9 * pan[t - 1] + X[t] @ w + 0.5
        seqs.append(CameraSequence(X, pan, name=f'mk{k}'))
    return seqs, w


def test_ls_recovers_a_linear_map():
    seqs, a = _linear_sequences()
    m = reg.fit_ls(seqs)
    # X rows sum to 1, so a and b are identified only up to a constant shift between them.
    X = seqs[0].game_state
    np.testing.assert_allclose(reg.predict_ls(m, X), seqs[0].pan_deg, atol=1e-8)
    assert m.residual_rms < 1e-8 and not m.markov


def test_ls_mi_recovers_the_markov_model_and_feeds_back_its_prediction():
    seqs, w = _markov_sequences()
    m = reg.fit_ls_mi(seqs)
    assert m.markov and m.coef[-1] == pytest.approx(0.9, abs=1e-8)
    s = seqs[0]
    np.testing.assert_allclose(reg.predict_ls_mi(m, s.game_state, s.pan_deg[0]), s.pan_deg,
                               atol=1e-6)
    # Its own prediction is fed back: a wrong start decays by 0.9 per frame.
    off = reg.predict_ls_mi(m, s.game_state, s.pan_deg[0] + 10.0)
    np.testing.assert_allclose(off - s.pan_deg, 10.0 * 0.9 ** np.arange(len(s)), atol=1e-6)
    with pytest.raises(ValueError):
        reg.predict_ls(m, s.game_state)
    with pytest.raises(ValueError):
        reg.predict_ls_mi(reg.fit_ls(seqs), s.game_state, 0.0)


def test_projection_respects_speed_acceleration_and_range():
    target = np.array([0.0, 10.0, 10.0, -10.0, 40.0, 40.0])
    p = reg.project_trajectory(target, reg.CameraLimits(max_speed=2.0))
    np.testing.assert_allclose(p, [0, 2, 4, 2, 4, 6])
    p = reg.project_trajectory(target, reg.CameraLimits(max_speed=2.0, max_accel=1.0))
    np.testing.assert_allclose(p, [0, 1, 3, 4, 6, 8])
    assert np.all(np.abs(np.diff(np.diff(p))) <= 1.0 + 1e-12)
    p = reg.project_trajectory(np.full(5, 40.0), reg.CameraLimits(5.0, pan_limits=(-10, 10)),
                               start_pan=8.0)
    np.testing.assert_allclose(p, [8, 10, 10, 10, 10])
    # A feasible target is left alone.
    smooth = np.linspace(-5, 5, 11)
    np.testing.assert_allclose(reg.project_trajectory(smooth), smooth)
    with pytest.raises(ValueError):
        reg.project_trajectory(np.array([np.nan, 1.0]))
    with pytest.raises(ValueError):
        reg.CameraLimits(max_speed=0.0)


def test_ls_c_and_projected_ls_mi_are_feasible_for_a_slower_camera():
    seqs, _ = _linear_sequences(noise=3.0)
    ls = reg.fit_ls(seqs)
    s = seqs[0]
    raw = reg.predict_ls(ls, s.game_state)
    slow = reg.CameraLimits(max_speed=1.0, max_accel=0.5)
    c = reg.predict_ls_c(ls, s.game_state, slow)
    assert np.abs(np.diff(raw)).max() > 1.0                 # LS jumps with the game state
    assert np.abs(np.diff(c)).max() <= 1.0 + 1e-12
    assert np.abs(np.diff(np.diff(c))).max() <= 0.5 + 1e-12
    mseqs, _ = _markov_sequences()
    mi = reg.fit_ls_mi(mseqs)
    p = reg.predict_ls_mi(mi, mseqs[0].game_state, 0.0, slow)
    assert np.abs(np.diff(p)).max() <= 1.0 + 1e-12
    with pytest.raises(ValueError):
        reg.fit_ls([])
    with pytest.raises(ValueError):
        reg.predict_ls(ls, np.zeros((3, 13)))


def test_ridge_shrinks_the_coefficients_and_zero_is_least_squares():
    seqs, _ = _linear_sequences(noise=3.0)
    plain, zero = reg.fit_ls(seqs), reg.fit_ls(seqs, ridge=0.0)
    np.testing.assert_allclose(plain.coef, zero.coef)
    small, big = reg.fit_ls(seqs, ridge=1e-3), reg.fit_ls(seqs, ridge=10.0)
    assert np.linalg.norm(big.coef) < np.linalg.norm(small.coef) <= np.linalg.norm(plain.coef)
    # Heavy ridge leaves the intercept (not penalised) near the mean pan.
    y = np.concatenate([s.pan_deg for s in seqs])
    assert abs(reg.fit_ls(seqs, ridge=1e6).intercept - y.mean()) < 0.05 * (np.abs(y).max() + 1)
    mseqs, _ = _markov_sequences()
    assert reg.fit_ls_mi(mseqs, ridge=1e-2).markov
    with pytest.raises(ValueError, match='ridge'):
        reg.fit_ls(seqs, ridge=-1.0)
