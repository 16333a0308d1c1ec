"""The learner node under malformed input over DDS, for either task: each message is refused
with a counted, named reason (``rejected/<input>/<reason>``), w is unchanged, the node keeps
publishing, and it exits 0 on SIGINT. A few thousand messages here; benchmarks/bench_flood.py
sends 100,000 per input at the publisher's fastest rate.

Domains 66-67 (the navigation node, the camera node).
"""
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros/dev extras: missing, it fails, not skips)

from aioc_ros.experiments.flood import T0, TOPICS, Flooder, _pose, malformed, valid_setting
from aioc_ros.experiments.dds import cleanup, dds_env, wait_for_log, wait_until

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.ros
PER_INPUT = 500


def _rejected(d: dict, key: str) -> dict:
    prefix = f'rejected/{key}/'
    return {k[len(prefix):]: int(v) for k, v in d.items() if k.startswith(prefix)}


@pytest.mark.parametrize('task,domain', [('navigation', 66), ('camera', 67)])
def test_malformed_input_on_every_input_is_counted_and_changes_nothing(tmp_path, task, domain):
    from std_msgs.msg import String
    log = tmp_path / 'learner.log'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'aioc_ros.nodes.learner', '--ros-args', '-p', f'task:={task}',
         '-p', 'diagnostics_period:=0.2'],
        env=dds_env(domain), stdout=open(log, 'w'), stderr=subprocess.STDOUT, cwd=str(ROOT))
    client = None
    try:
        assert wait_for_log(log, 'learner up', 60), log.read_text()
        client = Flooder(task, domain)
        assert wait_until(lambda: client.diag(), 60), log.read_text()
        valid = {topic: 0 for topic in TOPICS[task].values()}
        key_of = {topic: key for key, topic in TOPICS[task].items()}

        def send(topic, msg):
            """Publish, then wait until the node has counted it: inputs on different topics
            reach it in the order sent (a goal after its map, poses after their marker)."""
            client.publish(topic, msg)
            valid[topic] += 1
            assert wait_until(lambda: int(client.diag().get(f'received/{key_of[topic]}', 0))
                              >= valid[topic], 30), (topic, client.diag())
        for topic, msg in valid_setting(task):
            send(topic, msg)
        client.stream_learner_pose()
        if task == 'navigation':
            # One valid demonstration, learned, so that w is not the zero start.
            send('/demonstration/marker', String(data='begin demo'))
            for k in range(6):
                # (stamped after the setting, which holds from its stamp T0 on)
                client.publish('/demonstrator/pose', _pose(0.5 + k, 0.5, T0 + 1.0 + 0.1 * k))
            valid['/demonstrator/pose'] += 6      # one publisher: in order among themselves
            send('/demonstration/marker', String(data='end demo'))
            assert wait_until(lambda: int(client.diag().get('updates', 0)) >= 1, 120), \
                client.diag()
            assert wait_until(lambda: np.any(client.weights[-1] != 0), 60)   # the learned w
            assert wait_until(lambda: client.outputs > 0, 60), client.diag()   # planning
        # The status and w as the flood starts: a status stamped after the last input counted.
        counted = float(client.diag()['stamp'])
        assert wait_until(lambda: float(client.diag()['stamp']) > counted, 30)
        before = client.diag()
        w_before = client.weights[-1].copy()
        # Paced (a pause every 200 messages), the rate at which the deep reliable queues lose
        # nothing; unpaced, 170 of 500 poses reached the node on a loaded 2-core machine
        # (benchmarks/bench_flood.py measures the fastest rate).
        result = client.flood(PER_INPUT, pause_every=200, pause_s=0.02)

        def settled():
            a = client.diag()
            time.sleep(1.0)
            b = client.diag()
            return all(a.get(f'received/{k}') == b.get(f'received/{k}')
                       for k in TOPICS[task] if k != 'learner_pose')   # that one streams
        assert wait_until(settled, 120, 0.1)
        after = client.diag()
        assert proc.poll() is None, log.read_text()                 # alive
        # w unchanged: no update, and the published w is the one before the flood.
        assert after['updates'] == before['updates']
        assert np.array_equal(client.weights[-1], w_before)
        if task == 'navigation':
            assert np.any(w_before != 0)
            # Still planning from the valid setting after the flood: new plans come.
            outputs = client.outputs
            assert wait_until(lambda: client.outputs > outputs, 30)
        else:
            # Still publishing its status after the flood.
            assert wait_until(lambda: float(client.diag()['stamp']) > float(after['stamp']), 30)
        expected = malformed(task)
        for key, topic in TOPICS[task].items():
            got = _rejected(after, key)
            reasons = {r for r, _ in expected[key]}
            assert set(got) == reasons, (key, got)                  # each named, no other
            received = int(after[f'received/{key}'])
            malformed_received = received - valid[topic]
            if topic in ('/learner/pose', '/camera/joint_states'):
                # best effort (sensor QoS), and the learner pose streams valid poses too:
                # every reason counted at least once, nothing accepted that should not be
                assert sum(got.values()) >= len(expected[key])
            else:
                # Every malformed message that reached the node is refused and counted.
                assert result['sent'][topic] == PER_INPUT
                assert sum(got.values()) == malformed_received, (key, got, received)
                if topic in ('/demonstrator/pose', '/game/state', '/operator/joint_states'):
                    # reliable with the 1000-deep queue: none lost at this pace
                    assert malformed_received == PER_INPUT, (key, received)
                else:
                    # map and terrain keep the last 1, the goal 10, markers 100: a flood
                    # overwrites unread ones
                    assert 0 < malformed_received <= PER_INPUT, (key, received)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0, log.read_text()
        assert 'Traceback' not in log.read_text()
    finally:
        cleanup(proc, client)
