"""The basketball camera as a decision process (section 5.2 of the paper).

State: quantised pan angle theta (61 levels, -30..30 deg, 1 deg apart) and quantised pan
velocity thetadot (5 levels, -2..2 deg per frame), 305 states indexed
``pan_level * 5 + (velocity + 2)`` with ``pan_level = pan_deg + 30`` (docs/CONVENTIONS.md).

Action: the commanded next velocity level, ``a = velocity + 2`` in 0..4. The camera then moves by
that velocity and stops at the pan limits; the velocity component of the next state is the
*realised* pan change (so a camera pushed against a limit has velocity 0), which is exactly how
:func:`velocity_levels` quantises the human's pan differences.

Embodiment options for the learner camera (the human's camera uses the defaults):

* ``max_speed`` -- commands with ``|velocity| > max_speed`` are infeasible (masked).
* ``max_accel`` -- commands that change the velocity level by more than this are masked.
* ``slip`` -- with this probability the command is not executed and the camera keeps its
  previous velocity (it moves by the current velocity level again), so K = 2 successors.
* ``pan_limits`` -- the learner's mechanical range in degrees (integers within -30..30); pan
  levels outside it are still states (so loss and features keep the 305 indexing), the camera
  is clipped into the range at every step.

Features ``[theta, theta^2, thetadot, thetadot^2, theta X_t, thetadot X_t]`` (4 + 2 * 14 = 32) are
:class:`~aioc_ros.core.ProductFeatures` with time part ``[1, X_t]`` and state part
``[theta, theta^2, thetadot, thetadot^2]``, every part scaled to about [-1, 1] (theta / 30,
thetadot / 2, X_t presence fractions in [0, 1]), because the subgradient steps of the fit need the feature
term and the normalised loss to be of comparable size (shared/notes/solver-math.md). A constant
feature would add nothing: every policy visits exactly T states, so its expectation equals its
empirical count for every w.

Loss: squared pan difference over the 61 pan groups, divided by its maximum 60^2 for fitting, so
each step's loss lies in [0, 1]; :func:`camera_loss` with ``normalized=False`` gives deg^2.
"""
from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from ...core import DecisionProcess, Demonstration, ProductFeatures, StateLoss
from .sequences import N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG, CameraSequence

N_PAN = 61
N_VELOCITY = 5
N_STATES = N_PAN * N_VELOCITY
N_ACTIONS = N_VELOCITY
MAX_VELOCITY = 2
PAN_OFFSET = 30                       # pan_level = pan_deg + 30
MAX_SQUARED_LOSS = float((N_PAN - 1) ** 2)   # 3600 deg^2: the normaliser of the fitting loss

_LEVEL_PAN = np.arange(N_PAN) - PAN_OFFSET                       # (61,) deg of each pan level
_VELOCITIES = np.arange(N_VELOCITY) - MAX_VELOCITY               # (5,) deg/frame of each level
STATE_PAN_DEG = np.repeat(_LEVEL_PAN, N_VELOCITY).astype(float)  # (305,)
STATE_VELOCITY = np.tile(_VELOCITIES, N_PAN).astype(float)       # (305,)
STATE_PAN_LEVEL = np.repeat(np.arange(N_PAN), N_VELOCITY)        # (305,) the loss groups

FEATURE_NAMES = (['theta', 'theta^2', 'thetadot', 'thetadot^2']
                 + [f'theta*X{i}' for i in range(N_GAME_FEATURES)]
                 + [f'thetadot*X{i}' for i in range(N_GAME_FEATURES)])


# -- indexing and quantisation ---------------------------------------------------------------

def state_index(pan_deg, velocity_level) -> np.ndarray:
    """State index of (pan in deg, velocity level in -2..2); pan is rounded to 1 deg and clipped.

    Works elementwise on arrays; returns an int array (or a 0-d array for scalars).
    """
    level = quantize_pan(pan_deg)
    v = np.asarray(velocity_level)
    if not np.all(np.isfinite(v)):
        raise ValueError('velocity_level: contains NaN or inf')
    v = np.rint(v).astype(np.intp)
    if np.any(np.abs(v) > MAX_VELOCITY):
        raise ValueError(f'velocity_level: must lie in -{MAX_VELOCITY}..{MAX_VELOCITY}')
    return level * N_VELOCITY + (v + MAX_VELOCITY)


def state_pan_deg(states) -> np.ndarray:
    """Pan angle in degrees of state indices (elementwise)."""
    s = _check_states(states)
    return STATE_PAN_DEG[s]


def state_velocity(states) -> np.ndarray:
    """Velocity level (deg per frame) of state indices (elementwise)."""
    s = _check_states(states)
    return STATE_VELOCITY[s]


def quantize_pan(pan_deg) -> np.ndarray:
    """Pan angle in degrees -> pan level 0..60 (nearest degree, clipped to -30..30)."""
    p = np.asarray(pan_deg, dtype=float)
    if not np.all(np.isfinite(p)):
        raise ValueError('pan_deg: contains NaN or inf')
    return (np.clip(np.rint(p), PAN_MIN_DEG, PAN_MAX_DEG) + PAN_OFFSET).astype(np.intp)


def pan_level_deg(levels) -> np.ndarray:
    """Pan level 0..60 -> pan angle in degrees."""
    lv = np.asarray(levels)
    if np.any((lv < 0) | (lv >= N_PAN)):
        raise ValueError(f'levels: pan levels lie in 0..{N_PAN - 1}')
    return lv.astype(float) - PAN_OFFSET


def velocity_levels(pan_deg) -> np.ndarray:
    """Velocity level per frame from quantised pan differences, clipped to -2..2 (first: 0)."""
    lv = quantize_pan(pan_deg)
    if lv.ndim != 1:
        raise ValueError(f'pan_deg: expected a 1-D sequence, got shape {lv.shape}')
    return np.clip(np.diff(lv, prepend=lv[:1]), -MAX_VELOCITY, MAX_VELOCITY).astype(np.intp)


def sequence_states(pan_deg) -> np.ndarray:
    """The demonstrated state sequence (T,) of a pan trajectory in degrees.

    Pan levels are the rounded angles and velocities their clipped differences; where the human
    moved faster than 2 deg per frame the pair is not a transition of the process, which only
    matters through the feature counts (the adversary matches expectations, not paths).
    """
    lv = quantize_pan(pan_deg)
    return lv * N_VELOCITY + velocity_levels(pan_deg) + MAX_VELOCITY


def _check_states(states) -> np.ndarray:
    s = np.asarray(states)
    if not np.issubdtype(s.dtype, np.integer):
        raise ValueError(f'states: expected integer state indices, got {s.dtype}')
    if np.any((s < 0) | (s >= N_STATES)):
        raise ValueError(f'states: indices lie in 0..{N_STATES - 1}')
    return s


# -- the decision process --------------------------------------------------------------------

def _check_options(max_speed, max_accel, slip, pan_limits) -> Tuple[int, Optional[int], float, Tuple[int, int]]:
    if int(max_speed) != max_speed or not 0 <= max_speed <= MAX_VELOCITY:
        raise ValueError(f'max_speed: an integer velocity level in 0..{MAX_VELOCITY}, got {max_speed!r}')
    if max_accel is not None and (int(max_accel) != max_accel or max_accel < 1):
        raise ValueError(f'max_accel: a positive integer (levels per step) or None, got {max_accel!r}')
    if not 0.0 <= float(slip) < 1.0:
        raise ValueError(f'slip: a probability in [0, 1), got {slip!r}')
    lo, hi = pan_limits
    if int(lo) != lo or int(hi) != hi or not PAN_MIN_DEG <= lo < hi <= PAN_MAX_DEG:
        raise ValueError(f'pan_limits: integer degrees with -30 <= low < high <= 30, got {pan_limits!r}')
    return (int(max_speed), None if max_accel is None else int(max_accel), float(slip),
            (int(lo), int(hi)))


def camera_dynamics(*, max_speed: int = 2, max_accel: Optional[int] = None, slip: float = 0.0,
                    pan_limits: Sequence[int] = (-30, 30)):
    """Successor lists, probabilities and feasibility mask of the camera.

    Returns ``(successors (5, 305, K), probabilities (5, 305, K), mask (305, 5))`` with K = 1
    without slip and K = 2 with it (the deterministic K = 1 case takes the core's fast path).
    """
    max_speed, max_accel, slip, (lo, hi) = _check_options(max_speed, max_accel, slip, pan_limits)
    pan = STATE_PAN_DEG.astype(np.intp)            # (S,)
    vel = STATE_VELOCITY.astype(np.intp)           # (S,)
    command = _VELOCITIES[:, None]                 # (A, 1)

    def land(v):
        # Move by velocity v from every state, clip into the learner's range; the state's
        # velocity is the realised change. Pans outside the range are first pulled into it.
        start = np.clip(pan, lo, hi)
        nxt = np.clip(start + v, lo, hi)
        realised = np.clip(nxt - pan, -MAX_VELOCITY, MAX_VELOCITY)
        return (nxt + PAN_OFFSET) * N_VELOCITY + realised + MAX_VELOCITY

    executed = land(np.broadcast_to(command, (N_ACTIONS, N_STATES)))     # (A, S)
    if slip > 0:
        kept = np.broadcast_to(land(vel[None, :]), (N_ACTIONS, N_STATES))
        succ = np.stack([executed, kept], axis=-1)
        prob = np.empty(succ.shape)
        prob[..., 0], prob[..., 1] = 1.0 - slip, slip
    else:
        succ, prob = executed[..., None], np.ones(executed.shape + (1,))

    speed_ok = np.abs(command.T) <= max_speed                  # (1, A)
    accel_ok = (np.ones((N_STATES, N_ACTIONS), bool) if max_accel is None
                else np.abs(command.T - vel[:, None]) <= max_accel)
    mask = speed_ok & accel_ok
    # States faster than max_speed can have no command that is both slow enough and reachable
    # within max_accel; they are never reached from slow states, but every state needs an action:
    # there, allow the reachable commands of smallest speed (decelerate as hard as possible).
    dead = ~mask.any(axis=1)
    if dead.any():
        speed = np.where(accel_ok[dead], np.abs(command.T), np.inf)
        mask[dead] = speed == speed.min(axis=1, keepdims=True)
    return np.ascontiguousarray(succ, dtype=np.intp), prob, mask


def camera_process(horizon: int, initial, *, max_speed: int = 2, max_accel: Optional[int] = None,
                   slip: float = 0.0, pan_limits: Sequence[int] = (-30, 30)) -> DecisionProcess:
    """The camera's finite-horizon decision process (305 states, 5 actions).

    ``initial`` is a state index or a distribution (305,); see :func:`start_distribution`.
    The defaults are the human operator's camera; the options restrict the learner's
    (module docstring).
    """
    succ, prob, mask = camera_dynamics(max_speed=max_speed, max_accel=max_accel, slip=slip,
                                       pan_limits=pan_limits)
    return DecisionProcess.from_successors(succ, prob, initial, horizon, mask)


def start_distribution(start_pans_deg: Optional[Sequence[float]] = None, *,
                       smoothing_deg: float = 0.0, pan_limits: Sequence[int] = (-30, 30)
                       ) -> np.ndarray:
    """Initial distribution (305,) at velocity 0 over the pan levels.

    Without start pans: uniform over the pan levels inside ``pan_limits``. With them: their
    empirical histogram (e.g. the training sequences' first frames), optionally smoothed with a
    Gaussian of ``smoothing_deg`` so that unseen nearby starts keep some mass.
    """
    lo, hi = int(pan_limits[0]), int(pan_limits[1])
    inside = (_LEVEL_PAN >= lo) & (_LEVEL_PAN <= hi)
    if start_pans_deg is None:
        w = inside.astype(float)
    else:
        starts = np.clip(pan_level_deg(quantize_pan(np.atleast_1d(start_pans_deg))), lo, hi)
        if starts.size == 0:
            raise ValueError('start_pans_deg: empty')
        if smoothing_deg > 0:
            d = _LEVEL_PAN[None, :] - starts[:, None]
            w = np.exp(-0.5 * (d / smoothing_deg) ** 2).sum(axis=0) * inside
        else:
            w = np.bincount(starts.astype(np.intp) + PAN_OFFSET, minlength=N_PAN).astype(float)
    p = np.zeros(N_STATES)
    p[np.arange(N_PAN) * N_VELOCITY + MAX_VELOCITY] = w / w.sum()
    return p


# -- features and loss -----------------------------------------------------------------------

def camera_state_features() -> np.ndarray:
    """State part (305, 4): [theta, theta^2, thetadot, thetadot^2], theta / 30, thetadot / 2."""
    th = STATE_PAN_DEG / PAN_MAX_DEG
    thd = STATE_VELOCITY / MAX_VELOCITY
    return np.stack([th, th ** 2, thd, thd ** 2], axis=1)


def camera_time_features(game_state: np.ndarray) -> np.ndarray:
    """Time part (T, 15): [1, X_t].

    X_t are player-presence fractions in [0, 1] (they sum to about 1 over the 14 zones), already
    on the unit scale the fit wants; they are not centred, because centring on 0.5 would make
    every ``theta * X_t`` nearly ``-0.9 theta`` and the features almost collinear.
    """
    X = np.asarray(game_state, dtype=float)
    if X.ndim != 2 or X.shape[1] != N_GAME_FEATURES:
        raise ValueError(f'game_state: expected (T, {N_GAME_FEATURES}), got {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ValueError('game_state: contains NaN or inf')
    return np.hstack([np.ones((X.shape[0], 1)), X])


def window_mean(game_state: np.ndarray, window: int) -> np.ndarray:
    """Causal moving mean of X over the last ``window`` frames (T, 14); fewer at the start.

    The operator reacts to where play has been over the last fraction of a second (a lag,
    a dead band, smoothing), and the detector's counts are noisy; ``window=1`` is X_t itself.
    """
    X = np.asarray(game_state, dtype=float)
    if X.ndim != 2:
        raise ValueError(f'game_state: expected (T, n), got {X.shape}')
    if int(window) < 1:
        raise ValueError(f'window: at least 1 frame, got {window}')
    if window == 1:
        return X
    c = np.vstack([np.zeros((1, X.shape[1])), np.cumsum(X, axis=0)])
    end = np.arange(1, X.shape[0] + 1)
    begin = np.maximum(end - int(window), 0)
    return (c[end] - c[begin]) / (end - begin)[:, None]


def forecast_window_mean(history: np.ndarray, window: int, horizon: int,
                         future: Optional[np.ndarray] = None) -> np.ndarray:
    """Windowed X over the next ``horizon`` frames (H, 14), ``[0]`` = now, from ``history``
    (its last ``window`` frames or all since the sequence start, oldest first) and a forecast
    ``future`` of raw X (H, 14) whose row 0 is the latest X; without one the latest X is held.
    The windows then mix the known past with the forecast."""
    hist = np.asarray(history, dtype=float)
    if hist.ndim != 2 or hist.shape[0] == 0:
        raise ValueError(f'history: expected (n >= 1, 14), got {hist.shape}')
    n = hist.shape[0]
    if future is None:
        ahead = np.repeat(hist[-1:], horizon - 1, axis=0)
    else:
        ahead = np.asarray(future, dtype=float)
        if ahead.shape != (horizon, hist.shape[1]):
            raise ValueError(f'future: expected ({horizon}, {hist.shape[1]}), got {ahead.shape}')
        ahead = ahead[1:]
    ext = np.vstack([hist, ahead])
    return window_mean(ext, window)[n - 1:]


def feature_pairs() -> np.ndarray:
    """(32, 2) (time, state) index pairs in the order of :data:`FEATURE_NAMES`."""
    base = [(0, j) for j in range(4)]
    theta_x = [(1 + i, 0) for i in range(N_GAME_FEATURES)]
    thetadot_x = [(1 + i, 2) for i in range(N_GAME_FEATURES)]
    return np.asarray(base + theta_x + thetadot_x, dtype=np.intp)


def camera_features(game_state: np.ndarray) -> ProductFeatures:
    """The 32 camera features for one sequence's game state (T, 14) as ProductFeatures."""
    return ProductFeatures(camera_time_features(game_state), camera_state_features(),
                           feature_pairs(), names=FEATURE_NAMES)


def camera_loss(normalized: bool = True, kind: str = 'squared') -> StateLoss:
    """Pan loss between demonstrator and learner states, factored over the 61 pan levels.

    ``kind='squared'``: (theta - theta')^2, divided by 60^2 when ``normalized`` (per step in
    [0, 1], the scale the fit is tuned for); ``kind='absolute'``: |theta - theta'| (divided by 60).
    """
    d = _LEVEL_PAN[:, None] - _LEVEL_PAN[None, :]
    if kind == 'squared':
        L, top = d.astype(float) ** 2, MAX_SQUARED_LOSS
    elif kind == 'absolute':
        L, top = np.abs(d).astype(float), float(N_PAN - 1)
    else:
        raise ValueError(f"kind: 'squared' or 'absolute', got {kind!r}")
    return StateLoss(L / top if normalized else L, STATE_PAN_LEVEL, STATE_PAN_LEVEL)


# -- demonstrations --------------------------------------------------------------------------

HUMAN_OPTIONS = dict(max_speed=2, max_accel=None, slip=0.0, pan_limits=(-30, 30))


def demonstration_from_sequence(seq: CameraSequence, learner_options: Optional[dict] = None, *,
                                with_start: bool = False,
                                initial: Optional[np.ndarray] = None,
                                learner_initial=None,
                                loss: Optional[StateLoss] = None) -> Demonstration:
    """The core :class:`Demonstration` of one camera sequence.

    The demonstrator (the adversary's process) is the human's camera; the learner's follows
    ``learner_options`` (keywords of :func:`camera_process`; None: the same camera).

    with_start
        True (Adv_SL): both processes start in the human's first state (its pan, velocity 0).
        False (Adv): the demonstrator starts from ``initial`` (default: uniform over pan levels
        at velocity 0; pass :func:`start_distribution` of the training starts for the empirical
        one), the learner from ``learner_initial`` (a state index or distribution; default: the
        same as the demonstrator). The learner does not see where the human starts, but its own
        camera does start somewhere it knows, e.g. a home position.
    """
    if not isinstance(seq, CameraSequence):
        raise ValueError('seq: expected a CameraSequence')
    if seq.game_state.shape[1] != N_GAME_FEATURES:
        raise ValueError(f'{seq.name or "sequence"}: game_state needs {N_GAME_FEATURES} columns')
    T = len(seq)
    if T < 2:
        raise ValueError(f'{seq.name or "sequence"}: needs at least 2 frames')
    opts = dict(learner_options or {})
    unknown = set(opts) - set(HUMAN_OPTIONS)
    if unknown:
        raise ValueError(f'learner_options: unknown keys {sorted(unknown)}')
    states = sequence_states(seq.pan_deg)
    if with_start:
        lo, hi = opts.get('pan_limits', (-30, 30))
        p0 = int(np.clip(np.rint(seq.pan_deg[0]), lo, hi))
        start = int(state_index(p0, 0))
        demo_init, learner_init = int(state_index(seq.pan_deg[0], 0)), start
    else:
        p = start_distribution(pan_limits=opts.get('pan_limits', (-30, 30))) if initial is None \
            else initial
        demo_init = p
        learner_init = p if learner_initial is None else learner_initial
    demonstrator = _cached_process(T, demo_init, HUMAN_OPTIONS)
    learner_full = {**HUMAN_OPTIONS, **opts}
    if _same_options(learner_full, HUMAN_OPTIONS) and np.array_equal(np.asarray(demo_init),
                                                                      np.asarray(learner_init)):
        learner = demonstrator          # one object: half the memory, same warm starts
    else:
        learner = _cached_process(T, learner_init, learner_full)
    features = camera_features(seq.game_state)
    return Demonstration(demonstrator, learner, loss if loss is not None else camera_loss(),
                         features, features.counts(states))


def _same_options(a: dict, b: dict) -> bool:
    return (a['max_speed'] == b['max_speed'] and a['max_accel'] == b['max_accel']
            and float(a['slip']) == float(b['slip']) and tuple(a['pan_limits']) == tuple(b['pan_limits']))


_DYNAMICS_CACHE: dict = {}


def _cached_process(T: int, initial, options: dict) -> DecisionProcess:
    # Building the successor lists is cheap but validation is not free; sequences share them.
    key = (options['max_speed'], options['max_accel'], float(options['slip']),
           tuple(options['pan_limits']))
    if key not in _DYNAMICS_CACHE:
        _DYNAMICS_CACHE[key] = camera_dynamics(**options)
    succ, prob, mask = _DYNAMICS_CACHE[key]
    return DecisionProcess.from_successors(succ, prob, initial, T, mask)


def expected_pan(marginals: np.ndarray) -> np.ndarray:
    """Expected pan angle per frame (T,) of state marginals (T, 305)."""
    m = np.asarray(marginals)
    if m.ndim != 2 or m.shape[1] != N_STATES:
        raise ValueError(f'marginals: expected (T, {N_STATES}), got {m.shape}')
    return m @ STATE_PAN_DEG


def expected_losses(marginals: np.ndarray, human_pan_deg: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Exact per-frame expected squared (deg^2) and absolute (deg) loss of learner marginals
    against the human's (continuous) pan: ``sum_pan m_t(pan) (pan - human_t)^2``."""
    m = np.asarray(marginals)
    h = np.asarray(human_pan_deg, dtype=float)
    if m.ndim != 2 or m.shape != (h.size, N_STATES):
        raise ValueError(f'marginals (T, {N_STATES}) and human_pan_deg (T,) must agree, '
                         f'got {m.shape} and {h.shape}')
    mp = m.reshape(h.size, N_PAN, N_VELOCITY).sum(axis=2)            # (T, 61)
    d = _LEVEL_PAN[None, :] - h[:, None]
    return (mp * d ** 2).sum(axis=1), (mp * np.abs(d)).sum(axis=1)
