"""ament_python package definition for aioc_ros.

The same file serves `colcon build` (executables land in lib/aioc_ros/ through setup.cfg, which
is what `ros2 run` looks in) and a plain `pip install -e .` (console scripts in the venv's bin/).
"""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'aioc_ros'


def _tree(src: str, dst: str) -> list:
    """data_files entries that mirror a directory tree (bags are directories of files)."""
    entries = []
    for root, _dirs, files in os.walk(src):
        if files:
            entries.append((os.path.join(dst, os.path.relpath(root, src)).rstrip('/.'),
                            [os.path.join(root, f) for f in files]))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['aioc_ros', 'aioc_ros.*', 'msg_adapters', 'msg_adapters.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ] + _tree('bags', 'share/' + package_name + '/bags'),
    python_requires='>=3.10',
    install_requires=[
        'numpy>=1.24',
        'scipy>=1.10',
        'highspy>=1.7',
        'numba>=0.60',
        'threadpoolctl>=3',
        'rosbags>=0.10',
        'mcap>=1.1',
        'mcap-ros2-support>=0.5',
        'matplotlib>=3.7',
        'tqdm>=4.60',
        'joblib>=1.3',
        'pyyaml>=6',
        'xxhash>=3',
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels; on a full ROS install rclpy comes from the system.
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces',
                'ros-jazzy-rcl-lifecycle', 'ros-jazzy-lifecycle-msgs'],
        'cluster': ['dask[distributed]>=2024.1'],
        'dev': [
            'pytest>=7',
            'pytest-timeout>=2',
            'colcon-core',
            'colcon-ros',
            'colcon-python-setup-py',
            'irl-maxent',
            'psutil',
            'dask[distributed]>=2024.1',
        ],
    },
    zip_safe=True,
    maintainer='aioc_ros developers',
    maintainer_email='aioc-ros@example.com',
    description='Adversarial inverse optimal control for imitation across embodiments, for ROS 2.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            # ROS executables: colcon puts these in lib/aioc_ros/ for `ros2 run aioc_ros ...`.
            'learner = aioc_ros.nodes.learner:main',
            'player = aioc_ros.nodes.player:main',
            # Library commands.
            'aioc-demo = aioc_ros.experiments.demo:main',
            'aioc-grid = aioc_ros.experiments.grid:main',
            'aioc-camera = aioc_ros.experiments.camera:main',
            'aioc-bags = aioc_ros.data.cli:main',
        ],
        # Tasks the learner node can drive (aioc_ros.tasks.base.get_task); third-party
        # packages add theirs to the same group.
        'aioc_ros.tasks': [
            'camera = aioc_ros.tasks.camera.task:CameraTask',
            'navigation = aioc_ros.tasks.navigation:NavigationTask',
        ],
    },
)
