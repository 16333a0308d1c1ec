"""Settings from the data: selection by the executed receding-horizon error, 'auto' against a
fixed number, and the chosen settings through restarts and diagnostics."""
import numpy as np
import pytest

from aioc_ros.tasks.camera.sequences import CameraSequence
from aioc_ros.online import LearnerConfig, OnlineAIOC
from aioc_ros.online.config import UNSELECTED
from aioc_ros.online.planner import camera_planner
from aioc_ros.online.selection import executed_pan, select_settings
from aioc_ros.tasks import camera

FR = 60.0
CENTRES = np.linspace(-1.0, 1.0, 14)


def _presence(b):
    """Hat functions over 14 zones: a partition of unity with sum_i c_i X_i = b exactly, so a
    mean of X over a window is the same encoding of the mean of b."""
    d = np.abs(np.asarray(b)[:, None] - CENTRES[None, :]) / (CENTRES[1] - CENTRES[0])
    return np.clip(1.0 - d, 0.0, 1.0)


def _play(T, rng):
    """Where play is, in [-0.95, 0.95]: a smooth random drive (a few sinusoids)."""
    t = np.arange(T) / FR
    b = sum(rng.uniform(0.2, 0.5) * np.sin(2 * np.pi * rng.uniform(0.15, 0.5) * t
                                           + rng.uniform(0, 2 * np.pi)) for _ in range(3))
    return np.clip(b, -0.95, 0.95)


def _operator(n, lag_window, T=180, seed=0):
    """Sequences whose operator pans to 25 deg x the mean of play over the last
    ``lag_window`` frames (a lag of about half of it)."""
    rng = np.random.default_rng(seed)
    seqs = []
    for i in range(n):
        b = _play(T, rng)
        X = _presence(b)
        mean_b = camera.window_mean(b[:, None], lag_window)[:, 0]
        seqs.append(CameraSequence(X, np.clip(25.0 * mean_b, -30, 30), name=f'op{i}'))
    return seqs


def _config(**kw):
    # (the grid as given, lowest loss wins: the growth and tie rule are test_online_schedule's)
    base = dict(horizon=12, min_frames=10, lp_max_iter=15, selection_growth=0,
                selection_tie_se=0.0)
    base.update(kw)
    return LearnerConfig(**base)


# -- selection ---------------------------------------------------------------------------------

def test_selection_picks_the_window_a_lagging_operator_needs():
    """An operator who follows the mean of play over the last 30 frames: the window of 30
    wins over X_t and over a window four times too long (measured 178 against 300 and 456
    deg^2: short sequences and few pricing rounds, so far from the node's real losses)."""
    lag_window = 30
    seqs = _operator(6, lag_window, T=200, seed=1)
    res = select_settings(seqs, _config(lp_max_iter=30), windows=(1, 30, 120), bounds=(10.0,),
                          forecasts=('hold',))
    assert res.game_state_window == lag_window, res.losses
    assert (res.n_folds, res.n_train, res.n_validation, res.fits) == (3, 4, 6, 9)
    assert set(res.losses) == {'K=1 C=10 hold', 'K=30 C=10 hold', 'K=120 C=10 hold'}
    assert res.loss == min(res.losses.values())
    settings = res.settings(len(seqs))
    assert settings['game_state_window'] == lag_window and settings['selected_at'] == 6
    assert settings['validation']['losses'] == res.losses
    # Chosen by the geometric mean over demonstrations (validation.py); the per-frame mean of
    # every candidate is kept beside it.
    assert settings['validation']['rule'] == res.rule == 'geometric'
    assert set(settings['validation']['frame_losses']) == set(res.losses)


def test_validation_simulates_the_node_control_as_replay_offline_does():
    """The simulated camera of selection equals what OnlineAIOC.control steers, ticked every
    sixth frame and followed between ticks (replay's executed_pan), with the ridge forecast."""
    from aioc_ros.experiments.replay import StampedSequence, executed_pan as replay_pan
    train = _operator(3, 10, T=150, seed=5)
    test = _operator(1, 10, T=95, seed=6)[0]
    config = _config(learn=False, game_state_window='auto', game_forecast='auto')
    on = OnlineAIOC(config)
    w = np.random.default_rng(0).normal(0, 1.0, len(camera.FEATURE_NAMES))
    settings = {'game_state_window': 10, 'lp_bound': 3.0, 'forecast': 'ridge',
                'forecast_ridge': 1e-3, 'selected_at': 3}
    on.learner.set_state(w, np.zeros_like(w), 1, train, settings=settings)
    assert on.learner.forecast.kind == 'ridge'
    stamps = 100.0 + np.arange(len(test)) / FR
    plans = []
    on.on_marker('begin t', stamps[0])
    for k, t in enumerate(stamps):
        on.on_game_state(test.game_state[k], t, t)
        on.on_operator(t, float(test.pan_deg[k]), t)
        if k % 6 == 0:
            cmd = on.control(t)
            plans.append((cmd.stamp, np.arange(1, 12) / FR, cmd.plan.output.positions[1:, 0]))
    node = replay_pan(StampedSequence('t', stamps, test.pan_deg, test.game_state), plans)
    sim = executed_pan(test, camera_planner(config), w, 10, on.learner.forecast,
                       config.control_rate)
    np.testing.assert_allclose(sim, node)
    assert len(plans) == 16 and np.ptp(node) > 0


def test_the_chosen_forecast_structure_is_reported_with_the_settings():
    """Lags, advection and penalty of the ridge forecast go on /diagnostics (and from there
    into the replay summary) beside the window, box and forecast kind; not for 'hold'."""
    train = _operator(3, 10, T=150, seed=5)
    w = np.zeros(len(camera.FEATURE_NAMES))
    on = OnlineAIOC(_config(learn=False, game_state_window='auto', game_forecast='auto'))
    settings = {'game_state_window': 10, 'lp_bound': 3.0, 'forecast': 'ridge',
                'forecast_ridge': 0.1, 'forecast_lags': [1, 2, 4], 'forecast_advect': 4,
                'selected_at': 3}
    on.learner.set_state(w, np.zeros_like(w), 1, train, settings=settings)
    st = on.status()
    assert (st['settings/forecast/lags'], st['settings/forecast/advect'],
            st['settings/forecast/ridge']) == ('1 2 4', 4, 0.1)
    on.learner.set_state(w, np.zeros_like(w), 1, train, settings={**settings, 'forecast': 'hold'})
    assert 'settings/forecast/lags' not in on.status()


# -- 'auto', numbers, refusals -----------------------------------------------------------------

def test_a_number_overrides_auto_and_the_rest_is_still_chosen():
    seqs = _operator(3, 10, T=120, seed=7)
    on = OnlineAIOC(_config(game_state_window='7', lp_bound='auto', game_forecast='hold',
                            selection_bounds=(1.0, 10.0)))
    assert on.learner.in_force() == {'game_state_window': 7, 'lp_bound': UNSELECTED['lp_bound'],
                                     'forecast': 'hold'}
    for s in seqs[:2]:
        on.learn(s)
    assert 'selected_at' not in on.learner.settings  # 2 < selection_from
    report = on.learn(seqs[2])
    st = on.learner.settings
    assert report.selection is not None and st['selected_at'] == 3
    assert set(st['validation']['losses']) == {'K=7 C=1 hold', 'K=7 C=10 hold'}
    use = on.learner.in_force()
    assert use['game_state_window'] == 7 and use['forecast'] == 'hold'
    assert use['lp_bound'] == st['lp_bound'] in (1.0, 10.0)
    status = on.status()
    assert status['settings/game_state_window'] == 7
    assert status['settings/game_state_window/source'] == 'fixed'
    assert status['settings/lp_bound/source'] == 'chosen'
    assert status['selection/loss'] == min(st['validation']['losses'].values())
    assert status['selection/split'] == '3 folds: 3 scored, fits on 2+'
    # Not due again before twice as many demonstrations.
    assert not on.learner.selection_due()
    on.learner.add(seqs[0])
    on.learner.add(seqs[1])
    assert not on.learner.selection_due()
    on.learner.add(seqs[2])
    assert on.learner.selection_due()
    on.close()


@pytest.mark.parametrize('values, message', [
    ({'game_state_window': 'often'}, "game_state_window: 'auto' or a whole number"),
    ({'game_state_window': 0}, "game_state_window: 'auto' or a whole number"),
    ({'game_state_window': 2.5}, "game_state_window: 'auto' or a whole number"),
    ({'lp_bound': -1}, "lp_bound: 'auto' or a positive number"),
    ({'game_forecast': 'linear'}, "game_forecast: 'auto', 'hold' or 'ridge'"),
    ({'selection_windows': []}, 'selection_windows: a non-empty list'),
    ({'selection_bounds': [1.0, 0.0]}, 'selection_bounds: a non-empty list of positive'),
    ({'selection_from': 1}, 'selection_from: at least 2'),
    ({'selection_forecasts': -1}, 'selection_forecasts: a whole number >= 0'),
    ({'selection_growth': -1}, 'selection_growth: a whole number >= 0'),
    ({'selection_tie_se': -1.0}, 'selection_tie_se: standard errors >= 0'),
    ({'selection_sweeps': 0}, 'selection_sweeps: a whole number >= 1'),
])
def test_a_bad_setting_is_refused_with_the_reason(values, message):
    reason = LearnerConfig(**values).validate()
    assert reason is not None and reason.startswith(message), reason


def test_numbers_as_parameters_give_them():
    c = LearnerConfig(game_state_window='60', lp_bound=3, game_forecast=' Ridge',
                      selection_windows=[1, 2.0], selection_bounds=[1, 2])
    assert c.validate() is None
    assert (c.game_state_window, c.lp_bound, c.game_forecast) == (60, 3.0, 'ridge')
    assert c.selection_windows == (1, 2) and c.selection_bounds == (1.0, 2.0)
    assert not c.selects and LearnerConfig().selects


def test_chosen_settings_survive_a_restart(tmp_path):
    seqs = _operator(3, 10, T=120, seed=8)
    path = tmp_path / 'state.npz'
    config = _config(selection_windows=(1, 10), selection_bounds=(10.0,))
    on = OnlineAIOC(config, state_file=str(path))
    for s in seqs:
        report = on.learn(s)
    on.close()
    assert report.selection is not None
    before = on.learner.settings
    again = OnlineAIOC(config, state_file=str(path))
    assert again.persistence['status'] == 'loaded'
    assert again.learner.settings == before
    assert again.learner.in_force() == on.learner.in_force()
    assert again.learner.forecast.kind == on.learner.forecast.kind
    if on.learner.forecast.kind == 'ridge':
        np.testing.assert_array_equal(again.learner.forecast.coef, on.learner.forecast.coef)
    np.testing.assert_array_equal(again.learner.current_weights(), on.learner.current_weights())
    assert not again.learner.selection_due()         # chosen at 3, next at 6
    # Another candidate grid: the next update chooses again.
    from dataclasses import replace
    again.reconfigure(replace(config, selection_windows=(1, 30)))
    assert again.learner.selection_due()
    again.close()


def test_selection_sweeps_reach_the_search():
    """selection_sweeps: 2 scores the windows again at the box the first sweep chose.

    The search starts at the middle bound (30 here) and moves to 10 on these sequences, so a
    window paired with 10 is scored only by a second sweep."""
    seqs = _operator(6, 10, T=150, seed=9)
    kw = dict(windows=(1, 10), bounds=(10.0, 30.0), forecasts=('hold',))
    one = select_settings(seqs, _config(lp_max_iter=10, selection_sweeps=1), **kw)
    two = select_settings(seqs, _config(lp_max_iter=10, selection_sweeps=2), **kw)
    assert one.lp_bound == 10.0                       # moved off the starting bound
    other = 10 if one.game_state_window == 1 else 1
    label = lambda K, C: f'K={K} C={C:g} hold'                     # noqa: E731
    assert label(other, 10.0) not in one.losses
    assert label(other, 10.0) in two.losses
    assert set(one.losses) < set(two.losses)
    assert two.losses[two.chosen_label] == min(two.losses.values())


def test_the_forecast_structure_is_chosen_and_kept_in_the_settings():
    seqs = _operator(6, 10, T=150, seed=9)
    res = select_settings(seqs, _config(lp_max_iter=10, selection_forecasts=0), windows=(1, 10),
                          bounds=(10.0,), forecasts=('hold', 'ridge'))
    assert set(res.losses) == {'K=1 C=10 hold', 'K=1 C=10 ridge', 'K=10 C=10 hold',
                               'K=10 C=10 ridge'}
    assert res.forecast_lags in [(1, 2, 4, 8, 16), (1, 2, 4, 8, 16, 32),
                                 (1, 2, 4, 8, 16, 32, 64)]
    assert res.forecast_advect in (0, max(res.forecast_lags))
    st = res.settings(len(seqs))
    assert st['forecast_advect'] == res.forecast_advect and st['forecast_ridge'] > 0
    assert st['forecast_lags'] == list(res.forecast_lags)
    # The learner builds the forecast the settings name; an older state file's settings (no
    # 'forecast_advect') give the model without advection it was chosen with.
    on = OnlineAIOC(_config(learn=False, game_state_window='auto', game_forecast='auto'))
    w = np.zeros(len(camera.FEATURE_NAMES))
    chosen = {'game_state_window': 10, 'lp_bound': 10.0, 'forecast': 'ridge',
              'forecast_ridge': 1e-3, 'forecast_lags': [1, 2, 4, 8, 16, 32],
              'forecast_advect': 32, 'selected_at': 6}
    on.learner.set_state(w, np.zeros_like(w), 1, seqs, settings=chosen)
    assert (on.learner.forecast.lags, on.learner.forecast.advect) == ((1, 2, 4, 8, 16, 32), 32)
    old = {k: v for k, v in chosen.items() if k not in ('forecast_advect', 'forecast_lags')}
    on.learner.set_state(w, np.zeros_like(w), 1, seqs, settings=old)
    assert (on.learner.forecast.lags, on.learner.forecast.advect) == ((1, 2, 4, 8, 16), 0)


def test_forecast_candidates_are_the_best_structures_and_their_neighbouring_penalties():
    from aioc_ros.online.selection import forecast_candidates
    a, b, c = (1, 2, 4), (1, 2, 4, 8), (1, 2)
    errors = {(a, 0, 0.1): 3.0, (a, 0, 1.0): 2.0, (b, 8, 0.01): 1.0, (b, 8, 0.1): 1.5,
              (c, 0, 1.0): 5.0}
    assert forecast_candidates(errors, 1) == [(b, 8, 0.01), (b, 8, 0.001), (b, 8, 0.1)]
    assert forecast_candidates(errors, 2) == [(b, 8, 0.01), (b, 8, 0.001), (b, 8, 0.1),
                                              (a, 0, 1.0), (a, 0, 0.1), (a, 0, 10.0)]
    assert len(forecast_candidates(errors, 5)) == 9 and forecast_candidates({}, 2) == []


def test_the_forecast_is_scored_by_the_pan_error_with_the_folds_fits_reused():
    """The ridge forecasts of the last coordinate are scored by the executed pan error with
    the w already fitted on each fold: no fit more than without them, and the one chosen is
    the best of them by that loss (the forecast-error pre-filter's own one included)."""
    seqs = _operator(6, 10, T=150, seed=9)
    kw = dict(windows=(1, 10), bounds=(10.0,), forecasts=('ridge',))
    before = select_settings(seqs, _config(lp_max_iter=10, selection_forecasts=0), **kw)
    res = select_settings(seqs, _config(lp_max_iter=10, selection_forecasts=2), **kw)
    assert res.fits == before.fits == 6                      # 2 windows x 3 folds
    extra = set(res.losses) - set(before.losses)
    assert len(extra) == 5 and all(k.startswith(f'K={before.game_state_window} C=10 ridge ')
                                   for k in extra), res.losses
    for k in before.losses:                                  # the same fits, the same scores
        assert res.losses[k] == pytest.approx(before.losses[k])
    pool = [f'K={before.game_state_window} C=10 ridge'] + sorted(extra)
    assert res.loss == min(res.losses[k] for k in pool) <= before.loss
    st = res.settings(len(seqs))
    assert st['validation']['loss'] == res.loss and st['forecast_ridge'] == res.forecast_ridge
