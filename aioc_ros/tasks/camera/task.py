"""The pan camera behind the task protocol: a thin adapter over :mod:`aioc_ros.tasks.camera`.

Everything here delegates to the camera functions; it adds only the protocol's shape. The node's
current behaviour (``aioc_ros.online``) is what it reproduces: demonstrations as Adv_SL from the
operator's first pan with features on the causal window mean of X, plans from the learner
camera's state with X held over the horizon (test/test_tasks_protocol.py checks both against
``online``).

Frames: observation ``[pan_deg]`` of ``/operator/joint_states``, context X_t (14,) of the latest
``/game/state``. No setting (``setting_inputs == ()``).

What only the camera has, behind the protocol: validation chooses its game-state window K, its
forecast of X and the box bound (:data:`CAMERA_SETTINGS`); its context over the horizon is the
forecast of X through the window (:meth:`CameraTask.horizon_context`); its body state is the
:class:`~aioc_ros.tasks.camera.tracker.CameraTracker` (:meth:`CameraTask.body`).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import numpy as np

from dataclasses import replace

from ...core import DecisionProcess, Demonstration, Features, StateLoss
from .forecast import LAGS, GameForecast, fit_forecast, hold_forecast
from .sequences import N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG, CameraSequence
from . import model as camera
from .tracker import CameraTracker
from ..base import (LP_BOUND, DemonstrationFrame, DemonstrationSequence, Game, PlanOutput,
                    TaskInputError, ValidatedSetting, mode_rollout, resolve_parameters)

# The learner camera's parameters, named as the node's (config/learner.yaml). The window
# defaults to X_t (the paper's features): the node chooses it by validation and passes it in;
# 60 was the old node default, chosen on the bundled simulator.
CAMERA_DEFAULTS = dict(max_speed=2, max_accel=0, slip=0.0, pan_min=-30, pan_max=30,
                       game_state_window=1, start_at_operator=True, frame_rate=60.0,
                       pan_tolerance_deg=0.5, model_min_transitions=120, horizon=30,
                       game_forecast='hold')

# What validation chooses for the camera, in the order the node lists them. Windows: X_t, 1/6,
# 1/2, 1 and 2 s at 60 Hz; forecasts: X held (the paper's predictor) or the ridge regression of
# forecast.py; bounds: half-decades. Until the first choice: the paper's features X_t, its
# predictor and the box the one-LP fit always had.
CAMERA_SETTINGS = (
    ValidatedSetting('game_state_window', 'game_state_window', (1, 10, 30, 60, 120), 1),
    replace(LP_BOUND, unselected=10.0),
    ValidatedSetting('game_forecast', 'forecast', ('hold', 'ridge'), 'hold'),
)


def game_state_ahead(history: np.ndarray, window: int, forecast: GameForecast) -> np.ndarray:
    """What the plan's features see over the horizon (H, 14): the forecast raw X (row 0 the
    latest) through the causal window of ``window`` frames over the known past and the
    forecast. ``history``: the sequence's X up to now, oldest first (at least the last
    ``max(window, forecast.history_frames)`` frames when it has them)."""
    hist = np.asarray(history, dtype=float)
    return camera.forecast_window_mean(hist[-int(window):], int(window), forecast.horizon,
                                       forecast.predict(hist))


class CameraTask:
    """The camera task (see the module docstring); ``CameraTask(parameters)``."""

    name = 'camera'
    feature_names = tuple(camera.FEATURE_NAMES)
    setting_inputs = ()
    validated_settings = CAMERA_SETTINGS

    def __init__(self, parameters: Optional[Mapping[str, Any]] = None):
        p = resolve_parameters(self.name, CAMERA_DEFAULTS, parameters)
        self.parameters = p
        self.learner_options = dict(
            max_speed=int(p['max_speed']),
            max_accel=None if int(p['max_accel']) <= 0 else int(p['max_accel']),
            slip=float(p['slip']), pan_limits=(int(p['pan_min']), int(p['pan_max'])))
        # Validates every option once, here, instead of at the first demonstration.
        camera.camera_dynamics(**self.learner_options)
        if int(p['game_state_window']) < 1 or not float(p['frame_rate']) > 0:
            raise ValueError('camera task: game_state_window >= 1 and frame_rate > 0')
        if int(p['horizon']) < 2 or p['game_forecast'] not in ('hold', 'ridge'):
            raise ValueError("camera task: horizon >= 2 frames, game_forecast 'hold' or "
                             "'ridge'")
        self._processes: dict = {}
        self._loss = camera.camera_loss()

    # processes, features, loss
    def _cached(self, horizon: int, options: Mapping[str, Any]) -> DecisionProcess:
        key = (horizon, tuple(sorted(options.items())))
        if key not in self._processes:
            self._processes[key] = camera.camera_process(horizon, 0, **options)
        return self._processes[key]

    def demonstrator_process(self, setting: Any, initial: Any, horizon: int) -> DecisionProcess:
        return self._cached(horizon, camera.HUMAN_OPTIONS).with_initial(initial)

    def learner_process(self, setting: Any, initial: Any, horizon: int) -> DecisionProcess:
        return self._cached(horizon, self.learner_options).with_initial(initial)

    def features(self, setting: Any, context: np.ndarray, horizon: int) -> Features:
        X = np.asarray(context, float)
        if X.shape != (horizon, N_GAME_FEATURES):
            raise TaskInputError('wrong_size', f'context: expected ({horizon}, '
                                 f'{N_GAME_FEATURES}), got {X.shape}')
        return camera.camera_features(X)

    def loss(self) -> StateLoss:
        # One object per task: the solver keeps what it derives from a loss with the object
        # (a fresh one per plan made each plan 0.4 ms slower, benchmarks/bench_speed.py).
        return self._loss

    # inputs
    def update_setting(self, setting: Any, name: str, value: Any) -> Any:
        raise TaskInputError('unknown_input', f'the camera task has no setting input {name!r}')

    def setting_arrays(self, setting: Any) -> dict:
        return {}

    def setting_from_arrays(self, arrays: Mapping[str, np.ndarray]) -> Any:
        return None

    def state(self, setting: Any, observation: np.ndarray) -> int:
        """``[pan_deg]`` or ``[pan_deg, velocity_deg_s]`` of the learner camera."""
        obs = np.atleast_1d(np.asarray(observation, float))
        if obs.size not in (1, 2) or not np.all(np.isfinite(obs)):
            raise TaskInputError('non_finite' if obs.size in (1, 2) else 'wrong_size',
                                 f'camera reading: expected [pan_deg(, velocity_deg_s)], got {obs}')
        lo, hi = self.learner_options['pan_limits']
        v = obs[1] / float(self.parameters['frame_rate']) if obs.size == 2 else 0.0
        v = float(np.clip(np.rint(v), -camera.MAX_VELOCITY, camera.MAX_VELOCITY))
        return int(camera.state_index(np.clip(obs[0], lo, hi), v))

    def frame(self, stamp: float, observation: np.ndarray, context: Optional[np.ndarray],
              setting: Any = None) -> DemonstrationFrame:
        obs = np.atleast_1d(np.asarray(observation, float))
        if obs.shape != (1,):
            raise TaskInputError('wrong_size', f'operator reading: expected [pan_deg], got {obs}')
        pan = float(obs[0])
        if not (math.isfinite(stamp) and math.isfinite(pan)):
            raise TaskInputError('non_finite', f'stamp {stamp}, pan {pan}')
        tol = float(self.parameters['pan_tolerance_deg'])
        if not PAN_MIN_DEG - tol <= pan <= PAN_MAX_DEG + tol:
            raise TaskInputError('angle_out_of_range', f'pan {pan} deg')
        if context is None:
            raise TaskInputError('no_game_state', 'a camera frame needs the game state X_t')
        x = np.asarray(context, float)
        if x.shape != (N_GAME_FEATURES,):
            raise TaskInputError('wrong_size', f'game state: expected ({N_GAME_FEATURES},), '
                                 f'got {x.shape}')
        if not np.all(np.isfinite(x)):
            raise TaskInputError('non_finite', 'game state contains NaN or inf')
        return DemonstrationFrame(float(stamp), np.array([np.clip(pan, PAN_MIN_DEG, PAN_MAX_DEG)]),
                                  x)

    def camera_sequence(self, sequence: DemonstrationSequence) -> CameraSequence:
        """The :class:`CameraSequence` of a protocol sequence (what bags and baselines use)."""
        rate = sequence.rate_hz or float(self.parameters['frame_rate'])
        return CameraSequence(sequence.context, sequence.observations[:, 0], rate_hz=rate,
                              name=sequence.name)

    def demonstration(self, sequence: DemonstrationSequence) -> Demonstration:
        seq = self.camera_sequence(sequence)
        window = int(self.parameters['game_state_window'])
        if window > 1:
            seq = CameraSequence(camera.window_mean(seq.game_state, window), seq.pan_deg,
                                 seq.rate_hz, seq.name)
        return camera.demonstration_from_sequence(
            seq, self.learner_options, with_start=bool(self.parameters['start_at_operator']))

    # planning
    def game(self, setting: Any, state: int, context: Optional[np.ndarray],
             horizon: int) -> Game:
        """From the learner camera's ``state`` over ``horizon`` frames; ``context``: X over the
        horizon (horizon, 14), :meth:`horizon_context`'s, or one X (14,) held over it."""
        if context is None or np.asarray(context).size == 0:
            raise TaskInputError('no_game_state', 'planning needs the game state')
        horizon = int(horizon) or int(self.parameters['horizon'])
        X = np.asarray(context, float)
        if X.ndim == 1:
            X = np.repeat(X[None], horizon, 0)
        return Game(self.demonstrator_process(None, state, horizon),
                    self.learner_process(None, state, horizon), self.loss(),
                    self.features(None, X, horizon))

    def plan_output(self, policy: np.ndarray, marginals: np.ndarray, state: int,
                    setting: Any = None) -> PlanOutput:
        H = int(np.asarray(policy).shape[0])
        states = mode_rollout(policy, self.learner_process(None, state, H), state)
        velocity = camera.state_velocity(states) * float(self.parameters['frame_rate'])
        return PlanOutput(states, camera.state_pan_deg(states)[:, None],
                          camera.expected_pan(marginals)[:, None], np.asarray(marginals),
                          np.asarray(policy), {'velocity_deg_s': velocity})

    # context over the horizon, body
    def context_model(self, sequences, settings: Mapping[str, Any],
                      horizon: int) -> dict:
        """The window in force and the forecast of X the settings call for, fitted on the
        sequences' X (those longer than the horizon): the ridge forecast with the chosen
        structure and penalty, else X held. (The node's learner sums the ridge's Gram matrices
        across updates instead: the same model to rounding. With 'ridge' fixed and no choice
        yet it validates a penalty itself; here X is held until one is chosen.)"""
        K = int(settings.get('game_state_window', self.parameters['game_state_window']))
        horizon = int(horizon) or int(self.parameters['horizon'])
        games = [np.asarray(s.context, float) for s in sequences if len(s) >= horizon]
        kind = settings.get('forecast', self.parameters['game_forecast'])
        if kind != 'ridge' or 'forecast_ridge' not in settings or not games:
            return {'game_state_window': K, 'forecast': hold_forecast(horizon)}
        forecast = fit_forecast(games, horizon, float(settings['forecast_ridge']),
                                tuple(int(l) for l in settings.get('forecast_lags', LAGS)),
                                int(settings.get('forecast_advect', 0)))
        return {'game_state_window': K, 'forecast': forecast}

    def _model(self, model: Mapping[str, Any], horizon: int) -> tuple:
        """The window and the fitted forecast of ``model``; before any fit, this task's
        window and X held."""
        K = int(model.get('game_state_window', self.parameters['game_state_window']))
        forecast = model.get('forecast')
        if not isinstance(forecast, GameForecast):
            forecast = hold_forecast(int(horizon) or int(self.parameters['horizon']))
        return K, forecast

    def context_frames(self, model: Mapping[str, Any]) -> int:
        """The window's frames or the forecast's history, the longer."""
        K, forecast = self._model(model, 0)
        return max(K, forecast.history_frames)

    def horizon_context(self, setting: Any, history: Optional[np.ndarray], horizon: int,
                        model: Mapping[str, Any]) -> Optional[np.ndarray]:
        """(horizon, 14): the forecast of X (``model['forecast']``) seen through the window
        ``model['game_state_window']`` over the known past (:func:`game_state_ahead`)."""
        if history is None or np.asarray(history).size == 0:
            raise TaskInputError('no_game_state', 'planning needs the recent game state')
        # (the forecast's own horizon: a plan of another one is refused by its planner)
        K, forecast = self._model(model, horizon)
        return game_state_ahead(np.atleast_2d(np.asarray(history, float)), K, forecast)

    def body(self, previous: Any = None) -> CameraTracker:
        """The tracker of the learner camera with this task's pan limits and frame rate; a
        ``previous`` tracker keeps its resets, readings and counts under them."""
        p = self.parameters
        tracker = previous if isinstance(previous, CameraTracker) else CameraTracker()
        tracker.pan_limits = self.learner_options['pan_limits']
        tracker.frame_rate = float(p['frame_rate'])
        tracker.min_transitions = int(p['model_min_transitions'])
        return tracker
