"""The task protocol and registry (aioc_ros.tasks.base), and the camera behind it.

The camera adapter must reproduce what the node does today (aioc_ros.online), so the
equivalence tests below compare against online's own functions.
"""
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from aioc_ros.core import solve_game
from aioc_ros.tasks.camera.sequences import CameraSequence
from aioc_ros.tasks import base
from aioc_ros.tasks.base import (DemonstrationSequence, Task, TaskInputError, available_tasks,
                                 get_task, make_task, mode_rollout)
from aioc_ros.tasks.camera.task import CameraTask
from aioc_ros.tasks.navigation import NavigationTask


def test_builtins_resolve_and_implement_the_protocol():
    assert get_task('camera') is CameraTask and get_task('navigation') is NavigationTask
    for name in ('camera', 'navigation'):
        task = make_task(name)
        assert isinstance(task, Task) and task.name == name
        assert len(task.feature_names) > 0


def test_unknown_task_lists_the_available_ones():
    with pytest.raises(ValueError, match=r"unknown task 'nope'; available: camera, navigation"):
        get_task('nope')


def test_setup_py_registers_both_builtins_as_entry_points():
    from importlib.metadata import entry_points
    names = {ep.name: ep.value for ep in entry_points(group=base.ENTRY_POINT_GROUP)}
    assert names.get('camera') == base.BUILTIN_TASKS['camera']
    assert names.get('navigation') == base.BUILTIN_TASKS['navigation']


def test_third_party_task_through_an_entry_point(monkeypatch):
    ep = EntryPoint(name='maze', value='aioc_ros.tasks.navigation:NavigationTask',
                    group=base.ENTRY_POINT_GROUP)
    monkeypatch.setattr(base, 'entry_points', lambda group: [ep] if group == ep.group else [])
    assert 'maze' in available_tasks()
    task = make_task('maze', {'size': 4})
    assert isinstance(task, NavigationTask) and task.size == 4
    # A third party cannot shadow a built-in.
    shadow = EntryPoint(name='camera', value='aioc_ros.tasks.navigation:NavigationTask',
                        group=base.ENTRY_POINT_GROUP)
    monkeypatch.setattr(base, 'entry_points', lambda group: [shadow])
    assert get_task('camera') is CameraTask


def test_unknown_parameters_are_refused_with_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown parameters \['slipp'\]; known: .*'slip'"):
        make_task('camera', {'slipp': 0.1})
    with pytest.raises(ValueError, match='p_learner'):
        make_task('navigation', {'p_learner': 0.0})
    with pytest.raises(ValueError):
        make_task('camera', {'max_speed': 5})


def _camera_frames(task, T=50, seed=0):
    rng = np.random.default_rng(seed)
    pan = np.clip(4.0 + np.cumsum(rng.normal(0, 0.8, T)), -30, 30)
    X = rng.dirichlet(np.ones(14), T)
    return [task.frame(k / 60.0, [pan[k]], X[k], None) for k in range(T)], pan, X


def test_camera_frames_are_validated_by_reason():
    task = CameraTask()
    for obs, ctx, reason in (([float('nan')], np.zeros(14), 'non_finite'),
                             ([31.0], np.zeros(14), 'angle_out_of_range'),
                             ([0.0], np.zeros(13), 'wrong_size'),
                             ([0.0], None, 'no_game_state'),
                             ([0.0], np.full(14, np.inf), 'non_finite')):
        with pytest.raises(TaskInputError) as e:
            task.frame(1.0, obs, ctx, None)
        assert e.value.reason == reason
    # Within the tolerance: accepted and clipped, as the node does.
    assert task.frame(1.0, [30.4], np.zeros(14), None).observation[0] == 30.0


@pytest.mark.parametrize('params', [dict(), dict(slip=0.2, max_speed=1, game_state_window=5)])
def test_camera_demonstration_is_the_nodes(params):
    from aioc_ros.online import LearnerConfig, node_demonstration
    task = CameraTask(params)
    frames, pan, X = _camera_frames(task)
    seq = DemonstrationSequence.from_frames(frames, name='s0')
    assert abs(seq.rate_hz - 60.0) < 1e-9
    ours = task.demonstration(seq)
    cfg = LearnerConfig.from_dict(params)
    # The node's window is chosen by validation ('auto'): compare at the task's window.
    theirs = node_demonstration(CameraSequence(X, pan, name='s0'), cfg.learner_options(),
                                int(task.parameters['game_state_window']))
    np.testing.assert_allclose(ours.feature_counts, theirs.feature_counts)
    np.testing.assert_array_equal(ours.learner.mask, theirs.learner.mask)
    np.testing.assert_array_equal(ours.learner.initial, theirs.learner.initial)
    np.testing.assert_array_equal(ours.demonstrator.initial, theirs.demonstrator.initial)


@pytest.mark.parametrize('params', [dict(game_state_window=1), dict(slip=0.3, max_speed=1)])
def test_camera_plan_is_the_receding_horizon_game_of_its_model(params):
    """The planner's camera plan is the equilibrium of the camera model's game from the
    learner's state (the human's process against the learner's, the pan loss, the features of
    the horizon's X), its path the most likely action's most likely successor at every step."""
    from aioc_ros.online import LearnerConfig, camera_planner
    from aioc_ros.tasks import camera
    H = 12
    cfg = LearnerConfig.from_dict({**params, 'horizon': H})
    task = cfg.make_task()
    rng = np.random.default_rng(3)
    history = rng.dirichlet(np.ones(14), 8)
    w = rng.normal(0, 0.5, len(task.feature_names))
    state = task.state(None, [7.2, 60.0])           # 7 deg, 1 deg per frame
    assert state == 37 * 5 + 3
    x = camera.forecast_window_mean(history, int(task.parameters['game_state_window']), H)
    plan = camera_planner(cfg).plan(None, state, w, x, 2.0)
    learner = camera.camera_process(H, state, **task.learner_options)
    ref = solve_game(camera.camera_process(H, state, **camera.HUMAN_OPTIONS), learner,
                     camera.camera_loss(), camera.camera_features(x), w, tol=cfg.plan_tol)
    likely = np.argmax(learner.probabilities, axis=-1)
    states = [state]
    for t in range(H - 1):
        a = int(np.argmax(ref.learner_policy[t, states[-1]]))
        states.append(int(learner.successors[a, states[-1], likely[a, states[-1]]]))
    out = plan.output
    np.testing.assert_array_equal(out.states, states)
    np.testing.assert_array_equal(out.positions[:, 0], camera.state_pan_deg(np.array(states)))
    np.testing.assert_array_equal(out.extras['velocity_deg_s'],
                                  camera.state_velocity(np.array(states)) * cfg.frame_rate)
    np.testing.assert_array_equal(out.expected_positions[:, 0],
                                  camera.expected_pan(ref.learner_marginals))
    assert plan.value == ref.value and plan.stamp == 2.0 and plan.state == state
    assert out.next_waypoint.shape == (1,)
    # X held: one X (14,) stands for the horizon's.
    held = camera_planner(cfg).plan(None, state, w, history[-1], 2.0)
    same = camera_planner(cfg).plan(None, state, w, np.repeat(history[-1:], H, 0), 2.0)
    np.testing.assert_array_equal(held.states, same.states)


def test_mode_rollout_follows_the_most_likely_action_and_successor():
    from aioc_ros.tasks import gridworld as gw
    p = gw.grid_process(3, 0.8, 0, 8)
    pi = np.zeros((5, 9, 4))
    pi[:, :, 2] = 1.0                          # always east
    pi[2:, :, 0], pi[2:, :, 2] = 1.0, 0.0      # then north
    np.testing.assert_array_equal(mode_rollout(pi, p, 0), [0, 1, 2, 5, 8])


def test_sequence_needs_frames():
    with pytest.raises(TaskInputError) as e:
        DemonstrationSequence.from_frames([])
    assert e.value.reason == 'empty_sequence'


@pytest.mark.parametrize('name', ['camera', 'navigation'])
def test_a_sequence_persists_through_npz_without_knowing_the_task(tmp_path, name):
    """What a task-independent journal does: sequence arrays + setting_arrays in, and the same
    core demonstration out."""
    from aioc_ros.tasks import gridworld as gw
    from aioc_ros.tasks import navigation as nav
    task = make_task(name, {'size': 5} if name == 'navigation' else {})
    if name == 'camera':
        frames, _, _ = _camera_frames(task, T=40)
        setting = None
    else:
        rng = np.random.default_rng(2)
        t = gw.make_task(rng, rng.uniform(0, 1, 7), size=5, p_demonstrator=1.0, n_obstacles=3)
        setting = task.update_setting(None, 'terrain',
                                      nav.terrain_from_cell_features(t.cell_features, 5))
        setting = task.update_setting(setting, 'map', (nav.occupancy_from_obstacles(
            t.obstacles, 5), 1.0, (0.0, 0.0, 0.0)))
        setting = task.update_setting(setting, 'goal', nav.cell_to_world(setting.geometry,
                                                                          [t.target])[0])
        xy = nav.cell_to_world(setting.geometry, t.states)
        frames = [task.frame(0.1 * k, p, None, setting) for k, p in enumerate(xy)]
    seq = DemonstrationSequence.from_frames(frames, setting, 'one')
    np.savez(tmp_path / 'j.npz', stamps=seq.stamps, observations=seq.observations,
             context=seq.context, **{f'setting.{k}': v
                                     for k, v in task.setting_arrays(seq.setting).items()})
    with np.load(tmp_path / 'j.npz') as z:
        arrays = {k[len('setting.'):]: z[k] for k in z.files if k.startswith('setting.')}
        back = DemonstrationSequence('one', z['stamps'], z['observations'], z['context'],
                                     task.setting_from_arrays(arrays), seq.rate_hz)
    a, b = task.demonstration(seq), task.demonstration(back)
    np.testing.assert_array_equal(a.feature_counts, b.feature_counts)
    np.testing.assert_array_equal(a.learner.mask, b.learner.mask)


# -- what a task declares beyond its game: validated settings, horizon context, body ----------

def test_validated_settings_are_the_ones_the_node_chooses():
    from aioc_ros.online import LearnerConfig, TaskLearnerConfig
    from aioc_ros.online.config import SELECTABLE, UNSELECTED
    cam = {v.name: v for v in CameraTask().validated_settings}
    assert list(cam) == list(SELECTABLE) and {v.key for v in cam.values()} == set(UNSELECTED)
    c = LearnerConfig()
    assert c.candidates('game_state_window') == cam['game_state_window'].candidates
    assert c.candidates('lp_bound') == cam['lp_bound'].candidates
    assert c.candidates('game_forecast') == cam['game_forecast'].candidates
    assert c.resolve({}) == {v.key: v.initial() for v in cam.values()}
    # Only the box is ordered (ties go to the smaller box); windows and forecasts go by loss.
    assert [v.name for v in cam.values() if v.ordered] == ['lp_bound']
    (bound,) = NavigationTask().validated_settings
    assert bound.name == 'lp_bound' and bound.ordered
    assert TaskLearnerConfig().bound_candidates() == bound.candidates
    # Navigation's unselected bound is its grid's middle, whatever grid the node is given.
    assert bound.initial() == 10.0 and bound.initial((0.3, 1.0, 3.0)) == 1.0


def test_camera_horizon_context_is_the_forecast_through_the_window():
    from aioc_ros.tasks.camera.forecast import fit_forecast, hold_forecast
    from aioc_ros.tasks.camera.task import game_state_ahead
    rng = np.random.default_rng(5)
    games = [rng.dirichlet(np.ones(14), 90) for _ in range(3)]
    task = CameraTask()
    for forecast in (hold_forecast(12), fit_forecast(games, 12, 1e-2)):
        for K in (1, 8, 60):
            model = {'game_state_window': K, 'forecast': forecast}
            need = task.context_frames(model)
            assert need == max(K, forecast.history_frames)
            hist = games[0][:70][-need:]
            x = task.horizon_context(None, hist, 12, model)
            assert x.shape == (12, 14)
            np.testing.assert_array_equal(x, game_state_ahead(hist, K, forecast))
    # Held X through X_t's window is the latest X, as the paper plans.
    x = task.horizon_context(None, games[1][:5], 12,
                             {'game_state_window': 1, 'forecast': hold_forecast(12)})
    np.testing.assert_array_equal(x, np.repeat(games[1][4][None], 12, 0))
    nav = NavigationTask()
    assert nav.context_frames({}) == 0 and nav.horizon_context(None, None, 5, {}) is None


def test_camera_body_is_its_tracker_and_keeps_its_state_across_new_parameters():
    from aioc_ros.tasks import camera
    from aioc_ros.tasks.camera.tracker import CameraTracker
    task = CameraTask({'pan_min': -10, 'pan_max': 10, 'frame_rate': 30.0,
                       'model_min_transitions': 4})
    body = task.body()
    assert isinstance(body, CameraTracker)
    assert body.pan_limits == (-10, 10) and body.frame_rate == 30.0
    body.reset(1.0, 25.0)                     # beyond the learner's limits: clipped to them
    assert body.current(1.0) == camera.state_index(10, 0)
    again = CameraTask({'pan_min': -20, 'pan_max': 20}).body(body)
    assert again is body and again.pan_limits == (-20, 20) and again.frame_rate == 60.0
    assert again.current(1.0) == camera.state_index(10, 0)      # its reset is kept
    assert NavigationTask().body() is None


def test_camera_context_model_is_the_learners_forecast():
    """The camera task's context model on the learning set is the forecast the node's learner
    fitted with the same settings (it sums Gram matrices across updates: equal to rounding)."""
    from aioc_ros.online import LearnerConfig, OnlineAIOC
    from aioc_ros.tasks.base import DemonstrationSequence
    rng = np.random.default_rng(2)
    seqs = [CameraSequence(rng.dirichlet(np.ones(14), 80), np.clip(np.cumsum(
        rng.normal(0, 1, 80)), -30, 30), name=f's{k}') for k in range(4)]
    on = OnlineAIOC(LearnerConfig(learn=False, horizon=12))
    w = np.zeros(len(CameraTask.feature_names))
    for settings in ({'game_state_window': 10, 'lp_bound': 3.0, 'forecast': 'ridge',
                      'forecast_ridge': 1e-2, 'forecast_lags': [1, 2, 4], 'forecast_advect': 8,
                      'selected_at': 3},
                     {'game_state_window': 30, 'lp_bound': 3.0, 'forecast': 'hold',
                      'selected_at': 3}):
        on.learner.set_state(w, w, 1, seqs, settings=settings)
        protocol = [DemonstrationSequence(s.name, np.arange(len(s)) / 60.0, s.pan_deg[:, None],
                                          s.game_state) for s in seqs]
        model = CameraTask().context_model(protocol, settings, 12)
        w_, K, forecast = on.learner.current_model()
        assert model['game_state_window'] == K == settings['game_state_window']
        assert model['forecast'].kind == forecast.kind == settings['forecast']
        hist = seqs[0].game_state[:70]
        np.testing.assert_allclose(model['forecast'].predict(hist), forecast.predict(hist),
                                   rtol=1e-9, atol=1e-12)
        assert CameraTask().context_frames(model) == max(K, forecast.history_frames)
