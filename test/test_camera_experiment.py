"""The Figure 5 experiment end to end (aioc_ros.experiments.camera)."""
import csv
import os
from dataclasses import replace
import subprocess
import sys

import numpy as np
import pytest

from aioc_ros.experiments import camera as exp


def test_ratio_ci_is_the_frame_weighted_mean():
    per_seq = [np.full(10, 1.0), np.full(30, 3.0)]
    mean, (lo, hi) = exp.ratio_ci(per_seq, n_boot=500)
    assert mean == pytest.approx((10 + 90) / 40)
    assert 1.0 <= lo <= mean <= hi <= 3.0


def test_quick_run_writes_csv_png_and_markdown(tmp_path):
    out = tmp_path / 'camera'
    # In a subprocess: it exercises the command line as a user runs it.
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, '-m', 'aioc_ros.experiments.camera', '--simulate',
                           '--quick', '--no-progress', '--out', str(out)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'AIOC fits' in proc.stdout
    for name in ('losses.csv', 'summary.csv', 'fit_history.csv', 'table.md', 'trajectory.png',
                 'losses.png'):
        assert (out / name).stat().st_size > 0, name
    with open(out / 'summary.csv') as fh:
        rows = list(csv.DictReader(fh))
    same = {r['method'] for r in rows if r['variant'] == 'same'}
    emb = {r['method'] for r in rows if r['variant'] == 'embodiment'}
    assert same == set(exp.METHODS)
    assert emb == set(exp.METHODS) - {'LS'}      # LS projected onto the learner is LS_C
    for r in rows:
        sq, ab = float(r['squared_deg2']), float(r['absolute_deg'])
        assert float(r['squared_lo']) <= sq <= float(r['squared_hi'])
        # Jensen: mean squared error >= (mean absolute error)^2.
        assert sq >= ab ** 2 - 1e-9 and np.isfinite(sq)
    table = (out / 'table.md').read_text()
    assert '| Adv_SL |' in table and 'AIOC fits' in table
    with open(out / 'fit_history.csv') as fh:
        hist = list(csv.DictReader(fh))
    assert {h['run'] for h in hist} == {'same/Adv', 'same/Adv_SL', 'embodiment/Adv',
                                        'embodiment/Adv_SL'}


def test_quick_run_with_algorithm_2(tmp_path):
    out = tmp_path / 'sub'
    env = {k: v for k, v in os.environ.items() if not k.endswith('_NUM_THREADS')}
    proc = subprocess.run([sys.executable, '-m', 'aioc_ros.experiments.camera', '--simulate',
                           '--quick', '--fitter', 'subgradient', '--no-embodiment',
                           '--no-progress', '--out', str(out)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / 'fit_history.csv') as fh:
        hist = [r for r in csv.DictReader(fh) if r['run'] == 'same/Adv_SL']
    # Algorithm 2 records the feature-matching gap |g| per step; it must have come down.
    gaps = [float(r['feature_gap_norm']) for r in hist]
    assert len(gaps) >= 2 and min(gaps[1:]) < gaps[0]
    table = (out / 'table.md').read_text()
    assert all(line.count('|') == 9 for line in table.splitlines()
               if line.startswith('| same/'))


def test_missing_bags_is_a_clear_error(tmp_path, capsys):
    rc = exp.main(['--bag-dir', str(tmp_path / 'nowhere'), '--out', str(tmp_path / 'o'),
                   '--no-progress'])
    assert rc == 2
    assert 'bags not found' in capsys.readouterr().err


@pytest.mark.slow
def test_full_run_adv_sl_beats_ls(tmp_path):
    """The paper's Figure 5 protocol (fixed settings, X_t): Adv_SL beats LS as the paper
    reports. With every method's settings chosen by validation it does not (docs/camera.md:
    LS with the 60-frame window it chose 16.97 deg^2, Adv_SL 27.83); that is reported there as
    measured, not asserted here."""
    res = exp.run(exp.ExperimentConfig(simulate=True, out=str(tmp_path), progress=False,
                                       variants=("same",), select=False))
    s = {x.method: x for x in res['summaries']}
    assert s['Adv_SL'].squared < s['LS'].squared


def _short(n=4, frames=90, seed=0):
    from aioc_ros.data.basketball import simulate_dataset
    from aioc_ros.tasks.camera.sequences import CameraSequence
    return [CameraSequence(s.game_state[:frames], s.pan_deg[:frames], s.rate_hz, s.name)
            for s in simulate_dataset(n, seed=seed, min_length=300, mean_length=300)]


def test_prepare_and_hold_give_the_learner_its_rate_and_delay():
    seq = _short(1)[0]
    low = exp.prepare([seq], exp.EMBODIMENTS['lowrate'], 1)[0]
    assert len(low) == 23 and low.rate_hz == 15.0
    np.testing.assert_array_equal(low.pan_deg, seq.pan_deg[::4])
    held = exp.hold(low.pan_deg, 4, len(seq))
    assert held.shape == (90,) and np.all(held[4:8] == seq.pan_deg[4])
    late = exp.prepare([seq], exp.EMBODIMENTS['delay'], 1)[0]
    np.testing.assert_array_equal(late.game_state[15:], seq.game_state[:-15])
    np.testing.assert_array_equal(late.game_state[:15], np.repeat(seq.game_state[:1], 15, 0))
    win = exp.prepare([seq], exp.EMBODIMENTS['same'], 5)[0]
    np.testing.assert_allclose(win.game_state[10], seq.game_state[6:11].mean(axis=0))
    with pytest.raises(ValueError, match='known: embodiment'):
        exp.get_embodiment('fast', exp.ExperimentConfig())


@pytest.mark.parametrize('variant', ['slow', 'narrow', 'lowrate'])
def test_every_method_respects_the_learner_camera(variant):
    train, test = _short(3), _short(2, seed=1)
    cfg = exp.ExperimentConfig(progress=False, adv_iter=5, mmp_iter=3)
    emb = exp.EMBODIMENTS[variant]
    for m in ('LS_C', 'LS_MI', 'MMP_SL', 'Adv_SL'):
        r, _ = exp.run_method(m, train, test, emb, exp.default_params(m, cfg), cfg)
        for pan, s in zip(r.pan, test):
            assert pan.shape == (len(s),)
            lo, hi = emb.pan_limits
            assert pan.min() >= lo - 1e-9 and pan.max() <= hi + 1e-9
            if variant == 'slow' and m.startswith('LS'):
                assert np.abs(np.diff(pan)).max() <= 1 + 1e-9
            if variant == 'lowrate':        # holds between its 15 Hz commands
                assert np.all(pan[1:4] == pan[0]) and np.all(pan[5:8] == pan[4])


def test_selection_reports_the_chosen_settings(tmp_path):
    cfg = exp.ExperimentConfig(simulate=True, out=str(tmp_path), progress=False, n_train=4,
                               n_test=2, max_frames=80, adv_iter=4, mmp_iter=3, bootstrap=50,
                               variants=('same',), windows=(1, 5), ridges=(0.0, 1.0),
                               mmp_l2s=(0.01,), adv_bounds=(10.0,), log=lambda m: None)
    res = exp.run(cfg)
    # The same with the two variants in two worker processes (results cross the boundary).
    par = exp.run(replace(cfg, variants=('same', 'slow'), jobs=2, out=str(tmp_path / 'par')))
    assert {(r.variant, r.method) for r in par['results']} >= {('slow', 'Adv'), ('same', 'LS')}
    same_par = {r.method: r for r in par['results'] if r.variant == 'same'}
    for r in res['results']:
        np.testing.assert_allclose(same_par[r.method].pan[0], r.pan[0], atol=1e-6)
    # Planner settings chosen once on `same` and reused: no planner selection under `slow`.
    once = exp.run(replace(cfg, variants=('same', 'slow'), planners_select_on_same=True,
                           out=str(tmp_path / 'once')))
    assert ('slow', 'Adv') not in once['selections'] and ('slow', 'LS_C') in once['selections']
    slow = {r.method: r for r in once['results'] if r.variant == 'slow'}
    assert slow['Adv'].params == once['selections'][('same', 'Adv')].chosen
    assert 'settings chosen on same' in slow['Adv'].note
    sel = res['selections'][('same', 'LS_C')]
    assert len(sel.candidates) == 4 and sel.chosen in sel.candidates
    assert sel.loss == min(sel.losses)
    # The node's protocol: three blocks of the 4 training sequences, each scored by a fit on
    # the others, the geometric mean over sequences.
    assert [len(v) for _, v in sel.splits] == [1, 2, 1] and sel.rule == 'geometric'
    assert [len(f) for f, _ in sel.splits] == [3, 2, 3]
    s = {x.method: x for x in res['summaries']}
    assert s['LS_C'].params == sel.chosen and s['LS_C'].validation_loss == sel.loss
    assert set(s['Adv'].params) == {'window', 'bound'}
    with open(tmp_path / 'selection.csv') as fh:
        rows = list(csv.DictReader(fh))
    assert {r['method'] for r in rows} == set(exp.METHODS)
    assert sum(int(r['chosen']) for r in rows if r['method'] == 'LS_C') == 1
    assert {r['rule'] for r in rows} == {'geometric'}
    # The earlier protocol, by option: fit on the first 3, score the last, per frame.
    fwd = exp.select_params('LS_C', exp.load_sequences(cfg)[0], exp.get_embodiment('same', cfg),
                            replace(cfg, split='forward', folds=1, rule='frames'))
    assert [len(f) for f, _ in fwd.splits] == [3] and fwd.losses == fwd.frame_losses
    assert 'validation (deg^2)' in (tmp_path / 'table.md').read_text()


def test_bag_dir_errors_say_what_is_wrong(tmp_path, capsys):
    from aioc_ros.data.bags import write_sequences
    from aioc_ros.tasks.camera.sequences import CameraSequence
    seqs = _short(3)
    write_sequences(tmp_path / 'basketball_train', seqs[:1])
    write_sequences(tmp_path / 'basketball_test', seqs[2:])
    args = ['--bag-dir', str(tmp_path), '--out', str(tmp_path / 'o'), '--no-progress']
    assert exp.main(args) == 2
    assert '1 sequence(s); the camera experiment (fit and validate) training bag needs at ' \
           'least 2' in capsys.readouterr().err
    write_sequences(tmp_path / 'basketball_train', seqs[:2], overwrite=True)
    write_sequences(tmp_path / 'basketball_test',
                    [CameraSequence(s.game_state[:, :10], s.pan_deg, name=s.name)
                     for s in seqs[2:]], overwrite=True)
    assert exp.main(args) == 2
    assert '10 values per message; the camera task needs 14' in capsys.readouterr().err
