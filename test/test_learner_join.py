"""The node's input path and the offline path hold the same demonstrations from the same bag.

A bag's messages, deserialized by rclpy as a subscription delivers them, go through the learner
node's camera port callbacks (in-process node, configured, not active: demonstrations are cut
and journaled, nothing is learned). The journal then holds what
:func:`aioc_ros.online.bag_input.demonstrations_from_bag` (the offline replay's path) cuts
from the same bag: equal arrays, also when the two frame topics arrive interleaved otherwise.
"""
import numpy as np
import pytest

from aioc_ros.data.bags import iter_raw, read_sequences, write_sequences
from aioc_ros.online.bag_input import demonstrations_from_bag
from aioc_ros.online.journal import Journal, journal_folder

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)

DOMAIN = 77               # the in-process tests' context (conftest)
REPO_TEST_BAG = 'bags/basketball_test'


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """The first four sequences of the bundled test bag (about 1500 frames)."""
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    seqs = read_sequences(root / REPO_TEST_BAG)[:4]
    return write_sequences(tmp_path_factory.mktemp('join') / 'b', seqs)


def deliveries(bag, late_topic=None, delay=3):
    """(callback name, rclpy message) in bag order; with ``late_topic``, each of its messages
    delivered ``delay`` messages later than recorded, but before the next marker (a marker
    comes 1 s after a sequence's last frame: a few frames late is a few frames, not 1 s).
    Each topic stays in its own order."""
    from rclpy.serialization import deserialize_message
    from aioc_ros.nodes.player import message_class
    names = {'/game/presence': 'on_game_presence', '/operator/joint_states': 'on_operator',
             '/demonstration/marker': 'on_marker'}
    raw = list(iter_raw(bag))
    markers = [k for k, m in enumerate(raw) if m.topic == '/demonstration/marker']
    out = []
    for k, m in enumerate(raw):
        key = k
        if m.topic == late_topic:
            following = next((j for j in markers if j > k), len(raw))
            key = min(k + delay + 0.5, following - 0.5)
        out.append((key, k, names[m.topic], deserialize_message(m.data, message_class(m.msgtype))))
    assert late_topic is None or [r[1] for r in sorted(out)] != list(range(len(raw)))
    return [(name, msg) for _, _, name, msg in sorted(out, key=lambda r: (r[0], r[1]))]


def journaled(learner_node, tmp_path, messages):
    from rclpy.lifecycle import TransitionCallbackReturn
    state = tmp_path / 'learner.npz'
    node = learner_node(autostart=False, state_file=str(state))
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    for name, msg in messages:
        getattr(node.port, name)(msg)
    node.online.finished_sequences(float('inf'))       # journaled as they close
    config = node.online.config
    rejected = node.online.rejections.snapshot()
    node.destroy_node()
    entries = [e.sequence for kind, e in Journal(journal_folder(str(state))).load()
               if kind == 'entry']
    return entries, config, rejected


@pytest.mark.parametrize('late', [None, '/game/presence', '/operator/joint_states'])
def test_the_journal_holds_what_the_offline_path_cuts(learner_node, tmp_path, bag, late):
    entries, config, rejected = journaled(learner_node, tmp_path, deliveries(bag, late))
    offline = demonstrations_from_bag(bag, config)
    assert len(offline) == 4 and rejected == {}
    assert [s.name for s in entries] == [s.name for s in offline]
    for a, b in zip(entries, offline):
        np.testing.assert_array_equal(a.game_state, b.game_state)
        np.testing.assert_array_equal(a.pan_deg, b.pan_deg)
        assert a.rate_hz == b.rate_hz
