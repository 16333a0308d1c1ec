"""An experiment hook, not part of the package: several windows of X side by side in one set of
camera features, so that the fit of w weights them instead of validation choosing one
(docs/main-job.md, "issue 11, sixth pass").

With ``AIOC_JOINT=1,10,60`` in the environment and this folder on ``PYTHONPATH`` (Python
imports ``sitecustomize`` at start-up, in the node's spawned update process too), the window
``AIOC_JOINT_CODE`` (default 1060) means X_t, its 10- and 60-frame causal means stacked:
14 x 3 columns of X, 4 + 2 x 42 = 88 features instead of 32. Every other window is refused by
the camera task's shape checks while the hook is on, so run it with the window fixed::

    AIOC_JOINT=1,10,60 PYTHONPATH=benchmarks/joint_windows \\
        python benchmarks/operator_draws.py anticipator --seeds 5,8,9 \\
        --out /tmp/draws-joint -p game_state_window:=1060

It rebinds module attributes of :mod:`aioc_ros.tasks.camera` and :mod:`aioc_ros.online.planner`
(the column count and the feature names); a package feature would give the camera task a
window spec instead.
"""
import os

if os.environ.get('AIOC_JOINT'):
    import numpy as np

    import aioc_ros.online.planner as _planner
    import aioc_ros.tasks.camera as _camera

    JOINT = tuple(int(k) for k in os.environ['AIOC_JOINT'].split(','))
    CODE = int(os.environ.get('AIOC_JOINT_CODE', '1060'))
    _columns = 14 * len(JOINT)
    _window_mean = _camera.window_mean

    def window_mean(X, window):
        if int(window) == CODE:
            return np.hstack([_window_mean(X, k) for k in JOINT])
        return _window_mean(X, window)

    _camera.window_mean = window_mean
    _camera.N_GAME_FEATURES = _columns
    _planner.N_GAME_FEATURES = _columns
    _camera.FEATURE_NAMES = (['theta', 'theta^2', 'thetadot', 'thetadot^2']
                             + [f'theta*X{i}' for i in range(_columns)]
                             + [f'thetadot*X{i}' for i in range(_columns)])
