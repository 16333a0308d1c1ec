"""aioc_ros.online without ROS: validation, sequence cutting, online steps, planning, persistence."""
import os
import signal

import numpy as np
import pytest

from aioc_ros.tasks.camera.sequences import CameraSequence
from aioc_ros.online import (LearnerConfig, OnlineAIOC, Plan, camera_planner,
                             StateStore)
from aioc_ros.tasks import PlanOutput, camera

FR = 60.0


def _sequence(T=60, seed=0, name='s'):
    rng = np.random.default_rng(seed)
    X = np.clip(0.5 + np.cumsum(rng.normal(0, 0.03, (T, 14)), axis=0), 0, 1)
    pan = np.clip(np.cumsum(rng.normal(0, 0.6, T)), -25, 25)
    return CameraSequence(X, pan, name=name)


def _feed(on, seq, t0, marker=True):
    """Frames of one sequence at 60 Hz (stamp = receive time); returns the time after it."""
    t = t0
    if marker:
        on.on_marker(f'begin {seq.name}', t)
    for k in range(len(seq)):
        on.on_game_state(seq.game_state[k], t)
        on.on_operator(t, seq.pan_deg[k], t)
        t += 1 / FR
    if marker:
        on.on_marker(f'end {seq.name}', t)
    return t


def _config(**kw):
    # Fixed settings: selection (test_online_selection.py) would make every update here slow.
    base = dict(horizon=12, steps_per_demonstration=1, batch_size=2, min_frames=10,
                game_state_window=1, lp_bound=10.0, game_forecast='hold')
    base.update(kw)
    return LearnerConfig(**base)


def test_each_bad_input_is_counted_by_reason_and_dropped():
    on = OnlineAIOC(_config())
    x = np.full(14, 0.5)
    assert not on.on_game_state(np.zeros(13), 0.0)
    assert not on.on_game_state(np.r_[np.zeros(13), np.nan], 0.0)
    assert on.on_operator(0.0, 1.0, 0.0)          # no game state yet: it waits for its own,
    assert on.on_game_state(x, 0.0)               # which an unstamped one is not: refused
    assert on.on_operator(1.0, 1.0, 0.0)
    assert not on.on_operator(1.1, 45.0, 0.01)                    # out of range
    assert not on.on_operator(1.1, float('nan'), 0.01)
    assert not on.on_operator(0.5, 1.0, 0.02)                     # backwards
    assert not on.on_operator(1.0005, 1.0, 0.03)                  # burst: 0.5 ms apart
    assert on.on_operator(1.0 + 1 / FR, 1.0, 0.04)
    assert not on.on_marker('pause now', 0.05)
    assert not on.on_camera(99.0, 0.0, 0.05)
    on.reject('operator', 'unknown_joint')                        # from the adapters
    counts = on.rejections.snapshot()
    assert counts == {'game_state/wrong_size': 1, 'game_state/non_finite': 1,
                      'operator/no_game_state': 1, 'operator/angle_out_of_range': 1,
                      'operator/non_finite': 1, 'operator/timestamp_backwards': 1,
                      'operator/burst': 1, 'marker/unknown_marker': 1,
                      'camera/angle_out_of_range': 1, 'operator/unknown_joint': 1}
    assert on.demonstrations.frames_accepted == 2
    assert on.status()['rejected_total'] == 10


def test_sequences_cut_at_markers_and_after_a_gap():
    on = OnlineAIOC(_config(gap_s=0.3))
    a, b = _sequence(40, 1, 'a'), _sequence(50, 2, 'b')
    t = _feed(on, a, 0.0)
    t = _feed(on, b, t + 1.0)
    done = on.finished_sequences(t + 1.0)
    assert [s.name for s in done] == ['a', 'b'] and [len(s) for s in done] == [40, 50]
    np.testing.assert_allclose(done[1].pan_deg, b.pan_deg)
    # Without markers: a silence longer than gap_s cuts; a too-short piece is dropped.
    t = _feed(on, _sequence(40, 3, 'c'), t + 2.0, marker=False)
    t = _feed(on, _sequence(5, 4, 'd'), t + 1.0, marker=False)
    done = on.finished_sequences(t + 1.0)
    assert [len(s) for s in done] == [40]
    assert on.rejections.snapshot() == {'demonstration/short_sequence': 1}


def test_a_stream_without_markers_or_gaps_is_cut_into_parts_of_max_frames():
    """An operator streaming for hours without markers or pauses: the open sequence would
    grow without bound (memory, and one giant demonstration in the LP). It is cut every
    max_frames into parts that keep every frame, in order; a short tail is dropped as ever."""
    on = OnlineAIOC(_config(max_frames=50, min_frames=30))
    seq = _sequence(170, 7, 'long')
    t = _feed(on, seq, 0.0)                      # begin marker, then 170 frames, no end
    done = on.finished_sequences(t)              # not silent yet: only the full parts
    assert [(s.name, len(s)) for s in done] == [('long', 50), ('long+1', 50), ('long+2', 50)]
    np.testing.assert_allclose(np.concatenate([s.pan_deg for s in done]), seq.pan_deg[:150])
    assert on.demonstrations.open_frames == 20
    assert on.status()['long_sequences_cut'] == 3
    assert on.finished_sequences(t + 1.0) == []  # the 20-frame tail is short: dropped
    assert on.rejections.snapshot() == {'demonstration/short_sequence': 1}
    assert OnlineAIOC(_config()).config.max_frames >= 60 * 60     # the default: minutes
    assert _config(max_frames=10, min_frames=30).validate().startswith('max_frames')


def test_begin_marker_after_first_frames_keeps_them():
    on = OnlineAIOC(_config())
    seq = _sequence(30, 5, 'late')
    on.on_game_state(seq.game_state[0], 0.0)
    on.on_operator(0.0, seq.pan_deg[0], 0.0)
    t = _feed(on, CameraSequence(seq.game_state[1:], seq.pan_deg[1:], name='late'), 1 / FR)
    done = on.finished_sequences(t + 1.0)
    assert [(s.name, len(s)) for s in done] == [('late', 30)]


def test_online_updates_move_w_and_reduce_the_feature_gap():
    on = OnlineAIOC(_config(update_method='subgradient', steps_per_demonstration=4, batch_size=3,
                            step_size=0.5))
    seqs = [_sequence(40, i, f's{i}') for i in range(3)]
    reports = []
    for s in seqs:
        reports.append(on.learn(s))
    assert on.learner.updates == 3 and len(on.learner.sequences) == 3
    assert np.linalg.norm(on.learner.current_weights()) > 0
    assert reports[-1].demonstrations_used == 3
    assert reports[-1].gradient_norm < reports[0].gradient_norm * 2   # no blow-up
    # The feature gap (mean equilibrium feature expectation minus the demonstrated counts,
    # F's gradient) over the three demonstrations, at the start and at the learned w.
    from aioc_ros.core import evaluate, objective
    from aioc_ros.online.demonstrations import node_demonstration
    demos = [node_demonstration(s, on.config.learner_options(), 1) for s in seqs]
    counts = np.mean([d.feature_counts for d in demos], axis=0)

    def gap(w):
        return np.linalg.norm(np.mean(evaluate(demos, w)[1], axis=0) - counts)
    w, w0 = on.learner.current_weights(), np.zeros(len(counts))
    assert gap(w) < 0.5 * gap(w0)                     # measured: 31.2 -> 10.4
    assert objective(demos, w) < objective(demos, w0)


def test_plan_is_feasible_for_the_learner_dynamics_and_starts_at_its_state():
    cfg = _config(max_speed=1, pan_min=-10, pan_max=10, horizon=20)
    planner = camera_planner(cfg)
    start = int(camera.state_index(8, 0))
    w = np.random.default_rng(0).normal(0, 1, len(camera.FEATURE_NAMES))
    plan = planner.plan(None, start, w, np.full(14, 0.3), 3.0)
    assert plan.states[0] == start and plan.states.size == 20 and plan.stamp == 3.0
    pan = plan.output.positions[:, 0]
    assert np.all(np.abs(np.diff(pan)) <= 1) and np.all(np.abs(pan) <= 10)
    assert plan.policy.shape == (20, 305, 5) and plan.gap >= 0
    np.testing.assert_allclose(plan.policy.sum(axis=2), 1.0)


def test_warm_started_planner_seeds_with_the_last_support_shifted_and_stays_certified():
    from aioc_ros.online.planner import shift_policies
    p = np.arange(2 * 4 * 3).reshape(2, 4, 3)
    s = shift_policies(p, 1)
    np.testing.assert_array_equal(s[:, :3], p[:, 1:])
    np.testing.assert_array_equal(s[:, 3], p[:, 3])
    cfg = _config(horizon=20)
    w = np.random.default_rng(1).normal(0, 0.05, len(camera.FEATURE_NAMES))
    cold, warm = camera_planner(cfg), camera_planner(cfg, warm_start=True)
    start = int(camera.state_index(8, 0))
    for k in range(4):
        stamp = 3.0 + k * 6 / FR
        a = cold.plan(None, start, w, np.full(14, 0.3 + 0.01 * k), stamp)
        b = warm.plan(None, start, w, np.full(14, 0.3 + 0.01 * k), stamp)
        assert b.gap <= cfg.plan_tol * max(1.0, abs(b.value))
        assert b.value == pytest.approx(a.value, rel=2 * cfg.plan_tol)
        assert warm._seeds(stamp + 6 / FR) is not None
        assert warm._seeds(stamp + 20 / FR) is None          # beyond its horizon
        assert cold._seeds(stamp) is None


def test_control_follows_the_plan_and_keeps_the_last_good_policy_on_failure():
    on = OnlineAIOC(_config())
    seq = _sequence(30, 7, 'x')
    t = 0.0
    on.on_marker('begin x', t)
    for k in range(12):
        on.on_game_state(seq.game_state[k], t)
        on.on_operator(t, seq.pan_deg[k], t)
        t += 1 / FR
    # Two ticks queued, by stamp: the sequence's first frame and its seventh (10 Hz of 60).
    assert on.pending_ticks() == 2
    cmd = on.control(t)
    assert cmd is not None and cmd.fresh and cmd.stamp == 0.0
    assert abs(cmd.pan_deg - np.rint(seq.pan_deg[0])) <= 2

    def broken(*a, **k):
        raise RuntimeError('HiGHS failed')
    on.planner.plan = broken
    again = on.control(t)
    assert again is not None and not again.fresh and again.plan is cmd.plan
    assert again.stamp == pytest.approx(6 / FR)
    assert on.solver_failures == 1
    # Nothing queued and no fresh input: no command.
    assert on.pending_ticks() == 0 and on.control(t + 10.0) is None


def test_reconfigure_rebuilds_the_learner_model_and_refuses_bad_values():
    on = OnlineAIOC(_config())
    on.reconfigure(_config(max_speed=1, slip=0.2))
    assert on.planner.task.learner_options['max_speed'] == 1
    assert on.planner.task.learner_options['slip'] == 0.2
    with pytest.raises(ValueError, match='pan_min'):
        on.reconfigure(_config(pan_min=10, pan_max=5))
    assert _config(control_rate=100.0).validate() is not None


def test_state_persists_and_reloads(tmp_path):
    path = tmp_path / 'state.npz'
    on = OnlineAIOC(_config(), state_file=str(path))
    assert on.persistence['status'] == 'new'
    on.learn(_sequence(40, 1, 'one'))
    on.learn(_sequence(45, 2, 'two'))
    assert path.exists() and not list(tmp_path.glob('*.tmp.npz'))
    again = OnlineAIOC(_config(), state_file=str(path))
    assert again.persistence['status'] == 'loaded'
    np.testing.assert_array_equal(again.learner.current_weights(), on.learner.current_weights())
    np.testing.assert_array_equal(again.learner.accumulator, on.learner.accumulator)
    assert [s.name for s in again.learner.sequences] == ['one', 'two']
    np.testing.assert_array_equal(again.learner.sequences[1].pan_deg, on.learner.sequences[1].pan_deg)
    assert again.learner.updates == 2
    again.learn(_sequence(40, 3, 'three'))        # learning continues from the loaded state
    assert again.learner.updates == 3


@pytest.mark.parametrize('content', [b'not a zip file', b''])
def test_corrupt_state_file_is_moved_aside_and_reported(tmp_path, content):
    path = tmp_path / 'state.npz'
    path.write_bytes(content)
    on = OnlineAIOC(_config(), state_file=str(path))
    assert on.persistence['status'] == 'corrupt'
    assert not path.exists()
    aside = list(tmp_path.glob('state.npz.corrupt-*'))
    assert len(aside) == 1 and aside[0].read_bytes() == content
    assert str(aside[0]) in on.persistence['detail']
    on.learn(_sequence(40, 1))                 # and it starts afresh, saving a good file
    assert OnlineAIOC(_config(), state_file=str(path)).persistence['status'] == 'loaded'


def test_state_with_wrong_shapes_is_refused(tmp_path):
    path = tmp_path / 'state.npz'
    np.savez(path, format=np.asarray('aioc_ros.online/1'), weights=np.zeros(3))
    with pytest.raises(ValueError):
        StateStore(str(path)).load(camera.FEATURE_NAMES)


def _plan(stamp, states):
    """A plan the tracker follows: only its stamp and states matter to it."""
    H = len(states)
    out = PlanOutput(np.asarray(states), np.zeros((H, 1)), np.zeros((H, 1)), np.zeros((H, 305)),
                     np.zeros((H, 305, 5)), {'velocity_deg_s': np.zeros(H)})
    return Plan(stamp, out, 0.0, 1, 0.0, 0.0)


def test_slip_estimated_from_observed_camera_transitions():
    cfg = _config(learner_model='observed', model_min_transitions=20)
    on = OnlineAIOC(cfg)
    H = cfg.horizon
    # A plan that keeps moving right at +1 deg/frame from pan 0.
    states = camera.state_index(np.arange(H), np.r_[0, np.ones(H - 1)])
    on.tracker.plan = _plan(0.0, states)
    pan, t = 0.0, 0.0
    rng = np.random.default_rng(0)
    for k in range(60):
        # The camera executes the plan's velocity, or (slip) keeps its old one: here 0.
        moved = rng.random() > 0.3
        t += 1 / FR
        pan = pan + 1 if moved else pan
        v = 60.0 if moved else 0.0
        on.tracker.plan = _plan(t - 1 / FR, np.asarray(
            [camera.state_index(min(pan - (1 if moved else 0), 30), 0),
             camera.state_index(min(pan + 0, 30), 1)] * (H // 2)))
        on.on_camera(min(pan, 30), v, t)
    est = on.tracker.slip_estimate()
    assert est is not None and 0.1 < est < 0.6
    assert on.planner.task.learner_options['slip'] > 0     # the model was rebuilt with it
    on.reconfigure(cfg)
    assert on.planner.task.learner_options['slip'] == pytest.approx(est)


def test_lp_update_method_re_solves_w_over_the_set():
    on = OnlineAIOC(_config(update_method='lp', lp_max_iter=20))
    r1 = on.learn([_sequence(40, 1, 'a'), _sequence(40, 2, 'b')])     # a batch, one update
    assert on.learner.updates == 1 and r1.demonstrations_used == 2
    w = on.learner.current_weights()
    assert np.all(np.abs(w) <= 10.0 + 1e-9) and np.any(w != 0)
    assert _config(update_method='newton').validate() is not None
    # The update runs in a process of its own; if that dies, the update fails (w kept) and the
    # next one starts a new process.
    pid = on.learner.update_process_pid()
    assert pid != os.getpid()
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(RuntimeError, match='died'):
        on.learn(_sequence(40, 3, 'c'))
    np.testing.assert_array_equal(on.learner.current_weights(), w)
    r3 = on.learn(_sequence(40, 4, 'd'))
    assert r3.demonstrations_used == 4 and on.learner.update_process_pid() != pid
    assert r3.max_gap >= 0          # certified: every demonstration priced at the new w
    # /diagnostics reports that gap relative to the fit's objective (how far from converged)
    assert on.status()['update_relative_gap'] == pytest.approx(
        r3.max_gap / max(1.0, abs(r3.objective)))
    on.close()
    assert on.learner.update_process_pid() is None


def test_lp_updates_continue_the_previous_lp_and_certify_the_new_w():
    from aioc_ros.online import update_process
    seqs = [_sequence(40, i, f's{i}') for i in range(5)]
    opts = _config().learner_options()
    # A cold fit of the four first: a call without resume leaves nothing to continue, so
    # it comes before the resumed chain.
    cold = update_process.fit_lp_job(seqs[:4], opts, 1, 10.0, 300, details=True)[4]
    assert not cold['resumed']
    first = update_process.fit_lp_job(seqs[:3], opts, 1, 10.0, 300, resume=True, details=True)
    # (not resumed: the cold call left no LP; its three built demonstrations are reused)
    assert not first[4]['resumed'] and (first[4]['joined'], first[4]['left']) == (0, 1)
    # One joins: the same LP goes on, two tasks priced per round at most.
    second = update_process.fit_lp_job(seqs[:4], opts, 1, 10.0, 300, resume=True,
                                       price_limit=2, details=True)
    d = second[4]
    assert d['resumed'] and (d['joined'], d['left']) == (1, 0)
    # Both certify an interval holding min F (the column generation tails off on these
    # long-horizon games and need not converge): the intervals must overlap.
    for a, b in ((d, cold), (cold, d)):
        assert 0 <= a['gap'] == pytest.approx(a['upper'] - a['lower'])
        assert a['lower'] <= b['upper'] + 1e-9
    # One leaves and one joins; then another window starts cold.
    third = update_process.fit_lp_job(seqs[1:], opts, 1, 10.0, 300, resume=True, details=True)
    assert third[4]['resumed'] and (third[4]['joined'], third[4]['left']) == (1, 1)
    other = update_process.fit_lp_job(seqs[1:], opts, 3, 10.0, 300, resume=True, details=True)
    assert not other[4]['resumed']


def test_lp_updates_certify_every_kth_resumed_update():
    from aioc_ros.online import update_process
    seqs = [_sequence(30, 10 + i, f'c{i}') for i in range(4)]
    opts = _config().learner_options()
    # One round pricing one task: only the certification can price the other three.
    args = (opts, 2, 10.0, 50)
    kw = dict(resume=True, price_limit=1, time_limit=1e-9, certify_every=2, details=True)
    first = update_process.fit_lp_job(seqs, *args, **kw)[4]       # cold: always certified
    second = update_process.fit_lp_job(seqs, *args, **kw)[4]
    third = update_process.fit_lp_job(seqs, *args, **kw)[4]
    assert not first['resumed'] and np.isfinite(first['gap'])
    assert second['resumed'] and np.isnan(second['gap']) and second['priced'] == 1
    assert third['resumed'] and np.isfinite(third['gap']) and third['priced'] == 4


def test_a_tick_solved_across_a_sequence_start_answers_its_own_frame():
    """The tick of a's last due frame is still solving when b's first frame arrives: it
    answers a's frame from a's state, and b's first tick plans from b's own start (Adv_SL: the
    operator's first pan), as when the two were solved with nothing in between."""
    def run(interleave: bool):
        on = OnlineAIOC(_config())
        a, b = _sequence(30, 1, 'a'), _sequence(30, 2, 'b')
        b.pan_deg[:] = np.clip(b.pan_deg - b.pan_deg[0] - 20.0, -30, 30)    # starts at -20 deg
        t = _feed(on, a, 0.0)
        cmds = [on.control(t) for _ in range(on.pending_ticks() - 1)]
        old_solve = on.planner.plan

        def start_b():
            on.on_marker('begin b', t + 1.0)
            on.on_game_state(b.game_state[0], t + 1.0)
            on.on_operator(t + 1.0, b.pan_deg[0], t + 1.0)

        def slow_plan(*args):
            plan = old_solve(*args)
            start_b()              # the next sequence's first frame arrives during the solve
            return plan
        on.planner.plan = slow_plan if interleave else old_solve
        cmds.append(on.control(t))
        on.planner.plan = old_solve
        if not interleave:
            start_b()
        cmds.append(on.control(t + 1.0))
        assert on.pending_ticks() == 0
        return on, cmds, a, b

    on, cmds, a, b = run(interleave=True)
    last_a, first_b = cmds[-2:]
    assert last_a.stamp == pytest.approx(24 / FR) and on.superseded_plans == 1
    assert last_a.plan.states[0] == cmds[-3].plan.state_at(last_a.stamp, FR)
    assert first_b.stamp == pytest.approx(30 / FR + 1.0)
    assert camera.state_pan_deg(np.intp(first_b.plan.states[0])) == np.rint(b.pan_deg[0])
    assert abs(first_b.pan_deg - b.pan_deg[0]) <= 2.5
    _, calm, _, _ = run(interleave=False)
    assert [(c.stamp, c.pan_deg) for c in cmds] == [(c.stamp, c.pan_deg) for c in calm]


def _spy_on_plans(on) -> dict:
    """The game state each plan of ``on`` is solved with, in ``seen['X']`` (the last one)."""
    seen = {}
    solve = on.planner.plan

    def spy(setting, state, w, game_state, stamp):
        seen['X'] = game_state
        return solve(setting, state, w, game_state, stamp)
    on.planner.plan = spy
    return seen


def test_first_frame_paired_with_the_previous_sequences_game_state_is_repaired():
    on = OnlineAIOC(_config(learn=False))
    a, b = _sequence(30, 1, 'a'), _sequence(30, 2, 'b')
    b.game_state[:] = 0.9
    t = _feed(on, a, 0.0)
    t1 = t + 1.0
    # The operator's first frame of b overtakes its game state.
    while on.pending_ticks():
        on.control(t)
    on.on_operator(t1, b.pan_deg[0], t1)
    # Its tick waits for the frame's own game state.
    assert on.demonstrations.game_state_is_stale and on.control(t1) is None
    assert on.pending_ticks() == 1
    seen = _spy_on_plans(on)
    on.on_game_state(b.game_state[0], t1 + 0.001)
    assert not on.demonstrations.game_state_is_stale
    assert on.control(t1 + 0.001).stamp == t1
    np.testing.assert_array_equal(seen['X'][0], b.game_state[0])
    for k in range(1, len(b)):
        tk = t1 + k / FR
        on.on_game_state(b.game_state[k], tk)
        on.on_operator(tk, b.pan_deg[k], tk)
    seqs = on.finished_sequences(t1 + 10.0)
    assert [len(s) for s in seqs] == [30, 30]
    np.testing.assert_array_equal(seqs[1].game_state, b.game_state)


def test_game_state_window_is_applied_to_demonstrations_and_to_plans():
    from dataclasses import replace
    on = OnlineAIOC(_config(game_state_window=8))
    seq = _sequence(40, 4, 'w')
    t = _feed(on, seq, 0.0, marker=False)
    seen = _spy_on_plans(on)
    # The last tick (frame 36): the 8 frames up to it, nothing after it.
    cmds = [on.control(t) for _ in range(on.pending_ticks())]
    assert cmds[-1].stamp == pytest.approx(36 / FR)
    np.testing.assert_allclose(seen['X'],
                               camera.forecast_window_mean(seq.game_state[29:37], 8, 12))
    on.learner.add(on.finished_sequences(t + 10.0)[0])
    filtered = replace(seq, game_state=camera.window_mean(seq.game_state, 8))
    want = camera.demonstration_from_sequence(filtered, on.config.learner_options(),
                                              with_start=True).feature_counts
    np.testing.assert_allclose(on.learner._demo(0).feature_counts, want)
    # Another window rebuilds the demonstrations.
    on.reconfigure(replace(on.config, game_state_window=1))
    raw = camera.demonstration_from_sequence(seq, on.config.learner_options(),
                                             with_start=True).feature_counts
    np.testing.assert_allclose(on.learner._demo(0).feature_counts, raw)
    assert not np.allclose(raw, want)


def test_a_receive_stall_within_a_sequence_neither_cuts_it_nor_resets_the_camera():
    """A loaded publisher or node delivers a sequence's frames late, after more than gap_s of
    receive silence, with contiguous stamps (test_learner_node.py's DDS test saw it under
    load: the camera was reset to the operator's pan mid-sequence, 0 -> -14 deg in 2 frames).
    The stream was delayed, not ended: one sequence, and the commands across the stall stay
    within the learner's speed per frame of stamps between them."""
    c = _config(learn=False, gap_s=0.5)
    on = OnlineAIOC(c)
    T, pause_at = 90, 45
    X = np.full((T, 14), 0.5)
    pan = np.linspace(20.0, -20.0, T)          # the operator sweeps away from the start
    stall = 0.51                               # just over gap_s, as measured
    cmds = []
    for k in range(T):
        stamp = 100.0 + k / FR
        recv = 10.0 + k / FR + (stall if k >= pause_at else 0.0)
        on.on_game_state(X[k], recv)
        on.on_operator(stamp, pan[k], recv)
        while on.pending_ticks():
            cmds.append(on.control(recv))
    assert len(on.demonstrations.started) == 1
    assert on.tracker.anchor[0] == 100.0                      # the first frame's reset only
    # The ticks of frames 42 and 48, either side of the stall.
    assert [round((c.stamp - 100.0) * FR) for c in cmds] == list(range(0, T, 6))
    before, after = cmds[7], cmds[8]
    # The operator is far from the camera at the stall: a reset there would show.
    assert abs(pan[pause_at] - before.pan_deg) > 4.0
    frames = round((after.stamp - before.stamp) * FR)
    assert abs(after.pan_deg - before.pan_deg) <= c.max_speed * (1 + abs(frames - 1))
    assert [len(s) for s in on.finished_sequences(10.0 + T / FR + stall + 1.0)] == [T]
    # A real silence still cuts: the stamps jump as well.
    on.on_game_state(X[0], 20.0)
    assert on.on_operator(200.0, 0.0, 20.0)
    assert len(on.demonstrations.started) == 2
