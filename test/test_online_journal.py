"""aioc_ros.online persistence without ROS: the journal of demonstrations, the model file, the
old format's migration, the drop policy, and the update process ending with its parent."""
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from aioc_ros.online import (Journal, LearnerConfig, ModelStore, OnlineAIOC, STATE_FORMAT,
                             journal_folder)
from aioc_ros.online.schedule import chosen_part
from aioc_ros.tasks import camera
from test_online_learner import FR, _feed, _sequence


def _config(**kw):
    # Fixed settings: selection (test_online_selection.py) would replace them and slow each update.
    base = dict(horizon=12, update_method='subgradient', steps_per_demonstration=1,
                batch_size=2, min_frames=10, game_state_window=1, lp_bound=10.0,
                game_forecast='hold')
    base.update(kw)
    return LearnerConfig(**base)


def _entries(folder):
    return sorted(f for f in os.listdir(folder) if f.endswith('.npz'))


def test_a_closed_sequence_is_journaled_before_any_update_and_relearned_after_a_crash(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    a, b = _sequence(40, 1, 'a'), _sequence(45, 2, 'b')
    t = _feed(on, a, 0.0)
    done = on.finished_sequences(t + 1.0)
    assert [s.name for s in done] == ['a']
    # Durable at once: on disk before learn() has run, and no model file yet.
    folder = journal_folder(str(path))
    assert _entries(folder) == ['00000001.npz'] and not path.exists()
    assert on.journal_sequence(done[0]) == 1             # the same entry, not a second one
    on.learn(done)
    assert path.exists() and _entries(folder) == ['00000001.npz']
    # b closes and is journaled; the node dies before the update that would learn it.
    t = _feed(on, b, t + 2.0)
    (b_seq,) = on.finished_sequences(t + 1.0)
    w_saved = on.learner.current_weights()
    again = OnlineAIOC(_config(), state_file=str(path))
    assert again.persistence['status'] == 'loaded'
    assert [s.name for s in again.learner.sequences] == ['a', 'b']
    np.testing.assert_array_equal(again.learner.sequences[1].pan_deg, b_seq.pan_deg)
    np.testing.assert_array_equal(again.learner.sequences[1].game_state, b_seq.game_state)
    np.testing.assert_array_equal(again.learner.current_weights(), w_saved)
    assert again.relearn_pending == 1 and again.learned_through == 1
    assert again.status()['journal'] == '2 loaded, 0 relearned, 0 set aside, 1 to relearn'
    report = again.relearn()
    assert report is not None and again.learner.updates == 2
    assert again.status()['journal'] == '2 loaded, 1 relearned, 0 set aside'
    assert again.relearn() is None                       # nothing left to relearn
    third = OnlineAIOC(_config(), state_file=str(path))
    assert third.relearn_pending == 0 and third.learned_through == 2


def test_a_sequence_learned_directly_is_journaled_too(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    on.learn([_sequence(40, 1, 'one'), _sequence(41, 2, 'two')])
    assert _entries(journal_folder(str(path))) == ['00000001.npz', '00000002.npz']
    again = OnlineAIOC(_config(), state_file=str(path))
    assert [s.name for s in again.learner.sequences] == ['one', 'two']
    assert again.relearn_pending == 0


def test_corrupt_and_half_written_entries_are_set_aside_and_the_rest_loads(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    for i in range(4):
        on.learn(_sequence(40, i, f's{i}'))
    folder = journal_folder(str(path))
    with open(os.path.join(folder, '00000002.npz'), 'r+b') as fh:     # a torn write
        fh.truncate(100)
    with open(os.path.join(folder, '00000003.npz'), 'wb') as fh:
        fh.write(b'garbage')
    with open(os.path.join(folder, '.00000005.npz.abc.tmp'), 'wb') as fh:  # killed mid-write
        fh.write(b'PK\x03\x04')
    again = OnlineAIOC(_config(), state_file=str(path))
    assert [s.name for s in again.learner.sequences] == ['s0', 's3']
    assert again.journal_counts == {'loaded': 2, 'relearned': 0, 'set_aside': 3}
    assert len(again.load_messages) == 3
    assert {level for level, _ in again.load_messages} == {'error'}
    assert any('00000002.npz' in m and 'moved to' in m for _, m in again.load_messages)
    aside = sorted(f for f in os.listdir(folder) if '.corrupt-' in f)
    assert len(aside) == 3 and aside[0].startswith('.00000005.npz')
    assert again.status()['journal_set_aside'] == 3
    # Ids are never reused, so the model's "learned through" still means what it says.
    again.learn(_sequence(40, 9, 'new'))
    assert '00000006.npz' in _entries(folder)
    third = OnlineAIOC(_config(), state_file=str(path))
    assert [s.name for s in third.learner.sequences] == ['s0', 's3', 'new']
    assert third.journal_counts['set_aside'] == 0


def test_model_file_holds_settings_verbatim_and_stays_small(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    settings = {'game_state_window': 30, 'chosen_by': 'validation', 'scores': [1.5, 2.25],
                'nested': {'a': None, 'b': True}}
    on.learner.settings = dict(settings)
    on.learn(_sequence(40, 1, 'a'))
    size_1 = path.stat().st_size
    for i in range(2, 6):
        on.learn(_sequence(60, i, f's{i}'))
    assert path.stat().st_size == size_1          # the model does not grow with the set
    again = OnlineAIOC(_config(), state_file=str(path))
    # (with the schedule's own bookkeeping: 'fitted_on', the count the last fit was made on)
    assert chosen_part(again.learner.settings) == settings
    assert again.learner.settings['fitted_on'] == 5
    model = ModelStore(str(path)).load(camera.FEATURE_NAMES)
    assert model.updates == 5 and model.learned_through == 5
    np.testing.assert_array_equal(model.accumulator, on.learner.accumulator)
    on.learner.settings = {'bad': object()}       # not JSON: refused, not saved half-way
    with pytest.raises(TypeError):
        on.save()
    assert chosen_part(ModelStore(str(path)).load(camera.FEATURE_NAMES).settings) == settings


def test_max_demonstrations_drops_the_oldest_from_the_learning_set_not_from_the_journal(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    for i in range(5):
        on.learn(_sequence(40, i, f's{i}'))
    assert [s.name for s in on.learner.sequences] == ['s2', 's3', 's4']
    st = on.status()
    assert st['demonstrations'] == 3 and st['demonstrations_dropped'] == 2
    assert st['journal_entries'] == 5 and st['max_demonstrations'] == 3
    assert len(_entries(journal_folder(str(path)))) == 5
    again = OnlineAIOC(_config(max_demonstrations=3), state_file=str(path))
    assert [s.name for s in again.learner.sequences] == ['s2', 's3', 's4']
    assert again.status()['demonstrations_dropped'] == 2 and again.relearn_pending == 0
    # A larger set later takes the older ones back from the journal.
    wider = OnlineAIOC(_config(max_demonstrations=10), state_file=str(path))
    assert [s.name for s in wider.learner.sequences] == [f's{i}' for i in range(5)]


def _write_old_state(path, seqs, w):
    K = len(camera.FEATURE_NAMES)
    np.savez(path, format=np.asarray(STATE_FORMAT), feature_names=np.asarray(camera.FEATURE_NAMES),
             weights=w, accumulator=np.full(K, 0.5), updates=np.asarray(7),
             lengths=np.asarray([len(s) for s in seqs]),
             game_state=np.concatenate([s.game_state for s in seqs]),
             pan_deg=np.concatenate([s.pan_deg for s in seqs]),
             names=np.asarray([s.name for s in seqs]), rates=np.full(len(seqs), FR))


def test_old_single_file_state_is_migrated_into_the_journal_once(tmp_path):
    path = tmp_path / 'learner.npz'
    seqs = [_sequence(40, i, f'old{i}') for i in range(3)]
    w = np.linspace(-1, 1, len(camera.FEATURE_NAMES))
    _write_old_state(path, seqs, w)
    on = OnlineAIOC(_config(), state_file=str(path))
    assert on.persistence['status'] == 'migrated'
    assert [level for level, m in on.load_messages if 'migrated' in m] == ['info']
    assert [s.name for s in on.learner.sequences] == ['old0', 'old1', 'old2']
    np.testing.assert_array_equal(on.learner.current_weights(), w)
    assert on.learner.updates == 7 and on.relearn_pending == 0
    assert len(_entries(journal_folder(str(path)))) == 3
    again = OnlineAIOC(_config(), state_file=str(path))     # a model file now: no second time
    assert again.persistence['status'] == 'loaded' and again.journal_counts['loaded'] == 3
    assert len(_entries(journal_folder(str(path)))) == 3


def test_a_migration_interrupted_by_a_crash_resumes_without_duplicates(tmp_path):
    path = tmp_path / 'learner.npz'
    seqs = [_sequence(40, i, f'old{i}') for i in range(3)]
    _write_old_state(path, seqs, np.zeros(len(camera.FEATURE_NAMES)))
    # The crash came after two entries were journaled, before the model replaced the old file.
    j = Journal(journal_folder(str(path)))
    j.append(seqs[0], source='migrated:0')
    j.append(seqs[1], source='migrated:1')
    on = OnlineAIOC(_config(), state_file=str(path))
    assert on.persistence['status'] == 'migrated'
    assert [s.name for s in on.learner.sequences] == ['old0', 'old1', 'old2']
    assert len(_entries(journal_folder(str(path)))) == 3


_PARENT = textwrap.dedent('''
    import multiprocessing, os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from aioc_ros.online import update_process as up
    if sys.argv[1] == 'watchdog':
        up.PR_SET_PDEATHSIG = 0        # an invalid prctl option: only the watchdog is left
    ex = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn'),
                             initializer=up.update_process_init, initargs=(os.getpid(),))
    print(ex.submit(os.getpid).result(), flush=True)
    time.sleep(600)
''')


@pytest.mark.parametrize('mode', ['prctl', 'watchdog'])
def test_update_process_ends_when_its_parent_is_killed(mode):
    import psutil  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)
    parent = subprocess.Popen([sys.executable, '-c', _PARENT, mode], stdout=subprocess.PIPE,
                              text=True)
    try:
        child = psutil.Process(int(parent.stdout.readline()))
        # Ten steps nicer than its parent (capped at 19: the suite itself may run niced).
        assert child.ppid() == parent.pid and child.nice() == min(19, os.nice(0) + 10)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        gone, alive = psutil.wait_procs([child], timeout=15)
        assert not alive, f'update process {child.pid} outlived its parent ({mode})'
    finally:
        if parent.poll() is None:
            parent.kill()


def test_leftover_model_temporaries_are_removed_and_a_failed_journal_write_is_counted(tmp_path):
    path = tmp_path / 'learner.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    on.learn(_sequence(40, 1, 'a'))
    (tmp_path / '.learner.npz.x1y2.tmp').write_bytes(b'PK')      # a save the kill interrupted
    again = OnlineAIOC(_config(), state_file=str(path))
    assert not list(tmp_path.glob('.learner.npz.*.tmp'))
    assert again.persistence['status'] == 'loaded'
    (tmp_path / 'not_a_folder').write_text('')
    again.journal.folder = str(tmp_path / 'not_a_folder' / 'journal')   # cannot be written
    assert again.journal_sequence(_sequence(40, 2, 'b')) is None
    assert again.rejections.snapshot() == {'demonstration/journal_failed': 1}


def test_warm_starts_are_kept_for_the_newest_demonstrations_only():
    from aioc_ros.online.learner import WARM_STARTS_KEPT
    on = OnlineAIOC(_config(batch_size=3))
    for i in range(WARM_STARTS_KEPT + 6):
        on.learn(_sequence(30, i, f's{i}'))
    kept = [i for i, s in enumerate(on.learner._sets) if s is not None]
    n = len(on.learner.sequences)
    assert kept and all(i >= n - WARM_STARTS_KEPT for i in kept)     # memory flat over a run
