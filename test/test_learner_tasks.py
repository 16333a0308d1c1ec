"""One learner node for every task: the ``task`` parameter, the navigation port's parameters,
inputs and outputs (in-process, callbacks called directly), and the YAML a command line picks."""
import time

import numpy as np
import pytest

import rclpy

from rclpy.parameter import Parameter
from std_msgs.msg import String

import msg_adapters as ma
from aioc_ros.experiments.flood import _obstacle_map, _pose, valid_setting
from aioc_ros.nodes import learner as learner_mod
from aioc_ros.nodes.learner import LearnerNode

from listening import listener  # noqa: F401  (fixture)

pytestmark = pytest.mark.ros


DOMAIN = 68               # the in-process tests' context (conftest)


def _send_setting(node):
    handlers = {'/navigation/terrain': node.port.on_terrain, '/learner/map': node.port.on_map,
                '/navigation/goal': node.port.on_goal, '/learner/pose': node.port.on_learner_pose}
    for topic, msg in valid_setting('navigation'):
        handlers[topic](msg)


def test_unknown_task_is_refused_with_the_known_ones(context):
    with pytest.raises(ValueError, match='camera, navigation'):
        LearnerNode(context=context, parameter_overrides=[Parameter('task', value='arm')])


def test_navigation_parameters_are_prefixed_checked_and_rebuild_the_model(learner_node):
    node = learner_node(task='navigation', **{'navigation.p_learner': 0.8})
    assert node.online.task.parameters['p_learner'] == 0.8
    r = node.set_parameters([Parameter('navigation.p_learner', value=1.5)])[0]
    assert not r.successful and 'p_learner' in r.reason
    r = node.set_parameters([Parameter('navigation.size', value=12)])[0]
    assert not r.successful                                      # read-only
    r = node.set_parameters([Parameter('task', value='camera')])[0]
    assert not r.successful                                      # read-only
    old = node.online.task
    r = node.set_parameters([Parameter('navigation.p_learner', value=0.6)])[0]
    assert r.successful
    assert node.online.task is not old and node.online.task.parameters['p_learner'] == 0.6
    r = node.set_parameters([Parameter('control_rate', value=5.0)])[0]
    assert r.successful and node.control_timer.timer_period_ns == int(1e9 / 5.0)


def test_navigation_setting_and_pose_give_a_plan_path_waypoint_and_markers(learner_node,
                                                                          listener, tmp_path):
    rec = tmp_path / 'nav.mcap'
    from nav_msgs.msg import Path
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import MarkerArray
    from aioc_ros.nodes.ports.navigation import QOS_MARKERS
    from aioc_ros.nodes.qos import QOS_OUTPUT
    # Configured, not active: the node's own control ticks publish nothing, this test's does.
    node = learner_node(task='navigation', record=str(rec), autostart=False)
    assert node.trigger_configure() == rclpy.lifecycle.TransitionCallbackReturn.SUCCESS
    outputs = {'/learner/plan': (Path, QOS_OUTPUT), '/learner/next_waypoint':
               (PoseStamped, QOS_OUTPUT), '/learner/expected_occupancy': (MarkerArray, QOS_MARKERS)}
    received = {t: listener.subscribe(ty, t, qos) for t, (ty, qos) in outputs.items()}
    port = node.port
    assert listener.matched(port.plan_pub, port.waypoint_pub, port.markers_pub)
    _send_setting(node)
    assert node.online.rejections.snapshot() == {}
    cmd = node.online.control(time.monotonic())
    assert cmd is not None and node.port.publish_command(cmd)
    # What a subscriber got: one message on each topic.
    assert listener.spin_until(lambda: all(received.values())), {t: len(r) for t, r in
                                                                 received.items()}
    topics = {t: r[0] for t, r in received.items()}
    path = ma.poses_from_path(topics['/learner/plan'])
    H = node.online.task.horizon
    assert path.shape == (H, 4)
    np.testing.assert_allclose(path[0, 1:3], [0.5, 0.5])        # from the learner's cell
    assert path[0, 0] == pytest.approx(1000.0)                   # stamped as its pose
    assert np.all(np.diff(path[:, 0]) == pytest.approx(0.1))     # step_rate 10 Hz
    steps = np.abs(np.diff(path[:, 1:3], axis=0)).sum(axis=1)
    assert np.all(np.isin(steps, [0.0, 1.0]))                    # one cell per step at most
    cells = (np.floor(path[:, 2]) * 9 + np.floor(path[:, 1])).astype(int)
    assert 4 * 9 + 4 not in cells                                # never in the obstacle
    wp = ma.pose_from_msg(topics['/learner/next_waypoint'], 'map')
    np.testing.assert_allclose([wp.x, wp.y], path[1, 1:3])
    markers = topics['/learner/expected_occupancy'].markers
    assert len(markers) == H + 1 and markers[0].action == markers[0].DELETEALL
    # A map that blocks the goal drops it: no plan until a new goal comes.
    blocked = _obstacle_map(1001.0)
    data = np.frombuffer(blocked.data, np.int8).copy()
    data[8 * 9 + 8] = 100
    import array
    blocked.data = array.array('b', data.tobytes())
    node.port.on_map(blocked)
    node.port.on_learner_pose(_pose(0.5, 0.5, 1001.0))
    assert node.online.control(time.monotonic()) is None
    node.destroy_node()
    # What it received and published is recorded with the messages' own schemas.
    from mcap.reader import make_reader
    with open(rec, 'rb') as f:
        summary = make_reader(f).get_summary()
    kinds = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert kinds['/learner/map'] == 'nav_msgs/msg/OccupancyGrid'
    assert kinds['/learner/plan'] == 'nav_msgs/msg/Path'
    assert kinds['/learner/expected_occupancy'] == 'visualization_msgs/msg/MarkerArray'
    assert kinds['/navigation/terrain'] == 'std_msgs/msg/Float64MultiArray'


def test_navigation_demonstration_is_cut_and_learned(learner_node):
    node = learner_node(task='navigation')
    _send_setting(node)
    node.port.on_marker(String(data='begin demo'))
    for k in range(5):          # stamped after the setting (1000 s): poses take the setting
        node.port.on_demonstrator(_pose(0.5 + k, 0.5, 1001.0 + 0.1 * k))   # stamped before them
    node.port.on_marker(String(data='end demo'))
    # Past join_wait_s (frames and markers are cut that long after they arrive), then past
    # marker_grace_s.
    time.sleep(node.online.config.join_wait_s + 0.4)
    node._on_control()                           # closes it and queues it for learning
    from aioc_ros.experiments.replay import wait_until
    assert wait_until(lambda: node.online.learner.updates == 1, 120)
    seq = node.online.learner.sequences[0]
    assert seq.name == 'demo' and len(seq) == 5
    assert np.any(node.online.learner.current_weights() != 0)


def test_the_command_line_or_a_params_file_picks_the_tasks_yaml(tmp_path):
    assert learner_mod.task_from_args(['learner']) == 'camera'
    assert learner_mod.task_from_args(['learner', '--ros-args', '-p', 'task:=navigation']) \
        == 'navigation'
    params = tmp_path / 'p.yaml'
    params.write_text('learner:\n  ros__parameters:\n    task: navigation\n')
    argv = ['learner', '--ros-args', '--params-file', str(params)]
    assert learner_mod.task_from_args(argv) == 'navigation'
    full = learner_mod._argv_with_config(argv)
    assert full[full.index('--params-file') + 1].endswith('config/navigation.yaml')
    full = learner_mod._argv_with_config(['learner'])
    assert full[full.index('--params-file') + 1].endswith('config/learner.yaml')


def _grid_task(parameters):
    """A third party's task: the navigation task under another name."""
    from aioc_ros.tasks.navigation import NavigationTask
    t = NavigationTask(parameters)
    t.name = 'grid2'
    return t


def _grid_port(node):
    from aioc_ros.nodes.ports.navigation import NavigationPort
    return NavigationPort(node)


def test_a_third_party_task_runs_on_the_node_through_its_registered_port(learner_node, context,
                                                                         monkeypatch):
    from importlib.metadata import EntryPoint
    from aioc_ros.nodes import ports
    from aioc_ros.tasks import base
    here = __name__
    tasks = [EntryPoint('grid2', f'{here}:_grid_task', base.ENTRY_POINT_GROUP)]
    node_ports = [EntryPoint('grid2', f'{here}:_grid_port', ports.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(base, 'entry_points',
                        lambda group: tasks if group == base.ENTRY_POINT_GROUP else [])
    monkeypatch.setattr(ports, 'entry_points',
                        lambda group: node_ports if group == ports.ENTRY_POINT_GROUP else [])
    node = learner_node(**{'task': 'grid2', 'grid2.p_learner': 0.9})
    assert node.online.task.name == 'grid2'
    assert node.online.task.parameters['p_learner'] == 0.9     # its prefix
    _send_setting(node)
    assert node.online.control(time.monotonic()) is not None
    node.destroy_node()
    # Registered as a task but without a port: refused, naming the group to register in.
    monkeypatch.setattr(ports, 'entry_points', lambda group: [])
    with pytest.raises(ValueError, match='aioc_ros.node_ports'):
        LearnerNode(context=context, parameter_overrides=[Parameter('task', value='grid2')])
