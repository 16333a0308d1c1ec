"""A learner that runs for days, without ROS: the journal's budget and compaction, the start-up
that reads the learning set only, a full disk (ENOSPC), an unwritable state folder, and
sequences cut where the clock jumps back or at max_sequence_s."""
import contextlib
import errno
import os
import subprocess

import numpy as np
import pytest

from aioc_ros.online import Journal, ModelStore, OnlineAIOC, journal_folder
from aioc_ros.online import store as store_module
from aioc_ros.online.store import StateFolderError, check_state_folder
from aioc_ros.tasks import camera
from test_online_journal import _config
from test_online_learner import FR, _sequence


def _names(on):
    return [s.name for s in on.learner.sequences]


def _stream(on, stamps, recv0=0.0, pan=1.0):
    """Frames at ``stamps`` (header time), received 1/FR apart from ``recv0``."""
    x = np.full(14, 0.5)
    recv = recv0
    for k, t in enumerate(stamps):
        on.on_game_state(x + 0.01 * (k % 7), recv)
        on.on_operator(float(t), pan + 0.1 * np.sin(k / 9), recv)
        recv += 1 / FR
    return recv


# -- budget, compaction, index ------------------------------------------------------------

def _filled_journal(folder, n, segment_entries=4):
    j = Journal(folder, max_bytes=10 ** 9, segment_entries=segment_entries)
    for i in range(n):
        j.append(_sequence(40, i, f's{i:02d}'))
    return j


def test_compaction_archives_only_learned_entries_outside_the_learning_set(tmp_path):
    folder = str(tmp_path / 'j')
    j = _filled_journal(folder, 20)
    live_mb = j.bytes
    # Learning set: ids 15..20; learned through 17 (18..20 not yet learned).
    done = j.compact(protected_from=15, learned_through=17)
    assert done['archived'] == 12 and done['removed'] == 0      # 3 segments of 4: ids 1..12
    assert sorted(os.listdir(os.path.join(folder, 'archive'))) == [
        '00000001-00000004_4.npz', '00000005-00000008_4.npz', '00000009-00000012_4.npz']
    assert j.live_entries == 8 and j.entries == 20 and j.bytes < live_mb
    # Every entry still reads back, archived or live, with its data.
    for i in (1, 6, 12, 13, 20):
        seq = j.read(i).sequence
        assert seq.name == f's{i - 1:02d}'
        np.testing.assert_array_equal(seq.pan_deg, _sequence(40, i - 1, '').pan_deg)
    # A restart finds the same index from the file names.
    again = Journal(folder)
    assert again.ids() == list(range(1, 21)) and again.next_id == 21


def test_over_budget_the_oldest_segments_go_and_nothing_protected(tmp_path):
    folder = str(tmp_path / 'j')
    j = _filled_journal(folder, 30)
    j.max_bytes = 1          # far below what the protected entries alone take
    done = j.compact(protected_from=25, learned_through=27)
    assert done['archived'] == 24 and done['removed'] == 24      # every segment removed
    assert j.ids() == list(range(25, 31))                         # learning set and unlearned
    assert j.over_budget and j.removed == 24
    # With room for some segments, the newest stay.
    k = _filled_journal(str(tmp_path / 'k'), 30)
    k.compact(protected_from=25, learned_through=30)
    seg = sorted(os.listdir(os.path.join(k.archive)))
    sizes = [os.path.getsize(os.path.join(k.archive, f)) for f in seg]
    live = k.bytes - sum(sizes)
    k.max_bytes = live + sum(sizes[-2:])                          # room for the last two
    k.compact(protected_from=25, learned_through=30)
    assert k.ids() == list(range(17, 31)) and not k.over_budget and k.bytes <= k.max_bytes


def test_a_compaction_interrupted_after_the_rename_is_finished_at_start(tmp_path):
    folder = str(tmp_path / 'j')
    j = _filled_journal(folder, 10)
    j.compact(protected_from=9, learned_through=10)
    # The kill came after the segment's rename, before the live copies were deleted.
    for i in range(1, 5):
        Journal(str(tmp_path / 'copy')).append(_sequence(40, i - 1, f's{i - 1:02d}'))
    for i in range(1, 5):
        os.replace(os.path.join(tmp_path, 'copy', f'{i:08d}.npz'),
                   os.path.join(folder, f'{i:08d}.npz'))
    again = Journal(folder)
    assert again.ids() == list(range(1, 11))
    assert not os.path.exists(os.path.join(folder, '00000001.npz'))


def _small_journal_node(path):
    """A node keeping 3 demonstrations, journal segments of 2 entries, one demonstration
    learned; and the bytes that one took in the journal."""
    on = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    on.journal.segment_entries = 2
    before = on.journal.bytes
    on.learn(_sequence(40, 0, 's00'))
    return on, on.journal.bytes - before



def test_the_node_journal_stays_within_budget_and_restarts_with_every_learned_set(tmp_path):
    path = tmp_path / 'learner.npz'
    on, one = _small_journal_node(path)
    on.set_journal_budget(6.5 * one / 1e6)       # the learning set and a few segments
    for i in range(1, 12):
        on.learn(_sequence(40, i, f's{i:02d}'))
        assert _names(on) == [f's{k:02d}' for k in range(max(0, i - 2), i + 1)]
        ids = on.journal.ids()
        assert set(on.learner.entry_ids) <= set(ids)             # the learning set is kept
    st = on.status()
    assert st['journal_mb'] <= st['journal_max_mb'] and st['journal_removed'] > 0
    assert st['journal_archived'] > 0 and not st['journal_over_budget']
    again = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    assert _names(again) == ['s09', 's10', 's11'] and again.relearn_pending == 0


def test_demonstrations_journaled_between_updates_keep_the_journal_within_budget(tmp_path):
    """Entries accepted while an update runs are protected (not learned): the oldest segments
    make room for them when they are written, not only at the next compaction."""
    path = tmp_path / 'learner.npz'
    on, one = _small_journal_node(path)
    for i in range(1, 9):
        on.learn(_sequence(40, i, f's{i:02d}'))
    on.set_journal_budget(7.5 * one / 1e6)       # the learning set, some segments, some room
    on.compact_journal()
    assert on.journal.archived_entries > 0 and on.journal.bytes <= on.journal.max_bytes
    before = on.journal.ids()
    for i in range(9, 12):                        # accepted, not learned yet
        assert on.journal_sequence(_sequence(40, i, f's{i:02d}')) is not None
        assert on.journal.bytes <= on.journal.max_bytes
    st = on.status()
    assert st['journal_removed'] > 0 and st['journal_mb'] <= st['journal_max_mb']
    kept = on.journal.ids()
    assert set(on.learner.entry_ids) <= set(kept)                 # the learning set
    assert kept[-3:] == [before[-1] + k for k in (1, 2, 3)]       # and the unlearned ones


def test_start_up_reads_the_learning_set_and_what_is_not_learned_only(tmp_path, monkeypatch):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    for i in range(8):
        on.learn(_sequence(40, i, f's{i}'))
    # An entry written after the last update (a crash before it) is not learned yet.
    on.journal_sequence(_sequence(40, 8, 's8'))
    folder = journal_folder(str(path))
    with open(os.path.join(folder, '00000002.npz'), 'wb') as f:
        f.write(b'not an npz')                                    # old, damaged, not read
    read = []
    original = Journal._live_arrays

    def counting(self, entry_id):
        read.append(entry_id)
        return original(self, entry_id)
    monkeypatch.setattr(Journal, '_live_arrays', counting)
    again = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    assert sorted(set(read)) == [7, 8, 9]
    assert _names(again) == ['s6', 's7', 's8'] and again.relearn_pending == 1
    assert again.journal_counts['set_aside'] == 0                 # the damaged one untouched
    assert again.status()['demonstrations_dropped'] == 6
    # A damaged entry in the learning set is set aside and the next older one takes its place.
    with open(os.path.join(folder, '00000008.npz'), 'wb') as f:
        f.write(b'not an npz')
    third = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    assert _names(third) == ['s5', 's6', 's8'] and third.journal_counts['set_aside'] == 1


# -- a full disk --------------------------------------------------------------------------

class _DiskFull:
    """np.savez in the store that writes part of the file and then fails as a full disk."""

    def __init__(self, monkeypatch):
        self.full = False
        real = np.savez

        def savez(fh, **arrays):
            if self.full:
                fh.write(b'PK\x03\x04 half a file')
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real(fh, **arrays)
        monkeypatch.setattr(store_module.np, 'savez', savez)


def _no_partial_files(root):
    return [os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs
            if f.endswith('.tmp') or 'corrupt' in f]


def test_a_full_disk_keeps_demonstrations_in_memory_and_writes_them_when_space_returns(
        tmp_path, monkeypatch):
    path = tmp_path / 'learner.npz'
    disk = _DiskFull(monkeypatch)
    on = OnlineAIOC(_config(), state_file=str(path))
    on.learn(_sequence(40, 0, 'a'))
    saved = ModelStore(str(path)).load(camera.FEATURE_NAMES)
    disk.full = True
    acknowledged = ['a']
    for name, k in (('b', 1), ('c', 2)):
        seq = _sequence(40, k, name)
        assert on.journal_sequence(seq) is None                  # not on disk
        acknowledged.append(name)
        on.learn(seq)                                            # learned from memory
    st = on.status()
    assert 'ENOSPC' in st['disk_error'] and st['journal_unwritten'] == 2
    assert on.persistence['status'] == 'save_failed' and on.save_pending
    assert st['rejected/demonstration/journal_failed'] >= 2
    assert _no_partial_files(tmp_path) == []                     # nothing half written
    model = ModelStore(str(path)).load(camera.FEATURE_NAMES)     # the old file, whole
    assert model.updates == saved.updates == 1
    assert not on.retry_writes()                                 # still full
    disk.full = False
    assert on.retry_writes()
    st = on.status()
    assert st['disk_error'] == '' and st['journal_unwritten'] == 0 and not on.save_pending
    assert ModelStore(str(path)).load(camera.FEATURE_NAMES).updates == 3
    again = OnlineAIOC(_config(), state_file=str(path))
    assert _names(again) == acknowledged


@contextlib.contextmanager
def _tmpfs(mnt, options):
    """A tmpfs of our own at ``mnt`` (skips when mount refuses), unmounted afterwards."""
    mnt.mkdir()
    if subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip('mount -t tmpfs refused here')
    try:
        yield mnt
    finally:
        subprocess.run(['umount', '-l', str(mnt)])


@pytest.mark.skipif(os.geteuid() != 0, reason='mounting a tmpfs needs root')
def test_a_real_full_tmpfs_loses_no_acknowledged_demonstration(tmp_path):
    with _tmpfs(tmp_path / 'small', 'size=256k') as mnt:
        path = mnt / 'learner.npz'
        on = OnlineAIOC(_config(max_demonstrations=100), state_file=str(path))
        on.set_journal_budget(0)
        names = []
        for k in range(60):                     # about 7 kB each: the disk fills
            seq = _sequence(40, k, f'f{k:02d}')
            on.journal_sequence(seq)
            names.append(seq.name)
            on.learn(seq)
            if on.unwritten >= 3:
                break
        assert on.unwritten >= 3 and 'ENOSPC' in on.status()['disk_error']
        assert _no_partial_files(mnt) == []
        # Space returns (the operator deletes something): everything is written.
        (mnt / 'ballast').write_bytes(b'')
        subprocess.run(['mount', '-o', 'remount,size=4m', str(mnt)], check=True)
        assert on.retry_writes()
        again = OnlineAIOC(_config(max_demonstrations=100), state_file=str(path))
        assert _names(again) == names


# -- an unwritable state folder -----------------------------------------------------------

def test_an_unwritable_state_folder_is_refused_with_the_reason(tmp_path, monkeypatch):
    check_state_folder(str(tmp_path / 'new' / 'learner.npz'))     # made, written: fine
    (tmp_path / 'a_file').write_text('')
    with pytest.raises(StateFolderError, match='cannot write in .*a_file'):
        check_state_folder(str(tmp_path / 'a_file' / 'learner.npz'))

    def read_only(*a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))
    monkeypatch.setattr(store_module.tempfile, 'mkstemp', read_only)
    with pytest.raises(StateFolderError, match="Read-only file system.*state_file:=''"):
        check_state_folder(str(tmp_path / 'learner.npz'))


@pytest.mark.skipif(os.geteuid() != 0, reason='a read-only mount needs root')
def test_a_read_only_mount_is_refused(tmp_path):
    with _tmpfs(tmp_path / 'ro', 'ro,size=64k') as mnt:
        with pytest.raises(StateFolderError, match='Read-only file system'):
            check_state_folder(str(mnt / 'learner.npz'))


# -- clocks that jump, sequences that never end -------------------------------------------

def test_a_clock_that_jumps_back_cuts_the_sequence_and_nothing_mixes(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    loop = 100.0 + np.arange(60) / FR
    recv = _stream(on, loop, 0.0, pan=2.0)          # the bag's first pass
    recv = _stream(on, loop, recv, pan=-2.0)        # it loops at once: no silence
    done = on.finished_sequences(recv + 5.0)
    assert on.demonstrations.clock_jumps_cut == 1
    assert [len(s) for s in done] == [60, 59]       # the jump's first frame is refused
    assert np.all(done[0].pan_deg > 0) and np.all(done[1].pan_deg < 0)
    assert on.rejections.snapshot() == {'operator/timestamp_backwards': 1}
    for s in done:
        on.journal_sequence(s)
    on.learn(done)
    again = OnlineAIOC(_config(), state_file=str(path))
    assert _names(again) == [s.name for s in done]
    assert [len(s) for s in again.learner.sequences] == [60, 59]


def test_a_single_stamp_out_of_order_is_refused_without_a_cut():
    on = OnlineAIOC(_config())
    stamps = list(100.0 + np.arange(40) / FR)
    stamps.insert(20, 50.0)                          # one stray frame, far back
    _stream(on, stamps)
    done = on.finished_sequences(100.0)
    assert on.demonstrations.clock_jumps_cut == 0 and [len(s) for s in done] == [40]
    assert on.rejections.snapshot() == {'operator/timestamp_backwards': 1}


def test_a_sequence_longer_than_max_sequence_s_is_cut_and_counted():
    on = OnlineAIOC(_config(max_sequence_s=1.0, min_frames=10))
    recv = _stream(on, 10.0 + np.arange(150) / FR)   # 2.5 s without markers or gaps
    done = on.finished_sequences(recv + 5.0)
    assert [len(s) for s in done] == [61, 61, 28]
    assert on.demonstrations.long_sequences_cut == 2
    assert on.status()['long_sequences_cut'] == 2
    assert all(s.name.startswith(done[0].name) for s in done)
