"""A bag's messages as the learner node's ports hand them over, without DDS: the one path
from a bag to demonstrations outside the node (the offline replays and the tests use it), so
that the node's journal and an offline replay hold the same demonstrations from the same bag."""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable, Optional

import numpy as np

from ..data.bags import GAME_STATE_TOPIC, LEGACY_GAME_STATE_TOPIC, OPERATOR_TOPIC, camera_inputs
from ..data.navigation_bags import MARKER_TOPIC as NAV_MARKER_TOPIC
from ..data.navigation_bags import POSE_TOPIC, navigation_messages
from .config import LearnerConfig
from .facade import OnlineAIOC


def feed_camera_bag(online, path, after: Optional[Callable] = None) -> int:
    """Every camera message of the bag at ``path`` into ``online`` (an :class:`OnlineAIOC`, or
    anything with its ``on_game_state``, ``on_operator`` and ``on_marker``), in bag order, each
    received at its bag time: what the learner node's camera port does with the same messages,
    converted the same way (header stamps as ``sec + nanosec 1e-9`` s, the pan's radians by
    ``math.degrees``), without DDS. ``after(message, recv)`` runs after each message (the
    offline replay ticks its control there). Returns the number of messages fed.

    This is the one path from a bag's messages to demonstrations outside the node:
    :func:`demonstrations_from_bag` and the offline replays use it.
    """
    n = 0
    for m in camera_inputs(path):
        recv = stamp_seconds(m.timestamp_ns)
        feed_camera_message(online, m, recv)
        n += 1
        if after is not None:
            after(m, recv)
    return n


def feed_camera_message(online, m, recv: float, arrival: Optional[float] = None) -> None:
    """One camera message of a bag (``data.bags.camera_inputs``) into ``online``, received at
    ``recv`` (steady clock and node clock alike), as the camera port hands it over;
    ``arrival``: its receipt by the middleware (default ``recv``: handed over on receipt)."""
    arrival = recv if arrival is None else arrival
    if m.topic == GAME_STATE_TOPIC:
        online.on_game_state(m.value, recv, recv, stamp_seconds(m.stamp_ns))
    elif m.topic == LEGACY_GAME_STATE_TOPIC:
        online.on_game_state(m.value, recv, recv)
    elif m.topic == OPERATOR_TOPIC:
        online.on_operator(stamp_seconds(m.stamp_ns), math.degrees(m.value), recv, arrival)
    else:
        online.on_marker(m.value, recv, arrival)


def stamp_seconds(ns: int) -> float:
    """Seconds of a stamp in nanoseconds, computed as the node computes a header's
    (``msg_adapters.stamp_to_seconds``: ``sec + nanosec * 1e-9``), so both give the same float."""
    return int(ns) // 1_000_000_000 + (int(ns) % 1_000_000_000) * 1e-9


def demonstrations_from_bag(path, config: Optional[LearnerConfig] = None) -> list:
    """The demonstrations (:class:`CameraSequence`) the learner node cuts from the bag at
    ``path`` with ``config`` (default: LearnerConfig()): :func:`feed_camera_bag` into an
    :class:`~aioc_ros.online.OnlineAIOC`, then everything closed."""
    online = OnlineAIOC(replace(config or LearnerConfig(), learn=False))
    try:
        feed_camera_bag(online, path)
        return online.finished_sequences(float('inf'))
    finally:
        online.close()


def feed_navigation_bag(online, path, after: Optional[Callable] = None) -> int:
    """Every message of a navigation bag into ``online`` (an
    :class:`~aioc_ros.online.OnlineTaskAIOC`) in bag order, each received at its bag time, as
    the learner node's navigation port hands them over (setting inputs with their header
    stamps, the terrain without). ``after(message, recv)`` runs after each message. Returns
    the number of messages fed: the one path from a navigation bag to demonstrations outside
    the node (the offline replay's)."""
    n = 0
    for m in navigation_messages(path):
        recv = m.timestamp_ns * 1e-9
        if m.topic == NAV_MARKER_TOPIC:
            online.on_marker(m.value, recv, recv)
        elif m.topic == POSE_TOPIC:
            stamp, xy = m.value
            online.on_frame(stamp, np.asarray(xy, float), recv, arrival=recv)
        else:
            online.on_setting(m.input, m.value, recv, m.stamp or None)
        n += 1
        if after is not None:
            after(m, recv)
    return n
