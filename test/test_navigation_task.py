"""The navigation task (aioc_ros.tasks.navigation): conversions, refusals, and agreement with
the grid experiment's tasks it is built on."""
import math

import numpy as np
import pytest

from aioc_ros.core import Demonstration, solve_game
from aioc_ros.tasks import gridworld as gw
from aioc_ros.tasks import navigation as nav
from aioc_ros.tasks.base import DemonstrationSequence, TaskInputError


@pytest.fixture(scope='module')
def grid_task():
    rng = np.random.default_rng(7)
    return gw.make_task(rng, rng.uniform(0, 1, 7), size=6, p_demonstrator=1.0, p_learner=1.0,
                        n_obstacles=8)


def _reason(fn, *args, **kw):
    with pytest.raises(TaskInputError) as e:
        fn(*args, **kw)
    return e.value.reason


def _setting(task, t, geometry=None):
    g = geometry or task.empty_setting().geometry
    s = task.update_setting(None, 'terrain', nav.terrain_from_cell_features(t.cell_features,
                                                                            t.size))
    s = task.update_setting(s, 'map', (nav.occupancy_from_obstacles(t.obstacles, t.size),
                                       g.resolution, (g.origin_x, g.origin_y, g.origin_yaw)))
    return task.update_setting(s, 'goal', nav.cell_to_world(s.geometry, [t.target])[0])


@pytest.mark.parametrize('origin', [(0.0, 0.0, 0.0), (-2.5, 1.25, 0.0), (3.0, -1.0, 0.7)])
def test_world_and_cells_round_trip(origin):
    g = nav.map_geometry(5, 0.4, origin)
    cells = np.arange(25)
    xy = nav.cell_to_world(g, cells)
    np.testing.assert_array_equal(nav.world_to_cell(g, xy[:, 0], xy[:, 1]), cells)
    # Any point inside a cell (not only its centre) maps to it.
    c, s = math.cos(g.origin_yaw), math.sin(g.origin_yaw)
    u, v = 0.4 * np.array([2.01, 2.99]), 0.4 * np.array([3.99, 3.01])   # cell x = 2, y = 3
    px, py = g.origin_x + c * u - s * v, g.origin_y + s * u + c * v
    np.testing.assert_array_equal(nav.world_to_cell(g, px, py), [17, 17])


def test_cell_layout_is_the_occupancy_grid_row_major_order():
    g = nav.map_geometry(4, 1.0, (10.0, 20.0))
    # Cell (x=3, y=1): row 1, column 3 of the map, index y N + x = 7, centre (13.5, 21.5).
    np.testing.assert_allclose(nav.cell_to_world(g, [7]), [[13.5, 21.5]])
    grid = np.zeros((4, 4), np.int8)
    grid[1, 3] = 100
    assert np.flatnonzero(nav.obstacles_from_occupancy(grid, 4)).tolist() == [7]


def test_bad_geometry_and_poses_are_refused_by_reason():
    assert _reason(nav.map_geometry, 5, 0.0) == 'bad_resolution'
    assert _reason(nav.map_geometry, 5, -1.0) == 'bad_resolution'
    assert _reason(nav.map_geometry, 5, float('nan')) == 'non_finite'
    assert _reason(nav.map_geometry, 5, 1.0, (float('nan'), 0.0)) == 'non_finite'
    assert _reason(nav.map_geometry, 5, 1.0, (0.0, float('inf'), 0.0)) == 'non_finite'
    task = nav.NavigationTask({'size': 5})
    s = task.empty_setting()
    assert _reason(task.frame, 0.0, [5.0, 1.0], None, s) == 'pose_off_map'     # x = 5 m: off
    assert _reason(task.frame, 0.0, [-0.01, 1.0], None, s) == 'pose_off_map'
    assert _reason(task.frame, 0.0, [float('nan'), 1.0], None, s) == 'non_finite'
    assert _reason(task.frame, float('inf'), [1.0, 1.0], None, s) == 'non_finite'
    assert _reason(task.state, s, [1.0]) == 'wrong_size'
    assert task.frame(0.0, [4.99, 0.0, 3.0], None, s).observation.tolist() == [4.99, 0.0]


def test_bad_maps_terrain_and_goals_are_refused_by_reason(grid_task):
    t = grid_task
    task = nav.NavigationTask({'size': t.size})
    good = _setting(task, t)
    occ = nav.occupancy_from_obstacles(t.obstacles, t.size)
    assert _reason(task.update_setting, good, 'map', (np.zeros((5, 6), np.int8), 1.0,
                                                      (0, 0, 0))) == 'wrong_size'
    assert _reason(task.update_setting, good, 'map', (occ, 1.0, (np.nan, 0, 0))) == 'non_finite'
    assert _reason(task.update_setting, good, 'map', (occ, 0.0, (0, 0, 0))) == 'bad_resolution'
    bad = occ.astype(np.int16)
    bad[0, 0] = 101
    assert _reason(task.update_setting, good, 'map', (bad, 1.0, (0, 0, 0))) == 'bad_value'
    blocked_goal = occ.copy()
    blocked_goal.ravel()[t.target] = 100
    # A map that blocks the goal is newer than it: the goal is dropped, not the map.
    dropped = task.update_setting(good, 'map', (blocked_goal, 1.0, (0, 0, 0)))
    assert dropped.target is None and dropped.obstacles[t.target]
    moved = task.update_setting(good, 'map', (occ, 1.0, (0.5, 0, 0)))
    assert moved.target is None
    assert task.update_setting(good, 'map', (occ, 1.0, (0, 0, 0))).target == t.target
    terrain = nav.terrain_from_cell_features(t.cell_features, t.size)
    assert _reason(task.update_setting, good, 'terrain', terrain[:, :-1]) == 'wrong_size'
    assert _reason(task.update_setting, good, 'terrain', terrain[:6]) == 'wrong_size'
    nan_terrain = terrain.copy()
    nan_terrain[2, 1, 1] = np.nan
    assert _reason(task.update_setting, good, 'terrain', nan_terrain) == 'non_finite'
    assert _reason(task.update_setting, good, 'goal', (t.size + 0.5, 0.5)) == 'goal_off_map'
    obstacle = int(np.flatnonzero(t.obstacles)[0])
    xy = nav.cell_to_world(good.geometry, [obstacle])[0]
    assert _reason(task.update_setting, good, 'goal', xy) == 'goal_in_obstacle'
    assert _reason(task.update_setting, good, 'goal', (np.inf, 0.0)) == 'non_finite'
    assert _reason(task.update_setting, good, 'speed', 1.0) == 'unknown_input'
    # A refused input leaves the setting as it was (it is immutable).
    assert good.target == t.target and np.array_equal(good.obstacles, t.obstacles)
    assert _reason(task.game, task.empty_setting(), 0) == 'no_terrain'
    no_goal = task.update_setting(None, 'terrain', terrain)
    assert _reason(task.game, no_goal, 0) == 'no_goal'


def test_unknown_cells_and_threshold():
    grid = np.array([[0, -1], [64, 65]], np.int8)
    assert nav.obstacles_from_occupancy(grid, 2).tolist() == [False, False, False, True]
    assert nav.obstacles_from_occupancy(grid, 2, unknown_is_obstacle=True).tolist() == \
        [False, True, False, True]
    assert nav.obstacles_from_occupancy(grid, 2, threshold=50).tolist() == \
        [False, False, True, True]


def test_setting_from_inputs_is_the_grid_task(grid_task):
    t = grid_task
    task = nav.NavigationTask({'size': t.size})
    s = _setting(task, t)
    assert s.ready and s.target == t.target
    np.testing.assert_array_equal(s.obstacles, t.obstacles)
    np.testing.assert_array_equal(s.cell_features, t.cell_features)
    np.testing.assert_array_equal(task.features(s).phi, t.features.phi)
    np.testing.assert_array_equal(task.loss().matrix, t.loss.matrix)


@pytest.mark.parametrize('origin', [(0.0, 0.0, 0.0), (-3.0, 2.0, 0.4)])
def test_demonstration_is_the_grid_experiments(grid_task, origin):
    t = grid_task
    task = nav.NavigationTask({'size': t.size})
    g = nav.map_geometry(t.size, 0.25, origin)
    s = _setting(task, t, g)
    xy = nav.cell_to_world(s.geometry, t.states)
    frames = [task.frame(0.1 * k, p, None, s) for k, p in enumerate(xy)]
    seq = DemonstrationSequence.from_frames(frames, s, 'task_000')
    np.testing.assert_array_equal(task.states(seq), t.states)
    ours = task.demonstration(seq)
    ref = Demonstration.from_states(t.demonstrator, t.learner, t.loss, t.features, t.states)
    np.testing.assert_allclose(ours.feature_counts, ref.feature_counts)
    np.testing.assert_array_equal(ours.learner.mask, t.learner.mask)
    np.testing.assert_array_equal(ours.demonstrator.mask, t.demonstrator.mask)
    np.testing.assert_array_equal(ours.learner.initial, t.learner.initial)
    np.testing.assert_array_equal(nav.actions_from_states(t.size, t.states), t.actions)


def test_grid_task_rebuilt_from_its_parts_equals_the_drawn_one(grid_task):
    t = grid_task
    r = nav.grid_task(t.size, t.start, t.target, t.cost, t.cell_features, t.obstacles, t.states,
                      t.actions, p_demonstrator=1.0, p_learner=1.0)
    np.testing.assert_array_equal(r.demonstrator_policy, t.demonstrator_policy)
    np.testing.assert_allclose(r.demonstrator_marginals, t.demonstrator_marginals)
    np.testing.assert_array_equal(r.learner.mask, t.learner.mask)


def test_plan_is_a_feasible_path_around_the_learners_obstacles(grid_task):
    t = grid_task
    task = nav.NavigationTask({'size': t.size})
    s = _setting(task, t)
    # Weights that reward the demonstrator's true cost direction: features 0..6 times theta.
    w = np.append(np.linspace(0.2, 1.0, 7), 1.0)
    game = task.game(s, t.start)
    assert game.learner.horizon == gw.grid_horizon(t.size)
    res = solve_game(*game, w, tol=1e-6)
    out = task.plan_output(res.learner_policy, res.learner_marginals, t.start, s)
    cells = out.states
    assert cells[0] == t.start and not t.obstacles[cells].any()
    xy = gw.grid_coordinates(t.size)[cells]
    assert np.all(np.abs(np.diff(xy, axis=0)).sum(axis=1) <= 1)       # one cell per step
    np.testing.assert_allclose(out.positions, nav.cell_to_world(s.geometry, cells))
    np.testing.assert_allclose(out.marginals.sum(axis=1), 1.0)
    assert out.marginals[:, t.obstacles].max() == 0.0                 # never inside one
    np.testing.assert_allclose(out.expected_positions[0], out.positions[0])
    np.testing.assert_allclose(out.next_waypoint, out.positions[1])
    assert out.extras['yaw'].shape == cells.shape


def test_headings_point_along_the_path():
    g = nav.map_geometry(3, 1.0)
    # east, north, stay, west
    yaw = nav.headings(g, [0, 1, 4, 4, 3])
    np.testing.assert_allclose(yaw, [0.0, math.pi / 2, math.pi / 2, math.pi, math.pi])


def test_setting_persists_as_plain_arrays(grid_task):
    t = grid_task
    task = nav.NavigationTask({'size': t.size})
    s = _setting(task, t, nav.map_geometry(t.size, 0.5, (1.0, -2.0, 0.3)))
    arrays = task.setting_arrays(s)
    assert all(isinstance(v, np.ndarray) for v in arrays.values())
    back = task.setting_from_arrays(arrays)
    assert back.geometry == s.geometry and back.target == s.target
    np.testing.assert_array_equal(back.obstacles, s.obstacles)
    np.testing.assert_array_equal(back.cell_features, s.cell_features)
    assert task.setting_from_arrays(task.setting_arrays(None)) is None
    partial = task.setting_arrays(task.empty_setting())
    assert set(partial) == {'geometry', 'obstacles'}
    assert not task.setting_from_arrays(partial).ready
    bad = dict(arrays, target=np.asarray(int(np.flatnonzero(t.obstacles)[0])))
    assert _reason(task.setting_from_arrays, bad) == 'goal_in_obstacle'
    assert _reason(task.setting_from_arrays, dict(arrays, geometry=np.array([0.0, 0, 0, 0]))) \
        == 'bad_resolution'
