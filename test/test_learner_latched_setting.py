"""A map and terrain latched before the navigation learner node starts reach it: the node
subscribes to them TRANSIENT_LOCAL (keep last 1, reliable), as a late joiner to nav2's /map
does. A process test over DDS on localhost (domain 61; learner node tests use 50-69)."""
import signal

import pytest

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)

from nav_msgs.msg import OccupancyGrid  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from aioc_ros.experiments.flood import valid_setting  # noqa: E402
from aioc_ros.experiments.dds import cleanup, start_learner, wait_for_log, wait_until  # noqa: E402
from aioc_ros.nodes.background import BackgroundNode  # noqa: E402
from aioc_ros.nodes.learner import QOS_LATCHED  # noqa: E402

pytestmark = pytest.mark.ros
DOMAIN = 61


class _MapServer(BackgroundNode):
    """Latches terrain and map (as nav2's map_server latches /map) and reads /diagnostics."""

    def __init__(self):
        super().__init__('test_map_server', DOMAIN)
        n = self.node
        self.terrain = n.create_publisher(Float64MultiArray, '/navigation/terrain', QOS_LATCHED)
        self.map = n.create_publisher(OccupancyGrid, '/learner/map', QOS_LATCHED)
        self.watch_learner_diagnostics()
        self.start()


def test_a_map_and_terrain_latched_before_the_node_started_are_received(tmp_path):
    server = _MapServer()
    setting = dict(valid_setting('navigation'))
    proc = None
    try:
        # Published once, while nobody subscribes: only a latching publisher still has them.
        server.terrain.publish(setting['/navigation/terrain'])
        server.map.publish(setting['/learner/map'])
        log = tmp_path / 'learner.log'
        proc = start_learner(DOMAIN, {'task': 'navigation', 'diagnostics_period': 0.2}, log)
        assert wait_for_log(log, 'learner up', 60), log.read_text()

        def received():
            d = server.diag()
            return d.get('setting_inputs') == 'map, terrain' \
                and int(d.get('received/map', 0)) == 1 and int(d.get('received/terrain', 0)) == 1
        assert wait_until(received, 30), (server.diag(), log.read_text())
        d = server.diag()
        # Accepted, not refused; and the goal (volatile, never sent) is not there.
        assert not [k for k in d if k.startswith('rejected/')], d
        assert int(d.get('received/goal', 0)) == 0
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0, log.read_text()
        assert 'Traceback' not in log.read_text()
    finally:
        cleanup(proc, server)
