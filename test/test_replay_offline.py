"""The main job's maths without DDS (replay --offline): deterministic, so it can assert margins.

The DDS run (test_learner_node.py, slow) measures the same node through the ROS path; here the
same OnlineAIOC gets the bags' frames in-process, so the figures do not depend on timing.
"""
import json

import numpy as np
import pytest

from aioc_ros.data.bags import write_sequences
from aioc_ros.data.basketball import simulate_dataset
from aioc_ros.baselines import regression as reg
from aioc_ros.experiments.replay import (baselines, learner_camera_limits, learner_config,
                                        run_offline, stamped_sequences)
from aioc_ros.tasks import camera

NODE = 'Adv_SL (online node)'


def test_offline_replay_on_small_bags_writes_everything_and_plans_every_sixth_frame(tmp_path):
    seqs = simulate_dataset(4, seed=5, mean_length=200, min_length=150, max_length=250)
    train = write_sequences(tmp_path / 'train', seqs[:3])
    test = write_sequences(tmp_path / 'test', seqs[3:])
    summary = run_offline(tmp_path / 'out', train_bag=train, test_bag=test,
                          learner_params={'game_state_window': '30', 'lp_max_iter': '5'},
                          log=lambda *a: None)
    run = summary.pop('_run')
    settings = summary.pop('_settings')
    per_sequence = summary.pop('_sequences')
    weights = summary.pop('_weights')            # the learned w the job prints
    assert len(weights) == len(camera.FEATURE_NAMES) and np.all(np.isfinite(weights))
    assert np.any(np.asarray(weights) != 0)
    assert settings['settings/game_state_window'] == 30
    assert settings['settings/game_state_window/source'] == 'fixed'
    frames = len(seqs[3])
    assert run['test_frames'] == frames and run['rejected_total'] == 0
    assert run['plans'] == (frames + 5) // 6               # one tick per 6 frames, from frame 0
    assert set(summary) == {NODE, 'LS_C', 'LS_MI', 'LS_C (window 30)', 'LS_MI (window 30)'}
    for v in summary.values():
        assert np.isfinite(v['squared']) and v['squared'] >= v['absolute'] ** 2 - 1e-9
    for name in ('summary.csv', 'summary.json', 'frames.csv', 'commands.png', 'losses.png'):
        assert (tmp_path / 'out' / name).stat().st_size > 0
    # Each test sequence's loss per method; weighted by frames they give the bag's figures.
    assert per_sequence['names'] == [s.name for s in seqs[3:]]
    assert per_sequence['frames'] == [frames]
    for kind in ('squared', 'absolute'):
        assert set(per_sequence[kind]) == set(summary)
        for name, v in summary.items():
            assert per_sequence[kind][name] == pytest.approx([v[kind]], rel=1e-12)
    saved = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert saved['_sequences'] == per_sequence
    assert saved[NODE] == summary[NODE] and saved['_settings']['settings/game_state_window'] == 30
    assert 'settings/game_state_window,30' in (tmp_path / 'out' / 'summary.csv').read_text()
    # The camera starts at the human's first pan, then follows the plans at <= 2 deg per frame.
    rows = np.genfromtxt(tmp_path / 'out' / 'frames.csv', delimiter=',', skip_header=1,
                         usecols=(2, 3))
    assert rows[0, 1] == np.clip(np.rint(rows[0, 0]), -30, 30)
    assert np.all(np.abs(np.diff(rows[:, 1])) <= 2 + 1e-9)
    assert stamped_sequences(test)[0].stamps.size == frames


def test_sequence_losses_weighted_by_frames_give_the_bags_figures():
    """Per-sequence losses (what a paired comparison over test sequences needs) agree with the
    bag's figure per frame: their frame-weighted mean is it."""
    from aioc_ros.experiments.replay import StampedSequence, evaluate
    seqs = simulate_dataset(5, seed=7, mean_length=200, min_length=120, max_length=300)
    test = [StampedSequence(s.name, np.arange(len(s)) / 60.0, s.pan_deg, s.game_state)
            for s in seqs[3:]]
    assert len(test[0].pan_deg) != len(test[1].pan_deg)
    summary, preds = evaluate(seqs[:3], test, plans=[], window=10)
    per = summary.pop('_sequences')
    frames = np.asarray(per['frames'])
    assert per['names'] == [s.name for s in test] and list(frames) == [len(s) for s in seqs[3:]]
    for name, v in summary.items():
        for kind in ('squared', 'absolute'):
            assert np.dot(frames, per[kind][name]) / frames.sum() == pytest.approx(v[kind])
        e = preds[name][1] - test[1].pan_deg
        assert per['squared'][name][1] == pytest.approx(np.mean(e ** 2))


def test_the_baselines_get_the_nodes_learner_camera():
    """The node run with another body (-p pan_min/pan_max/max_speed/max_accel) is compared with
    regressions projected onto that body, not onto the human's camera."""
    assert learner_camera_limits(learner_config()) is None          # the human's camera
    narrow = learner_camera_limits(learner_config({'pan_min': '-15', 'pan_max': '15'}))
    assert narrow == reg.CameraLimits(pan_limits=(-15.0, 15.0))
    slow = learner_camera_limits(learner_config({'max_speed': '1', 'max_accel': '1'}))
    assert (slow.max_speed, slow.max_accel) == (1.0, 1.0)
    seqs = simulate_dataset(4, seed=6, mean_length=200, min_length=150, max_length=250)
    test = [type(s)(s.game_state, s.pan_deg, name=s.name) for s in seqs[3:]]
    human = baselines(seqs[:3], test)
    for limits in (narrow, slow):
        ours = baselines(seqs[:3], test, limits=limits)
        for name in ('LS_C', 'LS_MI'):
            pan = ours[name][0]
            lo, hi = limits.pan_limits
            assert pan.min() >= lo and pan.max() <= hi
            assert np.all(np.abs(np.diff(pan)) <= limits.max_speed + 1e-9)
            if limits.max_accel:
                assert np.all(np.abs(np.diff(pan, 2)) <= limits.max_accel + 1e-9)
    # The human's camera goes beyond +-15 deg here: the narrow body binds.
    assert np.abs(np.concatenate(human['LS_C'])).max() > 15


def test_learner_config_reads_the_yaml_and_converts_command_line_values():
    c = learner_config({'horizon': '20', 'learn': 'false', 'step_size': '1'})
    assert c.horizon == 20 and c.learn is False and c.step_size == 1.0
    assert learner_config().game_state_window == 'auto'
    assert learner_config({'game_state_window': '60', 'lp_bound': '3'}).game_state_window == 60


@pytest.mark.slow
@pytest.mark.parametrize('window', ['auto', 60, 1])
def test_offline_main_job_beats_ls_c_and_ls_mi(tmp_path, window):
    """Bundled bags (~1 min each with a fixed window; 'auto' selects the settings on the
    training bag first, 24 fits: several minutes). Measured (docs/main-job.md): window 60 with
    hold and box 10 (the old defaults) 15.96 deg^2, window 1 (X_t) 27.15, auto 15.85 (window
    60, box 1, ridge forecast, chosen by the geometric rule; 23.91 with X_t when validation
    scored per frame) against LS_C 30.94 and LS_MI 29.55 on X_t; LS_C on the same 60-frame
    window gets 15.75."""
    params = {} if window == 'auto' else {'game_state_window': str(window), 'lp_bound': '10',
                                          'game_forecast': 'hold'}
    summary = run_offline(tmp_path, learner_params=params, log=lambda *a: None)
    node = summary[NODE]['squared']
    if window == 'auto':
        assert node <= 16.1, summary          # the bar for the main job
    assert node < 0.95 * summary['LS_C']['squared'], summary
    assert node < 0.95 * summary['LS_MI']['squared'], summary
    chosen = int(summary['_settings']['settings/game_state_window'])
    if chosen > 1:
        # On equal input the node is on par with LS_C, not better (docs/main-job.md).
        assert node < 1.05 * summary[f'LS_C (window {chosen})']['squared'], summary


@pytest.mark.parametrize('params, message', [
    ({'horizn': '20'}, 'no such parameter'),
    ({'horizon': 'abc'}, 'expected int'),
    ({'pan_min': '10', 'pan_max': '5'}, 'pan_min'),
])
def test_learner_config_refuses_bad_parameters_with_the_reason(params, message):
    with pytest.raises(ValueError, match=message):
        learner_config(params)


def test_replay_command_line_reports_a_bad_parameter(capsys):
    from aioc_ros.experiments.replay import main
    with pytest.raises(SystemExit) as e:
        main(['--offline', '-p', 'game_state_window:=0'])
    assert e.value.code == 2 and 'game_state_window' in capsys.readouterr().err


def test_main_takes_users_bags_and_says_what_is_wrong_with_one(tmp_path, capsys):
    from aioc_ros.experiments.replay import main
    seqs = simulate_dataset(3, seed=6, mean_length=160, min_length=150, max_length=170)
    train = write_sequences(tmp_path / 'train', seqs[:2])
    test = write_sequences(tmp_path / 'test', seqs[2:])
    rc = main(['--offline', '--train-bag', str(train), '--test-bag', str(test), '--out',
               str(tmp_path / 'out'), '-p', 'lp_max_iter:=3'])
    assert rc == 0
    out = capsys.readouterr().out
    assert f'Test bag {test} ({len(seqs[2])} frames, 1 sequences)' in out
    narrow = write_sequences(tmp_path / 'narrow', [type(seqs[0])(s.game_state[:, :13],
                                                                 s.pan_deg, name=s.name)
                                                   for s in seqs[:2]])
    assert main(['--offline', '--train-bag', str(narrow), '--test-bag', str(test)]) == 2
    assert '13 values per message; the camera task needs 14' in capsys.readouterr().err
    assert main(['--train-bag', str(tmp_path / 'nowhere'), '--test-bag', str(test)]) == 2
    assert 'no such bag' in capsys.readouterr().err
