"""launch/learner.launch.py, checked without ROS launch (not on PyPI): the file is executed
against small stand-ins of `launch` and `launch_ros` that record what it builds, and what it
names must exist in this package (executables, the YAML file, the bag, the node's parameters)."""
import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'learner.launch.py'


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stand_ins(monkeypatch):
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument'],
        'launch.conditions': ['IfCondition'],
        'launch.substitutions': ['LaunchConfiguration', 'PathJoinSubstitution',
                                 'PythonExpression'],
        'launch_ros': [],
        'launch_ros.actions': ['Node'],
        'launch_ros.substitutions': ['FindPackageShare'],
    }
    for module, classes in names.items():
        m = types.ModuleType(module)
        for c in classes:
            setattr(m, c, type(c, (_Recorded,), {}))
        monkeypatch.setitem(sys.modules, module, m)


@pytest.fixture
def description(monkeypatch):
    _stand_ins(monkeypatch)
    spec = importlib.util.spec_from_file_location('learner_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _evaluate(part, arguments: dict) -> str:
    """A stand-in substitution's value with the launch arguments ``arguments``."""
    kind = type(part).__name__
    if isinstance(part, str):
        return part
    if kind == 'LaunchConfiguration':
        return arguments[part.args[0]]
    if kind == 'PythonExpression':
        return str(eval(''.join(_evaluate(p, arguments) for p in part.args[0])))
    raise AssertionError(f'unexpected substitution {kind}')


def _join(sub, **arguments) -> str:
    """The path a PathJoinSubstitution of FindPackageShare + parts names, relative to share
    (with the launch arguments given, default task camera)."""
    parts = sub.args[0]
    assert type(parts[0]).__name__ == 'FindPackageShare' and parts[0].args == ('aioc_ros',)
    return '/'.join(_evaluate(p, {'task': 'camera', **arguments}) for p in parts[1:])


def test_launch_starts_installed_executables_with_existing_files(description):
    actions = description.args[0]
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    arguments = {a.args[0]: a.kwargs for a in actions if type(a).__name__ == 'DeclareLaunchArgument'}
    setup = (ROOT / 'setup.py').read_text()
    executables = set(re.findall(r"'(\w+) = aioc_ros\.nodes\.\w+:main'", setup))
    assert {n.kwargs['executable'] for n in nodes} == {'learner', 'player'} <= executables
    for n in nodes:
        assert n.kwargs['package'] == 'aioc_ros'
    # The files the defaults point at are installed from these source paths (setup.py).
    assert (ROOT / _join(arguments['params_file']['default_value'])).is_file()
    assert (ROOT / _join(arguments['bag']['default_value']) / 'metadata.yaml').is_file()
    assert "'share/' + package_name + '/launch'" in setup
    # Every parameter the launch file sets is one the learner declares.
    from aioc_ros.nodes.learner import COMMON_PARAMETERS
    learner = next(n for n in nodes if n.kwargs['executable'] == 'learner')
    overrides = learner.kwargs['parameters'][1]
    assert set(overrides) - {'use_sim_time'} <= set(COMMON_PARAMETERS)


def test_launch_task_argument_picks_the_tasks_yaml_and_reaches_the_node(description):
    actions = description.args[0]
    arguments = {a.args[0]: a.kwargs for a in actions if type(a).__name__ == 'DeclareLaunchArgument'}
    assert arguments['task']['default_value'] == 'camera'
    params_file = arguments['params_file']['default_value']
    assert _join(params_file) == 'config/learner.yaml'
    assert _join(params_file, task='navigation') == 'config/navigation.yaml'
    for task in ('camera', 'navigation'):
        assert (ROOT / _join(params_file, task=task)).is_file()
    learner = next(a for a in actions if type(a).__name__ == 'Node'
                   and a.kwargs['executable'] == 'learner')
    task = learner.kwargs['parameters'][1]['task']
    assert type(task).__name__ == 'LaunchConfiguration' and task.args == ('task',)
    # Each YAML names its task, the one the node then runs.
    import yaml
    for name, task in (('learner.yaml', 'camera'), ('navigation.yaml', 'navigation')):
        doc = yaml.safe_load((ROOT / 'config' / name).read_text())
        assert doc['/**']['ros__parameters']['task'] == task


def test_launch_player_is_optional_and_follows_the_clock(description):
    actions = description.args[0]
    player = next(a for a in actions if type(a).__name__ == 'Node'
                  and a.kwargs['executable'] == 'player')
    assert type(player.kwargs['condition']).__name__ == 'IfCondition'
    assert '--clock' in player.kwargs['arguments']
