"""The camera decision process, features, loss and demonstrations (aioc_ros.tasks.camera)."""
import numpy as np
import pytest

from aioc_ros.core import solve_game
from aioc_ros.tasks.camera.sequences import CameraSequence
from aioc_ros.tasks import camera as cam


def _dense(process):
    P = np.stack([process.transition_matrix(a).toarray() for a in range(process.n_actions)])
    return P


def _sequence(T=40, seed=0, start=5.0):
    rng = np.random.default_rng(seed)
    pan = np.clip(start + np.cumsum(rng.normal(0, 0.8, T)), -30, 30)
    X = rng.dirichlet(np.ones(14), T)
    return CameraSequence(X, pan, name=f's{seed}')


def test_state_index_follows_conventions():
    assert cam.N_STATES == 305
    assert cam.state_index(-30, -2) == 0
    assert cam.state_index(30, 2) == 304
    assert cam.state_index(0, 0) == 30 * 5 + 2
    s = cam.state_index(np.array([-12.4, 7.6]), np.array([1, -1]))
    np.testing.assert_array_equal(cam.state_pan_deg(s), [-12, 8])
    np.testing.assert_array_equal(cam.state_velocity(s), [1, -1])
    with pytest.raises(ValueError):
        cam.state_index(0, 3)
    with pytest.raises(ValueError):
        cam.state_pan_deg(np.array([305]))


def test_quantisation_helpers():
    pan = np.array([0.2, 1.4, 4.9, 5.1, 40.0, -3.0])
    np.testing.assert_array_equal(cam.quantize_pan(pan), [30, 31, 35, 35, 60, 27])
    # Differences of rounded angles, clipped to -2..2; the first frame has velocity 0.
    np.testing.assert_array_equal(cam.velocity_levels(pan), [0, 1, 2, 0, 2, -2])
    np.testing.assert_array_equal(cam.pan_level_deg([0, 30, 60]), [-30, 0, 30])
    states = cam.sequence_states(pan)
    np.testing.assert_array_equal(cam.state_pan_deg(states), [0, 1, 5, 5, 30, -3])


@pytest.mark.parametrize('opts', [dict(), dict(max_speed=1), dict(max_accel=1),
                                  dict(slip=0.3), dict(max_speed=1, max_accel=1, slip=0.2),
                                  dict(pan_limits=(-10, 20))])
def test_rows_sum_to_one_and_every_state_has_an_action(opts):
    p = cam.camera_process(5, 0, **opts)
    P = _dense(p)
    feasible = p.mask.T                                     # (A, S)
    np.testing.assert_allclose(P.sum(axis=2)[feasible], 1.0)
    assert p.mask.any(axis=1).all()
    assert p.successors.shape[-1] == (2 if opts.get('slip', 0) > 0 else 1)


def test_dynamics_move_by_the_command_and_clip_at_the_limits():
    p = cam.camera_process(3, 0)
    s = int(cam.state_index(0, 0))
    for a, v in enumerate(range(-2, 3)):
        nxt = p.successors[a, s, 0]
        assert (cam.state_pan_deg(nxt), cam.state_velocity(nxt)) == (v, v)
    # At the right limit a command to the right leaves the camera at 30 with velocity 0.
    top = int(cam.state_index(30, 2))
    nxt = p.successors[4, top, 0]
    assert (cam.state_pan_deg(nxt), cam.state_velocity(nxt)) == (30, 0)
    # One degree from the left limit, -2 moves one degree: the realised velocity is -1.
    near = int(cam.state_index(-29, 0))
    nxt = p.successors[0, near, 0]
    assert (cam.state_pan_deg(nxt), cam.state_velocity(nxt)) == (-30, -1)


def test_pan_limits_clip_the_learner():
    p = cam.camera_process(3, 0, pan_limits=(-10, 10))
    s = int(cam.state_index(10, 0))
    assert cam.state_pan_deg(p.successors[4, s, 0]) == 10
    # A state outside the range is pulled into it.
    out = int(cam.state_index(25, 0))
    assert cam.state_pan_deg(p.successors[2, out, 0]) == 10


def test_max_speed_and_max_accel_masks():
    p = cam.camera_process(3, 0, max_speed=1)
    np.testing.assert_array_equal(p.mask[0], [False, True, True, True, False])
    p = cam.camera_process(3, 0, max_accel=1)
    s = int(cam.state_index(0, 2))
    np.testing.assert_array_equal(p.mask[s], [False, False, False, True, True])
    # Faster than max_speed and max_accel too small to reach it in one step: brake hardest.
    p = cam.camera_process(3, 0, max_speed=0, max_accel=1)
    np.testing.assert_array_equal(p.mask[s], [False, False, False, True, False])
    with pytest.raises(ValueError):
        cam.camera_process(3, 0, max_speed=3)
    with pytest.raises(ValueError):
        cam.camera_process(3, 0, slip=1.0)
    with pytest.raises(ValueError):
        cam.camera_process(3, 0, pan_limits=(5, -5))


def test_slip_keeps_the_previous_velocity():
    p = cam.camera_process(3, 0, slip=0.25)
    s = int(cam.state_index(0, 1))
    P = _dense(p)
    row = P[4, s]                                           # command +2 from (0 deg, +1)
    assert row[cam.state_index(2, 2)] == pytest.approx(0.75)
    assert row[cam.state_index(1, 1)] == pytest.approx(0.25)


def test_features_match_a_dense_reference():
    seq = _sequence(T=12)
    f = cam.camera_features(seq.game_state)
    assert f.n_features == 32 and f.names == cam.FEATURE_NAMES
    phi = f.dense()                                         # (T, S, 32)
    th = cam.STATE_PAN_DEG / 30.0
    thd = cam.STATE_VELOCITY / 2.0
    X = seq.game_state
    ref = np.concatenate([np.broadcast_to(np.stack([th, th ** 2, thd, thd ** 2], 1), (12, 305, 4)),
                          th[None, :, None] * X[:, None, :], thd[None, :, None] * X[:, None, :]],
                         axis=2)
    np.testing.assert_allclose(phi, ref)
    assert np.abs(phi).max() <= 1.0 + 1e-12
    states = cam.sequence_states(seq.pan_deg)
    np.testing.assert_allclose(f.counts(states), ref[np.arange(12), states].sum(axis=0))
    with pytest.raises(ValueError):
        cam.camera_features(np.zeros((5, 13)))


def test_loss_is_normalised_and_factored():
    L = cam.camera_loss()
    D = L.dense()
    assert D.shape == (305, 305)
    assert D.min() == 0.0 and D.max() == pytest.approx(1.0)
    a, b = cam.state_index(-30, 1), cam.state_index(30, -2)
    assert D[a, b] == pytest.approx(1.0)
    raw = cam.camera_loss(normalized=False)
    assert raw.dense()[cam.state_index(3, 0), cam.state_index(-2, 2)] == 25.0
    ab = cam.camera_loss(normalized=False, kind='absolute')
    assert ab.dense()[cam.state_index(3, 0), cam.state_index(-2, 2)] == 5.0
    assert L.matrix.shape == (61, 61)


def test_expected_losses_are_exact():
    m = np.zeros((2, 305))
    m[0, cam.state_index(0, 0)] = 0.5
    m[0, cam.state_index(4, 1)] = 0.5
    m[1, cam.state_index(-2, 0)] = 1.0
    sq, ab = cam.expected_losses(m, np.array([1.0, -2.5]))
    np.testing.assert_allclose(sq, [0.5 * 1 + 0.5 * 9, 0.25])
    np.testing.assert_allclose(ab, [0.5 * 1 + 0.5 * 3, 0.5])
    np.testing.assert_allclose(cam.expected_pan(m), [2.0, -2.0])


def test_start_distribution():
    u = cam.start_distribution()
    assert u.sum() == pytest.approx(1.0)
    assert np.count_nonzero(u) == 61 and np.all(cam.state_velocity(np.flatnonzero(u)) == 0)
    e = cam.start_distribution([3.2, 3.0, -10.0])
    assert e[cam.state_index(3, 0)] == pytest.approx(2 / 3)
    s = cam.start_distribution([0.0], smoothing_deg=2.0, pan_limits=(-5, 5))
    assert s.sum() == pytest.approx(1.0)
    assert s[cam.state_index(6, 0)] == 0.0


def test_demonstration_from_sequence_variants():
    seq = _sequence(T=30, start=12.3)
    d = cam.demonstration_from_sequence(seq)
    assert d.learner is d.demonstrator                      # same camera: one shared process
    assert d.demonstrator.initial[cam.state_index(0, 0)] == pytest.approx(1 / 61)
    sl = cam.demonstration_from_sequence(seq, dict(max_speed=1), with_start=True)
    assert sl.demonstrator.initial[cam.state_index(12, 0)] == 1.0
    assert sl.learner.initial[cam.state_index(12, 0)] == 1.0
    assert not sl.learner.mask[:, 0].any()
    lim = cam.demonstration_from_sequence(seq, dict(pan_limits=(-5, 5)), with_start=True)
    assert lim.learner.initial[cam.state_index(5, 0)] == 1.0
    np.testing.assert_allclose(d.feature_counts,
                               d.features.counts(cam.sequence_states(seq.pan_deg)))
    with pytest.raises(ValueError):
        cam.demonstration_from_sequence(seq, dict(speed=1))
    # The game solves and its certificate closes.
    g = solve_game(sl.demonstrator, sl.learner, sl.loss, sl.features, np.zeros(32), tol=1e-6)
    assert g.converged and g.gap <= 1e-5 * max(1.0, abs(g.value))


def test_learner_can_start_at_a_home_position_without_the_start_location():
    seq = _sequence(T=20, start=12.0)
    p0 = cam.start_distribution([10.0, -10.0])
    home = int(cam.state_index(0, 0))
    d = cam.demonstration_from_sequence(seq, initial=p0, learner_initial=home)
    np.testing.assert_allclose(d.demonstrator.initial, p0)
    assert d.learner.initial[home] == 1.0 and d.learner is not d.demonstrator


def test_window_mean_is_the_causal_mean_and_the_forecast_holds_the_latest_x():
    rng = np.random.default_rng(3)
    X = rng.random((40, 14))
    M = cam.window_mean(X, 5)
    np.testing.assert_allclose(M[0], X[0])
    np.testing.assert_allclose(M[2], X[:3].mean(0))
    np.testing.assert_allclose(M[20], X[16:21].mean(0))
    np.testing.assert_array_equal(cam.window_mean(X, 1), X)
    # Forecast from the last 5 frames with frame 20 held: window means of [.., X20, X20, ..].
    F = cam.forecast_window_mean(X[16:21], 5, 4)
    ext = np.vstack([X[:21], np.repeat(X[20:21], 3, 0)])
    np.testing.assert_allclose(F, cam.window_mean(ext, 5)[20:24])
    np.testing.assert_allclose(F[-1], (X[19] + 4 * X[20]) / 5)     # 3 frames ahead
    with pytest.raises(ValueError, match='window'):
        cam.window_mean(X, 0)
