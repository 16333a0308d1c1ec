"""A restart restores the ridge forecast's sums from the model file instead of summing the
learning set again: the same forecasts and commands to the bit, and no design per
demonstration; a model file without the sums still loads (and sums the set)."""
import numpy as np
import pytest

from aioc_ros.online import LearnerConfig, OnlineAIOC
from aioc_ros.online.store import ModelStore
from aioc_ros.tasks.camera import forecast as forecast_module
from aioc_ros.tasks.camera.forecast import ForecastGrams, fit_forecast
from aioc_ros.tasks.camera.sequences import CameraSequence

FR = 60.0
SETTINGS = {'forecast_ridge': 1e-3, 'forecast_lags': [1, 2, 4], 'forecast_advect': 4}


def _sequence(T, seed, name):
    rng = np.random.default_rng(seed)
    X = np.clip(0.5 + np.cumsum(rng.normal(0, 0.03, (T, 14)), axis=0), 0, 1)
    pan = np.clip(np.cumsum(rng.normal(0, 0.6, T)), -25, 25)
    return CameraSequence(X, pan, name=name)


def _config(**kw):
    # Fixed settings (no selection) and the in-thread update: the forecast is what is tested.
    base = dict(horizon=12, min_frames=10, game_state_window=1, lp_bound=10.0,
                game_forecast='ridge', update_method='subgradient', steps_per_demonstration=1,
                batch_size=2, max_demonstrations=4)
    base.update(kw)
    return LearnerConfig(**base)


def _node(path, config=None):
    on = OnlineAIOC(config or _config(), state_file=str(path))
    if not on.learner.settings:
        on.learner.settings = dict(SETTINGS)
    return on


@pytest.fixture
def designs(monkeypatch):
    """How many sequences' designs the forecast sums are built from (one per joining or
    leaving sequence)."""
    count = [0]
    part = ForecastGrams._part

    def counted(self, X):
        count[0] += 1
        return part(self, X)

    monkeypatch.setattr(ForecastGrams, '_part', counted)
    return count


def _commands(on, X, t0=100.0):
    """The pan commands of ``on`` answering the game states of ``X`` (no operator stream:
    each answers the latest game state), one every 6 frames."""
    out = []
    for k in range(len(X)):
        t = t0 + k / FR
        on.on_game_state(X[k], t)
        if k % 6 == 5:
            cmd = on.control(t)
            out.append(np.r_[cmd.pan_deg, cmd.plan.output.positions[:, 0]])
    return np.array(out)


def test_a_restart_restores_the_sums_and_gives_the_same_forecasts_and_commands(tmp_path,
                                                                                designs):
    path = tmp_path / 'learner.npz'
    # The one-LP fit: the model at n is a function of the set, so w goes on alike too.
    config = _config(update_method='lp', lp_max_iter=10)
    on = _node(path, config)
    for k in range(7):            # beyond max_demonstrations: sequences left the sums
        on.learn(_sequence(40 + 3 * k, k, f's{k}'))
    assert on.learner.forecast.kind == 'ridge'
    assert on.learner.dropped == 3
    designs[0] = 0
    again = _node(path, config)
    assert again.persistence['status'] == 'loaded'
    assert designs[0] == 0                    # nothing summed: restored
    assert not [m for m in again.load_messages if 'forecast' in m[1]]
    np.testing.assert_array_equal(again.learner.forecast.coef, on.learner.forecast.coef)
    # The sums of the set summed afresh round differently (they are not what is restored).
    fresh = fit_forecast([s.game_state for s in on.learner.sequences], 12, 1e-3, (1, 2, 4), 4)
    np.testing.assert_allclose(fresh.coef, on.learner.forecast.coef, rtol=1e-9, atol=1e-12)
    X = _sequence(120, 99, 'play').game_state
    np.testing.assert_array_equal(_commands(again, X), _commands(on, X))
    # And both go on alike: the next demonstration replaces the oldest in both sums.
    for node in (on, again):
        node.learn(_sequence(50, 42, 'next'))
    np.testing.assert_array_equal(again.learner.forecast.coef, on.learner.forecast.coef)
    np.testing.assert_array_equal(again.learner.current_weights(),
                                  on.learner.current_weights())
    on.close()
    again.close()


def test_members_that_left_the_set_since_the_save_are_read_back_from_the_journal(tmp_path,
                                                                                  designs):
    path = tmp_path / 'learner.npz'
    on = _node(path)
    for k in range(5):
        on.learn(_sequence(40, k, f's{k}'))
    # Two accepted, journaled, not yet learned when the node stops: the restarted learning
    # set holds them, and two of the saved sums' members are no longer in it.
    late = [_sequence(45, 10 + k, f'late{k}') for k in range(2)]
    for s in late:
        assert on.journal_sequence(s) is not None
    designs[0] = 0
    again = _node(path)
    assert [s.name for s in again.learner.sequences] == ['s3', 's4', 'late0', 'late1']
    assert again.relearn_pending == 2
    # In force: the saved forecast, as w is the saved one (both learn the late ones next).
    assert designs[0] == 0
    np.testing.assert_array_equal(again.learner.forecast.coef, on.learner.forecast.coef)
    again.relearn()
    assert designs[0] == 4                    # two subtracted, two added; not the whole set
    on.learn(late)                            # the node that did not stop, at the same set
    np.testing.assert_array_equal(again.learner.forecast.coef, on.learner.forecast.coef)


def test_a_model_file_without_sums_loads_and_sums_the_learning_set(tmp_path, designs):
    path = tmp_path / 'learner.npz'
    on = _node(path)
    for k in range(3):
        on.learn(_sequence(40, k, f's{k}'))
    store = ModelStore(str(path))
    assert store.load_forecast_sums() is not None
    # As a version without the sums wrote it.
    model = store.load(on.learner.feature_names)
    store.save(model, on.learner.feature_names)
    assert store.load_forecast_sums() is None
    designs[0] = 0
    again = _node(path)
    assert again.persistence['status'] == 'loaded'
    assert designs[0] == 3                    # summed afresh over the set
    np.testing.assert_allclose(again.learner.forecast.coef, on.learner.forecast.coef,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(again.learner.current_weights(),
                                  on.learner.current_weights())
    # Its next save has the sums again.
    again.learn(_sequence(40, 7, 's7'))
    assert store.load_forecast_sums() is not None


def test_sums_whose_member_is_gone_from_the_journal_are_summed_afresh(tmp_path, designs):
    path = tmp_path / 'learner.npz'
    on = _node(path)
    for k in range(5):
        on.learn(_sequence(40, k, f's{k}'))
    for k in range(2):
        on.journal_sequence(_sequence(45, 10 + k, f'late{k}'))
    # The oldest member (left the set with the late ones) removed from the journal.
    sums = ModelStore(str(path)).load_forecast_sums()
    (tmp_path / 'learner.journal' / f'{sums.labels[0]:08d}.npz').unlink()
    designs[0] = 0
    again = _node(path)
    assert again.persistence['status'] == 'loaded'
    notes = [m for m in again.load_messages if 'forecast sums not restored' in m[1]]
    assert len(notes) == 1 and f'{sums.labels[0]:08d}' in notes[0][1]
    assert designs[0] == 4                    # the learning set, summed afresh
    on.learn([again.learner.sequences[-2], again.learner.sequences[-1]])
    np.testing.assert_allclose(again.learner.forecast.coef, on.learner.forecast.coef,
                               rtol=1e-9, atol=1e-12)


def test_restored_sums_are_checked_against_their_structure():
    rng = np.random.default_rng(3)
    games = [rng.random((30, 14)) for _ in range(3)]
    grams = ForecastGrams(12, (1, 2), 0)
    model = grams.fit(games, 1e-2, labels=[5, 6, 7])
    sums = grams.sums()
    assert sums.labels == (5, 6, 7) and sums.G.shape == (11, 1 + 14 * 3, 1 + 14 * 3)
    back = ForecastGrams.restored(sums, games)
    np.testing.assert_array_equal(back.fit(games, 1e-2).coef, model.coef)
    assert ForecastGrams(12, (1, 2), 0).sums() is None          # nothing summed yet
    assert ForecastGrams(12).fit(games, 1e-2) is not None
    unlabelled = ForecastGrams(12, (1, 2), 0)
    unlabelled.fit(games, 1e-2)
    assert unlabelled.sums() is None          # a member without a label is not restorable
    from dataclasses import replace
    with pytest.raises(ValueError, match='do not fit'):
        ForecastGrams.restored(replace(sums, lags=(1, 2, 4)), games)
    with pytest.raises(ValueError, match='labels'):
        ForecastGrams.restored(sums, games[:2])
    with pytest.raises(ValueError, match='do not fit'):
        ForecastGrams.restored(replace(sums, G=sums.G * np.nan), games)
    assert forecast_module.GramSums is type(sums)
