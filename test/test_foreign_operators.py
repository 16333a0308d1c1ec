"""benchmarks/foreign_operators.py: the data through the text layout, its smallest path end to
end (one model, offline, four sequences, few iterations) and the table's bars."""
import csv
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from aioc_ros.data.bags import read_sequences
from aioc_ros.data.operators import get_operator

_PATH = Path(__file__).resolve().parents[1] / 'benchmarks' / 'foreign_operators.py'
_spec = importlib.util.spec_from_file_location('foreign_operators', _PATH)
fo = importlib.util.module_from_spec(_spec)
sys.modules['foreign_operators'] = fo
_spec.loader.exec_module(fo)


def test_data_goes_through_one_text_file_and_the_import(tmp_path):
    d = fo.make_data('press_overshoot', seed=3, n_sequences=4, split=3, folder=tmp_path)
    text = Path(d['text'])
    lines = text.read_text().splitlines()
    assert lines[0].split()[:2] == ['frame', 'pan_deg'] and len(lines[0].split()) == 16
    want = get_operator('press_overshoot').simulate(4, seed=3)
    assert len(lines) == 1 + sum(len(s) for s in want)          # one row per frame
    train, test = read_sequences(d['train_bag']), read_sequences(d['test_bag'])
    assert (len(train), len(test)) == (3, 1) and (d['train'], d['test']) == (3, 1)
    # Named after the text file, as a user's import names them.
    assert [s.name for s in train + test] == [f'{text.stem}_{k:03d}' for k in range(4)]
    for g, w in zip(train + test, want):
        assert np.array_equal(g.game_state, w.game_state)
        assert np.allclose(g.pan_deg, w.pan_deg, rtol=0, atol=1e-9)
    assert json.loads((tmp_path / 'data.json').read_text())['frames'] == d['frames']
    with pytest.raises(ValueError, match='--split 4'):
        fo.make_data('press_overshoot', seed=3, n_sequences=4, split=4, folder=tmp_path)


def test_smallest_path_end_to_end_and_reuse(tmp_path, capsys):
    argv = ['--models', 'zone_smooth', '--n-sequences', '4', '--split', '3', '--no-dds',
            '-p', 'game_state_window:=1', '-p', 'lp_max_iter:=5',
            '--camera-args', '--no-select --adv-iter 3 --mmp-iter 3', '--out', str(tmp_path)]
    assert fo.main(argv) == 0
    first = capsys.readouterr().out
    assert 'the bags hold the generated data' in first and 'FAILED' not in first
    rows = list(csv.DictReader(open(tmp_path / 'table.csv')))
    assert [(r['model'], r['run']) for r in rows] == [('zone_smooth', 'offline')]
    r = rows[0]
    # The figures are the replay's and the camera step's own.
    summary = json.loads((tmp_path / 'zone_smooth' / 'offline' / 'summary.json').read_text())
    assert float(r['node']) == pytest.approx(summary[fo.NODE]['squared'], rel=1e-5)
    assert float(r['ls_c']) == pytest.approx(summary['LS_C']['squared'], rel=1e-5)
    assert float(r['ls_mi']) == pytest.approx(summary['LS_MI']['squared'], rel=1e-5)
    camera = json.loads((tmp_path / 'zone_smooth' / 'camera.json').read_text())
    assert camera['select'] is False and set(camera['methods']) == set(fo.CAMERA_METHODS)
    assert float(r['adv_sl']) == pytest.approx(camera['methods']['Adv_SL']['squared'], rel=1e-5)
    assert float(r['vs_ls_c']) == pytest.approx(float(r['node']) / float(r['ls_c']) - 1,
                                                 rel=1e-4)
    assert '| zone_smooth | offline |' in (tmp_path / 'table.md').read_text()
    # --reuse keeps every finished step under the same options ...
    assert fo.main(argv + ['--reuse']) == 0
    again = capsys.readouterr().out
    assert 'offline kept' in again and 'aioc-camera kept' in again
    assert list(csv.DictReader(open(tmp_path / 'table.csv'))) == rows
    # --table-only runs nothing and prints the same table.
    assert fo.main(argv + ['--table-only']) == 0
    assert 'the main job' not in capsys.readouterr().out
    assert list(csv.DictReader(open(tmp_path / 'table.csv'))) == rows
    # ... and re-runs a step whose options changed.
    assert fo.main(argv[:-2] + ['--camera-args', '--no-select --adv-iter 2 --mmp-iter 2',
                                '--no-offline', '--out', str(tmp_path), '--reuse']) == 0
    assert 'aioc-camera kept' not in capsys.readouterr().out


def _job(node, ls_c, ls_mi):
    return {'summary': {fo.NODE: {'squared': node}, 'LS_C': {'squared': ls_c},
                        'LS_MI': {'squared': ls_mi}, 'LS_C (window 60)': {'squared': 7.5},
                        '_settings': {'settings/game_state_window': 60,
                                      'settings/lp_bound': 1.0, 'settings/forecast': 'hold',
                                      'selection/demonstrations': 23}},
            'wall_s': 1.0}


def test_bars_by_hand():
    cam = lambda adv: {'methods': {'Adv_SL': {'squared': adv, 'params': 'window=1 bound=10'},
                                   'MMP_SL': {'squared': 7.2, 'params': 'window=1 l2=0.01'}}}
    results = {'a': {'dds': _job(8.0, 10.0, 9.0), 'camera': cam(7.0)},       # -20%, -11%, +14%
               'b': {'dds': _job(8.0, 10.0, 8.5), 'offline': _job(8.0, 10.0, 9.0),
                     'camera': cam(6.9)},                                    # LS_MI -5.9%; +16%
               'c': {'dds': {'error': 'exit status 2: no such bag', 'wall_s': 0.5}}}
    rows = fo.table_rows(results)
    assert [(r['model'], r['run']) for r in rows] == [('a', 'DDS'), ('b', 'DDS'),
                                                      ('b', 'offline'), ('c', 'DDS')]
    a, b_dds, b_off, c = rows
    assert a['vs_ls_c'] == pytest.approx(-0.2) and a['vs_ls_mi'] == pytest.approx(-1 / 9)
    assert a['bar_baselines'] and a['bar_adv_sl'] and a['ls_c_window'] == 7.5
    assert a['chosen'] == '60 / 1 / hold (on 23)'
    # /diagnostics carries strings
    assert fo.chosen({'settings/game_state_window': '30', 'settings/lp_bound': '10',
                      'settings/forecast': 'ridge', 'settings/forecast/lags': '1 2 4 8 16',
                      'settings/forecast/advect': '16', 'settings/forecast/ridge': '1',
                      'selection/demonstrations': '21', 'selection/loss/K=1': '15.6',
                      'selection/loss/K=30': '15.9', 'selection/fits_time_limited': '0'}) \
        == '30 / 10 / ridge 16:16:1 (on 21, runner-up +1.9%)'
    assert fo.chosen({'selection/demonstrations': 23, 'selection/loss/a': 1.0,
                      'selection/loss/b': 2.0, 'selection/runner_up': 'K=60 C=1',
                      'selection/margin': 0.004}) \
        == '? / ? / ? (on 23, runner-up K=60 C=1 +0.4%)'
    assert fo.chosen({'settings/game_state_window': 1, 'selection/demonstrations': 15,
                      'selection/loss/K=1': 10.5, 'selection/loss/K=60': 10.0,
                      'selection/loss/K=30': 12.0, 'selection/fits_time_limited': 2}) \
        == '1 / ? / ? (on 15, runner-up +5.0%, 2 fits time-limited)'
    assert not b_dds['bar_baselines'] and not b_dds['bar_adv_sl']
    assert b_off['bar_baselines'] and not b_off['bar_adv_sl']
    assert 'error' in c and c['adv_sl'] != c['adv_sl']          # no camera step: nan
    text = fo.markdown(rows, 'header')
    assert '| a | DDS | **8.00** |' in text and '+14.3%' in text and '**no**' in text
    assert '| failed | exit status 2: no such bag' in text
    assert fo.training_received('[replay] training: 44 demonstrations, 3 updates, 6012 frames, '
                                'rejected 1 (429 s)') == {'demonstrations': 44, 'frames': 6012}
    assert fo.training_received('[replay --offline] training: 23 demonstrations, one update '
                                'in 80 s') == {'demonstrations': 23, 'frames': None}


def test_unknown_model_is_refused(capsys):
    with pytest.raises(SystemExit) as e:
        fo.main(['--models', 'nobody'])
    assert e.value.code == 2
    assert 'known: bundled' in capsys.readouterr().err


def test_failure_reason_summarises_an_unfinished_training():
    line = ("RuntimeError: training did not finish: {'level': 0, 'frames_accepted': '4945', "
            "'demonstrations': '46', 'updates': '2', 'pending_updates': '25', 'plans': '835'}")
    assert fo.failure_reason(line) == ('training did not finish: frames_accepted 4945, '
                                       'demonstrations 46, updates 2, pending_updates 25')
    assert fo.failure_reason('replay: error: bag: no such bag') == 'replay: error: bag: no such bag'
