"""Navigation demonstrations as rosbag2 MCAP bags, generated from the Figure 4 grid tasks.

    aioc-bags navigation OUT --tasks N --obstacles K --seed S
        -> OUT/navigation_train/ and OUT/navigation_test/ (N tasks each)

Topics (standard messages only; frame ``map``):

| topic | type | content |
|---|---|---|
| /demonstration/marker | std_msgs/String | ``begin <task>`` at the task's start, ``end <task>`` one step after its last pose |
| /navigation/terrain | std_msgs/Float64MultiArray | the 7 cell features, dims feature x row x column; once per task, latched |
| /learner/map | nav_msgs/OccupancyGrid | the learner-only obstacles (100) and free cells (0); once per task, latched |
| /navigation/goal | geometry_msgs/PoseStamped | the target cell's centre; once per task |
| /demonstrator/pose | geometry_msgs/PoseStamped | the demonstrator's cell centre at each of the T = 2 N - 1 steps, heading along its move |

Timing: a task's marker, terrain, map and goal at its start t0 (1 ms apart, in this order: a
new map drops a goal it blocks, so the goal follows the map); its poses at t0 + (k + 1) / rate
for k = 0..T-1 (one step to take in the setting before the first pose); 'end' at
t0 + (T + 1) / rate; 1 s of silence to the next task. ``rate`` defaults to 10 steps per second.
Terrain and map are recorded with TRANSIENT_LOCAL offered QoS (in metadata.yaml
``offered_qos_profiles``, read back as :attr:`aioc_ros.data.bags.TopicSummary.durability`), so
``ros2 bag play`` and the project's ``player`` latch them and a late joiner (the learner node
subscribes TRANSIENT_LOCAL, keep last 1) gets the current ones; the other topics are volatile.

What the topics cannot carry, because the learner must not see it, is the truth exact scoring
needs: the demonstrator's true cost (theta . phi + noise) and so its optimal policy and exact
marginals. Every bag therefore holds a sidecar ``tasks.npz`` in its directory (rosbag2 readers
ignore files that metadata.yaml does not list): format, size, p_demonstrator, p_learner,
epsilon, theta, and per task names, starts, targets, costs (S,), cell_features (S, 7),
obstacles (S,), states (T,), actions (T-1,), plus the map geometry. :func:`read_navigation_bag`
rebuilds the tasks from it and checks it against the topics.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, List, Optional, Sequence

import numpy as np

from ..tasks import gridworld as gw
from ..tasks import navigation as nav
from ..tasks.base import DemonstrationSequence, TaskInputError
from .bags import (DEFAULT_GAP_S, DEFAULT_START_NS, MARKER_TOPIC, MARKER_TYPE, SPLIT_GAP_S,
                   BagError, _deserialize, _qos_reliable, _segments_from_markers, _typestore,
                   atomic_bag_dir, iter_raw)

POSE_TOPIC = '/demonstrator/pose'
GOAL_TOPIC = '/navigation/goal'
TERRAIN_TOPIC = '/navigation/terrain'
MAP_TOPIC = '/learner/map'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
TERRAIN_TYPE = 'std_msgs/msg/Float64MultiArray'
MAP_TYPE = 'nav_msgs/msg/OccupancyGrid'
MAP_FRAME = 'map'
TERRAIN_LABELS = ('feature', 'row', 'column')
SIDECAR = 'tasks.npz'
SIDECAR_FORMAT = 'aioc_ros.navigation_tasks/1'
DEFAULT_RATE_HZ = 10.0
GRID_OBSTACLES_SWEEP = 5        # aioc_ros.experiments.grid.SWEEPS.index('obstacles')


# -- writing ---------------------------------------------------------------------------------

def _time(ts, ns: int):
    return ts.types['builtin_interfaces/msg/Time'](sec=int(ns) // 1_000_000_000,
                                                   nanosec=int(ns) % 1_000_000_000)


def _pose_msg(ts, ns: int, x: float, y: float, yaw: float):
    T = ts.types
    header = T['std_msgs/msg/Header'](stamp=_time(ts, ns), frame_id=MAP_FRAME)
    pose = T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(np.sin(yaw / 2)),
                                                      w=float(np.cos(yaw / 2))))
    return T[POSE_TYPE](header=header, pose=pose)


def _map_msg(ts, ns: int, grid: np.ndarray, g: nav.MapGeometry):
    T = ts.types
    origin = _pose_msg(ts, ns, g.origin_x, g.origin_y, g.origin_yaw).pose
    info = T['nav_msgs/msg/MapMetaData'](map_load_time=_time(ts, ns), resolution=g.resolution,
                                         width=g.size, height=g.size, origin=origin)
    header = T['std_msgs/msg/Header'](stamp=_time(ts, ns), frame_id=MAP_FRAME)
    return T[MAP_TYPE](header=header, info=info, data=np.ascontiguousarray(grid, np.int8).ravel())


def _terrain_msg(ts, terrain: np.ndarray):
    T = ts.types
    dims, stride = [], terrain.size
    for label, n in zip(TERRAIN_LABELS, terrain.shape):
        dims.append(T['std_msgs/msg/MultiArrayDimension'](label=label, size=n, stride=stride))
        stride //= n
    layout = T['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=0)
    return T[TERRAIN_TYPE](layout=layout, data=np.ascontiguousarray(terrain, float).ravel())


def write_navigation_bag(path: os.PathLike | str, tasks: Sequence[gw.GridTask], *,
                         p_demonstrator: float, p_learner: float, epsilon: float = float('nan'),
                         theta: Optional[np.ndarray] = None,
                         geometry: Optional[nav.MapGeometry] = None,
                         rate_hz: float = DEFAULT_RATE_HZ, start_ns: int = DEFAULT_START_NS,
                         gap_s: float = DEFAULT_GAP_S, names: Optional[Sequence[str]] = None,
                         overwrite: bool = False, compress: bool = True) -> Path:
    """One bag of grid tasks (module docstring), written atomically, with its sidecar.

    ``geometry`` places the grid in the map frame (default: 1 m cells from (0, 0)).
    """
    from rosbags.interfaces import QosDurability
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    tasks = list(tasks)
    if not tasks:
        raise ValueError('write_navigation_bag: no tasks to write')
    N = tasks[0].size
    if any(t.size != N for t in tasks):
        raise ValueError('write_navigation_bag: every task needs the same grid size')
    if not rate_hz > 0 or gap_s <= SPLIT_GAP_S:
        raise ValueError(f'rate_hz > 0 and gap_s > {SPLIT_GAP_S} s, got {rate_hz}, {gap_s}')
    g = geometry or nav.map_geometry(N, 1.0)
    if g.size != N:
        raise ValueError(f'geometry: for a {g.size} x {g.size} map, the tasks are {N} x {N}')
    names = list(names) if names is not None else [f'task_{k:03d}' for k in range(len(tasks))]
    if len(set(names)) != len(tasks) or any(not n or any(c.isspace() for c in n) for n in names):
        raise ValueError('names: one unique name without spaces per task')
    ts = _typestore()
    String = ts.types[MARKER_TYPE]
    step_ns = int(round(1e9 / rate_hz))

    def write(tmp: Path):
        volatile = [_qos_reliable(100)]
        latched = [_qos_reliable(1)._replace(durability=QosDurability.TRANSIENT_LOCAL)]
        writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            writer.set_custom_data('aioc_ros.layout', 'navigation-demonstrations/1')
            conn = {topic: writer.add_connection(topic, msgtype, typestore=ts,
                                                 offered_qos_profiles=qos)
                    for topic, msgtype, qos in (
                        (MARKER_TOPIC, MARKER_TYPE, volatile),
                        (TERRAIN_TOPIC, TERRAIN_TYPE, latched),
                        (MAP_TOPIC, MAP_TYPE, latched),
                        (GOAL_TOPIC, POSE_TYPE, volatile),
                        (POSE_TOPIC, POSE_TYPE, volatile))}

            def put(topic, ns, msg, msgtype):
                writer.write(conn[topic], int(ns), ts.serialize_cdr(msg, msgtype))

            t0 = int(start_ns)
            for name, task in zip(names, tasks):
                # The setting 1 ms apart in this order: the goal must follow its map.
                put(MARKER_TOPIC, t0, String(data=f'begin {name}'), MARKER_TYPE)
                put(TERRAIN_TOPIC, t0 + 1_000_000, _terrain_msg(
                    ts, nav.terrain_from_cell_features(task.cell_features, N)), TERRAIN_TYPE)
                put(MAP_TOPIC, t0 + 2_000_000, _map_msg(ts, t0 + 2_000_000,
                                                        nav.occupancy_from_obstacles(
                                                            task.obstacles, N), g), MAP_TYPE)
                gx, gy = nav.cell_to_world(g, [task.target])[0]
                put(GOAL_TOPIC, t0 + 3_000_000, _pose_msg(ts, t0 + 3_000_000, gx, gy, 0.0),
                    POSE_TYPE)
                xy = nav.cell_to_world(g, task.states)
                yaw = nav.headings(g, task.states)
                for k in range(xy.shape[0]):
                    ns = t0 + (k + 1) * step_ns
                    put(POSE_TOPIC, ns, _pose_msg(ts, ns, xy[k, 0], xy[k, 1], yaw[k]), POSE_TYPE)
                end_ns = t0 + (xy.shape[0] + 1) * step_ns
                put(MARKER_TOPIC, end_ns, String(data=f'end {name}'), MARKER_TYPE)
                t0 = end_ns + int(round(gap_s * 1e9))
        _write_sidecar(tmp / SIDECAR, tasks, names, p_demonstrator, p_learner, epsilon, theta, g)

    return atomic_bag_dir(path, write, overwrite=overwrite)


def _write_sidecar(path: Path, tasks, names, p_demonstrator, p_learner, epsilon, theta, g):
    np.savez_compressed(
        path, format=np.asarray(SIDECAR_FORMAT), size=tasks[0].size,
        p_demonstrator=float(p_demonstrator), p_learner=float(p_learner), epsilon=float(epsilon),
        theta=np.full(gw.N_COST_FEATURES, np.nan) if theta is None else np.asarray(theta, float),
        names=np.asarray(names, dtype=str), starts=[t.start for t in tasks],
        targets=[t.target for t in tasks], costs=np.stack([t.cost for t in tasks]),
        cell_features=np.stack([t.cell_features for t in tasks]),
        obstacles=np.stack([t.obstacles for t in tasks]),
        states=np.stack([t.states for t in tasks]), actions=np.stack([t.actions for t in tasks]),
        resolution=g.resolution, origin=[g.origin_x, g.origin_y, g.origin_yaw])


def generate_navigation_bags(out: os.PathLike | str, n_tasks: int, n_obstacles: int, seed: int,
                             *, size: int = 9, p_demonstrator: float = 1.0,
                             p_learner: float = 1.0, epsilon: float = 1.0,
                             rate_hz: float = DEFAULT_RATE_HZ,
                             geometry: Optional[nav.MapGeometry] = None) -> tuple:
    """``out/navigation_train`` and ``out/navigation_test``, ``n_tasks`` each, drawn as one run
    of the grid experiment draws them: theta ~ U(0, 1)^7 once, then 2 n_tasks tasks sharing it
    (the defaults are its ``obstacles`` sweep: p_m = 1 for both, epsilon = 1, 9 x 9, and the
    same seeding, so ``--tasks 100 --obstacles 40 --seed 0`` holds that run's tasks).
    Returns the two paths (replaced if they existed: the bags are deterministic in the seed).
    """
    if n_tasks < 1:
        raise ValueError(f'n_tasks: at least 1, got {n_tasks}')
    # Seeded as aioc-grid seeds its run (sweep 'obstacles', value n_obstacles, seed): with the
    # default settings and 100 tasks these are exactly the tasks of that run, so the offline
    # reference on the bags reproduces aioc-grid's figures (test_offline_reference_is_aioc_grid).
    rng = np.random.default_rng(np.random.SeedSequence(
        [int(seed), GRID_OBSTACLES_SWEEP, int(round(float(n_obstacles) * 1000))]))
    theta = rng.uniform(0.0, 1.0, gw.N_COST_FEATURES)
    tasks = gw.make_tasks(rng, 2 * n_tasks, theta, size=size, p_demonstrator=p_demonstrator,
                          p_learner=p_learner, epsilon=epsilon, n_obstacles=n_obstacles)
    out = Path(out)
    paths = []
    for part, chunk in (('train', tasks[:n_tasks]), ('test', tasks[n_tasks:])):
        paths.append(write_navigation_bag(
            out / f'navigation_{part}', chunk, p_demonstrator=p_demonstrator,
            p_learner=p_learner, epsilon=epsilon, theta=theta, geometry=geometry,
            rate_hz=rate_hz, names=[f'{part}_{k:03d}' for k in range(n_tasks)],
            overwrite=True))
    return tuple(paths)


# -- reading ---------------------------------------------------------------------------------

@dataclass
class NavigationBag:
    """A navigation bag read back.

    sequences : the demonstrations as the node cuts them (setting attached), in bag order
    task      : the NavigationTask of the bag's parameters (size, p_demonstrator, p_learner)
    tasks     : the full grid tasks (truth included) from the sidecar, checked against the
                topics; None when the bag has no sidecar
    theta, epsilon : the experiment's cost weights and noise (sidecar; NaN without)
    """

    path: Path
    sequences: List[DemonstrationSequence]
    task: nav.NavigationTask
    tasks: Optional[List[gw.GridTask]]
    theta: np.ndarray
    epsilon: float

    def states(self) -> List[np.ndarray]:
        """(T,) demonstrated cells of every sequence."""
        return [self.task.states(s) for s in self.sequences]


def _load_sidecar(path: Path) -> Optional[dict]:
    f = path / SIDECAR if path.is_dir() else None
    if f is None or not f.exists():
        return None
    try:
        with np.load(f, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as exc:
        raise BagError(path, f'unreadable {SIDECAR}: {exc}') from exc
    if str(d.get('format')) != SIDECAR_FORMAT:
        raise BagError(path, f'{SIDECAR}: format {d.get("format")!r}, expected {SIDECAR_FORMAT!r}')
    return d


# The setting input of each latched topic (NavigationTask.setting_inputs).
SETTING_INPUTS = {TERRAIN_TOPIC: 'terrain', MAP_TOPIC: 'map', GOAL_TOPIC: 'goal'}


@dataclass(frozen=True)
class NavigationMessage:
    """One message of a navigation bag as the node's adapters give it: plain values.

    topic, timestamp_ns (the bag's receive stamp); ``input``: the setting input it feeds
    (``terrain``, ``map``, ``goal``), '' for poses and markers; ``value``: the marker text, the
    terrain (7, N, N), the map ``(grid (N, N), resolution, (ox, oy, yaw))``, the goal
    ``(x, y)``, or for a pose ``(stamp s, (x, y))``; ``size``: the grid size a map or a terrain
    shows (None otherwise); ``stamp``: the header stamp (s, as ``sec + nanosec 1e-9``) of a map
    or a goal, None for the terrain (no header) and markers.
    """

    topic: str
    timestamp_ns: int
    input: str
    value: Any
    size: Optional[int] = None
    stamp: Optional[float] = None


def _seconds(header) -> float:
    # As msg_adapters.stamp_to_seconds computes it, so the node and this reader agree bit for bit.
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def navigation_messages(path: os.PathLike | str) -> Iterator[NavigationMessage]:
    """The bag's navigation topics in bag order, converted to plain values (what the learner
    node receives, without DDS): the one reader of these topics."""
    path = Path(path)
    ts = _typestore()
    for msg in iter_raw(path, topics=[MARKER_TOPIC, TERRAIN_TOPIC, MAP_TOPIC, GOAL_TOPIC,
                                      POSE_TOPIC]):
        m = _deserialize(ts, path, msg)
        t = msg.timestamp_ns
        if msg.topic == MARKER_TOPIC:
            yield NavigationMessage(msg.topic, t, '', m.data)
        elif msg.topic == TERRAIN_TOPIC:
            shape = tuple(int(d.size) for d in m.layout.dim)
            yield NavigationMessage(msg.topic, t, 'terrain',
                                    np.asarray(m.data, float).reshape(shape),
                                    int(shape[-1]) if shape else None)
        elif msg.topic == MAP_TOPIC:
            o = m.info.origin
            yaw = 2.0 * np.arctan2(o.orientation.z, o.orientation.w)
            grid = np.asarray(m.data, np.int8).reshape(int(m.info.height), int(m.info.width))
            yield NavigationMessage(msg.topic, t, 'map', (grid, float(m.info.resolution),
                                                          (o.position.x, o.position.y, yaw)),
                                    int(m.info.width), _seconds(m.header))
        elif msg.topic == GOAL_TOPIC:
            yield NavigationMessage(msg.topic, t, 'goal', (m.pose.position.x, m.pose.position.y),
                                    stamp=_seconds(m.header))
        else:
            stamp = _seconds(m.header)
            yield NavigationMessage(msg.topic, t, '', (stamp, (m.pose.position.x,
                                                               m.pose.position.y)))


def read_navigation_bag(path: os.PathLike | str, parameters: Optional[dict] = None
                        ) -> NavigationBag:
    """The inverse of :func:`write_navigation_bag`: sequences cut from the topics with the
    navigation task's own input handling (what the node does), and with the sidecar the grid
    tasks. ``parameters`` (NavigationTask's) default to the sidecar's size and p_m values.

    Sequences are cut at begin/end markers, without markers at silences over 0.5 s; each carries
    the setting (terrain, map, goal) in force at its first pose. Raises BagError for a bag
    without demonstrator poses, input the task refuses, or a sidecar that disagrees.
    """
    path = Path(path)
    side = _load_sidecar(path)
    params = {} if side is None else dict(size=int(side['size']),
                                          p_demonstrator=float(side['p_demonstrator']),
                                          p_learner=float(side['p_learner']))
    params.update(parameters or {})
    frames, settings, markers = [], [], []
    setting = None
    task = None
    for m in navigation_messages(path):
        if m.topic == MARKER_TOPIC:
            markers.append((m.timestamp_ns, m.value))
            continue
        try:
            if task is None:
                if 'size' not in params:     # no sidecar: the grid's size from the first map
                    params['size'] = m.size
                if params.get('size') is None:
                    raise BagError(path, f'{m.topic} before any map or terrain: grid size '
                                         'unknown')
                task = nav.NavigationTask(params)
            if m.topic == POSE_TOPIC:
                stamp, xy = m.value
                frames.append((m.timestamp_ns, task.frame(stamp, xy, None, setting)))
                settings.append(setting)
            else:
                setting = task.update_setting(setting, m.input, m.value)
        except TaskInputError as exc:
            raise BagError(path, f'{m.topic} at {m.timestamp_ns} ns: {exc}') from exc
    if not frames:
        raise BagError(path, f'no navigation demonstrations (needs {POSE_TOPIC})')
    frame_t = np.asarray([t for t, _ in frames], dtype=np.int64)
    segments = _segments_from_markers(frame_t, markers) if markers else None
    if not segments:
        cuts = np.flatnonzero(np.diff(frame_t) > SPLIT_GAP_S * 1e9) + 1
        bounds = np.concatenate([[0], cuts, [frame_t.size]])
        segments = [(f'task_{k:03d}', a, b) for k, (a, b) in enumerate(zip(bounds[:-1],
                                                                             bounds[1:]))]
    def rate(a, b):       # from the integer receive stamps: float epoch seconds are too coarse
        span = int(frame_t[b - 1] - frame_t[a])
        return round((b - a - 1) * 1e9 / span, 6) if b - a > 1 and span > 0 else 0.0

    sequences = [DemonstrationSequence.from_frames([f for _, f in frames[a:b]], settings[a], name,
                                                   rate(a, b))
                 for name, a, b in segments if b > a]
    tasks = None if side is None else _tasks_from_sidecar(path, side, task, sequences)
    return NavigationBag(path, sequences, task, tasks,
                         np.asarray(side['theta'], float) if side is not None
                         else np.full(gw.N_COST_FEATURES, np.nan),
                         float(side['epsilon']) if side is not None else float('nan'))


def _tasks_from_sidecar(path: Path, side: dict, task: nav.NavigationTask,
                        sequences: Sequence[DemonstrationSequence]) -> List[gw.GridTask]:
    N = int(side['size'])
    names = [str(n) for n in side['names']]
    if names != [s.name for s in sequences]:
        raise BagError(path, f'{SIDECAR} names {names} disagree with the bag\'s sequences '
                             f'{[s.name for s in sequences]}')
    loss = task.loss()
    out = []
    for k, seq in enumerate(sequences):
        st = seq.setting
        states = task.states(seq)
        if not (np.array_equal(states, side['states'][k])
                and st.target == int(side['targets'][k])
                and np.array_equal(st.obstacles, side['obstacles'][k])
                and np.array_equal(st.cell_features, side['cell_features'][k])):
            raise BagError(path, f'{seq.name}: {SIDECAR} disagrees with the topics')
        out.append(nav.grid_task(N, int(side['starts'][k]), st.target, side['costs'][k],
                                 st.cell_features, st.obstacles, states, side['actions'][k],
                                 p_demonstrator=float(side['p_demonstrator']),
                                 p_learner=float(side['p_learner']), loss=loss))
    return out
