"""The player plays a navigation bag over DDS: every pose, map, terrain, goal and marker arrives,
and what arrives goes through msg_adapters into the navigation task as the recorded tasks; the
latched topics are offered latched."""
import time

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)
pytestmark = pytest.mark.ros

# The player tests' node fixture and helpers (their domain, loopback discovery).
from test_player_dds import ros_node, spin_until_exit, start_player, subscribe_raw  # noqa: E402,F401

from aioc_ros.data import navigation_bags as nb  # noqa: E402
from aioc_ros.data.bags import iter_raw  # noqa: E402
from aioc_ros.tasks import gridworld as gw  # noqa: E402

DOMAIN_ID = 45      # this module's (the ros_node fixture's and the player's)


@pytest.fixture(scope='module')
def nav_bag(tmp_path_factory):
    rng = np.random.default_rng(3)
    tasks = gw.make_tasks(rng, 2, rng.uniform(0, 1, 7), size=4, p_demonstrator=1.0,
                          p_learner=1.0, n_obstacles=2)
    return nb.write_navigation_bag(tmp_path_factory.mktemp('navdds') / 'nav', tasks,
                                   p_demonstrator=1.0, p_learner=1.0, rate_hz=20.0), tasks


def test_player_plays_a_navigation_bag_into_the_task(ros_node, nav_bag):  # noqa: F811
    from rclpy.serialization import deserialize_message

    import msg_adapters as ma
    from aioc_ros.nodes.player import message_class
    from aioc_ros.tasks.navigation import NavigationTask
    bag, tasks = nav_bag
    node, executor = ros_node
    recorded = list(iter_raw(bag))
    topics = {m.topic: m.msgtype for m in recorded}
    received = {t: subscribe_raw(node, t, ty) for t, ty in topics.items()}
    proc = start_player(bag, '--wait-for-subscribers', '--delay', 1.0, '--rate', 4.0,
                        domain_id=DOMAIN_ID)
    rc, _out, err = spin_until_exit(executor, proc, timeout_s=30)
    assert rc == 0, err
    for topic, msgtype in topics.items():
        assert len(received[topic]) == sum(m.topic == topic for m in recorded), topic
    # What a subscriber got, through the adapters, is the recorded tasks.
    task = NavigationTask({'size': 4})
    decode = {t: [deserialize_message(b, message_class(topics[t])) for b in received[t]]
              for t in topics}
    poses = iter(decode['/demonstrator/pose'])
    T = gw.grid_horizon(4)
    for k, t in enumerate(tasks):
        terrain = ma.terrain_from_msg(decode['/navigation/terrain'][k])
        s = task.update_setting(None, 'terrain', terrain)
        grid = ma.map_from_occupancy_grid(decode['/learner/map'][k])
        s = task.update_setting(s, 'map', (grid.grid, grid.resolution, grid.origin))
        goal = ma.pose_from_msg(decode['/navigation/goal'][k], 'map')
        s = task.update_setting(s, 'goal', (goal.x, goal.y))
        assert s.target == t.target and np.array_equal(s.obstacles, t.obstacles)
        cells = [task.state(s, ma.pose_from_msg(next(poses))[1:3]) for _ in range(T)]
        np.testing.assert_array_equal(cells, t.states)
    assert [m.data for m in decode['/demonstration/marker']] == \
        ['begin task_000', 'end task_000', 'begin task_001', 'end task_001']


def test_player_latches_the_topics_the_bag_recorded_latched(ros_node, nav_bag):  # noqa: F811
    """Terrain and map were recorded with TRANSIENT_LOCAL offered QoS: the player offers that
    (as ros2 bag play does), so a late joiner gets the current map; the rest stay volatile."""
    import signal

    from rclpy.qos import DurabilityPolicy

    from aioc_ros.data.bags import bag_info
    bag, _tasks = nav_bag
    recorded = {t.topic: t.durability for t in bag_info(bag).topics}
    assert recorded == {'/navigation/terrain': 'transient_local',
                        '/learner/map': 'transient_local', '/navigation/goal': 'volatile',
                        '/demonstrator/pose': 'volatile', '/demonstration/marker': 'volatile'}
    node, executor = ros_node
    proc = start_player(bag, '--start-paused', domain_id=DOMAIN_ID)   # publishers, no play

    def offered():
        infos = {t: node.get_publishers_info_by_topic(t) for t in recorded}
        return {t: i[0].qos_profile.durability for t, i in infos.items() if i} \
            if all(infos.values()) else None
    try:
        deadline = time.monotonic() + 30
        while offered() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        got = offered()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    want = {t: DurabilityPolicy.TRANSIENT_LOCAL if d == 'transient_local'
            else DurabilityPolicy.VOLATILE for t, d in recorded.items()}
    assert got == want
    assert proc.returncode == 0
