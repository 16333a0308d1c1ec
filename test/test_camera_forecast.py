"""The forecast of X over the horizon: learned from the game states, shrinking to 'hold'."""
import numpy as np

from aioc_ros.tasks.camera.forecast import fit_forecast, forecast_error, hold_forecast
from aioc_ros.online.planner import game_state_ahead
from aioc_ros.online.selection import fit_forecast_validated
from aioc_ros.tasks import camera

FR = 60.0


def _oscillating_games(n, T=200, seed=3):
    """Each zone's presence a slow sinusoid (its own frequency, 0.2-0.6 Hz, random phase): a
    game whose next frames follow linearly from its recent ones."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None] / FR
    f = rng.uniform(0.2, 0.6, 14)
    return [0.5 + 0.3 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi, 14))
            for _ in range(n)]


def test_ridge_forecast_learns_a_drifting_game_and_tends_to_hold_under_a_large_penalty():
    games = _oscillating_games(6)
    H = 20
    hold = hold_forecast(H)
    ridge = fit_forecast_validated(games[:4], games[4:], H)
    # The drift over the lags predicts the next frames far better than holding.
    assert forecast_error(ridge, games[4:]) < 0.3 * forecast_error(hold, games[4:])   # 0.21
    hist = games[4][:50]
    ahead = ridge.predict(hist)
    assert ahead.shape == (H, 14)
    np.testing.assert_array_equal(ahead[0], hist[-1])            # row 0 is now
    assert np.all((ahead >= 0) & (ahead <= 1))
    stiff = fit_forecast(games[:4], H, ridge=1e6)
    np.testing.assert_allclose(stiff.predict(hist), hold.predict(hist), atol=2e-3)
    # One frame of history (a sequence's first): the lags fall back on it, no error.
    assert ridge.predict(hist[:1]).shape == (H, 14)


def test_the_plans_see_the_forecast_through_the_window():
    games = _oscillating_games(4, T=120, seed=4)
    model = fit_forecast(games, 12, 1e-3)
    hist = games[0][:40]
    x = game_state_ahead(hist, 8, model)
    ext = np.vstack([hist, model.predict(hist)[1:]])
    np.testing.assert_allclose(x, camera.window_mean(ext, 8)[hist.shape[0] - 1:])
    # Holding is the old predictor exactly.
    np.testing.assert_allclose(game_state_ahead(hist, 8, hold_forecast(12)),
                               camera.forecast_window_mean(hist[-8:], 8, 12))


def _travelling_games(n, T=240, seed=5):
    """A presence bump that travels along the 14 zones at a speed of its own per sequence
    (either way, bouncing at the ends): players moving along the court."""
    rng = np.random.default_rng(seed)
    zones = np.arange(14)
    games = []
    for _ in range(n):
        v = rng.uniform(0.03, 0.12) * rng.choice([-1, 1])      # zones per frame
        pos = rng.uniform(3, 10) + v * np.arange(T)
        pos = 13 - np.abs(13 - np.mod(pos, 26))                 # bounce between 0 and 13
        X = 0.5 * np.exp(-0.5 * ((zones[None] - pos[:, None]) / 1.5) ** 2)
        games.append(np.clip(X + rng.normal(0, 0.01, X.shape), 0, 1))
    return games


def test_advection_forecasts_a_travelling_profile_and_is_chosen_for_it():
    games = _travelling_games(8)
    H = 30
    plain = fit_forecast(games[:6], H, 1e-3, (1, 2, 4, 8, 16, 32))
    advected = fit_forecast(games[:6], H, 1e-3, (1, 2, 4, 8, 16, 32), advect=32)
    e_plain, e_adv = forecast_error(plain, games[6:]), forecast_error(advected, games[6:])
    assert e_adv < 0.7 * e_plain
    assert advected.history_frames == 33
    hist = games[6][:80]
    ahead = advected.predict(hist)
    assert ahead.shape == (H, 14)
    np.testing.assert_array_equal(ahead[0], hist[-1])
    chosen = fit_forecast_validated(games[:6], games[6:], H)
    assert chosen.advect > 0
    # Without advection the per-step model is the one joint regression it was before.
    assert fit_forecast(games[:6], H, 1e-3).advect == 0
