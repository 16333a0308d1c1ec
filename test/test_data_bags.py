"""rosbag2 MCAP round trip, the bag layout of docs/CONVENTIONS.md, atomic writes, clear errors."""
from pathlib import Path

import numpy as np
import pytest

from aioc_ros.data import bags
from aioc_ros.data.bags import (BagError, bag_info, iter_raw, read_sequences,
                                write_sequences)
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.tasks.camera.sequences import CameraSequence

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def small():
    return simulate_dataset(n_sequences=3, seed=2, mean_length=320, min_length=300,
                            max_length=340)


def assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.name == y.name and x.rate_hz == y.rate_hz
        np.testing.assert_array_equal(x.game_state, y.game_state)
        np.testing.assert_allclose(x.pan_deg, y.pan_deg, rtol=0, atol=1e-12)  # via radians


@pytest.mark.parametrize('compress', [True, False])
def test_round_trip(tmp_path, small, compress):
    path = write_sequences(tmp_path / 'b', small, compress=compress)
    assert sorted(p.name for p in path.iterdir()) == ['b.mcap', 'metadata.yaml']
    assert [p.name for p in tmp_path.iterdir()] == ['b']  # no temporary left behind
    assert_same(small, read_sequences(path))


def test_layout_on_topics(tmp_path, small):
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    path = write_sequences(tmp_path / 'b', small[:2], gap_s=1.0)
    msgs = list(iter_raw(path))
    assert [m.timestamp_ns for m in msgs] == sorted(m.timestamp_ns for m in msgs)
    markers = [(m.timestamp_ns, ts.deserialize_cdr(m.data, m.msgtype).data)
               for m in msgs if m.topic == '/demonstration/marker']
    assert [t for _, t in markers] == ['begin seq_000', 'end seq_000', 'begin seq_001',
                                       'end seq_001']
    assert markers[2][0] - markers[1][0] == 1_000_000_000  # 1 s of silence
    states = [m for m in msgs if m.topic == '/game/presence']
    s = ts.deserialize_cdr(states[1].data, states[1].msgtype)
    assert states[1].msgtype == 'sensor_msgs/msg/JointState'
    assert list(s.name) == [f'presence/{k:02d}' for k in range(14)]
    assert s.header.frame_id == 'court' and len(s.velocity) == len(s.effort) == 0
    np.testing.assert_array_equal(s.position, small[0].game_state[1])
    joints = [m for m in msgs if m.topic == '/operator/joint_states']
    # A frame's game state and pan carry the same header stamp: they are joined by it.
    assert s.header.stamp == ts.deserialize_cdr(joints[1].data, joints[1].msgtype).header.stamp
    j = ts.deserialize_cdr(joints[1].data, joints[1].msgtype)
    assert list(j.name) == ['camera_pan'] and j.header.frame_id == 'camera'
    assert j.header.stamp.sec * 10**9 + j.header.stamp.nanosec == joints[1].timestamp_ns
    assert j.position[0] == pytest.approx(np.radians(small[0].pan_deg[1]))
    assert j.velocity[0] == pytest.approx(np.radians(small[0].pan_velocity_deg[1] * 60))
    assert np.diff([m.timestamp_ns for m in joints[:3]]).tolist() in ([16666667, 16666667],
                                                                        [16666667, 16666666])
    info = bag_info(path)
    assert info.storage == 'mcap'
    assert {t.topic: t.count for t in info.topics} == {
        '/game/presence': sum(len(x) for x in small[:2]),
        '/operator/joint_states': sum(len(x) for x in small[:2]),
        '/demonstration/marker': 4}
    assert list(iter_raw(path, topics=['/nope'])) == []
    assert all(m.topic == '/game/presence' for m in iter_raw(path, topics=['/game/presence']))


def test_readable_by_the_mcap_library(tmp_path, small):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = write_sequences(tmp_path / 'b', small[:1])
    with open(path / 'b.mcap', 'rb') as f:
        decoded = [(c.topic, m) for _, c, _, m in
                   make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert decoded[0][1].data == 'begin seq_000'
    assert sum(t == '/game/presence' for t, _ in decoded) == len(small[0])


def test_split_on_gaps_without_markers(tmp_path, small):
    src = write_sequences(tmp_path / 'b', small)
    stripped = tmp_path / 'stripped'

    def copy(tmp):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
        ts = get_typestore(Stores.ROS2_JAZZY)
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {}
            for m in iter_raw(src, topics=['/game/presence', '/operator/joint_states']):
                if m.topic not in conns:
                    conns[m.topic] = w.add_connection(m.topic, m.msgtype, typestore=ts)
                w.write(conns[m.topic], m.timestamp_ns, m.data)
    bags.atomic_bag_dir(stripped, copy)
    assert_same(small, read_sequences(stripped))  # names seq_000... as generated


def test_atomic_write_leaves_nothing_on_failure(tmp_path, small, monkeypatch):
    bad = CameraSequence(np.zeros((3, 14)), np.zeros(3), name='ok')
    original = bags._frame_times_ns
    calls = []

    def boom(*args):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError('disk full')
        return original(*args)
    monkeypatch.setattr(bags, '_frame_times_ns', boom)
    with pytest.raises(RuntimeError):
        write_sequences(tmp_path / 'b', [bad, CameraSequence(np.zeros((3, 14)), np.zeros(3),
                                                             name='ok2')])
    assert list(tmp_path.iterdir()) == []


def test_overwrite_is_explicit(tmp_path, small):
    path = write_sequences(tmp_path / 'b', small[:1])
    with pytest.raises(FileExistsError):
        write_sequences(path, small[1:2])
    write_sequences(path, small[1:2], overwrite=True)
    assert read_sequences(path)[0].name == 'seq_001'
    assert [p.name for p in tmp_path.iterdir()] == ['b']


def test_bad_input_to_writer(tmp_path, small):
    with pytest.raises(ValueError):
        write_sequences(tmp_path / 'b', [])
    with pytest.raises(ValueError):
        write_sequences(tmp_path / 'b', [small[0], CameraSequence(np.zeros((3, 5)), np.zeros(3))])
    with pytest.raises(ValueError):
        write_sequences(tmp_path / 'b', [small[0], small[0]])  # duplicate names
    with pytest.raises(ValueError):
        write_sequences(tmp_path / 'b', small, gap_s=0.1)
    assert list(tmp_path.iterdir()) == []


def test_missing_and_corrupt_bags_raise_bag_error(tmp_path, small):
    with pytest.raises(BagError, match='no such bag') as e:
        read_sequences(tmp_path / 'missing')
    assert isinstance(e.value, ValueError) and e.value.path == tmp_path / 'missing'
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='empty'):
        read_sequences(tmp_path / 'empty')
    path = write_sequences(tmp_path / 'b', small)
    (path / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n')
    with pytest.raises(BagError, match=str(path)):
        bag_info(path)
    path = write_sequences(tmp_path / 'c', small, compress=False)
    mcap = path / 'c.mcap'
    data = bytearray(mcap.read_bytes())
    data[len(data) // 3: len(data) // 3 + 4000] = b'\xff' * 4000
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=str(path)):
        read_sequences(path)
    mcap.write_bytes(b'')
    with pytest.raises(BagError):
        read_sequences(path)


def test_bundled_bags_are_the_generated_data():
    train = read_sequences(REPO / 'bags' / 'basketball_train')
    test = read_sequences(REPO / 'bags' / 'basketball_test')
    assert len(train) == len(test) == 23
    names = [s.name for s in train + test]
    assert names == [f'seq_{k:03d}' for k in range(46)]
    expected = simulate_dataset(n_sequences=46, seed=0)
    assert_same(expected[:2], train[:2])
    assert_same(expected[-1:], test[-1:])
    size = sum(f.stat().st_size for f in (REPO / 'bags').rglob('*') if f.is_file())
    assert size < 5_000_000


def write_legacy_bag(path, sequences):
    """A bag of the older layout: /game/state Float64MultiArray (no header) at the frame time."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    src = write_sequences(Path(str(path) + '-stamped'), sequences)
    T = ts.types
    layout = T['std_msgs/msg/MultiArrayLayout'](dim=[T['std_msgs/msg/MultiArrayDimension'](
        label='presence', size=14, stride=14)], data_offset=0)

    def copy(tmp):
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {}
            for m in iter_raw(src):
                topic, msgtype, data = m.topic, m.msgtype, m.data
                if topic == '/game/presence':
                    x = ts.deserialize_cdr(data, msgtype).position
                    topic, msgtype = '/game/state', 'std_msgs/msg/Float64MultiArray'
                    data = ts.serialize_cdr(T[msgtype](layout=layout, data=x), msgtype)
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
                w.write(conns[topic], m.timestamp_ns, data)
    return bags.atomic_bag_dir(path, copy)


def test_older_bags_with_unstamped_game_state_read_and_upgrade(tmp_path, small):
    from aioc_ros.data.cli import main
    old = write_legacy_bag(tmp_path / 'old', small)
    assert {t.topic for t in bag_info(old).topics} == {
        '/game/state', '/operator/joint_states', '/demonstration/marker'}
    assert_same(small, read_sequences(old))          # joined by bag time
    assert main(['upgrade', str(old), str(tmp_path / 'new')]) == 0
    new = tmp_path / 'new'
    counts = {t.topic: t.count for t in bag_info(new).topics}
    assert counts == {'/game/presence': sum(len(x) for x in small),
                      '/operator/joint_states': sum(len(x) for x in small),
                      '/demonstration/marker': 6}
    # X_t unchanged, the operator's messages copied byte for byte, joined by header stamp.
    a, b = read_sequences(old), read_sequences(new)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.game_state, y.game_state)
        np.testing.assert_array_equal(x.pan_deg, y.pan_deg)
    assert [m.data for m in iter_raw(old, ['/operator/joint_states'])] == \
        [m.data for m in iter_raw(new, ['/operator/joint_states'])]
    assert main(['upgrade', str(old), str(new)]) == 2          # exists: --force to replace


def test_bundled_bags_are_stamped():
    for name in ('basketball_train', 'basketball_test'):
        topics = {t.topic: t.msgtype for t in bag_info(REPO / 'bags' / name).topics}
        assert topics['/game/presence'] == 'sensor_msgs/msg/JointState'
        assert '/game/state' not in topics
