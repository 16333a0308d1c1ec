"""msg_adapters for navigation: poses, maps, terrain, paths and occupancy markers, both ways,
with reason-coded refusals, without spinning; and messages -> task -> plan -> messages."""
import math

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros extra, installed by test.sh: missing, it fails, not skips)

import msg_adapters as ma  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402


def _reason(fn, *args, **kw):
    with pytest.raises(ma.AdapterError) as e:
        fn(*args, **kw)
    return e.value.reason


@pytest.mark.parametrize('yaw', [0.0, 1.0, -2.5, math.pi - 1e-9])
def test_pose_round_trip(yaw):
    msg = ma.pose_to_msg(1.5, -2.25, yaw, 12.75, 'map')
    p = ma.pose_from_msg(msg, frame_id='map')
    assert (p.stamp, p.x, p.y) == (12.75, 1.5, -2.25)
    assert abs(math.remainder(p.yaw - yaw, 2 * math.pi)) < 1e-9


def test_bad_poses_are_refused_by_reason():
    msg = ma.pose_to_msg(1.0, 2.0, 0.3, 1.0)
    msg.pose.position.x = float('nan')
    assert _reason(ma.pose_from_msg, msg) == 'non_finite'
    msg = ma.pose_to_msg(1.0, 2.0, 0.3, 1.0)
    msg.pose.orientation.w = float('inf')
    assert _reason(ma.pose_from_msg, msg) == 'non_finite'
    zero = PoseStamped()
    zero.pose.orientation.w = 0.0
    assert _reason(ma.pose_from_msg, zero) == 'bad_quaternion'
    assert _reason(ma.pose_from_msg, ma.pose_to_msg(0, 0, 0, 0, 'odom'), 'map') == 'wrong_frame'
    # A denormalised quaternion (rounding on the way) still gives its yaw.
    msg = ma.pose_to_msg(0, 0, 0.8, 0)
    msg.pose.orientation.z *= 3.0
    msg.pose.orientation.w *= 3.0
    assert abs(ma.pose_from_msg(msg).yaw - 0.8) < 1e-12


def test_occupancy_grid_round_trip_keeps_rows_and_columns():
    grid = np.zeros((3, 4), np.int8)       # 3 rows (y), 4 columns (x)
    grid[2, 1], grid[0, 3] = 100, -1
    msg = ma.occupancy_grid_from_map(grid, 0.5, (-1.0, 2.0, 0.3), stamp=4.0)
    assert (msg.info.width, msg.info.height) == (4, 3)
    assert msg.data[2 * 4 + 1] == 100 and msg.data[3] == -1
    m = ma.map_from_occupancy_grid(msg)
    np.testing.assert_array_equal(m.grid, grid)
    assert m.resolution == 0.5 and m.stamp == 4.0 and m.frame_id == 'map'
    np.testing.assert_allclose(m.origin, (-1.0, 2.0, 0.3))


def test_bad_maps_are_refused_by_reason():
    good = ma.occupancy_grid_from_map(np.zeros((3, 3), np.int8), 1.0)
    msg = ma.occupancy_grid_from_map(np.zeros((3, 3), np.int8), 1.0)
    msg.info.width = 4
    assert _reason(ma.map_from_occupancy_grid, msg) == 'wrong_size'
    assert _reason(ma.map_from_occupancy_grid, OccupancyGrid()) == 'wrong_size'
    for value, reason in ((float('nan'), 'non_finite'), (float('inf'), 'non_finite'),
                          (0.0, 'bad_resolution'), (-0.5, 'bad_resolution')):
        msg = ma.occupancy_grid_from_map(np.zeros((3, 3), np.int8), 1.0)
        msg.info.resolution = value
        assert _reason(ma.map_from_occupancy_grid, msg) == reason
    msg = ma.occupancy_grid_from_map(np.zeros((3, 3), np.int8), 1.0, (float('nan'), 0.0))
    assert _reason(ma.map_from_occupancy_grid, msg) == 'non_finite'
    msg = ma.occupancy_grid_from_map(np.zeros((3, 3), np.int8), 1.0)
    msg.info.origin.orientation.x, msg.info.origin.orientation.w = 1.0, 0.0   # upside down
    assert _reason(ma.map_from_occupancy_grid, msg) == 'bad_quaternion'
    msg = ma.occupancy_grid_from_map(np.zeros((3, 3), np.int8), 1.0)
    msg.data[4] = 101
    assert _reason(ma.map_from_occupancy_grid, msg) == 'bad_value'
    msg.data[4] = -2
    assert _reason(ma.map_from_occupancy_grid, msg) == 'bad_value'
    assert ma.map_from_occupancy_grid(good).grid.shape == (3, 3)


def test_terrain_round_trip_and_refusals():
    terrain = np.arange(2 * 3 * 4, dtype=float).reshape(2, 3, 4)
    msg = ma.terrain_to_msg(terrain)
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == \
        [('feature', 2, 24), ('row', 3, 12), ('column', 4, 4)]
    np.testing.assert_array_equal(ma.terrain_from_msg(msg), terrain)
    assert _reason(ma.terrain_from_msg, msg, n_features=7) == 'wrong_size'
    assert _reason(ma.terrain_from_msg, msg, size=4) == 'wrong_size'
    transposed = ma.multiarray_from_array(terrain, ['row', 'column', 'feature'])
    assert _reason(ma.terrain_from_msg, transposed) == 'bad_layout'
    assert _reason(ma.terrain_from_msg, Float64MultiArray()) == 'bad_layout'
    short = ma.terrain_to_msg(terrain)
    short.data = short.data[:-1]
    assert _reason(ma.terrain_from_msg, short) == 'wrong_size'
    bad_stride = ma.terrain_to_msg(terrain)
    bad_stride.layout.dim[1] = MultiArrayDimension(label='row', size=3, stride=4)
    assert _reason(ma.terrain_from_msg, bad_stride) == 'bad_layout'
    nan = ma.terrain_to_msg(np.where(terrain == 5, np.nan, terrain))
    assert _reason(ma.terrain_from_msg, nan) == 'non_finite'


def test_path_from_poses_round_trip():
    xy = np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5]])
    yaw = np.array([0.0, math.pi / 2, math.pi / 2])
    msg = ma.path_from_poses(10.0, xy, yaw, dt=0.25)
    assert msg.header.frame_id == 'map' and len(msg.poses) == 3
    rows = ma.poses_from_path(msg)
    np.testing.assert_allclose(rows[:, 0], [10.0, 10.25, 10.5])
    np.testing.assert_allclose(rows[:, 1:3], xy)
    np.testing.assert_allclose(rows[:, 3], yaw, atol=1e-12)
    with pytest.raises(ValueError):
        ma.path_from_poses(0.0, xy[:, :1])


def test_occupancy_markers_show_every_likely_cell_with_its_probability():
    occ = np.array([[1.0, 0.0, 0.0], [0.3, 0.7, 0.005]])
    centres = np.array([[0.5, 0.5], [1.5, 0.5], [2.5, 0.5]])
    arr = ma.occupancy_markers(occ, centres, 1.0, stamp=3.0, dt=0.5)
    assert arr.markers[0].action == Marker.DELETEALL
    m0, m1 = arr.markers[1:]
    assert (m0.id, m1.id) == (0, 1) and m0.type == Marker.CUBE_LIST
    assert [(p.x, p.y) for p in m0.points] == [(0.5, 0.5)]
    assert [(p.x, p.y) for p in m1.points] == [(0.5, 0.5), (1.5, 0.5)]   # 0.005 left out
    np.testing.assert_allclose([c.a for c in m1.colors], [0.3, 0.7])
    assert ma.stamp_to_seconds(m1.header.stamp) == 3.5
    with pytest.raises(ValueError):
        ma.occupancy_markers(occ, centres[:2], 1.0, 0.0)


def test_messages_through_the_navigation_task_and_back():
    """What the node will do: adapt each input, update the setting, plan, adapt the output."""
    from aioc_ros.core import solve_game
    from aioc_ros.tasks import gridworld as gw
    from aioc_ros.tasks import navigation as nav
    from aioc_ros.tasks.base import TaskInputError
    rng = np.random.default_rng(5)
    t = gw.make_task(rng, rng.uniform(0, 1, 7), size=5, p_demonstrator=1.0, p_learner=1.0,
                     n_obstacles=4)
    task = nav.NavigationTask({'size': 5})
    origin = (-2.5, -2.5, 0.0)
    map_msg = ma.occupancy_grid_from_map(nav.occupancy_from_obstacles(t.obstacles, 5), 0.5,
                                         origin)
    terrain_msg = ma.terrain_to_msg(nav.terrain_from_cell_features(t.cell_features, 5))
    g = nav.map_geometry(5, 0.5, origin)
    goal_xy = nav.cell_to_world(g, [t.target])[0]
    goal_msg = ma.pose_to_msg(goal_xy[0], goal_xy[1], 0.0, 1.0)
    s = task.update_setting(None, 'map', ma.map_from_occupancy_grid(map_msg)[:3])
    s = task.update_setting(s, 'terrain', ma.terrain_from_msg(terrain_msg))
    goal = ma.pose_from_msg(goal_msg)
    s = task.update_setting(s, 'goal', (goal.x, goal.y))
    assert s.target == t.target
    start_xy = nav.cell_to_world(g, [t.start])[0]
    pose = ma.pose_from_msg(ma.pose_to_msg(start_xy[0], start_xy[1], 0.0, 2.0))
    state = task.state(s, (pose.x, pose.y))
    assert state == t.start
    res = solve_game(*task.game(s, state), np.append(np.full(7, 0.5), 1.0))
    out = task.plan_output(res.learner_policy, res.learner_marginals, state, s)
    path = ma.path_from_poses(2.0, out.positions, out.extras['yaw'], dt=0.5)
    rows = ma.poses_from_path(path)
    np.testing.assert_array_equal(nav.world_to_cell(g, rows[:, 1], rows[:, 2]), out.states)
    markers = ma.occupancy_markers(out.marginals, nav.cell_to_world(g, np.arange(25)),
                                   g.resolution, 2.0, dt=0.5)
    assert len(markers.markers) == 1 + out.marginals.shape[0]
    # An off-map goal pose converts fine but the task refuses it.
    far = ma.pose_from_msg(ma.pose_to_msg(10.0, 0.0, 0.0, 1.0))
    with pytest.raises(TaskInputError) as e:
        task.update_setting(s, 'goal', (far.x, far.y))
    assert e.value.reason == 'goal_off_map'
