"""The task-generic online path (OnlineTaskAIOC) on small navigation tasks: the demonstration
set, the learner, the planner, persistence across a restart, and a small offline replay."""
import os

import numpy as np
import pytest

from aioc_ros.data import navigation_bags as nb
from aioc_ros.experiments import navigation_replay as nr
from aioc_ros.experiments.navigation import score
from aioc_ros.online import OnlineTaskAIOC, TaskLearnerConfig
from aioc_ros.online.journal import ForeignJournal, Journal, journal_folder
from aioc_ros.online.store import ForeignModel
from aioc_ros.online.task_selection import empirical_marginals
from aioc_ros.online.validation import forward_splits
from aioc_ros.tasks import navigation as nav

SIZE = 5


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    out = tmp_path_factory.mktemp('navonline')
    train, test = nb.generate_navigation_bags(out, 6, 3, seed=2, size=SIZE)
    return train, test, nb.read_navigation_bag(train), nb.read_navigation_bag(test)


def config(**kw):
    return TaskLearnerConfig(task='navigation', task_parameters=dict(size=SIZE), **kw)


def send_setting(on, seq, recv):
    """The three latched inputs of a sequence's setting, as the bag sends them."""
    st = seq.setting
    ok = [on.on_setting('terrain', nav.terrain_from_cell_features(st.cell_features, SIZE), recv),
          on.on_setting('map', (nav.occupancy_from_obstacles(st.obstacles, SIZE), 1.0,
                                (0.0, 0.0, 0.0)), recv),
          on.on_setting('goal', nav.cell_to_world(st.geometry, np.array([st.target]))[0], recv)]
    return all(ok)


def send_sequence(on, seq, t, rate=10.0, markers=True):
    """begin, setting, poses at ``rate``, end; returns the receive time after the last."""
    if markers:
        on.on_marker(f'begin {seq.name}', t)
    assert send_setting(on, seq, t)
    for j in range(len(seq)):
        t += 1.0 / rate
        assert on.on_frame(seq.stamps[j], seq.observations[j], t)
    if markers:
        on.on_marker(f'end {seq.name}', t + 1.0 / rate)
    return t


# -- the demonstration set -------------------------------------------------------------------

def test_markers_cut_sequences_with_their_setting(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(learn=False))
    t = 0.0
    for seq in train.sequences[:3]:
        t = send_sequence(on, seq, t) + 1.0
    done = on.finished_sequences(t)
    assert [s.name for s in done] == [s.name for s in train.sequences[:3]]
    for got, want in zip(done, train.sequences):
        np.testing.assert_array_equal(got.observations, want.observations)
        assert got.setting.target == want.setting.target
        np.testing.assert_array_equal(got.setting.obstacles, want.setting.obstacles)
    assert on.rejections.total == 0


def test_a_long_sequence_is_cut_into_parts_in_the_same_setting(bags):
    _, _, train, _ = bags
    seq = train.sequences[0]
    n = len(seq)
    on = OnlineTaskAIOC(None, config(learn=False, max_frames=n // 2))
    t = send_sequence(on, seq, 0.0) + 1.0
    done = on.finished_sequences(t)
    assert [s.name for s in done][:2] == [seq.name, f'{seq.name}+1']
    np.testing.assert_array_equal(np.concatenate([d.observations for d in done]),
                                  seq.observations[:sum(len(d) for d in done)])
    assert all(d.setting.target == seq.setting.target for d in done)
    assert on.status()['long_sequences_cut'] == n // (n // 2)
    assert config(max_frames=1).validate().startswith('max_frames')


def test_silence_and_stamp_gaps_close_without_markers(bags):
    _, _, train, _ = bags
    c = config(learn=False)
    on = OnlineTaskAIOC(None, c)
    seq = train.sequences[0]
    t = send_sequence(on, seq, 0.0, markers=False)
    assert on.finished_sequences(t + 0.5 * c.gap_s) == []       # not silent long enough
    assert len(on.finished_sequences(t + 2 * c.gap_s)) == 1
    # A jump in header stamps beyond gap_s closes too (frames keep arriving).
    t, s0 = t + 2 * c.gap_s, seq.stamps[-1] + 10.0
    for j in range(4):
        assert on.on_frame(s0 + 0.1 * j, seq.observations[j], t + 0.1 * j)
    for j in range(4):
        assert on.on_frame(s0 + 5.0 + 0.1 * j, seq.observations[j], t + 0.4 + 0.1 * j)
    done = on.finished_sequences(t + 0.75)
    assert [len(d) for d in done] == [4]
    assert on.demonstrations.open_frames == 4


def test_a_setting_change_closes_the_open_sequence(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(learn=False))
    a, b = train.sequences[:2]
    send_setting(on, a, 0.0)
    for j in range(5):
        on.on_frame(a.stamps[j], a.observations[j], 0.1 * (j + 1))
    # The same value again (a latched topic re-sent) is no change: the sequence stays open.
    assert send_setting(on, a, 0.55)
    assert on.finished_sequences(0.55) == [] and on.demonstrations.open_frames == 5
    assert on.on_setting('terrain', nav.terrain_from_cell_features(b.setting.cell_features,
                                                                   SIZE), 0.6)
    # The next frame is in the new setting: cut (join_wait_s after it arrived), it closes a's.
    assert on.on_frame(a.stamps[4] + 0.1, b.observations[0], 0.7)
    done = on.finished_sequences(0.7 + on.config.join_wait_s)
    assert len(done) == 1 and len(done[0]) == 5
    assert done[0].setting.target == a.setting.target
    np.testing.assert_array_equal(done[0].setting.cell_features, a.setting.cell_features)


def test_bad_inputs_are_counted_by_name_and_learn_nothing(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(learn=False))
    seq = train.sequences[0]
    assert not on.on_frame(0.0, seq.observations[0], 0.0)      # no setting yet
    assert not on.on_setting('terrain', np.zeros((7, 3, 3)), 0.0)
    assert not on.on_setting('terrain', np.full((7, SIZE, SIZE), np.nan), 0.0)
    assert not on.on_setting('goal', (50.0, 50.0), 0.0)
    assert not on.on_setting('weather', 1.0, 0.0)
    assert not on.on_setting('map', 'not a map', 0.0)
    assert not on.on_frame(0.0, 'not a pose', 0.0)
    assert not on.on_marker('middle', 0.0)
    assert not on.on_learner_pose(np.array([np.nan, 1.0]), 0.0)
    send_setting(on, seq, 0.0)
    assert not on.on_frame(1.0, np.array([-40.0, 2.0]), 0.1)   # off the map
    assert not on.on_frame(np.inf, seq.observations[0], 0.1)
    assert on.on_frame(1.0, seq.observations[0], 0.1)
    assert not on.on_frame(0.5, seq.observations[1], 0.2)      # stamps backwards
    assert not on.on_frame(1.0005, seq.observations[1], 0.2)   # a burst
    assert on.on_frame(1.1, seq.observations[1], 0.3)
    on.finished_sequences(5.0)                                  # 2 frames: kept (min_frames 2)
    on.on_frame(10.0, seq.observations[0], 5.1)
    assert on.finished_sequences(10.0) == []                    # 1 frame: too short
    r = on.rejections.snapshot()
    assert r == {'demonstrator/no_setting': 1, 'terrain/wrong_size': 1, 'terrain/non_finite': 1,
                 'goal/goal_off_map': 1, 'weather/unknown_input': 1, 'map/bad_value': 1,
                 'demonstrator/bad_value': 1,
                 'marker/unknown_marker': 1, 'learner_pose/non_finite': 1,
                 'demonstrator/pose_off_map': 1, 'demonstrator/non_finite': 1,
                 'demonstrator/timestamp_backwards': 1, 'demonstrator/burst': 1,
                 'demonstration/short_sequence': 1}
    assert on.status()['rejected_total'] == 14


def test_junk_on_every_input_is_counted_and_changes_nothing(bags):
    """Malformed values of every kind on every input: no exception, every one counted, the
    learning set and the setting as before, and plans still made."""
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(learn=False))
    seq = train.sequences[0]
    send_setting(on, seq, 0.0)
    setting = on.demonstrations.setting
    rng = np.random.default_rng(0)
    junk = [None, 'x', 3, np.nan, np.inf, [], [1.0], np.zeros((2, 2)), (1, 2, 3, 4), {'a': 1},
            np.full(7 * SIZE * SIZE, np.nan).reshape(7, SIZE, SIZE), (np.zeros((3, 3)), 1, 0),
            (np.zeros((SIZE, SIZE)), -1.0, (0, 0, 0)), (1e9, 1e9), b'bytes']
    n = 0
    for k in range(400):
        v = junk[rng.integers(len(junk))]
        which = k % 4
        if which == 0:
            ok = on.on_setting(('terrain', 'map', 'goal', 'other')[rng.integers(4)], v, 0.01)
        elif which == 1:
            ok = on.on_frame(v if rng.random() < 0.5 else 1.0, v, 0.01)
        elif which == 2:
            ok = on.on_marker(v if isinstance(v, str) else str(v), 0.01)
        else:
            ok = on.on_learner_pose(v, 0.01)
        n += not ok
    assert n == 400 == on.rejections.total
    assert on.demonstrations.setting is setting and on.finished_sequences(10.0) == []
    on.on_learner_pose(seq.observations[0], 10.0)
    assert on.control(10.0) is not None


def test_a_sequence_without_a_goal_is_refused(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(learn=False))
    seq = train.sequences[0]
    on.on_setting('terrain', nav.terrain_from_cell_features(seq.setting.cell_features, SIZE), 0)
    for j in range(len(seq)):
        on.on_frame(seq.stamps[j], seq.observations[j], 0.1 * (j + 1))
    assert on.finished_sequences(10.0) == []
    assert on.rejections.snapshot() == {'demonstration/no_goal': 1}


# -- learner and planner ---------------------------------------------------------------------

def test_the_learner_fits_w_in_the_update_process_and_selects_the_bound(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(selection_bounds=(0.3, 1.0, 3.0)))
    try:
        t, reports = 0.0, []
        for seq in train.sequences[:4]:
            t = send_sequence(on, seq, t) + 1.0
            reports.append(on.learn(on.finished_sequences(t)))
        assert on.learner.updates == 4 and len(on.learner.sequences) == 4
        assert on.learner.update_process_pid() not in (None, os.getpid())
        w = on.learner.current_weights()
        assert w.shape == (len(nav.NavigationTask({'size': SIZE}).feature_names),)
        assert np.all(np.isfinite(w)) and np.any(w != 0)
        # The bound is the grid's middle until the first selection at 3 demonstrations.
        assert [r.selection is not None for r in reports] == [False, False, True, False]
        st = on.status()
        assert st['settings/lp_bound/source'] == 'chosen'
        assert st['settings/lp_bound'] in (0.3, 1.0, 3.0)
        losses = [st[f'selection/loss/C={b:g}'] for b in (0.3, 1.0, 3.0)]
        assert st['selection/loss'] == min(losses) and np.all(np.isfinite(losses))
        assert np.all(np.abs(w) <= st['settings/lp_bound'] + 1e-6)
    finally:
        on.close()
    assert on.learner.update_process_pid() is None


def test_a_fixed_bound_is_never_selected_and_max_demonstrations_keeps_the_newest(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(lp_bound=0.5, max_demonstrations=2))
    try:
        t = 0.0
        for seq in train.sequences[:4]:
            t = send_sequence(on, seq, t) + 1.0
        report = on.learn(on.finished_sequences(t))
        assert report.selection is None and on.learner.in_force() == {'lp_bound': 0.5}
        assert [s.name for s in on.learner.sequences] == [s.name for s in train.sequences[2:4]]
        assert on.learner.dropped == 2
        assert np.max(np.abs(on.learner.current_weights())) <= 0.5 + 1e-6
    finally:
        on.close()


def test_forward_split_and_empirical_marginals(bags):
    _, _, train, _ = bags
    # (the task selection's split: the shared protocol's forward split)
    assert forward_splits(2) == [((0,), (1,))]
    assert forward_splits(9) == [(tuple(range(6)), (6, 7, 8))]
    seq = train.sequences[0]
    md = empirical_marginals(train.task, seq, SIZE * SIZE)
    assert md.shape == (len(seq), SIZE * SIZE) and np.all(md.sum(axis=1) == 1)
    np.testing.assert_array_equal(np.argmax(md, axis=1), train.task.states(seq))


def test_control_plans_from_the_learner_pose_else_the_latest_frame(bags):
    _, _, train, _ = bags
    on = OnlineTaskAIOC(None, config(learn=False))
    seq = train.sequences[0]
    assert on.control(0.0) is None                              # nothing known yet
    send_setting(on, seq, 0.0)
    assert on.control(0.0) is None                              # no state yet
    on.on_frame(seq.stamps[0], seq.observations[0], 0.1)
    cmd = on.control(0.1)
    start = int(train.task.states(seq)[0])
    assert cmd is not None and cmd.fresh and int(cmd.plan.states[0]) == start
    H = train.task.horizon
    assert cmd.plan.marginals.shape == (H, SIZE * SIZE)
    np.testing.assert_allclose(cmd.plan.marginals.sum(axis=1), 1.0)
    assert cmd.plan.policy.shape[:2] == (H, SIZE * SIZE) and cmd.stamp == seq.stamps[0]
    assert cmd.gap <= 1e-3 * max(1.0, abs(on.last_plan.value)) + 1e-9
    # Where the learner says it is wins over the demonstrator's frame.
    other = nav.cell_to_world(seq.setting.geometry, np.array([0]))[0]
    assert on.on_learner_pose(other, 0.2)
    cmd = on.control(0.2)
    assert int(cmd.plan.states[0]) == 0 and cmd.stamp == 0.2
    # The same inputs and w: the plan is reused, not solved again.
    assert on.control(0.25).plan is cmd.plan and on.status()['plans_reused'] == 1
    assert on.control(0.2 + 2 * on.config.stale_s) is None      # stale pose
    # A mode rollout follows the learner's own dynamics: never into its obstacles.
    blocked = seq.setting.obstacles
    assert not np.any(blocked[cmd.plan.states])


# -- persistence -----------------------------------------------------------------------------

def test_a_restart_restores_every_demonstration_and_w(bags, tmp_path):
    _, _, train, _ = bags
    path = str(tmp_path / 'nav.npz')
    on = OnlineTaskAIOC(None, config(), state_file=path)
    t = 0.0
    for seq in train.sequences[:3]:
        t = send_sequence(on, seq, t) + 1.0
        on.learn(on.finished_sequences(t))
    # One more, journaled but never learned (the node stopped before its update).
    t = send_sequence(on, train.sequences[3], t) + 1.0
    pending = on.finished_sequences(t)
    assert len(pending) == 1 and on.journal.entries == 4
    w, settings = on.learner.current_weights(), dict(on.learner.settings)
    on.close()

    again = OnlineTaskAIOC(None, config(), state_file=path)
    try:
        assert again.persistence['status'] == 'loaded'
        np.testing.assert_array_equal(again.learner.current_weights(), w)
        assert again.learner.settings == settings and again.learner.updates == 3
        got = again.learner.sequences
        assert [s.name for s in got] == [s.name for s in train.sequences[:4]]
        for a, b in zip(got, train.sequences):
            np.testing.assert_array_equal(a.observations, b.observations)
            np.testing.assert_array_equal(a.setting.obstacles, b.setting.obstacles)
            assert a.setting.target == b.setting.target
        assert again.relearn_pending == 1
        report = again.relearn()
        assert report is not None and again.learner.updates == 4
        assert again.relearn_pending == 0 and again.learned_through == 4
        assert again.status()['journal_relearned'] == 1
    finally:
        again.close()


def test_corrupt_entries_are_set_aside_and_another_tasks_files_refused(bags, tmp_path):
    _, _, train, _ = bags
    path = str(tmp_path / 'nav.npz')
    on = OnlineTaskAIOC(None, config(learn=True, lp_bound=1.0), state_file=path)
    t = 0.0
    for seq in train.sequences[:2]:
        t = send_sequence(on, seq, t) + 1.0
        on.learn(on.finished_sequences(t))
    on.close()
    folder = journal_folder(path)
    with open(os.path.join(folder, '00000002.npz'), 'wb') as f:
        f.write(b'not an npz')
    again = OnlineTaskAIOC(None, config(lp_bound=1.0), state_file=path)
    again.close()
    assert again.journal_counts['set_aside'] == 1 and len(again.learner.sequences) == 1
    assert any('00000002.npz' in m for kind, m in again.load_messages if kind == 'error')
    assert any(f.startswith('00000002.npz.corrupt-') for f in os.listdir(folder))

    # The camera node's journal format in a navigation journal: refused, nothing moved.
    Journal(folder).append(_camera_sequence())
    before = sorted(os.listdir(folder))
    with pytest.raises(ForeignJournal, match="'camera' task"):
        OnlineTaskAIOC(None, config(lp_bound=1.0), state_file=path)
    assert sorted(os.listdir(folder)) == before

    # A navigation model file under another task's name: refused, left as it is.
    class Other(nav.NavigationTask):
        name = 'other'
    other = str(tmp_path / 'other.npz')
    os.replace(path, other)
    with pytest.raises(ForeignModel, match="'navigation' task"):
        OnlineTaskAIOC(Other({'size': SIZE}), config(lp_bound=1.0), state_file=other)
    assert os.path.exists(other)


def _camera_sequence():
    from aioc_ros.tasks.camera.sequences import CameraSequence
    return CameraSequence(np.zeros((3, 14)), np.zeros(3), rate_hz=60.0, name='cam')


# -- the offline replay ----------------------------------------------------------------------

def test_a_small_offline_replay_learns_and_beats_a_uniform_learner(bags, tmp_path):
    train_bag, test_bag, train, test = bags
    res = nr.replay_offline(train_bag, test_bag, config=config(lp_max_iter=40))
    assert res.accepted == len(train.sequences) == 6 and res.updates == 6
    assert res.status['rejected_total'] == 0
    assert np.any(res.weights != 0) and np.all(np.isfinite(res.node_losses))
    assert res.node_losses.shape == (len(test.tasks),)
    # Nothing beats the oracle, and the node beats a learner that moves uniformly at random.
    assert np.all(res.node_losses >= res.reference.losses['Oracle'] - 1e-9)
    uniform = []
    for x in test.tasks:
        mask = x.learner.mask.astype(float)
        pi = np.broadcast_to(mask / mask.sum(axis=1, keepdims=True), (x.horizon,) + mask.shape)
        uniform.append(score(x, x.learner.marginals(pi)))
    assert res.node_losses.mean() < np.mean(uniform)
    summary = nr.compare(res.node_losses, res.reference)
    assert set(summary['paired']) >= {'Node - MMP', 'Node - BC', 'Node - Adv'}
    np.testing.assert_allclose(summary['paired']['Node - MMP']['mean'],
                               np.mean(res.node_losses - res.reference.losses['MMP']))
    table = nr.markdown(summary)
    assert '| Node |' in table and 'Node vs offline Adv' in table
    nr.write_outputs(tmp_path, summary, res.node_losses, res.reference, 'test')
    assert {'summary.json', 'table.md', 'navigation_replay.png'} <= set(os.listdir(tmp_path))


@pytest.mark.slow
def test_the_offline_main_job_meets_the_bar(tmp_path):
    """The full job (100 + 100 tasks, 40 learner-only obstacles, seed 0): the node beats MMP
    and BC with paired 95% intervals below zero and is within 10% of the offline Adv."""
    train, test = nb.generate_navigation_bags(tmp_path, 100, 40, 0)
    res = nr.replay_offline(train, test)
    summary = nr.compare(res.node_losses, res.reference)
    assert res.accepted == 100 and res.status['rejected_total'] == 0
    for b in ('MMP', 'BC'):
        p = summary['paired'][f'Node - {b}']
        assert p['mean'] + p['ci95'] < 0, (b, p)
    assert summary['node_vs_adv']['relative'] <= nr.WITHIN_ADV, summary['node_vs_adv']


def test_task_fit_job_resumes_its_lp_and_prices_at_most_price_limit_per_round(bags):
    """The task learner's update continues the previous update's LP (as the camera's does):
    a new demonstration joins, and the resumed fit reaches the cold fit's minimum."""
    from aioc_ros.core import objective
    from aioc_ros.online import update_process as up
    _, _, train, _ = bags
    task, seqs = train.task, list(train.sequences)
    kw = dict(price_limit=2, details=True)
    # A fit without a token keeps nothing to continue, so the cold reference comes first.
    cold = up.task_fit_job(task, seqs[:5], 1.0, 300)
    first = up.task_fit_job(task, seqs[:4], 1.0, 300, 'token-a', [0, 1, 2, 3], **kw)[4]
    w, rounds, _, _, d = up.task_fit_job(task, seqs[:5], 1.0, 300, 'token-a',
                                         [0, 1, 2, 3, 4], **kw)
    assert not first['resumed'] and np.isfinite(first['gap'])
    assert d['resumed'] and d['joined'] == 1 and d['left'] == 0 and d['converged']
    assert d['priced'] <= 2 * rounds + 5            # its rounds, then one certifying pricing
    demos = [task.demonstration(s) for s in seqs[:5]]
    assert objective(demos, w) == pytest.approx(objective(demos, cold[0]), abs=1e-6)
    # The oldest leaves, and another token (a new task object) starts cold.
    d = up.task_fit_job(task, seqs[1:5], 1.0, 300, 'token-a', [1, 2, 3, 4], **kw)[4]
    assert d['resumed'] and d['left'] == 1 and d['joined'] == 0
    assert not up.task_fit_job(task, seqs[1:5], 1.0, 300, 'token-b', [1, 2, 3, 4], **kw)[4][
        'resumed']
