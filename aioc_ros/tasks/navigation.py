"""Navigation through ROS: the Figure 4 grid tasks behind the task protocol.

A demonstrator walks on an N x N grid map towards a goal; the cost of a cell depends on its
terrain features (the grid experiment's 7 cell features). The learner robot has its own slip
(``p_learner``) and obstacles the demonstrator did not have (its ``nav_msgs/OccupancyGrid``).
The decision processes, features, loss and obstacles are those of
:mod:`aioc_ros.tasks.gridworld`, reused as they are; this module adds the world <-> grid
conversions and the protocol's shape.

Geometry (as ``nav_msgs/OccupancyGrid``): cell (x, y) -- column x, row y -- covers
``[ox + x r, ox + (x + 1) r) x [oy + y r, oy + (y + 1) r)`` in the map frame, r the resolution
in m/cell and (ox, oy, yaw) the map origin (the pose of cell (0, 0)'s outer corner); the grid
state is ``s = y N + x`` (gridworld's indexing), which is also the row-major index of the
OccupancyGrid's ``data``. Before a map arrives the geometry comes from the parameters
``resolution``, ``origin_x``, ``origin_y``.

Inputs (already converted by msg_adapters):

* setting ``terrain``: (7, N, N) array, dims feature x row x column -> the cell features;
* setting ``map``: ``(grid (N, N) int 0..100 or -1, resolution, (ox, oy, yaw))`` -> the learner's
  obstacles (``>= occupied_threshold``; unknown cells are free unless ``unknown_is_obstacle``);
* setting ``goal``: ``(x, y)`` metres -> the target cell (a goal inside an obstacle of the
  current map is refused; a new map that blocks the goal, or moves the grid, drops it, so a
  task's goal is sent after its map);
* frames: the demonstrator's ``(x, y)`` in metres; the learner's own pose via :meth:`state`.

Refused input raises :class:`TaskInputError` (a ValueError) with one of the reasons
``wrong_size``, ``non_finite``, ``bad_resolution``, ``bad_value``, ``pose_off_map``,
``goal_off_map``, ``goal_in_obstacle``, ``no_terrain``, ``no_goal``, ``unknown_input``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from ..core import DecisionProcess, Demonstration, Features, StateLoss
from . import gridworld as gw
from .base import (LP_BOUND, DemonstrationFrame, DemonstrationSequence, Game, NoHorizonContext,
                   PlanOutput, TaskInputError, mode_rollout, resolve_parameters)

NAVIGATION_DEFAULTS = dict(
    size=9,                      # N: the map is N x N cells
    p_demonstrator=1.0,          # matching probability p_m of the demonstrator's moves
    p_learner=1.0,               # the learner robot's own p_m (its slip is 1 - p_m)
    horizon=0,                   # time steps of a demonstration / plan; 0: 2 (N - 1) + 1
    resolution=1.0,              # m per cell before a map arrives
    origin_x=0.0,
    origin_y=0.0,
    occupied_threshold=65,       # occupancy >= this is an obstacle (nav2's occupied_thresh)
    unknown_is_obstacle=False,   # -1 cells: free (the map only adds the learner's obstacles)
)
# Headings of gridworld's actions north, south, east, west (map frame, REP 103).
ACTION_YAW = np.array([math.pi / 2, -math.pi / 2, 0.0, math.pi])


# -- geometry --------------------------------------------------------------------------------

@dataclass(frozen=True)
class MapGeometry:
    """Where the N x N grid lies in the map frame (see the module docstring)."""

    size: int
    resolution: float
    origin_x: float = 0.0
    origin_y: float = 0.0
    origin_yaw: float = 0.0


def map_geometry(size: int, resolution: float, origin: Sequence[float] = (0.0, 0.0, 0.0)
                 ) -> MapGeometry:
    """A validated geometry; ``origin`` is (x, y) or (x, y, yaw)."""
    o = np.asarray(origin, dtype=float).ravel()
    if o.size == 2:
        o = np.append(o, 0.0)
    if o.size != 3:
        raise TaskInputError('wrong_size', f'origin: expected (x, y[, yaw]), got {o}')
    if not (np.all(np.isfinite(o)) and math.isfinite(resolution)):
        raise TaskInputError('non_finite', f'map origin {o.tolist()}, resolution {resolution}')
    if not resolution > 0:
        raise TaskInputError('bad_resolution', f'resolution must be > 0 m/cell, got {resolution}')
    return MapGeometry(int(size), float(resolution), float(o[0]), float(o[1]), float(o[2]))


def world_to_cell(geometry: MapGeometry, x, y, *, reason: str = 'pose_off_map') -> np.ndarray:
    """Cell index (``y N + x``) of map-frame points (elementwise); off the map: ``reason``."""
    px, py = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(py))):
        raise TaskInputError('non_finite', f'pose ({px}, {py}) is not finite')
    c, s = math.cos(geometry.origin_yaw), math.sin(geometry.origin_yaw)
    dx, dy = px - geometry.origin_x, py - geometry.origin_y
    col = np.floor((c * dx + s * dy) / geometry.resolution).astype(np.intp)
    row = np.floor((-s * dx + c * dy) / geometry.resolution).astype(np.intp)
    N = geometry.size
    if np.any((col < 0) | (col >= N) | (row < 0) | (row >= N)):
        raise TaskInputError(reason, f'({px}, {py}) m lies outside the {N} x {N} map')
    return row * N + col


def cell_to_world(geometry: MapGeometry, cells) -> np.ndarray:
    """(n, 2) map-frame centres of cell indices."""
    xy = gw.grid_coordinates(geometry.size)[np.asarray(cells, dtype=np.intp).ravel()] + 0.5
    u, v = xy[:, 0] * geometry.resolution, xy[:, 1] * geometry.resolution
    c, s = math.cos(geometry.origin_yaw), math.sin(geometry.origin_yaw)
    return np.stack([geometry.origin_x + c * u - s * v, geometry.origin_y + s * u + c * v], 1)


def headings(geometry: MapGeometry, cells) -> np.ndarray:
    """(n,) yaw of each pose of a cell path: towards the next cell; when it stays (or at the
    end), the previous heading (0 for a path that never moves)."""
    xy = cell_to_world(geometry, cells)
    d = np.diff(xy, axis=0)
    moved = np.hypot(d[:, 0], d[:, 1]) > 0
    yaw = np.zeros(xy.shape[0])
    last = 0.0
    for k in range(xy.shape[0] - 1):
        if moved[k]:
            last = math.atan2(d[k, 1], d[k, 0])
        yaw[k] = last
    yaw[-1] = last
    return yaw


def actions_from_states(size: int, states) -> np.ndarray:
    """(T-1,) gridworld actions of a state path as a pose stream shows them: the direction of
    each move, and action 0 where it stayed (every action stays at the absorbing target, and
    ties go to the lowest action). With slip (p_m < 1) this is the realised, not the intended,
    direction: all that a pose stream can tell."""
    xy = gw.grid_coordinates(size)[np.asarray(states, dtype=np.intp)]
    d = np.diff(xy, axis=0)
    actions = np.zeros(d.shape[0], dtype=np.intp)
    for a, (dx, dy) in enumerate(zip(gw._DX, gw._DY)):
        actions[(d[:, 0] == dx) & (d[:, 1] == dy)] = a
    if np.any(np.abs(d).sum(axis=1) > 1):
        raise TaskInputError('bad_path', 'a path moves more than one cell in a step')
    return actions


# -- grids and terrain -----------------------------------------------------------------------

def obstacles_from_occupancy(grid: np.ndarray, size: int, threshold: int = 65,
                             unknown_is_obstacle: bool = False) -> np.ndarray:
    """(S,) bool learner obstacles of an (N, N) occupancy grid (rows y, columns x)."""
    g = np.asarray(grid)
    if g.shape != (size, size):
        raise TaskInputError('wrong_size', f'map: expected {size} x {size} cells, got '
                             f'{g.shape[1] if g.ndim == 2 else "?"} x {g.shape[0]}')
    if np.any((g < -1) | (g > 100)):
        raise TaskInputError('bad_value', 'occupancy values lie in 0..100, or -1 for unknown')
    blocked = g >= threshold
    if unknown_is_obstacle:
        blocked |= g < 0
    return blocked.ravel()


def occupancy_from_obstacles(obstacles: np.ndarray, size: int) -> np.ndarray:
    """(N, N) int8 occupancy grid of an obstacle mask: 100 blocked, 0 free."""
    return np.where(np.asarray(obstacles, bool).reshape(size, size), 100, 0).astype(np.int8)


def cell_features_from_terrain(terrain: np.ndarray, size: int) -> np.ndarray:
    """(S, 7) cell features of a terrain array (7, N, N), dims feature x row x column."""
    a = np.asarray(terrain, dtype=float)
    if a.shape != (gw.N_COST_FEATURES, size, size):
        raise TaskInputError('wrong_size', f'terrain: expected ({gw.N_COST_FEATURES}, {size}, '
                             f'{size}) (feature x row x column), got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise TaskInputError('non_finite', 'terrain contains NaN or inf')
    return a.reshape(gw.N_COST_FEATURES, size * size).T.copy()


def terrain_from_cell_features(cell_features: np.ndarray, size: int) -> np.ndarray:
    """The inverse: (7, N, N) terrain of (S, 7) cell features."""
    phi = np.asarray(cell_features, dtype=float)
    return np.ascontiguousarray(phi.T.reshape(phi.shape[1], size, size))


# -- the setting and the task ----------------------------------------------------------------

@dataclass(frozen=True)
class NavigationSetting:
    """One task instance as the latched inputs define it."""

    geometry: MapGeometry
    obstacles: np.ndarray                       # (S,) bool, the learner's only
    cell_features: Optional[np.ndarray] = None  # (S, 7)
    target: Optional[int] = None

    @property
    def ready(self) -> bool:
        """Terrain and goal are known: demonstrations and plans can be built."""
        return self.cell_features is not None and self.target is not None

    def require(self) -> None:
        if self.cell_features is None:
            raise TaskInputError('no_terrain', 'no terrain received yet')
        if self.target is None:
            raise TaskInputError('no_goal', 'no goal received yet')


class NavigationTask(NoHorizonContext):
    """Grid navigation with learner-only obstacles and slip; ``NavigationTask(parameters)``.

    Validation chooses the box bound only; its game takes no context over the horizon, and
    its state is the latest reported pose (:class:`~aioc_ros.tasks.base.NoHorizonContext`)."""

    name = 'navigation'
    feature_names = tuple(gw.FEATURE_NAMES)
    setting_inputs = ('terrain', 'map', 'goal')
    validated_settings = (LP_BOUND,)

    def __init__(self, parameters: Optional[Mapping[str, Any]] = None):
        p = resolve_parameters(self.name, NAVIGATION_DEFAULTS, parameters)
        N = p['size']
        if int(N) != N or N < 2:
            raise ValueError(f'navigation task: size must be an integer >= 2, got {N!r}')
        for k in ('p_demonstrator', 'p_learner'):
            if not 0.0 < float(p[k]) <= 1.0:
                raise ValueError(f'navigation task: {k} must be in (0, 1], got {p[k]!r}')
        if int(p['horizon']) < 0 or int(p['horizon']) == 1:
            raise ValueError('navigation task: horizon 0 (automatic) or >= 2')
        if not 0 <= int(p['occupied_threshold']) <= 100:
            raise ValueError('navigation task: occupied_threshold in 0..100')
        self.parameters = p
        self.size = int(N)
        self.horizon = int(p['horizon']) or gw.grid_horizon(self.size)
        self._loss = gw.grid_loss(self.size)
        # The parameter geometry is checked here, so that a bad one fails at configuration.
        self._geometry = map_geometry(self.size, float(p['resolution']),
                                      (float(p['origin_x']), float(p['origin_y'])))

    def empty_setting(self) -> NavigationSetting:
        """No terrain, no goal, no obstacles, the parameters' geometry."""
        return NavigationSetting(self._geometry, np.zeros(self.size ** 2, dtype=bool))

    # processes, features, loss
    def demonstrator_process(self, setting: NavigationSetting, initial: Any,
                             horizon: int) -> DecisionProcess:
        setting.require()
        return gw.grid_process(self.size, float(self.parameters['p_demonstrator']), initial,
                               setting.target, None, horizon)

    def learner_process(self, setting: NavigationSetting, initial: Any,
                        horizon: int) -> DecisionProcess:
        setting.require()
        blocked = setting.obstacles if setting.obstacles.any() else None
        return gw.grid_process(self.size, float(self.parameters['p_learner']), initial,
                               setting.target, blocked, horizon)

    def features(self, setting: NavigationSetting, context: Optional[np.ndarray] = None,
                 horizon: int = 0) -> Features:
        """Stationary: gridworld's 8 learning features (the context is not used)."""
        setting.require()
        return gw.grid_features(setting.cell_features, setting.target)

    def loss(self) -> StateLoss:
        return self._loss

    # inputs
    def update_setting(self, setting: Optional[NavigationSetting], name: str,
                       value: Any) -> NavigationSetting:
        s = self.empty_setting() if setting is None else setting
        if name == 'terrain':
            return replace(s, cell_features=cell_features_from_terrain(value, self.size))
        if name == 'map':
            grid, resolution, origin = value
            geometry = map_geometry(self.size, float(resolution), origin)
            obstacles = obstacles_from_occupancy(grid, self.size,
                                                 int(self.parameters['occupied_threshold']),
                                                 bool(self.parameters['unknown_is_obstacle']))
            # A new map is newer news than the goal: a goal it blocks (or that the new
            # geometry moves) is dropped and must be sent again, as a new task's goal is.
            target = s.target if s.target is not None and not obstacles[s.target] \
                and geometry == s.geometry else None
            return replace(s, geometry=geometry, obstacles=obstacles, target=target)
        if name == 'goal':
            xy = np.asarray(value, dtype=float).ravel()
            if xy.size != 2:
                raise TaskInputError('wrong_size', f'goal: expected (x, y), got {xy}')
            target = int(world_to_cell(s.geometry, xy[0], xy[1], reason='goal_off_map'))
            if s.obstacles[target]:
                raise TaskInputError('goal_in_obstacle', f'goal cell {target} is an obstacle '
                                     'of the learner')
            return replace(s, target=target)
        raise TaskInputError('unknown_input', f'navigation setting inputs are '
                             f'{self.setting_inputs}, got {name!r}')

    def setting_arrays(self, setting: Optional[NavigationSetting]) -> dict:
        """``geometry`` [resolution, ox, oy, yaw], ``obstacles`` (S,), and ``cell_features``
        (S, 7) / ``target`` () when known."""
        if setting is None:
            return {}
        g = setting.geometry
        out = {'geometry': np.array([g.resolution, g.origin_x, g.origin_y, g.origin_yaw]),
               'obstacles': np.asarray(setting.obstacles, bool)}
        if setting.cell_features is not None:
            out['cell_features'] = np.asarray(setting.cell_features, float)
        if setting.target is not None:
            out['target'] = np.asarray(setting.target, np.int64)
        return out

    def setting_from_arrays(self, arrays: Mapping[str, np.ndarray]) -> Optional[NavigationSetting]:
        """The inverse of :meth:`setting_arrays`, through the same checks as the inputs."""
        if not arrays:
            return None
        geo = np.asarray(arrays['geometry'], float)
        if geo.shape != (4,):
            raise TaskInputError('wrong_size', f'geometry: expected 4 values, got {geo.shape}')
        obstacles = np.asarray(arrays['obstacles'], bool)
        if obstacles.shape != (self.size ** 2,):
            raise TaskInputError('wrong_size', f'obstacles: expected ({self.size ** 2},), got '
                                 f'{obstacles.shape}')
        s = NavigationSetting(map_geometry(self.size, geo[0], geo[1:]), obstacles)
        if 'cell_features' in arrays:
            phi = np.asarray(arrays['cell_features'], float)
            s = self.update_setting(s, 'terrain', terrain_from_cell_features(phi, self.size)
                                    if phi.ndim == 2 else phi)
        if 'target' in arrays:
            target = int(arrays['target'])
            if not 0 <= target < self.size ** 2 or obstacles[target]:
                raise TaskInputError('goal_in_obstacle' if 0 <= target < self.size ** 2
                                     else 'goal_off_map', f'stored target {target}')
            s = replace(s, target=target)
        return s

    def state(self, setting: NavigationSetting, observation: np.ndarray) -> int:
        """The cell of a pose ``(x, y[, yaw])`` in metres."""
        xy = np.atleast_1d(np.asarray(observation, float))
        if xy.size not in (2, 3):
            raise TaskInputError('wrong_size', f'pose: expected (x, y[, yaw]), got {xy}')
        return int(world_to_cell(setting.geometry, xy[0], xy[1]))

    def frame(self, stamp: float, observation: np.ndarray, context: Optional[np.ndarray] = None,
              setting: Optional[NavigationSetting] = None) -> DemonstrationFrame:
        if not math.isfinite(stamp):
            raise TaskInputError('non_finite', f'stamp {stamp}')
        s = self.empty_setting() if setting is None else setting
        pose = np.atleast_1d(np.asarray(observation, float))
        self.state(s, pose)            # (x, y[, yaw]), on the map, finite: before the slice, so
        xy = pose[:2]                  # that a 4-vector is refused, not cut to its first two
        return DemonstrationFrame(float(stamp), xy.copy(), np.zeros(0))

    def states(self, sequence: DemonstrationSequence) -> np.ndarray:
        """(T,) demonstrated cells of a sequence, under the geometry of its setting."""
        g = (sequence.setting or self.empty_setting()).geometry
        return world_to_cell(g, sequence.observations[:, 0], sequence.observations[:, 1])

    def demonstration(self, sequence: DemonstrationSequence) -> Demonstration:
        """Both processes start in the demonstrator's first cell (the task's start), over the
        sequence's length, as the grid experiment's demonstrations."""
        setting: NavigationSetting = sequence.setting
        if setting is None:
            raise TaskInputError('no_terrain', 'a navigation sequence needs its setting')
        setting.require()
        states = self.states(sequence)
        T = len(sequence)
        if T < 2:
            raise TaskInputError('short_sequence', f'{sequence.name}: needs at least 2 poses')
        start = int(states[0])
        return Demonstration.from_states(self.demonstrator_process(setting, start, T),
                                         self.learner_process(setting, start, T), self._loss,
                                         self.features(setting), states)

    # planning
    def game(self, setting: NavigationSetting, state: int, context: Optional[np.ndarray] = None,
             horizon: int = 0) -> Game:
        """From the learner's cell, over ``horizon`` steps (0: the task's horizon)."""
        H = int(horizon) or self.horizon
        return Game(self.demonstrator_process(setting, int(state), H),
                    self.learner_process(setting, int(state), H), self._loss,
                    self.features(setting))

    def plan_output(self, policy: np.ndarray, marginals: np.ndarray, state: int,
                    setting: NavigationSetting) -> PlanOutput:
        """Path of cell centres (the mode rollout), headings, expected positions, occupancy."""
        H = int(np.asarray(policy).shape[0])
        cells = mode_rollout(policy, self.learner_process(setting, int(state), H), state)
        m = np.asarray(marginals)
        centres = cell_to_world(setting.geometry, np.arange(self.size ** 2))
        return PlanOutput(cells, centres[cells], m @ centres, m, np.asarray(policy),
                          {'yaw': headings(setting.geometry, cells)})


# -- whole tasks (truth included) ------------------------------------------------------------

def grid_task(size: int, start: int, target: int, cost: np.ndarray, cell_features: np.ndarray,
              obstacles: np.ndarray, states: np.ndarray, actions: np.ndarray, *,
              p_demonstrator: float, p_learner: float, loss: Optional[StateLoss] = None
              ) -> gw.GridTask:
    """A :class:`gridworld.GridTask` from its stored parts (what a navigation bag's sidecar
    holds): processes, features, the demonstrator's optimal policy and exact marginals are
    rebuilt with gridworld's own functions, as :func:`gridworld.make_task` builds them."""
    S = size * size
    T = gw.grid_horizon(size)
    blocked = np.asarray(obstacles, bool)
    demo = gw.grid_process(size, p_demonstrator, start, target, None, T)
    learner = gw.grid_process(size, p_learner, start, target, blocked if blocked.any() else None,
                              T)
    policy = demo.best_response(np.broadcast_to(cost, (T, S)), maximize=False).policy
    return gw.GridTask(size=size, start=int(start), target=int(target), cost=np.asarray(cost),
                       cell_features=np.asarray(cell_features),
                       features=gw.grid_features(cell_features, target), demonstrator=demo,
                       learner=learner, loss=loss if loss is not None else gw.grid_loss(size),
                       demonstrator_policy=policy, demonstrator_marginals=demo.marginals(policy),
                       states=np.asarray(states, np.intp), actions=np.asarray(actions, np.intp),
                       obstacles=blocked)


def setting_of(task: gw.GridTask, geometry: MapGeometry) -> NavigationSetting:
    """The setting a grid task's messages define (what the node sees of it)."""
    return NavigationSetting(geometry, np.asarray(task.obstacles, bool),
                             np.asarray(task.cell_features, float), int(task.target))
