"""Start the AIOC learner node with its YAML parameters and, optionally, the bag player.

On a full ROS 2 Jazzy install, after `colcon build` and `. install/setup.bash`:

    ros2 launch aioc_ros learner.launch.py                      # learner + training bag at 4x
    ros2 launch aioc_ros learner.launch.py task:=navigation bag:=/path/to/navigation_train
    ros2 launch aioc_ros learner.launch.py play:=false          # learner only, live operator
    ros2 launch aioc_ros learner.launch.py bag:=/path/to/bag rate:=1.0 \
        params_file:=/path/to/my_learner.yaml state_file:=/tmp/aioc/learner.npz

`launch` and `launch_ros` are not on PyPI, so from a pip/venv install start the same two
processes with the console scripts `learner` and `player` (docs/learner-node.md).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'aioc_ros'


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare(PACKAGE)
    arg = LaunchConfiguration
    # The task's own YAML: config/learner.yaml for the camera, config/<task>.yaml otherwise.
    task_yaml = PythonExpression(["'learner.yaml' if '", arg('task'), "' == 'camera' else '",
                                  arg('task'), ".yaml'"])
    return LaunchDescription([
        DeclareLaunchArgument(
            'task', default_value='camera',
            description="the learner's task: camera, navigation, or a registered one"),
        DeclareLaunchArgument(
            'params_file', default_value=PathJoinSubstitution([share, 'config', task_yaml]),
            description='YAML parameters of the learner node (config/learner.yaml, '
                        'config/navigation.yaml document each)'),
        DeclareLaunchArgument(
            'state_file', default_value='',
            description="model and demonstration journal of the learner; '' = no persistence"),
        DeclareLaunchArgument(
            'use_sim_time', default_value='true',
            description='follow /clock (the player publishes it); false for a live operator'),
        DeclareLaunchArgument(
            'play', default_value='true', description='also start the bag player'),
        DeclareLaunchArgument(
            'bag', default_value=PathJoinSubstitution([share, 'bags', 'basketball_train']),
            description='rosbag2 directory the player replays (task navigation: a bag of '
                        '`aioc-bags navigation OUT`; none is bundled)'),
        DeclareLaunchArgument('rate', default_value='4.0', description='playback speed factor'),
        Node(
            package=PACKAGE, executable='learner', name='learner', output='screen',
            parameters=[arg('params_file'),
                        {'task': arg('task'), 'use_sim_time': arg('use_sim_time'),
                         'state_file': arg('state_file')}]),
        Node(
            package=PACKAGE, executable='player', name='bag_player', output='screen',
            arguments=[arg('bag'), '--clock', '--rate', arg('rate')],
            condition=IfCondition(arg('play'))),
    ])
