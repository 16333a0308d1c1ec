"""Online Algorithm 2: the Lagrange weights w learned from a growing demonstration set."""
from __future__ import annotations

import functools
import threading
import time
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

from ..core import Demonstration, evaluate
from ..tasks.camera.sequences import CameraSequence
from ..tasks import camera
from .config import LearnerConfig
from .demonstrations import node_demonstration
from ..tasks.camera.forecast import LAGS, ForecastGrams, GameForecast, GramSums, hold_forecast
from .schedule import ScheduledLearning
from .selection import fit_forecast_validated, select_job
from .update_process import NODE_PRICE_LIMIT, UpdateAbandoned, UpdateProcessClient, fit_lp_job

# Warm-start strategy sets are kept for the newest this many demonstrations (each takes a few
# MB: 305 states x T frames per strategy, up to max_strategies of them). An older one drawn
# into a batch is solved from its last sets, which are then dropped: w has moved since it was
# last drawn, so they were a weak start anyway, and keeping them for the whole set made the
# learner grow to 2 GB at 200 demonstrations of 6 s (benchmarks/bench_soak.py).
WARM_STARTS_KEPT = 8


@dataclass(frozen=True)
class UpdateReport:
    """What one online update did (published on /diagnostics)."""

    steps: int
    demonstrations_used: int          # distinct demonstrations in this update's batches
    demonstrations_total: int
    objective: float                  # batch F(w) at the last step (before it)
    gradient_norm: float
    max_gap: float                    # largest certified gap of the batch's equilibria (lp: of F at the new w)
    iterations: int                   # double-oracle iterations, summed
    seconds: float
    selection: Optional[dict] = None  # the new settings when this update chose them


def selection_context(config: LearnerConfig) -> dict:
    """What a selection was made for besides the data (JSON): another one makes the next
    update choose again."""
    from .config import SELECTABLE
    return {'candidates': {n: list(config.candidates(n)) for n in SELECTABLE},
            'learner': {k: list(v) if isinstance(v, tuple) else v
                        for k, v in config.learner_options().items()},
            'horizon': config.horizon, 'control_rate': config.control_rate,
            'plan_tol': config.plan_tol, 'lp_max_iter': config.lp_max_iter,
            'growth': config.selection_growth, 'tie_se': config.selection_tie_se,
            'sweeps': config.selection_sweeps, 'forecasts': config.selection_forecasts}


class OnlineLearner(ScheduledLearning, UpdateProcessClient):
    """Lagrange weights w learned online from a growing demonstration set.

    Each update takes ``steps_per_demonstration`` AdaGrad subgradient steps. A step's batch is
    the newest demonstration and up to ``batch_size - 1`` earlier ones drawn at random, so an
    update costs the same however many demonstrations the set holds (the stochastic subgradient
    of the mean objective; AdaGrad's accumulator keeps steps shrinking across updates). Each
    demonstration keeps its warm-start strategy sets between steps, pruned beyond
    ``max_strategies`` (solver-math.md: warm starts grow).

    ``settings`` (JSON, saved and restored verbatim with the model) holds what selection chose
    (:mod:`aioc_ros.online.selection`): ``game_state_window``, ``lp_bound``, ``forecast`` and
    their validation losses. Fits and choices follow the fixed schedule of
    :mod:`aioc_ros.online.schedule` (:meth:`update`, :meth:`settle`): with the one-LP fit
    (``update_method='lp'``, the default) the model after n demonstrations is a function of
    them. Choices run in the update process. Until the new w is fitted the planner keeps the
    old settings: weights, window and forecast change together (:meth:`current_model`).

    The subgradient steps (``update_method='subgradient'``) are a chain: each update's steps
    start from the last w, so that model depends on how demonstrations were batched into
    updates, and it does not settle beyond its updates.
    """

    def __init__(self, config: LearnerConfig, seed: int = 0):
        self.config = config
        K = len(camera.FEATURE_NAMES)
        self.weights = np.zeros(K)
        self.accumulator = np.zeros(K)
        self.updates = 0
        self.sequences: List[CameraSequence] = []
        # The journal entry of each sequence (None without a journal), to record what is learned.
        self.entry_ids: List[Optional[int]] = []
        # Settings chosen for this learner (e.g. by validation): saved with the model verbatim.
        self.settings: Dict = {}
        self.dropped = 0        # demonstrations that left the learning set (max_demonstrations)
        self._demos: List[Optional[Demonstration]] = []
        self._sets: list = []
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()      # guards weights for readers on other threads
        self._init_update_process()
        self.forecast: GameForecast = hold_forecast(config.horizon)
        # The ridge forecast's sums behind ``forecast`` (None: hold, or a member without a
        # journal entry), saved with the model so that a restart need not sum the set again.
        self.forecast_sums: Optional[GramSums] = None
        self._forecast_grams: Optional[ForecastGrams] = None
        # Where the one-LP fits save their progress (update_process.FitCheckpoint; the
        # facade puts it next to the model file): a fit cut short by a kill resumes there.
        self.fit_checkpoint: Optional[str] = None

    def in_force(self) -> dict:
        """game_state_window, lp_bound and forecast in use (config.resolve of the settings)."""
        return self.config.resolve(self.settings)

    def current_model(self):
        """``(w, window, forecast)`` as one consistent triple for the planner."""
        with self._lock:
            window = int(self.config.resolve(self.settings)['game_state_window'])
            return self.weights.copy(), window, self.forecast

    @property
    def feature_names(self) -> list:
        return list(camera.FEATURE_NAMES)

    def current_weights(self) -> np.ndarray:
        with self._lock:
            return self.weights.copy()

    def _restore(self, weights: np.ndarray, accumulator: np.ndarray, updates: int,
                 settings: dict, forecast_grams: Optional[ForecastGrams] = None) -> None:
        """set_state's part for the camera (the demonstrations are built again when used).
        ``forecast_grams``: the ridge forecast's sums as saved with the model, over the
        members they were saved with (some may have left the set since): the forecast in force
        is theirs, as w is the saved one, when the settings call for their structure, and the
        next update moves them to the set; otherwise the forecast is summed over the set."""
        if forecast_grams is not None:
            self._forecast_grams = forecast_grams
        self._demos = [None] * len(self.sequences)
        self._sets = [None] * len(self.sequences)
        with self._lock:
            self.accumulator = np.asarray(accumulator, float).copy()
            self.updates = updates
        self._install(settings, np.asarray(weights, float), as_saved=forecast_grams is not None)

    def reconfigure(self, config: LearnerConfig) -> None:
        """New parameters; a new learner embodiment or window invalidates the built
        demonstrations, a new horizon the forecast."""
        old, self.config = self.config, config
        if config.features_key(config.resolve(self.settings)['game_state_window']) != \
                old.features_key(old.resolve(self.settings)['game_state_window']):
            self._demos = [None] * len(self.sequences)
            self._sets = [None] * len(self.sequences)
        if config.horizon != old.horizon or config.resolve(self.settings)['forecast'] != \
                old.resolve(self.settings)['forecast']:
            self._install(self.settings)

    # settings
    def _forecast_for(self, settings: dict, as_saved: bool = False) -> GameForecast:
        """The forecast the settings call for, fitted on every demonstration (``as_saved``:
        on the members of the sums restored with the model, when their structure is the
        settings')."""
        c = self.config
        H = c.horizon
        members = [(s.game_state, e) for s, e in zip(self.sequences, self.entry_ids)
                   if len(s) >= H]
        games = [X for X, _ in members]
        if c.resolve(settings)['forecast'] != 'ridge' or not games:
            return hold_forecast(H)
        ridge = settings.get('forecast_ridge')
        # (state files from before the structure was chosen have no advection: the old model)
        lags = tuple(settings.get('forecast_lags', LAGS))
        advect = settings.get('forecast_advect', 0)
        if ridge is None:           # 'ridge' fixed and no selection yet: its own validation
            if len(games) < 2:
                return hold_forecast(H)
            cut = len(games) - max(1, len(games) // 3)
            m = fit_forecast_validated(games[:cut], games[cut:], H)
            ridge, lags, advect = m.ridge, m.lags, m.advect
        # Summed Gram matrices kept between updates: a refit costs the sequences that joined
        # and left, not the whole set (a full refit grew the update with the set).
        key = (int(H), tuple(int(l) for l in lags), int(advect))
        if self._forecast_grams is None or self._forecast_grams.key != key:
            self._forecast_grams = ForecastGrams(H, lags, int(advect))
        elif as_saved:
            return self._forecast_grams.solve(ridge)
        return self._forecast_grams.fit(games, ridge, [e for _, e in members])

    def _install(self, settings: dict, weights: Optional[np.ndarray] = None,
                 as_saved: bool = False) -> None:
        """New settings (and the w fitted with them) in force together."""
        forecast = self._forecast_for(settings, as_saved)
        sums = self._forecast_grams.sums() if forecast.kind == 'ridge' else None
        window = self.config.resolve(settings)['game_state_window']
        with self._lock:
            if window != self.config.resolve(self.settings)['game_state_window']:
                self._demos = [None] * len(self.sequences)
                self._sets = [None] * len(self.sequences)
            self.settings = settings
            self.forecast = forecast
            self.forecast_sums = sums
            if weights is not None:
                self.weights = np.asarray(weights, float).copy()

    # the schedule's hooks (schedule.py)
    def _selects(self) -> bool:
        return self.config.selects

    def _selection_from(self) -> int:
        return self.config.selection_from

    def _context(self) -> dict:
        return selection_context(self.config)

    def _choose(self, sequences: list) -> dict:
        # In the update process (never in the node's): one fit per candidate window and
        # bound, and the node's control simulated on the held-out demonstrations.
        return self._in_process(select_job, sequences, self.config)

    def settle(self) -> Optional[UpdateReport]:
        if self.config.update_method != 'lp':      # (steps: no fit on everything to make)
            return None
        return ScheduledLearning.settle(self)

    def add(self, seq: CameraSequence, entry_id: Optional[int] = None) -> None:
        """One more demonstration; beyond ``max_demonstrations`` the oldest leave the learning
        set (they stay in the journal)."""
        self.sequences.append(seq)
        self.entry_ids.append(entry_id)
        self._demos.append(None)
        self._sets.append(None)
        aged = len(self._sets) - 1 - WARM_STARTS_KEPT
        if aged >= 0:           # no longer among the newest: its warm start goes
            self._sets[aged] = None
        excess = len(self.sequences) - self.config.max_demonstrations
        if excess > 0:
            del self.sequences[:excess], self._demos[:excess], self._sets[:excess]
            del self.entry_ids[:excess]
            self.dropped += excess

    def _demo(self, i: int) -> Demonstration:
        if self._demos[i] is None:
            self._demos[i] = node_demonstration(self.sequences[i], self.config.learner_options(),
                                                self.in_force()['game_state_window'])
        return self._demos[i]

    def _fit(self, settings: dict, start: float, selection: Optional[dict],
             steps: Optional[int] = None) -> Optional[UpdateReport]:
        """The fit with ``settings`` on every demonstration (the one-LP fit), or, with
        ``update_method='subgradient'``, steps with the newest demonstration in every batch."""
        c = self.config
        n = len(self.sequences)
        settings = {**settings, 'fitted_on': self.received}
        if c.update_method == 'lp':
            return self._update_lp(settings, selection, start)
        self._install(settings)        # the forecast learns the new demonstrations
        steps = c.steps_per_demonstration if steps is None else steps
        if n == 0 or steps <= 0:
            return None
        used = set()
        F = gnorm = max_gap = 0.0
        iterations = 0
        w = self.current_weights()
        for _ in range(steps):
            if self._closed.is_set():
                raise UpdateAbandoned('the learner was closed during an update; w kept')
            others = np.arange(n - 1)
            k = min(c.batch_size - 1, others.size)
            batch = [n - 1] + (list(self._rng.choice(others, size=k, replace=False)) if k else [])
            used.update(batch)
            demos = [self._demo(i) for i in batch]
            sets = [self._sets[i] for i in batch]
            values, phis, gaps, iters = evaluate(demos, w, sets, c.solve_tol, c.max_strategies)
            for i, s in zip(batch, sets):
                self._sets[i] = s if i >= n - WARM_STARTS_KEPT else None
            counts = np.mean([d.feature_counts for d in demos], axis=0)
            g = np.mean(phis, axis=0) - counts + c.l2 * w
            F = float(np.mean(values) - w @ counts + 0.5 * c.l2 * w @ w)
            gnorm = float(np.linalg.norm(g))
            max_gap = max(max_gap, float(max(gaps)))
            iterations += int(sum(iters))
            self.accumulator += g * g
            w = w - c.step_size * g / (np.sqrt(self.accumulator) + 1e-12)
            with self._lock:
                self.weights = w.copy()
        self.updates += 1
        return UpdateReport(steps, len(used), n, F, gnorm, max_gap, iterations,
                            time.perf_counter() - start, selection)


    def _update_lp(self, settings: dict, selection: Optional[dict], start: float) -> UpdateReport:
        """w = argmin F over the box |w| <= lp_bound, by column/row generation (learn_lp).

        Cold in the update process (the demonstrations built for the last fit are reused),
        pricing at most NODE_PRICE_LIMIT demonstrations in each of its lp_max_iter rounds, so
        its work stays bounded however large the set grows (plus one pricing of every
        demonstration: the report's max_gap is the certified gap of the w it returns). Rounds
        are its only budget: its w is a function of the demonstrations and the settings (to
        the tolerance of FitCheckpoint when a kill cut the fit short and it resumed).
        """
        c = self.config
        n = len(self.sequences)
        use = c.resolve(settings)
        job = functools.partial(fit_lp_job, stabilised=True, price_limit=NODE_PRICE_LIMIT,
                                details=True, checkpoint=self.fit_checkpoint)
        w, iterations, objective, gradient_norm, info = self._in_process(
            job, list(self.sequences), c.learner_options(), use['game_state_window'],
            use['lp_bound'], c.lp_max_iter)
        self._install(settings, w)
        self.updates += 1
        return UpdateReport(iterations, n, n, objective, gradient_norm, info['gap'], iterations,
                            time.perf_counter() - start, selection)
