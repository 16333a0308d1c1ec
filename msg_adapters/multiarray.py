"""std_msgs/Float64MultiArray <-> numpy arrays with labelled dimensions.

A MultiArray says what it holds through ``layout.dim`` (label, size, stride, outermost first)
and ``layout.data_offset``; we write row-major layouts with meaningful labels
(``presence``; ``feature``; ``time``/``state``/``action``; terrain ``feature``/``row``/``column``)
and read any consistent row-major one.
"""
from __future__ import annotations

import array
from typing import Optional, Sequence

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .errors import AdapterError

N_PRESENCE = 14
PRESENCE_LABEL = 'presence'
TERRAIN_LABELS = ('feature', 'row', 'column')


def multiarray_from_array(values: np.ndarray, labels: Sequence[str]) -> Float64MultiArray:
    """A Float64MultiArray of an N-d array, one labelled dimension per axis (row-major)."""
    a = np.ascontiguousarray(values, dtype=np.float64)
    if len(labels) != a.ndim:
        raise ValueError(f'labels: {len(labels)} labels for a {a.ndim}-d array')
    msg = Float64MultiArray()
    stride = a.size
    for label, size in zip(labels, a.shape):
        msg.layout.dim.append(MultiArrayDimension(label=str(label), size=int(size),
                                                  stride=int(stride)))
        stride = stride // size if size else 0
    msg.layout.data_offset = 0
    # array.array from raw bytes is about 3x faster than letting rclpy iterate a numpy array.
    msg.data = array.array('d', a.tobytes())
    return msg


def array_from_multiarray(msg: Float64MultiArray) -> np.ndarray:
    """The array a row-major Float64MultiArray describes (1-d when it has no layout)."""
    data = np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else np.zeros(0)
    dims = list(msg.layout.dim)
    offset = int(msg.layout.data_offset)
    if not dims:
        return data[offset:].copy()
    shape = tuple(int(d.size) for d in dims)
    n = int(np.prod(shape))
    expected_stride = n
    for d, size in zip(dims, shape):
        if int(d.stride) != expected_stride:
            raise AdapterError('bad_layout', f'dimension {d.label!r}: stride {d.stride}, '
                               f'expected {expected_stride} (row-major)')
        expected_stride = expected_stride // size if size else 0
    if data.size - offset != n:
        raise AdapterError('wrong_size', f'layout {shape} needs {n} values after offset '
                           f'{offset}, got {data.size - offset}')
    return data[offset:].reshape(shape).copy()


def game_state_from_msg(msg: Float64MultiArray, n_features: int = N_PRESENCE,
                        label: Optional[str] = PRESENCE_LABEL) -> np.ndarray:
    """The game state X_t (n_features,) from ``/game/state``, validated.

    A layout is optional; when present it must be one dimension labelled ``label`` of size
    ``n_features`` (a wrongly labelled array is refused rather than guessed at).
    """
    dims = list(msg.layout.dim)
    if dims:
        if len(dims) != 1 or (label is not None and dims[0].label != label) \
                or int(dims[0].size) != n_features:
            raise AdapterError('bad_layout', 'expected one dimension '
                               f'{label!r} of size {n_features}, got '
                               f'{[(d.label, d.size) for d in dims]}')
    x = np.frombuffer(msg.data, dtype=np.float64)[int(msg.layout.data_offset):] \
        if len(msg.data) else np.zeros(0)
    if x.size != n_features:
        raise AdapterError('wrong_size', f'expected {n_features} values, got {x.size}')
    if not np.all(np.isfinite(x)):
        raise AdapterError('non_finite', 'game state contains NaN or inf')
    return x.copy()


def game_state_to_msg(x: np.ndarray) -> Float64MultiArray:
    """``/game/state`` message of one game-state vector X_t."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f'x: expected a 1-d game state, got shape {x.shape}')
    return multiarray_from_array(x, [PRESENCE_LABEL])


def weights_to_msg(weights: np.ndarray) -> Float64MultiArray:
    """Learned Lagrange weights w (K,): one dimension labelled ``feature``."""
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1:
        raise ValueError(f'weights: expected (K,), got {w.shape}')
    return multiarray_from_array(w, ['feature'])


def policy_to_msg(policy: np.ndarray) -> Float64MultiArray:
    """An equilibrium Markov policy pi[t, s, a] (T, S, A): dims ``time``, ``state``, ``action``."""
    p = np.asarray(policy, dtype=np.float64)
    if p.ndim != 3:
        raise ValueError(f'policy: expected (T, S, A), got {p.shape}')
    return multiarray_from_array(p, ['time', 'state', 'action'])


def terrain_to_msg(terrain: np.ndarray) -> Float64MultiArray:
    """``/navigation/terrain`` of a (K, rows, columns) array of cell features."""
    a = np.asarray(terrain, dtype=np.float64)
    if a.ndim != 3:
        raise ValueError(f'terrain: expected (feature, row, column), got shape {a.shape}')
    return multiarray_from_array(a, TERRAIN_LABELS)


def terrain_from_msg(msg: Float64MultiArray, n_features: Optional[int] = None,
                     size: Optional[int] = None) -> np.ndarray:
    """The (K, rows, columns) terrain of ``/navigation/terrain``, validated.

    The layout must say what it holds: three dimensions labelled feature, row, column
    (``bad_layout`` otherwise: a transposed map is refused rather than guessed at); with
    ``n_features`` or ``size`` given, other shapes are ``wrong_size``.
    """
    dims = list(msg.layout.dim)
    if tuple(d.label for d in dims) != TERRAIN_LABELS:
        raise AdapterError('bad_layout', f'expected dimensions {TERRAIN_LABELS}, got '
                           f'{[(d.label, d.size) for d in dims]}')
    a = array_from_multiarray(msg)
    if (n_features is not None and a.shape[0] != n_features) or \
            (size is not None and a.shape[1:] != (size, size)):
        raise AdapterError('wrong_size', f'expected ({n_features}, {size}, {size}), '
                           f'got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise AdapterError('non_finite', 'terrain contains NaN or inf')
    return a
