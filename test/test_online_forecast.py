"""The forecast of X over the horizon: learned from the game states, shrinking to 'hold'."""
import numpy as np

from aioc_ros.online.forecast import (fit_forecast, fit_forecast_validated, forecast_error,
                                      hold_forecast)
from aioc_ros.online.planner import game_state_ahead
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
