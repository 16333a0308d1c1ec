"""An experiment hook, not part of the package: several windows of X side by side in one set of
camera features, so that the fit of w weights them instead of validation choosing one
(docs/main-job.md, "issue 11, sixth pass").

With this folder on ``PYTHONPATH`` (Python imports ``sitecustomize`` at start-up, in the node's
spawned update process too) and in the environment

* ``AIOC_JOINT=1,10,60``: the window code ``AIOC_JOINT_CODE`` (default 1060) means X_t and its
  10- and 60-frame causal means side by side;
* ``AIOC_JOINT_LAYOUT`` (default: the windows of ``AIOC_JOINT``): the feature layout, one block
  of 14 columns of X per window listed. Every window of the layout, and the code, gives
  features in that layout: its own block filled, the others zero, so the ordinary windows and
  the joint one can be candidates of one selection. A zero feature's weight multiplies 0: the
  rewards are the window's own and the fit's optimum is the same. Fits stopped before the
  optimum can still end elsewhere, because the zero columns change HiGHS's path (measured:
  anticipator seed 5 the same choice and loss, seed 8 another box, 18.12 against 18.16).

For example, the node's window candidates plus the joint one::

    AIOC_JOINT=1,10,60 AIOC_JOINT_LAYOUT=1,10,30,60,120 PYTHONPATH=benchmarks/joint_windows \\
        python benchmarks/operator_draws.py anticipator --seeds 5 --out /tmp/draws-joint \\
        -p 'selection_windows:=[1,10,30,60,120,1060]'

It rebinds attributes of :mod:`aioc_ros.tasks.camera` (``window_mean``, the column count, the
feature names, ``camera_features`` and ``demonstration_from_sequence``, which pad a raw X as
the X_t block) and :mod:`aioc_ros.online.planner` (the column count); a package feature would
give the camera task a window spec instead.
"""
import os

if os.environ.get('AIOC_JOINT'):
    import numpy as np

    import aioc_ros.online.planner as _planner
    import aioc_ros.tasks.camera as _camera

    JOINT = tuple(int(k) for k in os.environ['AIOC_JOINT'].split(','))
    CODE = int(os.environ.get('AIOC_JOINT_CODE', '1060'))
    LAYOUT = tuple(int(k) for k in os.environ.get('AIOC_JOINT_LAYOUT',
                                                  os.environ['AIOC_JOINT']).split(','))
    if not set(JOINT) <= set(LAYOUT):
        raise ValueError(f'AIOC_JOINT {JOINT}: every window must be in AIOC_JOINT_LAYOUT {LAYOUT}')
    _n = 14                                   # columns of the raw X
    _columns = _n * len(LAYOUT)
    _window_mean = _camera.window_mean
    _features = _camera.camera_features
    _demonstration = _camera.demonstration_from_sequence

    def _laid_out(X, blocks):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != _n:
            raise ValueError(f'joint windows hook: expected a raw X (T, {_n}), got {X.shape}')
        out = np.zeros((X.shape[0], _columns))
        for k in blocks:
            i = LAYOUT.index(k)
            out[:, _n * i:_n * (i + 1)] = _window_mean(X, k)
        return out

    def window_mean(X, window):
        w = int(window)
        if w == CODE:
            return _laid_out(X, JOINT)
        if w in LAYOUT:
            return _laid_out(X, (w,))
        raise ValueError(f'joint windows hook: window {w} is neither {CODE} nor in {LAYOUT}')

    def camera_features(game_state):
        X = np.asarray(game_state, dtype=float)
        return _features(_laid_out(X, (1,)) if X.shape[-1] == _n else X)

    def demonstration_from_sequence(seq, *args, **kwargs):
        if seq.game_state.shape[1] == _n:     # window 1: the node does not window X_t
            from dataclasses import replace
            seq = replace(seq, game_state=_laid_out(seq.game_state, (1,)))
        return _demonstration(seq, *args, **kwargs)

    _camera.window_mean = window_mean
    _camera.camera_features = camera_features
    _camera.demonstration_from_sequence = demonstration_from_sequence
    _camera.N_GAME_FEATURES = _columns
    _planner.N_GAME_FEATURES = _columns
    _camera.FEATURE_NAMES = (['theta', 'theta^2', 'thetadot', 'thetadot^2']
                             + [f'theta*X{i}' for i in range(_columns)]
                             + [f'thetadot*X{i}' for i in range(_columns)])
