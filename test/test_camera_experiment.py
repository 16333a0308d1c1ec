"""The Figure 5 experiment end to end (aioc_ros.experiments.camera)."""
import csv
import os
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
    res = exp.run(exp.ExperimentConfig(simulate=True, out=str(tmp_path), progress=False,
                                       embodiment=False))
    s = {x.method: x for x in res['summaries']}
    assert s['Adv_SL'].squared < s['LS'].squared
