"""read_demonstrations says what is wrong with a bag it cannot use (users' own data)."""
import numpy as np
import pytest

from aioc_ros.data import bags
from aioc_ros.data.bags import BagError, iter_raw, read_demonstrations, write_sequences
from aioc_ros.tasks.camera.sequences import CameraSequence


def _seqs(n=3, frames=20, width=14, seed=0):
    rng = np.random.default_rng(seed)
    return [CameraSequence(rng.random((frames, width)) / 10, rng.uniform(-20, 20, frames),
                           name=f'seq_{k:03d}') for k in range(n)]


def _copy(src, dst, *, keep=lambda m: True, edit=None, stamp=None):
    """A copy of bag src with messages dropped, decoded-and-edited or re-stamped."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    messages = list(iter_raw(src))

    def write(tmp):
        with Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {}
            for k, m in enumerate(messages):
                if not keep(m):
                    continue
                if m.topic not in conns:
                    conns[m.topic] = w.add_connection(m.topic, m.msgtype, typestore=ts)
                data = m.data
                if edit is not None:
                    msg = edit(m, ts.deserialize_cdr(m.data, m.msgtype))
                    data = ts.serialize_cdr(msg, m.msgtype)
                w.write(conns[m.topic], stamp(k, m) if stamp else m.timestamp_ns, data)
    return bags.atomic_bag_dir(dst, write)


@pytest.fixture
def good(tmp_path):
    return write_sequences(tmp_path / 'good', _seqs())


def test_a_good_bag_reads(good):
    seqs = read_demonstrations(good, min_sequences=3, role='training')
    assert [s.name for s in seqs] == ['seq_000', 'seq_001', 'seq_002']


def test_missing_and_empty(tmp_path, good):
    with pytest.raises(BagError, match='no such bag'):
        read_demonstrations(tmp_path / 'nowhere')
    empty = _copy(good, tmp_path / 'empty', keep=lambda m: False)
    with pytest.raises(BagError, match='empty bag'):
        read_demonstrations(empty)


def test_missing_topics_are_named(tmp_path, good):
    only_x = _copy(good, tmp_path / 'x', keep=lambda m: m.topic != '/operator/joint_states')
    with pytest.raises(BagError, match=r'missing topic\(s\) /operator/joint_states.*it has '
                                       r'/demonstration/marker \(6\), /game/presence \(60\)'):
        read_demonstrations(only_x)


def test_no_markers_and_no_gaps(tmp_path, good):
    # Drop the markers and close the 1 s gaps: one unbroken stream at 60 Hz.
    frames = {}

    def stamp(k, m):
        # Both topics of one frame share a stamp; number the frames in order.
        return frames.setdefault(m.timestamp_ns, 10**9 + len(frames) * 16_666_667)
    stream = _copy(good, tmp_path / 'stream', keep=lambda m: m.topic != '/demonstration/marker',
                   stamp=stamp)
    with pytest.raises(BagError, match='cannot cut into demonstrations: no /demonstration/marker'):
        read_demonstrations(stream)
    # Gaps alone are enough to cut on.
    gaps = _copy(good, tmp_path / 'gaps', keep=lambda m: m.topic != '/demonstration/marker')
    assert len(read_demonstrations(gaps)) == 3


def test_too_few_sequences(good):
    with pytest.raises(BagError, match=r'3 sequence\(s\); training needs at least 4'):
        read_demonstrations(good, min_sequences=4, role='training')


def test_wrong_sizes(tmp_path):
    narrow = write_sequences(tmp_path / 'n', _seqs(width=12))
    with pytest.raises(BagError, match='12 values per message; the camera task needs 14'):
        read_demonstrations(narrow)
    short = write_sequences(tmp_path / 's', _seqs(frames=1))
    with pytest.raises(BagError, match='seq_000: 1 frame; a demonstration needs at least 2'):
        read_demonstrations(short)


@pytest.mark.parametrize('topic, what', [('/game/presence', 'game state'),
                                         ('/operator/joint_states', 'pan')])
def test_non_finite_values(tmp_path, good, topic, what):
    seen = []

    def poison(m, msg):
        if m.topic == topic:
            seen.append(m)
            if len(seen) == 25:       # frame 4 of the second sequence
                if topic == '/game/presence':
                    msg.position = np.where(np.arange(msg.position.size) == 3, np.nan,
                                            msg.position)
                else:
                    msg.position = np.array([np.nan])
        return msg
    bad = _copy(good, tmp_path / 'bad', edit=poison)
    with pytest.raises(BagError, match=f'seq_001: non-finite {what} .* at frame 4 of 20'):
        read_demonstrations(bad)
