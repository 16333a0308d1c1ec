"""Navigation bags: layout on topics, round trip through the reader (sidecar and topics), the
node's path from the recorded bytes through msg_adapters, and the aioc-bags subcommand."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from aioc_ros.core import Demonstration
from aioc_ros.data import bags
from aioc_ros.data import navigation_bags as nb
from aioc_ros.data.bags import BagError, bag_info, iter_raw
from aioc_ros.tasks import gridworld as gw
from aioc_ros.tasks import navigation as nav


@pytest.fixture(scope='module')
def drawn():
    rng = np.random.default_rng(11)
    theta = rng.uniform(0, 1, 7)
    return theta, gw.make_tasks(rng, 3, theta, size=5, p_demonstrator=1.0, p_learner=1.0,
                                n_obstacles=4)


@pytest.fixture(scope='module')
def bag(drawn, tmp_path_factory):
    theta, tasks = drawn
    g = nav.map_geometry(5, 0.5, (-1.25, 2.0))
    return nb.write_navigation_bag(tmp_path_factory.mktemp('nav') / 'b', tasks,
                                   p_demonstrator=1.0, p_learner=1.0, epsilon=1.0, theta=theta,
                                   geometry=g)


def test_layout_on_topics(bag, drawn):
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    _, tasks = drawn
    T = gw.grid_horizon(5)
    assert sorted(p.name for p in bag.iterdir()) == ['b.mcap', 'metadata.yaml', 'tasks.npz']
    info = bag_info(bag)
    assert {t.topic: (t.msgtype, t.count) for t in info.topics} == {
        '/demonstration/marker': ('std_msgs/msg/String', 6),
        '/navigation/terrain': ('std_msgs/msg/Float64MultiArray', 3),
        '/learner/map': ('nav_msgs/msg/OccupancyGrid', 3),
        '/navigation/goal': ('geometry_msgs/msg/PoseStamped', 3),
        '/demonstrator/pose': ('geometry_msgs/msg/PoseStamped', 3 * T)}
    msgs = list(iter_raw(bag))
    first = [m.topic for m in msgs[:5]]
    assert first == ['/demonstration/marker', '/navigation/terrain', '/learner/map',
                     '/navigation/goal', '/demonstrator/pose']
    poses = [m for m in msgs if m.topic == '/demonstrator/pose']
    assert np.diff([m.timestamp_ns for m in poses[:T]]).tolist() == [100_000_000] * (T - 1)
    p = ts.deserialize_cdr(poses[1].data, poses[1].msgtype)
    assert p.header.frame_id == 'map'
    assert p.header.stamp.sec * 10**9 + p.header.stamp.nanosec == poses[1].timestamp_ns
    g = nav.map_geometry(5, 0.5, (-1.25, 2.0))
    np.testing.assert_allclose([p.pose.position.x, p.pose.position.y],
                               nav.cell_to_world(g, [tasks[0].states[1]])[0])
    terrain = ts.deserialize_cdr(next(m for m in msgs if m.topic == '/navigation/terrain').data,
                                 'std_msgs/msg/Float64MultiArray')
    assert [(d.label, d.size) for d in terrain.layout.dim] == [('feature', 7), ('row', 5),
                                                               ('column', 5)]
    grid = ts.deserialize_cdr(next(m for m in msgs if m.topic == '/learner/map').data,
                              'nav_msgs/msg/OccupancyGrid')
    assert (grid.info.width, grid.info.height) == (5, 5)
    np.testing.assert_array_equal(np.asarray(grid.data) == 100, tasks[0].obstacles)
    # Terrain and map are recorded as latched topics.
    meta = (bag / 'metadata.yaml').read_text()
    assert meta.count('durability: transient_local') == 2


def test_round_trip_rebuilds_the_tasks_and_their_demonstrations(bag, drawn):
    theta, tasks = drawn
    got = nb.read_navigation_bag(bag)
    assert [s.name for s in got.sequences] == ['task_000', 'task_001', 'task_002']
    np.testing.assert_array_equal(got.theta, theta)
    assert got.epsilon == 1.0 and got.task.size == 5
    for seq, st, x, y in zip(got.sequences, got.states(), got.tasks, tasks):
        assert abs(seq.rate_hz - 10.0) < 1e-9
        np.testing.assert_array_equal(st, y.states)
        assert x.start == y.start and x.target == y.target
        np.testing.assert_array_equal(x.cost, y.cost)
        np.testing.assert_array_equal(x.demonstrator_policy, y.demonstrator_policy)
        np.testing.assert_allclose(x.demonstrator_marginals, y.demonstrator_marginals)
        np.testing.assert_array_equal(x.actions, y.actions)
        # The inferred actions of the pose stream are the true ones when p_m = 1.
        np.testing.assert_array_equal(nav.actions_from_states(5, st), y.actions)
        ours = got.task.demonstration(seq)
        ref = Demonstration.from_states(y.demonstrator, y.learner, y.loss, y.features, y.states)
        np.testing.assert_allclose(ours.feature_counts, ref.feature_counts)
        np.testing.assert_array_equal(ours.learner.mask, y.learner.mask)


def test_the_node_path_from_the_recorded_bytes(bag, drawn):
    """The player publishes these bytes unchanged; a node deserialises them into rclpy
    messages and goes through msg_adapters into the task: the same tasks come out."""
    import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)
    from rclpy.serialization import deserialize_message

    import msg_adapters as ma
    from aioc_ros.nodes.player import message_class
    _, tasks = drawn
    task = nav.NavigationTask({'size': 5})
    setting, states, targets = None, [], []
    for m in iter_raw(bag):
        msg = deserialize_message(m.data, message_class(m.msgtype))
        if m.topic == '/navigation/terrain':
            setting = task.update_setting(setting, 'terrain', ma.terrain_from_msg(msg, 7, 5))
        elif m.topic == '/learner/map':
            setting = task.update_setting(setting, 'map', ma.map_from_occupancy_grid(msg)[:3])
        elif m.topic == '/navigation/goal':
            goal = ma.pose_from_msg(msg, 'map')
            setting = task.update_setting(setting, 'goal', (goal.x, goal.y))
            targets.append(setting.target)
            states.append([])
        elif m.topic == '/demonstrator/pose':
            pose = ma.pose_from_msg(msg, 'map')
            states[-1].append(task.state(setting, (pose.x, pose.y)))
    assert targets == [t.target for t in tasks]
    for s, t in zip(states, tasks):
        np.testing.assert_array_equal(s, t.states)


def test_without_sidecar_the_topics_still_give_the_demonstrations(bag, drawn, tmp_path):
    _, tasks = drawn
    copy = tmp_path / 'b'
    shutil.copytree(bag, copy)
    (copy / 'tasks.npz').unlink()
    got = nb.read_navigation_bag(copy)
    assert got.tasks is None and got.task.size == 5 and np.isnan(got.theta).all()
    for st, t in zip(got.states(), tasks):
        np.testing.assert_array_equal(st, t.states)


def test_split_on_gaps_without_markers(bag, drawn, tmp_path):
    _, tasks = drawn
    stripped = tmp_path / 'stripped'

    def copy(tmp):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
        ts = get_typestore(Stores.ROS2_JAZZY)
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {}
            for m in iter_raw(bag):
                if m.topic == '/demonstration/marker':
                    continue
                if m.topic not in conns:
                    conns[m.topic] = w.add_connection(m.topic, m.msgtype, typestore=ts)
                w.write(conns[m.topic], m.timestamp_ns, m.data)
    bags.atomic_bag_dir(stripped, copy)
    got = nb.read_navigation_bag(stripped)
    assert len(got.sequences) == 3
    for st, t in zip(got.states(), tasks):
        np.testing.assert_array_equal(st, t.states)


def test_a_sidecar_that_disagrees_with_the_topics_is_refused(bag, tmp_path):
    copy = tmp_path / 'b'
    shutil.copytree(bag, copy)
    with np.load(copy / 'tasks.npz') as z:
        d = {k: z[k] for k in z.files}
    d['targets'] = d['targets'][::-1].copy()
    np.savez(copy / 'tasks.npz', **d)
    with pytest.raises(BagError, match='disagrees with the topics'):
        nb.read_navigation_bag(copy)
    d['format'] = np.asarray('other/1')
    np.savez(copy / 'tasks.npz', **d)
    with pytest.raises(BagError, match='format'):
        nb.read_navigation_bag(copy)


def test_bad_input_to_writer(tmp_path, drawn):
    _, tasks = drawn
    with pytest.raises(ValueError):
        nb.write_navigation_bag(tmp_path / 'x', [], p_demonstrator=1, p_learner=1)
    with pytest.raises(ValueError):
        nb.write_navigation_bag(tmp_path / 'x', tasks, p_demonstrator=1, p_learner=1,
                                geometry=nav.map_geometry(4, 1.0))
    with pytest.raises(ValueError):
        nb.write_navigation_bag(tmp_path / 'x', tasks, p_demonstrator=1, p_learner=1,
                                names=['a', 'a', 'b'])
    assert not (tmp_path / 'x').exists()


def test_cli_generates_train_and_test_bags_deterministically(tmp_path, capsys):
    from aioc_ros.data.cli import main
    args = ['navigation', str(tmp_path / 'a'), '--tasks', '2', '--obstacles', '3', '--seed',
            '4', '--size', '5']
    assert main(args) == 0
    out = capsys.readouterr().out
    assert 'navigation_train: 2 tasks' in out and '3.0 learner-only obstacles' in out
    assert main(args[:1] + [str(tmp_path / 'b')] + args[2:]) == 0
    for part in ('navigation_train', 'navigation_test'):
        a, b = (np.load(tmp_path / d / part / 'tasks.npz') for d in ('a', 'b'))
        for k in ('costs', 'states', 'obstacles', 'theta'):
            np.testing.assert_array_equal(a[k], b[k])
    train = nb.read_navigation_bag(tmp_path / 'a' / 'navigation_train')
    test = nb.read_navigation_bag(tmp_path / 'a' / 'navigation_test')
    np.testing.assert_array_equal(train.theta, test.theta)     # one experiment run
    assert [s.name for s in test.sequences] == ['test_000', 'test_001']
    assert all(t.obstacles.sum() == 3 for t in train.tasks + test.tasks)
    assert main(['navigation', str(tmp_path / 'c'), '--tasks', '0']) == 2
    assert main(['info', str(tmp_path / 'a' / 'navigation_test')]) == 0
    assert 'tasks:     2, poses 18, 5 x 5 grid, 10 steps/s, sidecar yes' in \
        capsys.readouterr().out
