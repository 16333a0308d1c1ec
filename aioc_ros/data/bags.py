"""Camera demonstrations as standard rosbag2 directories with MCAP storage (via `rosbags`).

Topics (docs/CONVENTIONS.md):
- /game/presence           sensor_msgs/msg/JointState      X_t: names presence/00.., positions
- /operator/joint_states   sensor_msgs/msg/JointState      camera_pan position rad, velocity rad/s
- /demonstration/marker    std_msgs/msg/String             'begin <name>' / 'end <name>'

Both frame topics carry the frame time as their header stamp: a game state and the operator's
pan of one frame are joined by it. Bags written before the stamped carrier hold
``/game/state`` (std_msgs/msg/Float64MultiArray, no header) instead; readers take its bag
timestamp as its stamp (the writers here record a frame's messages at the frame time).
Consecutive sequences are separated by 1 s of silence. No rclpy here: the player node publishes
the raw CDR bytes that `iter_raw` yields.
"""
from __future__ import annotations

import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple, Optional, Sequence

import numpy as np

from aioc_ros.tasks.camera.sequences import (FRAME_RATE_HZ, N_GAME_FEATURES, PAN_MAX_DEG, PAN_MIN_DEG,
                                     CameraSequence)

GAME_STATE_TOPIC = '/game/presence'            # stamped (JointState)
LEGACY_GAME_STATE_TOPIC = '/game/state'         # unstamped (Float64MultiArray), older bags
OPERATOR_TOPIC = '/operator/joint_states'
MARKER_TOPIC = '/demonstration/marker'
GAME_STATE_TYPE = 'sensor_msgs/msg/JointState'
LEGACY_GAME_STATE_TYPE = 'std_msgs/msg/Float64MultiArray'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
MARKER_TYPE = 'std_msgs/msg/String'
PAN_JOINT = 'camera_pan'
CAMERA_FRAME = 'camera'
PRESENCE_LABEL = 'presence'
COURT_FRAME = 'court'


def presence_names(n: int) -> list:
    """Entry names of an n-zone game state on /game/presence (msg_adapters.presence_names)."""
    return [f'{PRESENCE_LABEL}/{k:02d}' for k in range(n)]

# 2026-01-01T00:00:00Z: a fixed, recognisable bag start so generated bags are reproducible.
DEFAULT_START_NS = 1_767_225_600 * 1_000_000_000
DEFAULT_GAP_S = 1.0
# read_sequences without markers: a silence longer than this starts a new sequence.
SPLIT_GAP_S = 0.5


class BagError(ValueError):
    """A bag that is missing, unreadable or not in the camera-demonstration layout."""

    def __init__(self, path: os.PathLike | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f'{self.path}: {reason}')


class RawMessage(NamedTuple):
    """One recorded message, still serialized."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


@dataclass(frozen=True)
class TopicSummary:
    """``durability``: what the recording publishers offered, ``'transient_local'`` (latched,
    e.g. a map) or ``'volatile'``; a player republishes the topic with it (as ``ros2 bag
    play`` does) so that a late joiner gets a latched message."""

    topic: str
    msgtype: str
    count: int
    durability: str = 'volatile'


@dataclass(frozen=True)
class BagInfo:
    """start_ns / end_ns: stamps of the earliest and the latest message."""

    path: Path
    storage: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicSummary, ...]
    size_bytes: int

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _qos_reliable(depth: int):
    """Offered QoS recorded in metadata.yaml: `ros2 bag play` replays with these."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def _dir_size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def atomic_bag_dir(path: os.PathLike | str, write, *, overwrite: bool = False) -> Path:
    """Run `write(tmp_bag_path)` and move the result to `path` only if it succeeded.

    The bag is written under a hidden sibling directory on the same filesystem and renamed
    into place, so an interrupted or failed write never leaves a half-written bag at `path`.
    (rosbags names the .mcap file after the bag directory, so the temporary bag already has
    the final name, inside a temporary parent.)
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f'{path}: exists already (choose another path or overwrite)')
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_parent = path.parent / f'.{path.name}.partial-{uuid.uuid4().hex[:8]}'
    tmp_parent.mkdir()
    try:
        tmp_bag = tmp_parent / path.name
        write(tmp_bag)
        if path.exists():
            # Swap: move the old bag aside first so `path` is never a mixture of both.
            trash = tmp_parent / (path.name + '.old')
            path.rename(trash)
        tmp_bag.rename(path)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    return path


def _frame_times_ns(n_frames: int, rate_hz: float, start_ns: int) -> np.ndarray:
    return start_ns + np.round(np.arange(n_frames) * (1e9 / rate_hz)).astype(np.int64)


def write_sequences(path: os.PathLike | str, sequences: Sequence[CameraSequence], *,
                    start_ns: int = DEFAULT_START_NS, gap_s: float = DEFAULT_GAP_S,
                    overwrite: bool = False, qos_depth: int = 100,
                    compress: bool = True) -> Path:
    """Write `sequences` as one rosbag2 MCAP bag directory at `path` (atomically).

    Each frame gives a /game/presence and an /operator/joint_states message, both stamped (header
    and bag time) at the frame time;
    'begin <name>' is stamped at a sequence's first frame and 'end <name>' one frame period
    after its last; the next sequence starts `gap_s` after that. Returns the path.

    `compress` zstd-compresses the MCAP chunks (inside the file, which every MCAP reader
    including rosbag2's handles; metadata.yaml then says no file/message compression). It
    makes the basketball bags about 4.5x smaller.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    sequences = list(sequences)
    if not sequences:
        raise ValueError('write_sequences: no sequences to write')
    if gap_s <= SPLIT_GAP_S:
        raise ValueError(f'gap_s must exceed {SPLIT_GAP_S} s so that readers can cut on gaps, '
                         f'got {gap_s}')
    n_features = sequences[0].game_state.shape[1]
    names = set()
    for k, seq in enumerate(sequences):
        label = seq.name or f'sequence {k}'
        if seq.game_state.shape[1] != n_features:
            raise ValueError(f'{label}: {seq.game_state.shape[1]} features, the first sequence '
                             f'has {n_features}')
        if len(seq) < 1 or not seq.rate_hz > 0:
            raise ValueError(f'{label}: needs at least one frame and a positive rate')
        if not (np.all(np.isfinite(seq.game_state)) and np.all(np.isfinite(seq.pan_deg))):
            raise ValueError(f'{label}: non-finite values')
        if seq.name and (seq.name in names or any(c.isspace() for c in seq.name)):
            raise ValueError(f'{label}: names must be unique and without spaces')
        names.add(seq.name)

    ts = _typestore()
    JointState = ts.types[JOINT_STATE_TYPE]
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    String = ts.types[MARKER_TYPE]
    zones = presence_names(n_features)
    empty = np.zeros(0, dtype=np.float64)

    def write(tmp: Path):
        qos = [_qos_reliable(qos_depth)]
        writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            writer.set_custom_data('aioc_ros.layout', 'camera-demonstrations/2')
            c_marker = writer.add_connection(MARKER_TOPIC, MARKER_TYPE, typestore=ts,
                                             offered_qos_profiles=qos)
            c_state = writer.add_connection(GAME_STATE_TOPIC, GAME_STATE_TYPE, typestore=ts,
                                            offered_qos_profiles=qos)
            c_joint = writer.add_connection(OPERATOR_TOPIC, JOINT_STATE_TYPE, typestore=ts,
                                            offered_qos_profiles=qos)
            t0 = int(start_ns)
            for k, seq in enumerate(sequences):
                name = seq.name or f'seq_{k:03d}'
                stamps = _frame_times_ns(len(seq), seq.rate_hz, t0)
                pan_rad = np.radians(seq.pan_deg)
                rate_rad = np.radians(seq.pan_velocity_deg * seq.rate_hz)
                writer.write(c_marker, int(stamps[0]),
                             ts.serialize_cdr(String(data=f'begin {name}'), MARKER_TYPE))
                for i, stamp in enumerate(stamps.tolist()):
                    t = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
                    state = JointState(header=Header(stamp=t, frame_id=COURT_FRAME), name=zones,
                                       position=seq.game_state[i], velocity=empty,
                                       effort=empty)
                    writer.write(c_state, stamp, ts.serialize_cdr(state, GAME_STATE_TYPE))
                    joint = JointState(
                        header=Header(stamp=t, frame_id=CAMERA_FRAME),
                        name=[PAN_JOINT], position=pan_rad[i:i + 1], velocity=rate_rad[i:i + 1],
                        effort=empty)
                    writer.write(c_joint, stamp, ts.serialize_cdr(joint, JOINT_STATE_TYPE))
                end_ns = int(stamps[-1] + round(1e9 / seq.rate_hz))
                writer.write(c_marker, end_ns,
                             ts.serialize_cdr(String(data=f'end {name}'), MARKER_TYPE))
                t0 = end_ns + int(round(gap_s * 1e9))

    return atomic_bag_dir(path, write, overwrite=overwrite)


def upgrade_bag(src: os.PathLike | str, dst: os.PathLike | str, *, overwrite: bool = False,
                compress: bool = True) -> Path:
    """Copy the bag ``src`` to ``dst`` (atomically) with every unstamped /game/state
    (Float64MultiArray) replaced by a /game/presence JointState stamped at the message's bag
    time (the frame time in the bags this package writes), so that readers and the learner node
    join it with its operator frame by stamp. Every other message is copied byte for byte, with
    its topic's recorded QoS; the values of X_t are unchanged. Returns ``dst``."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    src = Path(src)
    reader = _open_reader(src)
    try:
        qos = {c.topic: list(getattr(getattr(c, 'ext', None), 'offered_qos_profiles', None)
                             or [_qos_reliable(100)]) for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()
    ts = _typestore()
    JointState, Header = ts.types[JOINT_STATE_TYPE], ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    empty = np.zeros(0, dtype=np.float64)

    def write(tmp: Path):
        writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            writer.set_custom_data('aioc_ros.layout', 'camera-demonstrations/2')
            conns = {}
            for topic, msgtype in types.items():
                if topic == LEGACY_GAME_STATE_TOPIC:
                    topic, msgtype = GAME_STATE_TOPIC, GAME_STATE_TYPE
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts,
                                                     offered_qos_profiles=qos.get(
                                                         topic, qos.get(LEGACY_GAME_STATE_TOPIC)))
            for msg in iter_raw(src):
                if msg.topic != LEGACY_GAME_STATE_TOPIC:
                    writer.write(conns[msg.topic], msg.timestamp_ns, msg.data)
                    continue
                x = np.asarray(_deserialize(ts, src, msg).data, dtype=np.float64)
                t = msg.timestamp_ns
                state = JointState(header=Header(stamp=Time(sec=t // 1_000_000_000,
                                                            nanosec=t % 1_000_000_000),
                                                 frame_id=COURT_FRAME),
                                   name=presence_names(x.size), position=x, velocity=empty,
                                   effort=empty)
                writer.write(conns[GAME_STATE_TOPIC], t, ts.serialize_cdr(state, GAME_STATE_TYPE))

    return atomic_bag_dir(dst, write, overwrite=overwrite)


def _open_reader(path: Path):
    from rosbags.rosbag2 import Reader
    if not path.exists():
        raise BagError(path, 'no such bag')
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, yaml and OS errors
        raise BagError(path, f'cannot open bag: {exc}') from exc
    return reader


def iter_raw(path: os.PathLike | str, topics: Iterable[str] | None = None,
             start_ns: int | None = None) -> Iterator[RawMessage]:
    """Messages of the bag in timestamp order, still serialized (CDR bytes).

    `topics` restricts to those topics; `start_ns` skips messages stamped before it.
    Raises BagError for a missing or corrupt bag (also part-way through a corrupt file).
    """
    path = Path(path)
    reader = _open_reader(path)
    try:
        wanted = None if topics is None else set(topics)
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not connections:
            return
        try:
            for conn, stamp, data in reader.messages(connections=connections, start=start_ns):
                yield RawMessage(conn.topic, conn.msgtype, int(stamp), bytes(data))
        except BagError:
            raise
        except Exception as exc:
            raise BagError(path, f'corrupt bag: {exc}') from exc
    finally:
        try:
            reader.close()
        except Exception:
            pass


def offered_durability(connections) -> str:
    """``'transient_local'`` when every recorded publisher of a topic offered it, else
    ``'volatile'`` (rosbag2's rule for replay: a volatile offer among them means the topic was
    not reliably latched; no recorded profile, e.g. a bag without QoS metadata, is volatile)."""
    from rosbags.interfaces import QosDurability
    offers = [q for c in connections
              for q in (getattr(getattr(c, 'ext', None), 'offered_qos_profiles', None) or [])]
    if offers and all(getattr(q, 'durability', None) == QosDurability.TRANSIENT_LOCAL
                      for q in offers):
        return 'transient_local'
    return 'volatile'


def bag_info(path: os.PathLike | str) -> BagInfo:
    """Summary of a bag from its metadata (cheap: does not read the messages). Accepts a
    rosbag2 directory or a bare .mcap/.db3 file, like every reader here."""
    path = Path(path)
    reader = _open_reader(path)
    try:
        topics = tuple(sorted(
            (TopicSummary(name, info.msgtype or '', info.msgcount,
                          offered_durability(info.connections))
             for name, info in reader.topics.items()), key=lambda t: t.topic))
        files = [path] if path.is_file() else list(path.iterdir())
        suffixes = {f.suffix for f in files}
        storage = 'mcap' if '.mcap' in suffixes else 'sqlite3' if '.db3' in suffixes else '?'
        count = int(reader.message_count)
        # rosbags' end_time is one past the latest message; ours is the latest message's stamp.
        end_ns = int(reader.end_time) - 1 if count else int(reader.start_time)
        return BagInfo(path=path, storage=storage, start_ns=int(reader.start_time),
                       end_ns=end_ns, message_count=count,
                       topics=topics, size_bytes=_dir_size(path))
    except Exception as exc:
        raise BagError(path, f'cannot read metadata: {exc}') from exc
    finally:
        reader.close()


def _deserialize(ts, path: Path, msg: RawMessage):
    try:
        return ts.deserialize_cdr(msg.data, msg.msgtype)
    except Exception as exc:
        raise BagError(path, f'cannot decode {msg.topic} message at {msg.timestamp_ns} ns: '
                             f'{exc}') from exc


class CameraInput(NamedTuple):
    """One message of a camera bag as plain values, in bag order: what the learner node's
    camera port hands its facade, without DDS.

    topic : GAME_STATE_TOPIC, LEGACY_GAME_STATE_TOPIC, OPERATOR_TOPIC or MARKER_TOPIC
    timestamp_ns : the bag's (receive) time
    stamp_ns : the header stamp (None for a marker and for an unstamped /game/state)
    value : X_t (n,) for a game state, the pan in radians (as on the wire) for an operator
        frame, the marker's text
    """

    topic: str
    timestamp_ns: int
    stamp_ns: Optional[int]
    value: Any


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def camera_inputs(path: os.PathLike | str) -> Iterator[CameraInput]:
    """The camera topics of a bag in bag order, converted (the one reader of them). Operator
    frames without the joint ``camera_pan`` are skipped."""
    path = Path(path)
    ts = _typestore()
    for msg in iter_raw(path, topics=[GAME_STATE_TOPIC, LEGACY_GAME_STATE_TOPIC,
                                      OPERATOR_TOPIC, MARKER_TOPIC]):
        m = _deserialize(ts, path, msg)
        t = msg.timestamp_ns
        if msg.topic == GAME_STATE_TOPIC:
            yield CameraInput(msg.topic, t, _stamp_ns(m.header),
                              np.asarray(m.position, dtype=float))
        elif msg.topic == LEGACY_GAME_STATE_TOPIC:
            yield CameraInput(msg.topic, t, None, np.asarray(m.data, dtype=float))
        elif msg.topic == OPERATOR_TOPIC:
            if PAN_JOINT in m.name:
                pan = float(m.position[list(m.name).index(PAN_JOINT)])
                yield CameraInput(msg.topic, t, _stamp_ns(m.header), pan)
        else:
            yield CameraInput(msg.topic, t, None, m.data)


def _nearest(keys: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index of the key nearest to each of ``at`` (keys sorted, at least one)."""
    if keys.size == 1:
        return np.zeros(at.size, dtype=int)
    idx = np.clip(np.searchsorted(keys, at), 1, keys.size - 1)
    return np.where(np.abs(keys[idx - 1] - at) <= np.abs(keys[idx] - at), idx - 1, idx)


def read_sequences(path: os.PathLike | str) -> list[CameraSequence]:
    """The camera demonstrations in a bag, in recorded order.

    Sequences are cut at /demonstration/marker 'begin'/'end' messages; without markers, at
    silences longer than 0.5 s (names seq_000, ...). A frame is a game state joined with the
    /operator/joint_states frame nearest to it in header stamp (within half a frame period);
    an unstamped /game/state (older bags) is joined by bag time instead. Unjoined messages are
    dropped. rate_hz is estimated from the frame times.
    """
    path = Path(path)
    states_t, states_key, states, joints_t, joints_key, pans, markers = [], [], [], [], [], [], []
    legacy = None
    for m in camera_inputs(path):
        if m.topic in (GAME_STATE_TOPIC, LEGACY_GAME_STATE_TOPIC):
            is_legacy = m.topic == LEGACY_GAME_STATE_TOPIC
            if legacy is not None and legacy != is_legacy:
                raise BagError(path, f'both {GAME_STATE_TOPIC} and {LEGACY_GAME_STATE_TOPIC}: '
                                     'one game-state topic per bag')
            legacy = is_legacy
            states_t.append(m.timestamp_ns)
            states_key.append(m.timestamp_ns if is_legacy else m.stamp_ns)
            states.append(m.value)
        elif m.topic == OPERATOR_TOPIC:
            joints_t.append(m.timestamp_ns)
            joints_key.append(m.stamp_ns)
            pans.append(m.value)
        else:
            markers.append((m.timestamp_ns, m.value))
    if not states or not pans:
        raise BagError(path, f'no camera demonstrations (needs {GAME_STATE_TOPIC} or '
                             f'{LEGACY_GAME_STATE_TOPIC}, and {OPERATOR_TOPIC} with joint '
                             f'{PAN_JOINT!r})')
    widths = {s.shape[0] for s in states}
    if len(widths) != 1:
        raise BagError(path, f'game state messages of different sizes {sorted(widths)}')

    states_t = np.asarray(states_t, dtype=np.int64)
    key = np.asarray(states_key, dtype=np.int64)
    # Operator frames keyed as the game states are: header stamps, or bag time for /game/state.
    joints = np.asarray(joints_t if legacy else joints_key, dtype=np.int64)
    order = np.argsort(joints, kind='stable')
    joints, pans = joints[order], np.degrees(np.asarray(pans))[order]
    states = np.stack(states)
    idx = _nearest(joints, key)
    tol_ns = 0.5e9 / FRAME_RATE_HZ
    if len(key) > 1:
        tol_ns = 0.5 * float(np.median(np.diff(np.sort(key))))
    paired = np.abs(joints[idx] - key) <= tol_ns
    frame_t, frame_x, frame_pan = states_t[paired], states[paired], pans[idx[paired]]
    if frame_t.size == 0:
        raise BagError(path, f'no game state has a matching {OPERATOR_TOPIC} frame')

    segments = _segments_from_markers(frame_t, markers) if markers else None
    if not segments:
        cuts = np.flatnonzero(np.diff(frame_t) > SPLIT_GAP_S * 1e9) + 1
        bounds = np.concatenate([[0], cuts, [frame_t.size]])
        segments = [(f'seq_{k:03d}', a, b) for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))]

    sequences = []
    for name, a, b in segments:
        if b <= a:
            continue
        t = frame_t[a:b]
        rate = FRAME_RATE_HZ if b - a < 2 else round((b - a - 1) * 1e9 / float(t[-1] - t[0]), 6)
        pan = frame_pan[a:b]
        if np.any(pan < PAN_MIN_DEG - 1e-6) or np.any(pan > PAN_MAX_DEG + 1e-6):
            raise BagError(path, f'{name}: pan outside [{PAN_MIN_DEG}, {PAN_MAX_DEG}] deg')
        sequences.append(CameraSequence(game_state=frame_x[a:b], pan_deg=pan, rate_hz=rate,
                                        name=name))
    return sequences


def _segments_from_markers(frame_t: np.ndarray, markers: list) -> list:
    """(name, first, stop) frame index ranges from 'begin X' ... 'end X' markers.

    A 'begin' without an 'end' runs until the next 'begin' (or the end of the bag).
    """
    segments, open_name, open_t = [], None, None
    for stamp, text in markers:
        kind, _, name = text.partition(' ')
        if kind == 'begin':
            if open_name is not None:
                segments.append((open_name, open_t, stamp, 'left'))
            open_name, open_t = name, stamp
        elif kind == 'end' and open_name is not None:
            # 'end' comes after the last frame; a frame stamped with it still belongs inside.
            segments.append((open_name, open_t, stamp, 'right'))
            open_name = None
    if open_name is not None:
        segments.append((open_name, open_t, int(frame_t[-1]), 'right'))
    return [(name, int(np.searchsorted(frame_t, t0, 'left')),
             int(np.searchsorted(frame_t, t1, side))) for name, t0, t1, side in segments]


def read_demonstrations(path: os.PathLike | str, *, min_sequences: int = 1,
                        n_features: int = N_GAME_FEATURES, role: str = 'this use'
                        ) -> list[CameraSequence]:
    """:func:`read_sequences` for a bag someone wants to learn from or test on, with a
    BagError that says what is wrong with a bag that cannot be used: missing, empty, missing
    topics, one unbroken stream (no markers and no gaps), X_t of the wrong size, non-finite
    values, sequences shorter than 2 frames, fewer than ``min_sequences`` sequences
    (``role`` names the use in that message, e.g. 'training')."""
    path = Path(path)
    info = bag_info(path)                    # missing or corrupt: BagError
    if info.message_count == 0:
        raise BagError(path, 'empty bag (no messages)')
    counts = {t.topic: t.count for t in info.topics}
    state_topic = LEGACY_GAME_STATE_TOPIC if counts.get(LEGACY_GAME_STATE_TOPIC) \
        and not counts.get(GAME_STATE_TOPIC) else GAME_STATE_TOPIC
    missing = [t for t in (state_topic, OPERATOR_TOPIC) if not counts.get(t)]
    if missing:
        has = ', '.join(f'{t} ({n})' for t, n in counts.items()) or 'none'
        raise BagError(path, f'missing topic(s) {", ".join(missing)}: a camera-demonstration '
                             f'bag needs {GAME_STATE_TOPIC} ({GAME_STATE_TYPE}, or '
                             f'{LEGACY_GAME_STATE_TOPIC} in older bags) and '
                             f'{OPERATOR_TOPIC} ({JOINT_STATE_TYPE}, joint {PAN_JOINT!r}); '
                             f'it has {has} (docs/bags.md)')
    sequences = read_sequences(path)
    if not counts.get(MARKER_TOPIC) and len(sequences) == 1 and info.duration_s > 0:
        raise BagError(path, f'cannot cut into demonstrations: no {MARKER_TOPIC} messages and '
                             f'no silence longer than {SPLIT_GAP_S:g} s in '
                             f'{info.duration_s:.1f} s of frames; add begin/end markers or '
                             f'gaps between sequences (docs/bags.md)')
    width = sequences[0].game_state.shape[1]
    if width != n_features:
        raise BagError(path, f'{state_topic} has {width} values per message; the camera '
                             f'task needs {n_features} (X_t, one per court zone)')
    for s in sequences:
        for what, values in (('game state', s.game_state), ('pan', s.pan_deg)):
            bad = np.flatnonzero(~np.isfinite(values.reshape(len(s), -1)).all(axis=1))
            if bad.size:
                raise BagError(path, f'{s.name}: non-finite {what} (NaN or inf) at frame '
                                     f'{int(bad[0])} of {len(s)}')
        if len(s) < 2:
            raise BagError(path, f'{s.name}: {len(s)} frame; a demonstration needs at least 2')
    if len(sequences) < min_sequences:
        raise BagError(path, f'{len(sequences)} sequence(s); {role} needs at least '
                             f'{min_sequences}')
    return sequences
