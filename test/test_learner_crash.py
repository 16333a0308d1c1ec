"""The learner node killed at random moments: every demonstration it accepted is back after the
restart, the state always loads, no process of the node is left, no traceback.

A process test over DDS on localhost (domains 62-64; learner node tests use 50-69). This process
streams short demonstrations to ``python -m aioc_ros.nodes.learner`` and SIGKILLs it at a random
moment after streaming starts: while frames arrive, while an update runs (in the update process
with ``update_method: lp``, in the learning thread with ``subgradient``), while the journal or
the model is written. "Accepted" is what the node reported before the kill: its ``accepted
<name> ...: journal entry <id>`` log lines, written once the entry is on disk.
"""
import os
import random
import re
import signal
import threading
import time

import numpy as np
import pytest

import rclpy  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)
import psutil  # noqa: F401  (ros/dev extras, installed by test.sh: missing, it fails, not skips)

import msg_adapters as ma  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

from aioc_ros.experiments.replay import start_learner, stop, wait_for_log, wait_until  # noqa: E402
from aioc_ros.nodes.background import BackgroundNode  # noqa: E402
from aioc_ros.nodes.learner import QOS_INPUT, QOS_MARKER  # noqa: E402
from aioc_ros.online import Journal, ModelStore, journal_folder  # noqa: E402
from aioc_ros.tasks import camera  # noqa: E402

pytestmark = pytest.mark.ros
DOMAIN = 64
FRAMES = 30
ACCEPTED = re.compile(r'accepted (\S+) \((\d+) frames\): journal entry (\d+)')
LOADED = re.compile(r'state \w+: journal: (\d+) loaded, (\d+) relearned, (\d+) set aside'
                    r'(?:, (\d+) to relearn)?')


class _Operator(BackgroundNode):
    """Streams demonstrations (markers, game state, operator pan) and remembers what it sent."""

    def __init__(self, domain):
        super().__init__('test_operator', domain)
        n = self.node
        self.game = n.create_publisher(Float64MultiArray, '/game/state', QOS_INPUT)
        self.operator = n.create_publisher(JointState, '/operator/joint_states', QOS_INPUT)
        self.marker = n.create_publisher(String, '/demonstration/marker', QOS_MARKER)
        self.sent = []           # every pan (deg) sent, in order
        self.stamp = 1000.0
        self.start()

    def subscribers(self) -> set:
        """Endpoint ids of every subscription on the three topics (the graph's view)."""
        return {bytes(i.endpoint_gid) for p in (self.game, self.operator, self.marker)
                for i in self.node.get_subscriptions_info_by_topic(p.topic_name)}

    def matched(self, stale: frozenset = frozenset()) -> bool:
        """A subscription other than ``stale`` on each topic. A SIGKILLed node's
        subscriptions stay matched until its DDS lease runs out (it never said goodbye), so a
        count >= 1 was true at once after a restart and the stream went to the dead node for
        seconds (a whole cycle accepted nothing in one run)."""
        return all(any(bytes(i.endpoint_gid) not in stale
                       for i in self.node.get_subscriptions_info_by_topic(p.topic_name))
                   and p.get_subscription_count() >= 1
                   for p in (self.game, self.operator, self.marker))

    def stream(self, prefix, stop_event, rng):
        k = 0
        while not stop_event.is_set():
            name = f'{prefix}_{k:03d}'
            pan = np.clip(np.cumsum(rng.normal(0, 0.7, FRAMES)), -25, 25).round(3)
            x = np.clip(0.5 + np.cumsum(rng.normal(0, 0.03, (FRAMES, 14)), axis=0), 0, 1)
            self.sent.extend(pan)
            self.marker.publish(String(data=f'begin {name}'))
            for j in range(FRAMES):
                self.game.publish(ma.game_state_to_msg(x[j]))
                self.operator.publish(ma.joint_state_from_pan(float(pan[j]), 0.0, self.stamp))
                self.stamp += 1 / 60
                time.sleep(0.002)
            self.marker.publish(String(data=f'end {name}'))
            self.stamp += 2.0
            k += 1
            stop_event.wait(0.08)


def _journal_on_disk(folder):
    """entry id -> (name, pan) of every entry that reads, live or in the journal's archive
    segments, and how many files do not (read-only)."""
    j = Journal(folder)
    good, bad = {}, 0
    for i in j.ids():
        try:
            e = j.read(i)
        except ValueError:
            bad += 1
            continue
        good[e.id] = (e.sequence.name, e.sequence.pan_deg)
    for f in os.listdir(folder):
        if f.startswith('.') and f.endswith('.tmp'):
            bad += 1              # a write the kill interrupted (never reported as accepted)
    return good, bad


def _live(folder, ids):
    """Those of ``ids`` whose entry is a live file (not archived)."""
    return [i for i in ids if os.path.exists(os.path.join(folder, f'{i:08d}.npz'))]


def _was_sent(pan, sent):
    """``pan`` is a run of consecutive frames of what was sent (the topics are not ordered with
    each other, so a sequence's first or last frames may belong to its neighbour)."""
    sent = np.asarray(sent)
    for i in np.flatnonzero(np.isclose(sent, pan[0], atol=1e-9)):
        if i + len(pan) <= len(sent) and np.allclose(sent[i:i + len(pan)], pan, atol=1e-9):
            return True
    return False


def _learned_through(state) -> int:
    return ModelStore(str(state)).load(camera.FEATURE_NAMES).learned_through \
        if state.exists() else 0


def _loaded(state, good_ids, learning_set):
    """Entries a start reads (the journal's index, then only these): the newest
    ``learning_set`` and every one the saved model has not learned."""
    learned = _learned_through(state)
    ids = sorted(good_ids)
    return len(set(ids[-learning_set:]) | {i for i in ids if i > learned})


def _pending(state, good_ids, learning_set):
    """Entries the saved model has not learned that the restart must relearn: those among the
    newest ``learning_set`` (max_demonstrations; older ones leave the learning set by the
    documented drop policy and stay in the journal)."""
    learned = _learned_through(state)
    return sum(1 for i in sorted(good_ids)[-learning_set:] if i > learned)


def _kill_cycles(tmp_path, kills, seed):
    rng = random.Random(seed)
    data_rng = np.random.default_rng(seed)
    state = tmp_path / 'learner.npz'
    folder = journal_folder(str(state))
    # The three selectable settings fixed (at the node's values before a selection): with
    # 'auto', every restart's relearn began with a validation selection (24 fits, 10-60 CPU-s
    # here) in the update process, which runs at nice 10 by design -- on a loaded machine it
    # got 0.2 CPU-s per second and the last relearn overran its 300 s wait (2 failures in 17
    # runs, both with four suites side by side). What is tested here is the journal and the
    # restart, not the selection (test_online_selection.py).
    params = {'state_file': str(state), 'min_frames': 10, 'max_demonstrations': 40,
              'horizon': 12, 'diagnostics_period': 0.2, 'lp_max_iter': 30,
              'game_state_window': 1, 'lp_bound': 10.0, 'game_forecast': 'hold'}
    operator = _Operator(DOMAIN)
    accepted = {}             # entry id -> (name, frames), as the node reported before a kill
    logs, moments, with_update_process, model_saves_cut, journal_writes_cut = [], [], 0, 0, 0
    dead = frozenset()        # subscriptions of the killed nodes
    try:
        for cycle in range(kills + 1):
            method = 'lp' if cycle % 2 == 0 else 'subgradient'
            log = tmp_path / f'learner-{cycle:02d}.log'
            logs.append(log)
            expected_good, expected_bad = _journal_on_disk(folder) if os.path.isdir(folder) \
                else ({}, 0)
            ids = [int(f[:8]) for f in os.listdir(folder) if re.fullmatch(r'\d{8}\.npz', f)] \
                if os.path.isdir(folder) else []
            to_relearn = _pending(state, ids, params['max_demonstrations'])
            to_load = _loaded(state, _live(folder, expected_good), params['max_demonstrations'])
            proc = start_learner(DOMAIN, {**params, 'update_method': method}, log)
            try:
                assert wait_for_log(log, 'learner up', 60), log.read_text()
                text = log.read_text()
                # The state always loads, with every entry on disk, and says what it relearns.
                assert 'model file unreadable' not in text, text
                m = LOADED.search(text)
                if cycle == 0:
                    assert m is None or int(m.group(1)) == 0
                else:
                    assert m, text
                    assert int(m.group(1)) == to_load, (m.group(0), cycle, to_load)
                    assert int(m.group(3)) == expected_bad, (m.group(0), cycle)
                    assert int(m.group(4) or 0) == to_relearn, (m.group(0), to_relearn)
                model_saves_cut += 'temporary file(s) of model saves' in text
                journal_writes_cut += 'a write that did not finish' in text
                if cycle == kills:
                    break
                assert wait_until(lambda: operator.matched(dead), 30)
                stop_stream = threading.Event()
                streamer = threading.Thread(target=operator.stream,
                                            args=(f'c{cycle:02d}', stop_stream, data_rng))
                streamer.start()
                time.sleep(rng.uniform(0.1, 4.0))
                node = psutil.Process(proc.pid)
                children = node.children(recursive=True)
                with_update_process += any('spawn' in ' '.join(c.cmdline()) for c in children
                                           if c.is_running())
                text = log.read_text()
                moments.append(text.strip().splitlines()[-1][:120] if text.strip() else '')
                dead |= operator.subscribers()      # this node's, about to die
                proc.send_signal(signal.SIGKILL)
                proc.wait(10)
                stop_stream.set()
                streamer.join()
                text = log.read_text()
                for name, frames, entry in ACCEPTED.findall(text):
                    accepted[int(entry)] = (name, int(frames))
                # No process of the node is left.
                _gone, alive = psutil.wait_procs(children, timeout=15)
                assert not alive, [p.cmdline() for p in alive]
                # Every accepted demonstration is on disk, whole, with what was sent.
                good, _bad = _journal_on_disk(folder)
                missing = sorted(set(accepted) - set(good))
                assert not missing, (missing, text)
                for entry, (name, frames) in accepted.items():
                    assert good[entry][0] == name and len(good[entry][1]) == frames
                    assert _was_sent(good[entry][1], operator.sent), (entry, name)
            finally:
                if proc.poll() is None and cycle != kills:
                    proc.kill()
                    proc.wait()
        # The last restart relearns what the saved model missed, then stops cleanly.
        if to_relearn:
            assert wait_for_log(log, f'{to_relearn} journaled demonstrations to relearn:', 300), \
                log.read_text()
        assert stop(proc, 30) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
        operator.close()
    good, _bad = _journal_on_disk(folder)
    assert set(accepted) <= set(good)
    assert all(good[e][0] == name for e, (name, _) in accepted.items())
    model = ModelStore(str(state)).load(camera.FEATURE_NAMES)
    assert model.learned_through == max(int(f[:8]) for f in os.listdir(folder)
                                        if re.fullmatch(r'\d{8}\.npz', f))
    for log in logs:
        assert 'Traceback' not in _our_output(log.read_text()), log.read_text()
    print(f'\n{kills} SIGKILLs: {len(accepted)} accepted demonstrations all restored; '
          f'{with_update_process} kills with the update process running, {model_saves_cut} '
          f'during a model save, {journal_writes_cut} during a journal write; last lines before '
          f'each kill:\n  ' + '\n  '.join(moments))
    return accepted


def test_sigkill_at_random_moments_loses_no_accepted_demonstration(tmp_path):
    accepted = _kill_cycles(tmp_path, kills=3, seed=1)
    assert len(accepted) >= 3          # something was accepted to be checked


# What a spawned child prints when its parent is SIGKILLed after starting it and before
# sending it its work: multiprocessing's own bootstrap finds the pipe closed and exits 1. No
# line of ours runs in it (the kill tests check separately that no such child survives).
_SPAWN_BOOTSTRAP_EOF = re.compile(
    r'Traceback \(most recent call last\):\n'
    r'  File "<string>", line 1, in <module>\n'
    r'(?:  File "[^"]*multiprocessing/spawn\.py", line \d+, in \w+\n(?:    .*\n)*)+'
    r'EOFError: Ran out of input\n')


def _our_output(text: str) -> str:
    """A log without the spawn-bootstrap report of a child whose parent was killed."""
    return _SPAWN_BOOTSTRAP_EOF.sub('', text)


def test_our_output_keeps_every_other_traceback():
    boot = ('Traceback (most recent call last):\n  File "<string>", line 1, in <module>\n'
            '  File "/x/multiprocessing/spawn.py", line 122, in spawn_main\n'
            '    exitcode = _main(fd, parent_sentinel)\n               ^^^^^\n'
            '  File "/x/multiprocessing/spawn.py", line 130, in _main\n'
            '    preparation_data = reduction.pickle.load(from_parent)\n'
            'EOFError: Ran out of input\n')
    ours = ('Traceback (most recent call last):\n  File "/x/aioc_ros/online/learner.py", '
            'line 5, in update\n    raise ValueError\nValueError\n')
    assert 'Traceback' not in _our_output('a\n' + boot + 'b\n')
    assert 'Traceback' in _our_output('a\n' + boot + ours)
    assert 'Traceback' in _our_output(boot.replace('EOFError: Ran out of input', 'KeyError: 1'))


@pytest.mark.slow
def test_twenty_sigkills_at_random_moments_lose_nothing(tmp_path):
    accepted = _kill_cycles(tmp_path, kills=20, seed=20)
    assert len(accepted) >= 20


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_while_learning_exit_cleanly(tmp_path, sig):
    """Stopped while demonstrations stream in, updates run (in the update process), the journal
    and the model are written and plans are solved: exit 0, no traceback, no process left."""
    domain = 62 if sig == signal.SIGINT else 63     # (64: the module's other test; 66: flood)
    state = tmp_path / 'learner.npz'
    log = tmp_path / 'learner.log'
    operator = _Operator(domain)
    proc = start_learner(domain, {'state_file': str(state), 'min_frames': 10, 'horizon': 12,
                                  'diagnostics_period': 0.2}, log)
    stop_stream = threading.Event()
    streamer = threading.Thread(target=operator.stream,
                                args=('s', stop_stream, np.random.default_rng(sig)))
    try:
        assert wait_for_log(log, 'learner up', 60), log.read_text()
        assert wait_until(operator.matched, 30)
        streamer.start()
        assert wait_for_log(log, 'journal entry 2', 60), log.read_text()  # updates under way

        def update_process_up() -> bool:
            # (started by the first update, which may still be on its way on a loaded machine)
            return any('spawn' in ' '.join(c.cmdline())
                       for c in psutil.Process(proc.pid).children(recursive=True))
        assert wait_until(update_process_up, 60), log.read_text()
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(sig)
        rc = proc.wait(30)
    finally:
        stop_stream.set()
        if streamer.is_alive():
            streamer.join()
        if proc.poll() is None:
            proc.kill()
        operator.close()
    text = log.read_text()
    assert rc == 0, text
    assert 'Traceback' not in text and 'context is invalid' not in text, text
    _gone, alive = psutil.wait_procs(children, timeout=15)
    assert not alive, [p.cmdline() for p in alive]
    accepted = {int(e) for _n, _f, e in ACCEPTED.findall(text)}
    good, _bad = _journal_on_disk(journal_folder(str(state)))
    assert accepted and accepted <= set(good)
