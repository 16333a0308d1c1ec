"""The task-generic facade (OnlineTaskAIOC) driving the camera task through the protocol alone:
frames of the operator's pan with the game state X_t as their context, the box bound by
validation, plans with the camera's horizon context (X held through the window) from its body
(the tracker)."""
import numpy as np

from aioc_ros.online import OnlineTaskAIOC, TaskLearnerConfig
from aioc_ros.tasks import camera
from aioc_ros.tasks.camera.task import CameraTask, game_state_ahead
from aioc_ros.tasks.camera.forecast import hold_forecast
from aioc_ros.tasks.camera.tracker import CameraTracker
from test_online_schedule import _operator

FR, H, K = 60.0, 12, 10


def test_the_generic_facade_learns_and_plans_the_camera_through_the_protocol():
    params = {'horizon': H, 'game_state_window': K, 'game_forecast': 'hold'}
    task = CameraTask(params)
    config = TaskLearnerConfig(task='camera', task_parameters=params, min_frames=10,
                               lp_max_iter=15, selection_bounds=(1.0, 3.0), selection_growth=0,
                               max_frames=7200)
    on = OnlineTaskAIOC(task, config)
    try:
        assert isinstance(on.body, CameraTracker)
        t = 100.0
        for k, seq in enumerate(_operator(3, window=10)):
            on.on_marker(f'begin s{k}', t)
            for j in range(len(seq)):
                t += 1 / FR
                assert on.on_frame(t, [seq.pan_deg[j]], t, seq.game_state[j])
            on.on_marker(f'end s{k}', t)
            t += 1.0
            on.learn(on.finished_sequences(t))
        st = on.status()
        assert st['task'] == 'camera' and st['updates'] == 3 and st['rejected_total'] == 0
        assert st['settings/lp_bound/source'] == 'chosen'
        assert st['settings/game_state_window'] == K
        assert st['settings/game_state_window/source'] == 'fixed'
        w = on.learner.current_weights()
        assert w.shape == (len(camera.FEATURE_NAMES),) and np.any(w != 0)
        # The learner camera's reading is its body's state; the plan sees X held through the
        # window over the newest frames' X, and the tracker follows the plan.
        seen = []
        game = task.game
        task.game = lambda *a: (seen.append(a[2]), game(*a))[1]
        assert on.on_learner_pose(np.array([8.0, 0.0]), t)
        cmd = on.control(t)
        assert cmd is not None and cmd.fresh
        assert int(cmd.plan.states[0]) == camera.state_index(8, 0)
        X = _operator(3, window=10)[-1].game_state
        np.testing.assert_allclose(seen[-1], game_state_ahead(X[-K:], K, hold_forecast(H)))
        assert on.body.plan is on.last_plan
        pan = cmd.plan.positions[:, 0]
        assert np.all(np.abs(np.diff(pan)) <= task.learner_options['max_speed'])
    finally:
        on.close()
