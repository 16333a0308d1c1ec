"""rosbag2 MCAP round trip, the bag layout of docs/CONVENTIONS.md, atomic writes, clear errors."""
from pathlib import Path

import numpy as np
import pytest

from aioc_ros.data import bags
from aioc_ros.data.bags import (BagError, bag_info, iter_raw, read_sequences,
                                write_sequences)
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.data.sequences import CameraSequence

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
    state = next(m for m in msgs if m.topic == '/game/state')
    s = ts.deserialize_cdr(state.data, state.msgtype)
    assert state.msgtype == 'std_msgs/msg/Float64MultiArray'
    assert (s.layout.dim[0].label, s.layout.dim[0].size, s.layout.dim[0].stride) == \
        ('presence', 14, 14)
    joints = [m for m in msgs if m.topic == '/operator/joint_states']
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
        '/game/state': sum(len(x) for x in small[:2]),
        '/operator/joint_states': sum(len(x) for x in small[:2]),
        '/demonstration/marker': 4}
    assert list(iter_raw(path, topics=['/nope'])) == []
    assert all(m.topic == '/game/state' for m in iter_raw(path, topics=['/game/state']))


def test_readable_by_the_mcap_library(tmp_path, small):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = write_sequences(tmp_path / 'b', small[:1])
    with open(path / 'b.mcap', 'rb') as f:
        decoded = [(c.topic, m) for _, c, _, m in
                   make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert decoded[0][1].data == 'begin seq_000'
    assert sum(t == '/game/state' for t, _ in decoded) == len(small[0])


def test_split_on_gaps_without_markers(tmp_path, small):
    src = write_sequences(tmp_path / 'b', small)
    stripped = tmp_path / 'stripped'

    def copy(tmp):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
        ts = get_typestore(Stores.ROS2_JAZZY)
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {}
            for m in iter_raw(src, topics=['/game/state', '/operator/joint_states']):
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
